"""Linearisation of the bare airframe about trim and its flight-mechanics modes (numpy only).

    python -m studies.linear          # prints the trim and the modes of the default parameter set

An analysis tool on top of the plant's core (``fmus.plant``), not part of the FMU. The bare airframe is
``fmus.plant.dynamics.derivatives`` with the six deflections as inputs (no allocator, no actuators).
At a wings-level trim with I_xy = I_yz = 0 the longitudinal states (u, w, q, theta) and the lateral ones
(v, p, r, phi) decouple, so the modes are classified from the two 4x4 blocks.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

from fmus.plant.dynamics import derivatives
from fmus.plant.model import PlantModel, build_model, initial_state
from fmus.plant.params import AircraftParams

LONGITUDINAL = (0, 2, 4, 7)  # u, w, q, theta
LATERAL = (1, 3, 5, 6)  # v, p, r, phi


def linearise(model: PlantModel, x0=None, d0=None, rel_step: float = 1e-6):
    """Jacobians A = df/dx (12, 12) and B = df/dd (12, 6) of the nominal bare airframe by central differences.

    Default operating point: the trim state and deflections. ``rel_step`` scales each perturbation by the size
    of the variable (at least 1e-3 of its unit): truncation and rounding errors stay near 1e-8 relative.
    """
    import numpy as np

    x0 = np.array(initial_state(model).x if x0 is None else x0, dtype=float)
    d0 = np.array(model.trim.deflections if d0 is None else d0, dtype=float)
    k = model.nominal

    def f(x, d):
        return np.array(derivatives(0.0, list(x), list(d), k))

    A = np.empty((12, 12))
    for j in range(12):
        e = np.zeros(12)
        e[j] = rel_step * max(abs(x0[j]), 1e-3)
        A[:, j] = (f(x0 + e, d0) - f(x0 - e, d0)) / (2 * e[j])
    B = np.empty((12, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1e-6
        B[:, j] = (f(x0, d0 + e) - f(x0, d0 - e)) / (2 * e[j])
    return A, B


@dataclass(frozen=True)
class Mode:
    """One mode: natural frequency wn [rad/s] and damping ratio zeta, or (real mode) time constant tau [s]."""

    name: str
    eigenvalue: complex
    wn: float
    zeta: float

    @property
    def tau(self) -> float:
        """Time constant -1/lambda [s] of a real mode (negative: unstable)."""
        return -1.0 / self.eigenvalue.real

    def describe(self) -> str:
        lam = self.eigenvalue
        if abs(lam.imag) > 0.0:
            return f"{self.name:13s} wn = {self.wn:.4f} rad/s, zeta = {self.zeta:.4f}   (lambda = {lam:.4f})"
        doubling = f", time to double {math.log(2) / lam.real:.0f} s" if lam.real > 0 else ""
        return f"{self.name:13s} tau = {self.tau:.4f} s{doubling}   (lambda = {lam.real:.5f})"


def _mode(name: str, lam: complex) -> Mode:
    wn = abs(lam)
    return Mode(name, complex(lam), wn, -lam.real / wn if wn > 0 else 0.0)


def flight_modes(A) -> dict[str, Mode]:
    """Short period, phugoid, Dutch roll, roll and spiral modes from the 12x12 Jacobian ``A``.

    Longitudinal block (u, w, q, theta): the faster complex pair is the short period, the slower the phugoid.
    Lateral block (v, p, r, phi): the complex pair is the Dutch roll, the fast real root the roll mode and the
    slow one the spiral.
    """
    import numpy as np

    lon = np.linalg.eigvals(A[np.ix_(LONGITUDINAL, LONGITUDINAL)])
    lat = np.linalg.eigvals(A[np.ix_(LATERAL, LATERAL)])
    lon_c = sorted((z for z in lon if z.imag > 0), key=abs)
    lat_c = [z for z in lat if z.imag > 0]
    lat_r = sorted((z for z in lat if abs(z.imag) < 1e-12), key=lambda z: abs(z.real))
    if len(lon_c) != 2 or len(lat_c) != 1 or len(lat_r) != 2:
        raise ValueError(f"unexpected eigenstructure: longitudinal {lon}, lateral {lat}")
    return {
        "short_period": _mode("short period", lon_c[1]),
        "phugoid": _mode("phugoid", lon_c[0]),
        "dutch_roll": _mode("Dutch roll", lat_c[0]),
        "roll": _mode("roll", lat_r[1]),
        "spiral": _mode("spiral", lat_r[0]),
    }


def main(argv=None) -> int:
    """Print the trim and the modes of the default parameters (``python -m studies.linear``)."""
    model = build_model(AircraftParams())
    t = model.trim
    print(f"trim: alpha = {math.degrees(t.alpha):.4f} deg, elevons = {math.degrees(t.delta_e):+.4f} deg, "
          f"thrust = {t.thrust / 1000:.3f} kN, V = {t.V:.2f} m/s, Q = {t.Q:.1f} Pa")  # fmt: skip
    A, _ = linearise(model)
    for mode in flight_modes(A).values():
        print(mode.describe())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
