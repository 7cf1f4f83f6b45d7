"""Self-contained FMUs: carry a pruned, stripped, precompiled CPython runtime inside a self-loading FMU.

A self-loading FMU (``binaries/linux64/<id>.so`` is the loader shim, pythonfmu's binary sits in
``binaries/linux64/pythonfmu/``) finds a Python on the host. :func:`make_self_contained` adds one to it, so that
it runs where no Python is installed::

    binaries/linux64/python/lib/libpython3.11.so.1.0         stripped copy of the build interpreter's
    binaries/linux64/python/lib/libffi.so.8, libz.so.1        system libraries the carried modules need
    binaries/linux64/python/lib/python3.11/**/*.pyc           the standard library modules the model imports
    binaries/linux64/python/lib/python3.11/lib-dynload/*.so   their compiled modules (stripped)
    binaries/linux64/python/lib/python3.11/site-packages/     numpy (and numpy.libs) where the model imports it

The shim loads that libpython (``RTLD_GLOBAL``) when the process has none and no override variable is set, and
sets ``PYTHONHOME`` to ``binaries/linux64/python``. What is carried is measured, not guessed: a fresh build
interpreter (``-S``: no site-packages ``.pth`` of the build environment) drives the FMU's pythonfmu binary
through instantiation, initialization, a few steps, the FMU-state calls, terminate and free, then imports every
module the model's code names anywhere (also inside functions, e.g. on error paths) and every ``pkg.attr`` it
uses; the standard library modules in ``sys.modules`` then are what is carried, plus ``encodings`` (the
interpreter picks a codec from the host's locale). A verification run repeats the drive under the carried
runtime alone (``PYTHONHOME`` and the carried libpython) and fails when any module is missing or comes from
outside the FMU. See ``docs/self-contained-fmus.md`` for sizes, start-up times and what the system must still
provide (glibc, libstdc++).

Python ``.pyc`` files are written by one fresh process with ``PYTHONHASHSEED=0`` in a fixed order (the same
sources give the same bytes), as unchecked-hash pycs (``py_compile``'s ``UNCHECKED_HASH``): the standard library
and numpy without their sources (sourceless ``x.pyc`` next to where ``x.py`` was), the model's own code in
``resources/`` as checked-hash pycs beside its sources (an edited source is recompiled).
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus.build import write_reproducible_zip
from fmus.elfpatch import Elf, newest, read_elf, set_runpath
from fmus.selfload import reachable_modules
from orchestrator import CosimError

VERSION = "3.11"  # the CPython the shim and pythonfmu's binary are built for
RUNTIME = "binaries/linux64/python"  # the carried runtime, relative to the FMU root (the shim's contract)
PYTHONFMU_BINARIES = "binaries/linux64/pythonfmu"  # pythonfmu's own binary in the self-loading layout
LIBPYTHON = f"libpython{VERSION}.so.1.0"
STDLIB = f"lib/python{VERSION}"  # relative to RUNTIME
DYNLOAD = f"{STDLIB}/lib-dynload"
SITE = f"{STDLIB}/site-packages"
SOURCES_KEPT = (f"{STDLIB}/os.py",)  # the standard library's landmark (the shim and CPython look for it)
PROBE_STEPS = 5
PROBE_STEP = 1e-3  # s

# Libraries every glibc Linux x86-64 system has (the manylinux policy's list): never carried.
SYSTEM_LIBRARIES = frozenset(
    {
        "libc.so.6",
        "libm.so.6",
        "libdl.so.2",
        "librt.so.1",
        "libpthread.so.0",
        "libutil.so.1",
        "libnsl.so.1",
        "libresolv.so.2",
        "ld-linux-x86-64.so.2",
        "libgcc_s.so.1",
        "libstdc++.so.6",
    }
)
# Carried whatever the probe saw: every codec a locale can name, as the interpreter takes its stdio and file-system
# codec from the host's locale (a missing codec stops Py_Initialize); the CJK codecs are compiled modules. Not
# the transforms and IDNA (no locale names them; IDNA imports unicodedata, 1 MB).
NOT_CHARSETS = frozenset(
    "__init__ idna punycode base64_codec bz2_codec hex_codec quopri_codec uu_codec zlib_codec rot_13".split()
)
ALWAYS_EXTENSIONS = ("_codecs_cn", "_codecs_hk", "_codecs_iso2022", "_codecs_jp", "_codecs_kr", "_codecs_tw")
ALWAYS_MODULES = ("_multibytecodec", "site")
# Optional parts of the standard library (imported inside try/except ImportError by shutil, zipfile, hashlib):
# left out unless the model's own code imports the wrapper, so that neither they nor their system library
# (libbz2, liblzma, OpenSSL's libcrypto: 4.9 MB) are carried. wrapper -> (modules dropped, the fallbacks the
# wrapper then imports instead, carried where the wrapper is).
OPTIONAL_STDLIB = {
    "bz2": (("bz2", "_bz2"), ()),
    "lzma": (("lzma", "_lzma"), ()),
    "hashlib": (("_hashlib",), ("_md5", "_sha1", "_sha256", "_sha512", "_blake2", "_sha3")),
}
# Folders never carried from any package (test suites, tools, other versions' caches).
PRUNED_DIRS = frozenset(
    ("tests", "test", "idlelib", "tkinter", "turtledemo", "ensurepip", "lib2to3", "pydoc_data", "__pycache__")
)
PRUNED_SUFFIXES = (".pyi", ".pxd", ".pyx", ".h", ".c", ".a", ".pc", ".ini", ".f", ".f90", ".typed", ".pyc")
# numpy's subpackages carried only where the model uses them (import or attribute), and its test modules.
NUMPY_OPTIONAL = frozenset(
    "random fft polynomial ma testing f2py distutils typing _pyinstaller doc core matlib ctypeslib char rec strings "
    "_configtool".split()
)
TEST_EXTENSION = re.compile(r"^_\w*tests?\.|^_simd\.")


class RuntimeBundleError(CosimError, RuntimeError):
    """A runtime cannot be carried into an FMU; the message names the FMU or file and what to do."""


@dataclass(frozen=True)
class RuntimeReport:
    """What :func:`make_self_contained` carried into one FMU.

    Attributes
    ----------
    tree : Path
        The unpacked FMU.
    needs_numpy : bool
        Whether numpy was carried.
    modules : tuple of str
        Standard library modules carried (pure and compiled), sorted.
    libraries : tuple of str
        System libraries carried in ``lib/`` (``libffi.so.8``, ...).
    sizes : dict of str to int
        Bytes per part: ``libpython``, ``stdlib`` (pyc), ``lib-dynload``, ``libraries``, ``site-packages``.
    system_libraries : tuple of str
        Libraries the FMU's binaries still take from the system (sonames).
    glibc : str
        The newest glibc symbol version they need (``GLIBC_2.35``); ``glibcxx`` likewise for libstdc++.
    """

    tree: Path
    needs_numpy: bool
    modules: tuple[str, ...]
    libraries: tuple[str, ...]
    sizes: dict[str, int] = field(default_factory=dict)
    system_libraries: tuple[str, ...] = ()
    glibc: str = ""
    glibcxx: str = ""

    @property
    def total(self) -> int:
        """Bytes of the carried runtime (uncompressed)."""
        return sum(self.sizes.values())


# ------------------------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class ModelNames:
    """What the model's own Python code names outside the FMU: modules it imports and ``module.attr`` uses."""

    imports: frozenset[str]
    attributes: frozenset[str]

    def tops(self) -> set[str]:
        return {n.split(".")[0] for n in self.imports}


def _module_of(path: Path, root: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(root).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if is_package else parts), is_package


def _attribute_uses(tree: ast.AST) -> set[str]:
    """``alias.attr`` uses of modules the AST imports, by their absolute names (``np.random`` -> numpy.random)."""
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    return {
        f"{aliases[n.value.id]}.{n.attr}"
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases
    }


def model_names(resources: Path) -> ModelNames:
    """Follow the imports of the slave module (``resources/slavemodule.txt``) through the bundled modules
    (:func:`fmus.selfload.reachable_modules`): the outside modules they import and their ``module.attr`` uses.

    Every import counts, at any depth of the code (one inside a function may run, e.g. on an error path).
    """
    sources = {}
    for path in sorted(resources.rglob("*.py")):
        name, is_package = _module_of(path, resources)
        sources[name] = (path.read_bytes(), is_package)
    entry = (resources / "slavemodule.txt").read_text().strip()
    bundled = {m.split(".")[0] for m in sources}
    imports: set[str] = set()
    attributes: set[str] = set()
    for _, tree, names in reachable_modules(sources, entry):
        imports.update(n for n in names if n.split(".")[0] not in bundled)
        attributes.update(a for a in _attribute_uses(tree) if a.split(".")[0] not in bundled)
    return ModelNames(frozenset(imports), frozenset(attributes))


# -------------------------------------------------------------------------------------------- the probe

# Drives one FMU binary through the FMI 2.0 C API with ctypes (standard library only), then imports the names
# given, and prints ``modules: {name: file}`` and ``missing: [...]`` as JSON lines.
PROBE = r"""
import ctypes, importlib, json, sys
binary, resources, guid, steps, h, names = sys.argv[1:7]
lib = ctypes.CDLL(binary, mode=ctypes.RTLD_LOCAL)
LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
FINISHED = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int)
class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocate", ctypes.c_void_p), ("free", ctypes.c_void_p),
                ("finished", FINISHED), ("env", ctypes.c_void_p)]
def log(env, instance, status, category, message):
    sys.stderr.write("%s: %s\n" % ((category or b"").decode(errors="replace"), message.decode(errors="replace")))
libc = ctypes.CDLL(None)
logger = LOGGER(log)
callbacks = Callbacks(logger, ctypes.cast(libc.calloc, ctypes.c_void_p), ctypes.cast(libc.free, ctypes.c_void_p),
                      FINISHED(), None)
lib.fmi2Instantiate.restype = ctypes.c_void_p
lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p,
                                ctypes.c_int, ctypes.c_int]
c = lib.fmi2Instantiate(b"probe", 1, guid.encode(), resources.encode(), ctypes.byref(callbacks), 0, 1)
if not c:
    sys.exit("fmi2Instantiate failed")
c = ctypes.c_void_p(c)
def call(function, *args):
    status = getattr(lib, function)(c, *args)
    if status > 1:
        sys.exit("%s returned status %d" % (function, status))
D = ctypes.c_double
call("fmi2SetupExperiment", 0, D(0.0), D(0.0), 0, D(0.0))
call("fmi2EnterInitializationMode")
call("fmi2ExitInitializationMode")
for k in range(int(steps)):
    call("fmi2DoStep", D(k * float(h)), D(float(h)), 1)
state, copy, size = ctypes.c_void_p(), ctypes.c_void_p(), ctypes.c_size_t()
call("fmi2GetFMUstate", ctypes.byref(state))
call("fmi2SetFMUstate", state)
call("fmi2SerializedFMUstateSize", state, ctypes.byref(size))
buffer = ctypes.create_string_buffer(size.value)
call("fmi2SerializeFMUstate", state, buffer, size)
call("fmi2DeSerializeFMUstate", buffer, size, ctypes.byref(copy))
call("fmi2FreeFMUstate", ctypes.byref(state))
call("fmi2FreeFMUstate", ctypes.byref(copy))
call("fmi2Terminate")
lib.fmi2FreeInstance(c)
missing = []
for name in json.loads(names):
    try:
        importlib.import_module(name)
    except ImportError as exc:
        missing.append([name, str(exc)])
print("modules: " + json.dumps({n: getattr(m, "__file__", None) for n, m in sorted(sys.modules.items())}))
print("missing: " + json.dumps(missing))
"""


@dataclass(frozen=True)
class Fmu:
    """The parts of an unpacked self-loading FMU that the runtime depends on."""

    tree: Path
    identifier: str
    guid: str
    binary: Path  # the shim, binaries/linux64/<id>.so

    @property
    def resources(self) -> Path:
        return self.tree / "resources"

    @property
    def runtime(self) -> Path:
        return self.tree / RUNTIME


def read_fmu(tree: Path) -> Fmu:
    """Check that ``tree`` is an unpacked FMU in the self-loading layout and read what the probe needs."""
    md = tree / "modelDescription.xml"
    if not md.is_file():
        raise RuntimeBundleError(f"{tree}: no modelDescription.xml; give the folder of an unpacked FMU")
    root = ET.parse(md).getroot()
    cs = root.find("CoSimulation")
    if cs is None or not cs.get("modelIdentifier"):
        raise RuntimeBundleError(f"{md}: no CoSimulation modelIdentifier; only co-simulation FMUs are supported")
    identifier = cs.get("modelIdentifier")
    binary = tree / "binaries" / "linux64" / f"{identifier}.so"
    if not (tree / PYTHONFMU_BINARIES / f"{identifier}.so").is_file() or not binary.is_file():
        raise RuntimeBundleError(
            f"{tree}: no {PYTHONFMU_BINARIES}/{identifier}.so, so the FMU is not in the self-loading layout; "
            "rebuild it with 'cosim build' or make it self-loading with 'cosim fmu fix' first"
        )
    if not (tree / "resources" / "slavemodule.txt").is_file():
        raise RuntimeBundleError(f"{tree}: no resources/slavemodule.txt; is this a pythonfmu FMU?")
    return Fmu(tree, identifier, root.get("guid", ""), binary)


def base_interpreter() -> Path:
    """The build's CPython executable outside any virtual environment (``sys._base_executable``)."""
    exe = Path(getattr(sys, "_base_executable", "") or sys.executable)
    if not exe.is_file():
        exe = Path(sys.base_prefix) / "bin" / f"python{VERSION}"
    return exe


def run_probe(fmu: Fmu, names: Iterable[str], env: Mapping[str, str], interpreter: Path, flags: list[str]) -> dict:
    """Run :data:`PROBE` on ``fmu`` in a fresh process; return ``{"modules": {...}, "missing": [...]}``."""
    cmd = [str(interpreter), *flags, "-c", PROBE, str(fmu.binary), fmu.resources.resolve().as_uri(), fmu.guid]
    cmd += [str(PROBE_STEPS), repr(PROBE_STEP), json.dumps(sorted(names))]
    done = subprocess.run(cmd, capture_output=True, text=True, env=dict(env), cwd=fmu.tree, timeout=300)
    out = dict(line.split(": ", 1) for line in done.stdout.splitlines() if line.startswith(("modules: ", "missing: ")))
    if done.returncode != 0 or set(out) != {"modules", "missing"}:
        last = (done.stderr.strip().splitlines() or [f"exit code {done.returncode}"])[-1]
        raise RuntimeBundleError(f"{fmu.tree.name}: driving the FMU to see what it imports failed: {last}")
    return {key: json.loads(value) for key, value in out.items()}


# --------------------------------------------------------------------------------------------- the plan


@dataclass
class Plan:
    """Which files of the build interpreter go where under the carried runtime (paths relative to it)."""

    pure: dict[str, Path] = field(default_factory=dict)  # "lib/python3.11/json/decoder.py" -> source
    extensions: dict[str, Path] = field(default_factory=dict)  # "lib/python3.11/lib-dynload/math...so" -> .so
    packages: dict[str, Path] = field(default_factory=dict)  # third-party top-level name -> its folder or file
    modules: set[str] = field(default_factory=set)  # standard library module names carried


def stdlib_dir() -> Path:
    """The build interpreter's standard library (``lib/python3.11``), also from a virtual environment."""
    return Path(sysconfig.get_paths()["stdlib"]).resolve()


def probe_names(names: ModelNames, numpy: bool) -> set[str]:
    """What the probe imports after the run: the model's names, what the interpreter may need, numpy."""
    stdlib = stdlib_dir()
    codecs = {f"encodings.{p.stem}" for p in (stdlib / "encodings").glob("*.py") if p.stem not in NOT_CHARSETS}
    wanted = set(names.imports) | set(names.attributes) | codecs | set(ALWAYS_MODULES) | set(ALWAYS_EXTENSIONS)
    return wanted | {"numpy"} if numpy else wanted


def dropped_optional(names: ModelNames) -> set[str]:
    """Optional accelerators (and their wrappers) that the model's code does not import itself."""
    return {m for wrapper, (mods, _) in OPTIONAL_STDLIB.items() if wrapper not in names.imports for m in mods}


def fallbacks(modules: Mapping[str, str | None], drop: set[str]) -> dict[str, Path]:
    """The compiled fallbacks (``_md5``...) of a wrapper the probe saw whose accelerator is dropped."""
    dynload, out = stdlib_dir() / "lib-dynload", {}
    for wrapper, (mods, replacements) in OPTIONAL_STDLIB.items():
        if wrapper in modules and set(mods) <= drop:
            for name in replacements:
                out.update({f"{DYNLOAD}/{p.name}": p for p in dynload.glob(f"{name}.*.so")})
    return out


def plan_runtime(modules: Mapping[str, str | None], tree: Path, drop: set[str], numpy: bool) -> Plan:
    """Sort the modules the probe saw into standard library files and third-party packages to carry."""
    stdlib, plan = stdlib_dir(), Plan()
    resources = (tree / "resources").resolve()
    for name, file in sorted(modules.items()):
        if file is None or name in drop or name == "__main__":
            continue
        path = Path(file).resolve()
        if path.is_relative_to(resources):
            continue
        if path.is_relative_to(stdlib) and "site-packages" not in path.relative_to(stdlib).parts:
            rel = f"{STDLIB}/{path.relative_to(stdlib).as_posix()}"
            (plan.extensions if path.suffix == ".so" else plan.pure)[rel] = path
            plan.modules.add(name)
        elif name.split(".")[0] != "numpy" or numpy:
            top = name.split(".")[0]
            if name == top:
                plan.packages[top] = path.parent if path.name == "__init__.py" else path
    plan.extensions.update(fallbacks(modules, drop))
    return plan


# --------------------------------------------------------------------------------------------- copying


def copy_elf(src: Path, dst: Path, lib_dir: Path, strip: bool = True) -> Elf:
    """Copy a shared object, stripped (``strip --strip-unneeded``, kept only when smaller) unless ``strip`` is
    false, its absolute run path (the build interpreter's folder) replaced by ``$ORIGIN``-relative ``lib_dir``.

    Wheels' libraries are not stripped: auditwheel's patchelf leaves a layout that strip turns into "ELF load
    command address/offset not page-aligned" (numpy's OpenBLAS did).
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    data = src.read_bytes()
    if strip:
        tool = shutil.which("strip")
        if tool is None:
            raise RuntimeBundleError("strip not found: install binutils to build self-contained FMUs")
        done = subprocess.run([tool, "--strip-unneeded", "-o", str(dst), str(src)], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeBundleError(f"{src}: strip failed: {done.stderr.strip()}")
        data = dst.read_bytes() if dst.stat().st_size < len(data) else data
    info = read_elf(data)
    if info.runpath and not info.runpath.startswith("$ORIGIN"):
        rel = os.path.relpath(lib_dir, dst.parent)
        try:
            data = set_runpath(data, "$ORIGIN" if rel == "." else f"$ORIGIN/{rel}")
        except ValueError as exc:
            raise RuntimeBundleError(f"{src}: cannot point its run path into the FMU: {exc}") from None
        info = read_elf(data)
    dst.write_bytes(data)
    return info


def package_files(top: str, source: Path, used: set[str]) -> dict[str, Path]:
    """A third-party package's files to carry, relative to site-packages: no tests, stubs, headers or caches;
    numpy's optional subpackages only where used; the package's ``<top>.libs`` (auditwheel) beside it."""
    if source.is_file():
        return {source.name: source}
    out = {}
    for path in sorted(source.rglob("*")):
        rel = path.relative_to(source)
        pruned = PRUNED_DIRS.intersection(rel.parts[:-1]) or path.name == "conftest.py"
        if not path.is_file() or pruned or path.name.endswith(PRUNED_SUFFIXES):
            continue
        head = rel.parts[0].removesuffix(".py")
        if top == "numpy" and head in NUMPY_OPTIONAL and f"numpy.{head}" not in used:
            continue
        if top == "numpy" and rel.parts[:2] in (("_core", "include"), ("_core", "lib")):
            continue
        if path.suffix == ".so" and TEST_EXTENSION.match(path.name):
            continue
        out[f"{top}/{rel.as_posix()}"] = path
    libs = source.parent / f"{top}.libs"
    out.update({f"{top}.libs/{p.name}": p for p in sorted(libs.glob("*")) if p.is_file()})
    return out


def resolve_library(name: str, needed_by: Path) -> Path:
    """Where the build machine's loader finds ``name`` for ``needed_by`` (``ldd``)."""
    done = subprocess.run(["ldd", str(needed_by)], capture_output=True, text=True)
    for line in done.stdout.splitlines():
        left, _, right = line.strip().partition(" => ")
        if left == name and right and not right.startswith("not found"):
            return Path(right.split(" (")[0]).resolve()
    raise RuntimeBundleError(f"{needed_by}: needs {name}, which the loader does not find on this machine")


def carry_libraries(elves: Mapping[Path, tuple[Path, Elf]], runtime: Path) -> tuple[list[str], set[str]]:
    """Copy every library a carried object needs that is neither a system library nor carried already into
    the first folder of its run path inside ``runtime``; return (carried paths, sonames left to the system).

    An object whose run path reaches no folder of the runtime takes the library from the system.
    """
    carried: list[str] = []
    system: set[str] = set()
    todo = list(elves.items())
    while todo:
        dst, (src, info) = todo.pop()
        search = [Path(p.replace("$ORIGIN", str(dst.parent))).resolve() for p in (info.runpath or "").split(":") if p]
        inside = [d for d in search if d.is_relative_to(runtime.resolve())]
        for name in info.needed:
            if name == LIBPYTHON or any((d / name).is_file() for d in inside):
                continue
            if name in SYSTEM_LIBRARIES or not inside:
                system.add(name)
                continue
            source, target = resolve_library(name, src), inside[0] / name
            todo.append((target, (source, copy_elf(source, target, runtime / "lib"))))
            carried.append(target.relative_to(runtime.resolve()).as_posix())
    return sorted(carried), system


# ------------------------------------------------------------------------------------------- compiling

COMPILE = r"""
import json, py_compile, sys
mode = py_compile.PycInvalidationMode
for source, cfile, dfile, checked in json.load(sys.stdin):
    py_compile.compile(source, cfile=cfile, dfile=dfile, doraise=True,
                       invalidation_mode=mode.CHECKED_HASH if checked else mode.UNCHECKED_HASH)
"""


def compile_sources(jobs: list[tuple[Path, Path, str, bool]], workers: int = 2) -> None:
    """Compile ``(source, pyc, recorded name, checked)`` in ``workers`` fresh processes (job i in process
    i mod workers, in order), hash seed 0: the same sources give the same bytes."""
    cmd = [str(base_interpreter()), "-S", "-s", "-c", COMPILE]
    procs = []
    for w in range(workers):
        payload = json.dumps([(str(s), str(c), d, k) for s, c, d, k in jobs[w::workers]])
        proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={"PYTHONHASHSEED": "0"},
        )  # fmt: skip
        procs.append((proc, payload))
    failures = []
    for proc, payload in procs:
        _, err = proc.communicate(payload)
        if proc.returncode != 0:
            failures.append((err.strip().splitlines() or ["?"])[-1])
    if failures:
        raise RuntimeBundleError(f"precompiling the carried Python modules failed: {failures[0]}")


def pyc_jobs(files: Mapping[str, Path], root: Path, sources: bool) -> list[tuple[Path, Path, str, bool]]:
    """Compile jobs for ``rel -> source.py`` carried under ``root``: sourceless ``x.pyc`` where ``x.py`` would
    be, or (``sources``) the source kept and an unchecked-hash pyc in ``__pycache__``."""
    jobs = []
    for rel, source in sorted(files.items()):
        target = root / rel
        if sources or rel in SOURCES_KEPT:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            cfile = target.parent / "__pycache__" / f"{target.stem}.cpython-{VERSION.replace('.', '')}.pyc"
        else:
            cfile = target.with_suffix(".pyc")
        jobs.append((source, cfile, rel, False))
    return jobs


def resource_jobs(resources: Path) -> list[tuple[Path, Path, str, bool]]:
    """Checked-hash pycs beside the model's own sources (an edited source is recompiled, not ignored)."""
    tag = f"cpython-{VERSION.replace('.', '')}"
    return [
        (p, p.parent / "__pycache__" / f"{p.stem}.{tag}.pyc", f"resources/{p.relative_to(resources).as_posix()}", True)
        for p in sorted(resources.rglob("*.py"))
        if "__pycache__" not in p.parts
    ]


# ------------------------------------------------------------------------------------------ the runtime


def libpython_source() -> Path:
    """The build interpreter's shared libpython (what the shim will load from the FMU)."""
    if sys.version_info[:2] != tuple(int(x) for x in VERSION.split(".")):
        raise RuntimeBundleError(
            f"{sys.executable} is Python {sys.version_info[0]}.{sys.version_info[1]}; self-contained FMUs carry "
            f"CPython {VERSION}: build them with a {VERSION} interpreter"
        )
    libdir, name = sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("LDLIBRARY") or ""
    path = Path(libdir, name)
    if not name.endswith(".so") or not path.is_file():
        raise RuntimeBundleError(
            f"{sys.executable} has no shared libpython (LDLIBRARY={name!r}); use a CPython {VERSION} built with "
            "--enable-shared (pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared)"
        )
    return path.resolve()


def write_runtime(fmu: Fmu, plan: Plan, used: set[str], sources: bool) -> tuple[list[str], set[str]]:
    """Write libpython, the standard library, its compiled modules, the packages and the libraries they need
    into ``fmu.runtime``; return what :func:`carry_libraries` returns."""
    runtime, lib = fmu.runtime, fmu.runtime / "lib"
    elves = {lib / LIBPYTHON: libpython_source()}
    elves.update({runtime / rel: src for rel, src in plan.extensions.items()})
    pure = dict(plan.pure)
    for top, source in sorted(plan.packages.items()):
        for rel, path in package_files(top, source, used).items():
            target = f"{SITE}/{rel}"
            if path.suffix == ".py":
                pure[target] = path
            elif path.suffix == ".so" or ".so." in path.name:
                elves[runtime / target] = path
            else:
                (runtime / target).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, runtime / target)
    site = runtime / SITE
    infos = {dst: (src, copy_elf(src, dst, lib, not dst.is_relative_to(site))) for dst, src in sorted(elves.items())}
    compile_sources(pyc_jobs(pure, runtime, sources) + resource_jobs(fmu.resources))
    return carry_libraries(infos, runtime)


def verify_runtime(fmu: Fmu, names: set[str], discovered: Mapping[str, object], drop: set[str]) -> None:
    """Drive the FMU again with only the carried runtime on the paths (its libpython, ``PYTHONHOME``)."""
    env = {"PYTHONHOME": str(fmu.runtime), "PYTHONNOUSERSITE": "1", "LD_LIBRARY_PATH": str(fmu.runtime / "lib")}
    seen = run_probe(fmu, names, env, base_interpreter(), ["-s"])
    before = {n for n, _ in discovered["missing"]}
    lost = sorted(n for n, _ in seen["missing"] if n not in before and n not in drop and n.split(".")[0] not in drop)
    tree = fmu.tree.resolve()
    outside = sorted(n for n, f in seen["modules"].items() if f and not Path(f).resolve().is_relative_to(tree))
    problems = [f"cannot import {lost}"] if lost else []
    problems += [f"imports from outside the FMU {outside}"] if outside else []
    if problems:
        raise RuntimeBundleError(f"{fmu.tree.name}: the carried runtime is incomplete: {'; '.join(problems)}")


def tree_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) if root.exists() else 0


def runtime_sizes(runtime: Path) -> dict[str, int]:
    """Bytes per part of a carried runtime."""
    lib = runtime / "lib"
    stdlib = tree_size(lib / f"python{VERSION}") - tree_size(runtime / DYNLOAD) - tree_size(runtime / SITE)
    others = sum(p.stat().st_size for p in lib.glob("*.so*") if p.is_file() and p.name != LIBPYTHON)
    return {
        "libpython": (lib / LIBPYTHON).stat().st_size,
        "stdlib": stdlib,
        "lib-dynload": tree_size(runtime / DYNLOAD),
        "libraries": others,
        "site-packages": tree_size(runtime / SITE),
    }


def binary_requirements(tree: Path, system: set[str]) -> tuple[tuple[str, ...], str, str]:
    """System sonames and the newest glibc / libstdc++ symbol versions the FMU's binaries need."""
    versions: set[str] = set()
    needed = set(system)
    for path in sorted((tree / "binaries" / "linux64").rglob("*")):
        if path.is_file() and path.read_bytes()[:4] == b"\x7fELF":
            info = read_elf(path.read_bytes())
            versions.update(info.versions)
            needed.update(n for n in info.needed if n in SYSTEM_LIBRARIES)
    return tuple(sorted(needed)), newest(versions, "GLIBC"), newest(versions, "GLIBCXX")


def make_self_contained(
    tree: Path, needs_numpy: bool | None = None, *, sources: bool = False, verify: bool = True
) -> RuntimeReport:
    """Carry a CPython runtime into the unpacked self-loading FMU ``tree`` (see the module docstring).

    Parameters
    ----------
    tree : Path
        An unpacked FMU in the self-loading layout; ``binaries/linux64/python/`` is replaced if present.
    needs_numpy : bool or None
        Carry numpy; None: when the model's Python code imports it.
    sources : bool
        Keep the ``.py`` sources of the carried modules beside unchecked-hash pycs (default: pycs only).
    verify : bool
        Drive the FMU once more with the carried runtime alone, and fail if it imports anything from elsewhere.
    """
    fmu = read_fmu(Path(tree))
    libpython_source()
    names = model_names(fmu.resources)
    numpy = "numpy" in names.tops() if needs_numpy is None else bool(needs_numpy)
    wanted = probe_names(names, numpy)
    specs = [s for s in map(find_spec, sorted(names.tops())) if s and s.origin]
    paths = [str(Path(s.origin).parents[1 if s.submodule_search_locations else 0]) for s in specs]
    env = {"PYTHONNOUSERSITE": "1", "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}
    discovered = run_probe(fmu, wanted, env, base_interpreter(), ["-S", "-s"])
    drop = dropped_optional(names)
    plan = plan_runtime(discovered["modules"], fmu.tree, drop, numpy)
    if numpy and "numpy" not in plan.packages:
        raise RuntimeBundleError(f"{fmu.tree.name}: numpy requested but the build interpreter cannot import it")
    if fmu.runtime.exists():
        shutil.rmtree(fmu.runtime)
    used = {n for n in discovered["modules"] if n.split(".")[0] in plan.packages}
    carried, system = write_runtime(fmu, plan, used, sources)
    if verify:
        verify_runtime(fmu, wanted, discovered, drop)
    needed, glibc, glibcxx = binary_requirements(fmu.tree, system)
    return RuntimeReport(
        fmu.tree, numpy, tuple(sorted(plan.modules)), tuple(carried), runtime_sizes(fmu.runtime), needed, glibc, glibcxx
    )


def find_spec(name: str):
    """``importlib.util.find_spec`` of a top-level module that is not in the standard library, else None."""
    import importlib.util

    if name in sys.stdlib_module_names or name in sys.builtin_module_names:
        return None
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None


def self_contained_fmu(source: Path, dest: Path, needs_numpy: bool | None = None) -> RuntimeReport:
    """Write ``dest`` (.fmu): the self-loading FMU ``source`` with a carried runtime, byte-reproducibly."""
    source, dest = Path(source), Path(dest)
    with tempfile.TemporaryDirectory(prefix="selfcontained_") as tmp:
        tree = Path(tmp) / "fmu"
        try:
            with zipfile.ZipFile(source) as zf:
                zf.extractall(tree)
        except (OSError, zipfile.BadZipFile) as exc:
            raise RuntimeBundleError(f"{source}: cannot unpack the FMU: {exc}") from None
        report = make_self_contained(tree, needs_numpy)
        entries = {p.relative_to(tree).as_posix(): p.read_bytes() for p in sorted(tree.rglob("*")) if p.is_file()}
        dest.parent.mkdir(parents=True, exist_ok=True)
        write_reproducible_zip(dest, entries)
    return RuntimeReport(
        dest, report.needs_numpy, report.modules, report.libraries, report.sizes, report.system_libraries,
        report.glibc, report.glibcxx,
    )  # fmt: skip
