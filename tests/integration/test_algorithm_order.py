"""Gauss-Seidel against Jacobi on the closed loop of models.ssp: the difference is first order in the step.

Both algorithms hold each coupling signal over a step (zero-order hold), so each is first order in h, with
different error constants: Jacobi delays every signal by one step, Gauss-Seidel (order command, eso, plant,
controller) only the ones read from FMUs that step later. Their difference is therefore ``(c_GS - c_J) h +
O(h^2)``. Measured here, scenario of models.ssp (IFNTSM-ESO, roll and pitch pulses from 2 s), 4 s, max over the
common 4 ms grid of |theta_GS - theta_J| and |phi_GS - phi_J|:

    h [ms]   max |d theta| [rad]   max |d phi| [rad]
    4        3.0555e-04            2.4361e-04
    2        1.4900e-04            1.1879e-04
    1        7.3923e-05            5.8931e-05
    0.5      3.6868e-05            2.9409e-05
    local order log2(e(h)/e(h/2)): theta 1.036, 1.011, 1.004; phi 1.036, 1.011, 1.003
    least-squares log-log slope: theta 1.016, phi 1.016

The order is 1.00 to 1.04, and the bound asserted is [0.9, 1.1]: first order with the h^2 term visible at 4 ms
(the slope decreases towards 1 as h shrinks). The FMUs sub-step internally at 1 ms at most, so 2 and 4 ms steps
are 2 and 4 RK4 sub-steps inside, identical in both algorithms. Signals with jumps (the reference pulse, the
switching moments) are shifted by one step between the algorithms, so their max difference does not shrink; the
attitude (plant states) is what converges.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator import Simulation, load_ssp

STEPS = (4e-3, 2e-3, 1e-3, 5e-4)  # s
STOP = 4.0  # s: the pulses start at 2 s
GRID = 4e-3  # compare on the coarsest grid, where every run has a row
VARIABLES = ("plant.theta", "plant.phi")


@pytest.fixture(scope="module")
def differences(build_fmu, tmp_path_factory) -> dict[str, np.ndarray]:
    """variable -> max |GS - Jacobi| on the 4 ms grid, one value per step in STEPS."""
    ssp = pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("order") / "models.ssp")
    out = {v: [] for v in VARIABLES}
    with load_ssp(ssp) as system, Simulation(system) as sim:
        for h in STEPS:
            runs = {
                alg: sim.run(stop_time=STOP, step=h, algorithm=alg, variables=list(VARIABLES))
                for alg in ("gauss-seidel", "jacobi")
            }
            every = round(GRID / h)
            for v in VARIABLES:
                out[v].append(np.max(np.abs(runs["gauss-seidel"][v][::every] - runs["jacobi"][v][::every])))
    return {v: np.array(e) for v, e in out.items()}


@pytest.mark.parametrize("variable", VARIABLES)
def test_difference_shrinks_with_the_step_at_first_order(differences, variable):
    e = differences[variable]
    assert np.all(e > 0) and np.all(np.diff(e) < 0), e
    slope = np.polyfit(np.log(STEPS), np.log(e), 1)[0]
    local = np.log2(e[:-1] / e[1:])
    assert 0.9 <= slope <= 1.1, f"{variable}: log-log slope {slope:.3f}, differences {e}"
    assert np.all((local >= 0.9) & (local <= 1.1)), f"{variable}: local orders {local}"


def test_the_difference_is_small_at_the_default_step(differences):
    """At the SSD's 1 ms the two algorithms differ by under 1e-4 rad (0.006 deg) in attitude."""
    i = STEPS.index(1e-3)
    assert all(differences[v][i] < 1e-4 for v in VARIABLES)
