"""Results as the run goes: a CSV file written block by block, and optionally an in-memory array.

CSV format: a header ``time,component.variable,...`` then one row per output time. Reals are written as the
shortest text that reads back to the same double (``float(text)`` restores the value bit for bit): orjson's
writer, e.g. ``0.1``, ``1e-7``, ``2.5e+16``; a block containing NaN or Inf is written with Python's ``repr``
(``nan``, ``inf``), which JSON has no words for. Integers and Booleans are written as integers.

Rows are kept in a block of ``flush_every`` rows (at most 1024), formatted together and written when the block
is full, the file flushed every ``flush_every`` rows and on close (success, error and interrupt alike).
Formatting a block costs about 1 us per row of 64 values against 30-60 us with ``repr`` row by row (recording is
4.3 us per step in all in ``benchmarks/bench.py``'s section 5). Rows not yet flushed are lost only if the
process itself dies.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import CosimError

try:  # a declared dependency; the pure-Python formatter below is the fallback, and the path for NaN/Inf
    import orjson as _orjson
except ImportError:  # pragma: no cover - exercised by tests/unit/test_results.py through monkeypatch
    _orjson = None

_MAX_BLOCK = 1024  # rows formatted together at most (64 columns: 0.5 MiB)
_DTYPES = {"Real": np.float64, "Integer": np.int64, "Enumeration": np.int64, "Boolean": np.bool_}


class ResultWriter:
    """Collect rows ``(time, values...)``; stream them to ``path`` and/or keep them in memory.

    Parameters
    ----------
    columns : sequence of str
        Variable column names (``component.variable``); ``time`` is added first.
    types : sequence of str
        FMI type of each column (``Real``, ``Integer``, ``Boolean``, ``Enumeration``).
    n_rows : int
        Number of rows the run will produce (preallocates the array).
    path : Path, optional
        CSV file to write; parent folders are created.
    keep : bool
        Keep an in-memory array (memory grows with the run); False keeps memory flat.
    flush_every : int
        Rows between flushes of the CSV file; rows are formatted and written in blocks of this many (at most
        1024).
    """

    def __init__(
        self,
        columns: Sequence[str],
        types: Sequence[str],
        n_rows: int,
        path: Path | None = None,
        keep: bool = True,
        flush_every: int = 100,
    ):
        self.columns = ["time", *columns]
        self.types = ["Real", *types]
        self.n = 0
        self.path = Path(path) if path is not None else None
        try:
            self._data = np.empty((n_rows, len(self.columns))) if keep else None
        except (MemoryError, ValueError):
            gib = n_rows * len(self.columns) * 8 / 2**30
            raise CosimError(
                f"keeping {n_rows} result rows would need {gib:.3g} GiB of memory; write a CSV only "
                "(keep_array=False) or use a longer output interval"
            ) from None
        self._flush_every = max(1, int(flush_every))
        self._file = None
        self._int_cols = [i for i, t in enumerate(self.types) if t != "Real"]
        # the block holds at most _MAX_BLOCK rows whatever flush_every asks: memory stays bounded
        rows = min(self._flush_every, _MAX_BLOCK) if self.path is not None else 0
        self._block = np.empty((rows, len(self.columns)))
        self._nb = 0  # rows in the block, not yet written
        self._unflushed = 0  # rows written to the file object since its last flush
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._file = open(self.path, "wb", buffering=1 << 16)
            except OSError as exc:
                raise CosimError(f"{self.path}: cannot write results ({exc.strerror})") from None
            header = io.StringIO()
            csv.writer(header, lineterminator="\n").writerow(self.columns)
            self._file.write(header.getvalue().encode("utf-8"))

    def append(self, row: np.ndarray) -> None:
        """Add one row (``row[0]`` is the time); ``row`` may be reused by the caller afterwards."""
        if self._data is not None:
            if self.n >= len(self._data):  # more rows than planned (should not happen): grow
                self._data = np.concatenate([self._data, np.empty_like(self._data[: max(1, len(self._data))])])
            self._data[self.n] = row
        if self._file is not None:
            self._block[self._nb] = row
            self._nb += 1
            if self._nb == len(self._block):
                self._write_block()
        self.n += 1

    def _write_block(self, flush: bool = False) -> None:
        """Format the rows of the block and write them; flush every ``flush_every`` rows (or when asked)."""
        nb, self._nb = self._nb, 0
        if nb:
            self._file.write(format_rows(self._block[:nb], self._int_cols))
            self._unflushed += nb
        if flush or self._unflushed >= self._flush_every:
            self._file.flush()
            self._unflushed = 0

    def close(self) -> None:
        """Write the rows still in the block, flush and close the CSV file (idempotent)."""
        if self._file is not None:
            try:
                self._write_block(flush=True)
            finally:
                self._file.close()
                self._file = None

    def array(self) -> np.ndarray | None:
        """The rows so far as a structured array (None when ``keep`` was False)."""
        if self._data is None:
            return None
        return to_structured(self._data[: self.n], self.columns, self.types)


def format_rows(rows: np.ndarray, int_cols: Sequence[int] = ()) -> bytes:
    """CSV lines (``\\n``-terminated, UTF-8) of ``rows``, shape (n, columns); ``int_cols`` are written as integers.

    Exact: every Real reads back to the same double. orjson formats finite blocks (about 1 us per row of 64
    values); a block with NaN or Inf, or without orjson, is written with ``%r`` (``%d`` for ``int_cols``).
    """
    n = len(rows)
    if not n:
        return b""
    if _orjson is not None and np.isfinite(rows).all():
        if int_cols:
            lines = rows.tolist()
            for line in lines:
                for c in int_cols:
                    line[c] = int(line[c])
            text = _orjson.dumps(lines)
        else:
            text = _orjson.dumps(np.ascontiguousarray(rows), option=_orjson.OPT_SERIALIZE_NUMPY)
        return text[2:-2].replace(b"],[", b"\n") + b"\n"  # [[a,b],[c,d]] -> a,b\nc,d\n
    ints = set(int_cols)
    fmt = ",".join("%d" if c in ints else "%r" for c in range(rows.shape[1])) + "\n"
    return "".join([fmt % tuple(line) for line in rows.tolist()]).encode("utf-8")


def to_structured(data: np.ndarray, columns: Sequence[str], types: Sequence[str]) -> np.ndarray:
    """Plain 2-D float rows as a structured array with one typed field per column."""
    dtype = np.dtype([(c, _DTYPES.get(t, np.float64)) for c, t in zip(columns, types, strict=True)])
    out = np.empty(len(data), dtype=dtype)
    for i, c in enumerate(columns):
        out[c] = data[:, i]
    return out


def read_results(path: str | Path) -> np.ndarray:
    """Read a results CSV back as a structured array (Real columns float, integer-only columns int)."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = [r for r in reader if r]
    except OSError as exc:
        raise CosimError(f"{path}: cannot read ({exc.strerror})") from None
    if not header or header[0] != "time":
        raise CosimError(f"{path}: not a results file (the first column must be 'time')")
    try:
        data = np.array([[float(x) for x in r] for r in rows], dtype=float).reshape(len(rows), len(header))
    except ValueError as exc:
        raise CosimError(f"{path}: malformed results row ({exc})") from None
    types = ["Real"] + [
        "Integer" if rows and all(_is_int(r[i]) for r in rows) else "Real" for i in range(1, len(header))
    ]
    return to_structured(data, header, types)


def _is_int(text: str) -> bool:
    """Was this written as an integer (``%d``: Integer/Boolean columns) rather than a Real (``1.0``, ``1e-7``)?"""
    return text.lstrip("-").isdigit()
