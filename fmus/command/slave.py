"""pythonfmu slave of the attitude command generator: a thin wrapper around ``ifntsm_command.generator``.

Staged by ``fmus/build.py`` as ``ifntsm_command_slave.py`` next to the bundled ``ifntsm_command`` package.
"""

from __future__ import annotations

import dataclasses

from ifntsm_command.fmi_support import (
    FastRealAccess,
    Var,
    guard_hook,
    log_error,
    parameter_vars,
    params_from_slave,
    raise_if_problems,
    register_variables,
)
from ifntsm_command.generator import advance_states, command_channels, initial_states, references
from ifntsm_command.params import CHANNELS, CommandParams, check_params
from pythonfmu import Fmi2Slave

_AXIS_NAME = {"phi": "roll", "theta": "pitch", "psi": "yaw"}

OUTPUTS: list[Var] = [
    Var(f"{a}{suffix}", "output", unit, f"{_AXIS_NAME[a].capitalize()} reference {what}")
    for a in CHANNELS
    for suffix, unit, what in (
        ("_ref", "rad", "angle r"),
        ("_ref_dot", "rad/s", "first derivative (exact; 0 for a raw step/pulse/doublet)"),
        ("_ref_ddot", "rad/s2", "second derivative (exact; 0 for a raw step/pulse/doublet)"),
    )
]
_STATE_KEY = "command_prefilter"


class AttitudeCommand(FastRealAccess, Fmi2Slave):
    """Attitude reference generator (roll, pitch, yaw) with exact first and second derivatives, no inputs.

    Per channel a step, pulse, doublet or sine on a base value, optionally through an exact second-order
    prefilter. After ``do_step(t, h)`` the outputs are the reference at t + h; after initialization, at the
    start time.
    """

    VARIABLES: list[Var] = parameter_vars(CommandParams) + OUTPUTS

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for f in dataclasses.fields(CommandParams):
            setattr(self, f.name, f.default)
        for v in OUTPUTS:
            setattr(self, v.name, 0.0)
        register_variables(self, self.VARIABLES)
        self._t0 = 0.0
        self._channels = None
        self._states = None

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0 = float(start_time)

    @guard_hook
    def enter_initialization_mode(self):
        # The references at t0 depend on parameters only: publish them now, so that a master settling the
        # connections in initialization mode gives the controller the right t0 reference.
        params = params_from_slave(self, CommandParams)
        if not check_params(params):
            self._initialize(params)

    @guard_hook
    def exit_initialization_mode(self):
        params = params_from_slave(self, CommandParams)
        problems = check_params(params)
        if problems:
            log_error(self, "command: invalid parameters: " + "; ".join(problems))
        raise_if_problems("command", problems)
        self._initialize(params)

    def _initialize(self, params: CommandParams) -> None:
        self._channels = command_channels(params)
        self._states = initial_states(self._channels, self._t0)
        self._write_outputs(self._t0)

    @guard_hook
    def do_step(self, current_time: float, step_size: float) -> bool:
        self._states = advance_states(self._states, self._channels, current_time, step_size)
        self._write_outputs(current_time + step_size)
        return True

    def _write_outputs(self, t: float) -> None:
        ref_phi, ref_theta, ref_psi = references(self._states, self._channels, t)
        self.phi_ref, self.phi_ref_dot, self.phi_ref_ddot = ref_phi
        self.theta_ref, self.theta_ref_dot, self.theta_ref_ddot = ref_theta
        self.psi_ref, self.psi_ref_dot, self.psi_ref_ddot = ref_psi

    @guard_hook
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state[_STATE_KEY] = [list(x) for x in self._states] if self._states is not None else None
        state["command_t0"] = self._t0
        return state

    @guard_hook
    def _set_fmu_state(self, state):
        state = dict(state)
        saved = state.pop(_STATE_KEY)
        self._t0 = float(state.pop("command_t0"))
        super()._set_fmu_state(state)
        if saved is not None:
            self._channels = command_channels(params_from_slave(self, CommandParams))
            self._states = [(float(x[0]), float(x[1])) for x in saved]
