"""Units as SSP and FMI define them: SI base-unit exponents plus ``value_SI = factor * value + offset``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """One unit definition (``ssc:Unit``/``ssc:BaseUnit`` or an FMU's ``<Unit><BaseUnit>``).

    Attributes
    ----------
    name : str
        Unit name as written in the files, e.g. ``"deg"``.
    exponents : tuple of int, shape (8,)
        Exponents of kg, m, s, A, K, mol, cd, rad.
    factor, offset : float
        ``value_SI = factor * value + offset``.
    """

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0

    @classmethod
    def from_attributes(cls, name: str, attrib: Mapping[str, str]) -> Unit:
        """Build from the attributes of a ``BaseUnit`` element (missing exponents are 0)."""
        exps = tuple(int(attrib.get(b, 0)) for b in BASE_UNITS)
        return cls(name, exps, float(attrib.get("factor", 1.0)), float(attrib.get("offset", 0.0)))

    def dimension(self) -> str:
        """Readable dimension, e.g. ``"kg.m.s-2"`` (``"1"`` when dimensionless)."""
        parts = [b if e == 1 else f"{b}{e}" for b, e in zip(BASE_UNITS, self.exponents, strict=True) if e]
        return ".".join(parts) or "1"


class UnitError(ValueError):
    """Two units cannot be converted into each other (message says why)."""


def conversion(src: Unit, dst: Unit) -> tuple[float, float]:
    """Affine map ``(a, b)`` with ``value_dst = a * value_src + b``.

    From ``SI = f_s v_s + o_s = f_d v_d + o_d``: ``a = f_s / f_d`` and ``b = (o_s - o_d) / f_d``.
    Raises :class:`UnitError` when the dimensions differ.
    """
    if src.exponents != dst.exponents:
        raise UnitError(
            f"units '{src.name}' ({src.dimension()}) and '{dst.name}' ({dst.dimension()}) have different dimensions"
        )
    return src.factor / dst.factor, (src.offset - dst.offset) / dst.factor


def compose(first: tuple[float, float], then: tuple[float, float]) -> tuple[float, float]:
    """The affine map ``then(first(v))`` as ``(a, b)``."""
    a1, b1 = first
    a2, b2 = then
    return a2 * a1, a2 * b1 + b2
