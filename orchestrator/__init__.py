"""An fmpy-based SSP co-simulation master for FMI 2.0 co-simulation FMUs.

Python API::

    from orchestrator import load_ssp, Simulation, simulate_ssp

    results = simulate_ssp("models.ssp", stop_time=10.0, params={"controller.sigma": 0.4})
    results["time"], results["plant.theta"]

    with load_ssp("models.ssp") as system, Simulation(system) as sim:   # load once, run many times
        for sigma in (0.2, 0.4, 0.8):
            res = sim.run(params={"controller.sigma": sigma})

(``tests/docs/test_doc_python.py`` runs this example, shortened.)

Layers: :mod:`~orchestrator.archive` and :mod:`~orchestrator.xmlsafe` (safe unpacking and parsing),
:mod:`~orchestrator.ssp` (SSD/SSV/SSM reader), :mod:`~orchestrator.fmi` (FMUs and instances),
:mod:`~orchestrator.system`, :mod:`~orchestrator.check`, :mod:`~orchestrator.params` (the flattened, validated
system), :mod:`~orchestrator.stepping` (time grid, signal guard), :mod:`~orchestrator.order` and
:mod:`~orchestrator.master` (algorithms), :mod:`~orchestrator.checkpoint` (a whole simulation's state at one step,
to start runs from), :mod:`~orchestrator.results`; one FMU on its own:
:mod:`~orchestrator.tables` (inputs), :mod:`~orchestrator.runstate` and :mod:`~orchestrator.runner` (the
runner), :mod:`~orchestrator.testing` (the pytest harness); :mod:`~orchestrator.reference` (FMU reference
pages). On top, the Face: the :mod:`~orchestrator.cli` package (``cosim``), which no library module imports.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from .archive import ArchiveLimits
from .checkpoint import Checkpoint, SaveAt, check_supported, declared_acts_from, last_step_before, save_checkpoint
from .errors import (
    CosimError,
    IncompleteResultsError,
    InterruptedRun,
    ResultsWriteError,
    SimulationError,
    SspError,
    StepTimeoutError,
    UsageError,
    ValidationError,
    did_you_mean,
)
from .loader import load_ssp, parameter_layers
from .master import RunInfo, RunOptions, Simulation
from .params import parse_assignment, split_assignment
from .results import read_results
from .stepping import Grid, make_grid
from .system import System

__version__ = "0.1.0"

__all__ = [
    "ArchiveLimits",
    "Checkpoint",
    "CosimError",
    "Grid",
    "IncompleteResultsError",
    "InterruptedRun",
    "RunInfo",
    "RunOptions",
    "ResultsWriteError",
    "SaveAt",
    "SimulationError",
    "Simulation",
    "SspError",
    "StepTimeoutError",
    "System",
    "UsageError",
    "ValidationError",
    "check_supported",
    "declared_acts_from",
    "did_you_mean",
    "load_ssp",
    "last_step_before",
    "make_grid",
    "parameter_layers",
    "parse_assignment",
    "read_results",
    "save_checkpoint",
    "simulate_ssp",
    "split_assignment",
]


def simulate_ssp(
    path: str | Path,
    *,
    start_time: float | None = None,
    stop_time: float | None = None,
    step: float | None = None,
    algorithm: str = "gauss-seidel",
    params: Mapping[str, object] | Sequence[str] | None = None,
    parameter_sets: Sequence = (),
    output: str | Path | None = None,
    variables: Sequence[str] | None = None,
    output_interval: float | None = None,
    order: Sequence[str] | None = None,
    progress=None,
    ssd: str | None = None,
):
    """Load an SSP, run it once, clean up; return the results as a numpy structured array.

    Columns are ``time`` and ``component.variable`` (every output unless ``variables`` gives glob patterns).
    ``params`` and ``parameter_sets`` follow the precedence documented in :mod:`orchestrator.params`.
    """
    options = RunOptions(
        start_time=start_time,
        stop_time=stop_time,
        step=step,
        algorithm=algorithm,
        order=order,
        output_interval=output_interval,
        variables=variables,
        output=Path(output) if output is not None else None,
        progress=progress,
    )
    with load_ssp(path, ssd=ssd, parameter_sets=parameter_sets, params=params) as system:
        with Simulation(system, options, reuse=False) as sim:
            return sim.run()
