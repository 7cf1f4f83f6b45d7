"""Test FMU: a static gain y = k u with Integer and Boolean pass-through signals."""

from cosimtest_gain_lib.fmi_support import Var, register_variables
from pythonfmu import Fmi2Slave


class Gain(Fmi2Slave):
    """Static gain with an enable switch; passes an Integer input through."""

    VARIABLES = [
        Var("k", "parameter", "", "gain"),
        Var("u", "input", "", "input signal"),
        Var("n", "input", "", "integer input", kind=int),
        Var("enable", "input", "", "output is k u when true, 0 otherwise", kind=bool),
        Var("y", "output", "", "k u", depends_on=("u", "enable")),
        Var("n_out", "output", "", "copy of n", kind=int, depends_on=("n",)),
        Var("positive", "output", "", "u > 0", kind=bool, depends_on=("u",)),
    ]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.n = 0
        self.enable = True
        register_variables(self, self.VARIABLES)

    @property
    def y(self) -> float:
        return self.k * self.u if self.enable else 0.0

    @property
    def n_out(self) -> int:
        return self.n

    @property
    def positive(self) -> bool:
        return self.u > 0.0

    def do_step(self, current_time, step_size):
        return True
