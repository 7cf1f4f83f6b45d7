"""The supervisor: ``cosim run`` / ``cosim simulate`` as a parent process, the simulation in a forked child.

An FMU runs native and Python code inside the process that loads it; if it segfaults, aborts, calls
``os._exit`` or is killed, that process ends at once, without a word, an end status or a clean temporary
folder. So the CLI forks (``os.fork``: the child inherits the imported modules and the parsed command line, about
1 ms; a fresh interpreter would cost 0.3-0.5 s) and the child *is* the run: it runs the command exactly as an
unsupervised ``cosim`` would and ends with its exit code. The parent only waits:

* **the child tells the parent where it is** through a small shared-memory :class:`RunRecord` (an anonymous
  ``mmap`` shared across the fork): the phase (loading, initializing, stepping, done), the step counter ``k``
  and the index of the component being called, written by the master's loop as plain stores (one per step and
  one per FMU per step; no system call, no message);
* **a child that dies** (a signal, or an exit without reaching the end of the command) is reported in one line,
  ``error: component 'X' crashed (SIGSEGV) during the step from t=0.5 s ...``; the results file is cut back to
  whole rows and its status file set to ``crashed`` (:func:`~orchestrator.results.finish_crashed`); exit 1;
* **SIGINT/SIGTERM** sent to the parent are passed to the child once (it stops at the end of the step, writes
  its results and says so, exit 130/143); if it has not ended ``grace`` s later (a step that never returns), it
  is killed, the results file closed as ``interrupted`` and the same exit code returned. A second signal kills
  it at once. The child runs in its own process group, so a Ctrl-C at the terminal reaches it only through the
  parent (once);
* **the temporary folder** (``$COSIM_TMPDIR`` of the child, under :func:`~orchestrator.archive.temp_root`) is
  the parent's: removed whatever happened to the child. If the parent itself is killed, the child gets SIGTERM
  (Linux ``PR_SET_PDEATHSIG``) and cleans up as on any interrupt.

This is isolation of the *run* from the CLI, not a sandbox: the FMU still runs with the user's rights.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import mmap
import os
import select
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from . import archive, results
from .errors import CosimError

ENV_DISABLE = "COSIM_NO_SUPERVISOR"  # "1": run in the CLI's own process (debugging)
GRACE = 5.0  # s a signalled run gets to stop on its own before it is killed
ENV_GRACE = "COSIM_STOP_GRACE"  # overrides GRACE [s]

# phases written by the child into the record
STARTING, LOADING, INITIALIZING, STEPPING, FINISHING, DONE = range(6)
_PHASE_WORDS = {
    STARTING: "while starting",
    LOADING: "while loading the FMUs",
    INITIALIZING: "during initialization",
    FINISHING: "after the last step",
    DONE: "after the run",
}
# int64 slots of the record
K, UNIT, PHASE, CODE, N_STEPS = range(5)
_INTS = 8
_DOUBLES_AT = _INTS * 8  # t0, h: two doubles after the ints
_TEXT_AT = _DOUBLES_AT + 16
_SIZE = 1 << 16


class RunRecord:
    """What the child writes and the parent reads: phase, step, component, grid, names, results path.

    ``ints`` is an int64 memoryview (slots ``K``, ``UNIT``, ``PHASE``, ``CODE``, ``N_STEPS``); the master writes
    ``ints[K] = k`` per step and ``ints[UNIT] = i`` per FMU call (plain stores into shared memory).
    """

    def __init__(self) -> None:
        self._map = mmap.mmap(-1, _SIZE)  # anonymous and MAP_SHARED: the forked child writes, the parent reads
        self.ints = memoryview(self._map)[:_DOUBLES_AT].cast("q")
        self.doubles = memoryview(self._map)[_DOUBLES_AT:_TEXT_AT].cast("d")
        self.ints[UNIT] = -1
        self.ints[CODE] = -1
        self._names: list[str] = []

    def begin_run(self, names: Sequence[str], t0: float, h: float, n_steps: int, output: Path | None) -> None:
        """A run starts: its components (in calling order), grid and results file (child side)."""
        self._names = list(names)
        text = json.dumps({"names": self._names, "output": str(output) if output else None}).encode()
        text = text[: _SIZE - _TEXT_AT - 8]
        self._map[_TEXT_AT : _TEXT_AT + 8] = len(text).to_bytes(8, "little")
        self._map[_TEXT_AT + 8 : _TEXT_AT + 8 + len(text)] = text
        self.doubles[0], self.doubles[1] = t0, h
        self.ints[N_STEPS], self.ints[K], self.ints[UNIT] = n_steps, 0, -1

    def phase(self, phase: int, unit: int = -1) -> None:
        self.ints[PHASE], self.ints[UNIT] = phase, unit

    def phase_of(self, phase: int, component: str) -> None:
        """The phase, naming the component it is about (one of the run's names)."""
        self.phase(phase, self._names.index(component) if component in self._names else -1)

    def done(self, code: int) -> None:
        """The child ends on purpose with ``code``, having reported why (child side)."""
        self.ints[CODE], self.ints[PHASE] = code, DONE

    def info(self) -> dict:
        """The last run's names and output (parent side); empty when no run began."""
        n = int.from_bytes(self._map[_TEXT_AT : _TEXT_AT + 8], "little")
        if not 0 < n <= _SIZE - _TEXT_AT - 8:
            return {}
        try:
            return json.loads(self._map[_TEXT_AT + 8 : _TEXT_AT + 8 + n].decode())
        except ValueError:
            return {}

    def where(self) -> tuple[str | None, str]:
        """``(component or None, "during the step from t=... s" / "during initialization" / ...)``."""
        info = self.info()
        names = info.get("names") or []
        unit, phase = self.ints[UNIT], self.ints[PHASE]
        component = names[unit] if 0 <= unit < len(names) else None
        if phase == STEPPING:
            t = self.doubles[0] + self.ints[K] * self.doubles[1]
            return component, f"during the step from t={t:.10g} s"
        return component, _PHASE_WORDS.get(phase, "while starting")


_RECORD: RunRecord | None = None  # set in the supervised child only


def record() -> RunRecord | None:
    """The shared record when this process is a supervised child, else None (the master's hook)."""
    return _RECORD


def wanted(args, argv: Sequence[str] | None) -> bool:
    """Supervise this command? Only for the process's own command line (``main()`` without ``argv``), for
    commands that ask for it (``set_defaults(supervised=True)``), where ``fork`` exists, unless disabled."""
    return (
        argv is None
        and bool(getattr(args, "supervised", False))
        and hasattr(os, "fork")
        and os.environ.get(ENV_DISABLE, "") not in ("1", "true", "yes")
    )


def _grace() -> float:
    try:
        value = float(os.environ.get(ENV_GRACE, GRACE))
    except ValueError:
        return GRACE
    return value if 0.0 < value < 1e6 else GRACE


def supervise(run: Callable[[], int], *, grace: float | None = None) -> int:
    """Run ``run()`` (a CLI command, returning its exit code) in a forked child; return the exit code to use.

    ``grace`` [s]: how long a signalled child may take to stop (default ``$COSIM_STOP_GRACE`` or 5 s).
    """
    global _RECORD
    grace = _grace() if grace is None else grace
    try:
        root = Path(tempfile.mkdtemp(prefix=archive.TEMP_PREFIX + "run-", dir=archive.temp_root()))
    except (OSError, CosimError) as exc:
        print(f"error: cannot create the temporary folder: {exc}", file=sys.stderr)
        return 1
    rec = RunRecord()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()  # or the child would write the parent's buffered text again
    stops = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stops)  # until the parent's handlers are in place
    try:
        pid = os.fork()
    except OSError as exc:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)
        shutil.rmtree(root, ignore_errors=True)
        print(f"error: cannot start the run's process ({exc.strerror})", file=sys.stderr)
        return 1
    if pid == 0:  # the child: the run itself
        _RECORD = rec
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)
        _child(run, root)
    try:
        return _Parent(pid, rec, grace).wait(stops)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _child(run: Callable[[], int], root: Path) -> None:
    """The run, in the child: its own process group, the parent's temporary folder, exit with its code."""
    code = 1
    try:
        os.setpgid(0, 0)  # terminal signals reach the parent only; it passes them on once
        _die_with_parent()
        os.environ[archive.TEMP_ENV] = str(root)
        code = run()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException as exc:  # the command's own handler prints errors; this is the last line of defence
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        if _RECORD is not None:
            _RECORD.done(code)
        os._exit(code)  # not the parent's atexit handlers: they belong to the parent


def _die_with_parent() -> None:
    """Linux: SIGTERM to this process when the parent dies (it then stops and cleans up as on an interrupt)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class _Parent:
    """Waits for the child; passes on SIGINT/SIGTERM; kills it after the grace period; reports how it ended."""

    def __init__(self, pid: int, rec: RunRecord, grace: float):
        self.pid, self.rec, self.grace = pid, rec, grace
        self.signum: int | None = None
        self.deadline: float | None = None
        self.killed = False

    def _on_signal(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            self.deadline = time.monotonic() + self.grace
            self._send(signum)
        else:  # a second signal: no more waiting
            self._kill()

    def _send(self, signum: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signum)

    def _kill(self) -> None:
        self.killed = True
        self._send(signal.SIGKILL)

    def wait(self, stops: set) -> int:
        old = {s: signal.signal(s, self._on_signal) for s in stops}
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)
        try:
            status = self._wait_status()
        finally:
            for s, h in old.items():
                signal.signal(s, h)
        return self._report(status)

    def _wait_status(self) -> int:
        fd = _pidfd(self.pid)
        try:
            while True:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
                if pid == self.pid:
                    return status
                if self.deadline is not None and time.monotonic() >= self.deadline and not self.killed:
                    self._kill()
                if fd is not None:
                    select.select([fd], [], [], 0.1)  # wakes when the child ends (or a signal arrives)
                else:
                    time.sleep(0.02)
        finally:
            if fd is not None:
                os.close(fd)

    def _report(self, status: int) -> int:
        """Exit code for the child's end; the error/interrupted line when the child could not say it itself."""
        rec = self.rec
        if os.WIFEXITED(status) and rec.ints[PHASE] == DONE:
            return os.WEXITSTATUS(status)  # the command ended and reported itself
        component, when = rec.where()
        output = rec.info().get("output")
        if self.killed and self.signum is not None:
            name = signal.Signals(self.signum).name
            what = f"interrupted by {name} {when.replace('during the step', 'in the step')}"
            tail = f"the run did not stop within {self.grace:g} s and was ended"
            if component:
                tail += f" (in component '{component}')"
            rows, last = results.finish_crashed(output, f"{what}; {tail}", "interrupted") if output else (0, None)
            print(f"interrupted: {what}; {tail}{_kept(output, rows, last)}", file=sys.stderr)
            return 128 + self.signum
        if os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            how = f"crashed ({signal.Signals(sig).name if sig in signal.Signals._value2member_map_ else sig})"
        else:
            how = f"exited (code {os.WEXITSTATUS(status)}) without finishing the run"
        who = f"component '{component}'" if component else "the run's process"
        message = f"{who} {how} {when}"
        rows, last = results.finish_crashed(output, message, "crashed") if output else (0, None)
        print(f"error: {message}; nothing was freed or finalized{_kept(output, rows, last)}", file=sys.stderr)
        return 1


def _kept(output: str | None, rows: int, last: float | None) -> str:
    if not output:
        return ""
    if not rows:
        return f"; no rows reached {output}"
    return f"; {rows} rows up to t={last:.10g} s kept in {output}" if last is not None else f"; rows in {output}"


def _pidfd(pid: int) -> int | None:
    try:
        return os.pidfd_open(pid)
    except (AttributeError, OSError):
        return None
