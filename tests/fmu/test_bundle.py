"""Each built FMU carries exactly the modules its ``FmuSpec`` lists, and those are exactly what its slave imports.

"Ship what runs": ``fmus/build.py`` stages an explicit list per FMU (``FmuSpec.modules`` and ``shared``), not
a folder's every file, so test oracles (``tests/reference/``) and analysis tools never ship. The slave's imports
are followed through the bundled files with ``ast`` (an import inside a function counts: it may run).
"""

from __future__ import annotations

import ast
import zipfile

import pytest

from fmus.build import FMUS, bundled_sources
from fmus.compile import ext_suffix
from fmus.export import imported_names, module_name

PYTHONFMU_ADDS = "resources/pythonfmu/"  # pythonfmu's own runtime, bundled by pythonfmu


def _bundle(fmu) -> tuple[dict[str, bytes], str]:
    """``resources/...`` entries outside pythonfmu's runtime, and the slave module named in slavemodule.txt."""
    with zipfile.ZipFile(fmu) as zf:
        entries = {n: zf.read(n) for n in zf.namelist() if n.startswith("resources/") and not n.endswith("/")}
    slave = entries.pop("resources/slavemodule.txt").decode().strip()
    return {n: b for n, b in entries.items() if not n.startswith(PYTHONFMU_ADDS)}, slave


def _reached(entries: dict[str, bytes], slave: str, package: str) -> tuple[set[str], set[str]]:
    """(bundled modules the slave reaches, names under ``package`` it imports that are not bundled)."""
    modules = {module_name(n): (b, n.endswith("__init__.py")) for n, b in entries.items() if n.endswith(".py")}
    reached: set[str] = set()
    missing: set[str] = set()
    todo = [slave]
    while todo:
        module = todo.pop()
        if module in reached:
            continue
        reached.add(module)
        source, is_package = modules[module]
        for name in imported_names(ast.parse(source), module, is_package):
            parts = name.split(".")
            if parts[0] != package:
                continue
            prefixes = [".".join(parts[: i + 1]) for i in range(len(parts))]
            todo += [p for p in prefixes if p in modules]
            # "from pkg.mod import name": pkg.mod must be bundled; "name" may be a function, not a module
            if not any(p in modules for p in prefixes[1:]) and len(parts) > 1:
                missing.add(name)
    return reached, missing


@pytest.mark.parametrize("name", sorted(FMUS))
def test_fmu_carries_exactly_its_listed_modules(build_fmu, name):
    spec = FMUS[name]
    entries, slave = _bundle(build_fmu(name))
    entries = {n: b for n, b in entries.items() if not n.endswith(ext_suffix())}  # test_compiled_cores.py
    listed = bundled_sources(spec)
    assert set(entries) == {f"resources/{n}" for n in listed}, "resources/ differs from FmuSpec's list"
    for archive_name, source in listed.items():
        assert entries[f"resources/{archive_name}"] == source.read_bytes(), archive_name
    assert slave == f"{spec.package}_slave"


@pytest.mark.parametrize("name", sorted(FMUS))
def test_every_bundled_module_is_imported_and_every_import_is_bundled(build_fmu, name):
    spec = FMUS[name]
    entries, slave = _bundle(build_fmu(name))
    reached, missing = _reached(entries, slave, spec.package)
    assert missing == set(), f"{name}: imports of its package that the FMU does not carry"
    bundled = {module_name(n) for n in entries if n.endswith(".py")}
    assert reached == bundled, f"{name}: bundled but never imported: {sorted(bundled - reached)}"


def test_no_test_oracle_or_analysis_tool_is_listed():
    """The reference implementations and the linear analysis live outside fmus/ and are in no FMU."""
    for spec in FMUS.values():
        names = {p.name for p in bundled_sources(spec).values()}
        assert not names & {"oddpow.py", "fal.py", "linear.py"}, spec.folder
