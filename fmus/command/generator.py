"""Three-channel command generator: raw shape or prefiltered reference per channel, advanced step by step."""

from __future__ import annotations

from .params import CHANNELS, ChannelParams, CommandParams, channel_params
from .prefilter import State, advance_filter, filtered_reference, initial_filter_state
from .signals import raw_reference

Reference = tuple[float, float, float]


def command_channels(p: CommandParams) -> tuple[ChannelParams, ...]:
    """Per-channel parameters in roll, pitch, yaw order."""
    return tuple(channel_params(p, ch) for ch in CHANNELS)


def initial_states(channels: tuple[ChannelParams, ...], t0: float) -> list[State]:
    """Prefilter states at t0 (at rest on the raw input; unused for raw channels)."""
    return [initial_filter_state(c, t0) for c in channels]


def advance_states(states: list[State], channels: tuple[ChannelParams, ...], t: float, h: float) -> list[State]:
    """States at t + h [s] from t (exact; raw channels keep their placeholder state)."""
    return [advance_filter(x, c, t, h) if c.wn > 0.0 else x for x, c in zip(states, channels, strict=True)]


def references(states: list[State], channels: tuple[ChannelParams, ...], t: float) -> tuple[Reference, ...]:
    """(r, r_dot, r_ddot) per channel at t [rad, rad/s, rad/s^2]."""
    # a list built in place, not a generator: this runs every step
    pairs = zip(states, channels, strict=True)
    return tuple([filtered_reference(x, c, t) if c.wn > 0.0 else raw_reference(c, t) for x, c in pairs])
