"""The orchestrator's per-step overhead on chains of small test FMUs (prints a table; not in ``make bench``).

Chain ``signal -> gain -> gain ...`` of N test FMUs (built from ``tests/testkit/fmus``), h = 1 ms; the fmpy loop
calls ``FMU2Slave.setReal``, ``doStep`` and ``getReal`` per FMU and step and records nothing, the orchestrator
records every step into its array and checks for NaN/Inf. Run from the repository root:
``.venv/bin/python -m benchmarks.master_overhead`` (about a minute).
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestrator import Simulation, load_ssp
from tests.testkit import buildkit
from tests.testkit import sspkit as k

H = 1e-3


def chain_ssp(folder: Path, fmus: dict[str, Path], n: int) -> Path:
    elements = [k.component("signal", "Signal.fmu", [k.connector("y", "output")])]
    conns, prev = [], "signal"
    for i in range(1, n):
        elements.append(k.component(f"g{i}", "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")]))
        conns.append(k.connection(f"{prev}.y", f"g{i}.u"))
        prev = f"g{i}"
    ssd = k.ssd(k.system("root", elements, conns), stop=1.0, step=H)
    return k.write_ssp_dir(folder / f"chain{n}", ssd, {"signal": fmus["signal"], "gain": fmus["gain"]})


def fmpy_loop(fmus: dict[str, Path], n: int, steps: int, scratch: Path) -> float:
    """Seconds per step of the minimal loop."""
    slaves = []
    for i in range(n):
        path = fmus["signal" if i == 0 else "gain"]
        md = read_model_description(path)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=extract(path, scratch / f"{n}_{i}_{time.monotonic_ns()}"),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"f{i}",
        )
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        slaves.append((f, vr))
    y = [0.0]
    t0 = time.perf_counter()
    for step in range(steps):
        t = step * H
        for i, (f, vr) in enumerate(slaves):
            if i:
                f.setReal([vr["u"]], y)
            f.doStep(t, H)
            y = f.getReal([vr["y"]])
    dt = (time.perf_counter() - t0) / steps
    for f, _ in slaves:
        f.terminate()
        f.freeInstance()
    return dt


def orchestrator_run(ssp: Path, steps: int, **options) -> float:
    """Seconds per step of Simulation.run (best of 3 after a warm-up run that instantiates)."""
    with load_ssp(ssp) as system, Simulation(system) as sim:
        sim.run(stop_time=steps * H, step=H, variables=["*.y"], **options)
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            sim.run(stop_time=steps * H, step=H, variables=["*.y"], **options)
            best = min(best, (time.perf_counter() - t0) / steps)
    return best


def main(steps: int = 5000) -> None:
    logging.getLogger("orchestrator").setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory(prefix="bench_master_") as tmp:
        folder = Path(tmp)
        fmus = buildkit.build_test_fmus(folder / "fmus", ("signal", "gain"))
        print(f"{'N':>3} {'fmpy loop [us]':>15} {'cosim [us]':>11} {'ratio':>6} {'no NaN check':>13} {'+CSV':>7}")
        for n in (2, 5, 10):
            ssp = chain_ssp(folder, fmus, n)
            base = min(fmpy_loop(fmus, n, steps, folder) for _ in range(3))
            ours = orchestrator_run(ssp, steps)
            unchecked = orchestrator_run(ssp, steps, check_finite=False)
            csv = orchestrator_run(ssp, steps, output=folder / "bench.csv")
            print(
                f"{n:>3} {base * 1e6:15.1f} {ours * 1e6:11.1f} {ours / base:6.2f} {unchecked * 1e6:13.1f} "
                f"{csv * 1e6:7.1f}"
            )


if __name__ == "__main__":
    main()
