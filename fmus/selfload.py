"""Self-loading FMUs: put the shim of ``fmus/shim/`` in front of pythonfmu's binary, so that any host loads the FMU.

pythonfmu's linux64 binary leaves every ``Py_*`` symbol to the host process and lets CPython find its standard
library through the ``python3`` on ``PATH`` (``docs/fmi-notes.md``). :func:`make_self_loading` turns an FMU
in pythonfmu's layout into this one, in place::

    binaries/linux64/<id>.so                  the shim (fmus/shim/selfload.c): the only .so a host sees there
    binaries/linux64/pythonfmu/<id>.so        pythonfmu's binary, exit hook disabled (fmus/elfpatch.py)
    binaries/linux64/pythonfmu/selfload.cfg   the Python version, the build interpreter's libpython and home,
                                              the folders holding the packages the model imports (needs=, site=)
    binaries/linux64/pythonfmu/bootstrap.py   appends those folders to sys.path when the host lacks the packages
    binaries/linux64/python/                  optional: the FMU's own runtime (fmus.runtime writes it)

The shim is compiled here with the system C compiler (``$CC``, else ``cc``/``gcc``) with fixed flags, so the
same compiler gives the same bytes (the FMU stays byte-reproducible), once per process. Where the shim looks
for libpython: ``fmus/shim/selfload.c`` and ``docs/other-tools.md``. ``win64`` binaries are left as they are.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from fmus.elfpatch import disable_pythonfmu_exit_hook
from orchestrator import CosimError

HERE = Path(__file__).resolve().parent
SHIM_DIR = HERE / "shim"
SHIM_SOURCE = SHIM_DIR / "selfload.c"
EDITIONS = {2: SHIM_DIR / "fmi2.h", 3: SHIM_DIR / "fmi3.h"}  # FMI version -> the header listing its functions
BOOTSTRAP_SOURCE = SHIM_DIR / "bootstrap.py"

PLATFORM_DIR = "binaries/linux64"
PLATFORM_DIRS = {2: PLATFORM_DIR, 3: "binaries/x86_64-linux"}  # FMI version -> its Linux binaries folder
ORIGINAL_DIR = f"{PLATFORM_DIR}/pythonfmu"  # pythonfmu's binary, selfload.cfg, bootstrap.py
RUNTIME_DIR = f"{PLATFORM_DIR}/python"  # an FMU's own Python runtime (lib/libpythonX.Y.so.1.0, lib/pythonX.Y/)
CONFIG_NAME = "selfload.cfg"
BOOTSTRAP_NAME = "bootstrap.py"
ENV_LIBPYTHON = "COSIM_LIBPYTHON"  # the override: a libpython .so the shim loads instead of searching
ENV_PYTHONHOME = "COSIM_PYTHONHOME"  # the home (prefix) to start it with

# Fixed flags: no debug information (no paths), stripped, no timestamps; -ffile-prefix-map for any __FILE__.
CFLAGS = ("-std=c11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-s")
WARNINGS = ("-Wall", "-Wextra", "-Wno-format-truncation")  # messages are cut to their buffers on purpose
LIBS = ("-ldl", "-lpthread")


class SelfLoadError(CosimError, RuntimeError):
    """The shim cannot be compiled or the FMU tree is not in pythonfmu's layout (the CLI: one line, exit 1)."""


@dataclass(frozen=True)
class BuildPython:
    """What the shim is told about the interpreter doing the build (written to selfload.cfg)."""

    version: str  # major.minor
    libpython: str  # absolute path, "" when this interpreter has no shared libpython
    home: str  # sys.base_prefix
    site: dict[str, str]  # needed module -> the folder it is imported from here


# --------------------------------------------------------------------------------------------- the shim


def shim_name(model_identifier: str, fmi_version: int = 2) -> str:
    return f"{PLATFORM_DIRS[fmi_version]}/{model_identifier}.so"


def original_name(model_identifier: str, fmi_version: int = 2) -> str:
    return f"{PLATFORM_DIRS[fmi_version]}/pythonfmu/{model_identifier}.so"


def c_compiler() -> str:
    """The C compiler: ``$CC`` if set, else ``cc``, else ``gcc`` on PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    raise SelfLoadError(
        "no C compiler found (tried $CC, cc, gcc): self-loading FMUs compile a small shim; "
        "install one (Debian/Ubuntu: apt install gcc) or set CC"
    )


def compile_shim(fmi_version: int = 2) -> bytes:
    """The shim's shared library for FMI ``fmi_version`` (cached per process, compiler and source)."""
    if fmi_version not in EDITIONS:
        raise SelfLoadError(f"no shim edition for FMI {fmi_version}; fmus/shim has {sorted(EDITIONS)}")
    cc = c_compiler()
    digest = hashlib.sha256(SHIM_SOURCE.read_bytes() + EDITIONS[fmi_version].read_bytes()).hexdigest()
    return _compile(cc, fmi_version, digest)


@functools.cache
def _compile(cc: str, fmi_version: int, digest: str) -> bytes:
    with tempfile.TemporaryDirectory(prefix="selfload_") as tmp:
        out = Path(tmp) / "shim.so"
        cmd = [cc, *CFLAGS, *WARNINGS, f"-ffile-prefix-map={SHIM_DIR}=fmus/shim", f"-DSELFLOAD_FMI={fmi_version}",
               "-o", str(out), str(SHIM_SOURCE), *LIBS]  # fmt: skip
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp)
        if done.returncode != 0 or not out.is_file():
            raise SelfLoadError(f"{cc} could not compile {SHIM_SOURCE.name}:\n{done.stderr.strip()}")
        return out.read_bytes()


# ---------------------------------------------------------------------------------- what the model imports


def module_name(entry: str) -> str:
    """``resources/pkg/mod.py`` -> ``pkg.mod``; ``resources/pkg/__init__.py`` -> ``pkg``."""
    parts = entry[len("resources/") : -len(".py")].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_names(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute names of every module an AST imports (anywhere, also inside functions)."""
    package = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names if a.name != "*")  # "from pkg import submodule"
    return names


def reachable_modules(sources: Mapping[str, tuple[bytes, bool]], entry: str) -> Iterator[tuple[str, ast.AST, set[str]]]:
    """``(module, tree, imported names)`` of every bundled module the slave module ``entry`` reaches by imports.

    ``sources``: module name -> (source bytes, is a package). An import inside a function counts (it may run).
    """
    seen: set[str] = set()
    todo = [entry]
    while todo:
        module = todo.pop()
        if module in seen or module not in sources:
            continue
        seen.add(module)
        text, is_package = sources[module]
        tree = ast.parse(text, module)
        names = imported_names(tree, module, is_package)
        for name in names:
            parts = name.split(".")
            todo.extend(".".join(parts[: i + 1]) for i in range(len(parts)))
        yield module, tree, names


def imports_from_entries(entries: Mapping[str, bytes]) -> set[str]:
    """Top-level names of the modules from outside the FMU that its Python code imports at run time.

    ``entries``: archive name -> bytes, at least ``resources/**.py`` and ``resources/slavemodule.txt``. Follows
    the imports from the slave module through the bundled modules; an import inside a function counts.
    """
    sources = {
        module_name(n): (b, n.endswith("__init__.py"))
        for n, b in entries.items()
        if n.startswith("resources/") and n.endswith(".py")
    }
    entry = entries["resources/slavemodule.txt"].decode().strip()
    bundled_tops = {m.split(".")[0] for m in sources}
    return {
        name.split(".")[0]
        for _, _, names in reachable_modules(sources, entry)
        for name in names
        if name.split(".")[0] not in bundled_tops
    }


def third_party(modules: Iterable[str]) -> set[str]:
    """The modules that are neither in the standard library nor built into the interpreter."""
    return {m for m in modules if m not in sys.stdlib_module_names and m not in sys.builtin_module_names}


# ------------------------------------------------------------------------------------- the configuration


def build_python(needs: Iterable[str]) -> BuildPython:
    """This interpreter's version, shared libpython (if any), home, and where it finds each module of ``needs``."""
    import importlib.util

    libdir, soname = sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("INSTSONAME") or ""
    lib = Path(libdir, soname) if ".so" in soname else None  # a static-only build names a ".a" here
    site: dict[str, str] = {}
    for name in sorted(needs):
        spec = importlib.util.find_spec(name)
        if spec is None:
            continue
        where = list(spec.submodule_search_locations or []) or ([spec.origin] if spec.origin else [])
        if where:
            site[name] = str(Path(where[0]).resolve().parent)
    return BuildPython(
        version=f"{sys.version_info[0]}.{sys.version_info[1]}",
        libpython=str(lib) if lib is not None and lib.is_file() else "",
        home=sys.base_prefix,
        site=site,
    )


def config_text(needs: Iterable[str], python: BuildPython) -> str:
    """selfload.cfg: ``key=value`` lines read by the shim (python, libpython, home) and the bootstrap."""
    lines = [
        "# Read by the self-loading shim (binaries/linux64/<id>.so) and bootstrap.py; written by fmus/selfload.py.",
        f"python={python.version}",
        f"libpython={python.libpython}",
        f"home={python.home}",
        f"needs={','.join(sorted(needs))}",
    ]
    lines += [f"site={folder}" for folder in sorted(set(python.site.values()))]
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------------------------------- installing


def self_loading_files(
    binary: bytes, model_identifier: str, needs: Iterable[str], fmi_version: int = 2
) -> dict[str, bytes]:
    """Archive name -> bytes of every file the self-loading layout adds or replaces, from pythonfmu's ``binary``.

    ``fmi_version`` 3: pythonfmu3's binary, under FMI 3.0's ``binaries/x86_64-linux`` (shim edition fmi3.h).
    """
    needs = sorted(set(needs))
    original_dir = f"{PLATFORM_DIRS[fmi_version]}/pythonfmu"
    return {
        shim_name(model_identifier, fmi_version): compile_shim(fmi_version),
        original_name(model_identifier, fmi_version): disable_pythonfmu_exit_hook(binary),
        f"{original_dir}/{CONFIG_NAME}": config_text(needs, build_python(needs)).encode(),
        f"{original_dir}/{BOOTSTRAP_NAME}": BOOTSTRAP_SOURCE.read_bytes(),
    }


def original_binary(entries: Mapping[str, bytes], model_identifier: str, fmi_version: int = 2) -> bytes:
    """pythonfmu's binary of an FMU in either layout (already self-loading: the moved one)."""
    for name in (original_name(model_identifier, fmi_version), shim_name(model_identifier, fmi_version)):
        if name in entries:
            return entries[name]
    raise SelfLoadError(
        f"{model_identifier}: no {shim_name(model_identifier, fmi_version)} in the FMU: not a Linux pythonfmu "
        "FMU, or its modelIdentifier differs from the binary's name"
    )


def make_self_loading_entries(
    entries: dict[str, bytes], model_identifier: str, needs: Iterable[str] | None = None, fmi_version: int = 2
) -> dict[str, bytes]:
    """:func:`make_self_loading` on an FMU held as ``archive name -> bytes`` (changed in place and returned).

    ``fmi_version`` 3 for a pythonfmu3 FMU (FMI 3.0: ``binaries/x86_64-linux``, the shim's fmi3.h edition).
    """
    binary = original_binary(entries, model_identifier, fmi_version)
    if needs is None:
        needs = third_party(imports_from_entries(entries))
    entries.update(self_loading_files(binary, model_identifier, needs, fmi_version))
    return entries


def make_self_loading(tree: Path, model_identifier: str, needs: Iterable[str] | None = None) -> list[Path]:
    """Turn the unpacked FMU ``tree`` (pythonfmu's layout, or already self-loading) into the self-loading layout.

    Idempotent: applied again, it refreshes the shim, selfload.cfg and bootstrap.py and keeps the moved binary.

    Parameters
    ----------
    tree : Path
        The FMU's root folder (``modelDescription.xml``, ``binaries/``, ``resources/``).
    model_identifier : str
        The CoSimulation modelIdentifier (= the binary's file name without ``.so``).
    needs : iterable of str, optional
        Third-party modules the model imports (default: found by following the imports of ``resources/``).

    Returns
    -------
    list of Path
        The files written.
    """
    tree = Path(tree)
    wanted = [shim_name(model_identifier), original_name(model_identifier)]
    entries = {n: (tree / n).read_bytes() for n in wanted if (tree / n).is_file()}
    if needs is None:
        resources = tree / "resources"
        for path in sorted(resources.rglob("*.py")) + [resources / "slavemodule.txt"]:
            if path.is_file():
                entries[path.relative_to(tree).as_posix()] = path.read_bytes()
        if "resources/slavemodule.txt" not in entries:
            raise SelfLoadError(f"{tree}: no resources/slavemodule.txt; not a pythonfmu FMU")
        needs = third_party(imports_from_entries(entries))
    written = []
    for name, data in self_loading_files(original_binary(entries, model_identifier), model_identifier, needs).items():
        path = tree / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        written.append(path)
    return written


def is_self_loading(names: Iterable[str], model_identifier: str) -> bool:
    """Whether archive/tree names (posix, relative to the FMU root) show the self-loading layout."""
    return original_name(model_identifier) in set(names)
