"""Campaigns on the real closed loop: the same table with 1 and 2 workers, through Dask and after a kill; failures
recorded without stopping the others.

Runs are shortened to 3 s (command pulse 0.5-2.5 s, uncertainty from 1.5 s) so that the file stays under half a
minute; the metrics take their timing from these parameters.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from numpy.testing import assert_allclose
from testkit.fixtures import signal_gain_ssd, write

from campaigns.executor import LocalExecutor
from campaigns.run import CampaignOptions, run_campaign
from campaigns.spec import CampaignSpec, GridAxis, Variant
from campaigns.worker import RunTask, WorkerConfig
from fmus.build import FMUS, pack_ssp
from orchestrator.cli import main
from studies.robustness import run_robustness

REPO = Path(__file__).resolve().parents[2]
SHORT = {
    "command.phi_t_on": "0.5",
    "command.phi_t_off": "2.5",
    "command.theta_t_on": "0.5",
    "command.theta_t_off": "2.5",
    "plant.t_uncertainty": "1.5",
}


@pytest.fixture(scope="module")
def ssp(build_fmu, tmp_path_factory) -> Path:
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("campaign") / "models.ssp")


def montecarlo_args(ssp: Path, out: Path, *extra: str) -> list[str]:
    """3 samples x 2 variants = 6 runs of 3 s."""
    args = ["montecarlo", str(ssp), "--samples", "3", "--seed", "7", "-o", str(out), "-q", "--no-plots"]
    args += ["--uniform", "plant.k_I=-0.3,0.3", "--uniform", "plant.dx_cg=0,0.78"]
    args += ["--variant", "IFNTSM-ESO:controller.law=2", "--variant", "NTSM-ESO:controller.law=0"]
    for name, value in SHORT.items():
        args += ["--param", f"{name}={value}"]
    return [*args, "--stop-time", "3", *extra]


@pytest.fixture(scope="module")
def reference_dir(ssp, tmp_path_factory) -> Path:
    """The folder of an uninterrupted campaign on 2 local workers."""
    out = tmp_path_factory.mktemp("reference")
    assert main(montecarlo_args(ssp, out, "--jobs", "2")) == 0
    lines = (out / "runs.csv").read_text().splitlines()
    assert len(lines) == 7 and all(",ok," in line for line in lines[1:]), lines
    assert lines[0].startswith("run_id,sample,variant,plant.k_I,plant.dx_cg,controller.law,status,error,")
    return out


@pytest.fixture
def reference(reference_dir) -> bytes:
    return (reference_dir / "runs.csv").read_bytes()


def test_one_worker_gives_the_same_table_as_two(ssp, reference, tmp_path):
    assert main(montecarlo_args(ssp, tmp_path, "--jobs", "1")) == 0
    assert (tmp_path / "runs.csv").read_bytes() == reference


@pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None, reason="Dask distributed not installed (pip install '.[cluster]')"
)
def test_a_dask_local_cluster_gives_the_same_table(ssp, reference, tmp_path):
    assert main(montecarlo_args(ssp, tmp_path, "--scheduler", "local", "--jobs", "2")) == 0
    assert (tmp_path / "runs.csv").read_bytes() == reference


def _journal_lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def test_resume_after_a_kill_gives_the_same_table(ssp, reference, tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ, TMPDIR=str(tmp_path))  # what the killed parent cannot clean up stays in tmp_path
    cmd = [sys.executable, "-m", "orchestrator", *montecarlo_args(ssp, out, "--jobs", "1")]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60.0
    while _journal_lines(out / "journal.jsonl") < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)  # no chance to write anything more
    _, err = proc.communicate(timeout=30)
    done = _journal_lines(out / "journal.jsonl")
    assert 2 <= done < 6, f"killed after {done} of 6 runs: {err.decode()[-500:]}"
    assert main(montecarlo_args(ssp, out, "--jobs", "2", "--resume")) == 0
    assert (out / "runs.csv").read_bytes() == reference
    assert _journal_lines(out / "journal.jsonl") == 6  # the finished runs were not made again


def test_resume_refuses_another_spec(ssp, reference_dir, tmp_path, capsys):
    shutil.copytree(reference_dir, tmp_path / "copy")
    assert main(montecarlo_args(ssp, tmp_path / "copy", "--resume")) == 0  # finished: nothing to run
    changed = montecarlo_args(ssp, tmp_path / "copy", "--resume")
    changed[changed.index("--seed") + 1] = "8"
    assert main(changed) == 1
    assert "holds a campaign with a different seed: resume with the same options" in capsys.readouterr().err


def _sweep(values, **kw) -> CampaignSpec:
    return CampaignSpec(
        "sweep", grid=(GridAxis("controller.h", values),), params=tuple(SHORT.items()), stop_time=3.0, **kw
    )


def test_a_failing_run_is_recorded_and_the_others_go_on(ssp, tmp_path):
    res = run_campaign(ssp, _sweep((12, 13)), tmp_path, CampaignOptions(jobs=2, series=True))
    assert res.statuses == {0: "failed", 1: "ok"}
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert "h = 12 must be a positive odd integer" in rows[1]  # the FMU's own message, not pythonfmu's
    assert (tmp_path / "series" / "000001.csv").read_text().startswith("time,")
    assert "## Failures" in res.summary.text and (tmp_path / "envelope.png").is_file()


def test_a_run_over_its_timeout_is_recorded_as_timeout(ssp, tmp_path):
    res = run_campaign(ssp, _sweep((13,)), tmp_path, CampaignOptions(jobs=1, timeout=0.05, plots=False))
    assert res.statuses == {0: "timeout"}
    assert "timeout: over 0.05 s wall clock (stopped at step" in (tmp_path / "runs.csv").read_text()


class _KillFirstWorker:
    """Progress hook that SIGKILLs the worker which delivered the first result (it is then on its next run)."""

    def start(self, total, done, counts):
        self.killed = None

    def update(self, record):
        if self.killed is None:
            self.killed = int(record["worker"].rpartition(":")[2])
            os.kill(self.killed, signal.SIGKILL)

    def close(self):
        pass


def test_a_worker_that_dies_is_replaced_and_only_its_run_is_lost(ssp, tmp_path):
    spec = _sweep((13,), variants=tuple(Variant(f"v{i}", (("plant.k_I", str(0.1 * i)),)) for i in range(3)))
    res = run_campaign(ssp, spec, tmp_path, CampaignOptions(jobs=1, progress=_KillFirstWorker(), plots=False))
    assert res.statuses == {0: "ok", 1: "failed", 2: "ok"}
    assert "worker process killed by SIGKILL during this run" in (tmp_path / "runs.csv").read_text()


def test_the_robustness_study_compares_the_three_controllers_on_the_same_samples(ssp, tmp_path):
    table, text, figures = run_robustness(ssp, tmp_path, samples=2, jobs=2, stop_time=3.0, params=tuple(SHORT.items()))
    rows = table.read_text().splitlines()
    assert rows[0].startswith("run_id,sample,variant,plant.k_I,plant.k_C,plant.dx_cg,plant.dy_cg,plant.dz_cg,")
    assert [r.split(",")[2] for r in rows[1:]] == ["IFNTSM-ESO", "IFNTSM", "NTSM-ESO"] * 2
    assert len({tuple(r.split(",")[3:8]) for r in rows[1:4]}) == 1  # one sample, three controllers
    assert "## Comparison of the variants" in text and "| metric | IFNTSM-ESO | IFNTSM | NTSM-ESO |" in text
    assert {p.name for p in figures} == {"envelope.png", "histograms.png", "scatter.png"}
    # IFNTSM runs without the observer: no ESO metrics in its rows
    header = rows[0].split(",")
    eso = header.index("eso_rms_theta")
    assert [r.split(",")[eso] == "" for r in rows[1:4]] == [False, True, False]


@pytest.mark.skipif(
    importlib.util.find_spec("pyarrow") is None, reason="pyarrow not installed (pip install '.[parquet]')"
)
def test_the_parquet_table_holds_the_csv_table(reference_dir):
    import csv

    import pyarrow.parquet as pq

    table = pq.read_table(reference_dir / "runs.parquet").to_pylist()
    with open(reference_dir / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["run_id"] for r in table] == list(range(6)) and list(table[0]) == list(rows[0])
    for a, b in zip(table, rows, strict=True):
        assert a["variant"] == b["variant"] and a["status"] == b["status"]
        assert a["peak_err_unc_theta_deg"] == float(b["peak_err_unc_theta_deg"])  # same doubles, not rounded


def test_a_worker_is_replaced_between_runs_after_its_failure_budget(ssp):
    config = WorkerConfig(ssp=str(ssp), digest="", fixed=tuple(SHORT.items()), stop_time=0.5, recycle_after=1)
    tasks = [RunTask(i, {"controller.h": h}) for i, h in enumerate((12, 12, 13))]
    out = sorted(LocalExecutor(1).map(config, tasks), key=lambda r: r["run_id"])
    assert [r["status"] for r in out] == ["failed", "failed", "ok"]
    assert all("worker process" not in r["error"] for r in out)  # retired between runs, no run lost
    assert len({r["worker"] for r in out}) == 3  # a fresh process after each failure


# ------------------------------------------------------------------------- metrics plug-ins on another SSP

PLUGIN_MODULE = """
from types import SimpleNamespace

from campaigns.metrics import MetricsPlugin


def gain_only(data, params):
    return {"gain_y_end": float(data["gain.y"][-1]), "k": float(params[("gain", "k")])}


PLUGINS = SimpleNamespace(END=MetricsPlugin("end", gain_only, required_variables=("gain.y",), focus=("k",)))
"""


@pytest.fixture
def ramp_gain(test_fmus, tmp_path) -> Path:
    """signal.y = t (a = 0, b = 1) -> gain.y = k u, 1 s in steps of 0.1 s: no aircraft variable at all."""
    return write(tmp_path, signal_gain_ssd(), test_fmus, names=("signal", "gain"))


def test_auto_takes_the_generic_plugin_on_an_ssp_that_is_not_the_aircraft(ramp_gain, tmp_path):
    spec = CampaignSpec("sweep", grid=(GridAxis("gain.k", (1.0, 2.0)),))
    res = run_campaign(ramp_gain, spec, tmp_path / "c", CampaignOptions(jobs=1))
    assert res.statuses == {0: "ok", 1: "ok"} and res.spec.metrics == "generic"
    assert json.loads((tmp_path / "c" / "spec.json").read_text())["metrics"] == "generic"
    with open(res.table, newline="") as f:
        rows = list(csv.DictReader(f))
    # y = t on t_k = k/10, k = 0..10: final 1, min 0, max 1, rms sqrt(sum t_k^2 / 11) = sqrt(3.85 / 11)
    rms = math.sqrt(3.85 / 11)
    for row, k in zip(rows, (1.0, 2.0), strict=True):
        got = [float(row[f"signal_y_{m}"]) for m in ("final", "min", "max", "rms")]
        assert_allclose(got, [1.0, 0.0, 1.0, rms], rtol=1e-14, atol=0)  # sums of 11 squares: a few roundings
        assert float(row["gain_y_max"]) == k * float(row["signal_y_max"])  # k u, exact for k = 1, 2
    assert "## Worst cases by signal_y_final" in res.summary.text  # no focus given: the first metrics


def test_a_plugin_given_as_module_attribute_runs_in_the_workers(ramp_gain, tmp_path, monkeypatch):
    (tmp_path / "my_metrics.py").write_text(PLUGIN_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))  # spawned workers start with the parent's sys.path
    spec = CampaignSpec("sweep", grid=(GridAxis("gain.k", (0.5, 3.0)),), metrics="my_metrics:PLUGINS.END")
    res = run_campaign(ramp_gain, spec, tmp_path / "c", CampaignOptions(jobs=2))
    assert res.statuses == {0: "ok", 1: "ok"}
    lines = res.table.read_text().splitlines()
    assert lines[0] == "run_id,sample,variant,gain.k,status,error,gain_y_end,k"
    assert lines[1:] == ["0,0,default,0.5,ok,,0.5,0.5", "1,1,default,3.0,ok,,3.0,3.0"]
    assert "## Worst cases by k" in res.summary.text  # the plug-in's focus
