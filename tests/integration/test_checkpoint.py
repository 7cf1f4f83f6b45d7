"""Whole-simulation checkpoints (``orchestrator.checkpoint``) on the closed loop: a run started from a checkpoint of
the nominal prefix gives the same bytes and arrays as the run from t0 with a nonzero k_I, k_C and CG offset
(both algorithms, both FMI editions, a warm and a fresh Simulation), and every run a checkpoint cannot serve is
refused with one line naming the parameter or the component.

Runs are 1.5 s with the uncertainty from 1 s (the checkpoint at 0.999 s) to keep the file fast.
"""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator import (
    CosimError,
    Simulation,
    check_supported,
    declared_acts_from,
    last_step_before,
    load_ssp,
    make_grid,
    read_results,
    save_checkpoint,
)

STOP = 1.5
T_UNC = {"plant.t_uncertainty": 1.0}
SAMPLE = {
    **T_UNC,
    "plant.k_I": 0.25,
    "plant.k_C": -0.2,
    "plant.dx_cg": 0.5,
    "plant.dy_cg": 0.1,
    "plant.dz_cg": -0.1,
    "plant.t_uncertainty_ramp": 0.2,
}
LATE = ("plant.k_I", "plant.k_C", "plant.dx_cg", "plant.dy_cg", "plant.dz_cg", "plant.t_uncertainty_ramp")


@pytest.fixture(scope="module")
def ssps(build_fmu, build_fmu3, tmp_path_factory):
    d = tmp_path_factory.mktemp("checkpoint")
    return {
        "fmi2": pack_ssp({n: build_fmu(n) for n in FMUS}, d / "models.ssp"),
        "fmi3": pack_ssp({n: build_fmu3(n) for n in FMUS}, d / "models-fmi3.ssp"),
    }


def _checkpoint_time() -> float:
    grid = make_grid(0.0, STOP, 1e-3, None)
    return grid.time(last_step_before(grid, T_UNC["plant.t_uncertainty"]))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype.names == b.dtype.names and all(np.array_equal(a[c], b[c]) for c in a.dtype.names)


def test_the_plant_declares_what_acts_from_t_uncertainty(ssps):
    with load_ssp(ssps["fmi2"]) as system:
        acts = declared_acts_from(system)
        assert acts == {name: "plant.t_uncertainty" for name in LATE}
        plant = system.component("plant").fmu.variables
        assert {plant[n.split(".")[1]].variability for n in LATE} == {"tunable"}
        assert plant["t_uncertainty"].variability == "fixed"
        check_supported(system)  # every FMU of the loop saves and restores its state


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_run_from_the_checkpoint_is_bit_identical_to_the_full_run(ssps, tmp_path, algorithm):
    t_c = _checkpoint_time()
    assert 0.99 < t_c < 1.0
    with load_ssp(ssps["fmi2"]) as system, Simulation(system) as sim:
        full = sim.run(params=SAMPLE, stop_time=STOP, algorithm=algorithm, output=tmp_path / "full.csv")
        cp = save_checkpoint(sim, t_c, params=T_UNC, stop_time=STOP, algorithm=algorithm)
        assert cp.k == 999 and abs(cp.time - t_c) < 1e-12
        warm = sim.run(params=SAMPLE, stop_time=STOP, algorithm=algorithm, checkpoint=cp, output=tmp_path / "w.csv")
        again = sim.run(params=SAMPLE, stop_time=STOP, algorithm=algorithm, checkpoint=cp)
        nominal = sim.run(params=T_UNC, stop_time=STOP, algorithm=algorithm, checkpoint=cp)
    assert (tmp_path / "w.csv").read_bytes() == (tmp_path / "full.csv").read_bytes()
    assert _same(warm, full) and _same(again, full) and len(full) == 1501
    assert _same(read_results(tmp_path / "w.csv"), full)
    # the sample's parameters did act: the nominal run from the same checkpoint differs after t_uncertainty only
    late = full["time"] > 1.0
    assert np.array_equal(nominal["plant.theta"][~late], full["plant.theta"][~late])
    assert np.abs(nominal["plant.L_ctrl"][late] - full["plant.L_ctrl"][late]).max() > 1.0  # N.m: k_C acts
    # shipped to another process: a pickled checkpoint into a fresh Simulation (initialized, then the state set)
    shipped = pickle.loads(pickle.dumps(cp))
    with load_ssp(ssps["fmi2"]) as system, Simulation(system) as sim:
        cold = sim.run(params=SAMPLE, stop_time=STOP, algorithm=algorithm, checkpoint=shipped)
    assert _same(cold, full)


def test_the_fmi3_edition_gives_the_same_bytes_from_its_checkpoint(ssps, tmp_path):
    with load_ssp(ssps["fmi3"]) as system, Simulation(system) as sim:
        sim.run(params=SAMPLE, stop_time=STOP, output=tmp_path / "full.csv")
        cp = save_checkpoint(sim, _checkpoint_time(), params=T_UNC, stop_time=STOP)
        sim.run(params=SAMPLE, stop_time=STOP, checkpoint=cp, output=tmp_path / "cp.csv")
    assert (tmp_path / "cp.csv").read_bytes() == (tmp_path / "full.csv").read_bytes()


@pytest.fixture(scope="module")
def saved(ssps):
    """A loaded system, a Simulation and its nominal checkpoint at 0.999 s (module scope: saved once)."""
    with load_ssp(ssps["fmi2"]) as system, Simulation(system) as sim:
        yield system, sim, save_checkpoint(sim, _checkpoint_time(), params=T_UNC, stop_time=STOP)


@pytest.mark.parametrize(
    ("params", "trust", "message"),
    [
        ({"controller.sigma": "0.5"}, False, r"^checkpoint at 0\.999 s: controller\.sigma = 0\.5 differs .* not tun"),
        ({"plant.k_I": "0.2"}, None, r"plant\.k_I = 0\.2 differs .* does not declare from when it acts"),
        ({"plant.t_uncertainty": "0.8"}, False, r"plant\.t_uncertainty = 0\.8 differs .* not tunable \(fixed\)"),
    ],
)
def test_runs_the_checkpoint_cannot_serve_are_refused(saved, params, trust, message):
    system, sim, cp = saved
    if trust is None:  # as if the plant's FMU declared nothing
        cp = replace(cp, acts_from={})
    with pytest.raises(CosimError, match=message) as err:
        sim.run(params={**T_UNC, **params}, stop_time=STOP, checkpoint=cp)
    assert "\n" not in str(err.value)


def test_a_checkpoint_after_t_uncertainty_serves_no_sample(saved):
    system, sim, _ = saved
    late = save_checkpoint(sim, 1.2, params=T_UNC, stop_time=STOP, trusted=True)  # the user's time: allowed
    with pytest.raises(CosimError, match=r"plant\.k_I = 0\.2 .* acts from plant\.t_uncertainty = 1 s, not after"):
        sim.run(params={**T_UNC, "plant.k_I": 0.2}, stop_time=STOP, checkpoint=late)
    assert _same(sim.run(params=T_UNC, stop_time=STOP, checkpoint=late), sim.run(params=T_UNC, stop_time=STOP))


def test_another_grid_or_recording_is_refused(saved):
    system, sim, cp = saved
    with pytest.raises(CosimError, match="other time grid"):
        sim.run(params=T_UNC, stop_time=2.0, checkpoint=cp)
    with pytest.raises(CosimError, match="other recorded variables"):
        sim.run(params=T_UNC, stop_time=STOP, checkpoint=cp, variables=["plant.theta"])
    with pytest.raises(CosimError, match="other algorithm"):
        sim.run(params=T_UNC, stop_time=STOP, checkpoint=cp, algorithm="jacobi")
    with pytest.raises(CosimError, match="at least one step after the start"):
        save_checkpoint(sim, 0.0, params=T_UNC, stop_time=STOP)


def test_an_fmu_that_cannot_save_its_state_is_refused(ssps):
    with load_ssp(ssps["fmi2"]) as system, Simulation(system) as sim:
        system.component("eso").fmu.md.coSimulation.canSerializeFMUstate = False
        with pytest.raises(CosimError, match=r"^checkpoint: component 'eso' .* canGetAndSetFMUstate and canSer"):
            save_checkpoint(sim, 0.5, stop_time=STOP)
        with pytest.raises(CosimError, match="component 'eso'"):
            check_supported(system)
