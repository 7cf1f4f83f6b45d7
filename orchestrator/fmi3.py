"""FMI 3.0 co-simulation FMUs in the orchestrator: the model (its modelDescription) and one instance.

:class:`Fmi3Model` has the interface of :class:`~orchestrator.fmi.FmuModel` and :class:`Fmi3Instance` that of
:class:`~orchestrator.fmi.FmuInstance`, over fmpy's FMI 3 API (``fmpy.fmi3.FMU3Slave``'s typed ctypes functions),
so that a :class:`~orchestrator.system.System` may hold FMUs of both versions. FMI 3.0 types are given the names
the rest of the orchestrator uses (Float64 -> ``Real``, Int32 -> ``Integer``, Boolean, String); the master's
step loop, the harness and the input tables call an instance through :attr:`Fmi3Instance.raw`, a table of the
FMI 2.0 call names they use, each mapped onto its FMI 3.0 function (``fmi2GetReal`` -> ``fmi3GetFloat64`` with
``nValues``, ``fmi2DoStep`` -> ``fmi3DoStep`` with its event outputs checked, ``fmi2SetupExperiment`` kept for
``fmi3EnterInitializationMode``, Booleans copied between ``int`` and ``bool`` arrays). Errors name the FMI 3.0
function.

Refused when loading, with a message naming the feature: Model Exchange or Scheduled Execution only, event mode
(``hasEventMode``), clocks, arrays, types other than Float64/Int32/Boolean/String (Float32, Int8..UInt64,
Binary, Enumeration), and FMUs that may return early from a step.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
from pathlib import Path

import fmpy
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from . import archive, xmlsafe
from .errors import SimulationError, SspError
from .fmi import FmuInstance, FmuModel, Variable
from .units import Unit

LOG = logging.getLogger("orchestrator.fmu")
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}
# the FMI 2.0 call names the orchestrator uses -> the FMI 3.0 function each one calls (for messages)
FMI3_NAME = {
    "fmi2Instantiate": "fmi3InstantiateCoSimulation",
    "fmi2SetupExperiment": "fmi3EnterInitializationMode",
    "fmi2EnterInitializationMode": "fmi3EnterInitializationMode",
    "fmi2ExitInitializationMode": "fmi3ExitInitializationMode",
    "fmi2DoStep": "fmi3DoStep",
    "fmi2Terminate": "fmi3Terminate",
    "fmi2Reset": "fmi3Reset",
    "fmi2FreeInstance": "fmi3FreeInstance",
    "fmi2GetReal": "fmi3GetFloat64",
    "fmi2SetReal": "fmi3SetFloat64",
    "fmi2GetInteger": "fmi3GetInt32",
    "fmi2SetInteger": "fmi3SetInt32",
    "fmi2GetBoolean": "fmi3GetBoolean",
    "fmi2SetBoolean": "fmi3SetBoolean",
    "fmi2GetString": "fmi3GetString",
    "fmi2SetString": "fmi3SetString",
    "fmi2GetFMUstate": "fmi3GetFMUState",
    "fmi2SetFMUstate": "fmi3SetFMUState",
    "fmi2FreeFMUstate": "fmi3FreeFMUState",
    "fmi2SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
    "fmi2SerializeFMUstate": "fmi3SerializeFMUState",
    "fmi2DeSerializeFMUstate": "fmi3DeserializeFMUState",
}
_SAME_SIGNATURE = (
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2FreeInstance",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
)
_WITH_N_VALUES = ("fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetInteger", "fmi2GetString", "fmi2SetString")


def fmi_version(path: Path, label: str, limits: archive.ArchiveLimits = archive.DEFAULT_LIMITS) -> str:
    """The ``fmiVersion`` attribute of the FMU's modelDescription (``"?"`` when it has none)."""
    data = archive.read_member(path, "modelDescription.xml", label, limits)
    if data is None:
        raise SspError(f"{label}: not an FMU (no modelDescription.xml in the archive)")
    return xmlsafe.parse_xml(data, f"{label}:modelDescription.xml").get("fmiVersion", "?")


def open_fmu(path: Path, label: str, limits: archive.ArchiveLimits = archive.DEFAULT_LIMITS, **options) -> FmuModel:
    """An :class:`~orchestrator.fmi.FmuModel` (FMI 2.0) or :class:`Fmi3Model` (FMI 3.0), by ``fmiVersion``.

    ``options`` (``validation``, ``interface``) go to the model's constructor.
    """
    if fmi_version(path, label, limits).startswith("3."):
        return Fmi3Model(path, label, limits, **options)
    return FmuModel(path, label, limits, **options)


# --------------------------------------------------------------------------------------------- the model


class Fmi3Model(FmuModel):
    """An FMI 3.0 co-simulation FMU file: the interface of :class:`~orchestrator.fmi.FmuModel`."""

    fmi_version = "3.0"
    binary_dir = fmpy.platform_tuple  # FMI 3.0 names platforms by tuple: binaries/x86_64-linux/
    instance_class: type  # Fmi3Instance, set below

    def __init__(
        self,
        path: Path,
        label: str,
        limits: archive.ArchiveLimits = archive.DEFAULT_LIMITS,
        *,
        validation: str = "strict",
        interface: str | None = None,
    ):
        if interface not in (None, "any", "CoSimulation"):
            raise SspError(f"{label}: FMI 3.0 FMUs run as Co-Simulation only (asked for {interface})")
        self.path = Path(path)
        self.label = label
        self.limits = limits
        self.unzipdir: Path | None = None
        self.warnings: list[str] = []
        self.interface = "CoSimulation"
        self.validation = validation
        md = _read_model_description3(self.path, label, limits)
        self.md = md
        self.guid = md.instantiationToken
        self.model_name = md.modelName
        self.model_identifier = md.coSimulation.modelIdentifier
        self.can_handle_variable_step = bool(md.coSimulation.canHandleVariableCommunicationStepSize)
        self.variables: dict[str, Variable] = {v.name: _variable3(v) for v in md.modelVariables}
        self.units: dict[str, Unit] = {
            u.name: Unit.from_attributes(u.name, _base_unit(u.baseUnit)) for u in md.unitDefinitions
        }
        self.dependencies: dict[str, tuple[str, ...] | None] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            self.dependencies[unknown.variable.name] = None if deps is None else tuple(d.name for d in deps)
        self._check_binary()


def _read_model_description3(path: Path, label: str, limits):
    from fmpy.model_description import ValidationError as FmpyValidationError

    data = archive.read_member(path, "modelDescription.xml", label, limits)
    root = xmlsafe.parse_xml(data, f"{label}:modelDescription.xml")
    if root.find("CoSimulation") is None:
        kind = "Scheduled Execution" if root.find("ScheduledExecution") is not None else "Model Exchange"
        raise SspError(f"{label}: FMI 3.0 {kind} only; only co-simulation FMUs are supported")
    try:
        md = fmpy.read_model_description(str(path), validate=True)
    except FmpyValidationError as exc:  # one line: the first problem (an FMI 2.0 file relabeled has dozens)
        more = len(exc.problems) - 1
        rest = f" (and {more} more; `fmpy validate` lists them)" if more > 0 else ""
        raise SspError(f"{label}: invalid FMI 3.0 modelDescription.xml: {exc.problems[0]}{rest}") from None
    except Exception as exc:  # fmpy raises bare Exception for many malformed files
        raise SspError(f"{label}: invalid modelDescription.xml: {exc}") from None
    _refuse_unsupported(md, label)
    return md


def _refuse_unsupported(md, label: str) -> None:
    """Raise naming the first FMI 3.0 feature this master does not run (never run such an FMU wrongly)."""
    cs = md.coSimulation
    if cs.hasEventMode:
        raise SspError(
            f"{label}: the FMI 3.0 FMU declares hasEventMode (event mode), which this master does not support; "
            "only FMUs stepped by fmi3DoStep alone run here"
        )
    if cs.mightReturnEarlyFromDoStep or cs.canReturnEarlyAfterIntermediateUpdate:
        raise SspError(f"{label}: the FMI 3.0 FMU may return early from fmi3DoStep, which this master does not support")
    for v in md.modelVariables:
        if v.type == "Clock" or getattr(v, "clocks", None):
            raise SspError(f"{label}: variable '{v.name}' is or uses an FMI 3.0 clock; clocks are not supported")
        if v.dimensions:
            raise SspError(f"{label}: variable '{v.name}' is an FMI 3.0 array; arrays are not supported")
        if v.type not in FMI3_TYPES:
            raise SspError(
                f"{label}: variable '{v.name}' has the FMI 3.0 type {v.type}; supported: {', '.join(FMI3_TYPES)}"
            )


def _base_unit(bu) -> dict:
    if bu is None:
        return {}
    return {k: getattr(bu, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")}


def _typed_start(type_: str, text):
    if text is None:
        return None
    if type_ == "Real":
        return float(text)
    if type_ == "Integer":
        return int(text)
    if type_ == "Boolean":
        return text in ("true", "1", True)
    return text


def _variable3(v) -> Variable:
    """An FMI 3.0 variable in the orchestrator's terms (types by their FMI 2.0 names, see FMI3_TYPES)."""
    dt = v.declaredType
    type_ = FMI3_TYPES[v.type]
    unit = v.unit or (dt.unit if dt is not None else None)
    lo = v.min if v.min is not None else (dt.min if dt is not None else None)
    hi = v.max if v.max is not None else (dt.max if dt is not None else None)
    return Variable(
        v.name,
        int(v.valueReference),
        type_,
        v.causality or "local",
        v.variability or ("continuous" if type_ == "Real" else "discrete"),
        v.initial,
        _typed_start(type_, v.start),
        None if lo is None else float(lo),
        None if hi is None else float(hi),
        unit,
        v.description or "",
        {},
    )


# ------------------------------------------------------------------------------------------ instances

_ENV_IDS = itertools.count(1)
_LIVE: dict[int, Fmi3Instance] = {}  # instanceEnvironment -> instance, for the logger


def _dispatch(env, status, category, message) -> None:
    inst = _LIVE.get(env or 0)
    if inst is not None:
        inst.on_log(status, message)
    else:
        LOG.info("[?] %s", (message or b"").decode("utf-8", "replace"))


_LOGGER = fmi3LogMessageCallback(_dispatch)
_NO_INTERMEDIATE_UPDATE = fmi3IntermediateUpdateCallback()


class Fmi3Instance(FmuInstance):
    """One FMI 3.0 co-simulation instance, named after its component: the interface of ``FmuInstance``.

    Parameters
    ----------
    model : Fmi3Model
        The FMU; must be extracted.
    name : str
        Flat component name; the FMI instance name and the prefix of forwarded log messages.
    """

    def __init__(self, model: Fmi3Model, name: str):
        self._begin(model, name)
        try:
            self.fmu = FMU3Slave(
                guid=model.guid,
                unzipDirectory=str(model.unzipdir),
                modelIdentifier=model.model_identifier,
                instanceName=name,
            )
        except Exception as exc:
            raise SspError(f"{name}: cannot load the FMU binary of {model.label}: {exc}") from None
        self.fmu.component = None
        self._env = next(_ENV_IDS)
        _LIVE[self._env] = self
        self._experiment = (False, 0.0, 0.0, False, 0.0)  # tolerance defined, tolerance, start, stop defined, stop
        self._terminated_at: float | None = None  # lastSuccessfulTime of a step that set terminateSimulation
        self.raw = _call_table(self)

    def check(self, call: str, status: int, time: float | None) -> None:
        """As ``FmuInstance.check``, naming the FMI 3.0 function."""
        super().check(FMI3_NAME.get(call, call), status, time)

    def termination_time(self) -> float | None:
        """lastSuccessfulTime of the last fmi3DoStep when it set terminateSimulation, else None."""
        return self._terminated_at

    def instantiate(self) -> None:
        self._reset_messages()
        f = self.fmu._functions["fmi3InstantiateCoSimulation"]
        resources = str(self.model.unzipdir / "resources") + "/"
        component = f(
            self.name.encode("utf-8"),
            self.model.guid.encode("utf-8"),
            resources.encode("utf-8"),
            False,  # visible
            True,  # loggingOn
            False,  # eventModeUsed
            False,  # earlyReturnAllowed
            None,
            0,
            ctypes.c_void_p(self._env),
            _LOGGER,
            _NO_INTERMEDIATE_UPDATE,
        )
        if not component:
            self.failed = True
            raise SimulationError(
                self.name, "fmi3InstantiateCoSimulation", None, self.last_message or "returned NULL",
                status="no instance",
            )  # fmt: skip
        self.fmu.component = component
        self.instantiated = True
        self.failed = False

    def free(self) -> None:
        super().free()
        _LIVE.pop(self._env, None)


_VR = ctypes.POINTER(ctypes.c_uint)


def _values_call(ctype):
    """``fmi2Get*``/``fmi2Set*``'s prototype: ``(component, vr[], nvr, value[])``."""
    return ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, _VR, ctypes.c_size_t, ctypes.POINTER(ctype))


_PROTO = {  # the FMI 2.0 prototypes of the adapted calls (C functions: the master calls them bare, see plan.py)
    "fmi2GetReal": _values_call(ctypes.c_double),
    "fmi2GetInteger": _values_call(ctypes.c_int),
    "fmi2GetString": _values_call(ctypes.c_char_p),
    "fmi2DoStep": ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int),
    "fmi2SetupExperiment": ctypes.CFUNCTYPE(
        ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double
    ),
    "fmi2EnterInitializationMode": ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p),
}
_BYTES_PROTO = {
    "fmi2SerializeFMUstate": ctypes.CFUNCTYPE(
        ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t
    ),
    "fmi2DeSerializeFMUstate": ctypes.CFUNCTYPE(
        ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p
    ),
}
for _kind in ("Real", "Integer", "String"):
    _PROTO[f"fmi2Set{_kind}"] = _PROTO[f"fmi2Get{_kind}"]
_PROTO["fmi2GetBoolean"] = _PROTO["fmi2SetBoolean"] = _PROTO["fmi2GetInteger"]


def _call_table(inst: Fmi3Instance) -> dict:
    """FMI 2.0 call name -> a C function with the FMI 2.0 arguments that calls the FMI 3.0 function.

    Functions whose arguments are the same in both versions are the FMU's own; the others are Python adapters
    exposed as C callbacks (kept alive by the table), so that the callers' bare C calls stay the same.
    """
    fn = inst.fmu._functions
    table = {name: fn[FMI3_NAME[name]] for name in _SAME_SIGNATURE}
    for name, proto in _BYTES_PROTO.items():  # fmi3Byte* where FMI 2.0 has fmi2Byte (char)*: the same C call
        table[name] = proto(ctypes.cast(fn[FMI3_NAME[name]], ctypes.c_void_p).value)
    adapters = {name: _with_n_values(fn[FMI3_NAME[name]]) for name in _WITH_N_VALUES}
    adapters["fmi2GetBoolean"] = _get_boolean(fn["fmi3GetBoolean"])
    adapters["fmi2SetBoolean"] = _set_boolean(fn["fmi3SetBoolean"])
    adapters["fmi2DoStep"] = _do_step(inst, fn["fmi3DoStep"])

    def setup_experiment(component, tolerance_defined, tolerance, start, stop_defined, stop):
        inst._experiment = (bool(tolerance_defined), tolerance, start, bool(stop_defined), stop)
        return 0

    enter = fn["fmi3EnterInitializationMode"]
    adapters["fmi2SetupExperiment"] = setup_experiment
    adapters["fmi2EnterInitializationMode"] = lambda component: enter(component, *inst._experiment)
    table.update({name: _PROTO[name](f) for name, f in adapters.items()})
    return table


def _with_n_values(f):
    """``f(c, vr, nvr, values, nValues)`` called as ``(c, vr, nvr, values)``: scalars only, so nValues = nvr."""

    def call(component, vr, nvr, values):
        return f(component, vr, nvr, values, nvr)

    return call


def _get_boolean(f):
    def call(component, vr, nvr, values):
        buf = (ctypes.c_bool * max(1, nvr))()
        status = f(component, vr, nvr, buf, nvr)
        for i in range(nvr):
            values[i] = int(buf[i])
        return status

    return call


def _set_boolean(f):
    def call(component, vr, nvr, values):
        buf = (ctypes.c_bool * max(1, nvr))(*[bool(values[i]) for i in range(nvr)])
        return f(component, vr, nvr, buf, nvr)

    return call


def _do_step(inst: Fmi3Instance, f):
    """``fmi3DoStep`` called as ``fmi2DoStep``: terminateSimulation becomes a discard the master reads as the
    FMU ending the run (:meth:`Fmi3Instance.termination_time`); asking for events or returning early fails."""
    event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
    last = ctypes.c_double()
    refs = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early), ctypes.byref(last))

    def call(component, t, h, no_set_prior):
        event.value = terminate.value = early.value = False
        status = f(component, t, h, bool(no_set_prior), *refs)
        inst._terminated_at = last.value if terminate.value else None
        if status <= 1 and terminate.value:
            return 2
        if status <= 1 and (event.value or early.value):
            what = (
                "asked for event mode (eventHandlingNeeded), which this master does not support"
                if event.value
                else f"returned early at t = {last.value:.9g} s (earlyReturn), which this master does not support"
            )
            inst.last_message = f"fmi3DoStep at t = {t:.9g} s: the FMU {what}"
            return 3  # fmi3Error: the run stops with that message
        return status

    return call


Fmi3Model.instance_class = Fmi3Instance
