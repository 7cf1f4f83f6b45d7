"""The FMI layer: read an FMU's modelDescription safely, and drive one FMI 2.0 co-simulation instance.

:class:`FmuModel` is one FMU file (interface and, once extracted, its folder); :class:`FmuInstance` is one
instance of it with logging on, a logger that forwards the FMU's messages (prefixed by the component name) to
the ``orchestrator.fmu`` Python logger, and every FMI status above warning turned into a
:class:`~orchestrator.errors.SimulationError` carrying the FMU's last message. The per-step calls go through the
raw ctypes functions (:attr:`FmuInstance.raw`); fmpy's ``FMU2Slave.getReal`` builds new arrays on every call.
"""

from __future__ import annotations

import ctypes
import itertools
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from . import archive, xmlsafe
from .errors import SimulationError, SspError
from .units import Unit

LOG = logging.getLogger("orchestrator.fmu")
STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVEL = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.ERROR, logging.INFO)
C_TYPES = {
    "Real": ctypes.c_double,
    "Integer": ctypes.c_int,
    "Boolean": ctypes.c_int,
    "Enumeration": ctypes.c_int,
}
# the FMI 2.0 function that reads (writes) a variable of each type: Enumeration goes through the Integer calls
FMI_GET = {
    "Real": "fmi2GetReal",
    "Integer": "fmi2GetInteger",
    "Boolean": "fmi2GetBoolean",
    "Enumeration": "fmi2GetInteger",
}
FMI_SET = {
    "Real": "fmi2SetReal",
    "Integer": "fmi2SetInteger",
    "Boolean": "fmi2SetBoolean",
    "Enumeration": "fmi2SetInteger",
}


_PYTHONFMU_GENERIC = "Fatal py exception encountered"
VALIDATION_MODES = ("strict", "warn")
INTERFACES = ("CoSimulation", "ModelExchange")
_FMI2_LAST_SUCCESSFUL_TIME, _FMI2_TERMINATED = 2, 3  # fmi2StatusKind values (fmi2FunctionTypes.h)


class EndedByFmu(Exception):
    """An FMU ended the simulation: fmi2DoStep returned fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated)
    said true (the FMI 2.0 Co-Simulation way for an FMU to stop). Not an error: the run ends cleanly.

    Attributes
    ----------
    component : str
        The instance that ended the run.
    time : float
        Its fmi2LastSuccessfulTime [s] (the start of the step when it gives none).
    message : str
        The FMU's last log message.
    """

    def __init__(self, component: str, time: float, message: str = ""):
        self.component, self.time, self.message = component, time, message
        why = f" ({message})" if message else ""
        super().__init__(f"{component} ended the simulation at t={time:.10g} s{why}")


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable of an FMU, with types resolved through its declaredType."""

    name: str
    vr: int
    type: str  # Real, Integer, Boolean, String, Enumeration
    causality: str
    variability: str
    initial: str | None
    start: object
    min: float | None
    max: float | None
    unit: str | None
    description: str = ""
    items: dict[str, int] = field(default_factory=dict)  # Enumeration item name -> value

    @property
    def settable(self) -> bool:
        """May a parameter binding set it before initialization (SSP 1.0 on FMI 2.0)?"""
        if self.variability == "constant" or self.causality in ("calculatedParameter", "independent"):
            return False
        return self.causality in ("parameter", "input") or self.initial in ("exact", "approx")


def _number(text):
    return None if text is None else float(text)


def _typed_start(type_: str, text):
    if text is None:
        return None
    if type_ == "Real":
        return float(text)
    if type_ in ("Integer", "Enumeration"):
        return int(text)
    if type_ == "Boolean":
        return text in ("true", "1", True)
    return text


def _variable(v) -> Variable:
    dt = v.declaredType
    unit = v.unit or (dt.unit if dt is not None else None)
    lo = v.min if v.min is not None else (dt.min if dt is not None else None)
    hi = v.max if v.max is not None else (dt.max if dt is not None else None)
    items = {it.name: int(it.value) for it in dt.items} if dt is not None and dt.items else {}
    return Variable(
        v.name,
        int(v.valueReference),
        v.type,
        v.causality or "local",
        v.variability or "continuous",
        v.initial,
        _typed_start(v.type, v.start),
        _number(lo),
        _number(hi),
        unit,
        v.description or "",
        items,
    )


class FmuModel:
    """An FMI 2.0 FMU file: its interface, and its extracted folder once :meth:`extract` ran.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    label : str
        Its name in messages.
    limits : ArchiveLimits
        Zip-bomb limits.
    validation : str
        ``"strict"`` (default): a modelDescription that fmpy's validation rejects is an error; ``"warn"``: its
        problems are kept in :attr:`warnings` (and logged) and the FMU is read as fmpy's ``validate=False`` does.
    interface : str, optional
        ``"CoSimulation"`` or ``"ModelExchange"``; default: Co-Simulation when the FMU has it, else Model
        Exchange (run with a solver between communication points, :mod:`orchestrator.modelexchange`).
    """

    def __init__(
        self,
        path: Path,
        label: str,
        limits: archive.ArchiveLimits = archive.DEFAULT_LIMITS,
        *,
        validation: str = "strict",
        interface: str | None = None,
    ):
        self.path = Path(path)
        self.label = label
        self.limits = limits
        self.unzipdir: Path | None = None
        self.warnings: list[str] = []
        md = _read_model_description(self.path, label, limits, validation, self.warnings)
        self.md = md
        self.guid = md.guid
        self.model_name = md.modelName
        self.interface = _choose_interface(md, label, interface)
        part = md.coSimulation if self.interface == "CoSimulation" else md.modelExchange
        self.model_identifier = part.modelIdentifier
        # a Model Exchange FMU is integrated by the master between any two communication points
        self.can_handle_variable_step = self.interface == "ModelExchange" or bool(
            md.coSimulation.canHandleVariableCommunicationStepSize
        )
        self.variables: dict[str, Variable] = {v.name: _variable(v) for v in md.modelVariables}
        self.units: dict[str, Unit] = {
            u.name: Unit.from_attributes(u.name, _base_unit_attrib(u.baseUnit)) for u in md.unitDefinitions
        }
        # output -> inputs it depends on directly (None: every input, the FMI 2.0 default)
        self.dependencies: dict[str, tuple[str, ...] | None] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            self.dependencies[unknown.variable.name] = None if deps is None else tuple(d.name for d in deps)
        _check_aliases(self.variables, self.dependencies, label)
        self._check_binary()

    binary_dir = fmpy.platform  # the platform folder under binaries/ (FMI 3.0: the platform tuple)

    def binary_path(self) -> Path:
        """The unpacked binary this platform loads (the FMU must be extracted)."""
        return self.unzipdir / "binaries" / self.binary_dir / (self.model_identifier + fmpy.sharedLibraryExtension)

    def _check_binary(self) -> None:
        _check_model_identifier(self.model_identifier, self.label)
        want = f"binaries/{self.binary_dir}/{self.model_identifier}{fmpy.sharedLibraryExtension}"
        with archive.open_archive(self.path, self.label, self.limits) as zf:
            names = zf.namelist()
        if want not in names:
            have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            raise SspError(
                f"{self.label}: no binary for this platform ({want}); the FMU has: "
                f"{', '.join(have) or 'no binaries'} (source-code FMUs must be compiled first)"
            )

    def extract(self, workspace: archive.Workspace) -> Path:
        """Unpack the FMU (once) into ``workspace``; return the folder."""
        if self.unzipdir is None or not self.unzipdir.exists():
            d = workspace.new_dir(self.path.stem)
            archive.extract_archive(self.path, d, self.label, self.limits, workspace.budget)
            self.unzipdir = d
        return self.unzipdir

    def output_names(self) -> list[str]:
        return [v.name for v in self.variables.values() if v.causality == "output"]


def _check_model_identifier(identifier: str, label: str) -> None:
    """Refuse a modelIdentifier that is not a plain file name, before any library is looked for or loaded.

    The binary loaded is ``binaries/<platform>/<modelIdentifier>.so``: a path in it (``/abs/evil``, ``../x``)
    would load a library outside the FMU, whose constructor runs on loading. FMI 2.0 asks for a C identifier.
    """
    if (
        not identifier
        or identifier in (".", "..")
        or any(c in identifier for c in "/\\:\x00")
        or identifier != identifier.strip()
    ):
        raise SspError(
            f"{label}: modelIdentifier {identifier!r} is not a plain file name (FMI 2.0 asks for a C identifier); "
            "refused before loading anything"
        )


def _check_aliases(variables: dict[str, Variable], dependencies: dict, label: str) -> None:
    """Refuse an output that shares its value reference (and FMI call type) with an input it does not depend on.

    FMI 2.0 makes such variables aliases: setting the input sets the output, so the output equals the input. That
    is only consistent when the FMU declares the output to depend directly on the input (``dependencies`` listing
    it, or absent: every input); an output declared independent of its alias input is a broken FMU.
    """
    inputs: dict[tuple[str, int], Variable] = {}
    for v in variables.values():
        if v.causality == "input":
            inputs[(FMI_GET.get(v.type, v.type), v.vr)] = v
    for v in variables.values():
        twin = inputs.get((FMI_GET.get(v.type, v.type), v.vr)) if v.causality == "output" else None
        if twin is None:
            continue
        deps = dependencies.get(v.name)
        if deps is not None and twin.name not in deps:
            raise SspError(
                f"{label}: output '{v.name}' shares value reference {v.vr} with input '{twin.name}' ({v.type}), "
                "so it would always equal that input, but the FMU declares no dependency of the one on the other; "
                "refused (a broken modelDescription)"
            )


def _inside(folder: Path, target: Path) -> bool:
    """Does ``target`` resolve (symbolic links followed) to a path inside ``folder``?"""
    folder, target = folder.resolve(), target.resolve()
    return folder in target.parents


def _base_unit_attrib(bu) -> dict:
    if bu is None:
        return {}
    return {k: getattr(bu, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")}


def _choose_interface(md, label: str, wanted: str | None) -> str:
    """The FMI interface to run: the one asked for (it must exist), else Co-Simulation, else Model Exchange."""
    have = [name for name, part in zip(INTERFACES, (md.coSimulation, md.modelExchange), strict=True) if part]
    if wanted in (None, "any"):
        return have[0]
    if wanted not in have:
        raise SspError(f"{label}: implementation '{wanted}' asked for, but the FMU has only {' and '.join(have)}")
    return wanted


def _read_model_description(path: Path, label: str, limits, validation: str = "strict", warnings=None):
    from fmpy.model_description import ValidationError as FmpyValidationError

    if validation not in VALIDATION_MODES:
        raise SspError(f"validation '{validation}' must be one of {', '.join(VALIDATION_MODES)}")
    data = archive.read_member(path, "modelDescription.xml", label, limits)
    if data is None:
        raise SspError(f"{label}: not an FMU (no modelDescription.xml in the archive)")
    root = xmlsafe.parse_xml(data, f"{label}:modelDescription.xml")
    version = root.get("fmiVersion", "?")
    if version != "2.0":
        raise SspError(f"{label}: FMI {version} FMU; only FMI 2.0 FMUs (Co-Simulation or Model Exchange) are supported")
    if root.find("CoSimulation") is None and root.find("ModelExchange") is None:
        raise SspError(f"{label}: the modelDescription declares neither CoSimulation nor ModelExchange")
    try:
        return fmpy.read_model_description(str(path), validate=True)
    except FmpyValidationError as exc:
        problems = list(exc.problems)
    except Exception as exc:  # fmpy raises bare Exception for many malformed files
        problems = [str(exc)]
    if validation == "strict":
        raise SspError(
            f"{label}: invalid modelDescription.xml: " + "; ".join(problems) + " (--validation warn runs it anyway)"
        )
    for p in problems:
        LOG.warning("%s: modelDescription.xml: %s", label, p)
        if warnings is not None:
            warnings.append(f"{label}: modelDescription.xml: {p}")
    try:
        return fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exception for many malformed files
        raise SspError(f"{label}: unreadable modelDescription.xml: {exc}") from None


# ------------------------------------------------------------------------------------------ instances


def _one_line(message: str) -> str:
    return " ".join(message.split())


_ENV_IDS = itertools.count(1)
_LIVE: dict[int, FmuInstance] = {}  # componentEnvironment -> instance, for the logger
_ABANDONED: list = []  # instances that returned fmi2Fatal: never freed (see FmuInstance.free)


def _dispatch(env, instance_name, status, category, message) -> None:
    inst = _LIVE.get(env or 0)
    if inst is not None:
        inst.on_log(status, message)
    elif 0 <= status < len(_LEVEL):
        name = instance_name.decode("utf-8", "replace") if instance_name else "?"
        LOG.log(_LEVEL[status], "[%s] %s", name, _one_line((message or b"").decode("utf-8", "replace")))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(fmpy.free)


class FmuInstance:
    """One FMI 2.0 co-simulation instance, named after its component.

    Parameters
    ----------
    model : FmuModel
        The FMU; must be extracted.
    name : str
        Flat component name; the FMI instance name and the prefix of forwarded log messages.
    """

    def __init__(self, model: FmuModel, name: str):
        self._begin(model, name)
        try:
            self.fmu = self._load(model, name)
        except Exception as exc:
            raise SspError(f"{name}: cannot load the FMU binary of {model.label}: {exc}") from None
        self.raw = self.fmu._functions  # name -> ctypes function, argtypes/restype set by fmpy
        self._env = next(_ENV_IDS)
        _LIVE[self._env] = self
        self._callbacks = self._make_callbacks()

    def _begin(self, model: FmuModel, name: str) -> None:
        """The state every edition's instance starts with; refuses a binary that resolves outside the FMU."""
        if model.unzipdir is None:
            raise RuntimeError("extract the FMU before instantiating it")
        self.model = model
        self.name = name
        self._reset_messages()
        self.failed = False
        self.fatal = False
        self.instantiated = False
        self.terminated = False
        binary = model.binary_path()
        if not (_inside(model.unzipdir, binary) and binary.is_file()):
            raise SspError(
                f"{name}: the FMU binary of {model.label} does not resolve to a file inside the FMU; refused"
            )

    def _reset_messages(self) -> None:
        self.last_message = ""
        self._last_status = 0
        self.logged_error = False  # the FMU logged an fmi2Error/fmi2Fatal message since instantiation

    def _load(self, model: FmuModel, name: str):
        """The fmpy object of the FMU's binary (a hook: :mod:`orchestrator.modelexchange` loads an FMU2Model)."""
        return FMU2Slave(
            guid=model.guid,
            unzipDirectory=str(model.unzipdir),
            modelIdentifier=model.model_identifier,
            instanceName=name,
        )

    # -- logging

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = _ALLOCATE
        cb.freeMemory = _FREE
        cb.componentEnvironment = ctypes.c_void_p(self._env)
        # fmpy's C proxy formats the printf-style arguments; it keeps ONE Python logger for the whole process
        # (the last registered) but passes each instance's componentEnvironment: _dispatch routes on that.
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
        return cb

    def on_log(self, status: int, message: bytes | None) -> None:
        """One message of the FMU (fmi2CallbackLogger): logged, and kept as :attr:`last_message`.

        A hook: a subclass that keeps the messages too (:class:`orchestrator.runstate.LoggingInstance`) extends it.
        """
        text = _one_line(message.decode("utf-8", "replace")) if message else ""
        # pythonfmu follows an FMU's own error message with a generic "Fatal py exception encountered" line:
        # keep the FMU's reason for the error the user sees.
        generic = text.startswith(_PYTHONFMU_GENERIC) and self._last_status >= 3
        if (status >= 1 or not self.last_message) and not generic:
            self.last_message = text
            self._last_status = status
        if status >= 3:
            self.logged_error = True
        if 0 <= status < len(_LEVEL):
            LOG.log(_LEVEL[status], "[%s] %s", self.name, text)

    # -- calls

    def check(self, call: str, status: int, time: float | None) -> None:
        """Raise :class:`SimulationError` when ``status`` is discard, error, fatal or pending."""
        if status > 1:
            self.failed = True
            self.fatal = self.fatal or status == 4
            label = STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"
            raise SimulationError(self.name, call, time, self.last_message, status=label)

    def step_discarded(self, time: float) -> None:
        """After fmi2DoStep(time, ...) returned fmi2Discard: raise :class:`EndedByFmu` when the FMU asks to end
        the simulation (fmi2Terminated) without having logged an error, else :class:`SimulationError` (a discard
        is an error otherwise, and so is a termination that the FMU's own fmi2Error message explains)."""
        ended = self.termination_time()
        # pythonfmu answers fmi2Terminated = true for every discarded step; an FMU that logged an fmi2Error
        # message for it has failed (a domain error, a refused input), whatever the flag says.
        if ended is not None and not self.logged_error:
            raise EndedByFmu(self.name, time if ended != ended else ended, self.last_message)
        self.check("fmi2DoStep", 2, time)

    def termination_time(self) -> float | None:
        """fmi2LastSuccessfulTime when fmi2GetBooleanStatus(fmi2Terminated) is true (NaN if the FMU gives no
        time), else None. Only meaningful right after a discarded fmi2DoStep."""
        flag = fmi2Boolean(0)
        status = self.raw["fmi2GetBooleanStatus"](self.fmu.component, _FMI2_TERMINATED, ctypes.byref(flag))
        if status != 0 or not flag.value:
            return None
        reached = ctypes.c_double(math.nan)
        status = self.raw["fmi2GetRealStatus"](self.fmu.component, _FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(reached))
        return reached.value if status == 0 else math.nan

    def instantiate(self) -> None:
        self._reset_messages()
        try:
            self.fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
        except Exception:
            self.failed = True
            raise SimulationError(
                self.name, "fmi2Instantiate", None, self.last_message or "returned NULL", status="no instance"
            ) from None
        self.instantiated = True
        self.failed = False

    def reset(self) -> None:
        self._reset_messages()
        self.check("fmi2Reset", self.raw["fmi2Reset"](self.fmu.component), None)
        self.terminated = False

    def setup_experiment(self, start: float, stop: float | None) -> None:
        status = self.raw["fmi2SetupExperiment"](
            self.fmu.component, 0, 0.0, start, stop is not None, stop if stop is not None else 0.0
        )
        self.check("fmi2SetupExperiment", status, start)

    def enter_initialization(self, time: float) -> None:
        self.check("fmi2EnterInitializationMode", self.raw["fmi2EnterInitializationMode"](self.fmu.component), time)

    def exit_initialization(self, time: float) -> None:
        self.check("fmi2ExitInitializationMode", self.raw["fmi2ExitInitializationMode"](self.fmu.component), time)

    def set_values(self, type_: str, vrs: list[int], values: list, time: float | None) -> None:
        """Set a few values of one type (setup and initialization only; the step loop uses :attr:`raw`)."""
        if not vrs:
            return
        n = len(vrs)
        vr_arr = (ctypes.c_uint * n)(*vrs)
        if type_ == "String":
            arr = (ctypes.c_char_p * n)(*[str(v).encode("utf-8") for v in values])
            call = "fmi2SetString"
        else:
            arr = (C_TYPES[type_] * n)(*values)
            call = FMI_SET[type_]
        self.check(call, self.raw[call](self.fmu.component, vr_arr, n, arr), time)

    def get_values(self, type_: str, vrs: list[int], time: float | None) -> list:
        n = len(vrs)
        if not n:
            return []
        vr_arr = (ctypes.c_uint * n)(*vrs)
        if type_ == "String":
            arr = (ctypes.c_char_p * n)()
            self.check("fmi2GetString", self.raw["fmi2GetString"](self.fmu.component, vr_arr, n, arr), time)
            return [(s or b"").decode("utf-8", "replace") for s in arr]
        arr = (C_TYPES[type_] * n)()
        self.check(FMI_GET[type_], self.raw[FMI_GET[type_]](self.fmu.component, vr_arr, n, arr), time)
        return [bool(x) for x in arr] if type_ == "Boolean" else list(arr)

    def terminate(self) -> None:
        """fmi2Terminate, when the instance is in a state that allows it (errors are only logged)."""
        if self.instantiated and not self.failed and not self.terminated:
            self.terminated = True
            status = self.raw["fmi2Terminate"](self.fmu.component)
            if status > 1:
                LOG.warning("[%s] fmi2Terminate returned %s", self.name, STATUS[min(status, 5)])
                self.failed = True

    def free(self) -> None:
        """fmi2FreeInstance and unload the library; safe to call twice.

        After fmi2Fatal the FMI 2.0 standard allows no further call to the FMU, and freeing such a pythonfmu
        instance corrupts the interpreter (measured: a segfault a few instantiations later). Such an instance is
        abandoned instead: kept alive, never freed, its library never unloaded; its model is re-extracted before
        the next instantiation.
        """
        if self.fatal and self.instantiated:
            _ABANDONED.append((self.fmu, self._callbacks))
            self.model.unzipdir = None  # the next instance loads a fresh copy of the binary
            self.instantiated = False
            self.fmu = None
            return
        if self.instantiated:
            self.raw["fmi2FreeInstance"](self.fmu.component)
            self.instantiated = False
        if self.fmu is not None:
            try:
                self.fmu.freeLibrary()
            except Exception as exc:  # unloading is best effort; the instance itself is already freed
                LOG.debug("[%s] freeing the library failed: %s", self.name, exc)
            self.fmu = None
        _LIVE.pop(self._env, None)
