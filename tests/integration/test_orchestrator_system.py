"""Orchestrator on small test FMUs with closed-form answers: algorithms, transformations, units, parameters."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from testkit import sspkit as k
from testkit.fixtures import C_DAMP, K_SPRING, msd_exact, msd_ssd, signal_gain_ssd, write

from orchestrator import CosimError, Simulation, ValidationError, load_ssp, read_results, simulate_ssp

pytestmark = pytest.mark.usefixtures("private_tmp")

# Values that pass through one or two FMUs unchanged except for a few float operations (a + b t, a*u + b).
EXACT = dict(rtol=1e-12, atol=1e-12)


def _max_error(ssp: Path, h: float, algorithm: str) -> float:
    r = simulate_ssp(ssp, step=h, algorithm=algorithm)
    return float(np.max(np.abs(r["mass.x"] - msd_exact(r["time"]))))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_split_mass_spring_damper_converges_at_first_order(tmp_path, test_fmus, algorithm):
    ssp = write(tmp_path, msd_ssd(stop=2.0), test_fmus, ["mass", "spring"])
    errors = [_max_error(ssp, h, algorithm) for h in (0.02, 0.01, 0.005)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # A zero-order hold of the coupling force makes the global error O(h): halving h halves it. Measured
    # 1.005-1.010 (GS) and 1.016-1.032 (Jacobi); +-0.1 leaves room for the higher-order terms at these h.
    assert_allclose(orders, 1.0, atol=0.1)
    assert errors[-1] < 0.05  # and the solution is actually close (max |x| is 1 m)


def test_gauss_seidel_beats_jacobi_on_the_split_oscillator(tmp_path, test_fmus):
    ssp = write(tmp_path, msd_ssd(stop=2.0), test_fmus, ["mass", "spring"])
    # GS feeds the spring the new position in the same step; Jacobi adds a one-step delay in the loop.
    assert _max_error(ssp, 0.01, "gauss-seidel") < 0.5 * _max_error(ssp, 0.01, "jacobi")


def test_gauss_seidel_order_follows_feedthrough_not_document_order(tmp_path, test_fmus):
    a = write(tmp_path, msd_ssd(spring_first=False), test_fmus, ["mass", "spring"], folder="a")
    b = write(tmp_path, msd_ssd(spring_first=True), test_fmus, ["mass", "spring"], folder="b")
    with load_ssp(b) as system, Simulation(system) as sim:
        rb = sim.run()
        assert sim.info.order == ["mass", "spring"]  # the spring has feedthrough x, v -> F: it goes second
        forced = sim.run(order=["spring", "mass"])
        assert sim.info.order == ["spring", "mass"]
        with pytest.raises(CosimError, match="every component exactly once"):
            sim.run(order=["spring"])
    ra = simulate_ssp(a)
    assert np.array_equal(ra["mass.x"], rb["mass.x"])
    force = -K_SPRING * rb["mass.x"] - C_DAMP * rb["mass.v"]
    assert_allclose(rb["spring.F"], force, **EXACT)  # spring after mass: F from the same row's x, v
    # spring first: its output at t_{k+1} is still the force of x_k, v_k (the mass moves after it)
    assert_allclose(forced["spring.F"][1:], (-K_SPRING * forced["mass.x"] - C_DAMP * forced["mass.v"])[:-1], **EXACT)


def test_linear_transformation_is_applied_exactly(tmp_path, test_fmus):
    conn = k.connection("signal.y", "gain.u", factor=3.0, offset=-1.0)
    ssp = write(
        tmp_path,
        signal_gain_ssd(conn, signal_binds=[k.inline_values({"a": ("Real", 1.0), "b": ("Real", 2.0)})]),
        test_fmus,
    )
    gs = simulate_ssp(ssp)
    t = gs["time"]
    assert_allclose(gs["signal.y"], 1.0 + 2.0 * t, **EXACT)
    assert_allclose(gs["gain.y"], 3.0 * (1.0 + 2.0 * t) - 1.0, **EXACT)
    jac = simulate_ssp(ssp, algorithm="jacobi")
    # Jacobi: the gain steps on the signal's value at the start of the step, so it lags one step behind
    # (row 0 comes from the initialization fixed point, which has no lag).
    assert_allclose(jac["gain.y"][1:], 3.0 * (1.0 + 2.0 * t[:-1]) - 1.0, **EXACT)
    assert_allclose(jac["gain.y"][0], 2.0, **EXACT)


@pytest.mark.parametrize(
    ("src_unit", "dst_unit", "units", "expected"),
    [
        ("degC", "K", {"degC": {"K": 1, "offset": 273.15}, "K": {"K": 1}}, lambda y: y + 273.15),
        ("mm", "m", {"mm": {"m": 1, "factor": 0.001}, "m": {"m": 1}}, lambda y: 0.001 * y),
        (
            "deg",
            "rad",
            {"deg": {"rad": 1, "factor": np.pi / 180}, "rad": {"rad": 1}},
            lambda y: np.deg2rad(y),
        ),
    ],
)
def test_unit_conversion_between_connectors(tmp_path, test_fmus, src_unit, dst_unit, units, expected):
    ssd = signal_gain_ssd(
        signal_unit=src_unit,
        gain_unit=dst_unit,
        unit_defs=units,
        signal_binds=[k.inline_values({"a": ("Real", 20.0), "b": ("Real", 3.0)})],
    )
    r = simulate_ssp(write(tmp_path, ssd, test_fmus))
    assert_allclose(r["gain.y"], expected(r["signal.y"]), rtol=1e-13, atol=1e-12)


def test_unit_conversion_comes_before_the_linear_transformation(tmp_path, test_fmus):
    units = {"degC": {"K": 1, "offset": 273.15}, "K": {"K": 1}}
    conn = k.connection("signal.y", "gain.u", factor=2.0, offset=1.0)
    ssd = signal_gain_ssd(conn, signal_unit="degC", gain_unit="K", unit_defs=units)
    r = simulate_ssp(write(tmp_path, ssd, test_fmus))
    assert_allclose(r["gain.y"], 2.0 * (r["signal.y"] + 273.15) + 1.0, rtol=1e-13)  # SSP 1.0, ssc:LinearTransf.
    sup = signal_gain_ssd(
        k.connection("signal.y", "gain.u", factor=2.0, offset=1.0, suppress=True),
        signal_unit="degC",
        gain_unit="K",
        unit_defs=units,
    )
    r = simulate_ssp(write(tmp_path, sup, test_fmus, folder="suppressed"))
    assert_allclose(r["gain.y"], 2.0 * r["signal.y"] + 1.0, rtol=1e-13)


def test_incompatible_or_undefined_units_are_rejected(tmp_path, test_fmus):
    bad = signal_gain_ssd(signal_unit="s", gain_unit="m", unit_defs={"s": {"s": 1}, "m": {"m": 1}})
    with pytest.raises(ValidationError, match=r"units 's' \(s\) and 'm' \(m\) have different dimensions"):
        load_ssp(write(tmp_path, bad, test_fmus, folder="dims"))
    undefined = signal_gain_ssd(signal_unit="furlong", gain_unit="m", unit_defs={"m": {"m": 1}})
    with pytest.raises(ValidationError, match="unit 'furlong' is not defined"):
        load_ssp(write(tmp_path, undefined, test_fmus, folder="undef"))


def test_nested_system_is_flattened_through_system_connectors(tmp_path, test_fmus):
    units = {"degC": {"K": 1, "offset": 273.15}, "K": {"K": 1}}
    sub = k.system(
        "sub",
        [k.component("gain", "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")])],
        [k.connection("u_in", "gain.u"), k.connection("gain.y", "y_out")],
        sys_connectors=[k.connector("u_in", "input", unit="K"), k.connector("y_out", "output")],
        binds=[k.inline_values({"gain.k": ("Real", 2.0)})],
    )
    root = k.system(
        "root",
        [
            k.component("signal", "Signal.fmu", [k.connector("y", "output", unit="degC")]),
            sub,
            k.component("gain2", "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")]),
        ],
        [k.connection("signal.y", "sub.u_in"), k.connection("sub.y_out", "gain2.u", factor=0.5)],
    )
    ssp = write(tmp_path, k.ssd(root, unit_defs=units, stop=1.0, step=0.1), test_fmus)
    with load_ssp(ssp) as system:
        assert [c.name for c in system.components] == ["signal", "sub.gain", "gain2"]
        r = Simulation(system).run()
    assert_allclose(r["sub.gain.y"], 2.0 * (r["signal.y"] + 273.15), rtol=1e-13)
    assert_allclose(r["gain2.y"], r["sub.gain.y"] * 0.5, rtol=1e-13)


def _gain_k(tmp_path, test_fmus, folder, *, gain_binds=(), system_binds=(), files=None, **load) -> float:
    ssp = write(
        tmp_path,
        signal_gain_ssd(
            gain_binds=gain_binds,
            system_binds=system_binds,
            signal_binds=[k.inline_values({"a": ("Real", 1.0), "b": ("Real", 0.0)})],
        ),
        test_fmus,
        files=files,
        folder=folder,
    )
    with load_ssp(ssp, **load) as system, Simulation(system) as sim:
        r = sim.run(stop_time=0.2)
    return float(r["gain.y"][-1])  # gain.y = k * 1


def test_parameter_precedence(tmp_path, test_fmus):
    files = {
        "resources/k3.ssv": k.parameter_set({"k": ("Real", 3.0)}),
        "resources/gainset.ssv": k.parameter_set({"k": ("Real", 4.0)}),
        "resources/scenario_k6.ssv": k.parameter_set({"gain.k": ("Real", 6.0)}),
        "resources/factor.ssv": k.parameter_set({"gain_factor": ("Real", 2.5)}),
        "resources/map.ssm": k.parameter_mapping([("gain_factor", "k")]),
    }
    ssv, inline5 = k.file_binding("resources/k3.ssv"), k.inline_values({"k": ("Real", 5.0)})
    args = (tmp_path, test_fmus)
    assert _gain_k(*args, "default") == 1.0  # the FMU's start value
    # SSP 1.0: among bindings of one element the later in document order wins
    assert _gain_k(*args, "ssv_then_inline", gain_binds=[ssv, inline5], files=files) == 5.0
    assert _gain_k(*args, "inline_then_ssv", gain_binds=[inline5, ssv], files=files) == 3.0
    # ... and a binding on the enclosing system wins over the component's own
    assert (
        _gain_k(
            *args,
            "system_wins",
            gain_binds=[inline5],
            files=files,
            system_binds=[k.inline_values({"gain.k": ("Real", 7.0)})],
        )
        == 7.0
    )
    assert (
        _gain_k(
            *args,
            "prefix",
            system_binds=[k.file_binding("resources/gainset.ssv", prefix="gain.")],
            files=files,
        )
        == 4.0
    )
    assert (
        _gain_k(
            *args,
            "mapping",
            gain_binds=[k.file_binding("resources/factor.ssv", mapping="resources/map.ssm")],
            files=files,
        )
        == 2.5
    )
    # caller-given sets beat the SSD; single values beat the sets
    assert _gain_k(*args, "cli_set", gain_binds=[inline5], files=files, parameter_sets=["scenario_k6"]) == 6.0
    assert (
        _gain_k(
            *args,
            "cli_scenario",
            gain_binds=[inline5],
            files=files,
            parameter_sets=[("scenario", "scenario_k6")],
        )
        == 6.0
    )
    assert (
        _gain_k(
            *args,
            "cli_param",
            gain_binds=[inline5],
            files=files,
            parameter_sets=["scenario_k6"],
            params=["gain.k=8.5"],
        )
        == 8.5
    )


def test_parameter_units_are_converted(tmp_path, test_fmus):
    ssd = msd_ssd().replace(
        "<ssd:Elements>",
        k.bindings([k.file_binding("resources/x0.ssv", prefix="mass.")]) + "<ssd:Elements>",
        1,
    )
    ssd = ssd.replace(
        "<ssd:DefaultExperiment",
        k.units({"mm": {"m": 1, "factor": 0.001}, "m": {"m": 1}}) + "<ssd:DefaultExperiment",
    )
    files = {"resources/x0.ssv": k.parameter_set({"x0": ("Real", 500.0, "mm")})}
    r = simulate_ssp(write(tmp_path, ssd, test_fmus, ["mass", "spring"], files=files), stop_time=0.1)
    assert_allclose(r["mass.x"][0], 0.5, rtol=1e-15)


def test_integer_and_boolean_signals(tmp_path, test_fmus):
    ssd = signal_gain_ssd(
        extra_gain_connectors=[
            k.connector("n", "input", "Integer"),
            k.connector("enable", "input", "Boolean"),
            k.connector("n_out", "output", "Integer"),
        ],
        extra_connections=[k.connection("signal.count", "gain.n"), k.connection("signal.on", "gain.enable")],
        signal_binds=[k.inline_values({"t_on": ("Real", 0.45), "a": ("Real", 1.0), "b": ("Real", 1.0)})],
    )
    r = simulate_ssp(write(tmp_path, ssd, test_fmus), stop_time=1.0, step=0.1)
    assert r.dtype["gain.n_out"].kind == "i" and r.dtype["signal.on"].kind == "b"
    assert np.array_equal(r["gain.n_out"], np.arange(len(r)))  # the step counter, passed on in the same step
    on = r["time"] >= 0.45
    assert_allclose(r["gain.y"][on], r["signal.y"][on], **EXACT)
    assert np.all(r["gain.y"][~on] == 0.0)


def test_result_rows_at_start_interval_and_stop(tmp_path, test_fmus):
    ssp = write(tmp_path, signal_gain_ssd(), test_fmus)
    r = simulate_ssp(ssp, stop_time=1.0, step=0.1, output_interval=0.3)
    assert_allclose(r["time"], [0.0, 0.3, 0.6, 0.9, 1.0], atol=1e-12)
    assert_allclose(r["signal.y"], r["time"], atol=1e-12)  # y = 0 + 1 t, evaluated at each row's time
    r = simulate_ssp(ssp, start_time=0.5, stop_time=1.0, step=0.1)
    assert_allclose(r["time"], 0.5 + 0.1 * np.arange(6), atol=1e-12)
    assert_allclose(r["signal.y"], r["time"], atol=1e-12)  # the FMU got the start time in setupExperiment
    r = simulate_ssp(ssp, stop_time=1.0, step=0.1, variables=["signal.*", "gain.y"])
    # patterns match any variable (parameters too), in the FMU's order, pattern by pattern
    assert r.dtype.names == (
        "time",
        "signal.a",
        "signal.b",
        "signal.t_on",
        "signal.y",
        "signal.count",
        "signal.on",
        "gain.y",
    )


def test_initialization_propagates_outputs_to_a_fixed_point(tmp_path, test_fmus):
    g = [k.connector("u", "input"), k.connector("y", "output")]
    root = k.system(
        "root",
        [
            k.component("gain2", "Gain.fmu", g, [k.inline_values({"k": ("Real", 5.0)})]),
            k.component("gain1", "Gain.fmu", g, [k.inline_values({"k": ("Real", 3.0)})]),
            k.component(
                "signal",
                "Signal.fmu",
                [k.connector("y", "output")],
                [k.inline_values({"a": ("Real", 2.0), "b": ("Real", 0.0)})],
            ),
        ],
        [k.connection("signal.y", "gain1.u"), k.connection("gain1.y", "gain2.u")],
    )
    r = simulate_ssp(write(tmp_path, k.ssd(root, stop=0.1, step=0.1), test_fmus), algorithm="jacobi")
    assert_allclose(r["gain2.y"][0], 30.0, **EXACT)  # 2 -> x3 -> x5 before the first step (fmpy's runner: 0)


def test_algebraic_loop_warns_and_unconverged_initialization_warns(tmp_path, test_fmus, caplog):
    g = [k.connector("u", "input"), k.connector("y", "output")]
    two = [k.inline_values({"k": ("Real", 2.0)})]
    root = k.system(
        "root",
        [k.component("g1", "Gain.fmu", g, two), k.component("g2", "Gain.fmu", g, two)],
        [k.connection("g1.y", "g2.u"), k.connection("g2.y", "g1.u", offset=1.0)],
    )
    ssp = write(tmp_path, k.ssd(root, stop=0.1, step=0.1), test_fmus)
    with caplog.at_level(logging.WARNING, logger="orchestrator"):
        r = simulate_ssp(ssp)  # u1 = 4 u1 + 1 around the loop: the fixed-point iteration diverges
    text = caplog.text
    assert "algebraic loop between g1, g2" in text
    assert "initialization did not converge in 50 passes" in text
    assert np.all(np.isfinite(r["g1.y"]))


def test_same_results_from_zip_and_directory(tmp_path, test_fmus):
    folder = write(tmp_path, msd_ssd(), test_fmus, ["mass", "spring"])
    zipped = k.zip_dir(folder, tmp_path / "msd.ssp")
    a, b = simulate_ssp(folder), simulate_ssp(zipped)
    assert a.dtype == b.dtype
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def test_instances_are_reused_and_reset_between_runs(tmp_path, test_fmus):
    ssp = write(tmp_path, signal_gain_ssd(), test_fmus)
    with load_ssp(ssp) as system, Simulation(system) as sim:
        first = sim.run(params={"gain.k": 2.0})
        instances = dict(sim._instances)
        second = sim.run(params={"gain.k": 3.0})
        third = sim.run(params={"gain.k": 2.0})
        assert sim._instances == instances  # the same instances, fmi2Reset in between
    assert_allclose(second["gain.y"], 1.5 * first["gain.y"], **EXACT)
    assert np.array_equal(first["gain.y"], third["gain.y"])


def test_csv_matches_array_and_csv_only_mode(tmp_path, test_fmus):
    ssp = write(tmp_path, msd_ssd(stop=0.5), test_fmus, ["mass", "spring"])
    csv = tmp_path / "out" / "r.csv"
    r = simulate_ssp(ssp, output=csv)
    back = read_results(csv)
    assert back.dtype.names == r.dtype.names
    for name in r.dtype.names:
        assert np.array_equal(back[name], r[name]), name  # repr() round-trips doubles exactly
    with load_ssp(ssp) as system, Simulation(system) as sim:
        assert sim.run(keep_array=False, output=tmp_path / "only.csv") is None
    assert len(read_results(tmp_path / "only.csv")) == len(r)


def test_step_from_the_omsimulator_annotation(tmp_path, test_fmus):
    ssd = k.ssd(
        k.system("root", [k.component("signal", "Signal.fmu", [k.connector("y", "output")])]),
        stop=1.0,
        step=None,
        oms_step=0.05,
    )
    with load_ssp(write(tmp_path, ssd, test_fmus, ["signal"])) as system:
        assert system.experiment.step == 0.05
        assert len(Simulation(system).run()) == 21


def test_a_parameter_bound_to_a_system_input_feeds_what_it_is_connected_to(tmp_path, test_fmus):
    sub = k.system(
        "sub",
        [
            k.component(
                "gain",
                "Gain.fmu",
                [k.connector("u", "input"), k.connector("y", "output")],
                [k.inline_values({"k": ("Real", 3.0)})],
            )
        ],
        [k.connection("u_in", "gain.u", factor=2.0)],
        sys_connectors=[k.connector("u_in", "input")],
    )
    root = k.system("root", [sub], binds=[k.inline_values({"sub.u_in": ("Real", 5.0)})])
    r = simulate_ssp(write(tmp_path, k.ssd(root, stop=0.2, step=0.1), test_fmus, ["gain"]))
    assert_allclose(r["sub.gain.y"], 3.0 * 2.0 * 5.0, **EXACT)  # SSP: all kinds of system connectors can be bound
