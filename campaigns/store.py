"""The campaign folder: what is written, when, and how it is read back on ``--resume``.

Layout of ``--output-dir``::

    .lock            held (flock) by the process working in the folder: a second one (a concurrent --resume)
                     is refused instead of running the same runs again
    spec.json        the CampaignSpec, with the metrics plug-in used (resume refuses a different one)
    samples.csv      the sample design (resume refuses it if regenerating it gives other values)
    journal.jsonl    one JSON line per finished run, in completion order, flushed and fsynced as it comes
    runs.csv         the table: one row per run sorted by run_id (rewritten from the journal at the end,
                     on interrupt and on resume, so that it never depends on completion order)
    runs.parquet     the same table, when pyarrow is installed
    timings.csv      run_id, status, wall_time and cpu_time [s], worker (host:pid): how the runs went, not what
                     they gave
    attitude/        <run_id>.npy: time and attitude every envelope_interval, for the envelope plot
    series/          <run_id>.csv: full time series (--series)
    summary.md, *.png

Every file but the journal is written under a temporary name in the folder and renamed; a write that fails (a
full disk) removes its temporary file and stops the campaign with one line, the journal intact (resume continues
it). Floats in runs.csv are written with ``repr`` (they read back to the same double), so two campaigns with the same
spec give byte-identical tables whatever the number of workers or the executor.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path

try:
    import fcntl as _fcntl
except ImportError:  # pragma: no cover - not on Windows: no folder lock
    _fcntl = None

import numpy as np

from .errors import CampaignError
from .spec import CampaignSpec, RunSpec, design_csv, format_value

OWN_FILES = ("spec.json", "samples.csv", "journal.jsonl", "runs.csv", "runs.parquet", "timings.csv", "summary.md")
OWN_DIRS = ("attitude", "series")
LOCK_NAME = ".lock"
_HELD: dict[tuple[int, str], list] = {}  # (pid, folder) -> [lock fd, holders in this process]
FIGURES = ("histograms.png", "scatter.png", "envelope.png")


class CampaignFolder:
    """One campaign's folder (see the module docstring)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.spec_path = self.path / "spec.json"
        self.samples_path = self.path / "samples.csv"
        self.journal_path = self.path / "journal.jsonl"
        self.table_path = self.path / "runs.csv"
        self.parquet_path = self.path / "runs.parquet"
        self.timings_path = self.path / "timings.csv"
        self.attitude_dir = self.path / "attitude"
        self.series_dir = self.path / "series"
        self._journal = None
        self._lock_fd: int | None = None

    def lock(self) -> None:
        """Hold the folder for this process (``.lock``, flock); CampaignError if another process holds it.

        Per process, not per object: several CampaignFolder objects of one process share the lock.
        """
        if self._lock_fd is not None or _fcntl is None:
            return
        key = (os.getpid(), os.path.realpath(self.path))
        if key in _HELD:
            _HELD[key][1] += 1
            self._lock_fd = _HELD[key][0]
            return
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise CampaignError(f"{self.path}: cannot use the campaign folder ({exc.strerror})") from None
        try:
            _fcntl.flock(fd, _fcntl.LOCK_EX | _fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip()
            os.close(fd)
            who = f" (pid {holder})" if holder else ""
            raise CampaignError(
                f"{self.path}: another cosim process{who} is working in this campaign folder; wait for it to end "
                "(then --resume) or use another --output-dir"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        _HELD[key] = [fd, 1]
        self._lock_fd = fd

    def unlock(self) -> None:
        """Let the folder go (the last holder in this process releases the flock; the file stays: removing it
        would race with a process about to lock it)."""
        if self._lock_fd is None:
            return
        self._lock_fd = None
        key = (os.getpid(), os.path.realpath(self.path))
        held = _HELD.get(key)
        if held is not None:
            held[1] -= 1
            if held[1] <= 0:
                del _HELD[key]
                os.close(held[0])

    # -- creating and reopening

    def create(self, spec: CampaignSpec, overwrite: bool = False) -> None:
        """Start a new campaign here; refuse to mix with another one unless ``overwrite``."""
        self.lock()
        if self.spec_path.exists() or self.journal_path.exists():
            if not overwrite:
                raise CampaignError(
                    f"{self.path} already holds a campaign: continue it with --resume, replace it with "
                    "--overwrite, or choose another --output-dir"
                )
            self._remove_own()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            write_atomic(self.spec_path, spec.to_json())
            write_atomic(self.samples_path, design_csv(spec))
        except OSError as exc:
            raise CampaignError(f"{self.path}: cannot write the campaign folder ({exc.strerror})") from None

    def reopen(self, spec: CampaignSpec) -> None:
        """Continue the campaign here: the stored spec and design must be those of ``spec``."""
        self.lock()
        if not self.spec_path.is_file():
            raise CampaignError(f"{self.path}: no campaign to resume (no spec.json); start it without --resume")
        try:
            stored = CampaignSpec.from_json(self.spec_path.read_text())
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CampaignError(f"{self.spec_path}: unreadable campaign spec ({exc})") from None
        diff = stored.differences(spec)
        if diff:
            raise CampaignError(
                f"{self.path} holds a campaign with a different {', '.join(diff)}: resume with the same "
                "options (see spec.json) or use another --output-dir"
            )
        if self.samples_path.is_file() and self.samples_path.read_text() != design_csv(spec):
            raise CampaignError(
                f"{self.samples_path}: the seed now gives other samples (numpy version changed?); "
                "the campaign cannot be resumed here"
            )

    def stored_metrics(self) -> str | None:
        """The metrics plug-in of the campaign here (``None``: no readable ``spec.json``), for ``--resume``."""
        try:
            return CampaignSpec.from_json(self.spec_path.read_text()).metrics
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def _remove_own(self) -> None:
        for name in (*OWN_FILES, *FIGURES):
            (self.path / name).unlink(missing_ok=True)
        for name in OWN_DIRS:
            shutil.rmtree(self.path / name, ignore_errors=True)

    # -- the journal

    def read_journal(self) -> dict[int, dict]:
        """Finished runs by run_id (a later line for the same run wins); a torn last line is dropped."""
        if not self.journal_path.is_file():
            return {}
        raw = self.journal_path.read_bytes()
        # only newline-terminated lines are complete: a tail without one was cut by a kill mid-write
        complete = raw[: raw.rfind(b"\n") + 1]
        records: dict[int, dict] = {}
        for i, line in enumerate(complete.splitlines()):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                records[int(rec["run_id"])] = rec
            except (ValueError, KeyError, TypeError):
                raise CampaignError(f"{self.journal_path}: line {i + 1} is corrupt; remove it to resume") from None
        if len(complete) < len(raw):
            with open(self.journal_path, "r+b") as f:
                f.truncate(len(complete))
        return records

    def record(self, rec: dict, attitude: np.ndarray | None) -> None:
        """Store one finished run: its attitude first, then its journal line (flushed and fsynced)."""
        if attitude is not None:
            self.attitude_dir.mkdir(exist_ok=True)
            path = self.attitude_dir / f"{rec['run_id']:06d}.npy"
            tmp = path.with_suffix(".tmp.npy")
            try:
                np.save(tmp, attitude)
                os.replace(tmp, path)
            except OSError as exc:
                tmp.unlink(missing_ok=True)
                raise _write_error(path, exc, self.journal_path) from None
        if self._journal is None:
            self._journal = open(self.journal_path, "ab")
        line = (json.dumps(rec) + "\n").encode("utf-8")  # key order kept: it orders the metric columns
        size = self._journal.tell()
        try:
            self._journal.write(line)
            self._journal.flush()
            os.fsync(self._journal.fileno())
        except OSError as exc:  # the line is torn or absent: cut the journal back to its last whole line
            self._journal.close()
            self._journal = None
            with open(self.journal_path, "r+b") as f:
                f.truncate(size)
            raise _write_error(self.journal_path, exc, self.journal_path) from None

    def close(self) -> None:
        if self._journal is not None:
            try:
                self._journal.close()
            except OSError:
                pass  # every line was flushed and fsynced as it came
            self._journal = None

    def attitude(self, run_id: int) -> np.ndarray | None:
        path = self.attitude_dir / f"{run_id:06d}.npy"
        return np.load(path) if path.is_file() else None

    # -- the table

    def write_table(self, spec: CampaignSpec, runs: Sequence[RunSpec], records: dict[int, dict]) -> list[str]:
        """Rewrite runs.csv (and runs.parquet, timings.csv) from the records, sorted by run_id; return columns."""
        done = [r for r in runs if r.run_id in records]
        metrics = metric_columns(records[r.run_id] for r in done)
        params = [*spec.sampled_names, *spec.variant_names]
        columns = ["run_id", "sample", "variant", *params, "status", "error", *metrics]
        rows = []
        for r in done:
            rec = records[r.run_id]
            values = {**r.values, **r.variant_params}
            m = rec.get("metrics") or {}
            rows.append(
                [r.run_id, r.sample, r.variant, *(values.get(p) for p in params), rec["status"], rec["error"]]
                + [m.get(k) for k in metrics]
            )
        write_atomic(self.table_path, _csv_text(columns, rows))
        timing_cols = ["run_id", "status", "wall_time", "cpu_time", "worker"]
        timings = [[records[r.run_id].get(c, "") if c != "run_id" else r.run_id for c in timing_cols] for r in done]
        write_atomic(self.timings_path, _csv_text(timing_cols, timings))
        write_parquet(self.parquet_path, columns, rows)
        return columns


def metric_columns(records: Iterable[dict]) -> list[str]:
    """Metric names in order of first appearance (records in run_id order: deterministic)."""
    return list(dict.fromkeys(k for rec in records for k in (rec.get("metrics") or {})))


def _csv_text(columns: Sequence[str], rows: Iterable[Sequence]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([format_value(x) for x in row])
    return buf.getvalue()


def _write_error(path: Path, exc: OSError, journal: Path) -> CampaignError:
    return CampaignError(
        f"{path}: cannot write ({exc.strerror or exc}); every finished run is in {journal}: free some space and "
        "continue with --resume"
    )


def write_atomic(path: Path, text: str) -> None:
    """Write ``path`` under a temporary name, then rename; on failure remove the temporary file (CampaignError)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _write_error(path, exc, path.with_name("journal.jsonl")) from None


def write_parquet(path: Path, columns: Sequence[str], rows: Sequence[Sequence]) -> Path | None:
    """The table as Parquet when pyarrow is installed (numbers float64/int64, the rest strings); else None."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    arrays = {}
    for j, name in enumerate(columns):
        col = [row[j] for row in rows]
        kinds = {type(x) for x in col if x is not None}
        if kinds <= {int} and kinds:
            arrays[name] = pa.array(col, type=pa.int64())
        elif kinds <= {int, float, bool}:
            arrays[name] = pa.array([None if x is None else float(x) for x in col], type=pa.float64())
        else:
            arrays[name] = pa.array([None if x is None else str(x) for x in col], type=pa.string())
    tmp = path.with_name(path.name + ".tmp")
    try:
        pq.write_table(pa.table(arrays), tmp)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _write_error(path, exc, path.with_name("journal.jsonl")) from None
    return path
