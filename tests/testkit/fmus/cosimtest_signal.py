"""Test FMU: a source of known signals, y = a + b t, a step counter and a switch."""

from cosimtest_signal_lib.fmi_support import Var, register_variables
from pythonfmu import Fmi2Slave


class Signal(Fmi2Slave):
    """Ramp y = a + b t evaluated at the end of each step, plus Integer and Boolean outputs."""

    VARIABLES = [
        Var("a", "parameter", "", "ramp offset"),
        Var("b", "parameter", "1/s", "ramp slope"),
        Var("t_on", "parameter", "s", "time from which 'on' is true"),
        Var("y", "output", "", "a + b t", depends_on=()),
        Var("count", "output", "", "number of steps taken", kind=int, depends_on=()),
        Var("on", "output", "", "t >= t_on", kind=bool, depends_on=()),
    ]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.0
        self.b = 1.0
        self.t_on = 0.5
        self.count = 0
        self._t = 0.0
        register_variables(self, self.VARIABLES)

    @property
    def y(self) -> float:
        return self.a + self.b * self._t

    @property
    def on(self) -> bool:
        return self._t >= self.t_on

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t = start_time

    def do_step(self, current_time, step_size):
        self._t = current_time + step_size
        self.count += 1
        return True
