"""pythonfmu slave of Han's nonlinear ESO: a thin wrapper around ``ifntsm_eso.observer``.

Staged by ``fmus/build.py`` as ``ifntsm_eso_slave.py`` next to the bundled ``ifntsm_eso`` package.
"""

from __future__ import annotations

from ifntsm_eso.fmi_support import SlaveBase, Var, check_finite, guard_hook, log_error, parameter_vars
from ifntsm_eso.observer import eso_gains, initial_state, step_observer
from ifntsm_eso.params import EsoParams, check_params

_AXES = ("phi", "theta", "psi")
_AXIS_NAME = {"phi": "roll", "theta": "pitch", "psi": "yaw"}

INPUTS: list[Var] = [Var(a, "input", "rad", f"Measured {_AXIS_NAME[a]} Euler angle y = x1 (eq. 16)") for a in _AXES] + [
    Var(f"a_{a}", "input", "rad/s2", f"Control acceleration a = B U of the {_AXIS_NAME[a]} channel (eq. 16)")
    for a in _AXES
]
OUTPUTS: list[Var] = (
    [Var(f"{a}_hat", "output", "rad", f"Estimate z1 of the {_AXIS_NAME[a]} angle (eq. 17)") for a in _AXES]
    + [Var(f"{a}_dot_hat", "output", "rad/s", f"Estimate z2 of the {_AXIS_NAME[a]} angle rate (eq. 17)") for a in _AXES]
    + [
        Var(
            f"D_hat_{a}",
            "output",
            "rad/s2",
            f"Estimate z3 of the lumped disturbance D = F x2 + d, {_AXIS_NAME[a]}",
        )
        for a in _AXES
    ]
)
_IN = tuple(v.name for v in INPUTS)
_STATE_KEY = "eso_z"


class NonlinearEso(SlaveBase):
    """Han's third-order nonlinear extended state observer per attitude channel (eqs. 16-17), RK4 sub-steps.

    The outputs are observer states (no direct feedthrough): after ``do_step(t, h)`` they hold z(t + h),
    computed with the inputs of time t held over the step. At ``exit_initialization_mode`` z1 = measured
    angle, z2 = z3 = 0.
    """

    COMPONENT = "eso"
    PARAMS = EsoParams
    VARIABLES: list[Var] = parameter_vars(EsoParams) + INPUTS + OUTPUTS
    HIDDEN_KEYS = (_STATE_KEY,)
    check_params = staticmethod(check_params)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._gains = None
        self._z = initial_state((0.0, 0.0, 0.0))

    @guard_hook
    def enter_initialization_mode(self):
        # FMI 2.0 (2.2.8): outputs are initial unknowns: while the master settles the connections, the estimates
        # read in initialization mode are the initial state z1 = measured angle, z2 = z3 = 0.
        self.get_real = self._get_real_initializing

    @guard_hook
    def _get_real_initializing(self, vrs):
        self._z = initial_state((self.phi, self.theta, self.psi))
        self._write_outputs()
        return type(self).get_real(self, vrs)

    @guard_hook
    def exit_initialization_mode(self):
        self.__dict__.pop("get_real", None)  # back to the class's (fast) get_real for the run
        self._gains = eso_gains(self.checked_params())
        self._z = initial_state((self.phi, self.theta, self.psi))
        self._write_outputs()

    @guard_hook
    def do_step(self, current_time: float, step_size: float) -> bool:
        z = step_observer(
            self._z,
            (self.phi, self.theta, self.psi),
            (self.a_phi, self.a_theta, self.a_psi),
            step_size,
            self._gains,
        )
        total = sum(z[0]) + sum(z[1]) + sum(z[2])
        if total - total != 0.0:  # NaN or inf: keep the last good state, tell the master why
            bad = check_finite(_IN, [getattr(self, n) for n in _IN])
            why = (
                f"input {bad} = {getattr(self, bad)} is not finite; check what drives it"
                if bad
                else "the observer diverged; reduce max_substep or the gains beta1..beta3"
            )
            log_error(self, f"eso: t = {current_time:.6g} s: {why}; state not updated")
            return False
        self._z = z
        self._write_outputs()
        return True

    def _write_outputs(self) -> None:
        z_phi, z_theta, z_psi = self._z
        self.phi_hat, self.phi_dot_hat, self.D_hat_phi = z_phi
        self.theta_hat, self.theta_dot_hat, self.D_hat_theta = z_theta
        self.psi_hat, self.psi_dot_hat, self.D_hat_psi = z_psi

    def hidden_state(self) -> dict:
        return {_STATE_KEY: [list(zc) for zc in self._z]}

    def restore_hidden_state(self, hidden: dict) -> None:
        self._z = [tuple(float(v) for v in zc) for zc in hidden[_STATE_KEY]]
        if self._gains is not None:  # parameters are part of the state: derive the gains from the restored ones
            self._gains = eso_gains(self.current_params())
        self._write_outputs()
