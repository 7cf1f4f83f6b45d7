"""Every Python example of the documentation runs, so none goes stale (the shell blocks: test_doc_commands.py).

Documents: ``README.md`` and every page of ``docs/`` but the generated ``docs/reference/``. Each fenced
``python`` block must say, in the HTML comment on the line above it, how it is checked (the conventions of
``test_doc_commands.py``, whose block reader this module uses):

- ``<!-- doctest: run -->``: run as a script (``python block.py``) in a scratch working copy: ``models.ssp``
  and ``build/fmus/`` built from the current sources, ``ssp/``, and the test FMUs of ``tests/testkit``
  (``Mass.fmu``, ``Gain.fmu``, ...) in the working folder. Blocks of one page run in order in one copy, so a
  file one writes is there for the next. ``sub "OLD" "NEW"`` shortens a long run (e.g. a stop time).
- ``<!-- doctest: pytest -->``: the block is a test module (a ``test_*`` function and its imports), run by pytest
  in the working copy with the project's pytest plugin (the ``fmu_harness`` fixture).
- ``<!-- doctest: file PATH -->``: written to ``PATH`` for the blocks after it (``test_doc_commands.py`` runs
  those of its pages).
- ``<!-- tested: tests/PATH ... -->``: run by the named test, which must exist and name the page.
- ``needs MODULE`` (with ``run``): skipped, saying so, when MODULE does not import (an optional extra).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_doc_commands import Block, read_blocks

REPO = Path(__file__).resolve().parents[2]
PAGES = ("README.md", *sorted(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md")))
TIMEOUT = 300  # s per block


def python_blocks(doc: str) -> list[Block]:
    return [b for b in read_blocks(doc) if b.lang == "python"]


def _tested_by(doc: str, block: Block) -> Path | None:
    lines = (REPO / doc).read_text(encoding="utf-8").splitlines()
    m = re.fullmatch(r"\s*<!--\s*tested:\s*(\S+).*-->\s*", lines[block.line - 2]) if block.line > 1 else None
    return REPO / m.group(1) if m else None


def _substituted(block: Block) -> str:
    text = block.text
    for d in block.directives:
        if d[0] == "sub":
            assert d[1] in text, f"{block.doc}:{block.line}: sub '{d[1]}' does not occur in the block"
            text = text.replace(d[1], d[2])
    return text


@pytest.fixture
def work(tmp_path, built_fmus, built_ssp, test_fmus) -> Path:
    work = tmp_path / "work"
    shutil.copytree(REPO / "ssp", work / "ssp")
    (work / "build" / "fmus").mkdir(parents=True)
    for path in built_fmus.values():
        shutil.copy2(path, work / "build" / "fmus" / path.name)
    for path in test_fmus.values():
        shutil.copy2(path, work / path.name)
    shutil.copy2(built_ssp, work / "models.ssp")
    return work


def _run(args: list[str], work: Path, where: str) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME",)}
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, (
        f"{where} failed (exit {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    )


def _needs(block: Block) -> str | None:
    """The module a ``needs`` directive names when it does not import (the block is skipped), else None."""
    for d in block.directives:
        if d[0] == "needs" and importlib.util.find_spec(d[1]) is None:
            return d[1]
    return None


@pytest.mark.parametrize("doc", [d for d in PAGES if python_blocks(d)])
def test_python_blocks_run(doc, work):
    for i, block in enumerate(python_blocks(doc)):
        where = f"{doc}:{block.line}"
        tested = _tested_by(doc, block)
        if tested is not None:
            assert tested.is_file() and Path(doc).name in tested.read_text(encoding="utf-8"), where
            continue
        kinds = [d[0] for d in block.directives if d[0] in ("run", "pytest", "file")]
        assert kinds, f"{where}: a python block needs <!-- doctest: run -->, pytest, file PATH or <!-- tested: -->"
        if kinds[0] == "file":
            target = work / block.directive("file")[0]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(block.text, encoding="utf-8")
            continue
        missing = _needs(block)
        if missing:
            print(f"{where}: skipped, {missing} is not installed")
            continue
        script = work / (f"test_doc_block_{i}.py" if kinds[0] == "pytest" else f"doc_block_{i}.py")
        script.write_text(_substituted(block), encoding="utf-8")
        if kinds[0] == "pytest":
            _run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", script.name], work, where)
        else:
            _run([sys.executable, script.name], work, where)


def test_every_python_block_says_how_it_is_checked():
    """Fast, without running anything: a new block without a directive fails here first."""
    bare = [
        f"{doc}:{b.line}"
        for doc in PAGES
        for b in python_blocks(doc)
        if not b.directives and _tested_by(doc, b) is None
    ]
    assert not bare, f"python blocks that no test runs: {', '.join(bare)}"


def test_the_checker_catches_a_broken_block(work, tmp_path):
    """The harness fails an example that raises (a checker that cannot fail checks nothing)."""
    script = work / "broken.py"
    script.write_text("raise SystemExit('the example is stale')\n")
    with pytest.raises(AssertionError, match="the example is stale"):
        _run([sys.executable, script.name], work, "broken.py")
