"""orchestrator.results: the CSV written block by block reads back bit for bit (orjson and the repr fallback)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from orchestrator import results
from orchestrator.results import ResultWriter, format_rows, read_results

REALS = st.floats(allow_nan=False, allow_infinity=False, width=64)


def write(tmp_path, rows: np.ndarray, types, flush_every: int = 7, name: str = "r.csv"):
    """Rows through a ResultWriter (CSV and array); return (CSV read back, array kept)."""
    path = tmp_path / name
    w = ResultWriter([f"c{i}" for i in range(len(types))], types, len(rows), path, keep=True, flush_every=flush_every)
    for row in rows:
        w.append(row)
    w.close()
    return read_results(path), w.array()


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


@settings(max_examples=60)
@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=9), elements=REALS))
def test_finite_reals_read_back_bit_for_bit(tmp_path_factory, rows):
    back, kept = write(tmp_path_factory.mktemp("csv"), rows, ["Real"] * (rows.shape[1] - 1))
    for i, name in enumerate(back.dtype.names):
        np.testing.assert_array_equal(bits(back[name]), bits(rows[:, i]))  # -0.0, subnormals, 1e308: exact
        np.testing.assert_array_equal(bits(kept[name]), bits(rows[:, i]))


def test_every_row_is_written_whatever_the_block_boundary(tmp_path):
    rows = np.arange(23 * 3, dtype=float).reshape(23, 3) / 7.0
    for flush_every in (1, 5, 23, 24, 100):
        back, _ = write(tmp_path, rows, ["Real", "Real"], flush_every, f"r{flush_every}.csv")
        assert len(back) == 23
        np.testing.assert_array_equal(back["c1"], rows[:, 2])


def test_rows_are_on_disk_once_a_block_is_full(tmp_path, monkeypatch):
    monkeypatch.setattr(results._Ticker, "watch", lambda writer: None)  # no 0.4 s timer write in the middle
    path = tmp_path / "r.csv"
    w = ResultWriter(["x"], ["Real"], 0, path, keep=False, flush_every=4)
    for k in range(9):
        w.append(np.array([k * 0.1, k / 3.0]))
    assert path.read_text().count("\n") == 1 + 8  # header + two full blocks; the ninth row waits in the block
    w.close()
    assert path.read_text().count("\n") == 1 + 9
    w.close()  # idempotent


def test_integer_and_boolean_columns_are_written_as_integers(tmp_path):
    rows = np.array([[0.0, 1.5, 3.0, 1.0], [0.1, -2.25, -7.0, 0.0]])
    text = format_rows(rows, [2, 3])
    assert text == b"0.0,1.5,3,1\n0.1,-2.25,-7,0\n"
    back, _ = write(tmp_path, rows, ["Real", "Integer", "Boolean"])
    assert back.dtype["c1"].kind == "i" and back.dtype["c0"].kind == "f"
    np.testing.assert_array_equal(back["c1"], [3, -7])


def test_a_block_with_nan_or_inf_falls_back_to_repr(tmp_path):
    rows = np.array([[0.0, 1.0, 2.0], [0.001, np.nan, -np.inf], [0.002, 0.1, np.inf]])
    assert format_rows(rows) == b"0.0,1.0,2.0\n0.001,nan,-inf\n0.002,0.1,inf\n"
    back, _ = write(tmp_path, rows, ["Real", "Real"], flush_every=2)
    assert np.isnan(back["c0"][1]) and back["c1"][1] == -np.inf and back["c1"][2] == np.inf


@pytest.mark.parametrize("int_cols", [[], [1]])
def test_without_orjson_the_same_values_are_written(monkeypatch, int_cols):
    rng = np.random.default_rng(7)
    rows = rng.normal(size=(50, 4)) * 10.0 ** rng.integers(-30, 30, size=(50, 4))
    rows[:, 1] = rng.integers(-5, 5, size=50)  # integral values, for the int column case
    fast = format_rows(rows, int_cols)
    monkeypatch.setattr(results, "_orjson", None)
    slow = format_rows(rows, int_cols)

    def parse(text: bytes) -> np.ndarray:
        return np.array([[float(x) for x in line.split(b",")] for line in text.splitlines()])

    np.testing.assert_array_equal(bits(parse(fast)), bits(rows))
    np.testing.assert_array_equal(bits(parse(slow)), bits(rows))


def test_an_empty_block_writes_nothing():
    assert format_rows(np.empty((0, 3))) == b""


def test_a_large_flush_interval_keeps_the_block_bounded(tmp_path):
    path = tmp_path / "r.csv"
    w = ResultWriter(["x"], ["Real"], 0, path, keep=False, flush_every=10**9)
    assert len(w._block) == results._MAX_BLOCK  # not 10**9 rows of memory
    rows = np.column_stack([np.arange(3000) * 1e-3, np.sqrt(np.arange(3000.0))])
    for row in rows:
        w.append(row)
    w.close()
    back = read_results(path)
    np.testing.assert_array_equal(back["x"], rows[:, 1])
