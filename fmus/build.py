"""Build the project's FMUs with pythonfmu and make their modelDescription a good FMI citizen.

Each FMU is built in its own process (pythonfmu imports the slave script, and Python's module cache is shared by
everything in a process). The core package of each FMU is staged under a name unique to that FMU
(``ifntsm_plant``, ...) so that several of our FMUs, or ours and someone else's, can live in one host process
without picking up each other's modules (``docs/fmi-notes.md``: one module cache for every FMU).

An FMU carries exactly the modules its :class:`FmuSpec` lists: its core modules from ``fmus/<folder>/`` and the
shared ones from ``fmus/`` (``fmi_support.py``, ``kinematics.py``), all inside its own package, plus its slave
script. Nothing else in the folder ships (``tests/fmu/test_bundle.py`` checks the list is exactly what the
slave imports).

After pythonfmu writes the FMU, :func:`postprocess_model_description` adds what pythonfmu leaves out and
``fmpy validate`` asks for: units with ``<UnitDefinitions>``, a description on every variable, ``discrete``
variability for Integer/Boolean signals, real output ``dependencies`` and ``<InitialUnknowns>``; and
:func:`rewrite_fmu` makes the FMU self-loading (:mod:`fmus.selfload`: it finds and starts its Python itself,
in any host).

A library: the ``cosim build`` and ``cosim export`` subcommands are in :mod:`fmus.cli`. Its own command line,
which :func:`build_fmus` also uses to build each FMU in a fresh process::

    python -m fmus.build --dest build/fmus            # all five FMUs, in parallel processes
    python -m fmus.build --dest build/fmus plant      # one of them
    python -m fmus.build --dest build/fmus --ssp models.ssp   # all five, then pack models.ssp
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import inspect
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus.compile import NO_COMPILE, CompileError, compile_core, toolchain_problem
from fmus.elfpatch import disable_pythonfmu_exit_hook
from fmus.selfload import SelfLoadError, make_self_loading_entries
from orchestrator import CosimError

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


@dataclass(frozen=True)
class FmuSpec:
    """Where an FMU's sources live, what it is called and which modules it carries.

    Attributes
    ----------
    folder : str
        Folder under ``fmus/`` with the core modules and ``slave.py``.
    package : str
        Unique name of the bundled core package (``resources/<package>/`` in the FMU).
    model_identifier : str
        Slave class name = FMU file name.
    modules : tuple of str
        The core modules of ``fmus/<folder>/`` the FMU runs (``slave.py`` is staged separately).
    shared : tuple of str
        Modules of ``fmus/`` itself bundled into the same package (FMI-free helpers used by several FMUs).
    """

    folder: str
    package: str
    model_identifier: str
    modules: tuple[str, ...]
    shared: tuple[str, ...] = ("fmi_support.py", "slave_common.py")


FMUS: dict[str, FmuSpec] = {
    "plant": FmuSpec(
        "plant",
        "ifntsm_plant",
        "BwbAircraft",
        (
            "__init__.py",
            "actuators.py",
            "aero.py",
            "allocation.py",
            "atmosphere.py",
            "dynamics.py",
            "model.py",
            "params.py",
            "trim.py",
        ),
        ("fmi_support.py", "kinematics.py", "slave_common.py"),
    ),
    "controller": FmuSpec(
        "controller",
        "ifntsm_controller",
        "IfntsmController",
        ("__init__.py", "law.py", "params.py", "surfaces.py"),
        ("fmi_support.py", "kinematics.py", "slave_common.py"),
    ),
    "eso": FmuSpec("eso", "ifntsm_eso", "NonlinearEso", ("__init__.py", "observer.py", "params.py")),
    "command": FmuSpec(
        "command",
        "ifntsm_command",
        "AttitudeCommand",
        ("__init__.py", "generator.py", "params.py", "prefilter.py", "signals.py"),
    ),
    "sensors": FmuSpec("sensors", "ifntsm_sensors", "SensorSuite", ("__init__.py", "params.py", "suite.py")),
}

# FMI unit name -> SI base-unit exponents (kg, m, s, A, K, mol, cd, rad), for <UnitDefinitions>.
UNITS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad2.s": {"rad": 2, "s": 1},
    "rad2/s": {"rad": 2, "s": -1},
    "1/rad": {"rad": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "s": {"s": 1},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg/m3": {"kg": 1, "m": -3},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "K": {"K": 1},
    "K/m": {"K": 1, "m": -1},
    "J/(kg.K)": {"m": 2, "s": -2, "K": -1},
}


class BuildError(CosimError, RuntimeError):
    """An FMU could not be built or its modelDescription is not valid (the ``cosim`` CLI: one line, exit 1)."""


# --------------------------------------------------------------------------------------------- staging


def bundled_sources(spec: FmuSpec) -> dict[str, Path]:
    """Archive name under ``resources/`` -> source file, for every Python file the FMU of ``spec`` carries.

    A shared module replaces the FMU folder's file of the same name (in the repository that file only
    re-exports ``fmus/<name>``, so the core imports it relatively in both places).
    """
    overlap = set(spec.modules) & set(spec.shared)
    if overlap:
        raise BuildError(f"{spec.folder}: {sorted(overlap)} listed both as core and as shared modules")
    files = {f"{spec.package}/{m}": HERE / spec.folder / m for m in spec.modules}
    files.update({f"{spec.package}/{m}": HERE / m for m in spec.shared})
    files[f"{spec.package}_slave.py"] = HERE / spec.folder / "slave.py"
    missing = [str(p.relative_to(REPO)) for p in files.values() if not p.is_file()]
    if missing:
        raise BuildError(f"{spec.folder}: FmuSpec lists missing files {missing}; fix FMUS in fmus/build.py")
    return files


def stage_sources(spec: FmuSpec, stage: Path) -> Path:
    """Copy what ``spec`` lists into ``stage/<package>/`` and the slave into ``stage/<package>_slave.py``."""
    (stage / spec.package).mkdir(parents=True)
    for name, source in bundled_sources(spec).items():
        shutil.copy2(source, stage / name)
    return stage / f"{spec.package}_slave.py"


def load_slave_class(script: Path, base: type | None = None) -> type:
    """Import a slave script in this process and return its slave class: the one subclass of ``base``.

    ``base`` is the edition's slave base class (default pythonfmu's ``Fmi2Slave``; pythonfmu3's ``Fmi3Slave``).
    """
    if base is None:
        from pythonfmu import Fmi2Slave as base

    sys.path.insert(0, str(script.parent))
    spec = importlib.util.spec_from_file_location(script.stem, script)
    module = importlib.util.module_from_spec(spec)
    sys.modules[script.stem] = module
    spec.loader.exec_module(module)
    classes = [
        c
        for _, c in inspect.getmembers(module, inspect.isclass)
        if issubclass(c, base) and c is not base and c.__module__ == module.__name__
    ]
    if len(classes) != 1:
        raise BuildError(f"{script}: expected exactly one {base.__name__} subclass, found {len(classes)}")
    return classes[0]


# ------------------------------------------------------------------------------------ post-processing


def unit_definitions(units: Sequence[str]) -> ET.Element:
    """``<UnitDefinitions>`` with the SI base units of ``units`` (names from :data:`UNITS`; both editions)."""
    node = ET.Element("UnitDefinitions")
    for name in sorted(set(units)):
        if name not in UNITS:
            raise BuildError(f"unit {name!r} is not in fmus.build.UNITS; add its base units there")
        unit = ET.SubElement(node, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    return node


def postprocess_model_description(xml: bytes, variables: Sequence, model_description: str | None = None) -> bytes:
    """Complete pythonfmu's modelDescription from the slave's :class:`~fmus.fmi_support.Var` list.

    Parameters
    ----------
    xml : bytes
        modelDescription.xml as pythonfmu wrote it.
    variables : sequence of Var
        The slave's declared interface (``VARIABLES``); every ScalarVariable must appear in it.
    """
    root = ET.fromstring(xml)
    by_name = {v.name: v for v in variables}
    if model_description:
        root.set("description", model_description)
    model_vars = root.find("ModelVariables")
    index_of: dict[str, int] = {}
    for i, sv in enumerate(model_vars.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index_of[name] = i
        var = by_name.get(name)
        if var is None:
            raise BuildError(f"variable {name!r} is registered but not declared in VARIABLES")
        complete_variable(sv, sv[0], var, real=sv[0].tag == "Real")
    used_units = [v.unit for v in variables if v.unit and v.kind is float]
    if used_units:
        insert_unit_definitions(root, used_units)
    _write_model_structure(root, variables, index_of)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def complete_variable(node: ET.Element, type_node: ET.Element, var, real: bool) -> None:
    """Write ``var``'s description, variability, unit (``real`` variables) and limits into its XML nodes.

    ``node`` is the variable's element, ``type_node`` the one carrying unit and range: ``<ScalarVariable>`` and
    its type child in FMI 2.0, the same typed element (``<Float64>``, ...) twice in FMI 3.0.
    """
    node.set("description", var.description)
    node.set("variability", var.resolved_variability())
    if var.causality == "parameter":
        node.attrib.pop("initial", None)
    if real and var.unit:
        type_node.set("unit", var.unit)
    for key, text in var.limit_attributes().items():  # the range the model accepts (Real/Float64, Integer/Int32)
        type_node.set(key, text)


def insert_unit_definitions(root: ET.Element, units: Sequence[str]) -> None:
    """Put :func:`unit_definitions` of ``units`` right after ``<CoSimulation>`` (the schema's place for it)."""
    root.insert(list(root).index(root.find("CoSimulation")) + 1, unit_definitions(units))


def _write_model_structure(root: ET.Element, variables: Sequence, index_of: dict[str, int]) -> None:
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in variables if v.causality == "output"]
    if not outputs:
        return
    node = ET.SubElement(structure, "Outputs")
    for v in outputs:
        attrib = {"index": str(index_of[v.name])}
        if v.depends_on is not None:
            attrib["dependencies"] = " ".join(str(index_of[n]) for n in v.depends_on)
            attrib["dependenciesKind"] = " ".join("dependent" for _ in v.depends_on)
            if not v.depends_on:
                del attrib["dependenciesKind"]
        ET.SubElement(node, "Unknown", attrib)
    init = ET.SubElement(structure, "InitialUnknowns")
    for v in outputs:
        ET.SubElement(init, "Unknown", {"index": str(index_of[v.name])})


CHECKPOINT_TOOL = "ifntsm-cosim.checkpoint"  # orchestrator.checkpoint.TOOL: the orchestrator reads this annotation


def add_acts_from(xml: bytes, acts_from: dict[str, Sequence[str]] | None) -> bytes:
    """Declare in the modelDescription which tunable parameters act only from the time a parameter holds.

    ``acts_from`` is a slave's ``ACTS_FROM``: ``{time parameter: (parameter, ...)}``. Written as a vendor
    annotation that :mod:`orchestrator.checkpoint` reads (FMI 2.0: ``<VendorAnnotations><Tool>`` before
    ``<ModelVariables>``; FMI 3.0: ``<Annotations><Annotation>`` at the end), ``<Checkpoint><ActsFrom
    parameter="t" variables="a b"/></Checkpoint>``. No declaration: ``xml`` unchanged.
    """
    if not acts_from:
        return xml
    root = ET.fromstring(xml)
    body = ET.Element("Checkpoint")
    for param, names in acts_from.items():
        ET.SubElement(body, "ActsFrom", parameter=param, variables=" ".join(names))
    if root.get("fmiVersion", "").startswith("3"):
        holder = root.find("Annotations")
        if holder is None:
            holder = ET.SubElement(root, "Annotations")
        ET.SubElement(holder, "Annotation", type=CHECKPOINT_TOOL).append(body)
    else:
        holder = root.find("VendorAnnotations")
        if holder is None:
            holder = ET.Element("VendorAnnotations")
            root.insert(list(root).index(root.find("ModelVariables")), holder)
        ET.SubElement(holder, "Tool", name=CHECKPOINT_TOOL).append(body)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ------------------------------------------------------------------------------------------ editions


@dataclass(frozen=True)
class Edition:
    """What the FMI 2.0 and the FMI 3.0 build of an FMU do differently; :data:`FMI2` and ``fmus.build3.FMI3``.

    Everything else (staging, building in a child process, rewriting, validating, packing) is one code path.

    Attributes
    ----------
    fmi_version : int
        2 or 3.
    pythonfmu : str
        The builder's module (``pythonfmu``, ``pythonfmu3``), with ``FmuBuilder`` and the slave base class.
    slave_base : str
        Name of the slave base class in that module (``Fmi2Slave``, ``Fmi3Slave``).
    capabilities : tuple of (str, bool)
        Capability flags passed to ``FmuBuilder.build_FMU`` (FMI 2.0 and 3.0 spell them differently).
    postprocess : callable
        ``(xml, variables, description) -> xml``: completes the builder's modelDescription.
    package : callable
        ``FmuSpec -> str``: the name of the bundled core package.
    stage : callable
        ``(FmuSpec, stage_dir) -> Path``: writes the FMU's sources into ``stage_dir``, returns the slave script.
    binary_dir : str
        Archive folder of the Linux binary (FMI 2.0 ``binaries/linux64/``, 3.0 ``binaries/x86_64-linux/``).
    token : str
        modelDescription attribute that gets the content hash (``guid``, ``instantiationToken``).
    dropped : tuple of str
        Archive name prefixes removed from the built FMU.
    module : str
        The ``python -m`` module that builds one FMU in a child process (``--in-process``).
    label : str
        Prefix of messages naming the edition (``""``, ``"FMI 3.0 "``).
    default_dest : str
        Default output folder, relative to the repository.
    ssp_help : str
        ``--ssp`` help text.
    """

    fmi_version: int
    pythonfmu: str
    slave_base: str
    capabilities: tuple[tuple[str, bool], ...]
    postprocess: Callable[[bytes, Sequence, str | None], bytes]
    package: Callable[[FmuSpec], str]
    stage: Callable[[FmuSpec, Path], Path]
    binary_dir: str
    token: str
    dropped: tuple[str, ...]
    module: str
    label: str
    default_dest: str
    ssp_help: str


FMI2 = Edition(
    fmi_version=2,
    pythonfmu="pythonfmu",
    slave_base="Fmi2Slave",
    capabilities=(
        ("needsExecutionTool", False),
        ("canGetAndSetFMUstate", True),
        ("canSerializeFMUstate", True),
        ("canHandleVariableCommunicationStepSize", True),
    ),
    postprocess=postprocess_model_description,
    package=lambda spec: spec.package,
    stage=stage_sources,
    binary_dir="binaries/linux64/",
    token="guid",
    dropped=(),
    module="fmus.build",
    label="",
    default_dest="build/fmus",
    ssp_help="also pack the SSP (e.g. models.ssp) from ssp/ and the FMUs",
)


ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed entry dates: the same sources give the same bytes


def write_reproducible_zip(path: Path, entries: dict[str, bytes]) -> None:
    """Write ``entries`` (archive name -> bytes) sorted by name, with fixed dates and permissions."""
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, entries[name])
    tmp.replace(path)


def rewrite_fmu(fmu: Path, transform, self_loading: bool = True, edition: Edition | None = None) -> None:
    """Replace modelDescription.xml inside ``fmu`` by ``transform(old_bytes)``, keeping every other entry.

    ``edition`` (default :data:`FMI2`) says where the Linux binary is, what to drop and which attribute holds
    the content hash. The Linux binary gets pythonfmu's exit hook disabled (:mod:`fmus.elfpatch`; pythonfmu3's
    has the same one) and, with ``self_loading``, the self-loading shim in front of it
    (:func:`fmus.selfload.make_self_loading_entries`, the shim's edition of the FMI version: any host loads the
    FMU without setting up Python). The guid (FMI 3.0: instantiationToken) becomes a hash of the FMU's content
    and the generation date is dropped, so that rebuilding the same sources gives a byte-identical FMU
    (models.ssp is rebuilt, not committed).
    """
    edition = edition or FMI2
    with zipfile.ZipFile(fmu) as zin:
        entries = {i.filename: zin.read(i.filename) for i in zin.infolist() if not i.is_dir()}
    entries = {n: b for n, b in entries.items() if not n.startswith(edition.dropped)}
    for name in entries:
        if name.startswith(edition.binary_dir) and name.endswith(".so"):
            entries[name] = disable_pythonfmu_exit_hook(entries[name])
    root = ET.fromstring(transform(entries.pop("modelDescription.xml")))
    if self_loading:
        cosim = root.find("CoSimulation")
        if cosim is None or not cosim.get("modelIdentifier"):
            raise BuildError(f"{fmu.name}: modelDescription has no CoSimulation modelIdentifier")
        try:
            make_self_loading_entries(entries, cosim.get("modelIdentifier"), fmi_version=edition.fmi_version)
        except SelfLoadError as exc:
            raise BuildError(f"{fmu.name}: {exc}") from None
    root.attrib.pop("generationDateAndTime", None)
    root.set(edition.token, "")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name])
    digest.update(ET.tostring(root))
    root.set(edition.token, "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}")
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    write_reproducible_zip(fmu, entries)


def validate_built_fmu(fmu: Path) -> None:
    """Raise :class:`BuildError` listing every problem fmpy's validator and the FMI 2.0 XSD find."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    if problems:
        raise BuildError(f"{fmu.name}: modelDescription has problems:\n  " + "\n  ".join(problems))


# ------------------------------------------------------------------------------------------ building


def build_script(script: Path, dest: Path, project_files: Sequence[Path] = (), edition: Edition | None = None) -> Path:
    """Build one slave script into ``dest/<ModelIdentifier>.fmu`` in *this* process, post-process, validate.

    ``edition`` (default :data:`FMI2`) names the builder (pythonfmu or pythonfmu3) and its post-processing.
    """
    edition = edition or FMI2
    builder = importlib.import_module(edition.pythonfmu)
    cls = load_slave_class(script, getattr(builder, edition.slave_base))
    variables = getattr(cls, "VARIABLES", None)
    if variables is None:
        raise BuildError(f"{script}: slave class {cls.__name__} has no VARIABLES list")
    dest.mkdir(parents=True, exist_ok=True)
    fmu = Path(
        builder.FmuBuilder.build_FMU(
            script, dest=dest, project_files=[str(p) for p in project_files], **dict(edition.capabilities)
        )
    )
    doc = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ") or None
    acts = getattr(cls, "ACTS_FROM", None)
    rewrite_fmu(fmu, lambda xml: add_acts_from(edition.postprocess(xml, variables, doc), acts), edition=edition)
    validate_built_fmu(fmu)
    return fmu


def build_one_here(name: str, dest: Path, edition: Edition | None = None) -> Path:
    """Stage and build the project FMU ``name`` in this process (use :func:`build_fmus` from other code)."""
    edition = edition or FMI2
    spec = FMUS[name]
    with tempfile.TemporaryDirectory(prefix=f"stage{edition.fmi_version}_{name}_") as tmp:
        stage = Path(tmp)
        script = edition.stage(spec, stage)
        try:  # the hot core modules compiled beside their sources (fmus.compile; none without a toolchain)
            compile_core(spec.folder, stage / edition.package(spec))
        except CompileError as exc:
            raise BuildError(f"{edition.label}{name}: {exc}") from None
        fmu = build_script(script, stage / "out", [stage / edition.package(spec)], edition)
        target = dest / f"{spec.model_identifier}.fmu"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.move(str(fmu), target)
    return target


def build_fmus(
    dest: Path, names: Sequence[str] | None = None, jobs: int = 4, edition: Edition | None = None
) -> dict[str, Path]:
    """Build project FMUs, each in its own Python process, into ``dest``; return name -> path.

    ``edition`` defaults to :data:`FMI2`. Raises :class:`BuildError` with every failing FMU's message.
    """
    edition = edition or FMI2
    names = list(names or FMUS)
    unknown = [n for n in names if n not in FMUS]
    if unknown:
        raise BuildError(f"unknown FMU(s) {unknown}; choose from {sorted(FMUS)}")
    dest = Path(dest).resolve()
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    problem = toolchain_problem()
    if problem:  # said once here, not by every child: their output is only shown when they fail
        env[NO_COMPILE] = "1"
        if NO_COMPILE not in problem:
            print(f"warning: {edition.label}FMUs carry pure-Python cores (not compiled): {problem}", file=sys.stderr)
    procs = {}
    errors = []
    pending = list(names)
    while pending or procs:
        while pending and len(procs) < max(1, jobs):
            n = pending.pop(0)
            cmd = [sys.executable, "-m", edition.module, "--in-process", "--dest", str(dest), n]
            procs[n] = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        n, p = next(iter(procs.items()))
        out, _ = p.communicate()
        del procs[n]
        if p.returncode != 0:
            lines = out.decode(errors="replace").strip().splitlines()
            errors.append(f"{n}: " + (lines[-1] if lines else f"exit code {p.returncode}"))
    if errors:
        raise BuildError(f"{edition.label}FMU build failed:\n  " + "\n  ".join(errors))
    return {n: dest / f"{FMUS[n].model_identifier}.fmu" for n in names}


SSP_SOURCE = REPO / "ssp"


def pack_ssp(fmus: dict[str, Path], out: Path, source: Path = SSP_SOURCE) -> Path:
    """Pack ``source/SystemStructure.ssd``, ``source/resources/*.ssv`` and the built FMUs into ``out`` (.ssp).

    The archive is byte-reproducible (sorted entries, fixed dates), so rebuilding gives the same file.
    """
    ssd = source / "SystemStructure.ssd"
    if not ssd.is_file():
        raise BuildError(f"{ssd}: missing; it is the committed source of models.ssp")
    entries = {"SystemStructure.ssd": ssd.read_bytes()}
    for ssv in sorted((source / "resources").glob("*.ssv")):
        entries[f"resources/{ssv.name}"] = ssv.read_bytes()
    for path in fmus.values():
        entries[f"resources/{Path(path).name}"] = Path(path).read_bytes()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_reproducible_zip(out, entries)
    return out


def main(argv: Sequence[str] | None = None, edition: Edition | None = None, description: str | None = None) -> int:
    """``python -m fmus.build`` (and, with ``fmus.build3``'s edition and docstring, ``python -m fmus.build3``)."""
    edition = edition or FMI2
    parser = argparse.ArgumentParser(
        prog=f"python -m {edition.module}", description=(description or __doc__).split("\n\n")[0]
    )
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {', '.join(FMUS)})")
    parser.add_argument("--dest", type=Path, default=REPO / edition.default_dest, help="output folder")
    parser.add_argument("--ssp", type=Path, help=edition.ssp_help)
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    try:
        if args.in_process:
            for n in args.names:
                build_one_here(n, args.dest.resolve(), edition)
        else:
            built = build_fmus(args.dest, args.names or None, edition=edition)
            for path in built.values():
                print(f"built {path}")
            if args.ssp:
                if set(built) != set(FMUS):
                    raise BuildError("--ssp needs all FMUs: do not name a subset")
                print(f"packed {pack_ssp(built, args.ssp)}")
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
