"""Parameters of the sensor FMU and their checks: every default is the identity (a perfect sensor).

Three groups of measured signals share a sensor model each: the Euler angles (phi, theta, psi) [rad], the Euler
angle rates (phi_dot, theta_dot, psi_dot) [rad/s] and the body rates (p, q, r) [rad/s]. Per group: a
first-order lag, a transport delay, white noise (a standard deviation per sample and/or a two-sided power
spectral density) and a quantization step; per signal: a constant bias. Units are those of the group's signal:
``rad`` for the angles, ``rad/s`` for both rate groups (PSD: ``rad2.s`` and ``rad2/s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

GROUPS = {
    "angle": ("phi", "theta", "psi"),
    "angle_rate": ("phi_dot", "theta_dot", "psi_dot"),
    "body_rate": ("p", "q", "r"),
}
SIGNALS = tuple(s for group in GROUPS.values() for s in group)  # order of every 9-tuple in this package
GROUP_UNIT = {"angle": "rad", "angle_rate": "rad/s", "body_rate": "rad/s"}
PSD_UNIT = {"angle": "rad2.s", "angle_rate": "rad2/s", "body_rate": "rad2/s"}
MAX_DELAY_STEPS = 100_000  # delay line length limit (delay / step size)


def _p(default, unit: str, description: str):
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class SensorParams:
    """One FMU parameter per field; all defaults 0 (identity: output = input, bit for bit)."""

    angle_tau: float = _p(0.0, "s", "first-order lag time constant of the Euler angle sensors (0: none)")
    angle_delay: float = _p(0.0, "s", "transport delay of the Euler angle sensors (steps plus a fraction)")
    angle_noise_std: float = _p(0.0, "rad", "white noise standard deviation per sample, Euler angles")
    angle_noise_psd: float = _p(
        0.0, "rad2.s", "two-sided white noise PSD of the Euler angles (std per sample sqrt(psd/h))"
    )
    angle_quantum: float = _p(0.0, "rad", "quantization step of the Euler angle sensors (0: none)")
    angle_rate_tau: float = _p(0.0, "s", "first-order lag time constant of the Euler angle rate sensors")
    angle_rate_delay: float = _p(0.0, "s", "transport delay of the Euler angle rate sensors")
    angle_rate_noise_std: float = _p(
        0.0, "rad/s", "white noise standard deviation per sample, Euler angle rates"
    )
    angle_rate_noise_psd: float = _p(
        0.0, "rad2/s", "two-sided white noise PSD of the Euler angle rates (std per sample sqrt(psd/h))"
    )
    angle_rate_quantum: float = _p(0.0, "rad/s", "quantization step of the Euler angle rate sensors")
    body_rate_tau: float = _p(0.0, "s", "first-order lag time constant of the body rate gyros")
    body_rate_delay: float = _p(0.0, "s", "transport delay of the body rate gyros")
    body_rate_noise_std: float = _p(0.0, "rad/s", "white noise standard deviation per sample, body rates")
    body_rate_noise_psd: float = _p(
        0.0, "rad2/s", "two-sided white noise PSD of the body rates (std per sample sqrt(psd/h))"
    )
    body_rate_quantum: float = _p(0.0, "rad/s", "quantization step of the body rate gyros")
    phi_bias: float = _p(0.0, "rad", "constant bias of the measured roll angle")
    theta_bias: float = _p(0.0, "rad", "constant bias of the measured pitch angle")
    psi_bias: float = _p(0.0, "rad", "constant bias of the measured yaw angle")
    phi_dot_bias: float = _p(0.0, "rad/s", "constant bias of the measured roll angle rate")
    theta_dot_bias: float = _p(0.0, "rad/s", "constant bias of the measured pitch angle rate")
    psi_dot_bias: float = _p(0.0, "rad/s", "constant bias of the measured yaw angle rate")
    p_bias: float = _p(0.0, "rad/s", "constant bias of the measured body roll rate")
    q_bias: float = _p(0.0, "rad/s", "constant bias of the measured body pitch rate")
    r_bias: float = _p(0.0, "rad/s", "constant bias of the measured body yaw rate")
    seed: int = _p(0, "", "seed of the noise: sample k of signal i is a function of (seed, k, i) only")

    # the modelDescription's min/max: every lag, delay, noise level and quantum is >= 0; biases are free
    LIMITS: ClassVar[dict] = {
        **{
            f"{group}_{what}": (0.0, None)
            for group in ("angle", "angle_rate", "body_rate")
            for what in ("tau", "delay", "noise_std", "noise_psd", "quantum")
        },
        "seed": (0, 2**31 - 1),
    }


def group_value(p: SensorParams, group: str, what: str) -> float:
    """``getattr(p, f"{group}_{what}")`` (``what``: tau, delay, noise_std, noise_psd, quantum)."""
    return getattr(p, f"{group}_{what}")


def check_params(p: SensorParams) -> list[str]:
    """Every problem with ``p``, one message per parameter (empty list: usable)."""
    problems = []
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name == "seed":
            if not 0 <= value < 2**31:
                problems.append(f"seed = {value} must be within 0 .. 2^31 - 1")
        elif not math.isfinite(value):
            problems.append(f"{f.name} = {value} is not finite")
        elif not f.name.endswith("_bias") and value < 0.0:
            problems.append(f"{f.name} = {value:g} must be >= 0 ({f.metadata['description']})")
    return problems


def is_identity(p: SensorParams) -> bool:
    """True when the sensors pass every input through unchanged (all lags, delays, noise, biases 0)."""
    return all(getattr(p, f.name) == 0.0 for f in fields(p) if f.name != "seed")
