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

MAX_STEPS = 2**53  # step counters beyond this are no longer exact in t0 + k h
GRID_RTOL = 1e-9  # a step "divides" an interval when n*h matches it to 1e-9 relative


@dataclass(frozen=True)
class Grid:
    """A checked fixed-step time grid (from :func:`make_grid`).

    Attributes
    ----------
    t0, stop : float
        First and last grid time [s]; the last row is always at ``stop`` exactly.
    h : float
        Step [s]; grid times are ``t0 + k h`` for ``k = 0 .. n_steps - 1`` (an integer counter, never
        accumulated), then ``stop``.
    n_steps : int
        Number of steps: ``round((stop - t0) / h)`` when the step divides the interval (to :data:`GRID_RTOL`),
        else ``ceil``: the last step is then shorter (``last_h``), as in fmpy and the FMI cross-check rules.
    every : int
        Steps between result rows (``output_interval / h``).
    last_h : float
        Size of the last step [s]: ``h`` when the step divides the interval, else ``stop - (t0 + (n - 1) h)``.
    """

    t0: float
    h: float
    n_steps: int
    every: int  # steps between result rows
    stop: float
    last_h: float | None = None

    @property
    def n_rows(self) -> int:
        return 1 + self.n_steps // self.every + (1 if self.n_steps % self.every else 0)

    @property
    def divides(self) -> bool:
        """Does the step divide the interval (no shorter last step)?"""
        return self.last_h is None or self.last_h == self.h

    def time(self, k: int) -> float:
        """Grid time of step counter ``k`` [s]: ``t0 + k h``, and ``stop`` exactly for ``k = n_steps``."""
        return self.stop if k >= self.n_steps else self.t0 + k * self.h

    def step_size(self, k: int) -> float:
        """Size of step ``k`` (from ``time(k)`` to ``time(k + 1)``) [s]."""
        return self.h if k < self.n_steps - 1 or self.last_h is None else self.last_h


def step_count_text(span: float, step: float) -> str:
    """``span / step`` as a step count a reader can trust: a fraction with enough digits (``"3.333333333"``)."""
    ratio = span / step
    text = f"{ratio:.10g}"
    if "." not in text and "e" not in text and abs(ratio - round(ratio)) > 0.0:
        text = f"{ratio:.15g}"
    return text


def make_grid(start: float, stop: float, step: float, interval: float | None, *, fixed_step: str | None = None) -> Grid:
    """Check the time grid and return it; CosimError with the reason otherwise.

    Parameters
    ----------
    start, stop, step : float
        Start and stop time and step [s]. A step that divides ``stop - start`` to :data:`GRID_RTOL` relative
        gives ``n`` equal steps (the last row labelled ``stop``); otherwise the last step is shorter, so that
        the run ends at ``stop`` exactly.
    interval : float or None
        Time between result rows [s], a multiple of the step (None: every step).
    fixed_step : str, optional
        Name of an FMU that declares ``canHandleVariableCommunicationStepSize="false"``: a shorter last step is
        then refused (naming the FMU and the step count as a fraction).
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
    if not math.isfinite(span / step) or span / step > MAX_STEPS:  # e.g. --stop-time 1e308: no int(inf)
        raise CosimError(
            f"[{start:g}, {stop:g}] s in steps of {step:g} s is {span / step:.3g} steps, more than a run can take "
            f"({MAX_STEPS:.3g}); choose a larger step or a shorter interval"
        )
    n = round(span / step)
    last_h = None
    if n < 1 or abs(n * step - span) > GRID_RTOL * span:
        if fixed_step is not None:
            raise CosimError(
                f"step {step:g} s does not divide the interval [{start:g}, {stop:g}] s "
                f"({step_count_text(span, step)} steps) and {fixed_step} cannot take a shorter last step "
                "(canHandleVariableCommunicationStepSize=false); choose a step that gives a whole number of steps"
            )
        n = max(1, math.ceil(span / step - GRID_RTOL))
        last_h = stop - (start + (n - 1) * step)
    every = 1
    if interval is not None:
        every = round(interval / step)
        if every < 1 or abs(every * step - interval) > GRID_RTOL * interval:
            raise CosimError(f"output interval {interval:g} s is not a multiple of the step {step:g} s")
    return Grid(start, step, n, every, stop, last_h)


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
