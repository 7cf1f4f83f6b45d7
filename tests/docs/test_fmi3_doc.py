"""docs/fmi3.md's feature table stays true: every test it names exists, and no "yes" for FMI 3.0 lacks a test."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "fmi3.md"


def _rows() -> list[list[str]]:
    text = PAGE.read_text(encoding="utf-8").split("## Feature table", 1)[1].split("\n## ", 1)[0]
    lines = [ln for ln in text.splitlines() if ln.startswith("|")][2:]  # past the header and its rule
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]


def _test_names() -> set[str]:
    names: set[str] = set()
    for path in (REPO / "tests").rglob("test_*.py"):
        names.update(re.findall(r"^def (test_\w+)\(", path.read_text(encoding="utf-8"), flags=re.MULTILINE))
    return names


def test_feature_table_names_existing_tests_for_every_fmi3_yes():
    rows, known = _rows(), _test_names()
    assert len(rows) >= 10 and all(len(r) == 4 for r in rows), "the table has 4 columns"
    for feature, _fmi2, fmi3, tests in rows:
        named = re.findall(r"`(test_\w+)`", tests)
        assert set(named) <= known, f"{feature}: no such test {sorted(set(named) - known)}"
        if fmi3.startswith("yes"):
            assert named, f"{feature}: FMI 3.0 'yes' without a test"
        assert fmi3.split(":")[0].strip() in ("yes", "no", "-"), f"{feature}: FMI 3.0 column {fmi3!r}"
