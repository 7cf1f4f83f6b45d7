"""The orchestrator's error family: every problem a user can cause or meet is one of these.

The CLI catches :class:`CosimError`, prints ``error: <message>`` (one line, or one line per problem for a
:class:`ValidationError`) and exits 1; :class:`InterruptedRun` exits 130 (SIGINT) or 143 (SIGTERM).
"""

from __future__ import annotations

import difflib
import signal
from collections.abc import Iterable, Sequence


class CosimError(Exception):
    """Base class of every error the orchestrator raises on purpose."""


class SspError(CosimError, ValueError):
    """The SSP (archive, SSD, SSV, SSM) or an FMU file cannot be read, or asks for something unsupported."""


class UsageError(CosimError, ValueError):
    """A value typed by the user is malformed (e.g. ``--param k`` without ``=VALUE``); the message names the option.

    A :class:`ValueError` too, so that :func:`orchestrator.cli.types.from_parser` turns it into an argparse
    usage error (exit 2) where an option is checked while parsing; raised later, the CLI reports it as any
    :class:`CosimError` (exit 1).
    """


class ValidationError(CosimError):
    """The system is inconsistent; :attr:`problems` lists every problem found, each naming its location.

    Parameters
    ----------
    problems : sequence of str
        One line per problem, e.g. ``"connection plant.theta -> controller.theta: connector 'theta' ..."``.
    context : str
        What was checked (e.g. the SSP path); prefixed to the message.
    """

    def __init__(self, problems: Sequence[str], context: str = ""):
        self.problems = list(problems)
        self.context = context
        n = len(self.problems)
        head = f"{context}: " if context else ""
        if n == 1:
            message = head + self.problems[0]
        else:
            message = head + f"{n} problems:\n  " + "\n  ".join(self.problems)
        super().__init__(message)


class SimulationError(CosimError, RuntimeError):
    """An FMU failed during the run (error, discard, fatal, exception, non-finite output).

    Attributes
    ----------
    component : str
        Flat component name (``system.component``).
    call : str
        FMI function that failed (``fmi2DoStep``, ...) or ``"output check"`` for NaN/Inf values.
    time : float or None
        Simulation time of the failing call [s].
    fmu_message : str
        The last message the FMU logged (empty when it logged nothing).
    variable : str or None
        The offending variable, when one is known (non-finite outputs, rejected parameters).
    """

    def __init__(
        self,
        component: str,
        call: str,
        time: float | None,
        fmu_message: str = "",
        *,
        status: str = "",
        variable: str | None = None,
    ):
        self.component = component
        self.call = call
        self.time = time
        self.fmu_message = fmu_message
        self.status = status
        self.variable = variable
        where = f"{component}.{variable}" if variable else component
        when = f" at t={time:.10g} s" if time is not None else ""
        what = f"{call} returned {status}" if status else call
        text = f"{where}: {what}{when}"
        if fmu_message:
            text += f": {fmu_message}"
        super().__init__(text)


class StepTimeoutError(SimulationError):
    """An FMU call in the step loop did not return within the step time limit (``RunOptions.step_timeout``).

    Attributes
    ----------
    limit : float
        The limit [s of wall time]; the other attributes are :class:`SimulationError`'s (``status`` "timeout").
    """

    def __init__(self, component: str, time: float | None, limit: float, *, call: str = "fmi2DoStep"):
        super().__init__(component, call, time, status="timeout")
        self.limit = limit
        when = f" at t={time:.10g} s" if time is not None else ""
        self.args = (f"{component}: {call} did not return within the step time limit of {limit:g} s{when}",)


class ResultsWriteError(CosimError):
    """The results file could not be written (a full disk, ``ulimit -f``, ``/dev/full``); the run stops.

    The file is cut back to its last complete row. Attributes: ``path``, ``reason`` (the system's words),
    ``last_time`` (time of that row [s], None when only the header is on disk) and ``lost_rows`` (rows
    computed after it, not on disk).
    """

    def __init__(self, path, reason: str, last_time: float | None, lost_rows: int):
        self.path, self.reason, self.last_time, self.lost_rows = path, reason, last_time, lost_rows
        end = f"t={last_time:.10g} s" if last_time is not None else "none (the file holds its header only)"
        super().__init__(
            f"{path}: cannot write results ({reason}); the file ends at its last complete row, {end}; "
            f"{lost_rows} later rows were not written"
        )


class IncompleteResultsError(CosimError):
    """A results file is not a complete run's: it failed, was interrupted, crashed or is still being written.

    ``read_results(path, partial=True)`` reads its rows. Attributes: ``status`` (``failed``, ``interrupted``,
    ``crashed``, ``running``, ``torn``) and ``last_time`` [s] (None when unknown).
    """

    def __init__(self, message: str, *, status: str, last_time: float | None = None, reason: str = ""):
        super().__init__(message)
        self.status = status
        self.last_time = last_time
        self.reason = reason or message  # what is incomplete, without the advice on how to read it


class InterruptedRun(KeyboardInterrupt):
    """The run was stopped by SIGINT or SIGTERM; results up to :attr:`time` are flushed.

    Derives from :class:`KeyboardInterrupt` (not :class:`CosimError`) so that ``except Exception`` in a caller,
    e.g. a campaign that records failed runs and continues, does not swallow a user's Ctrl-C.
    """

    def __init__(self, signum: int, time: float | None = None):
        self.signum = signum
        self.time = time
        name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else str(signum)
        when = f" at t={time:.10g} s" if time is not None else ""
        super().__init__(f"interrupted by {name}{when}")

    @property
    def exit_code(self) -> int:
        """Shell convention: 128 + signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + int(self.signum)


def did_you_mean(name: str, candidates: Iterable[str], *, n: int = 3) -> str:
    """``" (did you mean 'a' or 'b'?)"`` for the candidates closest to ``name``, or ``""`` when none is close.

    The one helper every name lookup uses (``--param``, ``--variables``, ``--scenario``, ``--require``, ...):
    :func:`difflib.get_close_matches` with its default cutoff 0.6, case-insensitively; the suggestions keep the
    candidates' own spelling.
    """
    pool = {c.lower(): c for c in candidates}
    close = difflib.get_close_matches(name.lower(), list(pool), n=n)
    if not close:
        return ""
    quoted = [f"'{pool[c]}'" for c in close]
    listed = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return f" (did you mean {listed}?)"
