"""A user's own pythonfmu FMU, written as pythonfmu's documentation shows (no project helper): a discrete PID.

It is built with stock pythonfmu (``pythonfmu build``) by the ``cosim fmu fix`` tests, so it has every flaw such
an FMU has: no units, Integer/Boolean variables left ``continuous``, no ``<InitialUnknowns>``, outputs that
declare no dependencies, a binary that leaves libpython to the host. It imports numpy, as a user's model would
(saturation with ``numpy.clip``), so that a fixed FMU must find numpy in a plain C host.

u = clip(kp e + ki int(e) + kd de/dt, -u_max, u_max), e = r - y; the integral is the forward-Euler sum over the
steps (k * h) while ``enable`` is true; ``n_steps`` counts the steps.
"""

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class UserPid(Fmi2Slave):
    author = "a user"
    description = "Discrete PID controller with output saturation"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp = 2.0
        self.ki = 0.5
        self.kd = 0.1
        self.u_max = 10.0
        self.r = 0.0
        self.y = 0.0
        self.enable = True
        self.u = 0.0
        self.integral = 0.0
        self.n_steps = 0
        self._e_prev = 0.0
        for name in ("kp", "ki", "kd", "u_max"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("r", causality=Fmi2Causality.input, description="set point"))
        self.register_variable(Real("y", causality=Fmi2Causality.input, description="measurement"))
        self.register_variable(Boolean("enable", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output, description="command"))
        self.register_variable(Real("integral", causality=Fmi2Causality.output))
        self.register_variable(Integer("n_steps", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self._e_prev = self.r - self.y

    def do_step(self, current_time, step_size):
        e = self.r - self.y
        if self.enable:
            self.integral += e * step_size
        raw = self.kp * e + self.ki * self.integral + self.kd * (e - self._e_prev) / step_size
        self.u = float(np.clip(raw, -self.u_max, self.u_max))
        self._e_prev = e
        self.n_steps += 1
        return True
