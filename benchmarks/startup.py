"""Size and start-up time of each FMU: default (self-loading) and self-contained (``fmus.runtime``).

Start-up is what a foreign host pays before the first result: a fresh process of the C host
(``tests/integration/c_host/fmu_host.c``, compiled here with gcc and fmpy's FMI headers) started under ``env -i``
loads the unpacked FMU, instantiates it, initializes, does one 1 ms step and exits. Per FMU and flavour the
script prints the median and the minimum wall time of ``--runs`` runs, and the median CPU time (user + system)
of the process, which a busy machine inflates less. The default FMU's shim loads the build interpreter's
libpython; the self-contained one loads its own. Sizes: the ``.fmu`` file and the unpacked carried runtime.

Run: ``.venv/bin/python -m benchmarks.startup [--fmus DIR] [--runs 7] [--markdown docs/self-contained-fmus.md]``;
``--markdown PAGE`` also rewrites the ``startup`` block of PAGE with what was printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .docblock import replace_block

REPO = Path(__file__).resolve().parents[1]
HOST_SOURCE = REPO / "tests" / "integration" / "c_host" / "fmu_host.c"
MB = 1e6


@dataclass(frozen=True)
class Startup:
    """Seconds of ``runs`` fresh host processes: wall median and minimum, CPU (user + system) median."""

    wall: float
    wall_min: float
    cpu: float


def compile_host(dest: Path) -> Path:
    """The C host, compiled with gcc against fmpy's FMI 2.0 headers."""
    import fmpy

    gcc = shutil.which("gcc")
    if gcc is None:
        raise SystemExit("error: gcc not found: the start-up benchmark compiles tests/integration/c_host/fmu_host.c")
    exe = dest / "fmu_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [gcc, "-std=c99", "-O2", "-I", str(headers), "-o", str(exe), str(HOST_SOURCE), "-ldl"]
    subprocess.run(cmd, check=True, capture_output=True)
    return exe


def host_command(exe: Path, folder: Path) -> list[str]:
    """One step of 1 ms, printing the FMU's first Real output."""
    from fmpy import read_model_description

    md = read_model_description(str(folder))
    out = next(v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real")
    return ["env", "-i", str(exe), str(folder), "--guid", md.guid, "--step", "0.001", "--steps", "1",
            "--output", str(out)]  # fmt: skip


def time_runs(cmd: list[str], runs: int) -> Startup:
    """Run ``cmd`` ``runs`` times in fresh processes; fail on a non-zero exit."""
    walls, cpus = [], []
    for _ in range(runs):
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        walls.append(time.perf_counter() - start)
        err = proc.stderr.read().decode(errors="replace")
        proc.stderr.close()
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise SystemExit(f"error: {' '.join(cmd[2:4])}: the host exited with {proc.returncode}:\n{err[-800:]}")
        cpus.append(usage.ru_utime + usage.ru_stime)
    return Startup(statistics.median(walls), min(walls), statistics.median(cpus))


def unpack(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def glibc_version() -> str:
    name, version = platform.libc_ver()
    return f"{name} {version}" if name else "unknown libc"


def measure(fmu_dir: Path | None, runs: int, work: Path) -> list[str]:
    """Build (unless given), make self-contained, unpack and time every FMU; return the printed lines."""
    from fmus.build import FMUS, build_fmus
    from fmus.runtime import self_contained_fmu

    fmus = (
        {n: fmu_dir / f"{s.model_identifier}.fmu" for n, s in FMUS.items()}
        if fmu_dir
        else build_fmus(work / "default", list(FMUS))
    )
    exe = compile_host(work)
    head = f"{'FMU':<18}{'.fmu':>9}{'self-contained':>16}{'runtime':>10}   {'start-up default':>24}"
    head += f"   {'self-contained':>24}"
    lines = [
        head,
        f"{'':<18}{'MB':>9}{'MB':>16}{'MB':>10}   {'wall med/min, CPU [s]':>24}   {'wall med/min, CPU [s]':>24}",
    ]
    libs: set[str] = set()
    versions: dict[str, set[str]] = {"GLIBC": set(), "GLIBCXX": set()}
    for name, fmu in fmus.items():
        start = time.perf_counter()
        sc = work / "sc" / fmu.name
        report = self_contained_fmu(fmu, sc)
        made = time.perf_counter() - start
        default = time_runs(host_command(exe, unpack(fmu, work / "tree" / name)), runs)
        carried = time_runs(host_command(exe, unpack(sc, work / "sctree" / name)), runs)
        cells = [f"{t.wall:.2f}/{t.wall_min:.2f}, {t.cpu:.2f}" for t in (default, carried)]
        lines.append(
            f"{fmu.stem:<18}{fmu.stat().st_size / MB:>9.2f}{sc.stat().st_size / MB:>16.1f}"
            f"{report.total / MB:>10.1f}   {cells[0]:>24}   {cells[1]:>24}   (made in {made:.0f} s)"
        )
        libs.update(report.system_libraries)
        versions["GLIBC"].add(report.glibc)
        versions["GLIBCXX"].add(report.glibcxx)
    from fmus.runtime import newest

    lines.append(f"the self-contained FMUs still need from the system: {', '.join(sorted(libs))}")
    lines.append(f"  newest symbol versions they need: {newest(versions['GLIBC'], 'GLIBC')}, "
                 f"{newest(versions['GLIBCXX'], 'GLIBCXX')}")  # fmt: skip
    import numpy

    lines.append(
        f"conditions: CPython {platform.python_version()}, numpy {numpy.__version__}, {glibc_version()}, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end, {runs} runs per cell"
    )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.startup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmus", type=Path, metavar="DIR", help="take the FMUs from DIR (default: build them)")
    parser.add_argument("--runs", type=int, default=7, help="host processes per FMU and flavour (default 7)")
    parser.add_argument("--markdown", type=Path, metavar="PAGE", help="also rewrite the 'startup' block of PAGE")
    args = parser.parse_args(argv)
    if args.markdown is not None and not args.markdown.is_file():
        print(f"error: {args.markdown}: no such file (the page whose 'startup' block to rewrite)", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory(prefix="startup_") as tmp:
        lines = measure(args.fmus, max(1, args.runs), Path(tmp))
    print("\n".join(lines))
    if args.markdown is not None:
        replace_block(args.markdown, "startup", lines)
        print(f"wrote the 'startup' block of {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
