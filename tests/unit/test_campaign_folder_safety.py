"""campaigns.store: one process per campaign folder (a lock), and a failed write leaves no ``*.tmp`` and the journal
whole (no FMU involved)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from campaigns import store
from campaigns.errors import CampaignError
from campaigns.store import CampaignFolder

REPO = Path(__file__).resolve().parents[2]


def test_a_second_process_working_in_a_campaign_folder_is_refused(tmp_path):
    """Two concurrent --resume of one campaign both ran the same runs; the second is now refused."""
    code = (
        "import sys, time\nfrom campaigns.store import CampaignFolder\n"
        "CampaignFolder(sys.argv[1]).lock()\nprint('locked', flush=True)\ntime.sleep(60)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "locked"
        expected = (
            rf"another cosim process \(pid {holder.pid}\) is working in this campaign folder; wait for it to end "
            r"\(then --resume\) or use another --output-dir"
        )
        with pytest.raises(CampaignError, match=expected):
            CampaignFolder(tmp_path).lock()
    finally:
        holder.kill()
        holder.wait()
    folder = CampaignFolder(tmp_path)
    folder.lock()  # the lock went with its process
    CampaignFolder(tmp_path).lock()  # the same process may hold it through several objects
    folder.unlock()


def test_a_failed_write_removes_its_temporary_file_and_names_the_journal(tmp_path, monkeypatch):
    def full(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(store.os, "replace", full)
    with pytest.raises(CampaignError, match=r"runs\.csv: cannot write \(No space left on device\); every finished "
                       r"run is in .*journal\.jsonl: free some space and continue with --resume"):  # fmt: skip
        store.write_atomic(tmp_path / "runs.csv", "a,b\n")
    assert list(tmp_path.iterdir()) == []


def test_a_journal_line_that_cannot_be_written_is_cut_back(tmp_path, monkeypatch):
    folder = CampaignFolder(tmp_path)
    folder.record({"run_id": 0, "status": "ok", "error": "", "metrics": {}}, None)
    whole = folder.journal_path.read_bytes()

    def fsync_fails(fd):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(store.os, "fsync", fsync_fails)
    with pytest.raises(CampaignError, match=r"journal\.jsonl: cannot write"):
        folder.record({"run_id": 1, "status": "ok", "error": "", "metrics": {}}, None)
    monkeypatch.undo()
    assert folder.journal_path.read_bytes() == whole
    assert set(folder.read_journal()) == {0}
    folder.close()
