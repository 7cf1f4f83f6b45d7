"""FMI 2.0 / SSP 1.0-2.0 conformance of the master, the runner and the CLI, on FMUs and SSPs written here.

The FMUs: ``Decay`` (C, ``tests/testkit/cfmus/decay.c``, dx/dt = -a x + u; Co-Simulation and Model Exchange;
it can end the simulation with fmi2Terminated), ``Greeter`` (stock pythonfmu: String variables, a tunable and a
fixed parameter, a continuous and a discrete Real input) and the orchestrator's test FMUs (signal, gain). Each
test pins one row of the conformance table in ``docs/orchestrator.md`` (``tests/docs/test_conformance_table.py``
checks that every row names a test here).
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest
from testkit import ckit, plainkit
from testkit import fixtures as fx
from testkit import sspkit as k

from orchestrator import CosimError, SimulationError, SspError, ValidationError, load_ssp, read_results
from orchestrator.cli import main
from orchestrator.master import RunOptions, Simulation
from orchestrator.modelexchange import SolverOptions
from orchestrator.runner import FmuRunner
from orchestrator.stepping import make_grid


@pytest.fixture(scope="module")
def cfmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("conformance_fmus")
    return {
        "cs": ckit.decay_fmu(d, "cs", name="Decay"),
        "me": ckit.decay_fmu(d, "me", name="DecayME"),
        "both": ckit.decay_fmu(d, "both", name="DecayBoth"),
        "fixed": ckit.decay_fmu(d, "cs", name="DecayFixed", variable_step=False),
        "flawed": ckit.decay_fmu(d, "cs", name="DecayFlawed", flaws=tuple(ckit.FLAWS)),
        "greeter": plainkit.build_plain("Greeter", d / "plain"),
    }


def _decay_ssd(fmu: str = "Decay.fmu", *, binds=(), stop=1.0, step=0.1, implementation=None, version="1.0"):
    attrs = {"implementation": implementation} if implementation else {}
    comp = k.component("decay", fmu, [k.connector("x", "output", unit="m")], binds, **attrs)
    text = k.ssd(k.system("root", [comp]), stop=stop, step=step)
    return text.replace('version="1.0">', f'version="{version}">', 1)


def _run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------ 1. an FMU ends the run


def test_fmu_that_ends_the_simulation_ends_the_run_cleanly(cfmus, tmp_path, capsys):
    with FmuRunner(cfmus["cs"], {"t_end": 0.35}) as fmu:
        res = fmu.simulate(1.0, 0.1)
        assert fmu.ended is not None and fmu.ended.component == "Decay"
    np.testing.assert_allclose(res["time"], [0.0, 0.1, 0.2, 0.3, 0.35], rtol=0, atol=1e-15)
    np.testing.assert_allclose(res["x"], np.exp(-res["time"]), rtol=1e-14)  # exact integration of dx/dt = -x
    out = tmp_path / "ended.csv"
    code, stdout, _ = _run_cli(capsys, "simulate", cfmus["cs"], "--param", "t_end=0.35", "--step", "0.1", "-o", out)
    assert code == 0
    assert "ended: Decay ended the simulation at t=0.35 s (fmi2Terminated)" in stdout
    assert out.read_text().splitlines()[-1].startswith("0.35,")


def test_fmu_that_ends_an_ssp_run(cfmus, tmp_path, capsys):
    ssd = _decay_ssd(binds=[k.inline_values({"t_end": ("Real", 0.35)})])
    folder = k.write_ssp_dir(tmp_path / "ssp", ssd, {"decay": cfmus["cs"]})
    with load_ssp(folder) as system, Simulation(system, RunOptions(keep_array=True)) as sim:
        res = sim.run()
        assert sim.info.ended_by == "decay" and sim.info.end_time == pytest.approx(0.35, abs=1e-15)
    assert res["time"][-1] == pytest.approx(0.35, abs=1e-15)
    assert res["decay.x"][-1] == pytest.approx(math.exp(-0.35), rel=1e-14)
    code, stdout, _ = _run_cli(capsys, "run", folder, "-o", tmp_path / "run.csv")
    assert code == 0 and "ended: component 'decay' ended the simulation at t=0.35 s" in stdout


def test_discard_without_termination_stays_an_error(cfmus):
    with FmuRunner(cfmus["cs"], {"t_end": 0.35, "mode": 1}) as fmu:
        with pytest.raises(SimulationError, match="fmi2DoStep returned discard at t=0.3 s") as info:
            fmu.simulate(1.0, 0.1)
    assert info.value.results["time"][-1] == pytest.approx(0.3)


# ------------------------------------------------------------------------------- 2, 3. input tables


def test_table_default_interpolates_continuous_and_holds_discrete(cfmus, tmp_path):
    table = tmp_path / "in.csv"
    # u: a continuous Real input; level: a discrete Real input; 0.5 s twice: an event, the later row wins
    table.write_text("time,u,level\n0,0,0\n0.5,1,1\n0.5,3,5\n1,4,7\n")
    with FmuRunner(cfmus["greeter"]) as fmu:
        res = fmu.simulate(1.0, 0.25, inputs=table, outputs=["u", "level"])
        held = fmu.simulate(1.0, 0.25, inputs=table, outputs=["u", "level"], interpolation="hold")
        lin = fmu.simulate(1.0, 0.25, inputs=table, outputs=["u", "level"], interpolation="linear")
    np.testing.assert_allclose(res["u"], [0.0, 0.5, 3.0, 3.5, 4.0], rtol=1e-15)
    np.testing.assert_array_equal(res["level"], [0.0, 0.0, 5.0, 5.0, 7.0])
    np.testing.assert_array_equal(held["u"], [0.0, 0.0, 3.0, 3.0, 4.0])
    np.testing.assert_allclose(lin["level"], [0.0, 0.5, 5.0, 6.0, 7.0], rtol=1e-15)


def test_tunable_parameter_in_a_table_and_fixed_refused(cfmus, tmp_path):
    table = tmp_path / "gain.csv"
    table.write_text("time,gain,u\n0,1,1\n0.5,3,1\n")
    with FmuRunner(cfmus["greeter"]) as fmu:
        res = fmu.simulate(1.0, 0.25, inputs=table, outputs=["gain", "y"])
    np.testing.assert_array_equal(res["gain"], [1.0, 1.0, 3.0, 3.0, 3.0])  # a parameter is held
    np.testing.assert_allclose(res["y"][-1], 3.0, rtol=1e-15)  # y = gain u after the step from 0.75 s
    bad = tmp_path / "offset.csv"
    bad.write_text("time,offset\n0,1\n")
    with (
        FmuRunner(cfmus["greeter"]) as fmu,
        pytest.raises(CosimError, match="'offset' is a fixed parameter: FMI 2.0 allows only tunable parameters"),
    ):
        fmu.simulate(1.0, 0.25, inputs=bad)


# --------------------------------------------------------------------------------------------- 4. Strings


def test_string_parameters_are_set(cfmus, tmp_path):
    with FmuRunner(cfmus["greeter"], {"greeting": "hi there"}) as fmu:
        fmu.simulate(0.5, 0.25)
        assert fmu.get("message") == "hi there 2"
    ssv = k.parameter_set({"label": ("String", "from ssv")})
    ssd = _decay_ssd(binds=[k.file_binding("resources/p.ssv")])
    folder = k.write_ssp_dir(tmp_path / "ssp", ssd, {"decay": cfmus["cs"]}, {"resources/p.ssv": ssv})
    with load_ssp(folder, params=["decay.label=cli wins"]) as system:
        assert system.parameters[("decay", "label")].value == "cli wins"
    with load_ssp(folder) as system:
        assert system.parameters[("decay", "label")].value == "from ssv"


def test_string_outputs_are_recorded_as_quoted_columns(cfmus, tmp_path, capsys):
    with FmuRunner(cfmus["greeter"], {"greeting": 'say "hi", then'}) as fmu:
        res = fmu.simulate(0.5, 0.25, output=tmp_path / "fmu.csv")
    assert list(res["message"]) == ['say "hi", then 0', 'say "hi", then 1', 'say "hi", then 2']
    assert '"say ""hi"", then 2"' in (tmp_path / "fmu.csv").read_text()
    assert list(read_results(tmp_path / "fmu.csv")["message"]) == list(res["message"])
    comp = k.component("g", "Greeter.fmu", [k.connector("y", "output"), k.connector("message", "output", "String")])
    folder = k.write_ssp_dir(
        tmp_path / "ssp", k.ssd(k.system("root", [comp]), stop=0.3, step=0.1), {"g": cfmus["greeter"]}
    )
    with load_ssp(folder) as system, Simulation(system) as sim:
        r = sim.run(variables=["g.message", "g.steps"])
    assert list(r["g.message"]) == ["hello 0", "hello 1", "hello 2", "hello 3"]
    assert list(r["g.steps"]) == [0, 1, 2, 3]
    code, _, err = _run_cli(capsys, "run", folder, "-o", tmp_path / "r.csv", "--variables", "g.*")
    assert code == 0, err
    back = read_results(tmp_path / "r.csv")
    assert list(back["g.message"]) == list(r["g.message"]) and back.dtype["g.message"].kind == "O"


# ------------------------------------------------------------------------------ 5. stop not a whole step


def test_shorter_last_step_reaches_stop_exactly(cfmus, tmp_path):
    with FmuRunner(cfmus["cs"]) as fmu:
        res = fmu.simulate(1.0, 0.3)
    assert list(res["time"][-2:]) == [pytest.approx(0.9), 1.0]
    assert res["x"][-1] == pytest.approx(math.exp(-1.0), rel=1e-14)  # the last step is 0.1 s
    folder = k.write_ssp_dir(tmp_path / "ssp", _decay_ssd(step=0.3), {"decay": cfmus["cs"]})
    with load_ssp(folder) as system, Simulation(system) as sim:
        r = sim.run()
    assert r["time"][-1] == 1.0 and r["decay.x"][-1] == pytest.approx(math.exp(-1.0), rel=1e-14)


def test_step_within_1e_9_divides_and_last_row_is_stop():
    grid = make_grid(0.0, 1.0, 0.10000000001, None)
    assert grid.n_steps == 10 and grid.divides and grid.time(10) == 1.0


def test_fixed_step_fmu_refuses_a_shorter_last_step(cfmus):
    with FmuRunner(cfmus["fixed"]) as fmu, pytest.raises(CosimError) as info:
        fmu.simulate(1.0, 0.3)
    text = str(info.value)
    assert "cannot take a shorter last step" in text and "(3.333333333 steps)" in text


# ------------------------------------------------------------------------ 6. broken modelDescriptions


def test_validation_warn_runs_common_flaws(cfmus, tmp_path, capsys):
    code, _, err = _run_cli(capsys, "simulate", cfmus["flawed"], "-o", tmp_path / "a.csv")
    assert code == 1 and "--validation warn runs it anyway" in err
    code, out, err = _run_cli(capsys, "simulate", cfmus["flawed"], "--validation", "warn", "-o", tmp_path / "b.csv")
    assert code == 0 and out.startswith("ok:")
    for finding in ("must have variability", 'variability="constant"', "provides a start value"):
        assert err.count(finding) == 1, (finding, err)


def test_check_accepts_what_run_accepts(cfmus, tmp_path, capsys):
    comp = k.component("g", "Greeter.fmu", [k.connector("y", "output")])
    folder = k.write_ssp_dir(tmp_path / "ssp", k.ssd(k.system("root", [comp])), {"g": cfmus["greeter"]})
    code, out, err = _run_cli(capsys, "check", folder)
    assert code == 0 and "InitialUnknowns" in err, (out, err)
    assert _run_cli(capsys, "run", folder, "-o", tmp_path / "r.csv")[0] == 0


# ------------------------------------------------------------------------------ 7. not an SSP at all


def test_bare_fmu_and_osp_structure_are_named(cfmus, tmp_path, capsys):
    code, _, err = _run_cli(capsys, "info", cfmus["cs"])
    assert code == 1 and f"{cfmus['cs']} is an FMU, not an SSP: use `cosim simulate" in err
    osp = tmp_path / "OspSystemStructure.xml"
    osp.write_text(
        '<?xml version="1.0"?><OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure"/>'
    )
    for target in (osp, tmp_path):
        with pytest.raises(SspError, match="OSP system structure files are not SSP; "):
            load_ssp(target)


def test_fmi1_fmu_is_refused(cfmus, tmp_path):
    old = k.crafted_fmu(cfmus["cs"], tmp_path / "Old.fmu", lambda x: x.replace(b'"2.0"', b'"1.0"', 1))
    expected = r"FMI 1\.0 FMU; only FMI 2\.0 FMUs \(Co-Simulation or Model Exchange\) are supported"
    with pytest.raises(SspError, match=expected):
        FmuRunner(old)


# ------------------------------------------------------------------------------------ 8. Model Exchange


@pytest.mark.parametrize(("solver", "rtol"), [("cvode", 1e-6), ("euler", 2e-3)])
def test_model_exchange_fmu_against_the_closed_form(cfmus, solver, rtol):
    options = SolverOptions(solver, 1e-9, 1e-3 if solver == "euler" else None)
    params = {"a": 2.0, "t_kick": 0.55, "x_kick": 3.0}  # a time event inside a communication step
    with FmuRunner(cfmus["me"], params, solver=options) as fmu:
        res = fmu.simulate(1.0, 0.1)
    t = res["time"]
    exact = np.where(t < 0.55, np.exp(-2.0 * t), 3.0 * np.exp(-2.0 * (t - 0.55)))
    # CVode at rtol 1e-9: error ~1e-8; forward Euler at 1 ms: first order, 2 ms * a / 2 relative
    np.testing.assert_allclose(res["x"], exact, rtol=rtol)


def test_model_exchange_component_in_an_ssp(cfmus, tmp_path, capsys):
    binds = [k.inline_values({"a": ("Real", 0.5)})]
    ssd = _decay_ssd("DecayBoth.fmu", binds=binds, implementation="ModelExchange")
    folder = k.write_ssp_dir(tmp_path / "ssp", ssd, {"decay": cfmus["both"]})
    with load_ssp(folder) as system:
        assert system.components[0].fmu.interface == "ModelExchange"
        with Simulation(system, RunOptions(solver=SolverOptions("cvode", 1e-10))) as sim:
            res = sim.run()
    np.testing.assert_allclose(res["decay.x"], np.exp(-0.5 * res["time"]), rtol=1e-7)
    cs_only = k.write_ssp_dir(tmp_path / "cs", ssd.replace("DecayBoth", "Decay"), {"decay": cfmus["cs"]})
    with pytest.raises(ValidationError, match="implementation 'ModelExchange' asked for, but the FMU has only"):
        load_ssp(cs_only)
    code, out, _ = _run_cli(capsys, "run", folder, "--solver", "euler", "--max-solver-step", "0.001", "-o",
                            tmp_path / "me.csv")  # fmt: skip
    assert code == 0 and out.startswith("ok:")


# --------------------------------------------------------------------------------------------- 9. SSP 2.0


def test_ssp_20_file_runs_and_unsupported_elements_are_named(cfmus, tmp_path):
    ssd = _decay_ssd(version="2.0").replace("<ssc:Real", "<ssc:Float64")
    folder = k.write_ssp_dir(tmp_path / "ok", ssd, {"decay": cfmus["cs"]})
    with load_ssp(folder) as system, Simulation(system) as sim:
        assert sim.run()["decay.x"][-1] == pytest.approx(math.exp(-1.0), rel=1e-14)
    with pytest.raises(ValidationError, match=r"is not valid against the SSP 1\.0 schema"):
        load_ssp(k.write_ssp_dir(tmp_path / "v1", ssd.replace('version="2.0"', 'version="1.0"'), {"d": cfmus["cs"]}))
    bad = ssd.replace("<ssc:Float64", "<ssc:Float32")
    with pytest.raises(ValidationError, match=r"ssc:Float32 is not supported \(an FMI 3\.0 type"):
        load_ssp(k.write_ssp_dir(tmp_path / "bad", bad, {"decay": cfmus["cs"]}))


# ---------------------------------------------------------------------------------- 10. parameter mappings


def test_mapping_applies_only_mapped_names_to_every_target(test_fmus, tmp_path):
    gains = [k.component(n, "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")]) for n in ("g1", "g2")]
    sig = k.component("signal", "Signal.fmu", [k.connector("y", "output")])
    conns = [k.connection("signal.y", "g1.u"), k.connection("signal.y", "g2.u")]
    ssm = k.parameter_mapping([("k", "g1.k"), ("k", "g2.k")]).replace(
        '<ssm:MappingEntry source="k" target="g2.k"/>',
        '<ssm:MappingEntry source="k" target="g2.k"><ssc:LinearTransformation factor="2" offset="1"/>'
        "</ssm:MappingEntry>",
    )
    ssv = k.parameter_set({"k": ("Real", 3.0), "signal.a": ("Real", 100.0)})  # signal.a is not mapped
    binds = [k.file_binding("resources/p.ssv", mapping="resources/p.ssm")]
    ssd = k.ssd(k.system("root", [sig, *gains], conns, binds=binds), stop=1.0, step=0.5)
    files = {"resources/p.ssv": ssv, "resources/p.ssm": ssm}
    folder = fx.write(tmp_path, ssd, test_fmus, names=("signal", "gain"), files=files)
    with load_ssp(folder) as system:
        values = {key: a.value for key, a in system.parameters.items()}
    assert values == {("g1", "k"): 3.0, ("g2", "k"): 7.0}


# ------------------------------------------------------------------------- 11. empty startElement/endElement


def test_empty_element_attributes_mean_a_system_connector(test_fmus, tmp_path):
    sig = k.component("signal", "Signal.fmu", [k.connector("y", "output")])
    conn = '<ssd:Connection startElement="signal" startConnector="y" endElement="" endConnector="out"/>'
    ssd = k.ssd(k.system("root", [sig], [conn], sys_connectors=[k.connector("out", "output")]))
    with load_ssp(fx.write(tmp_path, ssd, test_fmus, names=("signal",))) as system:
        assert [c.name for c in system.components] == ["signal"]


# ------------------------------------------------------------------------------ 12. sources outside the SSP


def test_sources_outside_need_the_flag_and_never_in_a_zip(cfmus, tmp_path):
    (tmp_path / "fmus").mkdir()
    (tmp_path / "fmus" / "Decay.fmu").write_bytes(cfmus["cs"].read_bytes())
    ssd = _decay_ssd().replace('source="resources/Decay.fmu"', 'source="../fmus/Decay.fmu"')
    folder = k.write_ssp_dir(tmp_path / "ssp", ssd, {})
    with pytest.raises(ValidationError, match="leaves the SSP folder; refused .*--allow-outside-sources"):
        load_ssp(folder)
    with load_ssp(folder, allow_outside_sources=True) as system:
        assert any("outside the SSP folder" in w for w in system.warnings)
    zipped = k.zip_dir(folder, tmp_path / "x.ssp")
    with pytest.raises(SspError, match="unpacked SSP folders only"):
        load_ssp(zipped, allow_outside_sources=True)


# ------------------------------------------------------------------------------------- 13. cosim info


def test_info_prints_each_warning_once_and_no_component_is_an_error(cfmus, tmp_path, capsys):
    ssd = _decay_ssd(binds=[k.inline_values({"no_such": ("Real", 1.0)})])
    folder = k.write_ssp_dir(tmp_path / "ssp", ssd, {"decay": cfmus["cs"]})
    code, out, err = _run_cli(capsys, "info", folder)
    assert code == 0 and (out + err).count("parameter 'decay.no_such'") == 1, (out, err)
    empty_ssd = k.ssd(k.system("root", ['<ssd:System name="sub"/>']))  # valid SSP, but no FMU anywhere
    empty = k.write_ssp_dir(tmp_path / "empty", empty_ssd, {})
    code, out, err = _run_cli(capsys, "run", empty)
    assert code == 1 and "no FMU component: nothing to simulate" in err and "ok:" not in out


def test_archives_of_the_fmus_are_zips(cfmus):
    """The C test FMU is a plain FMU archive (what every test above relies on)."""
    with zipfile.ZipFile(cfmus["both"]) as zf:
        assert "modelDescription.xml" in zf.namelist()
