"""A ``cosim`` command in a process group of its own, and a Ctrl-C at the terminal sent to it.

Shared by the tests that interrupt a campaign or a search and check that it stops cleanly (exit 130, no traceback).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path


def as_from_a_shell() -> None:
    """In the child before exec: SIGINT as a terminal's shell gives it (default, not blocked).

    A child inherits an ignored or blocked SIGINT from the test process (whatever an earlier in-process test left),
    and Python then never raises KeyboardInterrupt; in the full suite that made the run finish with exit 0.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def start_cosim(argv: Sequence[str], cwd: Path, env: Mapping[str, str]) -> subprocess.Popen:
    """``python -m orchestrator ARGV`` in a new session (its own process group), SIGINT as from a shell."""
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator", *map(str, argv)],
        env=dict(os.environ, **env), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=as_from_a_shell,
    )  # fmt: skip


def interrupt(proc: subprocess.Popen) -> str:
    """Ctrl-C to every process of ``proc``'s group; its stderr once it ended (a second Ctrl-C after 2 s if not).

    Under the full suite's load a single SIGINT was seen to be lost now and then (the run then finished with exit
    0); a user's second Ctrl-C stops it, and the callers assert on that: a clean stop, exit 130, no traceback.
    """
    os.killpg(proc.pid, signal.SIGINT)
    try:
        return proc.communicate(timeout=2)[1]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        return proc.communicate(timeout=120)[1]
