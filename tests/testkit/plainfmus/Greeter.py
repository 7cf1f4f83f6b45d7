"""Test FMU built by stock pythonfmu (no post-processing): String variables, a tunable and a fixed parameter.

y = gain * u + offset + level (``u`` a continuous input, ``level`` a discrete one); the String output ``message`` is
``greeting`` followed by the step count.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class Greeter(Fmi2Slave):
    """y = gain u + offset + level; message = greeting + ' ' + steps."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain = 1.0
        self.offset = 0.0
        self.u = 0.0
        self.level = 0.0
        self.y = 0.0
        self.steps = 0
        self.greeting = "hello"
        self.message = "hello 0"
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("offset", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("level", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self.register_variable(String("greeting", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(String("message", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.y = self.gain * self.u + self.offset + self.level
        self.message = f"{self.greeting} {self.steps}"

    def do_step(self, current_time, step_size):
        self.steps += 1
        self.y = self.gain * self.u + self.offset + self.level
        self.message = f"{self.greeting} {self.steps}"
        return True
