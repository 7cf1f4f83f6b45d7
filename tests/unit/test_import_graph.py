"""The layering of the packages, read from their source with ``ast`` (every import, also inside functions).

The rules (docs/architecture.md, "Layers"):

1. An FMU's core modules (``fmus/<fmu>/*.py`` but ``slave.py``) import the standard library, numpy, their own
   folder and the shared FMI-free modules (:data:`SHARED_CORES`) only: no FMI package, no other FMU's folder.
   A slave adds pythonfmu and ``fmus.fmi_support``; the shared modules import nothing of the project.
2. The master (``orchestrator`` outside ``orchestrator/cli``) imports neither ``fmus``, the studies, the
   campaigns, the benchmarks nor any command-line module.
3. Command-line modules (``orchestrator/cli`` and the ``cosim.commands`` plug-ins of pyproject.toml) are imported
   by nothing but other command-line modules and ``orchestrator/__main__.py``.
4. The campaigns know no paper: they import neither ``studies`` nor ``fmus``. The FMU tooling and the studies use
   the orchestrator's public API (the package itself, ``orchestrator.testing`` and, from command-line modules,
   ``orchestrator.cli``), not its internals.
5. No import cycle, and no module imports another module's ``_private`` name (tests and benchmarks included).

``test_checker_catches_*`` run the same checks on a small synthetic tree, so a rule that stopped seeing
violations would fail too.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest
import tomllib

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("orchestrator", "fmus", "studies", "campaigns", "benchmarks")
FMI_BINDINGS = ("fmus.fmi_support", "fmus.fmi3_support")  # what a slave may import besides its core
SHARED_CORES = ("fmus.kinematics", "fmus.slave_common")  # FMI-free modules bundled into every FMU that uses them
FMI_PACKAGES = ("pythonfmu", "fmpy", "libcosimpy", "orchestrator")
PUBLIC_ORCHESTRATOR = ("orchestrator", "orchestrator.testing", "orchestrator.cli", "orchestrator.cli.types")
STDLIB = frozenset(sys.stdlib_module_names)


@dataclass(frozen=True)
class Import:
    """One imported module (absolute name) and the names taken from it (``from m import a, b``)."""

    source: str  # importing module
    target: str  # imported module, resolved to a module of the tree where one matches
    names: tuple[str, ...]
    line: int


def module_name(path: Path, root: Path) -> str:
    """``fmus/plant/model.py`` -> ``fmus.plant.model``; ``orchestrator/cli/__init__.py`` -> ``orchestrator.cli``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def read_modules(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Every module of ``packages`` under ``root``: name -> path."""
    return {module_name(p, root): p for pkg in packages for p in sorted((root / pkg).rglob("*.py"))}


def _absolute(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def imports_of(path: Path, module: str, known: Mapping[str, Path]) -> Iterator[Import]:
    """Every import in the file, at any depth; ``from pkg import sub`` counts as importing ``pkg.sub``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(module, alias.name, (), node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, module, is_package)
            plain = []
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in known:
                    yield Import(module, sub, (), node.lineno)
                else:
                    plain.append(alias.name)
            if plain or not node.names:
                yield Import(module, base, tuple(plain), node.lineno)


def read_graph(root: Path, packages: Iterable[str]) -> tuple[dict[str, Path], list[Import]]:
    known = read_modules(root, packages)
    edges = [imp for name, path in known.items() for imp in imports_of(path, name, known)]
    return known, edges


def within(name: str, prefixes: Iterable[str]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def cli_modules(root: Path, known: Iterable[str]) -> set[str]:
    """``orchestrator.cli*`` and the modules named by the ``cosim.commands`` entry points."""
    meta = tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))
    plugins = meta.get("project", {}).get("entry-points", {}).get("cosim.commands", {})
    entry = {value.split(":")[0] for value in plugins.values()}
    return {m for m in known if within(m, ("orchestrator.cli", *entry))}


# ------------------------------------------------------------------------------------------------ the rules


def bundle_names() -> dict[str, str]:
    """Bundled package name -> FMU folder module (``ifntsm_plant`` -> ``fmus.plant``): inside an FMU a slave
    imports its core and ``fmi_support`` under the unique package name the builder stages them in."""
    from fmus.build import FMUS

    names = {spec.package: f"fmus.{spec.folder}" for spec in FMUS.values()}
    names.update({f"{spec.package}_fmi3": f"fmus.{spec.folder}" for spec in FMUS.values()})  # fmus.build3
    return names


def unbundled(target: str, bundles: Mapping[str, str]) -> str:
    """``ifntsm_plant.model`` -> ``fmus.plant.model``; ``ifntsm_plant.fmi_support`` -> ``fmus.fmi_support``."""
    top, _, rest = target.partition(".")
    if top not in bundles:
        return target
    if rest.split(".")[0] == "fmi_support" and top.endswith("_fmi3"):  # fmus.build3 stages fmi3_support so
        return "fmus.fmi3_support" + rest[len("fmi_support") :]
    if rest.split(".")[0] in ("fmi_support",):
        return f"fmus.{rest}"
    return f"{bundles[top]}.{rest}" if rest else bundles[top]


def core_violations(edges: Iterable[Import], bundles: Mapping[str, str] | None = None) -> list[str]:
    """Rule 1: FMU folders and the shared FMI-free modules."""
    bundles = bundle_names() if bundles is None else bundles
    out = []
    for e in edges:
        parts = e.source.split(".")
        e = Import(e.source, unbundled(e.target, bundles), e.names, e.line)
        top = e.target.split(".")[0]
        if e.source in SHARED_CORES:
            allowed = top in STDLIB or top == "numpy"
            if not allowed:
                out.append(f"{e.source}:{e.line} imports {e.target} (a shared core imports numpy/stdlib only)")
            continue
        if len(parts) < 3 or parts[0] != "fmus":
            continue
        own = ".".join(parts[:2])
        is_slave = parts[2] in ("slave", "slave3")  # the FMI 2.0 and FMI 3.0 slave scripts
        allowed = (
            top in STDLIB
            or top == "numpy"
            or within(e.target, (own, *SHARED_CORES))
            or (is_slave and (top in ("pythonfmu", "pythonfmu3") or e.target in FMI_BINDINGS))
        )
        if not allowed:
            out.append(f"{e.source}:{e.line} imports {e.target}")
    return out


def master_violations(edges: Iterable[Import], cli: set[str]) -> list[str]:
    """Rule 2: the orchestrator library imports no application package and no command-line module."""
    banned = ("fmus", "studies", "campaigns", "benchmarks", "tests", "testkit")
    return [
        f"{e.source}:{e.line} imports {e.target}"
        for e in edges
        if within(e.source, ("orchestrator",))
        and e.source not in cli
        and e.source != "orchestrator.__main__"
        and (within(e.target, banned) or e.target in cli)
    ]


def cli_violations(edges: Iterable[Import], cli: set[str]) -> list[str]:
    """Rule 3: command-line modules are imported by command-line modules and entry points only."""
    return [
        f"{e.source}:{e.line} imports the command-line module {e.target}"
        for e in edges
        if e.target in cli and e.source not in cli and e.source != "orchestrator.__main__"
    ]


def api_violations(edges: Iterable[Import], cli: set[str]) -> list[str]:
    """Rule 4: campaigns know no paper; tooling, studies and campaigns use the orchestrator's public API."""
    out = []
    for e in edges:
        if within(e.source, ("campaigns",)) and within(e.target, ("studies", "fmus")):
            out.append(f"{e.source}:{e.line} imports {e.target} (campaigns know no paper)")
        users = ("fmus", "studies", "campaigns")
        if within(e.source, users) and within(e.target, ("orchestrator",)):
            public = PUBLIC_ORCHESTRATOR if e.source in cli else PUBLIC_ORCHESTRATOR[:2]
            if e.target not in public:
                out.append(f"{e.source}:{e.line} imports {e.target} (use the orchestrator's public API)")
    return out


def private_violations(edges: Iterable[Import]) -> list[str]:
    """Rule 5b: ``from m import _name`` across modules (``__future__`` and dunders excepted)."""
    return [
        f"{e.source}:{e.line} imports {n} from {e.target}"
        for e in edges
        if e.target != e.source
        for n in e.names
        if n.startswith("_") and not (n.startswith("__") and n.endswith("__"))
    ]


def find_cycles(known: Iterable[str], edges: Iterable[Import]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted; packages' own ``__init__``
    re-exports of their submodules are edges too."""
    nodes = set(known)
    graph: dict[str, set[str]] = {n: set() for n in nodes}
    for e in edges:
        if e.target in nodes and e.target != e.source:
            graph[e.source].add(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def package_cycles(known: Iterable[str], edges: Iterable[Import]) -> list[list[str]]:
    """Cycles, ignoring a package ``__init__`` importing its own submodules (re-exports are not a layer loop
    unless a submodule imports the package back, which the submodule's own edge then shows)."""
    kept = [e for e in edges if not within(e.target, (e.source,))]
    return find_cycles(known, kept)


# ------------------------------------------------------------------------------------------------ the tree


@pytest.fixture(scope="module")
def tree():
    known, edges = read_graph(REPO, PACKAGES)
    return known, edges, cli_modules(REPO, known)


def test_the_tree_is_read(tree):
    known, edges, cli = tree
    # the graph is not empty and the command-line modules were found: a checker seeing nothing passes nothing
    assert {"orchestrator.master", "orchestrator.cli", "fmus.plant.dynamics"} <= set(known)
    assert any(e.target == "orchestrator.errors" for e in edges)
    assert "orchestrator.cli" in cli and len(cli) >= 3


def test_cores_import_no_fmi_and_no_other_fmu(tree):
    assert core_violations(tree[1]) == []


def test_the_master_imports_no_application_and_no_cli(tree):
    assert master_violations(tree[1], tree[2]) == []


def test_the_cli_is_imported_by_entry_points_only(tree):
    assert cli_violations(tree[1], tree[2]) == []


def test_campaigns_tooling_and_studies_use_the_public_api(tree):
    assert api_violations(tree[1], tree[2]) == []


def test_no_import_cycles(tree):
    assert package_cycles(tree[0], tree[1]) == []


def test_no_private_names_imported_across_modules():
    known, edges = read_graph(REPO, (*PACKAGES, "tests"))
    assert private_violations(edges) == []


# ------------------------------------------------------------------------------------- the checker itself


def _write(root: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


BAD_TREE = {
    "pyproject.toml": '[project.entry-points."cosim.commands"]\npaper = "studies.paper_cli:register"\n',
    "orchestrator/__init__.py": "",
    "orchestrator/master.py": "def f():\n    from .cli import main\n    import fmus.plant.model\n",
    "orchestrator/cli/__init__.py": "from .. import master\n",
    "orchestrator/loader.py": "from .master import _private\n",
    "fmus/__init__.py": "",
    "fmus/plant/__init__.py": "",
    "fmus/plant/model.py": "import pythonfmu\nfrom fmus.eso import observer\nfrom . import slave\n",
    "fmus/plant/slave.py": "import pythonfmu\nfrom bundle_plant.fmi_support import Var\n"
    "from bundle_plant import model\n",
    "fmus/eso/slave.py": "from bundle_plant import model\n",
    "fmus/eso/__init__.py": "",
    "fmus/eso/observer.py": "import math\n",
    "fmus/fmi_support.py": "import pythonfmu\n",
    "studies/__init__.py": "",
    "studies/paper_cli.py": "from orchestrator.cli import main\n",
    "studies/report.py": "from orchestrator.loader import x\nfrom studies import paper_cli\n",
    "campaigns/__init__.py": "",
    "campaigns/run.py": "from studies import report\n",
}


@pytest.fixture
def bad_tree(tmp_path):
    _write(tmp_path, BAD_TREE)
    known, edges = read_graph(tmp_path, ("orchestrator", "fmus", "studies", "campaigns"))
    return known, edges, cli_modules(tmp_path, known)


def test_checker_catches_core_violations(bad_tree):
    found = core_violations(bad_tree[1], {"bundle_plant": "fmus.plant"})
    assert any("fmus.plant.model" in v and "pythonfmu" in v for v in found)
    assert any("fmus.plant.model" in v and "fmus.eso.observer" in v for v in found)
    assert not any(v.startswith("fmus.plant.slave") for v in found)  # a slave may import pythonfmu, its bundle
    assert any(v.startswith("fmus.eso.slave") and "fmus.plant" in v for v in found)  # not another FMU's bundle


def test_checker_catches_master_and_cli_violations(bad_tree):
    known, edges, cli = bad_tree
    assert cli == {"orchestrator.cli", "studies.paper_cli"}
    master = master_violations(edges, cli)
    assert any("orchestrator.cli" in v for v in master) and any("fmus.plant.model" in v for v in master)
    assert any(v.startswith("studies.report") for v in cli_violations(edges, cli))


def test_checker_catches_api_private_and_cycle_violations(bad_tree):
    known, edges, cli = bad_tree
    api = api_violations(edges, cli)
    assert any("orchestrator.loader" in v for v in api) and any(v.startswith("campaigns.run") for v in api)
    assert private_violations(edges) == ["orchestrator.loader:1 imports _private from orchestrator.master"]
    cycles = package_cycles(known, edges)
    assert ["orchestrator.cli", "orchestrator.master"] in cycles  # through a function-level import
    assert ["fmus.plant.model", "fmus.plant.slave"] not in cycles  # the slave imports its bundle's name
    assert ["orchestrator.cli", "orchestrator.master"] == cycles[0]
