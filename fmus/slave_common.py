"""What every slave of the project does the same way in both FMI editions: no FMI package imported here.

Bundled into every FMU's core package next to its binding, ``fmi_support`` (FMI 2.0, pythonfmu) or
``fmi3_support`` (FMI 3.0, pythonfmu3, staged in the FMI 3.0 FMU under the name ``fmi_support``). A slave
declares its interface once, as a list of :class:`Var`; the binding turns it into its package's variables and
the builders (``fmus.build``, ``fmus.build3``) read the same list to complete the modelDescription.

:class:`SlaveCore` is the FMI-free part of each binding's ``SlaveBase``: parameters initialised from the
parameter dataclass's defaults, inputs and outputs at 0, parameters checked (every problem logged and raised at
once) and the FMU state extended with the core's hidden state. :class:`FastRealAccess` is the batched real
get/set both bindings use; :func:`offer_fast_access` lets the FMU's self-loading shim do the same in C.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import operator
import sys
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    Attributes
    ----------
    name : str
        Flat snake_case name; also the slave attribute that holds the value.
    causality : str
        ``"parameter"``, ``"input"`` or ``"output"``.
    unit : str
        FMI unit name (``"rad"``, ``"N.m"``, ``"kg.m2"``, ...); ``""`` for dimensionless.
    description : str
        One line that a user of another tool understands; cite the paper's equation where it has one.
    kind : type
        ``float``, ``int`` or ``bool``.
    variability : str or None
        ``"fixed"``/``"tunable"`` for parameters (default fixed); inputs and outputs default to ``continuous``
        for Real and ``discrete`` for Integer/Boolean.
    depends_on : tuple of str or None
        Outputs only: the inputs this output depends on directly within a step. ``()`` means none (a state
        output); ``None`` means "every input" (the FMI default).
    min, max : float or int or None
        The closed range the model accepts, in ``unit`` (None: no bound), written to the modelDescription's
        ``min``/``max`` so hosts can range-check values before the run. FMI bounds are inclusive: where the
        model needs a strict bound (``tau > 0``) the declared one is its closure (``min=0``) and the FMU's own
        parameter check refuses the end value itself.
    """

    name: str
    causality: str
    unit: str
    description: str
    kind: type = float
    variability: str | None = None
    depends_on: tuple[str, ...] | None = ()
    min: float | int | None = None
    max: float | int | None = None

    def limit_attributes(self) -> dict[str, str]:
        """``{"min": text, "max": text}`` of the declared bounds (only those set), as the modelDescription
        writes them: the shortest repr of a double for Real variables, a decimal integer for Integer ones."""
        fmt = repr if self.kind is float else str
        cast = float if self.kind is float else int
        return {k: fmt(cast(v)) for k, v in (("min", self.min), ("max", self.max)) if v is not None}

    def resolved_variability(self) -> str:
        if self.variability is not None:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.kind is float else "discrete"


def parameter_vars(params_class: type, *, tunable: Iterable[str] = ()) -> list[Var]:
    """Parameter variables from a frozen dataclass whose fields carry ``metadata={"unit", "description"}``.

    The class attribute ``LIMITS`` (a ``ClassVar``, optional) gives ``{field: (min, max)}``, either None, the
    declared bounds of :class:`Var`.
    """
    tunable = set(tunable)
    limits = dict(getattr(params_class, "LIMITS", {}))
    names = {f.name for f in dataclasses.fields(params_class)}
    unknown = sorted(set(limits) - names)
    if unknown:
        raise ValueError(f"{params_class.__name__}.LIMITS names no parameter: {', '.join(unknown)}")
    out = []
    for f in dataclasses.fields(params_class):
        kind = {"float": float, "int": int, "bool": bool}.get(f.type, f.type) if isinstance(f.type, str) else f.type
        out.append(
            Var(
                f.name,
                "parameter",
                f.metadata.get("unit", ""),
                f.metadata["description"],
                kind=kind,
                variability="tunable" if f.name in tunable else "fixed",
                min=limits.get(f.name, (None, None))[0],
                max=limits.get(f.name, (None, None))[1],
            )
        )
    return out


def index_real_attributes(slave, real_type: type) -> None:
    """Map value references of Real variables held as plain instance attributes to their attribute names.

    ``real_type`` is the binding's real variable class (pythonfmu's ``Real``, pythonfmu3's ``Float64``). Real
    attributes are made floats here, so that the fast path returns what pythonfmu's ``float(getter())`` would
    (start values in the modelDescription included). Variables held otherwise (a property, a nested name) are
    left to pythonfmu's getter and setter.
    """
    names: list[str | None] = [None] * (max(slave.vars, default=-1) + 1)
    settable: dict[int, str] = {}
    attrs = slave.__dict__
    for vr, var in slave.vars.items():
        name = var.name
        if not isinstance(var, real_type) or name not in attrs or hasattr(type(slave), name):
            continue
        if type(attrs[name]) is not float:
            attrs[name] = float(attrs[name])
        names[vr] = name
        if var.setter is not None:
            settable[vr] = name
    slave._fmi_real_names = tuple(names)
    slave._fmi_real_settable = settable
    slave._fmi_get_vrs = slave._fmi_set_vrs = None  # FastRealAccess resolves requests anew


SHIM_REGISTRY = "_selfload_slaves"  # the dict in ``sys`` that the self-loading shim creates (fmus/shim/selfload.c)


def offer_fast_access(slave, base: type) -> None:
    """Leave ``slave``'s Real attribute table where the FMU's self-loading shim looks for it (end of ``__init__``).

    The shim (``fmus/shim/selfload.c``) then answers the host's real get/set calls from the instance dict in C,
    without pythonfmu's per-call lists and method call, whenever :class:`FastRealAccess` would only read or write
    that dict: it takes, under this thread's identity in ``sys._selfload_slaves`` (which only a shim creates: in any
    other process this does nothing), the tuple ``(instance dict, names, settable, get hooks, set hooks, slave)``:
    per value reference the attribute a get (``names``) or a set (``settable``) may use, None where it may not,
    and the method names whose instance-level override (a slave's ``get_real`` of initialization mode) sends a
    call back to Python. Nothing is offered when ``type(slave)`` replaces one of those methods of ``base`` (the
    binding's ``SlaveBase``): pythonfmu then calls the slave's own.
    """
    registry = getattr(sys, SHIM_REGISTRY, None)
    if type(registry) is not dict:
        return
    hooks = (*slave._FMI_GET_HOOKS, *slave._FMI_SET_HOOKS)
    if any(getattr(type(slave), h, None) is not getattr(base, h, None) for h in hooks):
        return
    names = slave._fmi_real_names
    settable = tuple(slave._fmi_real_settable.get(vr) for vr in range(len(names)))
    registry[threading.get_ident()] = (
        slave.__dict__,
        names,
        settable,
        tuple(slave._FMI_GET_HOOKS),
        tuple(slave._FMI_SET_HOOKS),
        slave,
    )


class FastRealAccess:
    """Mixin (before the pythonfmu slave class) with a batched ``get_real``/``set_real`` on the instance dict.

    pythonfmu's own versions call a Python lambda, ``isinstance`` and ``getattr``/``setattr`` per value (about
    0.35 us each). A master asks for the same value references step after step, so the attribute names of the
    last request are kept: a repeated request is one list comparison and one ``operator.itemgetter`` (or
    ``dict.update``) call, 0.7 us for 41 values against 1.3 us for a per-value lookup and 14 us for pythonfmu's.
    Behaviour is pythonfmu's: values in request order, a non-Real or unknown reference raises pythonfmu's
    ``TypeError`` (the fallback below reproduces it), and a value set mid-batch before such an error stays set.
    """

    _fmi_get_vrs = _fmi_set_vrs = None  # the last request (the host's list) and what it resolved to
    _fmi_getter = _fmi_set_names = None
    # the methods a host's real get / set reaches (pythonfmu3's get_float64 calls get_real): see offer_fast_access
    _FMI_GET_HOOKS: tuple[str, ...] = ("get_real",)
    _FMI_SET_HOOKS: tuple[str, ...] = ("set_real",)

    def get_real(self, vrs):
        if vrs != self._fmi_get_vrs:
            self._fmi_getter = _attribute_getter(self._fmi_real_names, vrs)
            self._fmi_get_vrs = list(vrs)
        getter = self._fmi_getter
        if getter is not None:
            try:
                return list(getter(self.__dict__))
            except KeyError:  # an attribute not (yet) in the instance dict
                pass
        return super().get_real(vrs)

    def set_real(self, vrs, values):
        if vrs != self._fmi_set_vrs:
            self._fmi_set_names = _settable_names(self._fmi_real_settable, vrs)
            self._fmi_set_vrs = list(vrs)
        names = self._fmi_set_names
        if names is None or len(values) != len(names):
            super().set_real(vrs, values)
        else:
            self.__dict__.update(zip(names, values, strict=True))


def _attribute_getter(names: Sequence[str | None], vrs):
    """``attrs -> tuple of values`` for the Real references ``vrs``, or None if one is not a plain attribute."""
    try:
        wanted = [names[vr] for vr in vrs]
    except (IndexError, TypeError):
        return None
    if None in wanted:
        return None
    if len(wanted) == 1:
        (name,) = wanted
        return lambda attrs: (attrs[name],)
    return operator.itemgetter(*wanted) if wanted else (lambda attrs: ())


def _settable_names(settable: dict[int, str], vrs) -> list[str] | None:
    """Attribute names for setting the Real references ``vrs``, or None if one is not settable that way."""
    try:
        return [settable[vr] for vr in vrs]
    except (KeyError, TypeError):
        return None


def params_from_slave(slave, params_class: type):
    """Build the frozen parameter dataclass from the slave's current attribute values (at exit_initialization)."""
    values = {}
    for f in dataclasses.fields(params_class):
        value = getattr(slave, f.name)
        kind = f.type if not isinstance(f.type, str) else {"float": float, "int": int, "bool": bool}.get(f.type)
        values[f.name] = kind(value) if kind in (float, int, bool) else value
    return params_class(**values)


def check_finite(names: Sequence[str], values: Sequence[float]) -> str | None:
    """Name of the first non-finite value, or None when all are finite."""
    for name, value in zip(names, values, strict=True):
        if not math.isfinite(value):
            return name
    return None


class ParameterError(ValueError):
    """Invalid FMU parameters; the message lists every problem, one per line."""


def pin_before_raise(slave) -> None:
    """Call right before raising out of a pythonfmu hook on purpose: the failed instance must stay intact.

    pythonfmu 0.7.0's C++ error handler releases its references to the slave instance, its class and its log
    queue, and ``fmi2FreeInstance`` releases them a second time (``PySlaveInstance::handle_py_exception``
    and the destructor both call ``cleanPyObject``), which frees live objects: a later garbage collection
    segfaults the host process. pythonfmu3 0.3.4 has the same pair (``handle_py_exception`` and the
    destructor of ``PySlaveInstance``, run by ``fmi3FreeInstance``). One extra reference to each of the three
    balances that; if the host (as FMI 2.0 requires after fmi2Fatal) never frees the instance, they merely stay
    allocated.
    """
    import ctypes

    for obj in (slave, type(slave), slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def guard_hook(method):
    """Decorate every pythonfmu hook that may raise: the instance is pinned (:func:`pin_before_raise`) first.

    Covers deliberate raises (bad parameters) and unexpected ones alike, in initialization, ``do_step`` and the
    FMU-state hooks. ``do_step(self, current_time, step_size)`` (pythonfmu's signature) gets a wrapper with the same
    two arguments, which calls it without packing ``*args``/``**kwargs``: it runs every step.
    """
    code = method.__code__
    simple = not code.co_kwonlyargcount and not code.co_flags & (inspect.CO_VARARGS | inspect.CO_VARKEYWORDS)
    if simple and code.co_varnames[1 : code.co_argcount] == ("current_time", "step_size"):

        def hook(self, current_time, step_size):
            try:
                return method(self, current_time, step_size)
            except BaseException:
                pin_before_raise(self)
                raise

    else:

        def hook(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except BaseException:
                pin_before_raise(self)
                raise

    return functools.wraps(method)(hook)


def raise_if_problems(component: str, problems: Sequence[str]) -> None:
    """Raise :class:`ParameterError` naming every bad parameter at once (empty ``problems``: nothing happens).

    Raise it only from a hook decorated with :func:`guard_hook`.
    """
    if problems:
        raise ParameterError(f"{component}: invalid parameters: " + "; ".join(problems))


class SlaveCore:
    """The FMI-free part of a binding's ``SlaveBase`` (put it first among the bases).

    A binding provides :meth:`_register` (turn :attr:`VARIABLES` into its variables) and :meth:`_log_error`;
    a slave sets the class attributes below and keeps only what is its own: the core calls in the FMI hooks,
    writing the outputs, and (through :meth:`hidden_state` / :meth:`restore_hidden_state`) the state of its core
    that no FMU variable holds.

    Attributes
    ----------
    COMPONENT : str
        Prefix of every log and error message (``"controller"``, ...).
    PARAMS : type
        Frozen parameter dataclass; one FMU parameter per field, its default the start value.
    VARIABLES : list of Var
        The whole interface (parameters, inputs, outputs); inputs and outputs start at 0.
    HIDDEN_KEYS : tuple of str
        Keys :meth:`hidden_state` adds to the FMU state (a dict of the variables).
    """

    COMPONENT: str = ""
    PARAMS: type
    VARIABLES: list[Var] = []
    HIDDEN_KEYS: tuple[str, ...] = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = self.PARAMS()
        for f in dataclasses.fields(self.PARAMS):
            setattr(self, f.name, getattr(defaults, f.name))
        for v in self.VARIABLES:
            if v.causality != "parameter":
                setattr(self, v.name, 0.0)
        self._register(self.VARIABLES)
        self._t0 = 0.0

    def _register(self, variables: Sequence[Var]) -> None:
        raise NotImplementedError("the FMI binding registers the variables")

    def _log_error(self, message: str) -> None:
        raise NotImplementedError("the FMI binding logs")

    @staticmethod
    def check_params(params) -> list[str]:
        """Every problem with ``params``, one message each (override with the core's ``check_params``)."""
        return []

    def log_parameter_problems(self, problems: Sequence[str]) -> None:
        """Report invalid parameters through the FMI logger (one line; a subclass may log one per problem)."""
        self._log_error(f"{self.COMPONENT}: invalid parameters: " + "; ".join(problems))

    def current_params(self):
        """The parameter dataclass of the slave's current values (see :func:`params_from_slave`)."""
        return params_from_slave(self, self.PARAMS)

    def checked_params(self):
        """:meth:`current_params`, after logging and raising :class:`ParameterError` for every problem.

        Call it only from a hook decorated with :func:`guard_hook` (``exit_initialization_mode``).
        """
        params = self.current_params()
        problems = self.check_params(params)
        if problems:
            self.log_parameter_problems(problems)
        raise_if_problems(self.COMPONENT, problems)
        return params

    def hidden_state(self) -> dict:
        """The core's state that no variable holds, as JSON-friendly values under :attr:`HIDDEN_KEYS`."""
        return {}

    def restore_hidden_state(self, hidden: dict) -> None:
        """Called after the variables are restored, with :attr:`HIDDEN_KEYS` -> saved value (None if absent)."""

    @guard_hook
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state.update(self.hidden_state())
        return state

    @guard_hook
    def _set_fmu_state(self, state):
        state = dict(state)
        hidden = {key: state.pop(key, None) for key in self.HIDDEN_KEYS}
        super()._set_fmu_state(state)
        self.restore_hidden_state(hidden)
