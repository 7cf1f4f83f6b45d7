"""fmus.fmi_support.guard_hook: every hook that raises pins its instance first, whatever its arity.

``do_step(self, t, h)`` gets a fixed two-argument wrapper (it runs every step), other hooks a generic one; both
must pass arguments and results through, re-raise the original exception and pin the slave, its class and its
log queue exactly once (the reference pythonfmu 0.7.0 releases twice, see ``pin_before_raise``).
"""

from __future__ import annotations

import sys

import pytest

from fmus.fmi_support import guard_hook


class Slave:
    def __init__(self):
        self.log_queue = []

    @guard_hook
    def do_step(self, current_time, step_size):
        """Step."""
        if current_time < 0.0:
            raise ValueError("negative time")
        return (current_time, step_size)

    @guard_hook
    def exit_initialization_mode(self):
        raise RuntimeError("bad parameters")

    @guard_hook
    def tick(self, a, b):  # two arguments, other names: the generic wrapper (keywords keep working)
        if a is None:
            raise TypeError("no a")
        return a + b

    @guard_hook
    def set_state(self, state, *, strict=True):
        if strict:
            raise KeyError(state)
        return state


def refcounts(s: Slave) -> tuple[int, int, int]:
    return sys.getrefcount(s), sys.getrefcount(type(s)), sys.getrefcount(s.log_queue)


def test_the_wrappers_pass_arguments_and_results_through():
    s = Slave()
    before = refcounts(s)
    assert s.do_step(1.5, 0.001) == (1.5, 0.001)
    assert s.do_step(current_time=2.0, step_size=0.5) == (2.0, 0.5)
    assert s.set_state("x", strict=False) == "x"
    assert s.tick(b=2, a=1) == 3
    assert refcounts(s) == before  # nothing pinned without an exception
    assert Slave.do_step.__name__ == "do_step" and Slave.do_step.__doc__ == "Step."


@pytest.mark.parametrize(
    ("call", "error"),
    [
        (lambda s: s.do_step(-1.0, 0.001), ValueError),
        (lambda s: s.exit_initialization_mode(), RuntimeError),
        (lambda s: s.set_state("k"), KeyError),
        (lambda s: s.tick(None, 1), TypeError),
    ],
)
def test_a_raising_hook_pins_the_instance_once_and_re_raises(call, error):
    s = Slave()
    before = refcounts(s)
    with pytest.raises(error):
        call(s)
    assert refcounts(s) == tuple(n + 1 for n in before)
