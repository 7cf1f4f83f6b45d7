"""The sensor suite: per signal lag -> transport delay -> bias -> white noise -> quantization.

For sample j (time t0 + j h, h the communication step) and each of the nine signals (``params.SIGNALS``):

1. lag, the exact solution of x' = (u - x) / tau over one step with u held: x+ = x + (u - x)(1 - exp(-h/tau))
   (tau = 0: x = u);
2. delay line on the communication grid: with delay / h = n + f (0 <= f < 1), y = (1 - f) x[j - n] + f x[j - n
   - 1]; before the line is full it holds the sample of t0;
3. y + bias + sigma w[j], w standard normal and sigma = sqrt(std^2 + psd / h) (psd two-sided, so the sampled
   noise has the variance of continuous white noise of that intensity averaged over h);
4. quantization to the nearest multiple of the quantum (half-way rounds up).

The noise is counter-based: w[j] for signal i comes from ``numpy.random.default_rng((seed, j // BLOCK))``'s
block of BLOCK x 9 standard normals, row j % BLOCK, column i. It depends on (seed, j, i) only, so a run restored
from a saved state at any step continues with exactly the samples of an uninterrupted run.

A stage that is off (zero parameter) is skipped, so the defaults give output = input bit for bit. Plain floats
and tuples, numpy only for the noise blocks; nothing here knows FMI.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import GROUPS, MAX_DELAY_STEPS, SIGNALS, SensorParams, group_value

BLOCK = 1024  # noise samples generated per numpy call
_EPS = 1e-9  # relative tolerance when splitting delay / h into whole steps and a fraction
N = len(SIGNALS)


class SensorConstants(NamedTuple):
    """Per-signal constants for one communication step size ``h`` (``make_constants``)."""

    h: float  # s
    lag: tuple[float, ...]  # (9,) 1 - exp(-h/tau), 1.0 where tau = 0 (no lag)
    steps: tuple[int, ...]  # (9,) whole steps of the delay
    frac: tuple[float, ...]  # (9,) fraction of a step of the delay
    bias: tuple[float, ...]  # (9,) in the signal's unit
    sigma: tuple[float, ...]  # (9,) noise standard deviation per sample
    quantum: tuple[float, ...]  # (9,) 0: no quantization
    seed: int
    history: int  # samples the delay line keeps: max(steps + 2)
    identity: bool  # every stage off


class SensorState(NamedTuple):
    """What the suite carries between samples (JSON-friendly)."""

    j: int  # index of the last sample taken (0 at t0)
    lag: tuple[float, ...]  # (9,) lag states
    line: tuple[tuple[float, ...], ...]  # delay line, oldest first, each row (9,) lag outputs


def _split_delay(delay: float, h: float) -> tuple[int, float]:
    m = delay / h
    n = int(math.floor(m + _EPS * max(1.0, m)))  # int: libc's floor (compiled, suite.pxd) gives a double
    f = m - n
    if f < _EPS * max(1.0, m):
        f = 0.0
    return n, f


def make_constants(p: SensorParams, h: float) -> SensorConstants:
    """Constants of ``p`` for the communication step ``h`` [s] (> 0).

    Raises
    ------
    ValueError
        If a delay needs more than ``MAX_DELAY_STEPS`` samples of this step size.
    """
    lag, steps, frac, sigma, quantum = [], [], [], [], []
    for group, signals in GROUPS.items():
        tau = group_value(p, group, "tau")
        n, f = _split_delay(group_value(p, group, "delay"), h)
        if n + 1 > MAX_DELAY_STEPS:
            raise ValueError(
                f"sensors: {group}_delay = {group_value(p, group, 'delay'):g} s is {n} steps of {h:g} s; "
                f"at most {MAX_DELAY_STEPS} are kept"
            )
        s = math.sqrt(group_value(p, group, "noise_std") ** 2 + group_value(p, group, "noise_psd") / h)
        for _ in signals:
            lag.append(-math.expm1(-h / tau) if tau > 0.0 else 1.0)
            steps.append(n)
            frac.append(f)
            sigma.append(s)
            quantum.append(group_value(p, group, "quantum"))
    bias = tuple(float(getattr(p, f"{s}_bias")) for s in SIGNALS)
    history = max(n + (2 if f else 1) for n, f in zip(steps, frac, strict=True))
    identity = (
        all(c == 1.0 for c in lag) and history == 1 and not any(bias) and not any(sigma) and not any(quantum)
    )
    return SensorConstants(
        h, tuple(lag), tuple(steps), tuple(frac), bias, tuple(sigma), tuple(quantum), int(p.seed), history,
        identity,
    )  # fmt: skip


class NoiseSource:
    """Standard normal w[j][i] as a function of (seed, j, i) only; keeps the last block generated."""

    def __init__(self, seed: int):
        self.seed = int(seed)
        self._block_index = -1
        self._block = None

    def row(self, j: int) -> tuple[float, ...]:
        """The nine standard normal samples of sample index ``j`` (>= 0)."""
        b, i = divmod(j, BLOCK)
        if b != self._block_index:
            import numpy as np

            self._block = np.random.default_rng((self.seed, b)).standard_normal((BLOCK, N)).tolist()
            self._block_index = b
        return tuple(self._block[i])


def initial_state(u, c: SensorConstants) -> SensorState:
    """Start with every stage settled on the t0 inputs ``u`` (9 floats): lag = u, delay line full of u."""
    u = tuple(float(v) for v in u)
    return SensorState(0, u, (u,) * c.history)


def measure(state: SensorState, c: SensorConstants, noise: NoiseSource) -> tuple[float, ...]:
    """Measured values of the state's last sample: delay line, bias, noise, quantization (9 floats)."""
    line = state.line
    if c.identity:
        return line[-1]
    w = noise.row(state.j) if any(c.sigma) else None
    out = []
    for i in range(N):
        n, f = c.steps[i], c.frac[i]
        y = line[-1 - n][i]
        if f:
            y = (1.0 - f) * y + f * line[-2 - n][i]
        if c.bias[i]:
            y = y + c.bias[i]
        if w is not None and c.sigma[i]:
            y = y + c.sigma[i] * w[i]
        q = c.quantum[i]
        if q:
            y = q * math.floor(y / q + 0.5)
        out.append(y)
    return tuple(out)


def _state(j, lag, line) -> SensorState:
    # SensorState(j, lag, line) without its constructor, a Python function (a frame per sample): tuple.__new__ is C
    return tuple.__new__(SensorState, (j, lag, line))


def sample(state: SensorState, u, c: SensorConstants) -> SensorState:
    """Take sample j + 1 of the inputs ``u`` (9 floats) one step ``c.h`` after the last one."""
    u = tuple([float(v) for v in u])
    if c.identity:
        return _state(state.j + 1, u, (u,))
    x = tuple([xi + (ui - xi) * g if g != 1.0 else ui for xi, ui, g in zip(state.lag, u, c.lag, strict=True)])
    line = state.line
    if len(line) >= c.history:
        line = line[len(line) - c.history + 1 :] + (x,)
    else:  # the step size grew the line: pad with its oldest sample
        line = (line[0],) * (c.history - len(line) - 1) + line + (x,)
    return _state(state.j + 1, x, line)
