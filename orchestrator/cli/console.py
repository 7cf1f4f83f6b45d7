"""What the ``cosim`` command shows on the terminal besides its results: log lines and a progress bar."""

from __future__ import annotations

import logging
import sys


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.name.startswith("orchestrator.fmu"):
            return msg  # "[component] message" already
        if record.levelno >= logging.ERROR:
            return f"error: {msg}"
        if record.levelno >= logging.WARNING:
            return f"warning: {msg}"
        return msg


def setup_logging(quiet: bool, verbose: int) -> tuple:
    """Route the orchestrator's log to stderr as ``warning: ...``; returns the state to restore afterwards."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter())
    root = logging.getLogger("orchestrator")
    saved = (root.handlers[:], root.propagate, root.level)
    root.handlers[:] = [handler]
    root.propagate = False
    root.setLevel(
        logging.ERROR if quiet else logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    )
    return saved


def restore_logging(saved: tuple) -> None:
    """Undo :func:`setup_logging` (``main`` may be called many times in one process, e.g. by tests)."""
    root = logging.getLogger("orchestrator")
    root.handlers[:], root.propagate = saved[0], saved[1]
    root.setLevel(saved[2])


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
