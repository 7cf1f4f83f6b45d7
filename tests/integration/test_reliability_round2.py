"""Reliability, second round, in one process: paths FMU runtimes choke on, results files that cannot be written or
are shared, FMUs that point outside themselves or alias an output to an input, 32-bit Integers, option values
that used to give tracebacks, one unpack budget per run.

Each case checks the one line a user sees (or the exception a Python caller gets); ``docs/reliability.md``
lists them. The crash and signal cases, which need ``cosim`` as its own process, are in
``test_reliability_supervisor.py``.
"""

from __future__ import annotations

import os
import re
import resource
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import ArchiveLimits, CosimError, IncompleteResultsError, SspError, archive, load_ssp, read_results
from orchestrator.cli import build_parser, main
from orchestrator.results import read_status

pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]


def _errors(capsys) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.splitlines() if line.startswith("error:")]


# ------------------------------------------------------------------ temporary paths FMU runtimes choke on


@pytest.mark.parametrize("name", ["x+y", "a#b", "p%41q", "c^d", "d\u00e9j\u00e0", "with space"])
def test_a_temporary_folder_with_characters_runtimes_choke_on_is_avoided(tmp_path, test_fmus, monkeypatch, name):
    """pythonfmu decodes only %20 in its resource URI: unpacked under such a path, its FMUs segfaulted in
    fmi2Instantiate. The workspace goes to a plain-ASCII fallback instead, and is removed afterwards."""
    unsafe, safe = tmp_path / name, tmp_path / "safe_tmp"
    unsafe.mkdir()
    safe.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(unsafe))
    monkeypatch.setattr(archive, "FALLBACK_TEMP_DIRS", (str(safe),))
    monkeypatch.delenv(archive.TEMP_ENV, raising=False)
    assert archive.temp_root() == safe
    csv = tmp_path / "out.csv"
    assert main(["run", str(write(tmp_path, signal_gain_ssd(), test_fmus)), "-o", str(csv), "-q"]) == 0
    assert len(read_results(csv)) == 11
    assert list(unsafe.iterdir()) == [] and list(safe.iterdir()) == []


def test_no_safe_temporary_folder_is_one_clear_error(tmp_path, monkeypatch):
    unsafe = tmp_path / "x+y"
    unsafe.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(unsafe))
    monkeypatch.setattr(archive, "FALLBACK_TEMP_DIRS", (str(unsafe),))
    monkeypatch.delenv(archive.TEMP_ENV, raising=False)
    with pytest.raises(CosimError, match=r"has characters some FMU runtimes cannot handle .*set COSIM_TMPDIR"):
        archive.Workspace()
    monkeypatch.setenv(archive.TEMP_ENV, str(unsafe))
    with pytest.raises(CosimError, match=r"^COSIM_TMPDIR='.*x\+y': the folder for unpacked FMUs must have a plain"):
        archive.temp_root()


# ------------------------------------------------------------------------------- results files


def test_a_write_failure_is_one_line_and_the_file_ends_at_a_complete_row(tmp_path, test_fmus, private_tmp):
    """``ulimit -f`` (the CSV may not grow past 1 MB; the FMUs unpack to smaller files)."""
    ssp = write(tmp_path, signal_gain_ssd(stop=100.0, step=0.001), test_fmus)
    csv = tmp_path / "big.csv"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (2**20, 2**20))

    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "run", str(ssp), "-o", str(csv)],
        env=dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp)),
        cwd=REPO, capture_output=True, text=True, timeout=120, preexec_fn=limit,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    (line,) = [x for x in proc.stderr.splitlines() if x.startswith("error:")]
    m = re.fullmatch(
        re.escape(f"error: {csv}: cannot write results (File too large); the file ends at its last complete row, t=")
        + r"([0-9.]+) s; (\d+) later rows were not written",
        line,
    )
    assert m, line
    raw = csv.read_bytes()
    assert raw.endswith(b"\n") and len(raw) <= 2**20
    assert read_status(csv)["status"] == "failed"
    rows = read_results(csv, partial=True)
    assert rows["time"][-1] == pytest.approx(float(m.group(1)))
    assert list(private_tmp.iterdir()) == []


def test_a_second_writer_of_the_same_results_file_is_refused(tmp_path, test_fmus, capsys):
    """Two runs writing one --output interleaved into an unreadable file; now the second is refused at once."""
    from orchestrator.results import ResultWriter

    csv = tmp_path / "shared.csv"
    first = ResultWriter(["x"], ["Real"], 0, csv, keep=False)
    try:
        assert main(["run", str(write(tmp_path, signal_gain_ssd(), test_fmus)), "-o", str(csv)]) == 1
        assert _errors(capsys) == [
            f"error: {csv}: another run (pid {os.getpid()}) is writing these results; choose another output file "
            "or wait for it to end"
        ]
        with pytest.raises(IncompleteResultsError, match=r"has not finished it: it is still running"):
            read_results(csv)
        first.append(np.array([0.0, 1.0]))
    finally:
        first.close()
    assert read_results(csv)["x"].tolist() == [1.0]  # the first writer's file, untouched by the second


# ------------------------------------------------------------------------------------ hostile FMUs


def _gain_with(tmp: Path, fmus, transform) -> Path:
    folder = write(tmp, signal_gain_ssd(), fmus)
    k.crafted_fmu(fmus["gain"], folder / "resources" / "Gain.fmu", transform)
    return folder


@pytest.mark.parametrize("identifier", ["/abs/evil", "../x", "a/b"])
def test_a_model_identifier_with_a_path_is_refused_before_anything_is_loaded(tmp_path, test_fmus, capsys, identifier):
    def transform(xml: bytes) -> bytes:
        return xml.replace(b'modelIdentifier="Gain"', f'modelIdentifier="{identifier}"'.encode())

    ssp = _gain_with(tmp_path, test_fmus, transform)
    assert main(["check", str(ssp)]) == 1
    assert _errors(capsys) == [
        f"error: {ssp}/SystemStructure.ssd: component 'gain': resources/Gain.fmu: modelIdentifier '{identifier}' "
        "is not a plain file name (FMI 2.0 asks for a C identifier); refused before loading anything"
    ]


def test_an_output_aliased_to_an_input_it_does_not_depend_on_is_refused(tmp_path, test_fmus):
    """Faulty's output y (vr 4) declared with the value reference of its input u (vr 3) and dependencies="":
    it would always equal u."""

    def alias(xml: bytes) -> bytes:
        return xml.replace(b'name="y" valueReference="4"', b'name="y" valueReference="3"')

    folder = write(tmp_path, signal_gain_ssd(), test_fmus)
    bad = k.crafted_fmu(test_fmus["faulty"], tmp_path / "Faulty.fmu", alias)
    root = k.system("root", [k.component("faulty", "Faulty.fmu", [k.connector("y", "output")])])
    folder = k.write_ssp_dir(tmp_path / "alias", k.ssd(root), {"faulty": bad})
    with pytest.raises(
        CosimError,
        match=r"resources/Faulty\.fmu: output 'y' shares value reference 3 with input 'u' \(Real\), so it would "
        r"always equal that input, but the FMU declares no dependency of the one on the other; refused",
    ):
        load_ssp(folder)


def test_integer_values_beyond_32_bits_are_refused(tmp_path, test_fmus, capsys):
    """--param faulty.mode=4294967309 used to run with mode 13 (the C int wrapped)."""
    root = k.system("root", [k.component("faulty", "Faulty.fmu", [k.connector("y", "output")])])
    ssp = write(tmp_path, k.ssd(root), test_fmus, ["faulty"])
    assert main(["check", str(ssp), "--param", "faulty.mode=4294967309"]) == 1
    assert _errors(capsys) == [
        f"error: {ssp}/SystemStructure.ssd: parameter 'faulty.mode' (from --param): 4294967309 is outside FMI's "
        "32-bit Integer range [-2147483648, 2147483647]"
    ]
    assert main(["check", str(ssp), "--param", "faulty.mode=2147483647"]) == 0


# ----------------------------------------------------------------------- option values and SSD text


def test_values_that_gave_tracebacks_are_one_line(tmp_path, test_fmus, capsys):
    ssp = write(tmp_path, signal_gain_ssd(), test_fmus)
    csv = tmp_path / "o.csv"
    assert main(["run", str(ssp), "-o", str(csv), "--stop-time", "1e308"]) == 1
    assert _errors(capsys) == [
        "error: [0, 1e+308] s in steps of 0.1 s is inf steps, more than a run can take (9.01e+15); choose a "
        "larger step or a shorter interval"
    ]
    assert main(["check", str(ssp), "--max-unpacked-mb", "nan"]) == 2
    assert "--max-unpacked-mb: 'nan' is not a finite number" in capsys.readouterr().err
    nul = write(
        tmp_path, signal_gain_ssd().replace("resources/Gain.fmu", "resources/Ga%00in.fmu"), test_fmus, folder="n"
    )
    assert main(["check", str(nul)]) == 1
    assert _errors(capsys) == [
        f"error: {nul}/SystemStructure.ssd: {nul}/SystemStructure.ssd line 2: component 'gain': source "
        "'resources/Ga%00in.fmu' contains a NUL byte "
        "(%00); refused"
    ]


@pytest.mark.parametrize("text", ["-1e3", "-1000", "-1.5e+2", "-.5", "-inf"])
def test_negative_numbers_are_option_values(text):
    args = build_parser().parse_args(["run", "x.ssp", "--start-time", text, "--step", "0.1"])
    assert args.start_time == float(text) and args.step == 0.1


# -------------------------------------------------------------------------------------------- archives


def test_one_unpack_budget_covers_the_ssp_and_its_fmus(tmp_path, test_fmus):
    """Each FMU used to get a full budget of its own (two 60 MiB FMUs passed a 100 MB limit)."""
    ssp = k.zip_dir(write(tmp_path, signal_gain_ssd(), test_fmus), tmp_path / "sg.ssp")
    ssp_unpacked = sum(i.file_size for i in zipfile.ZipFile(ssp).infolist())
    fmu_unpacked = sum(i.file_size for i in zipfile.ZipFile(test_fmus["gain"]).infolist())
    # enough for the SSP and one FMU on its own, not for the SSP and both FMUs
    limit = ArchiveLimits(max_total_bytes=ssp_unpacked + fmu_unpacked + fmu_unpacked // 2)
    with load_ssp(ssp, limits=limit) as system:
        with pytest.raises(SspError, match=r"MiB already unpacked for this run, over the limit of"):
            from orchestrator import Simulation

            Simulation(system).run()
    with load_ssp(ssp) as system:  # the default budget holds all three
        assert system.workspace.budget.used == ssp_unpacked


def test_an_archive_declaring_too_many_entries_is_refused_before_its_directory_is_read(tmp_path):
    path = tmp_path / "many.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", b"<x/>")
    data = bytearray(path.read_bytes())
    at = data.rfind(b"PK\x05\x06")
    struct.pack_into("<HH", data, at + 8, 60000, 60000)  # entries on this disk, in all
    path.write_bytes(bytes(data))
    expected = r"many\.ssp: the archive declares 60000 entries .* more than the limit of 50000; refused before reading"
    with pytest.raises(SspError, match=expected):
        load_ssp(path)


def test_cosim_plot_of_a_failed_run_plots_its_rows_and_says_so(tmp_path, test_fmus, capsys):
    values = {"mode": ("Integer", 2), "t_fault": ("Real", 0.5)}  # raises in the step from 0.5 s
    root = k.system(
        "root", [k.component("faulty", "Faulty.fmu", [k.connector("y", "output")], [k.inline_values(values)])]
    )
    ssp = write(tmp_path, k.ssd(root, stop=1.0, step=0.1), test_fmus, ["faulty"])
    csv = tmp_path / "f.csv"
    assert main(["run", str(ssp), "-o", str(csv)]) == 1
    capsys.readouterr()
    assert main(["plot", str(csv), "-o", str(tmp_path / "f.png")]) == 0
    warning = [x for x in capsys.readouterr().err.splitlines() if x.startswith("warning:")]
    assert len(warning) == 1 and warning[0].startswith(f"warning: {csv}: incomplete results, the run failed (6 rows")
    assert warning[0].endswith("; plotting the 6 rows written")
