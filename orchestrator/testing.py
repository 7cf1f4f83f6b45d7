"""Unit-test any FMI 2.0 or FMI 3.0 co-simulation FMU on its own: a harness, result assertions and a pytest fixture.

::

    from orchestrator.testing import FmuHarness, assert_results_close

    with FmuHarness("IfntsmController.fmu", params={"law": 0, "use_eso": False}) as fmu:
        res = fmu.simulate(stop_time=5.0, step=1e-3, inputs={"theta": lambda t: 0.1, "theta_ref": 0.0},
                           outputs=["M_cmd", "s_theta"])           # numpy structured array: time + outputs
        fmu.initialize(start_time=0.0)                               # or step by step
        fmu.set(theta=0.1); fmu.step(1e-3); fmu.get("M_cmd")
    assert_results_close(res, expected, rtol=1e-9, atol=1e-12)       # names the first sample that differs

In pytest, the ``fmu_harness`` fixture opens harnesses that are closed at teardown whatever happens::

    def test_gain(fmu_harness):
        with fmu_harness("Gain.fmu", params={"k": 2.0}) as h: ...

The fixture is registered for every pytest run by this package's ``pytest11`` entry point (``cosim``); without
the installed package, ``pytest -p orchestrator.testing`` or ``pytest_plugins = ["orchestrator.testing"]`` in a
conftest loads it. The harness is :class:`orchestrator.runner.FmuRunner` (time grid, input and state
semantics are documented there and in ``docs/testing-fmus.md``); on top of it an exception leaving a ``with``
block carries the FMU's last log messages as a note. This module is imported by every pytest run when the
package is installed: it imports nothing heavier than the orchestrator (numpy, fmpy), no matplotlib.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from .runner import FmuRunner
from .runstate import FmuState
from .tables import INTERPOLATIONS, read_table

try:  # the harness works without pytest; only the fixture needs it
    import pytest
except ImportError:  # pragma: no cover - pytest is a dev dependency
    pytest = None

__all__ = [
    "INTERPOLATIONS",
    "FmuHarness",
    "FmuState",
    "assert_results_close",
    "fmu_harness",
    "read_table",
]


class FmuHarness(FmuRunner):
    """An FMU under test: extracted, instantiated, always freed at the end of its ``with`` block.

    See :class:`orchestrator.runner.FmuRunner` for the parameters and methods (``simulate``, ``run``,
    ``initialize``, ``set``, ``get``, ``step``, ``get_state``/``set_state``, ``serialize_state``, ``messages``).
    """


Table = np.ndarray | Mapping[str, object]


def _columns(table: Table, what: str) -> dict[str, np.ndarray]:
    if isinstance(table, np.ndarray) and table.dtype.names:
        return {n: np.asarray(table[n]) for n in table.dtype.names}
    if isinstance(table, Mapping):
        return {str(n): np.asarray(v) for n, v in table.items()}
    raise TypeError(f"{what} must be a structured array or a mapping name -> array, not {type(table).__name__}")


def _per_variable(tol: float | Mapping[str, float], names: Sequence[str], what: str) -> dict[str, float]:
    if isinstance(tol, Mapping):
        missing = [n for n in names if n not in tol]
        if missing:
            raise ValueError(f"{what} gives no tolerance for {', '.join(missing)}")
        return {n: float(tol[n]) for n in names}
    return dict.fromkeys(names, float(tol))


def _compared(actual: dict, expected: dict, variables: Sequence[str] | None) -> list[str]:
    """Names to compare: every expected column but time, or those matching ``variables`` (names or globs)."""
    pool = [n for n in expected if n != "time"]
    if variables is None:
        names = pool
    else:
        names = []
        for pat in [variables] if isinstance(variables, str) else variables:
            hits = [n for n in pool if n == pat] or [n for n in pool if fnmatch.fnmatchcase(n, pat)]
            if not hits:
                raise AssertionError(f"'{pat}' matches no column of the expected results ({', '.join(pool)})")
            names += [n for n in hits if n not in names]
    missing = [n for n in names if n not in actual]
    if missing:
        raise AssertionError(f"actual results have no column {', '.join(missing)} (they have {', '.join(actual)})")
    return names


def _check_rows(actual: dict, expected: dict, names: Sequence[str], time_atol: float) -> np.ndarray | None:
    """Same number of rows and the same times (when both have them); return the time column (or None)."""
    n_act = {len(actual[n]) for n in names} | ({len(actual["time"])} if "time" in actual else set())
    n_exp = {len(expected[n]) for n in names} | ({len(expected["time"])} if "time" in expected else set())
    if len(n_act) > 1 or len(n_exp) > 1 or n_act != n_exp:
        raise AssertionError(
            f"row counts differ: actual {sorted(n_act)}, expected {sorted(n_exp)}; compare results on the same grid"
        )
    if "time" in actual and "time" in expected:
        t_a, t_e = np.asarray(actual["time"], float), np.asarray(expected["time"], float)
        bad = np.flatnonzero(~(np.abs(t_a - t_e) <= time_atol))
        if bad.size:
            i = int(bad[0])
            raise AssertionError(
                f"time differs first at row {i}: {t_a[i]:.10g} s vs {t_e[i]:.10g} s (time_atol {time_atol:g} s); "
                "compare results on the same grid"
            )
        return t_a
    return np.asarray(expected["time"], float) if "time" in expected else None


def assert_results_close(
    actual: Table,
    expected: Table,
    *,
    rtol: float | Mapping[str, float] = 1e-7,
    atol: float | Mapping[str, float] = 0.0,
    variables: Sequence[str] | None = None,
    time_atol: float = 1e-9,
    equal_nan: bool = False,
) -> None:
    """Assert ``|actual - expected| <= atol + rtol |expected|`` sample by sample (numpy's ``isclose`` rule).

    Parameters
    ----------
    actual, expected : structured array or mapping name -> 1-D array
        Results rows (e.g. :meth:`FmuHarness.simulate`, ``simulate_ssp`` or ``read_results``), or columns
        computed in the test (a closed-form solution). Both need the same number of rows; when both have a
        ``time`` column the times must agree to ``time_atol`` [s].
    rtol, atol : float or mapping name -> float
        Relative and absolute tolerance (defaults: numpy's ``assert_allclose``, 1e-7 and 0); a mapping gives one
        per variable (every compared variable).
    variables : sequence of str, optional
        Names or glob patterns of the columns to compare (default: every column of ``expected`` except time).
    equal_nan : bool
        Whether NaN equals NaN.

    Raises
    ------
    AssertionError
        Naming the first time sample (over all compared variables) where a value is out of tolerance, the
        variable, both values and the tolerance, e.g. ``plant.theta differs first at t = 1.234 s (row 1234):
        0.0671 vs 0.0672, |diff| 1.0e-04 > atol 1e-09 + rtol 1e-07*|expected|``, then how many rows and which
        other variables differ.
    """
    act, exp = _columns(actual, "actual"), _columns(expected, "expected")
    names = _compared(act, exp, variables)
    times = _check_rows(act, exp, names, time_atol)
    rt, at = _per_variable(rtol, names, "rtol"), _per_variable(atol, names, "atol")
    first: dict[str, int] = {}
    counts: dict[str, int] = {}
    for n in names:
        a, e = np.asarray(act[n], float), np.asarray(exp[n], float)
        with np.errstate(invalid="ignore"):
            ok = (np.abs(a - e) <= at[n] + rt[n] * np.abs(e)) | (a == e)  # a == e: equal infinities
        if equal_nan:
            ok |= np.isnan(a) & np.isnan(e)
        bad = np.flatnonzero(~ok)
        if bad.size:
            first[n], counts[n] = int(bad[0]), int(bad.size)
    if not first:
        return
    name = min(first, key=lambda n: (first[n], names.index(n)))
    raise AssertionError(_mismatch(name, first, counts, act, exp, times, rt[name], at[name]))


def _mismatch(name, first, counts, act, exp, times, rtol, atol) -> str:
    i = first[name]
    a, e = float(act[name][i]), float(exp[name][i])
    when = f"t = {times[i]:.10g} s (row {i})" if times is not None else f"row {i}"
    text = (
        f"{name} differs first at {when}: {a:.10g} vs {e:.10g}, |diff| {abs(a - e):.3g} > "
        f"atol {atol:g} + rtol {rtol:g}*|expected|; {counts[name]} of {len(act[name])} rows differ"
    )
    others = [n for n in first if n != name]
    if others:
        text += "; also differ: " + ", ".join(f"{n} (from row {first[n]})" for n in others[:10])
        text += " ..." if len(others) > 10 else ""
    return text


def _harness_factory(opened: list[FmuHarness]):
    def open_harness(path: str | Path, params: Mapping[str, object] | None = None, **kwargs) -> FmuHarness:
        """``FmuHarness(path, params, **kwargs)``, closed at the test's teardown even without ``with``."""
        h = FmuHarness(path, params, **kwargs)
        opened.append(h)
        return h

    return open_harness


if pytest is not None:

    @pytest.fixture
    def fmu_harness() -> Iterator:
        """Factory ``fmu_harness(path, params=None, **kwargs) -> FmuHarness``; every harness is closed at teardown."""
        opened: list[FmuHarness] = []
        yield _harness_factory(opened)
        for h in reversed(opened):
            h.close()
