"""The FMU test harness (orchestrator.testing, orchestrator.runner) on small FMUs with closed-form answers.

Test FMUs (tests/testkit/fmus): Mass (m x'' = F, exact for a force held over the step), Gain (y = k u with
direct feedthrough, Integer/Boolean pass-through, k declared in [-10, 10]), Signal (y = a + b t, a step
counter), Faulty (y = u + t until t_fault, then discard, exception (fmi2Fatal) or NaN). Every test runs with
``private_tmp``: it fails if anything is left in the temporary directory, so every test also checks cleanup.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import read_results
from orchestrator.errors import CosimError, SimulationError
from orchestrator.runner import simulate_fmu
from orchestrator.testing import FmuHarness, assert_results_close, fmu_harness  # noqa: E402,F401

pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]
DISCARD, RAISE, NAN, END = 1, 2, 3, 12  # cosimtest_faulty modes


def test_constant_force_gives_the_closed_form(test_fmus):
    """The doc's first example: m = 2 kg, F = 4 N, x(0) = 1 m: x = 1 + t^2, v = 2 t, exactly per held step."""
    with FmuHarness(test_fmus["mass"], params={"m": 2.0}) as mass:
        res = mass.simulate(stop_time=1.0, step=0.01, inputs={"F": 4.0})
    assert res.dtype.names == ("time", "x", "v")  # every output by default
    # exact ZOH integration; 100 steps of float rounding: 1e-12 relative is generous
    assert_results_close(res, {"time": res["time"], "x": 1.0 + res["time"] ** 2, "v": 2 * res["time"]}, rtol=1e-12)


def test_simulate_fmu_opens_runs_and_frees(test_fmus, tmp_path):
    out = tmp_path / "mass.csv"
    res = simulate_fmu(test_fmus["mass"], stop_time=0.5, step=0.1, params={"m": 2.0}, inputs={"F": 4.0}, output=out)
    np.testing.assert_allclose(res["x"], 1.0 + res["time"] ** 2, rtol=1e-12)
    np.testing.assert_array_equal(read_results(out)["x"], res["x"])  # the CSV reads back bit-identically
    assert len(simulate_fmu(test_fmus["mass"])) == 1001  # no DefaultExperiment: 0 .. 1 s at 1 ms


def test_time_column_is_t0_plus_k_h(test_fmus):
    with FmuHarness(test_fmus["signal"], params={"a": 1.0, "b": 2.0}) as sig:
        res = sig.simulate(start_time=0.3, stop_time=3.3, step=0.1, outputs=["y", "count"])
    assert np.array_equal(res["time"], 0.3 + np.arange(31) * 0.1)  # the grid's own doubles, not 0.3 + 0.1 + ...
    assert np.array_equal(res["count"], np.arange(31)) and res["count"].dtype == np.int64
    # the FMU computes y at t_k + h (its own end of step), which may differ from t_{k+1} in the last bit
    np.testing.assert_allclose(res["y"], 1.0 + 2.0 * res["time"], rtol=1e-15, atol=0)


def test_inputs_are_set_before_each_row_and_held_over_the_step(test_fmus):
    """Row t_k shows a direct-feedthrough output for the inputs at t_k; the mass integrates u(t_k) held."""
    with FmuHarness(test_fmus["gain"], params={"k": 3.0}) as gain:
        res = gain.simulate(stop_time=1.0, step=0.1, inputs={"u": np.sin}, outputs=["u", "y"])
    np.testing.assert_array_equal(res["u"], np.sin(res["time"]))
    np.testing.assert_array_equal(res["y"], 3.0 * np.sin(res["time"]))
    h, F = 0.1, np.cos(0.1 * np.arange(11))
    with FmuHarness(test_fmus["mass"], params={"x0": 0.0}) as mass:
        res = mass.simulate(stop_time=1.0, step=h, inputs={"F": F})  # an array: one value per grid time
    x = v = 0.0
    for k in range(10):  # the exact solution for F held at F[k] over [t_k, t_k+1]
        x, v = x + v * h + 0.5 * F[k] * h**2, v + F[k] * h
    assert res["x"][-1] == pytest.approx(x, rel=1e-14) and res["v"][-1] == pytest.approx(v, rel=1e-14)


def test_an_array_input_needs_one_value_per_grid_time(test_fmus):
    with FmuHarness(test_fmus["mass"]) as mass:
        with pytest.raises(CosimError, match=r"input 'F': array of 10 values; the grid has 11 points"):
            mass.simulate(stop_time=1.0, step=0.1, inputs={"F": np.zeros(10)})


def test_table_hold_and_linear(test_fmus):
    table = (np.array([0.25, 0.9, 0.9, 2.0]), np.array([1.0, 2.0, 5.0, 6.0]))  # a jump at 0.9 s
    with FmuHarness(test_fmus["gain"]) as gain:
        held = gain.simulate(stop_time=2.4, step=0.3, inputs={"u": table}, outputs=["y"], interpolation="hold")
        lin = gain.simulate(stop_time=2.4, step=0.3, inputs={"u": table}, outputs=["y"], interpolation="linear")
    # t = 0, 0.3, 0.6, 0.9 (3 * 0.3 = 0.8999999999999999: the 0.9 s row counts as reached), 1.2, ..., 2.4
    np.testing.assert_array_equal(held["y"], [1.0, 1.0, 1.0, 5.0, 5.0, 5.0, 5.0, 6.0, 6.0])
    expected = [1.0, 1.0 + 0.05 / 0.65, 1.0 + 0.35 / 0.65, 5.0, 5.0 + 0.3 / 1.1, 5.0 + 0.6 / 1.1, 5.0 + 0.9 / 1.1]
    np.testing.assert_allclose(lin["y"], [*expected, 6.0, 6.0], rtol=1e-14)


def test_csv_table_drives_integer_and_boolean_inputs(test_fmus, tmp_path):
    csv = tmp_path / "signals.csv"
    csv.write_text("n,enable,time,u\n1,true,0,0.5\n4,false,0.5,-1\n7,true,1.0,2\n")
    with FmuHarness(test_fmus["gain"], params={"k": 2.0}) as gain:
        res = gain.simulate(stop_time=1.0, step=0.25, inputs=csv, interpolation="linear")
    assert res.dtype["n_out"] == np.int64 and res.dtype["positive"] == np.bool_
    np.testing.assert_array_equal(res["n_out"], [1, 1, 4, 4, 7])  # Integers hold even with "linear"
    # u interpolates (0.5, -0.25, -1, 0.5, 2), enable holds (true until 0.5 s, then false, true at 1 s)
    np.testing.assert_allclose(res["y"], [1.0, -0.5, 0.0, 0.0, 4.0], atol=1e-15)  # 2 u while enabled, else 0
    np.testing.assert_array_equal(res["positive"], [True, False, False, True, True])


def test_inputs_combine_a_table_and_a_mapping(test_fmus):
    table = np.array([(0.0, 1.0), (0.5, 3.0)], dtype=[("time", float), ("u", float)])
    with FmuHarness(test_fmus["gain"]) as gain:
        res = gain.simulate(stop_time=1.0, step=0.5, inputs=[table, {"n": 9}], outputs=["y", "n_out"])
        with pytest.raises(CosimError, match="input 'u' is given twice"):
            gain.simulate(stop_time=1.0, step=0.5, inputs=[table, {"u": 1.0}])
    np.testing.assert_array_equal(res["y"], [1.0, 3.0, 3.0])
    np.testing.assert_array_equal(res["n_out"], [9, 9, 9])


@pytest.mark.parametrize(
    "inputs, message",
    [
        ({"uu": 1.0}, "no variable 'uu' (did you mean 'u'?)"),
        ({"y": 1.0}, "'y' is not an input (causality 'output') (inputs: u, n, enable; parameters: k)"),
        ({"u": (np.array([0.0, 1.0, 0.5]), np.zeros(3))}, "table times must not decrease (row 2: 0.5 s after 1 s)"),
        ({"u": (np.array([0.0, 1.0]), np.array([0.0, np.nan]))}, "non-finite value nan in column 'u' at t = 1 s"),
        ({"enable": "maybe"}, "input enable: 'maybe' is not a valid Boolean value"),
        ({"n": 1.5}, "input n: Real value 1.5 for an Integer variable"),
    ],
)
def test_bad_inputs_are_one_clear_error(test_fmus, inputs, message):
    with FmuHarness(test_fmus["gain"]) as gain:
        with pytest.raises(CosimError) as info:
            gain.simulate(stop_time=1.0, step=0.5, inputs=inputs)
    assert str(info.value).startswith("Gain.fmu: ") and message in str(info.value), str(info.value)


def test_parameters_are_typed_from_the_model_description(test_fmus):
    with FmuHarness(test_fmus["gain"], params={"k": 2}) as gain:  # an int sets a Real
        assert gain.simulate(1.0, 0.5, inputs={"u": 1.0})["y"][-1] == 2.0
        res = gain.simulate(1.0, 0.5, inputs={"u": 1.0}, params={"k": "-3.5"})  # per run; text parsed as Real
        assert res["y"][-1] == -3.5
        # the declared range [-10, 10] is the FMU's business: the harness passes 20 on
        assert gain.simulate(1.0, 0.5, inputs={"u": 1.0}, params={"k": 20.0})["y"][-1] == 20.0
    for params, message in [
        ({"kk": 1.0}, "Gain.fmu: no variable 'kk' (did you mean 'k'?)"),
        ({"k": True}, "Gain.fmu: parameter k: Boolean value True for a Real variable"),
        ({"k": "fast"}, "Gain.fmu: parameter k: 'fast' is not a valid Real value"),
        ({"u": 1.0}, "Gain.fmu: 'u' is an input: drive it with inputs=, not params="),
        ({"y": 1.0}, "Gain.fmu: 'y' (output, continuous) cannot be set"),
    ]:
        with pytest.raises(CosimError) as info:
            FmuHarness(test_fmus["gain"], params=params)
        assert str(info.value).startswith(message), str(info.value)


def test_outputs_by_name_and_pattern(test_fmus):
    with FmuHarness(test_fmus["gain"]) as gain:
        assert gain.simulate(1.0, 0.5).dtype.names == ("time", "y", "n_out", "positive")
        assert gain.simulate(1.0, 0.5, outputs=["n*", "k"]).dtype.names == ("time", "n", "n_out", "k")
        with pytest.raises(CosimError, match=r"'z\*' matches no numeric or String variable"):
            gain.simulate(1.0, 0.5, outputs=["z*"])


def test_step_by_step(test_fmus):
    with FmuHarness(test_fmus["mass"], params={"m": 0.5}) as mass:
        with pytest.raises(CosimError, match=r"call initialize\(\)"):
            mass.step(0.1)
        mass.initialize(start_time=1.0, inputs={"F": 1.0})
        assert mass.get("x", "v") == (1.0, 0.0) and mass.time == 1.0
        with pytest.raises(CosimError, match="give the step size h"):
            mass.step()
        assert mass.step(0.1) == 1.0 + 0.1
        mass.set(F=-1.0)
        assert mass.step() == 1.0 + 2 * 0.1  # the last step size again; t0 + k h
        # x = 1 + a h^2/2 + (a h) h - a h^2/2 with a = 2 m/s^2 then -2 m/s^2: 1 + a h^2
        assert mass.get("x") == pytest.approx(1.0 + 2.0 * 0.1**2, rel=1e-15)
        with pytest.raises(CosimError, match="'m' is a fixed parameter: only inputs and tunable parameters"):
            mass.set(m=2.0)
        with pytest.raises(CosimError, match="step 0 s must be a finite number > 0"):
            mass.step(0.0)
        res = mass.run(stop_time=1.5, step=0.1, outputs=["x"])  # continue: rows from 1.2 s
        np.testing.assert_array_equal(res["time"], 1.0 + np.arange(2, 6) * 0.1)


def test_a_fixed_step_fmu_refuses_a_changed_step(test_fmus, tmp_path):
    fmu = tmp_path / "FixedGain.fmu"
    with zipfile.ZipFile(test_fmus["gain"]) as src, zipfile.ZipFile(fmu, "w") as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                flag = b"canHandleVariableCommunicationStepSize="
                data = data.replace(flag + b'"true"', flag + b'"false"')
            out.writestr(info, data)
    with FmuHarness(fmu) as gain:
        gain.initialize()
        gain.step(0.1)
        with pytest.raises(CosimError, match="canHandleVariableCommunicationStepSize=false; keep the step 0.1 s"):
            gain.step(0.2)
        assert len(gain.simulate(1.0, 0.5)) == 3  # a new run may choose its step


def test_simulate_again_resets_the_fmu(test_fmus):
    with FmuHarness(test_fmus["signal"]) as sig:
        first = sig.simulate(1.0, 0.1)
        sig.step(0.1)  # leave it mid-run
        again = sig.simulate(1.0, 0.1)
    np.testing.assert_array_equal(again, first)  # count restarts at 0: fmi2Reset, then initialization
    assert first["count"][-1] == 10


def test_state_save_restore_and_serialize(test_fmus):
    """The harness's state calls and clock; the project's FMUs' hidden states: tests/fmu/test_fmu_state.py."""
    u = {"u": lambda t: np.sin(3 * t)}  # Faulty (mode 0): y = u + t, every variable a plain attribute
    with FmuHarness(test_fmus["faulty"]) as fmu, FmuHarness(test_fmus["faulty"], name="fresh") as fresh:
        fmu.initialize()
        fmu.run(0.5, 0.01, inputs=u)
        state = fmu.get_state()
        data = fmu.serialize_state(state)
        first = fmu.run(1.0, inputs=u)
        fmu.set_state(state)
        assert fmu.time == 50 * 0.01  # the clock went back with the state
        again = fmu.run(1.0, inputs=u)
        fmu.free_state(state)
        with pytest.raises(CosimError, match="was freed"):
            fmu.set_state(state)
        restored = fresh.deserialize_state(data)
        with pytest.raises(CosimError, match="a deserialized state carries no time"):
            fresh.set_state(restored)
        fresh.set_state(restored, time=0.5)  # a never initialized instance, restored from the bytes
        assert fresh.get("y") == first["y"][0]
        third = fresh.run(1.0, 0.01, inputs=u)
    np.testing.assert_array_equal(again, first)  # same instance, same code, same inputs: bit-identical
    np.testing.assert_array_equal(third, first)


def test_a_state_the_fmu_cannot_restore_is_a_clear_error(test_fmus):
    # pythonfmu saves every registered variable and restores it through its setter; Mass.x is a read-only
    # property, so this FMU claims canGetAndSetFMUstate but cannot honour it
    with FmuHarness(test_fmus["mass"]) as mass:
        mass.initialize()
        state = mass.get_state()
        with pytest.raises(SimulationError) as info:
            mass.set_state(state)
    assert str(info.value).startswith("Mass: fmi2SetFMUstate returned fatal: ")
    assert "property 'x' of 'Mass' object has no setter" in str(info.value)


def test_cleanup_when_an_assertion_fails_inside_the_block(test_fmus, private_tmp):
    with pytest.raises(AssertionError, match="deliberate") as info:
        with FmuHarness(test_fmus["faulty"], params={"mode": RAISE, "t_fault": 0.2}) as fmu:
            with pytest.raises(SimulationError):
                fmu.simulate(1.0, 0.1)
            assert list(private_tmp.iterdir())  # the FMU is unpacked there while the harness is open
            raise AssertionError("deliberate failure of a test inside the with block")
    assert fmu.closed and fmu.instance is None
    assert not list(private_tmp.iterdir())  # removed (private_tmp checks again at teardown)
    notes = getattr(info.value, "__notes__", [])  # the FMU's log, for the test report
    assert any("FMU log of Faulty" in n and "deliberate exception" in n for n in notes), notes


def test_construction_errors_leave_nothing_behind(test_fmus, tmp_path):
    (tmp_path / "not.fmu").write_bytes(b"no zip")
    with pytest.raises(CosimError, match="not.fmu: not a zip archive"):
        FmuHarness(tmp_path / "not.fmu")
    with pytest.raises(CosimError, match="missing.fmu: file not found"):
        FmuHarness(tmp_path / "missing.fmu")


def test_discard_names_call_time_and_message_and_keeps_the_rows(test_fmus):
    # pythonfmu answers fmi2Terminated = true for every discard, but the FMU logged an fmi2Error for it: a failure
    with FmuHarness(test_fmus["faulty"], params={"mode": DISCARD, "t_fault": 0.5}) as fmu:
        with pytest.raises(SimulationError) as info:
            fmu.simulate(1.0, 0.1, inputs={"u": 1.0})
        err = info.value
        assert (err.component, err.call, err.status) == ("Faulty", "fmi2DoStep", "discard")
        assert err.time == pytest.approx(0.5, abs=1e-12)
        assert "deliberate discard at t=0.5" in str(err) and "deliberate discard" in fmu.log_text()
        assert len(err.results) == 6  # rows 0 .. 0.5 s (y is 0 before the first step, then u + t)
        np.testing.assert_allclose(err.results["y"][1:], 1.0 + err.results["time"][1:], rtol=1e-15)


def test_discard_with_fmi2terminated_ends_the_run_and_keeps_the_rows(test_fmus):
    # do_step returned False with no error logged: pythonfmu answers fmi2GetBooleanStatus(fmi2Terminated) true,
    # FMI 2.0's way for an FMU to end the simulation, so the run ends cleanly at its fmi2LastSuccessfulTime
    with FmuHarness(test_fmus["faulty"], params={"mode": END, "t_fault": 0.5}) as fmu:
        res = fmu.simulate(1.0, 0.1, inputs={"u": 1.0})
        assert fmu.ended.component == "Faulty" and fmu.ended.time == pytest.approx(0.5, abs=1e-12)
        assert "end of the test signal" in fmu.log_text()
    assert len(res) == 6  # rows 0 .. 0.5 s (y is 0 before the first step, then u + t)
    np.testing.assert_allclose(res["y"][1:], 1.0 + res["time"][1:], rtol=1e-15)


def test_fatal_instance_is_abandoned_and_the_next_run_gets_a_fresh_one(test_fmus):
    with FmuHarness(test_fmus["faulty"], params={"mode": RAISE, "t_fault": 0.3}) as fmu:
        with pytest.raises(SimulationError) as info:
            fmu.simulate(1.0, 0.1)
        assert info.value.status == "fatal" and fmu.instance.fatal
        res = fmu.simulate(1.0, 0.1, params={"mode": 0}, inputs={"u": 2.0})  # a new instance, re-extracted
        np.testing.assert_allclose(res["y"][1:], 2.0 + res["time"][1:], rtol=1e-15)
    assert fmu.closed  # and the abandoned instance was never called again (no crash at exit either)


def test_non_finite_output_is_an_error_unless_allowed(test_fmus):
    params = {"mode": NAN, "t_fault": 0.25}
    with FmuHarness(test_fmus["faulty"], params=params) as fmu:
        with pytest.raises(SimulationError, match=r"^Faulty.y: fmi2GetReal returned NaN at t=0.3 s"):
            fmu.simulate(1.0, 0.1)
    with FmuHarness(test_fmus["faulty"], params=params, check_finite=False) as fmu:
        res = fmu.simulate(1.0, 0.1)
    assert np.isnan(res["y"][3:]).all() and np.isfinite(res["y"][:3]).all()


def test_the_fixture_closes_what_it_opened(fmu_harness, test_fmus):  # noqa: F811 (the imported fixture)
    gain = fmu_harness(test_fmus["gain"], params={"k": 2.0})  # no with: teardown closes it
    res = gain.simulate(1.0, 0.1, inputs={"u": lambda t: t})
    assert_results_close(res, {"time": res["time"], "y": 2.0 * res["time"]}, rtol=1e-12)
    with fmu_harness(test_fmus["gain"]) as other:
        other.initialize()
    assert other.closed and not gain.closed


USER_TESTS = """
import pytest
from orchestrator.testing import assert_results_close

OPENED = []


def test_fixture_from_the_plugin(fmu_harness):
    gain = fmu_harness(GAIN, params={"k": 2.0})
    OPENED.append(gain)
    res = gain.simulate(stop_time=1.0, step=0.1, inputs={"u": lambda t: t})
    assert_results_close(res, {"time": res["time"], "y": 2.0 * res["time"]}, rtol=1e-12)


def test_closed_at_teardown():
    assert OPENED and OPENED[0].closed


def test_fails_inside_the_block(fmu_harness):
    with fmu_harness(GAIN) as gain:
        gain.initialize()
        assert gain.get("y") == 1.0, "deliberate"
"""


def test_pytest_plugin_serves_a_users_test_file(test_fmus, tmp_path, private_tmp):
    """A user's test file, the fixture loaded as the plugin (-p, as the pytest11 entry point does)."""
    (tmp_path / "test_user.py").write_text(f"GAIN = {str(test_fmus['gain'])!r}\n" + USER_TESTS)
    env = dict(os.environ, PYTEST_DISABLE_PLUGIN_AUTOLOAD="1", PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "orchestrator.testing", "-p", "no:cacheprovider", "test_user.py"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "1 failed, 2 passed" in proc.stdout and "deliberate" in proc.stdout, proc.stdout
    assert not list(private_tmp.iterdir())  # the failed test's FMU was freed and removed too


def test_the_package_registers_the_plugin_and_keeps_it_light():
    text = (REPO / "pyproject.toml").read_text()  # (tomllib is 3.11+; the package supports 3.10)
    section = text[text.index("[project.entry-points.pytest11]") :].split("\n[", 1)[0]
    assert 'cosim = "orchestrator.testing"' in section.splitlines()
    code = "import sys, orchestrator.testing; print(sorted({'matplotlib', 'scipy'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr  # imported by every pytest run: no heavy modules
