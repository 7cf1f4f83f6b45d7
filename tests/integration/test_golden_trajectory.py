"""Golden trajectory of models.ssp's default scenario (IFNTSM-ESO with uncertainty, 15 s at 1 ms).

The four FMUs are built from the current sources in this session and run through the orchestrator
(Gauss-Seidel); key outputs every 50 ms are compared with ``data/golden_ifntsm_eso.csv``, written by the code
of the commit that introduced this test (before any speed work). The same closed loop run directly on the cores
(``benchmarks/cores_loop.py``, no FMI) must agree with both, which shows the FMUs are thin wrappers.

Tolerances: every comparison is ``|x - ref| <= RTOL |ref| + ATOL_PEAK * max|ref|`` per column. Re-associating
the floating-point sums of the plant's RK4 update (``a + h/6 (k1 + 2 (k2 + k3) + k4)`` vs
``a + (h/6 k1 + h/3 k2 + h/3 k3 + h/6 k4)``) moved every column by at most 2e-13 of its peak over the 15 s
(measured; the loop is contracting, nothing chaotic amplifies rounding), so ATOL_PEAK = 1e-11 leaves 50x margin
for honest reordering of float operations while any change of the physics, the parameters, the time grid or
the stepping semantics (a one-step delay moves these signals by 1e-3 of their peak and more) fails. A pointwise
relative tolerance alone would not do: D_theta crosses zero, where the same reordering gives 1e-6 relative.

Regenerate (only when the physics is meant to change, and say why in the commit)::

    .venv/bin/python tests/integration/test_golden_trajectory.py --write
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from reference.plant import allocate_composed, outputs_composed

from benchmarks.cores_loop import COLUMNS, trajectory
from benchmarks.scenario import load_scenario
from fmus.build import FMUS, build_fmus, pack_ssp
from orchestrator import simulate_ssp

REPO = Path(__file__).resolve().parents[2]

REFERENCE = Path(__file__).resolve().parent / "data" / "golden_ifntsm_eso.csv"
STOP_TIME, STEP, INTERVAL = 15.0, 1e-3, 0.05  # s; 301 rows keep the file < 200 KB
EVERY = round(INTERVAL / STEP)
KEYS = (
    "plant.phi", "plant.theta", "plant.psi", "plant.p", "plant.q", "plant.r", "plant.V",
    "plant.delta_ie_l", "plant.delta_ie_r", "plant.delta_oe_l", "plant.delta_oe_r", "plant.delta_dr_l",
    "plant.delta_dr_r", "plant.D_phi", "plant.D_theta", "plant.D_psi",
    "eso.D_hat_phi", "eso.D_hat_theta", "eso.D_hat_psi",
    "controller.L_cmd", "controller.M_cmd", "controller.N_cmd",
)  # fmt: skip
RTOL, ATOL_PEAK = 1e-9, 1e-11  # see the module docstring


def read_reference() -> tuple[list[str], np.ndarray]:
    with open(REFERENCE) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(REFERENCE, delimiter=",", skiprows=1, ndmin=2)


def orchestrator_rows(ssp: Path) -> np.ndarray:
    """``time`` then :data:`KEYS`, every :data:`INTERVAL`, from the orchestrator (Gauss-Seidel, the SSP's run)."""
    r = simulate_ssp(ssp, stop_time=STOP_TIME, step=STEP, variables=list(KEYS), output_interval=INTERVAL)
    return np.column_stack([r["time"], *(r[k] for k in KEYS)])


def cores_rows(ssp: Path) -> np.ndarray:
    """The same columns from the four cores in one Python loop (no FMI)."""
    times, rows = trajectory(load_scenario(ssp), STOP_TIME, STEP, every=EVERY)
    index = [COLUMNS.index(k) for k in KEYS]
    data = np.asarray(rows)[:, index]
    return np.column_stack([times, data])


def assert_matches(actual: np.ndarray, expected: np.ndarray, names, what: str) -> None:
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != reference {expected.shape}"
    problems = []
    for j, name in enumerate(names):
        ref, x = expected[:, j], actual[:, j]
        tol = RTOL * np.abs(ref) + ATOL_PEAK * np.max(np.abs(ref))
        err = np.abs(x - ref)
        if not np.all(err <= tol):
            i = int(np.argmax(err - tol))
            problems.append(f"{name}: |diff| {err[i]:.3e} > tol {tol[i]:.3e} at t = {expected[i, 0]:g} s")
    assert not problems, f"{what} differs from the golden trajectory:\n  " + "\n  ".join(problems)


@pytest.fixture(scope="module")
def golden_ssp(build_fmu, tmp_path_factory) -> Path:
    fmus = {name: build_fmu(name) for name in FMUS}
    return pack_ssp(fmus, tmp_path_factory.mktemp("golden") / "models.ssp")


@pytest.fixture(scope="module")
def via_orchestrator(golden_ssp) -> np.ndarray:
    return orchestrator_rows(golden_ssp)


def test_reference_file_is_the_expected_size_and_columns():
    header, data = read_reference()
    assert header == ["time", *KEYS]
    assert data.shape == (round(STOP_TIME / INTERVAL) + 1, len(KEYS) + 1)
    assert REFERENCE.stat().st_size < 200_000
    # the scenario did something: pulses of 5 / 4 deg from 2 s, uncertainty from 5 s (D_theta jumps there)
    assert np.max(np.abs(data[:, 1])) > np.radians(4.0)
    assert np.max(np.abs(data[:, header.index("plant.D_theta")])) > 0.1


def test_orchestrator_reproduces_the_golden_trajectory(via_orchestrator):
    header, ref = read_reference()
    assert np.array_equal(via_orchestrator[:, 0], ref[:, 0])  # the time grid t0 + k h, exactly
    assert_matches(via_orchestrator, ref, header, "orchestrator on the FMUs")


def test_cores_loop_reproduces_the_golden_trajectory(golden_ssp):
    header, ref = read_reference()
    assert_matches(cores_rows(golden_ssp), ref, header, "cores loop (no FMI)")


def test_fmus_are_thin_wrappers_of_the_cores(golden_ssp, via_orchestrator):
    # Same operations in the same order: measured bit-identical; 1e-13 of the peak allows a compiler-free
    # reordering inside a slave (e.g. a batched get_real) without hiding a real difference.
    direct = cores_rows(golden_ssp)
    scale = np.max(np.abs(via_orchestrator), axis=0)
    assert np.all(np.abs(direct - via_orchestrator) <= 1e-13 * scale)


# ------------------------------------------------------------- the plant's inlined hot path, bit for bit
# ``model.outputs`` and ``allocation.allocate_moments`` inline small functions for speed; these compare
# them with the composition of those functions (``reference.plant``: the FMU ships only the inlined form) on
# random states: the same operations in the same order give the same doubles, so equality (not a tolerance) is
# the claim, as in test_plant_model's advance == step.


def _random_states(model, n: int, seed: int):
    from fmus.plant.model import PlantState, initial_state

    rng = np.random.default_rng(seed)
    x0 = initial_state(model).x
    for _ in range(n):
        x = list(x0)
        x[0] += rng.uniform(-20, 20)
        x[1] = rng.uniform(-10, 10)
        x[2] += rng.uniform(-8, 8)
        x[3:9] = rng.uniform(-0.5, 0.5, 6)
        x[11] += rng.uniform(-500, 500)
        yield PlantState(tuple(float(v) for v in x), tuple(float(v) for v in rng.uniform(-0.3, 0.3, 6)))


@pytest.mark.parametrize("variant", ["uncertain", "aero_off"])
def test_inlined_plant_outputs_are_the_composed_functions(variant):
    from fmus.plant.model import build_model, outputs, rates_at
    from fmus.plant.params import AircraftParams

    p = AircraftParams(k_I=0.3, k_C=-0.3, dx_cg=0.78, dy_cg=0.156, dz_cg=0.156, t_uncertainty=1.0)
    if variant == "aero_off":
        p = AircraftParams(aero_on=False, thrust_on=False)
    model = build_model(p)
    for i, state in enumerate(_random_states(model, 300, seed=9)):
        t = 0.5 if i % 2 else 2.0  # nominal and true constants
        want = outputs_composed(model, state, t)
        assert outputs(model, state, t) == want
        assert outputs(model, state, t, rates_at(model, state, t)) == want


def test_inlined_allocation_is_the_composed_functions():
    from fmus.plant.allocation import allocate_moments
    from fmus.plant.model import build_model
    from fmus.plant.params import AircraftParams

    model = build_model(AircraftParams())
    rng = np.random.default_rng(10)
    violated = 0
    for state in _random_states(model, 400, seed=11):
        cmd = tuple(float(c) for c in rng.uniform(-2e6, 2e6, 3) * rng.choice([1e-3, 0.1, 1.0]))
        want = allocate_composed(cmd, state.x, state.delta, model.allocator, 1e-3)
        assert allocate_moments(cmd, state.x, state.delta, model.allocator, 1e-3) == want
        violated += any(abs(c) >= lim for c, lim in zip(want, model.actuators.delta_max, strict=True))
    assert 0 < violated < 400  # both the unrolled first pass and the general redistribution ran


def write_reference() -> None:
    """Build the FMUs from the current sources, run the orchestrator and write :data:`REFERENCE`."""
    with tempfile.TemporaryDirectory(prefix="golden_") as tmp:
        fmus = build_fmus(Path(tmp) / "fmus")
        data = orchestrator_rows(pack_ssp(fmus, Path(tmp) / "models.ssp"))
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    with open(REFERENCE, "w") as f:
        f.write(",".join(["time", *KEYS]) + "\n")
        for row in data:
            f.write(",".join(repr(float(x)) for x in row) + "\n")  # repr: reads back to the same double
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes, {len(data)} rows)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(f"usage: {sys.argv[0]} --write   (regenerates {REFERENCE.name}; see the module docstring)")
    write_reference()
