"""What the ``cosim`` command shows on the terminal besides its results: log lines and a progress bar."""

from __future__ import annotations

import logging
import re
import sys

FMU_LOGGER = "orchestrator.fmu"  # the FMUs' own messages, "[component] text" (orchestrator.fmi)
PYTHONFMU_GENERIC = "Fatal py exception encountered"  # pythonfmu's line after an FMU's own reason


_PYTHONFMU_PREFIX = re.compile(re.escape(PYTHONFMU_GENERIC) + r": \[\w+\] PyObject_CallMethod (?:unknown error)?\s*")


def tidy_fmu_text(message: str) -> str:
    """``message`` without pythonfmu's wrapper around a Python FMU's exception ("Fatal py exception encountered:
    [exitInitializationMode] PyObject_CallMethod RuntimeError('...')" -> "RuntimeError('...')")."""
    return _PYTHONFMU_PREFIX.sub("", message)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.name.startswith(FMU_LOGGER):
            return msg  # "[component] message" already
        if record.levelno >= logging.ERROR:
            return f"error: {msg}"
        if record.levelno >= logging.WARNING:
            return f"warning: {msg}"
        return msg


class _TerminalHandler(logging.StreamHandler):
    """stderr, except an FMU's error messages: held until the command ends, since the error line that follows a
    failed FMU call repeats the FMU's reason (:meth:`flush_held` drops those it repeats)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)
        self.held: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        if record.name.startswith(FMU_LOGGER) and record.levelno >= logging.ERROR:
            self.held.append(record)
        else:
            super().emit(record)

    def flush_held(self, error: str = "") -> None:
        """Print the held messages, but those ``error`` (the error line about to be printed) already says and,
        when there is an error, pythonfmu's generic "Fatal py exception encountered" lines."""
        held, self.held = self.held, []
        for record in held:
            text = record.getMessage().partition("] ")[2]
            if error and (text in error or text.startswith(PYTHONFMU_GENERIC)):
                continue
            super().emit(record)


class Console:
    """The terminal's logging state while one ``cosim`` command runs (:func:`setup_logging`)."""

    def __init__(self, handler: _TerminalHandler, saved: tuple) -> None:
        self.handler = handler
        self.saved = saved

    def release(self, error: str = "") -> None:
        """Print the FMU error messages held back (see :class:`_TerminalHandler`)."""
        self.handler.flush_held(error)


def setup_logging(quiet: bool, verbose: int) -> Console:
    """Route the orchestrator's log to stderr as ``warning: ...``; returns the state to restore afterwards."""
    handler = _TerminalHandler()
    handler.setFormatter(_Formatter())
    root = logging.getLogger("orchestrator")
    saved = (root.handlers[:], root.propagate, root.level)
    root.handlers[:] = [handler]
    root.propagate = False
    root.setLevel(
        logging.ERROR if quiet else logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    )
    return Console(handler, saved)


def restore_logging(console: Console) -> None:
    """Undo :func:`setup_logging` (``main`` may be called many times in one process, e.g. by tests); messages
    still held are printed first."""
    console.release()
    root = logging.getLogger("orchestrator")
    root.handlers[:], root.propagate = console.saved[0], console.saved[1]
    root.setLevel(console.saved[2])


class Progress:
    """A tqdm bar on stderr, created at the first report (when the number of steps is known)."""

    def __init__(self) -> None:
        self.bar = None

    def update_to(self, k: int, n: int) -> None:
        """``progress(k, n_steps)`` of :class:`~orchestrator.master.RunOptions`: ``k`` of ``n`` steps done."""
        if self.bar is None:
            from tqdm import tqdm  # only on a terminal: not imported by every cosim call

            self.bar = tqdm(total=n, unit="step", file=sys.stderr, leave=False, dynamic_ncols=True)
        self.bar.update(k - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def progress_bar(quiet: bool) -> Progress | None:
    """A bar only on a terminal, and not with --quiet."""
    return None if quiet or not sys.stderr.isatty() else Progress()
