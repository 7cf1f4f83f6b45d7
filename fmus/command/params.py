"""Parameters of the attitude command FMU: per channel a shape on a base value, and an optional prefilter.

Defaults reproduce the paper's Sect. 4 commands: a 5 deg roll and a 4 deg pitch square pulse from 2 s to 8 s
on top of the trim attitude (theta = 3.85 deg, Table 1), yaw held at 0, no prefilter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

CHANNELS = ("phi", "theta", "psi")
SHAPES = {0: "step", 1: "pulse", 2: "doublet", 3: "sine"}
_SHAPE_DOC = "0 step (on at t_on), 1 pulse (t_on..t_off), 2 doublet (+A then -A), 3 sine (t_on..t_off)"


def _p(default, unit: str, description: str):
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class CommandParams:
    """Command parameters; one FMU parameter per field, ``<channel>_<name>``."""

    phi_base: float = _p(0.0, "rad", "Roll reference before t_on and after t_off (trim roll angle)")
    phi_amplitude: float = _p(math.radians(5.0), "rad", "Roll command amplitude A (paper: 5 deg)")
    phi_t_on: float = _p(2.0, "s", "Roll command start time (paper: 2 s)")
    phi_t_off: float = _p(8.0, "s", "Roll command end time, pulse/doublet/sine (paper: 8 s)")
    phi_shape: int = _p(1, "", f"Roll command shape: {_SHAPE_DOC}")
    phi_frequency: float = _p(0.5, "1/s", "Roll sine frequency [Hz] (shape 3 only)")
    phi_wn: float = _p(0.0, "rad/s", "Roll prefilter natural frequency; 0 = raw shape, no prefilter")
    phi_zeta: float = _p(1.0, "", "Roll prefilter damping ratio (> 0 when phi_wn > 0)")
    theta_base: float = _p(math.radians(3.85), "rad", "Pitch reference before t_on and after t_off (trim: 3.85 deg)")
    theta_amplitude: float = _p(math.radians(4.0), "rad", "Pitch command amplitude A (paper: 4 deg)")
    theta_t_on: float = _p(2.0, "s", "Pitch command start time (paper: 2 s)")
    theta_t_off: float = _p(8.0, "s", "Pitch command end time, pulse/doublet/sine (paper: 8 s)")
    theta_shape: int = _p(1, "", f"Pitch command shape: {_SHAPE_DOC}")
    theta_frequency: float = _p(0.5, "1/s", "Pitch sine frequency [Hz] (shape 3 only)")
    theta_wn: float = _p(0.0, "rad/s", "Pitch prefilter natural frequency; 0 = raw shape, no prefilter")
    theta_zeta: float = _p(1.0, "", "Pitch prefilter damping ratio (> 0 when theta_wn > 0)")
    psi_base: float = _p(0.0, "rad", "Yaw reference before t_on and after t_off (trim heading)")
    psi_amplitude: float = _p(0.0, "rad", "Yaw command amplitude A (paper: 0, heading held)")
    psi_t_on: float = _p(2.0, "s", "Yaw command start time")
    psi_t_off: float = _p(8.0, "s", "Yaw command end time, pulse/doublet/sine")
    psi_shape: int = _p(1, "", f"Yaw command shape: {_SHAPE_DOC}")
    psi_frequency: float = _p(0.5, "1/s", "Yaw sine frequency [Hz] (shape 3 only)")
    psi_wn: float = _p(0.0, "rad/s", "Yaw prefilter natural frequency; 0 = raw shape, no prefilter")
    psi_zeta: float = _p(1.0, "", "Yaw prefilter damping ratio (> 0 when psi_wn > 0)")

    # the modelDescription's min/max (the shape codes and the prefilter frequency; the rest depends on the shape)
    LIMITS: ClassVar[dict] = {
        **{f"{ch}_shape": (0, 3) for ch in ("phi", "theta", "psi")},
        **{f"{ch}_wn": (0.0, None) for ch in ("phi", "theta", "psi")},
    }


@dataclass(frozen=True, slots=True)
class ChannelParams:
    """The eight parameters of one channel, without the channel prefix."""

    base: float
    amplitude: float
    t_on: float
    t_off: float
    shape: int
    frequency: float
    wn: float
    zeta: float


def channel_params(p: CommandParams, channel: str) -> ChannelParams:
    """The :class:`ChannelParams` of ``channel`` ("phi", "theta" or "psi")."""
    return ChannelParams(**{f.name: getattr(p, f"{channel}_{f.name}") for f in fields(ChannelParams)})


def check_params(p: CommandParams) -> list[str]:
    """Every problem with ``p``, one message per parameter (empty list: usable)."""
    problems = [
        f"{f.name} = {getattr(p, f.name)} is not finite"
        for f in fields(p)
        if isinstance(getattr(p, f.name), float) and not math.isfinite(getattr(p, f.name))
    ]
    if problems:
        return problems
    for ch in CHANNELS:
        c = channel_params(p, ch)
        if c.shape not in SHAPES:
            problems.append(
                f"{ch}_shape = {c.shape} must be one of {', '.join(f'{k} ({v})' for k, v in SHAPES.items())}"
            )
        if c.shape in (1, 2, 3) and c.t_off < c.t_on:
            problems.append(f"{ch}_t_off = {c.t_off} must be >= {ch}_t_on = {c.t_on} for a {SHAPES[c.shape]}")
        if c.shape == 3 and not c.frequency > 0.0:
            problems.append(f"{ch}_frequency = {c.frequency} must be > 0 Hz for a sine")
        if c.wn < 0.0:
            problems.append(f"{ch}_wn = {c.wn} must be >= 0 rad/s (0 = no prefilter)")
        if c.wn > 0.0 and not c.zeta > 0.0:
            problems.append(f"{ch}_zeta = {c.zeta} must be > 0 when {ch}_wn > 0 (undamped prefilter)")
    return problems
