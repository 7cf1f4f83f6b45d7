"""The worker side of a campaign: load the SSP once, run one task after another, return a small dict per run.

The same :class:`Runner` serves local worker processes (:mod:`campaigns.executor`) and Dask workers
(:func:`campaigns.cluster.run_cached`: one Runner per worker process, kept in a module global). The FMU
instances are created once and reused through ``fmi2Reset`` (the orchestrator re-creates them after a failed run);
with a checkpoint (:mod:`campaigns.checkpoint`) each run instead starts from its variant's saved prefix, set into
the instances the last run left in step mode.
Metrics are computed here by the campaign's plug-in (:mod:`campaigns.metrics`), so only a dict of floats and a
decimated attitude (a few kB) travel back.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator import Checkpoint, CosimError, RunOptions, Simulation, SimulationError, load_ssp, save_checkpoint

from .checkpoint import CheckpointPlan, group_key
from .metrics import AUTO, choose_plugin, load_plugin

# Kept per run for the envelope plot when the SSP has these outputs (an aircraft's attitude and its commands);
# other SSPs get no envelope.
ATTITUDE = ("plant.phi", "plant.theta", "plant.psi", "command.phi_ref", "command.theta_ref", "command.psi_ref")
_GENERIC = "Fatal py exception encountered"  # pythonfmu's line after any exception in an FMU hook
_CHECKPOINTS_KEPT = 8  # per worker (one per variant; about 1 MB each for 5 s of models.ssp)


@dataclass(frozen=True)
class WorkerConfig:
    """What every worker needs once: the SSP and how each run is made.

    Attributes
    ----------
    ssp : str
        Path of the SSP (on a shared filesystem) when ``ssp_bytes`` is None.
    digest : str
        SHA-256 of the SSP file (the cache key of Dask workers).
    parameter_sets : tuple of str
        Applied at load: ``.ssv`` paths or names inside the SSP, ``scenario:NAME`` for ``--scenario``.
    fixed : tuple of (str, str)
        Values set in every run (text).
    stop_time, step : float, optional
        Time grid [s] (``None``: the SSP's).
    timeout : float, optional
        Wall-clock limit per run [s], checked about 200 times per run.
    series_dir : str, optional
        Folder for each run's full time series (``<run_id>.csv``).
    envelope_interval : float, optional
        Interval [s] of the attitude returned for the envelope plot.
    recycle_after : int
        Failed runs after which a local worker is replaced: FMI forbids any call to an instance after fmi2Fatal,
        so the orchestrator abandons such instances (about 0.5 MB per failed run of models.ssp, measured).
    ssp_bytes : bytes, optional
        The SSP itself, sent to workers that do not share a filesystem (Dask).
    metrics : str
        The metrics plug-in (:func:`campaigns.metrics.load_plugin` name; ``auto``: chosen for the loaded SSP).
    checkpoint : CheckpointPlan, optional
        Start every run from its variant's checkpoint (:mod:`campaigns.checkpoint`); None: from t0.
    """

    ssp: str
    digest: str
    parameter_sets: tuple[str, ...] = ()
    fixed: tuple[tuple[str, str], ...] = ()
    stop_time: float | None = None
    step: float | None = None
    timeout: float | None = None
    series_dir: str | None = None
    envelope_interval: float | None = 0.02
    recycle_after: int = 200
    ssp_bytes: bytes | None = field(default=None, repr=False)
    metrics: str = AUTO
    checkpoint: CheckpointPlan | None = None

    def key(self) -> tuple:
        """Everything that makes two configurations need different Runners."""
        return (
            self.digest,
            self.parameter_sets,
            self.fixed,
            self.stop_time,
            self.step,
            self.timeout,
            self.series_dir,
            self.envelope_interval,
            self.ssp if self.ssp_bytes is None else None,
            self.metrics,
            self.checkpoint,
        )


@dataclass(frozen=True)
class RunTask:
    """One run to make: ``params`` holds the sampled and variant values (fixed ones are in the config)."""

    run_id: int
    params: dict


class RunTimeout(Exception):
    """A run went over its wall-clock limit (raised from the orchestrator's progress callback)."""


def result(run_id: int, status: str, error: str = "", **extra) -> dict:
    """The dict a worker returns: ``run_id, status, error, metrics, attitude, wall_time, cpu_time, worker``."""
    out = {"run_id": run_id, "status": status, "error": error, "metrics": {}, "attitude": None}
    out.update(wall_time=extra.pop("wall_time", 0.0), worker=extra.pop("worker", ""), **extra)
    return out


def one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class _LogCapture(logging.Handler):
    """Keeps the warnings and errors of the orchestrator (and the FMUs' messages) of the current run."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        if len(self.records) < 200:  # an FMU warning at every step must not grow a long run's memory
            self.records.append(record)

    def fmu_messages(self, component: str) -> list[str]:
        """Messages the FMU of ``component`` logged at warning level or above, in order."""
        out = []
        for r in self.records:
            if r.name == "orchestrator.fmu" and isinstance(r.args, tuple) and len(r.args) == 2:
                name, text = r.args
                if name == component:
                    out.append(str(text))
        return out


class Runner:
    """A loaded SSP and a :class:`~orchestrator.Simulation` that runs one task after another."""

    def __init__(self, config: WorkerConfig, tmp_root: str | None = None):
        self.config = config
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        self.capture = _LogCapture()
        logger = logging.getLogger("orchestrator")
        logger.handlers[:] = [self.capture]  # in a worker nobody reads stderr: messages go into the table
        logger.propagate = False
        logger.setLevel(logging.WARNING)
        self._tmp = None
        path = config.ssp
        if config.ssp_bytes is not None:
            self._tmp = tempfile.mkdtemp(prefix="cosim-campaign-", dir=tmp_root)
            path = os.path.join(self._tmp, "campaign.ssp")
            Path(path).write_bytes(config.ssp_bytes)
        try:
            self.system = load_ssp(path, parameter_sets=load_sets(config.parameter_sets))
        except BaseException:
            self._remove_tmp()
            raise
        try:
            self.plugin = load_plugin(choose_plugin(config.metrics, set(self.system.variable_names())))
        except BaseException:
            self.system.close()
            self._remove_tmp()
            raise
        self.options = RunOptions(
            stop_time=config.stop_time, step=config.step, variables=self.plugin.required_variables, handle_signals=False
        )
        self.sim = Simulation(self.system, self.options)
        self.failed_runs = 0
        self.components = sorted((c.name for c in self.system.components), key=len, reverse=True)
        self.checkpoints: dict[tuple, Checkpoint] = {}  # group_key -> its checkpoint, saved on first use

    def close(self) -> None:
        self.sim.close()
        self.system.close()
        self._remove_tmp()

    def _remove_tmp(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def run(self, task: RunTask) -> dict:
        """Run one task; never raises for a failing run (the failure is the result)."""
        t0, c0 = time.perf_counter(), time.process_time()
        self.capture.records.clear()
        try:
            out = self._run(task)
        except Exception as exc:  # the worker boundary: a bug met by one run must not end the campaign
            out = result(task.run_id, "failed", f"internal error: {type(exc).__name__}: {one_line(exc)}")
        out["wall_time"] = time.perf_counter() - t0
        out["cpu_time"] = time.process_time() - c0  # below wall_time when other processes share the core
        out["worker"] = self.worker
        self.failed_runs += out["status"] == "failed"
        return out

    def _run(self, task: RunTask) -> dict:
        cfg = self.config
        series = Path(cfg.series_dir) / f"{task.run_id:06d}.csv" if cfg.series_dir else None
        params = {**dict(cfg.fixed), **task.params}
        variables = None if series else self.options.variables
        try:
            cp = self._checkpoint(params, variables)
            data = self.sim.run(
                params=params, output=series, variables=variables, progress=_deadline(cfg.timeout), checkpoint=cp
            )
        except RunTimeout as exc:
            return result(task.run_id, "timeout", str(exc))
        except SimulationError as exc:  # status "timeout": the orchestrator's own step time limit
            return result(task.run_id, "timeout" if exc.status == "timeout" else "failed", self._explain(exc))
        except CosimError as exc:
            return result(task.run_id, "failed", one_line(exc))
        try:
            metrics = self.metrics(data, params)
        except (KeyError, ValueError, ArithmeticError) as exc:
            return result(task.run_id, "failed", f"metrics: {one_line(exc)}")
        return result(task.run_id, "ok", metrics=metrics, attitude=self._attitude(data))

    def _checkpoint(self, params: dict, variables) -> Checkpoint | None:
        """The checkpoint this run starts from (saved now if it is the first of its group), or None."""
        plan = self.config.checkpoint
        if plan is None:
            return None
        key = group_key(params, plan)
        cp = self.checkpoints.get(key)
        if cp is None:
            base = {k: v for k, v in params.items() if k not in plan.late}
            cp = save_checkpoint(
                self.sim, plan.time, params=base, trusted=plan.trusted, variables=variables,
                progress=_deadline(self.config.timeout),
            )  # fmt: skip
            if len(self.checkpoints) >= _CHECKPOINTS_KEPT:
                self.checkpoints.pop(next(iter(self.checkpoints)))
            self.checkpoints[key] = cp
        return cp

    def _explain(self, exc: SimulationError) -> str:
        """The error, with the FMU's own first complaint rather than pythonfmu's generic 'Fatal py exception'.

        The orchestrator already prefers the FMU's reason; this covers an error whose only message is the
        generic line while the FMU logged its reason (at warning level or above) earlier in the run.
        """
        text, message = one_line(exc), exc.fmu_message
        if message and not message.startswith(_GENERIC):
            return text
        said = [m for m in self.capture.fmu_messages(exc.component) if m and not m.startswith(_GENERIC)]
        if not said:
            return text
        if not message:
            return f"{text}: {said[0]}"
        return f"{text[: -len(message) - 2]}: {said[0]}" if text.endswith(message) else text

    # -- metrics

    def effective(self, params: dict) -> dict[tuple[str, str], object]:
        """``(component, variable) -> value`` of this run: the SSP's values overlaid with ``params``."""
        values: dict[tuple[str, str], object] = {k: a.value for k, a in self.system.parameters.items()}
        for name, v in params.items():
            comp = next((c for c in self.components if name.startswith(c + ".")), None)
            if comp is not None:
                values[(comp, name[len(comp) + 1 :])] = v
        return values

    def metrics(self, data: np.ndarray, params: dict) -> dict[str, float]:
        """The plug-in's metrics of one run, given the run's effective parameter values (:meth:`effective`)."""
        return {k: float(v) for k, v in self.plugin.compute(data, self.effective(params)).items()}

    def _attitude(self, data: np.ndarray) -> np.ndarray | None:
        """``time`` and the columns of :data:`ATTITUDE` every ``envelope_interval``, shape (7, m), float32."""
        interval = self.config.envelope_interval
        names = data.dtype.names or ()
        if not interval or len(data) < 2 or any(c not in names for c in ATTITUDE):
            return None
        t = data["time"]
        every = max(1, round(interval / float(t[1] - t[0])))
        rows = np.vstack([t, *(data[c] for c in ATTITUDE)])[:, ::every]
        return rows.astype(np.float32)


def _deadline(limit: float | None):
    """A progress callback that raises :class:`RunTimeout` once ``limit`` seconds have passed."""
    if not limit:
        return None
    start = time.perf_counter()

    def check(k: int, n: int) -> None:
        elapsed = time.perf_counter() - start
        if elapsed > limit:
            raise RunTimeout(f"timeout: over {limit:g} s wall clock (stopped at step {k} of {n})")

    return check


def load_sets(sets: tuple[str, ...]) -> list:
    """Stored ``scenario:NAME`` entries back as the loader's ``("scenario", NAME)``."""
    return [("scenario", s[len("scenario:") :]) if s.startswith("scenario:") else s for s in sets]
