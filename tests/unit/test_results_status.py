"""orchestrator.results: the status file, the writer's lock, write failures, the 0.4 s timer (no FMU involved)."""

from __future__ import annotations

import errno
import os
import time

import numpy as np
import pytest

from orchestrator import results
from orchestrator.errors import CosimError, IncompleteResultsError, InterruptedRun, ResultsWriteError
from orchestrator.results import ResultWriter, read_results, read_status


def rows(n: int, cols: int = 2) -> np.ndarray:
    return np.column_stack([np.arange(n) * 0.1, *(np.arange(n) * (j + 1.5) for j in range(cols))])


def test_a_complete_run_is_read_and_its_status_matches(tmp_path):
    path = tmp_path / "r.csv"
    w = ResultWriter(["a", "b"], ["Real", "Real"], 0, path, keep=False, flush_every=3)
    for row in rows(10):
        w.append(row)
    w.close()
    status = read_status(path)
    assert status["status"] == "complete" and status["rows"] == 10 and status["bytes"] == path.stat().st_size
    assert status["last_time"] == pytest.approx(0.9)
    assert len(read_results(path)) == 10


@pytest.mark.parametrize(
    ("error", "word"),
    [(CosimError("faulty: fmi2DoStep returned error"), "failed"), (InterruptedRun(15, 0.3), "interrupted")],
)
def test_a_run_that_ended_early_is_read_only_on_request(tmp_path, error, word):
    path = tmp_path / "r.csv"
    w = ResultWriter(["a", "b"], ["Real", "Real"], 0, path, keep=False)
    for row in rows(4):
        w.append(row)
    w.close(error)
    with pytest.raises(IncompleteResultsError, match=rf"incomplete results, the run {word} \(4 rows, up to t=0\.3 s\): "
                       + str(error).replace("(", r"\(").replace(")", r"\)")) as info:  # fmt: skip
        read_results(path)
    assert info.value.status == word and info.value.last_time == pytest.approx(0.3)
    assert len(read_results(path, partial=True)) == 4


def test_a_file_still_written_or_whose_writer_died_is_not_complete(tmp_path):
    path = tmp_path / "r.csv"
    w = ResultWriter(["a", "b"], ["Real", "Real"], 0, path, keep=False, flush_every=2)
    for row in rows(5):
        w.append(row)
    with pytest.raises(IncompleteResultsError, match=r"has not finished it: it is still running"):
        read_results(path)
    assert len(read_results(path, partial=True)) == 4  # two full blocks on disk, the fifth row in memory
    os.close(w._file.fd)  # the writer's process dies: its lock goes with it
    with pytest.raises(IncompleteResultsError, match=r"has not finished it: it crashed or was killed"):
        read_results(path)


def test_a_csv_without_status_is_read_unless_its_last_row_is_torn(tmp_path):
    path = tmp_path / "other.csv"
    path.write_text("time,x\n0.0,1.0\n0.1,2.0\n")
    assert len(read_results(path)) == 2
    path.write_text("time,x\n0.0,1.0\n0.1,2.")
    with pytest.raises(IncompleteResultsError, match=r"the last row is cut short"):
        read_results(path)
    assert read_results(path, partial=True)["x"].tolist() == [1.0]


def test_a_complete_file_changed_afterwards_is_refused(tmp_path):
    path = tmp_path / "r.csv"
    w = ResultWriter(["a"], ["Real"], 0, path, keep=False)
    w.append(np.array([0.0, 1.0]))
    w.close()
    with open(path, "a") as f:
        f.write("0.1,2.0\n")
    with pytest.raises(IncompleteResultsError, match=r"changed since the run wrote it"):
        read_results(path)


class _FullDisk:
    """``os`` with a write that fails with ENOSPC once ``room`` bytes are written (the rest is the real os)."""

    def __init__(self, room: int):
        self.room = room

    def __getattr__(self, name):
        return getattr(os, name)

    def write(self, fd, data):
        if len(data) > self.room:
            n = os.write(fd, bytes(data[: self.room]))  # a partial write, then the disk is full
            self.room = 0
            if n:
                return n
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(data)
        return os.write(fd, data)


def test_a_full_disk_stops_with_one_message_and_the_file_ends_at_a_whole_row(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    w = ResultWriter(["a", "b"], ["Real", "Real"], 0, path, keep=False, flush_every=10)
    monkeypatch.setattr(results, "os", _FullDisk(room=300))
    with pytest.raises(ResultsWriteError) as info:
        for row in rows(100):
            w.append(row)
    err = info.value
    assert str(err).startswith(f"{path}: cannot write results (No space left on device); the file ends at its last "
                               "complete row, t=")  # fmt: skip
    monkeypatch.setattr(results, "os", os)
    w.close(err)
    raw = path.read_bytes()
    assert raw.endswith(b"\n")
    back = read_results(path, partial=True)
    assert back["time"][-1] == pytest.approx(err.last_time) and len(back) + err.lost_rows == 20
    assert read_status(path)["status"] == "failed"
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))


def test_rows_reach_the_disk_within_the_timer_period_when_rows_are_slow(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "FLUSH_SECONDS", 0.05)
    path = tmp_path / "slow.csv"
    w = ResultWriter(["a"], ["Real"], 0, path, keep=False, flush_every=1000)
    try:
        for k in range(3):
            w.append(np.array([k * 0.1, float(k)]))
            time.sleep(0.15)  # a slow step: the timer ticked meanwhile
        w.append(np.array([0.3, 3.0]))  # the first row after a tick writes the block
        assert len(read_results(path, partial=True)) == 4
    finally:
        w.close()
