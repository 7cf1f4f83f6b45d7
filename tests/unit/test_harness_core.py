"""The FMU-free parts of the test harness: result comparison, input tables, the time grid's clock.

The harness driving real FMUs is tested in tests/integration/test_testing_harness.py.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from orchestrator.errors import CosimError
from orchestrator.runstate import Clock
from orchestrator.tables import read_table, table_values
from orchestrator.testing import assert_results_close

T = np.arange(2001) * 1e-3  # a 2 s grid at 1 ms


def results(**columns) -> np.ndarray:
    """A structured array like the harness returns: time first, then the given columns."""
    out = np.empty(len(T), dtype=[("time", float)] + [(n, np.asarray(v).dtype) for n, v in columns.items()])
    out["time"] = T
    for n, v in columns.items():
        out[n] = v
    return out


# --------------------------------------------------------------------------------- assert_results_close


def test_equal_within_tolerance_passes():
    theta = 0.1 * np.sin(T)
    assert_results_close(results(theta=theta + 1e-10), results(theta=theta), rtol=0.0, atol=1e-9)
    assert_results_close(results(theta=theta * (1 + 1e-8)), {"time": T, "theta": theta}, rtol=1e-7)


def test_message_names_the_first_sample_and_variable():
    theta = 0.0671 + np.zeros(len(T))
    q = np.zeros(len(T))
    bad_theta, bad_q = theta.copy(), q.copy()
    bad_theta[1234:1291] += 1e-4  # 57 rows
    bad_q[1240] = 1.0
    with pytest.raises(AssertionError) as info:
        assert_results_close(
            results(**{"plant.theta": bad_theta, "plant.q": bad_q}),
            results(**{"plant.theta": theta, "plant.q": q}),
            rtol=1e-7,
            atol=1e-9,
        )
    msg = str(info.value)
    assert msg.startswith(
        "plant.theta differs first at t = 1.234 s (row 1234): 0.0672 vs 0.0671, |diff| 0.0001 > atol 1e-09 + "
        "rtol 1e-07*|expected|; 57 of 2001 rows differ; also differ: plant.q (from row 1240)"
    ), msg


def test_the_earliest_row_wins_over_column_order():
    a, e = np.zeros(len(T)), np.zeros(len(T))
    late, early = a.copy(), a.copy()
    late[500], early[10] = 1.0, 1.0
    with pytest.raises(AssertionError, match=r"^y differs first at t = 0.01 s \(row 10\)"):
        assert_results_close(results(x=late, y=early), results(x=e, y=e), atol=0.5)


def test_nan_is_a_difference_unless_equal_nan():
    x = np.ones(len(T))
    x[7] = np.nan
    with pytest.raises(AssertionError, match="row 7"):
        assert_results_close(results(x=x), results(x=np.ones(len(T))))
    with pytest.raises(AssertionError, match="row 7"):
        assert_results_close(results(x=x), results(x=x))
    assert_results_close(results(x=x), results(x=x), equal_nan=True)
    inf = np.full(len(T), np.inf)
    assert_results_close(results(x=inf), results(x=inf))  # equal infinities are equal


def test_per_variable_tolerances():
    big, small = 1e5 * np.ones(len(T)), np.ones(len(T))
    actual = results(big=big + 1e-5, small=small + 1e-5)
    assert_results_close(actual, results(big=big, small=small), rtol=0.0, atol={"big": 1e-4, "small": 1e-4})
    with pytest.raises(AssertionError, match="^small differs first at t = 0 s"):
        assert_results_close(actual, results(big=big, small=small), rtol=0.0, atol={"big": 1e-4, "small": 1e-6})
    with pytest.raises(ValueError, match="atol gives no tolerance for small"):
        assert_results_close(actual, results(big=big, small=small), atol={"big": 1.0})


def test_variables_select_columns_by_name_or_glob():
    z = np.zeros(len(T))
    actual = results(**{"plant.theta": z, "plant.q": z + 1, "controller.M": z})
    expected = results(**{"plant.theta": z, "plant.q": z, "controller.M": z})
    assert_results_close(actual, expected, variables=["plant.theta", "controller.*"])
    with pytest.raises(AssertionError, match="^plant.q differs"):
        assert_results_close(actual, expected, variables=["plant.*"])
    with pytest.raises(AssertionError, match="'eso.*' matches no column"):
        assert_results_close(actual, expected, variables=["eso.*"])


def test_rows_and_times_must_match():
    z = np.zeros(len(T))
    with pytest.raises(AssertionError, match="row counts differ"):
        assert_results_close(results(x=z), {"time": T[:-1], "x": z[:-1]})
    with pytest.raises(AssertionError, match=re.escape("time differs first at row 3: 0.003 s vs 0.0035 s")):
        t = T.copy()
        t[3] += 5e-4
        assert_results_close(results(x=z), {"time": t, "x": z})
    with pytest.raises(AssertionError, match="actual results have no column y"):
        assert_results_close(results(x=z), {"time": T, "y": z})
    assert_results_close({"x": z}, {"x": z})  # no time column at all: rows only


def test_integer_and_boolean_columns_compare_as_numbers():
    n = np.arange(len(T))
    on = T >= 1.0
    assert_results_close(results(n=n, on=on), results(n=n, on=on), rtol=0.0)
    flipped = on.copy()
    flipped[999] = True
    with pytest.raises(AssertionError, match=r"^on differs first at t = 0.999 s \(row 999\): 1 vs 0"):
        assert_results_close(results(n=n, on=flipped), results(n=n, on=on), rtol=0.0)


# ------------------------------------------------------------------------------------------ input tables


def test_read_table_finds_time_in_any_column_and_reads_booleans(tmp_path):
    p = tmp_path / "in.csv"
    p.write_text("u,time,enable\n1.5,0.0,true\n\n-2,0.5,False\n")
    tab = read_table(p)
    assert tab.dtype.names == ("time", "u", "enable")
    np.testing.assert_array_equal(tab["time"], [0.0, 0.5])
    np.testing.assert_array_equal(tab["u"], [1.5, -2.0])
    np.testing.assert_array_equal(tab["enable"], [1.0, 0.0])


@pytest.mark.parametrize(
    "text, message",
    [
        ("u,v\n1,2\n", "no 'time' column"),
        ("time,u\n0,1\n0.5\n", "line 3: 1 values for 2 columns"),
        ("time,u\n0,abc\n", "line 2, column 'u': 'abc' is not a number"),
        ("time,u,u\n0,1,2\n", "repeated column names"),
        ("", "empty input table"),
    ],
)
def test_read_table_errors_name_file_line_and_column(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(CosimError, match=re.escape(message)) as info:
        read_table(p)
    assert str(p) in str(info.value)


def test_hold_takes_the_last_row_at_or_before_t():
    times, values = np.array([0.5, 1.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0, 4.0])
    t = np.array([0.0, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0])
    got = table_values(times, values, t, "hold", 0.0)
    # before the first row: its value; a repeated time is a step (the later row from that time on)
    np.testing.assert_array_equal(got, [1.0, 1.0, 1.0, 3.0, 3.0, 4.0, 4.0])


def test_linear_interpolates_between_rows_and_holds_outside():
    times, values = np.array([0.5, 1.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0, 5.0])
    t = np.array([0.0, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0])
    got = table_values(times, values, t, "linear", 0.0)
    np.testing.assert_allclose(got, [1.0, 1.0, 1.5, 3.0, 4.0, 5.0, 5.0], rtol=1e-15)


def test_linear_is_exact_at_the_rows_and_finite_near_the_float_range():
    big = np.finfo(float).max
    times, values = np.array([0.0, 1.0, 2.0]), np.array([-big, big, 0.5])
    with np.errstate(all="raise"):  # no overflow may escape (b - a would be inf here, and 0 * inf NaN)
        got = table_values(times, values, np.array([0.0, 0.5, 1.0, 1.5, 2.0]), "linear", 0.0)
    assert got[0] == -big and got[2] == big and got[4] == 0.5  # each row's own value exactly
    assert got[1] == pytest.approx(0.0, abs=1e293)  # halfway between -max and +max
    assert np.isfinite(got).all()


def test_a_row_within_the_tolerance_counts_as_reached():
    # 3 * 0.3 = 0.8999999999999999 < 0.9: the grid point is the table's 0.9 s for any purpose but rounding
    t = np.array([3 * 0.3])
    assert table_values(np.array([0.0, 0.9]), np.array([0.0, 1.0]), t, "hold", 1e-9 * 0.3)[0] == 1.0
    assert table_values(np.array([0.0, 0.9]), np.array([0.0, 1.0]), t, "hold", 0.0)[0] == 0.0
    lin = table_values(np.array([0.0, 0.9, 1.8]), np.array([0.0, 1.0, 1.0]), t, "linear", 1e-9 * 0.3)[0]
    assert lin == pytest.approx(1.0, abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-10, 10), min_size=1, max_size=8),
    st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=8),
    st.lists(st.floats(-12, 12), min_size=1, max_size=20),
)
def test_linear_stays_between_the_neighbouring_rows(raw_times, raw_values, raw_t):
    """Property: interpolation never leaves [min, max] of the two rows around t (no overshoot, no NaN)."""
    times = np.sort(np.array(raw_times))
    values = np.resize(np.array(raw_values), len(times))
    t = np.sort(np.array(raw_t))
    got = table_values(times, values, t, "linear", 0.0)
    assert np.all(np.isfinite(got))
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    j = np.clip(i + 1, 0, len(times) - 1)
    lo, hi = np.minimum(values[i], values[j]), np.maximum(values[i], values[j])
    assert np.all((got >= lo - 1e-12) & (got <= hi + 1e-12))


# ------------------------------------------------------------------------------------------------ clock


def test_clock_counts_steps_and_snaps_to_the_grid_of_a_new_step():
    c = Clock(0.0)
    c.use(0.1)
    c.k += 3
    assert c.time == 3 * 0.1  # 0.30000000000000004, the grid's own double
    c.use(0.05)  # 0.3 is on the 0.05 grid: t = 0 + k 0.05 from here on
    assert (c.anchor, c.k) == (0.0, 6)
    c.k += 1
    assert c.time == 7 * 0.05
    c.use(0.03)  # 0.35 is not on the 0.03 grid: a new grid starts at 0.35
    assert (c.anchor, c.k) == (7 * 0.05, 0)
    c.k += 2
    assert c.time == 7 * 0.05 + 2 * 0.03
