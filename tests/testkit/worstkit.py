"""A metrics plug-in with a known maximum, for the worst-case search (``testkit.worstkit:BOWL``).

On the signal -> gain SSP of :func:`testkit.fixtures.signal_gain_ssd` (stop 1 s, ``signal.b`` = 1/s), the last
samples are ``sy = a + b`` and ``gy = k (a + b)``. The metric ``bowl = -(sy - 0.4)**2 - (gy - 0.2)**2`` is at most
0, reached only at ``a = 0.4 - b = -0.6``, ``k = 0.5``.
"""

from __future__ import annotations

from campaigns.metrics import MetricsPlugin

A_MAX, K_MAX = -0.6, 0.5  # the maximizer for b = 1


def bowl(data, params):
    sy, gy = float(data["signal.y"][-1]), float(data["gain.y"][-1])
    return {"bowl": -((sy - 0.4) ** 2) - (gy - 0.2) ** 2, "sy": sy}


def bowl_exact(a: float, k: float, b: float = 1.0) -> float:
    """The closed form of ``bowl`` at ``signal.a = a``, ``gain.k = k``."""
    return -((a + b - 0.4) ** 2) - (k * (a + b) - 0.2) ** 2


BOWL = MetricsPlugin("bowl", bowl, required_variables=("signal.y", "gain.y"), focus=("bowl",))
