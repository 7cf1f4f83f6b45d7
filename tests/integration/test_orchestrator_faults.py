"""Faults during a run: FMU errors, discards, exceptions, NaN/Inf outputs; bad run settings and parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import (
    CosimError,
    Simulation,
    SimulationError,
    ValidationError,
    load_ssp,
    read_results,
    simulate_ssp,
)

pytestmark = pytest.mark.usefixtures("private_tmp")

RAISE, NAN, INF, RAISE_AT_INIT = 2, 3, 4, 5  # 1 (a pythonfmu discard) ends the run: test_conformance.py


def faulty_ssp(tmp_path: Path, fmus, mode: int, t_fault: float = 0.5) -> Path:
    root = k.system(
        "root",
        [
            k.component("signal", "Signal.fmu", [k.connector("y", "output")]),
            k.component(
                "faulty",
                "Faulty.fmu",
                [k.connector("u", "input"), k.connector("y", "output")],
                [k.inline_values({"mode": ("Integer", mode), "t_fault": ("Real", t_fault)})],
            ),
            k.component("gain", "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")]),
        ],
        [k.connection("signal.y", "faulty.u"), k.connection("faulty.y", "gain.u")],
    )
    return write(tmp_path, k.ssd(root, stop=1.0, step=0.1), fmus, ["signal", "faulty", "gain"])


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        (
            RAISE,
            r"^faulty: fmi2DoStep returned fatal at t=0\.5 s: .*RuntimeError\('deliberate exception at t=0\.5'\)",
        ),
        (NAN, r"^faulty\.y: fmi2GetReal returned NaN at t=0\.6 s$"),
        (INF, r"^faulty\.y: fmi2GetReal returned Inf at t=0\.6 s$"),
    ],
)
def test_fault_stops_the_run_with_one_clear_line_and_keeps_results(tmp_path, test_fmus, mode, expected):
    ssp = faulty_ssp(tmp_path, test_fmus, mode)
    csv = tmp_path / "partial.csv"
    with load_ssp(ssp) as system:
        sim = Simulation(system)
        with pytest.raises(SimulationError, match=expected) as info:
            sim.run(output=csv)
        assert sim._instances is None  # every instance was terminated and freed
    err = info.value
    assert err.component == "faulty" and "\n" not in str(err)
    on_disk = read_results(csv, partial=True)  # a failed run's rows: read on request
    # rows 0.0 .. 0.5 were complete before the step from 0.5 failed (or produced the bad value at 0.6)
    np.testing.assert_allclose(on_disk["time"], np.arange(6) * 0.1, atol=1e-12)
    assert np.array_equal(on_disk["faulty.y"], err.results["faulty.y"])
    assert np.all(np.isfinite(on_disk["faulty.y"]))


def test_exception_at_initialization(tmp_path, test_fmus):
    with pytest.raises(
        SimulationError,
        match=r"^faulty: fmi2ExitInitializationMode returned fatal at t=0 s: .*"
        r"deliberate failure in exit_initialization_mode",
    ):
        simulate_ssp(faulty_ssp(tmp_path, test_fmus, RAISE_AT_INIT))


def test_a_failed_run_does_not_spoil_the_next(tmp_path, test_fmus):
    ssp = faulty_ssp(tmp_path, test_fmus, RAISE)
    with load_ssp(ssp) as system, Simulation(system) as sim:
        with pytest.raises(SimulationError):
            sim.run()
        r = sim.run(params={"faulty.mode": 0})  # instances are created anew after a fatal error
    assert len(r) == 11 and np.all(np.isfinite(r["gain.y"]))


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"step": 0.0}, r"step 0 s must be > 0"),
        ({"step": -0.1}, r"step -0\.1 s must be > 0"),
        ({"stop_time": 0.0}, r"stop time 0 s must be after start time 0 s"),
        ({"start_time": 2.0}, r"stop time 1 s must be after start time 2 s"),
        ({"output_interval": 0.25}, r"output interval 0\.25 s is not a multiple of the step 0\.1 s"),
        ({"algorithm": "rk4"}, r"unknown algorithm 'rk4'"),
        ({"variables": ["nothing.*"]}, r"--variables 'nothing\.\*' matches no variable"),
    ],
)
def test_bad_run_settings(tmp_path, test_fmus, kwargs, expected):
    with pytest.raises(CosimError, match=expected):
        simulate_ssp(write(tmp_path, signal_gain_ssd(stop=1.0, step=0.1), test_fmus), **kwargs)


def test_missing_stop_time_or_step(tmp_path, test_fmus):
    ssd = signal_gain_ssd(stop=1.0, step=0.1).replace(' stopTime="1.0"', "")
    with pytest.raises(CosimError, match="no stop time; give --stop-time"):
        simulate_ssp(write(tmp_path, ssd, test_fmus, folder="nostop"))
    ssd = signal_gain_ssd(stop=1.0, step=None)
    with pytest.raises(CosimError, match="no step size; give --step"):
        simulate_ssp(write(tmp_path, ssd, test_fmus, folder="nostep"))


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        (
            ["gain.k=12"],
            r"parameter 'gain\.k' = 12\.0 \(from --param\) is above the FMU's declared maximum 10",
        ),
        (["gain.k=-11"], r"is below the FMU's declared minimum -10"),
        (["gain.k=fast"], r"parameter 'gain\.k' \(from --param\): 'fast' is not a valid Real value"),
        (
            ["signal.count=3"],
            r"parameter 'signal\.count' = 3 \(from --param\) cannot be set \(causality output",
        ),
        (["gain.kk=1"], r"parameter 'gain\.kk' \(from --param\) matches no variable"),
        (["gain.k"], r"--param 'gain\.k': expected COMPONENT\.VARIABLE=VALUE"),
        (
            {"gain.enable": 1.5},
            r"parameter 'gain\.enable' \(from params\): Real value 1\.5 for a Boolean variable",
        ),
        ({"gain.n": 2.5}, r"Real value 2\.5 for an Integer variable"),
    ],
)
def test_bad_parameters(tmp_path, test_fmus, params, expected):
    with pytest.raises(CosimError, match=expected):
        load_ssp(write(tmp_path, signal_gain_ssd(), test_fmus), params=params).close()


def test_bad_parameters_in_the_ssd_are_listed_together(tmp_path, test_fmus):
    binds = [k.inline_values({"k": ("Integer", 3), "n": ("Real", 1.5), "enable": ("Integer", 1), "kk": ("Real", 1)})]
    with pytest.raises(ValidationError) as info:
        load_ssp(write(tmp_path, signal_gain_ssd(gain_binds=binds), test_fmus))
    text = str(info.value)
    assert "2 problems" in text  # k: an Integer for a Real is fine (widening); 'kk' is ignored with a warning
    assert "parameter 'gain.n' (from inline binding on 'gain'): Real value 1.5 for an Integer variable" in text
    assert "parameter 'gain.enable' (from inline binding on 'gain'): Integer value 1 for a Boolean variable" in text


def test_unknown_parameter_set(tmp_path, test_fmus):
    files = {"resources/plus.ssv": k.parameter_set({"gain.k": ("Real", 2.0)})}
    ssp = write(tmp_path, signal_gain_ssd(), test_fmus, files=files)
    with pytest.raises(
        CosimError,
        match=r"parameter set 'minus' not found in the SSP \(the SSP has: "
        r"resources/plus\.ssv\)",
    ):
        load_ssp(ssp, parameter_sets=[("scenario", "minus")])


def test_an_fmi2error_status_stops_the_run(tmp_path, test_fmus, monkeypatch):
    # pythonfmu cannot return fmi2Error (exceptions become fmi2Fatal), so inject it: gain's doStep returns 3
    # from t = 0.3 on, after really stepping.
    import orchestrator.plan as plan

    original = plan.Unit.__init__

    def patched(self, name, inst, check_finite):
        original(self, name, inst, check_finite)
        if name == "gain":
            real = self.do_step
            self.do_step = lambda c, t, h, flag: 3 if t.value > 0.25 else real(c, t, h, flag)  # t: c_double

    monkeypatch.setattr(plan.Unit, "__init__", patched)
    with load_ssp(write(tmp_path, signal_gain_ssd(), test_fmus)) as system:
        sim = Simulation(system)
        with pytest.raises(SimulationError, match=r"^gain: fmi2DoStep returned error at t=0\.3 s$") as info:
            sim.run()
        assert sim._instances is None
    assert len(info.value.results) == 4  # rows 0, 0.1, 0.2, 0.3
