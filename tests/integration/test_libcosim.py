"""models.ssp in another master: libcosim (libcosimpy, an independent C++ SSP/FMI co-simulation library).

libcosim loads the same ``models.ssp`` unchanged and runs it with its fixed-step algorithm, which is Jacobi: every
FMU steps from the values exchanged at the start of the step, then outputs are transferred. ``cosim run
--algorithm jacobi`` on the same file with the same 1 ms step must give the same trajectories: the IFNTSM-ESO
scenario with the +30 % uncertainty from 5 s, 15 s, every one of the 39 FMU outputs that the 42 connections
read, sample by sample at every step ``t_k = k h`` (libcosim times are integer nanoseconds, ``k * 1e6``).

Tolerance: 1e-6 of each signal's range (the agreement criterion). Measured: at most 6.8e-13 (eso.D_hat_phi), most below
1e-13: the two masters call the same FMU code with the same doubles in the same order; what remains is the
FMUs' own floating-point noise amplified by the sliding-mode loop (about 1e-16 at the first steps).

One documented difference, at t0 only: libcosim's sample of an FMU *input* at t0 is the value that input held at
the end of initialization mode. The controller computes its outputs in ``exit_initialization_mode`` (it is a
sample-and-hold of the law, evaluated from the inputs at t), so during initialization mode they still read their
initial values (0), which libcosim's initialization iterations propagate to plant.L/M/N_cmd and eso.a_* (an FMI
conformance defect of the controller, pinned by test_standards.py::test_outputs_read_in_initialization_mode_are_
the_initial_values; once it is fixed this difference disappears and the test here still holds). The
orchestrator settles the connections once more after ``fmi2ExitInitializationMode`` and records the values the
first step will use (plant.M_cmd = 519.18 N.m). libcosim transfers the same values before its first
``fmi2DoStep`` (every output agrees from the first step on, to 1e-13), so only that t0 input sample differs;
from t1 on both record the input used during the step that ended at t_k.

Parameters: libcosim applies only the first ``ParameterBinding`` of a component, so the SSD binds the plant's
scenario.ssv first and aircraft.ssv (FMU defaults only) second; every parameter of every FMU must read the same
value in both masters.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus.build import FMUS, pack_ssp
from orchestrator import simulate_ssp

libcosimpy = pytest.importorskip(
    "libcosimpy", reason="libcosimpy is not installed: pip install 'ifntsm-cosim[libcosim]' (libcosimpy==0.0.6)"
)
from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402

H_NS = 1_000_000  # 1 ms, libcosim's integer nanoseconds
H = 1e-3
STOP_NS = 15_000_000_000  # the DefaultExperiment's 15 s: the uncertainty acts from 5 s
N = STOP_NS // H_NS
RTOL = 1e-6  # of each signal's range (max - min), sample by sample (the agreement criterion; measured <= 6.8e-13)
SSD_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}


@pytest.fixture(scope="module")
def models_ssp(build_fmu, tmp_path_factory):
    fmus = {name: build_fmu(name) for name in FMUS}
    return pack_ssp(fmus, tmp_path_factory.mktemp("libcosim") / "models.ssp")


@pytest.fixture(scope="module")
def connections(models_ssp) -> list[tuple[str, str]]:
    """(source, target) as ``component.variable`` for every connection of the SSD."""
    with zipfile.ZipFile(models_ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    return [
        (f"{c.get('startElement')}.{c.get('startConnector')}", f"{c.get('endElement')}.{c.get('endConnector')}")
        for c in root.iterfind(".//ssd:Connection", SSD_NS)
    ]


def _series(obs, index: int, ref: int) -> tuple[list[int], list[int], np.ndarray]:
    """Every sample of one Real: libcosimpy 0.0.6 trims its arrays by counting zero step numbers, so step 0
    costs the last sample (docs/fmi-notes.md); the final sample comes from a second call."""
    times, steps, values = obs.time_series_real_samples(index, ref, 0, N + 1)
    t_end, s_end, v_end = obs.time_series_real_samples(index, ref, N, 1)
    return [*times, *t_end], [*steps, *s_end], np.array([*values, *v_end])


def _parameters(execution, last, index: int) -> dict[str, object]:
    """name -> value of every parameter of one slave, from the last-value observer."""
    by_type: dict[int, list] = {}
    for v in execution.slave_variables(index):
        if v.causality == CosimVariableCausality.PARAMETER.value:
            by_type.setdefault(v.type, []).append(v)
    read = {
        CosimVariableType.REAL.value: last.last_real_values,
        CosimVariableType.INTEGER.value: last.last_integer_values,
        CosimVariableType.BOOLEAN.value: last.last_boolean_values,
    }
    out = {}
    for type_, variables in by_type.items():
        values = read[type_](index, [v.reference for v in variables])
        out.update({v.name.decode(): value for v, value in zip(variables, values, strict=True)})
    return out


@pytest.fixture(scope="module")
def libcosim_run(models_ssp, connections):
    """libcosim on models.ssp for 15 s: time series of every connected variable, and every parameter."""
    log_output_level(CosimLogLevel.FATAL)  # pythonfmu's "variability" complaints
    execution = CosimExecution.from_ssp_file(str(models_ssp), step_size=H_NS)
    # the default time-series observer keeps only the last 10000 samples: size the buffer for the run
    series = CosimObserver.create_time_series(buffer_size=N + 1)
    last = CosimObserver.create_last_value()
    execution.add_observer(series)
    execution.add_observer(last)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {(comp, v.name.decode()): v.reference for comp, i in index.items() for v in execution.slave_variables(i)}
    names = sorted({n for pair in connections for n in pair})
    for name in names:
        comp, var = name.split(".")
        assert series.start_time_series(index[comp], refs[(comp, var)], CosimVariableType.REAL)
    assert execution.simulate_until(STOP_NS), libcosimpy._internal.get_last_error_message()
    samples = {}
    for name in names:
        comp, var = name.split(".")
        samples[name] = _series(series, index[comp], refs[(comp, var)])
    params = {comp: _parameters(execution, last, i) for comp, i in index.items()}
    del series, last, execution  # frees the instances and libcosim's unpacked copy of the SSP
    return samples, params


@pytest.fixture(scope="module")
def cosim_run(models_ssp, connections, libcosim_run):
    """``cosim run --algorithm jacobi`` on the same file: the connected variables and every parameter."""
    _, params = libcosim_run
    columns = sorted({n for pair in connections for n in pair})
    columns += [f"{comp}.{p}" for comp, ps in params.items() for p in ps]
    return simulate_ssp(models_ssp, algorithm="jacobi", step=H, variables=columns)


def _compare(ours: np.ndarray, theirs: np.ndarray, rows: slice = slice(None)) -> tuple[float, int | None]:
    """Largest error relative to the range of our signal, and the first row beyond RTOL (None: none)."""
    scale = float(np.ptp(ours))
    err = np.abs(theirs[rows] - ours[rows])
    bad = np.flatnonzero(err > RTOL * scale)
    rel = float(err.max() / scale) if scale > 0 else float(err.max())
    return rel, (int(bad[0]) + (rows.start or 0) if len(bad) else None)


def test_the_time_grids_are_the_same(libcosim_run, cosim_run):
    samples, _ = libcosim_run
    for name, (times, steps, _values) in samples.items():
        assert steps == list(range(N + 1)), name
        assert times == [k * H_NS for k in range(N + 1)], name
    assert len(cosim_run) == N + 1
    np.testing.assert_allclose(cosim_run["time"], np.arange(N + 1) * H, rtol=0, atol=1e-12)


def test_every_connected_output_agrees_sample_by_sample(libcosim_run, cosim_run, connections):
    samples, _ = libcosim_run
    outputs = sorted({src for src, _ in connections})
    assert len(outputs) == 39
    report, failures = [], []
    for name in outputs:
        rel, first = _compare(cosim_run[name], samples[name][2])
        report.append(f"{name}: {rel:.2e}")
        if first is not None:
            failures.append(
                f"{name} first differs at t = {first * H:.3f} s: libcosim {samples[name][2][first]!r}, "
                f"cosim {cosim_run[name][first]!r}"
            )
    assert not failures, "\n".join(failures + ["max relative errors:"] + report)


def _controller_outputs_in_initialization_mode(controller_fmu, params, inputs, tmp: Path) -> dict[str, float]:
    """What the controller's outputs read in initialization mode, given its parameters and t0 inputs."""
    md = read_model_description(str(controller_fmu))
    vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    folder = extract(str(controller_fmu), unzipdir=str(tmp / "controller"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="IfntsmController", instanceName="probe")
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        for name, value in params.items():
            ref, type_ = vr[name]
            {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean}[type_]([ref], [value])
        slave.enterInitializationMode()
        slave.setReal([vr[n][0] for n in inputs], list(inputs.values()))
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        values = dict(zip(outputs, slave.getReal([vr[n][0] for n in outputs]), strict=True))
        slave.exitInitializationMode()
        slave.terminate()
    finally:
        slave.freeInstance()
    return values


def test_connected_inputs_agree_and_differ_at_t0_only_as_explained(
    libcosim_run, cosim_run, connections, build_fmu, tmp_path
):
    samples, params = libcosim_run
    after_t0, at_t0 = [], {}
    for src, dst in connections:
        _, first = _compare(cosim_run[dst], samples[dst][2], slice(1, None))
        if first is not None:
            after_t0.append(f"{dst} differs at t = {first * H:.3f} s")
        if not math.isclose(samples[dst][2][0], cosim_run[dst][0], rel_tol=1e-12, abs_tol=1e-300):
            at_t0[dst] = src
    assert after_t0 == []
    # at t0 libcosim shows what the input held at the end of initialization mode: for the controller's
    # outputs, what they read before exit_initialization_mode computed the law
    controller_inputs = {
        dst.split(".")[1]: cosim_run[dst][0] for src, dst in connections if dst.startswith("controller.")
    }
    in_init = _controller_outputs_in_initialization_mode(
        build_fmu("controller"), params["controller"], controller_inputs, tmp_path
    )
    # exactly the inputs fed by a controller output that read differently in initialization mode differ
    expected = {
        dst
        for src, dst in connections
        if src.startswith("controller.")
        and not math.isclose(in_init[src.split(".")[1]], cosim_run[src][0], rel_tol=1e-12, abs_tol=1e-300)
    }
    assert set(at_t0) == expected, at_t0
    for dst, src in at_t0.items():
        assert samples[dst][2][0] == pytest.approx(in_init[src.split(".")[1]], rel=1e-12, abs=1e-300), dst
    # from t1 on, both record the input used during the step that ended at t_k: the source's value at t_(k-1)
    np.testing.assert_array_equal(cosim_run["plant.M_cmd"][1:], cosim_run["controller.M_cmd"][:-1])
    scale = RTOL * np.ptp(cosim_run["controller.M_cmd"])
    np.testing.assert_allclose(samples["plant.M_cmd"][2][1:], cosim_run["controller.M_cmd"][:-1], rtol=0, atol=scale)


def test_every_parameter_reads_the_same_in_both_masters(libcosim_run, cosim_run):
    _, params = libcosim_run
    assert sum(len(p) for p in params.values()) > 100
    differ = []
    for comp, values in params.items():
        for name, theirs in values.items():
            ours = cosim_run[f"{comp}.{name}"][-1]
            # both read the FMU's value after the run, parsed from the same .ssv text or the FMU's start
            same = math.isclose(float(theirs), float(ours), rel_tol=1e-15, abs_tol=0.0)
            if not same:
                differ.append(f"{comp}.{name}: libcosim {theirs!r}, cosim {ours!r}")
    assert differ == []


def test_libcosim_applies_the_scenario_binding(libcosim_run):
    """scenario.ssv is the plant's first binding (libcosim reads no other); the observer runs in the loop."""
    _, params = libcosim_run
    plant, controller = params["plant"], params["controller"]
    assert plant["k_I"] == pytest.approx(0.3) and plant["k_C"] == pytest.approx(0.3)
    assert plant["dx_cg"] == pytest.approx(0.1 * 7.8) and plant["t_uncertainty"] == pytest.approx(5.0)
    assert controller["use_eso"] is True and controller["law"] == 2  # IFNTSM-ESO, law (20)
