"""The orchestrator's per-step overhead on chains of small test FMUs (the orchestrator helper's benchmark).

A thin entry point to ``tests/integration/fmus/bench_master.py`` (kept there, next to the test FMUs it builds):
chain ``signal -> gain -> ...`` of N pythonfmu FMUs, the orchestrator against a minimal hand-written fmpy loop.
Run: ``.venv/bin/python -m benchmarks.master_overhead`` (about a minute; not part of ``make bench``).
"""

from __future__ import annotations

import runpy

from .scenario import REPO

if __name__ == "__main__":
    runpy.run_path(str(REPO / "tests" / "integration" / "fmus" / "bench_master.py"), run_name="__main__")
