"""The conformance table of docs/orchestrator.md stays true: every row names tests that exist, and every message
it quotes is one those tests assert (so the behaviour a row states is what a test checks)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "orchestrator.md"
TESTS = REPO / "tests" / "integration" / "test_conformance.py"


def _rows() -> list[list[str]]:
    text = DOC.read_text()
    section = text.split("## Conformance (FMI 2.0, SSP 1.0 and 2.0)", 1)[1].split("\n## ", 1)[0]
    lines = [ln for ln in section.splitlines() if ln.startswith("| ") and not ln.startswith("| feature")]
    return [[c.strip() for c in ln.strip("|").split(" | ")] for ln in lines if not set(ln) <= set("|- ")]


def _test_sources() -> dict[str, str]:
    source = TESTS.read_text()
    tree = ast.parse(source)
    return {n.name: ast.get_source_segment(source, n) for n in tree.body if isinstance(n, ast.FunctionDef)}


def test_every_row_names_existing_tests_that_assert_its_messages():
    rows, tests = _rows(), _test_sources()
    assert len(rows) >= 15, "the conformance table lost rows"
    for feature, _clause, behaviour, named in rows:
        names = re.findall(r"`(test_\w+)`", named)
        assert names, f"row '{feature}' names no test"
        missing = [n for n in names if n not in tests]
        assert not missing, f"row '{feature}': no test {missing} in {TESTS.name}"
        body = "".join(tests[n] for n in names).replace("\\", "")
        messages = [m for m in re.findall(r"`([^`]+)`", behaviour) if " " in m and not m.startswith("--")]
        for m in messages:
            assert m in body, f"row '{feature}': message {m!r} is asserted by none of {names}"
