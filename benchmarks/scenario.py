"""What every benchmark runner shares: the SSP under test, its parameters, its FMUs and its stepping order.

Everything is read from the ``.ssp`` file itself (through the orchestrator's loader, which applies the SSD's
parameter bindings), so that the cores loop, the hand-written fmpy loop, libcosim and ``cosim run`` all run the
same scenario: ``models.ssp``'s default, the paper's IFNTSM-ESO run with uncertainty.
"""

from __future__ import annotations

import dataclasses
import resource
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SSP = REPO / "models.ssp"
STOP_TIME = 15.0  # s, the paper's scenario run (pulses 2-8 s, uncertainty from 5 s) and 7 s after
STEP = 1e-3  # s

# The Gauss-Seidel order the orchestrator derives for models.ssp (benchmarks check it, see ``stepping_order``):
# plant and eso have no direct feedthrough; the sensors pass the plant's t_{k+1} outputs on (feedthrough) and
# the controller reads the t_{k+1} outputs of all the others.
GS_ORDER = ("command", "eso", "plant", "sensors", "controller")


@dataclass(frozen=True)
class Scenario:
    """The parameter values (component -> {variable: value}) and links of one SSP."""

    values: dict[str, dict[str, object]]
    order: tuple[str, ...]
    links: tuple  # orchestrator.system.Link


def load_scenario(ssp: Path = DEFAULT_SSP) -> Scenario:
    """Parameter values after the SSD's bindings, Gauss-Seidel order and links of ``ssp``."""
    from orchestrator import load_ssp
    from orchestrator.order import gauss_seidel_order

    with load_ssp(ssp) as system:
        values: dict[str, dict[str, object]] = {c.name: {} for c in system.components}
        for (comp, name), a in system.resolve_parameters().items():
            values[comp][name] = a.value
        order, _ = gauss_seidel_order(system.components, system.links)
        return Scenario(values, tuple(order), tuple(system.links))


def core_params(params_class: type, values: dict[str, object]):
    """A core's frozen parameter dataclass: its defaults, overridden by ``values`` (cast like the FMU does)."""
    kinds = {"float": float, "int": int, "bool": bool}
    changes = {}
    for f in dataclasses.fields(params_class):
        if f.name in values:
            kind = kinds.get(f.type, f.type) if isinstance(f.type, str) else f.type
            changes[f.name] = kind(values[f.name]) if kind in (float, int, bool) else values[f.name]
    return dataclasses.replace(params_class(), **changes)


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MiB] (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
