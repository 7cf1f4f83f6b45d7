"""Pieces every fixed-step loop needs: the time grid ``t_k = t0 + k h`` and the SIGINT/SIGTERM guard.

Used by the co-simulation master (:mod:`orchestrator.master`) and by the single-FMU runner
(:mod:`orchestrator.runner`), so that both check a grid with the same rules and messages and stop on a signal the
same way.
"""

from __future__ import annotations

import math
import signal
import threading
from dataclasses import dataclass

from .errors import CosimError, InterruptedRun

GRID_RTOL = 1e-9  # a step "divides" an interval when n*h matches it to 1e-9 relative


@dataclass(frozen=True)
class Grid:
    """A checked fixed-step time grid (from :func:`make_grid`).

    Attributes
    ----------
    t0, stop : float
        First and last grid time [s].
    h : float
        Step [s]; grid times are ``t0 + k h`` for ``k = 0 .. n_steps`` (an integer counter, never accumulated).
    n_steps : int
        Number of steps, ``round((stop - t0) / h)``.
    every : int
        Steps between result rows (``output_interval / h``).
    """

    t0: float
    h: float
    n_steps: int
    every: int  # steps between result rows
    stop: float

    @property
    def n_rows(self) -> int:
        return 1 + self.n_steps // self.every + (1 if self.n_steps % self.every else 0)


def make_grid(start: float, stop: float, step: float, interval: float | None) -> Grid:
    """Check the time grid and return it; CosimError with the reason otherwise.

    Parameters
    ----------
    start, stop, step : float
        Start and stop time and step [s]; the step must divide ``stop - start`` to :data:`GRID_RTOL` relative.
    interval : float or None
        Time between result rows [s], a multiple of the step (None: every step).
    """
    for name, value in (
        ("start time", start),
        ("stop time", stop),
        ("step", step),
        ("output interval", interval),
    ):
        if value is not None and not math.isfinite(value):
            raise CosimError(f"{name} {value} is not a finite number")
    if not step > 0.0:
        raise CosimError(f"step {step:g} s must be > 0")
    if not stop > start:
        raise CosimError(f"stop time {stop:g} s must be after start time {start:g} s")
    span = stop - start
    n = round(span / step)
    if n < 1 or abs(n * step - span) > GRID_RTOL * span:
        raise CosimError(
            f"step {step:g} s does not divide the interval [{start:g}, {stop:g}] s "
            f"({span / step:.6g} steps); choose a step that gives a whole number of steps"
        )
    every = 1
    if interval is not None:
        every = round(interval / step)
        if every < 1 or abs(every * step - interval) > GRID_RTOL * interval:
            raise CosimError(f"output interval {interval:g} s is not a multiple of the step {step:g} s")
    return Grid(start, step, n, every, stop)


# ------------------------------------------------------------------------------------------ signals


class SignalGuard:
    """While active, SIGINT/SIGTERM only set :attr:`signum`; the loop stops cleanly at the next step.

    A handler that raised inside the FMU's own Python code (pythonfmu runs in this interpreter) would turn the
    interrupt into an fmi2Fatal of whichever FMU was running. A second signal raises at once.
    """

    def __init__(self, enabled: bool | None):
        self.enabled = threading.current_thread() is threading.main_thread() if enabled is None else enabled
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def _handler(self, signum, frame) -> None:
        if self.signum is not None:
            raise InterruptedRun(signum)
        self.signum = signum

    def __enter__(self) -> SignalGuard:
        if self.enabled and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
