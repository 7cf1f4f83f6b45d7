"""``cosim replace``: one component's FMU swapped, what still fits kept, the rest dropped and listed."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import load_ssp, read_results
from orchestrator.cli import main
from orchestrator.replace import replace_component

pytestmark = pytest.mark.usefixtures("private_tmp")


@pytest.fixture
def ssp(tmp_path, test_fmus) -> Path:
    """signal.y -> gain.u; gain.k = 3 bound inline and 4 in the unbound set resources/plus.ssv."""
    files = {"resources/plus.ssv": k.parameter_set({"gain.k": ("Real", 4.0)})}
    text = signal_gain_ssd(gain_binds=[k.inline_values({"k": ("Real", 3.0)})])
    return write(tmp_path, text, test_fmus, files=files)


def test_replace_keeps_what_fits_and_lists_the_rest(ssp, tmp_path, test_fmus, capsys):
    out = tmp_path / "faulty.ssp"
    assert main(["replace", str(ssp), "gain", str(test_fmus["faulty"]), "--output", str(out)]) == 0
    text = capsys.readouterr().out
    assert "gain: now resources/Faulty.fmu; 1 connections kept" in text
    assert "dropped 1 parameter values of inline (no such variable): gain.k" in text
    assert "dropped 1 parameter values of resources/plus.ssv (no such variable): gain.k" in text
    assert f"ok: {out}: 2 components, 1 connections" in text
    names = zipfile.ZipFile(out).namelist()
    assert "resources/Faulty.fmu" in names and "resources/Gain.fmu" not in names  # the old FMU is unused
    assert "resources/plus.ssv" not in names  # emptied and bound by nothing
    with load_ssp(out) as system:
        assert [lk.describe() for lk in system.links] == ["signal.y -> gain.u"]
        assert not [w for w in system.warnings if "gain.k" in w]  # no stale binding left to warn about
    res = tmp_path / "r.csv"
    assert main(["run", str(out), "-o", str(res), "-q"]) == 0
    r = read_results(res)
    assert "gain.y" in r.dtype.names and r.size == 11


def test_map_renames_a_connector_and_keeps_its_connection(ssp, tmp_path, test_fmus):
    report = replace_component(ssp, "gain", test_fmus["spring"], tmp_path / "spring", mapping={"u": "x"})
    assert report.renamed_connectors == [("u", "x")]
    assert report.kept_connections == ["signal.y -> gain.x"]
    assert [c.partition(":")[0] for c in report.dropped_connectors] == ["y"]  # SpringDamper outputs F, not y
    assert report.kept_parameters == 2 and report.dropped_parameters == []  # its k takes both values
    assert report.unconnected_inputs == ["v"]
    with load_ssp(tmp_path / "spring") as system:
        assert system.parameters[("gain", "k")].value == pytest.approx(3.0, abs=0.0)
        assert [lk.describe() for lk in system.links] == ["signal.y -> gain.x"]


def test_dropped_connections_are_listed(tmp_path, test_fmus):
    """A connection to a connector the new FMU lacks goes, named (here gain.y -> the spring's v)."""
    text = signal_gain_ssd(extra_connections=[k.connection("gain.y", "mass.F")])
    mass = k.component("mass", "Mass.fmu", [k.connector("F", "input")])
    text = text.replace("</ssd:Elements>", mass + "</ssd:Elements>")
    src = write(tmp_path, text, test_fmus)
    report = replace_component(src, "gain", test_fmus["spring"], tmp_path / "new.ssp")
    assert report.dropped_connections == ["signal.y -> gain.u", "gain.y -> mass.F"]
    assert report.kept_connections == []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["gian"], "no component 'gian' (did you mean 'gain'?)"),
        (["gain", "--map", "u=xx"], "--map: the new FMU SpringDamper.fmu has no variable 'xx' (did you mean 'x'?)"),
        (["gain", "--map", "uu=x"], "--map: component 'gain' has no connector 'uu' (did you mean 'u'?)"),
    ],
)
def test_errors_name_the_fix(ssp, tmp_path, test_fmus, capsys, args, message):
    comp, *rest = args
    argv = ["replace", str(ssp), comp, str(test_fmus["spring"]), "-o", str(tmp_path / "x.ssp"), *rest]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not (tmp_path / "x.ssp").exists()


def test_refuses_to_overwrite_its_input(tmp_path, test_fmus):
    src = k.zip_dir(write(tmp_path, signal_gain_ssd(), test_fmus), tmp_path / "in.ssp")
    before = src.read_bytes()
    assert main(["replace", str(src), "gain", str(test_fmus["spring"]), "-o", str(src)]) == 1
    assert src.read_bytes() == before


def test_map_is_a_usage_error_without_equals(ssp, tmp_path, test_fmus):
    assert main(["replace", str(ssp), "gain", str(test_fmus["spring"]), "-o", str(tmp_path / "x"), "--map", "u"]) == 2


def test_result_is_byte_stable(ssp, tmp_path, test_fmus):
    """Every file but the SSD and the edited parameter sets is copied unchanged."""
    out = tmp_path / "copy"
    replace_component(ssp, "gain", test_fmus["spring"], out, mapping={"u": "x"})
    assert (out / "resources" / "Signal.fmu").read_bytes() == (ssp / "resources" / "Signal.fmu").read_bytes()
    assert (out / "resources" / "SpringDamper.fmu").read_bytes() == test_fmus["spring"].read_bytes()
