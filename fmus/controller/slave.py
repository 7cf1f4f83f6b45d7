"""pythonfmu slave of the IFNTSM attitude controller: a thin wrapper around ``ifntsm_controller.law``.

Staged by ``fmus/build.py`` as ``ifntsm_controller_slave.py`` next to the bundled ``ifntsm_controller``
package.
"""

from __future__ import annotations

from ifntsm_controller.fmi_support import SlaveBase, Var, check_finite, guard_hook, log_error, parameter_vars
from ifntsm_controller.law import SingularAttitudeError, compute_control, law_constants
from ifntsm_controller.params import ControllerParams, check_params

_AXES = ("phi", "theta", "psi")
_AXIS_NAME = {"phi": "roll", "theta": "pitch", "psi": "yaw"}
_MOMENTS = (("L", "rolling"), ("M", "pitching"), ("N", "yawing"))

INPUTS: list[Var] = (
    [Var(a, "input", "rad", f"Measured {_AXIS_NAME[a]} Euler angle x1 (eq. 9)") for a in _AXES]
    + [Var(f"{a}_dot", "input", "rad/s", f"Measured {_AXIS_NAME[a]} Euler angle rate x2 (eq. 9)") for a in _AXES]
    + [
        Var(w, "input", "rad/s", f"Measured body {d} rate, for Omega in F (eq. 8)")
        for w, d in (("p", "roll"), ("q", "pitch"), ("r", "yaw"))
    ]
    + [Var(f"{a}_ref", "input", "rad", f"Reference {_AXIS_NAME[a]} angle r (eq. 10)") for a in _AXES]
    + [Var(f"{a}_ref_dot", "input", "rad/s", f"First derivative of the {_AXIS_NAME[a]} reference") for a in _AXES]
    + [Var(f"{a}_ref_ddot", "input", "rad/s2", f"Second derivative of the {_AXIS_NAME[a]} reference") for a in _AXES]
    + [
        Var(f"D_hat_{a}", "input", "rad/s2", f"Observer estimate z3 of D = F x2 + d, {_AXIS_NAME[a]} (law 20)")
        for a in _AXES
    ]
    + [
        Var(f"{m}_ach", "input", "N.m", f"Achieved nominal {d} moment (for a_* when eso_input_measured)")
        for m, d in _MOMENTS
    ]
)
_IN = tuple(v.name for v in INPUTS)
# Direct feedthrough, declared as tightly as the law allows (a parameter may switch a term off, never on):
# U_cmd never reads the achieved moments, s needs no body rates or accelerations, e only angles and references.
_ACH = ("L_ach", "M_ach", "N_ach")
_U_DEPS = tuple(n for n in _IN if n not in _ACH)
_E_DEPS = _AXES + tuple(f"{a}_ref" for a in _AXES)
_S_DEPS = _E_DEPS + tuple(f"{a}_dot" for a in _AXES) + tuple(f"{a}_ref_dot" for a in _AXES)

OUTPUTS: list[Var] = (
    [
        Var(f"{m}_cmd", "output", "N.m", f"Commanded {d} moment U of law (15)/(20)", depends_on=_U_DEPS)
        for m, d in _MOMENTS
    ]
    + [
        Var(
            f"a_{a}",
            "output",
            "rad/s2",
            f"Control acceleration B U for the observer, {_AXIS_NAME[a]} (eq. 16)",
            depends_on=_IN,
        )
        for a in _AXES
    ]
    + [
        Var(
            f"s_{a}",
            "output",
            "",
            f"Sliding variable s, {_AXIS_NAME[a]}, in error_scale units (eq. 11/12)",
            depends_on=_S_DEPS,
        )
        for a in _AXES
    ]
    + [
        Var(
            f"e_{a}",
            "output",
            "rad",
            f"Tracking error x1 - r, {_AXIS_NAME[a]}, wrapped to [-pi, pi) (eq. 10)",
            depends_on=_E_DEPS,
        )
        for a in _AXES
    ]
)
_OUT = tuple(v.name for v in OUTPUTS)


class IfntsmController(SlaveBase):
    """IFNTSM / FNTSM / NTSM sliding-mode attitude controller (laws 15 and 20) with sample-and-hold outputs.

    Every ``do_step(t, h)`` evaluates the law from the inputs present at t and writes the outputs at once, so
    they are visible after the step and held until the next one (a Gauss-Seidel master that steps this FMU
    before the plant sees no delay; a Jacobi master sees one step). ``exit_initialization_mode`` evaluates it
    too, so the outputs at t0 already match the initial inputs.
    """

    COMPONENT = "controller"
    PARAMS = ControllerParams
    VARIABLES: list[Var] = parameter_vars(ControllerParams) + INPUTS + OUTPUTS
    check_params = staticmethod(check_params)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._constants = None

    @guard_hook
    def enter_initialization_mode(self):
        # FMI 2.0 (2.2.8): outputs are initial unknowns, computed in initialization mode. While the master
        # settles the connections, every read of outputs first evaluates the law on the inputs set so far.
        params = self.current_params()
        if not check_params(params):
            self._constants = law_constants(params)
            self.get_real = self._get_real_initializing

    @guard_hook
    def _get_real_initializing(self, vrs):
        self._evaluate()  # a problem here (theta at 90 deg) is reported by exitInitializationMode
        return type(self).get_real(self, vrs)

    @guard_hook
    def exit_initialization_mode(self):
        self.__dict__.pop("get_real", None)  # back to the class's (fast) get_real for the run
        self._constants = law_constants(self.checked_params())
        problem = self._evaluate()
        if problem:
            log_error(self, f"controller: at initialization: {problem}")
            raise ValueError(f"controller: at initialization: {problem}")

    @guard_hook
    def do_step(self, current_time: float, step_size: float) -> bool:
        problem = self._evaluate()
        if problem:
            log_error(self, f"controller: t = {current_time:.6g} s: {problem}; outputs not updated")
            return False
        return True

    def restore_hidden_state(self, hidden: dict) -> None:
        # parameters are part of the state: derive the constants from the restored ones
        if self._constants is not None:
            self._constants = law_constants(self.current_params())

    def _evaluate(self) -> str | None:
        """Compute and write the outputs from the current inputs; on failure write nothing, return why."""
        try:
            out = self._compute()
        except SingularAttitudeError as exc:
            return str(exc)
        total = sum(out.U_cmd) + sum(out.a) + sum(out.s)
        if total - total != 0.0:  # NaN or inf somewhere (one test instead of nine on the hot path)
            bad = check_finite(_IN, [getattr(self, n) for n in _IN])
            if bad:
                return f"input {bad} = {getattr(self, bad)} is not finite; check what drives it"
            return "the control law overflowed (inputs far outside the flight envelope?)"
        self.L_cmd, self.M_cmd, self.N_cmd = out.U_cmd
        self.a_phi, self.a_theta, self.a_psi = out.a
        self.s_phi, self.s_theta, self.s_psi = out.s
        self.e_phi, self.e_theta, self.e_psi = out.e
        return None

    def _compute(self):
        return compute_control(
            (self.phi, self.theta, self.psi),
            (self.phi_dot, self.theta_dot, self.psi_dot),
            (self.p, self.q, self.r),
            (self.phi_ref, self.theta_ref, self.psi_ref),
            (self.phi_ref_dot, self.theta_ref_dot, self.psi_ref_dot),
            (self.phi_ref_ddot, self.theta_ref_ddot, self.psi_ref_ddot),
            (self.D_hat_phi, self.D_hat_theta, self.D_hat_psi),
            (self.L_ach, self.M_ach, self.N_ach),
            self._constants,
        )
