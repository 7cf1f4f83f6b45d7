"""fmpy's own ``simulate_fmu`` on each FMU alone, fed from input tables, against the orchestrator feeding the
same FMU the same inputs.

The orchestrator runs the closed loop of models.ssp (Jacobi, 4 s: the pulses from 2 s); every input an FMU gets
there comes from another FMU's output, recorded at every communication point. Replaying those recordings as
fmpy input tables, ``simulate_fmu`` on the FMU alone with the same parameters must reproduce every one of its
outputs at every step: same FMU code, same doubles, so the results are bit-identical in practice and the bound
is 1e-12 of each signal's range (constant signals: of their magnitude).

Conventions that make the two the same (documented in docs/other-tools.md):

- **Step semantics.** Under Jacobi, an FMU steps from t_k with the other FMUs' outputs at t_k, held over the
  step. fmpy's co-simulation loop sets the inputs at t_k (``Input.apply(t_k)``) before every ``fmi2DoStep(t_k,
  ...)``; the FMUs do not interpolate inputs (``canInterpolateInputs="false"``), so they hold them over the step.
  The table therefore has one row per communication point, ``(t_k, source output at t_k)``: fmpy interpolates
  linearly between rows, but it only evaluates the table at the rows' own times, where the weights are exactly 0
  and 1. A staircase with repeated times (``(t_k, u_{k-1}), (t_k, u_k)``) gives the same result, as long as its
  jumps lie on communication points: the FMUs declare ``canHandleVariableCommunicationStepSize``, so fmpy would
  shorten a step to end at an off-grid jump.
- **Step size.** The communication step is ``output_interval``, and fmpy passes ``communicationStepSize =
  t_{k+1} - t_k`` with ``t_k = start + k * output_interval``, which is not h in floating point for most h (with
  h = 1e-3: ``9e-3 - 8e-3 = 0.0010000000000000009``). The FMUs integrate that step faithfully, so with h = 1 ms
  the states drift apart in the last bit and the plant's D_theta (a difference quotient) by up to 2.4e-10 of its
  range. h = 2**-10 s makes every ``t_k`` and every difference exact: then both runs are bit-identical.
- **Start values** are the parameters the orchestrator applied (models.ssp's bindings), given to fmpy as
  ``start_values``; fmpy also applies the inputs at t0 in initialization mode, the orchestrator after its
  initialization fixed point: the FMUs read inputs only when stepping, so this does not matter.
"""

from __future__ import annotations

import re

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from fmus.build import FMUS, pack_ssp
from orchestrator import RunOptions, Simulation, load_ssp

H = 2.0**-10  # s: exact k*h and exact t_{k+1} - t_k (see the module docstring)
STOP = 4.0  # s, 4096 steps
RTOL = 1e-12  # same code, same inputs: only a libm differing per call could move a bit


@pytest.fixture(scope="module")
def fmus(build_fmu):
    return {name: build_fmu(name) for name in FMUS}


@pytest.fixture(scope="module")
def closed_loop(fmus, tmp_path_factory):
    """The orchestrator's Jacobi run: every variable at every step, parameters, and what feeds each input."""
    ssp = pack_ssp(fmus, tmp_path_factory.mktemp("replay") / "models.ssp")
    with load_ssp(ssp) as system, Simulation(system) as sim:
        results = sim.run(RunOptions(stop_time=STOP, step=H, algorithm="jacobi", variables=["*"]))
        params = {name: {} for name in FMUS}
        for (comp, var), assignment in system.parameters.items():
            params[comp][var] = assignment.value
        feeds = {(lk.dst, lk.dst_var): f"{lk.src}.{lk.src_var}" for lk in system.links}
        assert all(lk.identity for lk in system.links)  # no unit conversion or transformation in models.ssp
    return results, params, feeds


def _variables(fmu, causality: str) -> list[str]:
    return [v.name for v in read_model_description(str(fmu)).modelVariables if v.causality == causality]


def input_table(name: str, fmu, results, feeds) -> np.ndarray | None:
    """One row per communication point: the value each input of ``name`` was given for the step from there.

    Jacobi: the source's output at t_k. Unconnected inputs keep their value (recorded as the FMU's input).
    """
    inputs = _variables(fmu, "input")
    if not inputs:
        return None
    table = np.zeros(len(results), dtype=[("time", np.float64)] + [(n, np.float64) for n in inputs])
    table["time"] = results["time"]
    for n in inputs:
        table[n] = results[feeds.get((name, n), f"{name}.{n}")]
    return table


def _scale(signal: np.ndarray) -> float:
    return float(np.ptp(signal)) or float(np.max(np.abs(signal))) or np.finfo(float).tiny


@pytest.mark.parametrize("name", list(FMUS))
def test_simulate_fmu_reproduces_the_orchestrator(fmus, closed_loop, name):
    results, params, feeds = closed_loop
    outputs = _variables(fmus[name], "output")
    fmpy_result = fmpy.simulate_fmu(
        str(fmus[name]),
        start_time=0.0,
        stop_time=STOP,
        step_size=H,
        output_interval=H,  # the communication step of fmpy's co-simulation loop
        start_values=params[name],
        input=input_table(name, fmus[name], results, feeds),
        output=outputs,
    )
    assert len(fmpy_result) == len(results) == round(STOP / H) + 1
    np.testing.assert_array_equal(fmpy_result["time"], results["time"])  # both k * 2**-10, exact
    worst = {}
    for out in outputs:
        ours, theirs = results[f"{name}.{out}"], fmpy_result[out]
        worst[out] = float(np.max(np.abs(theirs - ours))) / _scale(ours)
    bad = {k: v for k, v in worst.items() if v > RTOL}
    assert bad == {}, f"{name}: outputs beyond {RTOL} of their range: {bad}"


def _step_sizes(fmu, h: float, n: int) -> list[float]:
    """The communicationStepSize of every fmi2DoStep fmpy makes for a run of n steps of h."""
    calls = []
    fmpy.simulate_fmu(str(fmu), stop_time=n * h, output_interval=h, fmi_call_logger=calls.append)
    return [float(m.group(1)) for c in calls if (m := re.search(r"fmi2DoStep\(.*communicationStepSize=([^,)]+)", c))]


def test_fmpy_steps_by_differences_of_grid_times(fmus):
    """Why H = 2**-10: fmpy's step sizes are t_{k+1} - t_k, not h (only exactly h for dyadic h)."""
    ms = _step_sizes(fmus["eso"], 1e-3, 20)
    assert len(ms) == 20 and any(s != 1e-3 for s in ms)  # from k = 8 on: 9e-3 - 8e-3 != 1e-3
    np.testing.assert_allclose(ms, 1e-3, rtol=1e-12)
    assert _step_sizes(fmus["eso"], H, 20) == [H] * 20


def test_a_staircase_table_with_jumps_on_the_grid_gives_the_same_result(fmus, closed_loop):
    """Rows (t_k, u_{k-1}), (t_k, u_k) (fmpy: value after the event at t_k) = one row per t_k."""
    results, params, feeds = closed_loop
    n = 512  # 0.5 s: fmpy looks up the next input event by a linear scan, quadratic in the rows
    plain = input_table("eso", fmus["eso"], results[: n + 1], feeds)
    stairs = np.concatenate([plain[:1], np.repeat(plain[1:], 2)])
    for name in plain.dtype.names[1:]:
        stairs[name][1::2] = plain[name][:-1]  # the value before the jump at t_k
    runs = [
        fmpy.simulate_fmu(str(fmus["eso"]), stop_time=n * H, output_interval=H, start_values=params["eso"], input=table)
        for table in (plain, stairs)
    ]
    assert len(runs[0]) == len(runs[1]) == n + 1  # no shortened steps: every jump is on the grid
    for out in _variables(fmus["eso"], "output"):
        np.testing.assert_array_equal(runs[0][out], runs[1][out])
        np.testing.assert_array_equal(runs[0][out], results[f"eso.{out}"][: n + 1])
