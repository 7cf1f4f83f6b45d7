"""Compile the FMUs' hot core modules ahead of time with Cython 3 in pure-Python mode, beside their sources.

The cores stay plain Python (they are what runs in the repository, in the tests and wherever the compiled
modules cannot load); Cython reads the same ``.py`` files, types the ``float`` annotations as C doubles and
takes the ``math`` functions from libc where a module's declaration file (``fmus/<fmu>/<module>.pxd``, only
read here, never shipped) cimports ``libc.math`` under the name ``math``. The builder stages an FMU's core
package (``ifntsm_plant``, ...), :func:`compile_core` compiles the modules :data:`COMPILED` names under the
staged package's own name, and each extension lands beside its source as ``<module><EXT_SUFFIX>``
(``model.cpython-311-x86_64-linux-gnu.so``). Python's import system prefers an extension whose ABI tag is its
own and ignores every other tag, so another Python version or platform imports the ``.py``: the FMU never stops
working because of the compiled part.

Same results: the C compiler gets fixed flags that keep IEEE semantics (``-O2 -ffp-contract=off
-fno-fast-math``, no ``-march``: baseline x86-64 has no FMA), Cython's ``cdivision`` stays off (Python's
ZeroDivisionError) and ``x ** y`` of doubles is C's ``pow`` (directive ``cpow``), which CPython's float power
calls too (Cython's default takes a complex-safe path that rounds differently). The one
difference is in error paths: libc's ``sin``, ``sqrt``, ``exp``, ... return NaN or inf where ``math`` raises
ValueError or OverflowError (a non-finite or out-of-domain argument); the cores' own checks (the plant's
``check_domain``, the master's NaN check) then report the failure. Byte-reproducible: the C sources are
generated from relative paths, compiled with ``-g0`` and stripped, so the same sources, Cython, compiler and
Python give the same bytes; a content-addressed cache (``build/cython-cache/``) keeps them between builds.

``COSIM_NO_COMPILE=1`` in the environment builds pure-Python FMUs; without Cython, a C compiler or the Python
headers the build warns once (:func:`toolchain_problem`) and does the same. ``docs/performance.md`` has the
measurements.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
CACHE = HERE.parent / "build" / "cython-cache"
NO_COMPILE = "COSIM_NO_COMPILE"  # environment variable: "1" builds pure-Python FMUs

# FMU folder -> the modules of its staged core package that are compiled (the per-step hot path; the
# initialization-only modules, trim, aero, params, stay Python).
COMPILED: dict[str, tuple[str, ...]] = {
    "plant": ("actuators.py", "allocation.py", "atmosphere.py", "dynamics.py", "kinematics.py", "model.py"),
    "controller": ("kinematics.py", "law.py", "surfaces.py"),
    "eso": ("observer.py",),
    "command": ("generator.py", "prefilter.py", "signals.py"),
    "sensors": ("suite.py",),
}
# Modules of fmus/ itself bundled into a core package: their declaration file is fmus/<name>.pxd.
SHARED = ("kinematics.py",)

# Cython: Python semantics everywhere except the typing the annotations ask for.
DIRECTIVES = {
    "language_level": "3",
    "cpow": "True",  # double ** double is C's pow(), as CPython's float power (not Cython's complex-safe power)
    "binding": "False",  # plain builtin functions: cheaper calls than introspectable cyfunctions
    "emit_code_comments": "False",  # no source text in the C file (smaller, faster to compile)
}
# gcc: IEEE double semantics as CPython has them; nothing machine- or path-specific in the output.
CFLAGS = ("-O2", "-fPIC", "-g0", "-fwrapv", "-fno-strict-aliasing", "-ffp-contract=off", "-fno-fast-math", "-DNDEBUG")
LDFLAGS = ("-shared", "-s")


class CompileError(RuntimeError):
    """Cython or the C compiler failed on a core module; the message names it (``fmus.build`` reports it)."""


def ext_suffix() -> str:
    """This Python's extension suffix, with its ABI tag (``.cpython-311-x86_64-linux-gnu.so``)."""
    return sysconfig.get_config_var("EXT_SUFFIX") or ".so"


def c_compiler() -> str | None:
    """Path of the C compiler (``$CC``, else gcc or cc on ``PATH``), or None."""
    for name in (os.environ.get("CC", "").split() or [None])[:1] + ["gcc", "cc"]:
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def toolchain_problem() -> str | None:
    """Why the cores cannot be compiled here (one line), or None; ``COSIM_NO_COMPILE=1`` counts as a reason."""
    if os.environ.get(NO_COMPILE, "") not in ("", "0"):
        return f"{NO_COMPILE} is set"
    try:
        import Cython  # noqa: F401
    except ImportError:
        return "Cython is not installed (pip install -e '.[dev]')"
    if c_compiler() is None:
        return "no C compiler found (set CC or install gcc)"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file():
        return f"no Python.h in {sysconfig.get_paths()['include']} (install the Python headers)"
    return None


def toolchain_key() -> bytes:
    """What, besides the sources, decides the compiled bytes: Cython, the compiler, the flags, the Python ABI."""
    import Cython

    cc = c_compiler() or "?"
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[:1]
    parts = [Cython.__version__, *version, *CFLAGS, *LDFLAGS, ext_suffix(), sysconfig.get_paths()["include"]]
    parts += [f"{k}={v}" for k, v in sorted(DIRECTIVES.items())]
    return "\0".join(parts).encode()


def declarations(folder: str, modules: Sequence[str]) -> dict[str, Path]:
    """``<module>.pxd`` -> its file for the staged ``modules`` of FMU ``folder`` that have one."""
    out = {}
    for m in modules:
        pxd = (HERE if m in SHARED else HERE / folder) / (Path(m).stem + ".pxd")
        if pxd.is_file():
            out[pxd.name] = pxd
    return out


def module_key(tool: bytes, package: str, module: str, source: bytes, pxds: Mapping[str, Path]) -> str:
    """Cache key of one compiled module: a hash of everything its bytes depend on."""
    h = hashlib.sha256(tool)
    h.update(b"\0" + package.encode() + b"\0" + module.encode() + b"\0" + source)
    for name in sorted(pxds):
        h.update(b"\0" + name.encode() + b"\0" + pxds[name].read_bytes())
    return h.hexdigest()[:32]


def compile_core(folder: str, package_dir: Path, cache: Path | None = CACHE) -> list[Path]:
    """Compile the :data:`COMPILED` modules of FMU ``folder`` in the staged package ``package_dir``.

    The extensions are written beside their sources (``package_dir/<module><EXT_SUFFIX>``), taken from
    ``cache`` when it has them (None: no cache). Returns their paths; none when :func:`toolchain_problem`.

    Raises
    ------
    CompileError
        Cython or the C compiler failed: the message names the module and the first error.
    """
    modules = [m for m in COMPILED.get(folder, ()) if (package_dir / m).is_file()]
    if not modules or toolchain_problem():
        return []
    package = package_dir.name
    pxds = declarations(folder, [p.name for p in sorted(package_dir.glob("*.py"))])
    tool = toolchain_key()
    targets = {m: package_dir / (Path(m).stem + ext_suffix()) for m in modules}
    keys = {m: module_key(tool, package, m, (package_dir / m).read_bytes(), pxds) for m in modules}
    todo = [m for m in modules if cache is None or not (cache / f"{keys[m]}.so").is_file()]
    if todo:
        with tempfile.TemporaryDirectory(prefix=f"cython_{package}_") as tmp:
            built = _build(package_dir, todo, pxds, Path(tmp))
            for m in todo:
                if cache is not None:
                    _store(built[m], cache / f"{keys[m]}.so")
                shutil.copyfile(built[m], targets[m])
    for m in modules:
        if m not in todo:
            shutil.copyfile(cache / f"{keys[m]}.so", targets[m])
    return [targets[m] for m in modules]


def _store(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst`` atomically (builds of several FMUs share the cache)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f"{dst.name}.{os.getpid()}.tmp")
    shutil.copyfile(src, tmp)
    tmp.replace(dst)


def _build(package_dir: Path, modules: Sequence[str], pxds: Mapping[str, Path], work: Path) -> dict[str, Path]:
    """Cython then the C compiler on ``modules`` in a copy of the package under ``work``; module -> .so."""
    package = package_dir.name
    copy = work / package
    copy.mkdir()
    for p in sorted(package_dir.glob("*.py")):
        shutil.copyfile(p, copy / p.name)
    for name, path in pxds.items():
        shutil.copyfile(path, copy / name)
    sources = [f"{package}/{m}" for m in modules]
    cmd = [sys.executable, "-m", "cython", "-3", "--fast-fail"]
    for k, v in DIRECTIVES.items():
        cmd += ["-X", f"{k}={v}"]
    done = subprocess.run(cmd + sources, cwd=work, capture_output=True, text=True)
    if done.returncode != 0:
        lines = [ln for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
        raise CompileError(f"{package}: Cython failed: {' | '.join(lines[-4:])}; or build with {NO_COMPILE}=1")
    include = sysconfig.get_paths()["include"]
    procs = {}
    for m, src in zip(modules, sources, strict=True):
        c_file, so = Path(src).with_suffix(".c"), Path(src).with_suffix(ext_suffix())
        argv = [c_compiler(), *CFLAGS, f"-I{include}", f"-frandom-seed={package}.{m}", str(c_file), "-o", str(so)]
        procs[m] = (so, subprocess.Popen(argv + list(LDFLAGS), cwd=work, stdout=subprocess.PIPE,
                                         stderr=subprocess.STDOUT, text=True))  # fmt: skip
    failures = []
    for m, (_, proc) in procs.items():
        out, _ = proc.communicate()
        if proc.returncode != 0:
            failures.append(f"{package}/{m}: {(out.strip().splitlines() or ['?'])[0]}")
    if failures:
        raise CompileError(f"C compiler failed: {failures[0]}; or build with {NO_COMPILE}=1")
    return {m: work / so for m, (so, _) in procs.items()}


def is_compiled(module) -> bool:
    """Whether an imported module is a compiled extension (its ``__file__`` ends in the extension suffix)."""
    return str(getattr(module, "__file__", "") or "").endswith(tuple(s for s in _suffixes()))


def _suffixes() -> tuple[str, ...]:
    import importlib.machinery

    return tuple(importlib.machinery.EXTENSION_SUFFIXES)
