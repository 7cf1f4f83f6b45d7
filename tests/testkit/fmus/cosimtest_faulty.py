"""Test FMU: fails on purpose at a chosen time, in a chosen way (for the master's fault handling)."""

import ctypes
import math
import os
import signal
import time

from cosimtest_faulty_lib.fmi_support import Var, log_error, register_variables
from pythonfmu import Fmi2Slave

NONE, DISCARD, RAISE, NAN, INF, RAISE_AT_INIT, HANG, BLOCK, SEGV, ABORT, EXIT, KILL, END = range(13)


class Faulty(Fmi2Slave):
    """y = u + t until t_fault; then, by mode: 1 discard, 2 raise, 3 NaN, 4 Inf (5: raise at init), 6 hang.

    Mode 6 hangs in a Python busy loop (the master can interrupt it: pythonfmu runs it in the host's interpreter);
    mode 7 blocks in one long system call, as a hung native FMU would (nothing in the process can interrupt it).
    Modes 8-11 end the whole process, as a broken native FMU can: 8 segfault, 9 abort, 10 ``os._exit(0)``,
    11 SIGKILL to itself. Mode 12 ends the simulation as FMI 2.0 allows: do_step returns False without an error
    (pythonfmu then reports fmi2Discard with fmi2Terminated true), as a counter reaching its end would.
    """

    VARIABLES = [
        Var(
            "mode",
            "parameter",
            "",
            "0 none, 1 discard, 2 raise, 3 NaN, 4 Inf, 5 raise at init, 6 hang (busy loop), 7 hang (blocked), "
            "8 segfault, 9 abort, 10 exit(0), 11 SIGKILL, 12 end the simulation",
            kind=int,
        ),
        Var("t_fault", "parameter", "s", "time of the fault"),
        Var("delay", "parameter", "s", "wall-clock sleep per step (to test interrupts)"),
        Var("u", "input", "", "input signal"),
        Var("y", "output", "", "u + t, or the fault", depends_on=()),
    ]

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = NONE
        self.t_fault = 0.5
        self.delay = 0.0
        self.u = 0.0
        self.y = 0.0
        register_variables(self, self.VARIABLES)

    def exit_initialization_mode(self):
        if self.mode == RAISE_AT_INIT:
            raise RuntimeError("deliberate failure in exit_initialization_mode")

    def do_step(self, current_time, step_size):
        if self.delay > 0.0:
            time.sleep(self.delay)
        t = current_time + step_size
        if t > self.t_fault + 1e-12:
            if self.mode == DISCARD:
                log_error(self, f"deliberate discard at t={current_time:g} (100% planned)")
                return False
            if self.mode == END:
                self.log(f"end of the test signal at t={current_time:g}")
                return False
            if self.mode == RAISE:
                raise RuntimeError(f"deliberate exception at t={current_time:g}")
            if self.mode == HANG:
                while True:  # a bug that never returns, in Python code
                    pass
            if self.mode == BLOCK:
                time.sleep(3600.0)  # one blocking call: the GIL is released, no Python code runs
            if self.mode == SEGV:
                ctypes.string_at(0)  # reads address 0: SIGSEGV
            if self.mode == ABORT:
                os.abort()
            if self.mode == EXIT:
                os._exit(0)
            if self.mode == KILL:
                os.kill(os.getpid(), signal.SIGKILL)
            if self.mode in (NAN, INF):
                self.y = math.nan if self.mode == NAN else math.inf
                return True
        self.y = self.u + t
        return True
