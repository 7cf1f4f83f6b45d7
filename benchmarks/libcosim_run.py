"""libcosim (libcosimpy, an independent C++ SSP master) running models.ssp: the same FMUs, another master.

libcosim steps fixed-step Jacobi (``docs/fmi-notes.md``), so its trajectory is compared with
``cosim run --algorithm jacobi``. Loading (``from_ssp_file``: unpacking, instantiation) and stepping
(``simulate_until``) are timed separately. Run: ``.venv/bin/python -m benchmarks.libcosim_run``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .scenario import DEFAULT_SSP, STEP, STOP_TIME


def run(ssp: Path = DEFAULT_SSP, stop_time: float = STOP_TIME, step: float = STEP, probe=("plant", "theta")):
    """``(load_s, simulate_s, value)``: wall times [s] of loading and of stepping, and ``probe`` at the end."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.FATAL)  # pythonfmu's "variability" warnings
    w0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=round(step * 1e9))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    w1 = time.perf_counter()
    if not ex.simulate_until(round(stop_time * 1e9)):
        from libcosimpy._internal import get_last_error_message

        raise RuntimeError(f"libcosim: simulate_until failed: {get_last_error_message()}")
    w2 = time.perf_counter()
    value = None
    for s in ex.slave_infos():
        if s.name.decode() == probe[0]:
            refs = {v.name.decode(): v.reference for v in ex.slave_variables(s.index)}
            value = observer.last_real_values(s.index, [refs[probe[1]]])[0]
    return w1 - w0, w2 - w1, value


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)
    parser.add_argument("--step", type=float, default=STEP)
    args = parser.parse_args(argv)
    load, sim, theta = run(args.ssp, args.stop_time, args.step)
    n = round(args.stop_time / args.step)
    print(f"libcosim: load {load:.3f} s, {n} steps in {sim:.3f} s ({sim / n * 1e6:.1f} us/step); "
          f"plant.theta at the end {theta!r}")  # fmt: skip


if __name__ == "__main__":
    main()
