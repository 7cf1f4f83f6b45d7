"""pythonfmu slave of the BWB aircraft plant (``BwbAircraft.fmu``): copy inputs, call the core, write outputs.

Staged by ``fmus.build`` as ``ifntsm_plant_slave.py`` next to the core package ``ifntsm_plant`` (the files of
``fmus/plant`` plus ``fmi_support``), so the imports below only resolve inside the built FMU.
"""

from __future__ import annotations

import math
import operator

from ifntsm_plant.fmi_support import SlaveBase, Var, guard_hook, log_error, parameter_vars
from ifntsm_plant.model import (
    OUTPUT_NAMES,
    DomainError,
    PlantState,
    advance,
    build_model,
    initial_state,
    outputs,
    rates_at,
)
from ifntsm_plant.params import UNCERTAINTY_PARAMS, AircraftParams, check_params
from ifntsm_plant.trim import TrimError

_SURFACE_TEXT = {
    "ie_l": "left inner elevon", "ie_r": "right inner elevon", "oe_l": "left outer elevon",
    "oe_r": "right outer elevon", "dr_l": "left split drag rudder", "dr_r": "right split drag rudder",
}  # fmt: skip
_SURFACE_SIGN = {"ie": "trailing edge down > 0", "oe": "trailing edge down > 0", "dr": "opening |d| counts"}
MOMENT_INPUTS = ("L_cmd", "M_cmd", "N_cmd")
DEFLECTION_INPUTS = tuple(f"delta_{s}_cmd" for s in _SURFACE_TEXT)
_moments, _deflections = operator.itemgetter(*MOMENT_INPUTS), operator.itemgetter(*DEFLECTION_INPUTS)  # of __dict__

INPUTS = [
    Var(
        f"{c}_cmd",
        "input",
        "N.m",
        f"commanded total {axis} moment U_{i + 1} about the reference point (eq. 2), allocated to the "
        "surfaces (allocation on)",
    )
    for i, (c, axis) in enumerate((("L", "rolling"), ("M", "pitching"), ("N", "yawing")))
] + [
    Var(f"delta_{s}_cmd", "input", "rad", f"{t} deflection command, {_SURFACE_SIGN[s[:2]]} (allocation off)")
    for s, t in _SURFACE_TEXT.items()
]

_OUTPUT_INFO = {
    "phi": ("rad", "roll angle, eq. (6)"),
    "theta": ("rad", "pitch angle, eq. (6)"),
    "psi": ("rad", "yaw angle, eq. (6)"),
    "p": ("rad/s", "body roll rate"),
    "q": ("rad/s", "body pitch rate"),
    "r": ("rad/s", "body yaw rate"),
    "phi_dot": ("rad/s", "roll angle rate X_dot = P_X^-1 omega, eq. (6)"),
    "theta_dot": ("rad/s", "pitch angle rate X_dot = P_X^-1 omega, eq. (6)"),
    "psi_dot": ("rad/s", "yaw angle rate X_dot = P_X^-1 omega, eq. (6)"),
    "u": ("m/s", "body x velocity of the reference point"),
    "v": ("m/s", "body y velocity of the reference point"),
    "w": ("m/s", "body z velocity of the reference point"),
    "V": ("m/s", "true airspeed"),
    "alpha": ("rad", "angle of attack"),
    "beta": ("rad", "sideslip angle"),
    "h": ("m", "altitude of the reference point"),
    "L_ctrl": ("N.m", "rolling moment the surfaces produce (true model, with k_C)"),
    "M_ctrl": ("N.m", "pitching moment the surfaces produce (true model, with k_C)"),
    "N_ctrl": ("N.m", "yawing moment the surfaces produce (true model, with k_C)"),
    "L_ach": ("N.m", "achieved total rolling moment U_ach: nominal model at the measured surface positions"),
    "M_ach": ("N.m", "achieved total pitching moment U_ach: nominal model at the measured surface positions"),
    "N_ach": ("N.m", "achieved total yawing moment U_ach: nominal model at the measured surface positions"),
    "D_phi": ("rad/s2", "true lumped disturbance D = X_ddot - B U_ach, roll channel, eq. (16)"),
    "D_theta": ("rad/s2", "true lumped disturbance D = X_ddot - B U_ach, pitch channel, eq. (16)"),
    "D_psi": ("rad/s2", "true lumped disturbance D = X_ddot - B U_ach, yaw channel, eq. (16)"),
    "thrust": ("N", "constant thrust along body x (solved by the trim)"),
    "delta_e_trim": ("rad", "trim deflection of all four elevons (a bare-airframe user's zero command)"),
}
for _s, _t in _SURFACE_TEXT.items():
    _OUTPUT_INFO[f"delta_{_s}"] = ("rad", f"actual {_t} deflection, {_SURFACE_SIGN[_s[:2]]}")

OUTPUTS = [Var(n, "output", *_OUTPUT_INFO[n]) for n in OUTPUT_NAMES]
_STATE_KEY = "_plant_state"
# The uncertainty of eqs. (3)-(5) acts only from t_uncertainty: its parameters are tunable, so that a master may
# set them in step mode before then (a checkpoint of the common prefix, orchestrator.checkpoint), and ACTS_FROM
# declares it in the modelDescription (fmus.build writes the annotation).
LATE_PARAMS = UNCERTAINTY_PARAMS
_late_values = operator.itemgetter(*LATE_PARAMS)  # of the instance dict (the parameters are plain attributes)
_late_params = operator.attrgetter(*LATE_PARAMS)
_MODELS_KEPT = 4  # built models kept per instance (trim included): a checkpoint's and the runs' from it

class BwbAircraft(SlaveBase):
    """6-DoF blended-wing-body aircraft (eq. 1 with CG offset) with aerodynamics, actuators, control
    allocation, trim and uncertainty injection, after 'Robust IFNTSM-ESO Control Design for Aircraft Subject
    to Parameter Uncertainties'.

    Inputs are the commanded total moment (allocation on) or six deflections (allocation off); outputs are
    attitude, rates, air data, surface positions, the achieved nominal moment and the true lumped disturbance.
    """

    author = "ifntsm-cosim developers"
    COMPONENT = "plant"
    PARAMS = AircraftParams
    VARIABLES = parameter_vars(AircraftParams, tunable=LATE_PARAMS) + INPUTS + OUTPUTS
    HIDDEN_KEYS = (_STATE_KEY,)
    ACTS_FROM = {"t_uncertainty": LATE_PARAMS}
    check_params = staticmethod(check_params)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._model = None
        self._state = None
        self._rates = None  # derivative of _state at the last output time, reused by the next step
        self._steps = 0
        self._late = None  # LATE_PARAMS values of _model: others set in step mode rebuild it at the next step
        self._models = {}  # AircraftParams -> PlantModel, the last few built

    @guard_hook
    def enter_initialization_mode(self):
        # Parameters set before initialization are known here: trim now, so that a master reading outputs in
        # initialization mode (to settle the connections before the first step) sees the trimmed aircraft.
        params = self.current_params()
        if not check_params(params):
            try:
                self._initialize(params)
            except TrimError:
                pass  # reported at exitInitializationMode, after the master had the chance to set parameters

    @guard_hook
    def exit_initialization_mode(self):
        params = self.checked_params()
        if self._model is None or self._model.params != params:  # parameters changed in initialization mode
            try:
                self._initialize(params)
            except TrimError as exc:
                log_error(self, f"plant: {exc}")
                raise
        trim = self._model.trim
        if trim.solved:
            self.log(f"plant: trimmed at alpha = {trim.alpha:.6f} rad, delta_e = {trim.delta_e:.6f} rad, "
                     f"thrust = {trim.thrust:.1f} N")  # fmt: skip

    def _initialize(self, params: AircraftParams) -> None:
        self._model = None
        self._use_model(params)
        self._state = initial_state(self._model)
        self._rates = None
        self._steps = 0
        self._write_outputs(self._t0)

    def _use_model(self, params: AircraftParams) -> None:
        """Make the model of ``params`` current (built, or one of the last few built: the trim takes ~40 ms)."""
        model = self._models.pop(params, None) or build_model(params)
        self._models[params] = model
        while len(self._models) > _MODELS_KEPT:
            del self._models[next(iter(self._models))]
        self._model, self._late = model, _late_params(params)

    def _retune(self, t) -> bool:
        """A tunable parameter was set in step mode: rebuild the model (False, logged: the values are invalid)."""
        params = self.current_params()
        problems = check_params(params)
        if problems:
            self.log_parameter_problems([f"{p} (set at t = {t:.6g} s)" for p in problems])
            return False
        try:
            self._use_model(params)
        except (TrimError, ValueError) as exc:
            log_error(self, f"plant: {exc} (parameters set at t = {t:.6g} s)")
            return False
        self._rates = None
        return True

    @guard_hook
    def do_step(self, current_time, step_size):
        if _late_values(self.__dict__) != self._late and not self._retune(current_time):
            return False
        command = self._command(current_time)
        if command is None:
            return False
        try:
            state = advance(self._model, self._state, current_time, step_size, command, self._rates)
        except DomainError as exc:
            log_error(self, str(exc))
            return False
        self._state = state
        self._steps += 1
        self._write_outputs(current_time + step_size)
        return True

    def _command(self, t):
        allocation = self._model.params.allocation
        names = MOMENT_INPUTS if allocation else DEFLECTION_INPUTS
        values = (_moments if allocation else _deflections)(self.__dict__)  # plain float attributes: no float()
        total = sum(values)
        if total - total != 0.0:  # NaN or inf somewhere (one test instead of three or six on the hot path)
            for n, v in zip(names, values, strict=True):
                if not math.isfinite(v):
                    log_error(self, f"plant: input {n} = {v} at t = {t:.6g} s is not finite; check its source")
                    return None
        return values

    def _write_outputs(self, t):
        self._rates = rates_at(self._model, self._state, t)
        self.__dict__.update(zip(OUTPUT_NAMES, outputs(self._model, self._state, t, self._rates), strict=True))

    def log_parameter_problems(self, problems) -> None:
        for problem in problems:
            log_error(self, f"plant: parameter {problem}")

    # FMU state: registered variables (pythonfmu's default) plus the hidden integrator state
    def hidden_state(self) -> dict:
        if self._state is None:
            return {}
        x, delta = list(self._state.x), list(self._state.delta)
        saved = {"x": x, "delta": delta, "steps": self._steps}
        if self._state.rate:  # second-order actuators
            saved["rate"] = list(self._state.rate)
        if self._state.queue:  # delayed surface commands
            saved["queue"] = [list(c) for c in self._state.queue]
        return {_STATE_KEY: saved}

    def restore_hidden_state(self, saved: dict) -> None:
        hidden = saved[_STATE_KEY]
        if hidden is None:  # saved before initialization: variables only
            return
        params = self.current_params()
        if self._model is None or params != self._model.params:  # fresh instance, or other parameter values
            self._use_model(params)
        x, delta, rate = (tuple(float(v) for v in hidden.get(key, ())) for key in ("x", "delta", "rate"))
        queue = tuple(tuple(float(v) for v in c) for c in hidden.get("queue", ()))
        self._state = PlantState(x, delta, rate, queue)
        self._rates = None
        self._steps = int(hidden["steps"])
