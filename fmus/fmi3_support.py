"""The FMI 3.0 binding of the project's slaves: pythonfmu3's variables, logging and slave class.

The counterpart of ``fmi_support`` (FMI 2.0, pythonfmu), with the same names. ``fmus.build3`` stages this module
into every FMI 3.0 FMU's core package *under the name* ``fmi_support``, next to ``slave_common`` and the FMU's
own ``slave.py`` (its imports renamed to the 3.0 package): that module's ``from <package>.fmi_support import
SlaveBase, Var, ...`` then builds the very same slave class, hooks and :class:`Var` list, on pythonfmu3. Both
editions run one implementation of each slave; ``fmus/<fmu>/slave3.py`` only names the class for pythonfmu3.

Inside the FMU it imports the standard library, pythonfmu3's runtime (which pythonfmu3 embeds in each FMU) and
``slave_common`` only.

Differences from FMI 2.0 this binding absorbs:

- pythonfmu3 calls ``get_float64``/``set_float64``; they go through :class:`FastRealAccess`'s ``get_real``/
  ``set_real`` (so a slave's temporary ``self.get_real = ...`` of initialization mode works in both editions).
- FMI 3.0's log callback takes the message as it is (no printf format): ``%`` is not escaped.
- pythonfmu3 0.3.4 drops the ``startTime`` of ``fmi3EnterInitializationMode`` and never calls
  ``setup_experiment``: a slave whose outputs depend on the start time (``USES_START_TIME``) assumes 0 and
  refuses, at its first step, to run from another time, with a message saying so (:class:`Fmi3Edition`).
- FMI 3.0 requires an independent variable: ``time`` [s], registered after the slave's variables.
"""

from __future__ import annotations

from collections.abc import Sequence

from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Slave, Fmi3SlaveBase, Fmi3Variability, Int32
from pythonfmu3.enums import Fmi3Status

from .slave_common import (  # noqa: F401  (re-exported: the slaves import them from their binding)
    FastRealAccess,
    ParameterError,
    SlaveCore,
    Var,
    check_finite,
    guard_hook,
    index_real_attributes,
    offer_fast_access,
    parameter_vars,
    params_from_slave,
    pin_before_raise,
    raise_if_problems,
)

_TYPES = {float: Float64, int: Int32, bool: Boolean}
START_TIME = 0.0  # the start time a USES_START_TIME slave assumes (pythonfmu3 does not pass the host's)
TIME = "time"  # the independent variable


def register_variables(slave, variables: Sequence[Var]) -> None:
    """Register every :class:`Var` on a pythonfmu3 slave (Float64, Int32, Boolean); see ``fmi_support``."""
    for v in variables:
        if not hasattr(slave, v.name):
            raise AttributeError(f"{type(slave).__name__}: attribute {v.name!r} must be set before registering")
        slave.register_variable(
            _TYPES[v.kind](
                v.name,
                causality=getattr(Fmi3Causality, v.causality),
                variability=getattr(Fmi3Variability, v.resolved_variability()),
                description=v.description,
            )
        )
    index_real_attributes(slave, Float64)


def log_error(slave, message: str) -> None:
    """Log an error through the FMI 3.0 logger (the message as it is: FMI 3.0 formats nothing)."""
    slave.log(message, Fmi3Status.error)


class _Float64Fallback:
    """pythonfmu3's own per-value ``get_float64``/``set_float64`` as :class:`FastRealAccess`'s fallback."""

    def get_real(self, vrs):
        return Fmi3SlaveBase.get_float64(self, vrs)

    def set_real(self, vrs, values):
        Fmi3SlaveBase.set_float64(self, vrs, values)


class SlaveBase(SlaveCore, FastRealAccess, _Float64Fallback, Fmi3Slave):
    """Base of the project's pythonfmu3 (FMI 3.0) slaves: :class:`~slave_common.SlaveCore` on ``Fmi3Slave``.

    Registers, after the slave's :class:`Var` list, the independent variable ``time`` that FMI 3.0 requires
    (a Float64 [s]; :class:`Fmi3Edition` keeps it at the time of the outputs).
    """

    _FMI_GET_HOOKS = ("get_float64", "get_real")
    _FMI_SET_HOOKS = ("set_float64", "set_real")

    def __init__(self, **kwargs):
        self.time = START_TIME
        super().__init__(**kwargs)
        self._t0 = START_TIME

    def _register(self, variables: Sequence[Var]) -> None:
        for v in variables:
            if v.name == TIME:
                raise AttributeError(f"{type(self).__name__}: {TIME!r} is FMI 3.0's independent variable")
        self.register_variable(
            Float64(TIME, causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous)
        )
        register_variables(self, variables)
        offer_fast_access(self, SlaveBase)

    def _log_error(self, message: str) -> None:
        log_error(self, message)

    def setup_experiment(self, start_time):  # pythonfmu3's hook; 0.3.4 never calls it (see the module docstring)
        self._t0 = self.time = float(start_time)

    def get_float64(self, vrs):
        return self.get_real(vrs)

    def set_float64(self, vrs, values):
        self.set_real(vrs, values)


class Fmi3Edition:
    """First base of every ``slave3`` class: the start-time check and the independent variable ``time``.

    Attributes
    ----------
    USES_START_TIME : bool
        The slave's outputs depend on the start time (the command generator's references, the plant's
        time-scheduled uncertainty): it runs from :data:`START_TIME` only. False for a slave whose outputs depend
        on its inputs and state alone.
    """

    USES_START_TIME = True
    _stepped = False

    @guard_hook
    def do_step(self, current_time, step_size):
        if not self._stepped:
            if self.USES_START_TIME and current_time != self._t0:  # refused, now and at every later attempt
                log_error(
                    self,
                    f"{self.COMPONENT}: the FMI 3.0 edition was started at t = {current_time:.6g} s but runs from "
                    f"t = {self._t0:g} s only (pythonfmu3 0.3.4 does not pass fmi3EnterInitializationMode's "
                    "startTime to the FMU); start at 0 or use the FMI 2.0 edition",
                )
                return False
            self._stepped = True
        ok = super().do_step(current_time, step_size)
        if ok:
            self.time = current_time + step_size
        return ok
