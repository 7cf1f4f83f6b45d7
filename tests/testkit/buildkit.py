"""Build the orchestrator's test FMUs (``fmus/cosimtest_*.py`` next to this file), each in its own Python process.

Each slave gets a uniquely named copy of ``fmus/fmi_support.py`` (``cosimtest_<name>_lib``) so that several test
FMUs can share one host process without sharing a module (pythonfmu keeps one module cache per process:
``docs/fmi-notes.md``). Run as a script in the child process: ``python buildkit.py NAME DEST``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCES = HERE / "fmus"  # the test FMUs' slave scripts
REPO = HERE.parents[1]

#: test FMU name -> model identifier (slave class name)
TEST_FMUS = {
    "mass": "Mass",
    "spring": "SpringDamper",
    "gain": "Gain",
    "signal": "Signal",
    "faulty": "Faulty",
}

# Units the project builder does not know (it refuses undeclared units); added in the child process only.
EXTRA_UNITS = {"N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}}

# Declared ranges (min/max) added to the modelDescription after the build, for the range checks.
RANGES = {"gain": {"k": ("-10", "10")}}


def _add_ranges(xml: bytes, ranges: dict[str, tuple[str, str]]) -> bytes:
    from xml.etree import ElementTree as ET

    root = ET.fromstring(xml)
    for sv in root.iter("ScalarVariable"):
        if sv.get("name") in ranges:
            lo, hi = ranges[sv.get("name")]
            sv[0].set("min", lo)
            sv[0].set("max", hi)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_here(name: str, dest: Path) -> Path:
    """Stage and build test FMU ``name`` in this process; return the FMU path in ``dest``."""
    import fmus.build as builder

    builder.UNITS.update(EXTRA_UNITS)
    with tempfile.TemporaryDirectory(prefix=f"stage_cosimtest_{name}_") as tmp:
        stage = Path(tmp)
        lib = stage / f"cosimtest_{name}_lib"
        lib.mkdir()
        (lib / "__init__.py").write_text("")
        shutil.copy2(REPO / "fmus" / "fmi_support.py", lib / "fmi_support.py")
        if (REPO / "fmus" / "slave_common.py").is_file():  # fmi_support's FMI-free half, imported relatively
            shutil.copy2(REPO / "fmus" / "slave_common.py", lib / "slave_common.py")
        script = stage / f"cosimtest_{name}.py"
        shutil.copy2(SOURCES / script.name, script)
        fmu = builder.build_script(script, stage / "out", [lib])
        if name in RANGES:
            builder.rewrite_fmu(fmu, lambda xml: _add_ranges(xml, RANGES[name]))
        target = dest / f"{TEST_FMUS[name]}.fmu"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.move(str(fmu), target)
    return target


def build_test_fmus(dest: Path, names=tuple(TEST_FMUS), jobs: int = 3) -> dict[str, Path]:
    """Build test FMUs into ``dest`` in parallel child processes; return name -> path."""
    dest = Path(dest)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    pending = list(names)
    running: list[tuple[str, subprocess.Popen]] = []
    failures = []
    while pending or running:
        while pending and len(running) < jobs:
            n = pending.pop(0)
            cmd = [sys.executable, str(Path(__file__)), n, str(dest)]
            running.append(
                (
                    n,
                    subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT),
                )
            )
        n, proc = running.pop(0)
        out, _ = proc.communicate()
        if proc.returncode != 0:
            failures.append(f"{n}: {out.decode(errors='replace').strip()}")
    if failures:
        raise RuntimeError("test FMU build failed:\n" + "\n".join(failures))
    return {n: dest / f"{TEST_FMUS[n]}.fmu" for n in names}


#: users' own pythonfmu slave scripts (built with stock pythonfmu, as a user would) -> model identifier
USER_FMUS = {"user_pid": "UserPid"}


def build_stock_fmu(name: str, dest: Path) -> Path:
    """Build the user-style slave ``fmus/<name>.py`` with stock pythonfmu's own command line (``pythonfmu
    build``), nothing of this project's builder: the FMU has every flaw a user's FMU has. In a child process."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(SOURCES / f"{name}.py"), "-d", str(dest)]
    done = subprocess.run(cmd, cwd=dest, capture_output=True, text=True)
    fmu = dest / f"{USER_FMUS[name]}.fmu"
    if done.returncode != 0 or not fmu.is_file():
        raise RuntimeError(f"pythonfmu build of {name} failed:\n{done.stdout}\n{done.stderr}")
    return fmu


if __name__ == "__main__":
    build_here(sys.argv[1], Path(sys.argv[2]))
