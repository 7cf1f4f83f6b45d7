"""The plant's uncertainty parameters (``params.UNCERTAINTY_PARAMS``, eqs. (3)-(5)) act only from t_uncertainty:
what the plant's FMU declares for the checkpoints (``orchestrator.checkpoint``), held here on the pure core."""

from __future__ import annotations

import numpy as np

from fmus.plant.model import advance, build_model, initial_state, outputs, rates_at
from fmus.plant.params import UNCERTAINTY_PARAMS, AircraftParams

T_UNC = 0.05  # s: a short prefix keeps the test fast (50 RK4 steps of 1 ms)


def _sample(rng) -> AircraftParams:
    """Random values inside the paper's box (Section 4), each uncertainty parameter nonzero."""
    return AircraftParams(
        t_uncertainty=T_UNC,
        k_I=rng.uniform(-0.3, 0.3),
        k_C=rng.uniform(-0.3, 0.3),
        dx_cg=rng.uniform(-0.78, 0.78),
        dy_cg=rng.uniform(-0.156, 0.156),
        dz_cg=rng.uniform(-0.156, 0.156),
        t_uncertainty_ramp=rng.uniform(0.0, 1.0),
    )


def _prefix(p: AircraftParams, until: float):
    """States and outputs at every 1 ms step up to ``until`` [s] under a fixed moment command."""
    model = build_model(p)
    state, rates, rows = initial_state(model), None, []
    command = (2.0e4, -1.0e4, 5.0e3)  # N.m
    for k in range(round(until / 1e-3)):
        t = k * 1e-3
        state = advance(model, state, t, 1e-3, command, rates)
        rates = rates_at(model, state, t + 1e-3)
        rows.append((state.x, state.delta, outputs(model, state, t + 1e-3, rates)))
    return model, rows


def test_the_list_names_the_uncertainty_fields():
    assert set(UNCERTAINTY_PARAMS) <= {f for f in AircraftParams.__dataclass_fields__}
    assert "t_uncertainty" not in UNCERTAINTY_PARAMS


def test_runs_are_bit_identical_before_t_uncertainty_and_differ_after():
    rng = np.random.default_rng(11)
    nominal_model, nominal = _prefix(AircraftParams(t_uncertainty=T_UNC), T_UNC - 1e-3)
    for _ in range(2):
        p = _sample(rng)
        model, rows = _prefix(p, T_UNC - 1e-3)
        assert model.trim == nominal_model.trim  # the trim uses the nominal model only
        assert rows == nominal  # every float equal: state, deflections, outputs up to t_uncertainty - h
    _, after = _prefix(_sample(rng), T_UNC + 0.01)
    _, base = _prefix(AircraftParams(t_uncertainty=T_UNC), T_UNC + 0.01)
    assert after[-1][0] != base[-1][0]  # and they do act from then on
