"""orchestrator.results: String columns are written quoted and read back as the same text (str objects)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from orchestrator.results import ResultWriter, format_rows, read_results, status_path, write_status

# FMI Strings are NUL-terminated C strings: any text without NUL
TEXTS = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)


def _write(path, rows: np.ndarray, texts, flush_every: int = 3):
    w = ResultWriter(
        ["a", "s", "n"], ["Real", "String", "Integer"], len(rows), path, keep=True, flush_every=flush_every
    )
    for row, text in zip(rows, texts, strict=True):
        w.append(row, (text,))
    w.close()
    return w


def test_string_fields_are_quoted_between_numbers():
    rows = np.array([[0.0, 1.5, 0.0, 3.0], [0.1, -2.0, 0.0, 4.0]])
    text = format_rows(rows, [3], [2], [("hello 0",), ('say "hi", twice',)])
    assert text == b'0.0,1.5,"hello 0",3\n0.1,-2.0,"say ""hi"", twice",4\n'


def test_a_nan_block_with_strings_keeps_them():
    rows = np.array([[0.0, np.nan, 0.0], [0.1, np.inf, 0.0]])
    assert format_rows(rows, (), [2], [("x",), ("1",)]) == b'0.0,nan,"x"\n0.1,inf,"1"\n'


@settings(max_examples=40, deadline=None)
@given(st.lists(TEXTS, min_size=1, max_size=8), st.integers(1, 4))
def test_any_text_reads_back_as_written(tmp_path_factory, texts, flush_every):
    path = tmp_path_factory.mktemp("s") / "r.csv"
    rows = np.zeros((len(texts), 4))
    rows[:, 0] = np.arange(len(texts)) * 0.25
    rows[:, 1] = np.arange(len(texts)) / 3.0
    rows[:, 3] = np.arange(len(texts)) - 2
    w = _write(path, rows, texts, flush_every)
    for back in (read_results(path), w.array()):
        assert back.dtype["s"].kind == "O" and back.dtype["n"].kind == "i"
        assert list(back["s"]) == texts
        np.testing.assert_array_equal(back["a"], rows[:, 1])
        np.testing.assert_array_equal(back["n"], rows[:, 3])


def test_a_numeric_looking_string_stays_a_string(tmp_path):
    path = tmp_path / "r.csv"
    _write(path, np.array([[0.0, 1.0, 0.0, 2.0], [1.0, 2.0, 0.0, 3.0]]), ["7", "-1"])
    back = read_results(path)
    assert list(back["s"]) == ["7", "-1"] and back["s"][0] != 7


def test_partial_read_drops_a_row_cut_inside_a_multiline_string(tmp_path):
    path = tmp_path / "r.csv"
    _write(path, np.array([[0.0, 1.0, 0.0, 2.0], [1.0, 2.0, 0.0, 3.0]]), ["one", "two\nlines"])
    raw = path.read_bytes()
    path.write_bytes(raw[: raw.index(b"two\n") + 4])  # a crash in the middle of the last row's String
    write_status(path, "crashed", rows=1, last_time=0.0, bytes=len(path.read_bytes()), message="test")
    back = read_results(path, partial=True)
    assert list(back["time"]) == [0.0] and list(back["s"]) == ["one"]
    assert status_path(path).exists()
