"""The FMI 2.0 binding of the project's slaves: pythonfmu's variables, logging and slave class.

This module is bundled *into* every FMI 2.0 FMU (the builder copies it into the FMU's uniquely named core
package, next to ``slave_common``), so it imports only the standard library and pythonfmu's own runtime, which
pythonfmu embeds in each FMU. Its FMI 3.0 counterpart is ``fmi3_support`` (the same names, on pythonfmu3).

A slave declares its interface once, as a list of :class:`Var`. :func:`register_variables` turns that list into
pythonfmu variables, and the builder (``fmus.build``) reads the same list to write units, descriptions,
variabilities and dependencies into the modelDescription, so the two can never drift apart.

:class:`SlaveBase` holds what every slave of the project does the same way (``slave_common.SlaveCore``) on
pythonfmu's ``Fmi2Slave``, with :class:`FastRealAccess` for the per-step real values.
"""

from __future__ import annotations

from collections.abc import Sequence

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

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

_TYPES = {float: Real, int: Integer, bool: Boolean}


def register_variables(slave, variables: Sequence[Var]) -> None:
    """Register every :class:`Var` on a pythonfmu slave; the slave attribute of the same name holds the value.

    Call it once, at the end of ``__init__``, after every attribute is set: it also builds the value-reference
    index that :class:`FastRealAccess` reads.
    """
    for v in variables:
        if not hasattr(slave, v.name):
            raise AttributeError(f"{type(slave).__name__}: attribute {v.name!r} must be set before registering")
        cls = _TYPES[v.kind]
        slave.register_variable(
            cls(
                v.name,
                causality=getattr(Fmi2Causality, v.causality),
                variability=getattr(Fmi2Variability, v.resolved_variability()),
                description=v.description,
            )
        )
    index_real_variables(slave)


def index_real_variables(slave) -> None:
    """:func:`~slave_common.index_real_attributes` for pythonfmu's ``Real`` variables."""
    index_real_attributes(slave, Real)


def log_error(slave, message: str) -> None:
    """Log an error through the FMI logger (``%`` escaped: pythonfmu treats the message as a format string)."""
    slave.log(message.replace("%", "%%"), Fmi2Status.error)


class SlaveBase(SlaveCore, FastRealAccess, Fmi2Slave):
    """Base of the project's pythonfmu (FMI 2.0) slaves: :class:`~slave_common.SlaveCore` on ``Fmi2Slave``.

    See :class:`~slave_common.SlaveCore` for the class attributes a slave sets (``COMPONENT``, ``PARAMS``,
    ``VARIABLES``, ``HIDDEN_KEYS``) and the hooks it may override.
    """

    def _register(self, variables: Sequence[Var]) -> None:
        register_variables(self, variables)
        offer_fast_access(self, SlaveBase)

    def _log_error(self, message: str) -> None:
        log_error(self, message)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0 = float(start_time)
