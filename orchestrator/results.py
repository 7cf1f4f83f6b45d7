"""Results as the run goes: a CSV file written block by block, its status file, and optionally an in-memory array.

CSV format: a header ``time,component.variable,...`` then one row per output time. Reals are written as the
shortest text that reads back to the same double (``float(text)`` restores the value bit for bit): orjson's
writer, e.g. ``0.1``, ``1e-7``, ``2.5e+16``; a block containing NaN or Inf is written with Python's ``repr``
(``nan``, ``inf``), which JSON has no words for. Integers and Booleans are written as integers. Strings are
written quoted (``"hello 1"``, a ``"`` doubled, as RFC 4180 says) and are the only quoted fields of a row: that
is how :func:`read_results` tells a String column from a numeric one.

Rows are kept in a block of ``flush_every`` rows (at most 1024), formatted together and written to the file
(one ``os.write``, no buffer in between) when the block is full, and also at the first row after each tick of a
0.4 s timer (one thread for every writer of the process; it only lowers the writer's "write when the block holds
this many rows" mark, so appending a row reads no clock): a process that dies loses at most the rows of the last
0.4 s and one row. Formatting a block costs about 1 us per row of 64 values against 30-60 us with ``repr`` row
by row.

**The status file.** Next to ``run.csv``, ``run.csv.status`` (one JSON object) says how the file ended:
``running`` while it is written (with the writer's ``pid``), then ``complete``, ``failed``, ``interrupted``
(written by the orchestrator with the ``rows``, the ``last_time`` [s] and the ``bytes`` of the file, and the
error ``message``) or ``crashed`` (written by the supervisor when the process running the FMUs died).
:func:`read_results` checks it: only a ``complete`` file is read by default; a file that ended otherwise, or
that is still ``running`` (or whose writer died before saying how it ended), raises
:class:`~orchestrator.errors.IncompleteResultsError` unless ``partial=True``. A CSV without a status file (not
written by this orchestrator) is read as it is, a torn last row refused.

**One writer per file.** The writer holds an exclusive ``flock`` on the CSV while it writes: a second run asked
to write the same file is refused at once with the first one's pid (:class:`~orchestrator.errors.CosimError`).

**Write failures** (a full disk, ``ulimit -f``, ``/dev/full``) raise :class:`~orchestrator.errors.
ResultsWriteError` naming the file and the time of the last complete row; the file is cut back to that row.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import threading
import time as _time
import weakref
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import CosimError, IncompleteResultsError, ResultsWriteError

try:  # a declared dependency; the pure-Python formatter below is the fallback, and the path for NaN/Inf
    import orjson as _orjson
except ImportError:  # pragma: no cover - exercised by tests/unit/test_results.py through monkeypatch
    _orjson = None

try:
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - not on Windows: no lock, the rest works
    _fcntl = None

_MAX_BLOCK = 1024  # rows formatted together at most (64 columns: 0.5 MiB)
_DTYPES = {"Real": np.float64, "Integer": np.int64, "Enumeration": np.int64, "Boolean": np.bool_, "String": object}
FLUSH_SECONDS = 0.4  # the timer's period: rows wait at most this long (and one row) before being written
STATUS_SUFFIX = ".status"
STATUS_FORMAT = "cosim-results-status/1"
ENDED = ("complete", "failed", "interrupted", "crashed")


def status_path(path: str | Path) -> Path:
    """The status file of the results CSV ``path`` (``run.csv`` -> ``run.csv.status``)."""
    path = Path(path)
    return path.with_name(path.name + STATUS_SUFFIX)


def read_status(path: str | Path) -> dict | None:
    """The status of the results CSV ``path`` (see the module docstring), or None when it has no status file."""
    sp = status_path(path)
    try:
        text = sp.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise CosimError(f"{sp}: cannot read ({exc.strerror})") from None
    try:
        status = json.loads(text)
        if not isinstance(status, dict) or status.get("format") != STATUS_FORMAT:
            raise ValueError("not a results status")
    except ValueError:
        raise CosimError(f"{sp}: not a results status file; remove it to read {Path(path).name} as it is") from None
    return status


def write_status(path: str | Path, status: str, **fields) -> None:
    """Write the status file of ``path`` atomically (a temporary name in the same folder, then a rename)."""
    sp = status_path(path)
    tmp = sp.with_name(f".{sp.name}.{os.getpid()}.tmp")
    data = json.dumps({"format": STATUS_FORMAT, "status": status, **fields}, allow_nan=True) + "\n"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(data)
        os.replace(tmp, sp)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


class _CsvFile:
    """The CSV on disk: locked for this writer, written with ``os.write``, cut back to whole rows on failure."""

    def __init__(self, path: Path, header: bytes):
        self.path = path
        self.good = 0  # bytes of the file that are whole lines (header, complete rows)
        self.rows = 0  # rows in those bytes
        self.last_time: float | None = None
        self.broken = False
        self.fd = self._open_locked()
        try:
            write_status(path, "running", pid=os.getpid(), started=_time.time())
            os.ftruncate(self.fd, 0)
            self.write(header, 0, None)
        except OSError as exc:
            os.close(self.fd)
            raise CosimError(f"{path}: cannot write results ({exc.strerror})") from None

    def _open_locked(self) -> int:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CosimError(f"{self.path}: cannot write results ({exc.strerror})") from None
        for _ in range(5):  # the file may be renamed or replaced between open and lock: check, retry
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
            except OSError as exc:
                raise CosimError(f"{self.path}: cannot write results ({exc.strerror})") from None
            if _fcntl is None:
                return fd
            try:
                _fcntl.flock(fd, _fcntl.LOCK_EX | _fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                status = _quiet_status(self.path)
                who = f" (pid {status['pid']})" if status and "pid" in status else ""
                raise CosimError(
                    f"{self.path}: another run{who} is writing these results; choose another output file or "
                    "wait for it to end"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except OSError:
                same = False
            if same:
                return fd
            os.close(fd)
        raise CosimError(f"{self.path}: the file keeps changing under the writer; choose another output file")

    def write(self, data: bytes, rows: int, last_time: float | None) -> None:
        """Append ``data`` (whole lines holding ``rows`` rows, the last at ``last_time``) or raise OSError."""
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]
        self.good += len(data)
        self.rows += rows
        if rows:
            self.last_time = last_time

    def cut_back(self) -> None:
        """After a failed write: drop what was written of the unfinished block (the file ends at a whole row)."""
        self.broken = True
        try:
            os.ftruncate(self.fd, self.good)
        except OSError:
            pass

    def finish(self, status: str, message: str) -> None:
        """Record how the file ended (best effort on a broken disk) and release the lock."""
        try:
            write_status(
                self.path,
                status,
                pid=os.getpid(),
                rows=self.rows,
                last_time=self.last_time,
                bytes=self.good,
                message=message,
            )
        except OSError:
            pass  # the status stays "running": readers take the file for incomplete, never for complete
        finally:
            os.close(self.fd)
            self.fd = -1


def _quiet_status(path: Path) -> dict | None:
    try:
        return read_status(path)
    except CosimError:
        return None


class ResultWriter:
    """Collect rows ``(time, values...)``; stream them to ``path`` and/or keep them in memory.

    Parameters
    ----------
    columns : sequence of str
        Variable column names (``component.variable``); ``time`` is added first.
    types : sequence of str
        FMI type of each column (``Real``, ``Integer``, ``Boolean``, ``Enumeration``, ``String``). String columns
        hold a placeholder in the numeric row; their text comes with each row (``append(row, texts)``).
    n_rows : int
        Number of rows the run will produce (preallocates the array).
    path : Path, optional
        CSV file to write (locked while written; its status file beside it); parent folders are created.
    keep : bool
        Keep an in-memory array (memory grows with the run); False keeps memory flat.
    flush_every : int
        Rows per block written to the file (at most 1024); rows are also written when 0.4 s went by.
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
        self._int_cols = [i for i, t in enumerate(self.types) if t not in ("Real", "String")]
        self._str_cols = [i for i, t in enumerate(self.types) if t == "String"]
        self._texts: list = []  # per row of the block: the texts of the String columns
        self._kept_texts: list | None = [] if keep and self._str_cols else None
        # the block holds at most _MAX_BLOCK rows whatever flush_every asks: memory stays bounded
        rows = min(max(1, int(flush_every)), _MAX_BLOCK) if self.path is not None else 0
        self._block = np.empty((rows, len(self.columns)))
        self._nb = 0  # rows in the block, not yet written
        self._due = len(self._block)  # the block is written when it holds this many rows (the timer sets 0)
        self._file: _CsvFile | None = None
        if self.path is not None:
            header = io.StringIO()
            csv.writer(header, lineterminator="\n").writerow(self.columns)
            self._file = _CsvFile(self.path, header.getvalue().encode("utf-8"))
            _Ticker.watch(self)

    def append(self, row: np.ndarray, texts: Sequence[str] = ()) -> None:
        """Add one row (``row[0]`` is the time) and the texts of its String columns, in column order.

        ``row`` may be reused by the caller afterwards.
        """
        if self._str_cols:
            texts = tuple(texts)
            if len(texts) != len(self._str_cols):
                raise ValueError(f"{len(self._str_cols)} String columns but {len(texts)} texts")
            if self._kept_texts is not None:
                self._kept_texts.append(texts)
            if self._file is not None:
                self._texts.append(texts)
        if self._data is not None:
            if self.n >= len(self._data):  # more rows than planned (should not happen): grow
                self._data = np.concatenate([self._data, np.empty_like(self._data[: max(1, len(self._data))])])
            self._data[self.n] = row
        self.n += 1
        if self._file is not None:
            self._block[self._nb] = row
            self._nb += 1
            if self._nb >= self._due:
                self._block_due()

    def _block_due(self) -> None:
        """The block is full, or the timer ticked since the last write: write it."""
        self._due = len(self._block)
        self._write_block()

    def _write_block(self) -> None:
        """Format the rows of the block and write them; on failure cut the file back and raise ResultsWriteError."""
        nb, self._nb = self._nb, 0
        texts, self._texts = self._texts, []
        f = self._file
        if not nb or f is None or f.broken or f.fd < 0:
            return
        try:
            data = format_rows(self._block[:nb], self._int_cols, self._str_cols, texts)
            f.write(data, nb, float(self._block[nb - 1, 0]))
        except OSError as exc:
            f.cut_back()
            raise ResultsWriteError(self.path, exc.strerror or str(exc), f.last_time, self.n - f.rows) from None

    def close(self, error: BaseException | None = None) -> None:
        """Write the rows still in the block, record how the run ended, release the file (idempotent).

        ``error`` is what ended the run early (None: the run is complete): the status file says ``failed``
        (``interrupted`` for a :class:`KeyboardInterrupt` such as :class:`~orchestrator.errors.InterruptedRun`)
        with its message. Raises :class:`~orchestrator.errors.ResultsWriteError` if the last rows cannot be
        written, unless ``error`` is given (it is the error the caller reports; the failure is logged).
        """
        f = self._file
        if f is None or f.fd < 0:
            return
        status, message = _outcome(error)
        _Ticker.forget(self)
        try:
            self._write_block()
        except ResultsWriteError as exc:
            status, message = "failed", str(exc) if error is None else f"{message}; then {exc}"
            if error is None:
                raise
            logging.getLogger("orchestrator").error("%s", exc)
        finally:
            if f.broken and status == "complete":
                status, message = "failed", "the results could not be written to the end"
            f.finish(status, message)

    @property
    def last_time(self) -> float | None:
        """Time of the last row on disk [s] (None: none yet, or no file)."""
        return self._file.last_time if self._file is not None else None

    def array(self) -> np.ndarray | None:
        """The rows so far as a structured array (None when ``keep`` was False)."""
        if self._data is None:
            return None
        texts = None
        if self._kept_texts is not None:
            texts = {c: [r[j] for r in self._kept_texts[: self.n]] for j, c in enumerate(self._str_cols)}
        return to_structured(self._data[: self.n], self.columns, self.types, texts)


class _Ticker:
    """One daemon thread per process that, every FLUSH_SECONDS, asks every open writer to write its block at its
    next row (an attribute store: the writer's row loop stays free of clocks and locks)."""

    _writers: weakref.WeakSet = weakref.WeakSet()
    _pid: int | None = None
    _lock = threading.Lock()

    @classmethod
    def watch(cls, writer: ResultWriter) -> None:
        with cls._lock:
            cls._writers.add(writer)
            if cls._pid != os.getpid():  # none yet, or inherited through fork (threads are not)
                cls._pid = os.getpid()
                threading.Thread(target=cls._run, name="cosim-results-flush", daemon=True).start()

    @classmethod
    def forget(cls, writer: ResultWriter) -> None:
        with cls._lock:
            cls._writers.discard(writer)

    @classmethod
    def _run(cls) -> None:
        while True:
            _time.sleep(FLUSH_SECONDS)
            with cls._lock:
                writers = list(cls._writers)
            for w in writers:
                w._due = 0


def close_inherited_files() -> None:
    """In a process forked from a writer's (an isolated FMU's, :mod:`orchestrator.isolate`): close this copy of
    every open results file, so that only the writer holds it. The writer's lock stays (it belongs to the open
    file, which the writer keeps open); nothing is written, cut or finished here."""
    for w in list(_Ticker._writers):  # no lock: the child has no other thread (and a lock held at fork stays so)
        f = w._file
        if f is not None and f.fd >= 0:
            try:
                os.close(f.fd)
            except OSError:
                pass
            f.fd = -1
        w._file = None


def _outcome(error: BaseException | None) -> tuple[str, str]:
    if error is None:
        return "complete", ""
    if isinstance(error, KeyboardInterrupt):
        return "interrupted", str(error) or "interrupted"
    return "failed", str(error) or type(error).__name__


def format_rows(
    rows: np.ndarray, int_cols: Sequence[int] = (), str_cols: Sequence[int] = (), texts: Sequence | None = None
) -> bytes:
    """CSV lines (``\\n``-terminated, UTF-8) of ``rows``, shape (n, columns); ``int_cols`` are written as integers.

    Exact: every Real reads back to the same double. orjson formats finite blocks (about 1 us per row of 64
    values); a block with NaN or Inf, or without orjson, is written with ``%r`` (``%d`` for ``int_cols``).
    ``str_cols`` are String columns: their fields are ``texts[i]`` (one sequence per row, in column order),
    quoted (the placeholder in ``rows`` is ignored).
    """
    n = len(rows)
    if not n:
        return b""
    if str_cols:
        return _with_texts(format_rows(rows, int_cols), str_cols, texts or ())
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


def _quote(text: str) -> str:
    return '"' + text.replace('"', '""') + '"'


def _with_texts(numeric: bytes, str_cols: Sequence[int], texts: Sequence) -> bytes:
    """Put the quoted texts into the String columns of formatted numeric lines (numbers hold no comma)."""
    lines = numeric.decode("ascii").split("\n")[:-1]
    out = []
    for line, row_texts in zip(lines, texts, strict=True):
        fields = line.split(",")
        for c, text in zip(str_cols, row_texts, strict=True):
            fields[c] = _quote(text)
        out.append(",".join(fields))
    return ("\n".join(out) + "\n").encode("utf-8")


def to_structured(
    data: np.ndarray, columns: Sequence[str], types: Sequence[str], texts: dict[int, list[str]] | None = None
) -> np.ndarray:
    """Plain 2-D float rows as a structured array with one typed field per column.

    String columns (``object`` fields of ``str``) take their values from ``texts`` (column index -> one text per
    row; the float column is ignored).
    """
    dtype = np.dtype([(c, _DTYPES.get(t, np.float64)) for c, t in zip(columns, types, strict=True)])
    out = np.empty(len(data), dtype=dtype)
    for i, c in enumerate(columns):
        if texts is not None and i in texts:
            out[c] = texts[i]
        else:
            out[c] = data[:, i]
    return out


# -------------------------------------------------------------------------------------------- reading


def read_results(path: str | Path, *, partial: bool = False) -> np.ndarray:
    """Read a results CSV back as a structured array (Real columns float, integer-only columns int).

    Only a file whose status says ``complete`` (or a CSV without a status file) is read by default; with
    ``partial=True`` the rows of a run that failed, was interrupted, crashed or is still running are read too
    (a torn last row dropped). Raises :class:`~orchestrator.errors.IncompleteResultsError` otherwise, and
    :class:`~orchestrator.errors.CosimError` for a file that cannot be read.
    """
    path = Path(path)
    status = read_status(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CosimError(f"{path}: cannot read ({exc.strerror})") from None
    problem = _incomplete(path, raw, status)
    if problem is not None:
        if not partial:
            raise IncompleteResultsError(
                f"{path}: {problem}; read the rows written with read_results(path, partial=True)",
                status=(status or {}).get("status", "torn"),
                last_time=(status or {}).get("last_time"),
                reason=f"{path}: {problem}",
            )
        raw = raw[: raw.rfind(b"\n") + 1]  # whole lines only
    return _parse(path, raw, partial)


def _incomplete(path: Path, raw: bytes, status: dict | None) -> str | None:
    """Why the file is not a complete run's results (None: it is, or nothing says otherwise)."""
    torn = bool(raw) and not raw.endswith(b"\n")
    if status is None:
        return "the last row is cut short (the writer stopped mid-row)" if torn else None
    state = status.get("status")
    if state == "complete":
        if status.get("bytes") != len(raw):
            return (
                f"the file has {len(raw)} bytes but its status file {status_path(path).name} recorded "
                f"{status.get('bytes')} (changed since the run wrote it?)"
            )
        return None
    if state == "running":
        return f"the run writing it (pid {status.get('pid', '?')}) has not finished it: {_running(path)}"
    when = status.get("last_time")
    upto = f"{status.get('rows', '?')} rows" + (f", up to t={when:.10g} s" if isinstance(when, float) else "")
    why = f": {status['message']}" if status.get("message") else ""
    return f"incomplete results, the run {state} ({upto}){why}"


def _running(path: Path) -> str:
    """Is the file still locked by its writer? (A crashed writer's lock is gone with its process.)"""
    if _fcntl is None:
        return "still running, or it crashed"
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return "it crashed or was killed"
    try:
        _fcntl.flock(fd, _fcntl.LOCK_SH | _fcntl.LOCK_NB)
        return "it crashed or was killed"
    except OSError:
        return "it is still running"
    finally:
        os.close(fd)


def _parse(path: Path, raw: bytes, partial: bool = False) -> np.ndarray:
    text = raw.decode("utf-8", "replace")
    header = next(csv.reader(io.StringIO(text, newline="")), None)
    if not header or header[0] != "time":
        raise CosimError(f"{path}: not a results file (the first column must be 'time')")
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r][1:]
    if partial and rows and len(rows[-1]) != len(header):  # cut inside a quoted String holding a newline
        rows.pop()
    strings = _string_columns(path, text) if rows else set()
    try:
        data = np.array(
            [[0.0 if i in strings else float(x) for i, x in enumerate(r)] for r in rows], dtype=float
        ).reshape(len(rows), len(header))
    except ValueError as exc:
        raise CosimError(f"{path}: malformed results row ({exc})") from None
    types = ["Real"] + [
        "String" if i in strings else "Integer" if rows and all(_is_int(r[i]) for r in rows) else "Real"
        for i in range(1, len(header))
    ]
    texts = {i: [r[i] for r in rows] for i in strings}
    return to_structured(data, header, types, texts)


def _string_columns(path: Path, text: str) -> set[int]:
    """The columns quoted in the first row: String columns (the writer quotes nothing else)."""
    f = io.StringIO(text, newline="")
    next(csv.reader(f))  # the header: names need no quotes
    try:
        first = next(csv.reader(f, quoting=csv.QUOTE_NONNUMERIC), [])
    except ValueError as exc:
        raise CosimError(f"{path}: malformed results row ({exc})") from None
    return {i for i, x in enumerate(first) if isinstance(x, str)}


def _is_int(text: str) -> bool:
    """Was this written as an integer (``%d``: Integer/Boolean columns) rather than a Real (``1.0``, ``1e-7``)?"""
    return text.lstrip("-").isdigit()


def finish_crashed(path: str | Path, message: str, status_word: str = "crashed") -> tuple[int, float | None]:
    """Close the books on a CSV whose writer died: cut it to whole rows, set its status (``crashed``, or
    ``interrupted`` for a run killed after a signal); return ``(rows, time of the last row)``.

    For the supervisor, after its child ended without closing the file (nothing is done when the file is
    not in the ``running`` state, or is still locked by a live writer).
    """
    path = Path(path)
    status = _quiet_status(path)
    if status is None or status.get("status") != "running" or _running(path) == "it is still running":
        return 0, None
    try:
        with open(path, "r+b") as f:
            raw = f.read()
            good = raw.rfind(b"\n") + 1
            f.truncate(good)
    except OSError:
        return 0, None
    lines = raw[:good].splitlines()
    rows = max(0, len(lines) - 1)
    last = None
    if rows:
        try:
            last = float(lines[-1].split(b",", 1)[0])
        except ValueError:
            last = None
    try:
        write_status(path, status_word, pid=status.get("pid"), rows=rows, last_time=last, bytes=good, message=message)
    except OSError:
        pass
    return rows, last if last is None or math.isfinite(last) else None
