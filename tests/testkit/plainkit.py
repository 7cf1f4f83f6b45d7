"""Build test FMUs with stock pythonfmu (``plainfmus/*.py``), as any pythonfmu user would: no post-processing.

Their modelDescriptions carry what every such FMU carries (no ``<InitialUnknowns>``, no dependencies, no units),
which ``cosim check`` must accept with warnings. Each build runs in its own Python process (pythonfmu imports the
script; one module cache per process).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SOURCES = Path(__file__).resolve().parent / "plainfmus"


def build_plain(name: str, dest: Path) -> Path:
    """``plainfmus/<name>.py`` built into ``dest/<name>.fmu``."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    code = (
        "import sys; from pythonfmu import FmuBuilder; "
        "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], needsExecutionTool=False)"
    )
    subprocess.run(
        [sys.executable, "-c", code, str(SOURCES / f"{name}.py"), str(dest)], check=True, capture_output=True
    )
    return dest / f"{name}.fmu"
