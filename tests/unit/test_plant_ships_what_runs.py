"""The plant FMU ships what it runs: every function and class of ``fmus/plant`` is reached from ``slave.py``.

"Ship what runs" (docs/architecture.md): a function only the tests call belongs in ``tests/reference/``, not in the FMU
(``tests/fmu/test_bundle.py`` checks the same for whole modules). Read with ``ast``: starting from the slave's
module-level code and every bundled module's module-level statements (they run at import), a definition is
reached when a reached body names it, as a bare name or an attribute. Matching by name over-approximates (a
name used on an unrelated object counts), so this can miss dead code but never flags live code.
"""

from __future__ import annotations

import ast
from pathlib import Path

from fmus.build import FMUS

PLANT = Path(__file__).resolve().parents[2] / "fmus" / "plant"
# Not run by the FMU, but the core's documented entry point for users without FMI (docs/plant.md)
USER_API = {("model", "simulate")}


def _names(node: ast.AST) -> set[str]:
    """Every bare name and attribute name a node's code mentions."""
    found = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            found.add(n.id)
        elif isinstance(n, ast.Attribute):
            found.add(n.attr)
    return found


def _definitions() -> tuple[dict[tuple[str, str], ast.AST], list[ast.AST]]:
    """(module, name) -> top-level def/class of the bundled plant modules, and their other top-level statements."""
    defs, module_code = {}, []
    for module in FMUS["plant"].modules:
        tree = ast.parse((PLANT / module).read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef | ast.ClassDef):
                defs[(Path(module).stem, node.name)] = node
            elif not isinstance(node, ast.Import | ast.ImportFrom):
                module_code.append(node)
    return defs, module_code


def unreached_definitions() -> set[tuple[str, str]]:
    """(module, name) of the bundled plant definitions that the slave never reaches."""
    defs, module_code = _definitions()
    by_name: dict[str, list[tuple[str, str]]] = {}
    for key in defs:
        by_name.setdefault(key[1], []).append(key)
    slave = ast.parse((PLANT / "slave.py").read_text(encoding="utf-8"))
    roots = [n for n in slave.body if not isinstance(n, ast.Import | ast.ImportFrom)] + module_code
    todo = [key for node in roots for name in _names(node) for key in by_name.get(name, [])]
    reached: set[tuple[str, str]] = set()
    while todo:
        key = todo.pop()
        if key not in reached:
            reached.add(key)
            todo += [k for name in _names(defs[key]) for k in by_name.get(name, [])]
    return set(defs) - reached


def test_every_plant_function_is_reached_from_the_slave():
    dead = unreached_definitions() - USER_API
    assert not dead, (
        f"fmus/plant ships {sorted(f'{m}.{n}' for m, n in dead)} that the FMU never calls: move them to "
        "tests/reference/ (readable forms) or delete them"
    )


def test_the_checker_sees_the_user_api_as_unreached():
    # simulate is called by no slave code: if the checker stopped finding it, it would find nothing at all
    assert USER_API <= unreached_definitions()
