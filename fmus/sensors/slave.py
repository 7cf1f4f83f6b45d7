"""pythonfmu slave of the sensor suite (``SensorSuite.fmu``): a thin wrapper around ``ifntsm_sensors.suite``.

Staged by ``fmus/build.py`` as ``ifntsm_sensors_slave.py`` next to the bundled ``ifntsm_sensors`` package.
"""

from __future__ import annotations

import math

from ifntsm_sensors.fmi_support import SlaveBase, Var, check_finite, guard_hook, log_error, parameter_vars
from ifntsm_sensors.params import GROUP_UNIT, GROUPS, SIGNALS, SensorParams, check_params
from ifntsm_sensors.suite import NoiseSource, SensorState, initial_state, make_constants, measure, sample

_TEXT = {
    "phi": "roll Euler angle", "theta": "pitch Euler angle", "psi": "yaw Euler angle",
    "phi_dot": "roll Euler angle rate", "theta_dot": "pitch Euler angle rate", "psi_dot": "yaw Euler angle rate",
    "p": "body roll rate", "q": "body pitch rate", "r": "body yaw rate",
}  # fmt: skip
_UNIT = {s: GROUP_UNIT[g] for g, signals in GROUPS.items() for s in signals}
INPUTS = [Var(s, "input", _UNIT[s], f"true {_TEXT[s]} (from the plant)") for s in SIGNALS]
OUTPUTS = [
    Var(f"{s}_meas", "output", _UNIT[s], f"measured {_TEXT[s]}: lag, delay, bias, noise, quantization", depends_on=(s,))
    for s in SIGNALS
]
_OUT = tuple(v.name for v in OUTPUTS)
_STATE_KEY = "_sensor_state"


def _finite_or_none(h: float) -> float | None:
    return h if math.isfinite(h) else None  # JSON-friendly: the step size before the first step is inf


class SensorSuite(SlaveBase):
    """Attitude and rate sensors between the plant and the controller/observer: per signal a first-order lag,
    a transport delay on the communication grid, a bias, seeded white noise and quantization (identity by default).

    ``do_step(t, h)`` samples the inputs present at the call as the values of t + h and writes the measurement
    at once (direct feedthrough: a Gauss-Seidel master that steps this FMU after the plant and before the
    controller adds no delay). In initialization mode the outputs are the measurement of the current inputs.
    """

    author = "ifntsm-cosim developers"
    COMPONENT = "sensors"
    PARAMS = SensorParams
    VARIABLES: list[Var] = parameter_vars(SensorParams) + INPUTS + OUTPUTS
    HIDDEN_KEYS = (_STATE_KEY,)
    check_params = staticmethod(check_params)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._params = None
        self._constants = None
        self._state = None
        self._noise = None

    @guard_hook
    def enter_initialization_mode(self):
        # FMI 2.0 (2.2.8): outputs are initial unknowns; every read measures the inputs set so far.
        params = self.current_params()
        if not check_params(params):
            self._start(params)
            self.get_real = self._get_real_initializing

    @guard_hook
    def _get_real_initializing(self, vrs):
        self._start(self._params)
        return type(self).get_real(self, vrs)

    @guard_hook
    def exit_initialization_mode(self):
        self.__dict__.pop("get_real", None)  # back to the class's (fast) get_real for the run
        self._start(self.checked_params())

    def _start(self, params: SensorParams) -> None:
        """Settle every stage on the current inputs (sample 0) and write its measurement."""
        self._params = params
        self._noise = NoiseSource(params.seed)
        self._constants = make_constants(params, math.inf)  # no step yet: no lag, delay or PSD term at t0
        self._state = initial_state(self._inputs(), self._constants)
        self._write(measure(self._state, self._constants, self._noise))

    def _inputs(self) -> tuple[float, ...]:
        attrs = self.__dict__  # plain attributes (fmi_support.FastRealAccess)
        return tuple([attrs[s] for s in SIGNALS])

    @guard_hook
    def do_step(self, current_time: float, step_size: float) -> bool:
        u = self._inputs()
        total = sum(u)
        if total - total != 0.0:  # NaN or inf: keep the state, tell the master which input
            bad = check_finite(SIGNALS, u)
            log_error(self, f"sensors: input {bad} = {getattr(self, bad)} at t = {current_time:.6g} s is not finite")
            return False
        c = self._constants
        if c.h != step_size:
            try:
                c = self._constants = make_constants(self._params, step_size)
            except ValueError as exc:
                log_error(self, str(exc))
                return False
        self._state = sample(self._state, u, c)
        self._write(measure(self._state, c, self._noise))
        return True

    def _write(self, values) -> None:
        self.__dict__.update(zip(_OUT, values, strict=True))

    def hidden_state(self) -> dict:
        if self._state is None:
            return {_STATE_KEY: None}
        s = self._state
        line = [list(r) for r in s.line]
        return {_STATE_KEY: {"j": s.j, "lag": list(s.lag), "line": line, "h": _finite_or_none(self._constants.h)}}

    def restore_hidden_state(self, hidden: dict) -> None:
        saved = hidden[_STATE_KEY]
        if saved is None:  # saved before initialization: variables only
            return
        self._params = self.current_params()
        self._noise = NoiseSource(self._params.seed)
        h = saved["h"]
        self._constants = make_constants(self._params, math.inf if h is None else float(h))
        line = tuple(tuple(float(v) for v in row) for row in saved["line"])
        self._state = SensorState(int(saved["j"]), tuple(float(v) for v in saved["lag"]), line)
