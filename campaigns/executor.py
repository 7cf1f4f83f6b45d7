"""Executors: where the runs of a campaign happen. Both yield one result dict per task, in completion order.

* :class:`LocalExecutor` (default): ``jobs`` worker processes on this machine (``spawn``), each loading the SSP once
  (a :class:`~campaigns.worker.Runner`) and running one task at a time. The parent knows which task each
  worker holds and since when, so a worker that dies (an FMU taking the process down) or stops answering (a run
  hung inside one FMU call, past the hard timeout) is killed and replaced, and only that run is lost: it is
  reported as ``failed`` or ``timeout``.
  Workers put their temporary files (the unpacked SSP) in one scratch folder that the parent removes at the end,
  so that a killed worker leaves nothing behind.
  A plain :meth:`~LocalExecutor.map` starts its workers and stops them at its end. Inside a *session*
  (``with executor:``, or :meth:`~LocalExecutor.open` and :meth:`~LocalExecutor.close`) the workers outlive each
  ``map`` for the same :class:`~campaigns.worker.WorkerConfig`: their loaded SSP, FMU instances and checkpoints
  serve every batch, so a caller mapping many small batches (the worst-case search: one per generation) pays the
  start-up once. A ``map`` that ends early (Ctrl-C, an error, its consumer stopping) stops every worker as
  before; the next one starts fresh.
* :class:`~campaigns.cluster.DaskExecutor`: the same tasks on a Dask distributed cluster. Which of the two runs a
  campaign is :func:`campaigns.run.make_executor`'s choice: this module does not know Dask (no import cycle).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
import tempfile
import time
from collections import deque
from collections.abc import Iterator, Sequence
from multiprocessing.connection import wait

from .errors import CampaignError
from .worker import Runner, RunTask, WorkerConfig, one_line, result

_INIT_FAILURES = 3  # worker processes dying while loading the SSP before the campaign gives up


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def hard_timeout(timeout: float | None) -> float | None:
    """When the parent kills a silent worker: the cooperative ``timeout`` plus ``max(10 s, timeout / 2)``."""
    return None if not timeout else timeout + max(10.0, 0.5 * timeout)


# ------------------------------------------------------------------------------------- local workers


def _worker_main(conn, config: WorkerConfig, scratch: str) -> None:
    """Body of a local worker process: load once, then answer tasks until told to stop or orphaned."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C belongs to the parent, which stops its workers
    tempfile.tempdir = scratch
    try:
        runner = Runner(config)
    except Exception as exc:  # process boundary: the parent reports it
        conn.send(("init_error", one_line(exc)))
        return
    try:
        conn.send(("ready", runner.worker))
        while True:
            task = conn.recv()
            if task is None:
                break
            out = runner.run(task)
            if runner.failed_runs >= config.recycle_after:
                conn.send(("last", out))  # the parent gives it nothing more and starts a fresh worker
                break
            conn.send(("result", out))
    except (EOFError, OSError):
        pass  # the parent is gone: nothing to report to
    finally:
        runner.close()


class _Worker:
    def __init__(self, ctx, config: WorkerConfig, scratch: str):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child, config, scratch), daemon=True, name="cosim-campaign")
        self.proc.start()
        child.close()
        self.ready = False
        self.retiring = False
        self.task: RunTask | None = None
        self.started = 0.0

    def give(self, task: RunTask) -> None:
        self.task, self.started = task, time.monotonic()
        try:
            self.conn.send(task)
        except OSError:
            pass  # it died: the sentinel tells the loop

    def stop(self) -> None:
        """An idle worker exits when told; a busy one (the campaign was interrupted) is killed at once."""
        if self.task is not None:
            self.proc.kill()
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.proc.join(timeout=2.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(timeout=2.0)
        self.conn.close()

    def describe_exit(self) -> str:
        code = self.proc.exitcode
        if code is not None and code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"


class _Pool:
    """The worker processes of one :class:`WorkerConfig` and the scratch folder they share."""

    def __init__(self, config: WorkerConfig):
        self.ctx = mp.get_context("spawn")  # no fork of a parent holding threads (tqdm, logging) and ctypes state
        self.config = config
        self.scratch = tempfile.mkdtemp(prefix="cosim-campaign-")
        self.workers: list[_Worker] = []

    def grow(self, n: int) -> None:
        """Start workers until there are ``n``."""
        while len(self.workers) < n:
            self.workers.append(_Worker(self.ctx, self.config, self.scratch))

    def replace(self, i: int) -> None:
        self.workers[i].stop()
        self.workers[i] = _Worker(self.ctx, self.config, self.scratch)

    def close(self) -> None:
        for w in self.workers:
            w.stop()
        self.workers.clear()
        shutil.rmtree(self.scratch, ignore_errors=True)


class LocalExecutor:
    """``jobs`` local worker processes (see the module docstring); a context manager keeps them across ``map``."""

    def __init__(self, jobs: int | None = None):
        self.jobs = max(1, jobs or default_jobs())
        self.label = f"{self.jobs} local worker{'s' if self.jobs > 1 else ''}"
        self._session = False
        self._mapping = False  # a map of the session is running
        self._pool: _Pool | None = None

    def open(self) -> LocalExecutor:
        """Start a session: workers started by ``map`` stay alive until :meth:`close` (started lazily)."""
        self._session = True
        return self

    def close(self) -> None:
        """End the session: stop the workers, remove their scratch folder."""
        self._session = False
        self._discard()

    def __enter__(self) -> LocalExecutor:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _discard(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.close()

    def _session_pool(self, config: WorkerConfig) -> _Pool:
        """The session's pool, made anew for another ``config``."""
        if self._pool is not None and self._pool.config != config:
            self._discard()  # another configuration needs other Runners
        if self._pool is None:
            self._pool = _Pool(config)
        return self._pool

    def map(self, config: WorkerConfig, tasks: Sequence[RunTask]) -> Iterator[dict]:
        """Run ``tasks``; yield one result dict per task in completion order."""
        pending = deque(tasks)
        if not pending:
            return
        shared = self._session and not self._mapping  # a map inside another one's loop gets workers of its own
        pool = self._session_pool(config) if shared else _Pool(config)
        self._mapping |= shared
        answered = False
        try:
            pool.grow(min(self.jobs, len(pending)))
            yield from self._loop(pool, pending)
            answered = True
        finally:
            if not shared:
                pool.close()
            else:
                self._mapping = False
                if not answered:  # busy workers would answer runs nobody waits for: start afresh next time
                    self._discard()

    def _loop(self, pool: _Pool, pending: deque) -> Iterator[dict]:
        """Hand out tasks, collect results, replace dead or silent workers, until every task is answered."""
        config, workers = pool.config, pool.workers
        limit = hard_timeout(config.timeout)
        init_failures = 0
        while pending or any(w.task is not None for w in workers):
            for w in workers:
                # is_alive: a worker that died idle (between two maps of a session) must not be handed a run
                if w.ready and not w.retiring and w.task is None and pending and w.proc.is_alive():
                    w.give(pending.popleft())
            ready = set(wait([w.conn for w in workers] + [w.proc.sentinel for w in workers], timeout=1.0))
            for i, w in enumerate(workers):
                out, dead = self._service(w, ready)
                yield from out
                if not dead and w.task is not None and limit and time.monotonic() - w.started > limit:
                    w.proc.kill()
                    w.proc.join()
                    yield result(w.task.run_id, "timeout", f"timeout: no answer after {limit:g} s; worker killed")
                    w.task, dead = None, True
                if not dead:
                    continue
                init_failures += not w.ready
                if init_failures >= _INIT_FAILURES:
                    raise CampaignError(f"worker processes die while loading {config.ssp} ({w.describe_exit()})")
                pool.replace(i)

    @staticmethod
    def _service(w: _Worker, ready: set) -> tuple[list[dict], bool]:
        """Read what ``w`` sent; return the results and whether it is dead (its run reported as failed)."""
        out: list[dict] = []
        dead = False
        try:
            while w.conn in ready and w.conn.poll():
                kind, payload = w.conn.recv()
                if kind == "ready":
                    w.ready = True
                elif kind in ("result", "last"):
                    w.task = None
                    w.retiring = kind == "last"
                    out.append(payload)
                elif kind == "init_error":
                    raise CampaignError(f"a worker could not load the SSP: {payload}")
        except (EOFError, OSError):
            dead = True
        if not dead and w.proc.sentinel in ready:
            w.proc.join(timeout=1.0)
            dead = not w.proc.is_alive()
        if dead and w.task is not None:
            out.append(result(w.task.run_id, "failed", f"worker process {w.describe_exit()} during this run"))
            w.task = None
        return out, dead
