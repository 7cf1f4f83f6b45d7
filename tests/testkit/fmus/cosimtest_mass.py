"""Test FMU: a point mass, m x'' = F, integrated exactly for a force held constant over each step."""

from cosimtest_mass_lib.fmi_support import Var, register_variables
from pythonfmu import Fmi2Slave


class Mass(Fmi2Slave):
    """Point mass driven by a force input; exact integration of a zero-order-hold force."""

    VARIABLES = [
        Var("m", "parameter", "kg", "mass"),
        Var("x0", "parameter", "m", "initial position"),
        Var("v0", "parameter", "m/s", "initial velocity"),
        Var("F", "input", "N", "force on the mass"),
        Var("x", "output", "m", "position", depends_on=()),
        Var("v", "output", "m/s", "velocity", depends_on=()),
    ]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m = 1.0
        self.x0 = 1.0
        self.v0 = 0.0
        self.F = 0.0
        self._state = None  # (x, v) once initialization is over
        register_variables(self, self.VARIABLES)

    @property
    def x(self) -> float:
        # Before exitInitializationMode the output is the (possibly just set) initial position.
        return self.x0 if self._state is None else self._state[0]

    @property
    def v(self) -> float:
        return self.v0 if self._state is None else self._state[1]

    def exit_initialization_mode(self):
        self._state = (self.x0, self.v0)

    def do_step(self, current_time, step_size):
        x, v = self._state
        a = self.F / self.m
        self._state = (x + v * step_size + 0.5 * a * step_size**2, v + a * step_size)
        return True
