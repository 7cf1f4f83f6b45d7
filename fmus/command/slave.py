"""pythonfmu slave of the attitude command generator: a thin wrapper around ``ifntsm_command.generator``.

Staged by ``fmus/build.py`` as ``ifntsm_command_slave.py`` next to the bundled ``ifntsm_command`` package.
"""

from __future__ import annotations

from ifntsm_command.fmi_support import SlaveBase, Var, guard_hook, parameter_vars
from ifntsm_command.generator import advance_states, command_channels, initial_states, references
from ifntsm_command.params import CHANNELS, CommandParams, check_params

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
_T0_KEY = "command_t0"


class AttitudeCommand(SlaveBase):
    """Attitude reference generator (roll, pitch, yaw) with exact first and second derivatives, no inputs.

    Per channel a step, pulse, doublet or sine on a base value, optionally through an exact second-order
    prefilter. After ``do_step(t, h)`` the outputs are the reference at t + h; after initialization, at the
    start time.
    """

    COMPONENT = "command"
    PARAMS = CommandParams
    VARIABLES: list[Var] = parameter_vars(CommandParams) + OUTPUTS
    HIDDEN_KEYS = (_STATE_KEY, _T0_KEY)
    check_params = staticmethod(check_params)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._channels = None
        self._states = None

    @guard_hook
    def enter_initialization_mode(self):
        # The references at t0 depend on parameters only: publish them now, so that a master settling the
        # connections in initialization mode gives the controller the right t0 reference.
        params = self.current_params()
        if not check_params(params):
            self._initialize(params)

    @guard_hook
    def exit_initialization_mode(self):
        self._initialize(self.checked_params())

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

    def hidden_state(self) -> dict:
        states = [list(x) for x in self._states] if self._states is not None else None
        return {_STATE_KEY: states, _T0_KEY: self._t0}

    def restore_hidden_state(self, hidden: dict) -> None:
        self._t0 = float(hidden[_T0_KEY])
        saved = hidden[_STATE_KEY]
        if saved is not None:
            self._channels = command_channels(self.current_params())
            self._states = [(float(x[0]), float(x[1])) for x in saved]
