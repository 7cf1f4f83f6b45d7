"""Test FMU: a linear spring-damper, F = -k x - c v, with direct feedthrough from x and v."""

from cosimtest_spring_lib.fmi_support import Var, register_variables
from pythonfmu import Fmi2Slave


class SpringDamper(Fmi2Slave):
    """Linear spring and damper to ground; the force follows the inputs without delay."""

    VARIABLES = [
        Var("k", "parameter", "N/m", "spring stiffness"),
        Var("c", "parameter", "N.s/m", "damping coefficient"),
        Var("x", "input", "m", "position of the attached mass"),
        Var("v", "input", "m/s", "velocity of the attached mass"),
        Var("F", "output", "N", "force on the mass", depends_on=("x", "v")),
    ]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 4.0
        self.c = 0.4
        self.x = 0.0
        self.v = 0.0
        register_variables(self, self.VARIABLES)

    @property
    def F(self) -> float:
        return -self.k * self.x - self.c * self.v

    def do_step(self, current_time, step_size):
        return True
