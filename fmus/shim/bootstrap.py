"""Make the third-party packages an FMU's Python code imports (numpy) importable, before pythonfmu imports it.

Runs inside the FMU's host process: the self-loading shim (``selfload.c``) executes this file's source in a fresh
namespace (never imported, so two FMUs in one process cannot share it through the module cache) with
``config_path`` = ``binaries/linux64/pythonfmu/selfload.cfg`` and ``__file__`` set, after the interpreter runs
and before pythonfmu's binary is loaded. It leaves ``error``: "" when every module of ``needs=`` is importable,
else one line naming what is missing, where it looked and what to install.

When everything is found already (a Python host with numpy, such as fmpy's), nothing changes. Otherwise the
build interpreter's package folders (``site=`` lines) and then the FMU's own copy
(``binaries/linux64/python/lib/pythonX.Y/site-packages``) are *appended* to ``sys.path``: what the host has wins.
Standard library only.
"""

import importlib.util
import os
import sys


def _read_config(path):
    """``key=value`` lines (``#`` comments) -> {key: [values]}; a missing file gives {}."""
    out = {}
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError:
        return out
    for line in lines:
        key, sep, value = line.partition("=")
        if sep and not line.startswith("#"):
            out.setdefault(key.strip(), []).append(value.strip())
    return out


def _missing(modules):
    missing = []
    for name in modules:
        try:
            if importlib.util.find_spec(name) is None:
                missing.append(name)
        except (ImportError, ValueError):
            missing.append(name)
    return missing


def _setup(config_path, here):
    config = _read_config(config_path)
    needs = [m for line in config.get("needs", []) for m in line.split(",") if m]
    if not _missing(needs):
        return ""
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    carried = os.path.join(os.path.dirname(here), "python", "lib", "python" + version, "site-packages")
    searched = config.get("site", []) + [carried]
    for folder in searched:
        if os.path.isdir(folder) and folder not in sys.path:
            sys.path.append(folder)
    importlib.invalidate_caches()
    missing = _missing(needs)
    if not missing:
        return ""
    return (
        f"Python {version} ({sys.prefix}) cannot import {', '.join(missing)}, which the model needs: searched "
        f"sys.path and {', '.join(searched)}; install it for that Python (python{version} -m pip install "
        f"{' '.join(missing)}) or build the FMU with --self-contained"
    )


try:
    error = _setup(config_path, os.path.dirname(os.path.abspath(__file__)))  # noqa: F821 (set by the shim)
except Exception as exc:  # reported through the FMU's logger as a failed instantiation, never raised in a host
    error = f"the FMU's bootstrap failed: {type(exc).__name__}: {exc}"
