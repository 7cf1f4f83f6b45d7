"""International Standard Atmosphere (ISO 2533 / ICAO), 0-32 km, in plain floats for the per-step hot path."""

from __future__ import annotations

import math

G0 = 9.80665  # m/s^2, standard gravity (defines geopotential altitude)
R_AIR = 287.05287  # J/(kg K), specific gas constant of dry air
GAMMA = 1.4  # ratio of specific heats
R_EARTH = 6356766.0  # m, Earth radius used by ISA for geopotential altitude
H_TOP = 32000.0  # m geopotential: top of the implemented layers

# (base geopotential altitude [m], base temperature [K], lapse rate [K/m]); base pressures by continuity.
_LAYERS = ((0.0, 288.15, -0.0065), (11000.0, 216.65, 0.0), (20000.0, 216.65, 0.001))


def _base_pressures() -> tuple[float, ...]:
    out = [101325.0]
    for (h0, t0, lapse), (h1, _, _) in zip(_LAYERS[:-1], _LAYERS[1:], strict=True):
        out.append(_layer_pressure(out[-1], t0, lapse, h1 - h0))
    return tuple(out)


def _layer_pressure(p_base: float, t_base: float, lapse: float, dh: float) -> float:
    if lapse == 0.0:
        return p_base * math.exp(-G0 * dh / (R_AIR * t_base))
    return p_base * ((t_base + lapse * dh) / t_base) ** (-G0 / (R_AIR * lapse))


_P_BASE = _base_pressures()
_T11, _P11 = _LAYERS[1][1], _P_BASE[1]
_RHO11 = _P11 / (R_AIR * _T11)
_K11 = G0 / (R_AIR * _T11)


def geopotential_altitude(h: float) -> float:
    """Geopotential altitude H [m] of geometric altitude h [m]: H = R_E h / (R_E + h)."""
    return R_EARTH * h / (R_EARTH + h)


def isa(h: float) -> tuple[float, float, float, float]:
    """ISA state at geometric altitude ``h`` [m].

    Returns
    -------
    T, p, rho, a : float
        Temperature [K], pressure [Pa], density [kg/m^3], speed of sound [m/s]. Valid for 0 <= H < 32 km;
        the troposphere formula is continued below 0 m.
    """
    hg = geopotential_altitude(h)
    i = 2 if hg >= _LAYERS[2][0] else (1 if hg >= _LAYERS[1][0] else 0)
    h0, t0, lapse = _LAYERS[i]
    T = t0 + lapse * (hg - h0)
    p = _layer_pressure(_P_BASE[i], t0, lapse, hg - h0)
    return T, p, p / (R_AIR * T), math.sqrt(GAMMA * R_AIR * T)


def density(h: float) -> float:
    """ISA density [kg/m^3] at geometric altitude ``h`` [m]; fast path for the 11-20 km isothermal layer."""
    hg = R_EARTH * h / (R_EARTH + h)
    if 11000.0 <= hg < 20000.0:
        return _RHO11 * math.exp(-_K11 * (hg - 11000.0))
    return isa(h)[2]
