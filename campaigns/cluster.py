"""Campaigns on a Dask distributed cluster (optional extra ``cluster``: ``pip install 'ifntsm-cosim[cluster]'``).

``scheduler="local"`` starts a LocalCluster of ``jobs`` worker processes with one thread each (FMU instances are
used from one thread); any other value is a scheduler address (``tcp://host:8786``). The SSP is read by the client
and sent to every worker once (``client.scatter(..., broadcast=True)``), so workers need no shared filesystem for
it; they do need this project installed (same version) to import :mod:`campaigns.worker` and the metrics plug-in.
``--series`` files are written by the workers under the campaign folder's absolute path: that one needs a shared
filesystem.

Each worker process keeps one :class:`~campaigns.worker.Runner` (the SSP loaded, FMU instances reused) in
a module global, keyed by the configuration; a worker plugin closes it when the worker shuts down. Timeouts are
the Runner's cooperative ones (checked between steps); a run hung inside one FMU call holds its worker.

A plain :meth:`DaskExecutor.map` connects (starts the LocalCluster), scatters the SSP and disconnects at its end.
Inside a session (``with executor:``, as :class:`~campaigns.executor.LocalExecutor`) the client, the cluster and
the scattered configuration outlive each ``map`` (so do the workers' Runners and checkpoints); the SSP is scattered
again only for another configuration or after a worker died (its copy may be gone). A ``map`` that ends early
cancels its runs and disconnects, as before.
"""

from __future__ import annotations

import contextlib
import logging
import shutil
import signal
import tempfile
import threading
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import dask
from distributed import Client, KilledWorker, LocalCluster, WorkerPlugin, as_completed, get_worker

from .errors import CampaignError
from .executor import default_jobs
from .worker import Runner, RunTask, WorkerConfig, one_line, result

_CACHED: dict[tuple, Runner] = {}
# A worker started with several threads would run two tasks on one Runner at once: serialize them (the FMUs'
# Python code holds the GIL anyway, so threads would not run in parallel); start workers with --nthreads 1.
_LOCK = threading.Lock()
_DIED = "Dask worker died during this run"


def close_cached() -> None:
    """Close this process's Runner (FMU instances, unpacked SSP)."""
    for runner in _CACHED.values():
        runner.close()
    _CACHED.clear()


class CloseRunners(WorkerPlugin):
    """Closes the worker's cached Runner when the worker shuts down."""

    idempotent = True
    name = "cosim-campaign-runners"

    def teardown(self, worker) -> None:
        with _LOCK:
            close_cached()


def run_cached(config: WorkerConfig, task: RunTask) -> dict:
    """The Dask task: run ``task`` with this worker's Runner for ``config`` (loaded on first use).

    A Runner that cannot load returns ``{"init_error": message}``: the client stops the campaign instead of
    recording every run as failed for the same reason.
    """
    key = config.key()
    with _LOCK:
        runner = _CACHED.get(key)
        if runner is None:
            close_cached()
            scratch = get_worker().local_directory
            tempfile.tempdir = scratch  # unpacked SSPs go under the worker's scratch space, removed with it
            try:
                runner = _CACHED[key] = Runner(config, tmp_root=scratch)
            except Exception as exc:  # task boundary: reported to the client, which stops the campaign
                return {"run_id": task.run_id, "init_error": one_line(exc)}
        return runner.run(task)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while the LocalCluster starts its processes (they keep it ignored: a Ctrl-C at the terminal
    reaches the whole process group, and workers interrupted mid-task printed tracebacks and left their folders)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class DaskExecutor:
    """Runs a campaign's tasks on Dask (see the module docstring); yields results in completion order."""

    def __init__(self, scheduler: str, jobs: int | None = None):
        if scheduler != "local" and "://" not in scheduler:
            raise CampaignError(f"--scheduler '{scheduler}': give 'local' or an address such as tcp://host:8786")
        self.scheduler = scheduler
        self.jobs = max(1, jobs or default_jobs())
        self.label = f"Dask LocalCluster ({self.jobs} workers)" if scheduler == "local" else f"Dask at {scheduler}"
        self._session = False
        self._client = self._cluster = self._scratch = None
        self._scattered: tuple | None = None  # (the WorkerConfig, the future of its upload on the workers)

    def _connect(self, scratch: str):
        if self.scheduler == "local":
            try:  # workers inherit an ignored SIGINT: a Ctrl-C stops the client, which stops them cleanly
                with _sigint_ignored(), dask.config.set({"temporary-directory": scratch}):
                    cluster = LocalCluster(
                        n_workers=self.jobs,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                        silence_logs=logging.ERROR,
                        local_directory=scratch,
                    )
            except (RuntimeError, OSError) as exc:  # e.g. a worker process that cannot import this project
                raise CampaignError(f"could not start a Dask LocalCluster: {one_line(exc)}") from None
            return Client(cluster), cluster
        try:
            return Client(self.scheduler, timeout=30), None
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {self.scheduler}: {one_line(exc)}") from None

    def open(self) -> DaskExecutor:
        """Start a session: the first ``map`` connects, the connection lasts until :meth:`close`."""
        self._session = True
        return self

    def close(self) -> None:
        """End the session: close the client and the LocalCluster, remove the scratch folder."""
        self._session = False
        self._disconnect()

    def __enter__(self) -> DaskExecutor:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _disconnect(self) -> None:
        client, cluster, scratch = self._client, self._cluster, self._scratch
        self._client = self._cluster = self._scratch = None
        self._scattered = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)

    def _scatter(self, config: WorkerConfig):
        """``(client, future of the configuration on every worker)``, connecting and scattering when needed."""
        if self._client is None:
            self._scratch = tempfile.mkdtemp(prefix="cosim-dask-")
            self._client, self._cluster = self._connect(self._scratch)
            self._client.register_plugin(CloseRunners())
        if self._scattered is None or self._scattered[0] != config:
            path = Path(config.ssp)
            upload = replace(config, ssp_bytes=path.read_bytes()) if path.is_file() else config
            [cfg] = self._client.scatter([upload], broadcast=True)
            self._scattered = (config, cfg)
        return self._client, self._scattered[1]

    def map(self, config: WorkerConfig, tasks: Sequence[RunTask]) -> Iterator[dict]:
        """Run ``tasks``; yield one result dict per task in completion order."""
        if not tasks:
            return
        futures: dict = {}
        answered = False
        try:
            client, cfg = self._scatter(config)
            token = uuid.uuid4().hex[:8]
            for t in tasks:
                futures[client.submit(run_cached, cfg, t, key=f"cosim-run-{token}-{t.run_id}", pure=False)] = t
            for fut in as_completed(list(futures)):
                out = self._outcome(fut, futures.pop(fut))
                if out["status"] == "failed" and out["error"].startswith(_DIED):
                    self._scattered = None  # the dead worker's copy of the SSP may have been the only one
                yield out
            answered = True
        finally:
            if futures and self._client is not None:
                self._client.cancel(list(futures))
            if not self._session or not answered:
                self._disconnect()

    @staticmethod
    def _outcome(fut, task: RunTask) -> dict:
        try:
            out = fut.result()
        except KilledWorker as exc:
            return result(task.run_id, "failed", f"{_DIED}: {one_line(exc)}")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"lost the Dask cluster: {one_line(exc)}; continue with --resume") from None
        if "init_error" in out:
            raise CampaignError(f"a Dask worker could not load the SSP: {out['init_error']}")
        return out
