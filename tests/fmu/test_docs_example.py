"""The worked example of docs/testing-fmus.md, run exactly as printed, on the controller FMU.

The code block after the ``<!-- tested: ... -->`` marker is extracted from the markdown and executed in a folder
holding ``IfntsmController.fmu`` (a copy of the one built for this session), so the documentation cannot drift
from what the harness and the controller do. Its own assertions are the check (the closed-form T_N of the
paper, with tolerances measured and explained in the doc).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "testing-fmus.md"
MARKER = "<!-- tested: tests/fmu/test_docs_example.py runs this block -->"


def example_code() -> str:
    text = DOC.read_text()
    assert MARKER in text, f"{DOC}: the marker of the tested example is missing"
    block = re.search(r"```python\n(.*?)```", text[text.index(MARKER) :], re.S)
    assert block is not None, f"{DOC}: no python block after the marker"
    return block.group(1)


def test_worked_example_runs_as_printed(build_fmu, tmp_path, monkeypatch):
    code = example_code()
    assert "IfntsmController.fmu" in code and "assert" in code  # a runnable check, not a fragment
    shutil.copy(build_fmu("controller"), tmp_path / "IfntsmController.fmu")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "docs_example"}
    exec(compile(code, f"{DOC.name} (worked example)", "exec"), namespace)
    # the block really ran its loop past T_N (its asserts would be vacuous on an empty or short run)
    assert len(namespace["e"]) == namespace["n"] + 1 and namespace["t"][-1] > namespace["T_N"]
    assert namespace["T_N"] == 0.1 ** (2 / 13) / (2 / 13)  # the paper's formula, e0 = 0.1 rad, g/h = 11/13
