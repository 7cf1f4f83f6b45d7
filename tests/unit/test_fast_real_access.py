"""fmus.fmi_support.FastRealAccess behaves exactly like pythonfmu's own get_real/set_real (values and errors).

The slaves run in-process here (no FMI): pythonfmu's ``Fmi2Slave`` methods are the reference.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pythonfmu import Fmi2Slave

from fmus.fmi_support import FastRealAccess, Var, register_variables

VARIABLES = [
    Var("a", "input", "", "a plain Real input"),
    Var("b", "input", "", "another"),
    Var("g", "parameter", "", "a Real parameter"),
    Var("y", "output", "", "a plain Real output"),
    Var("z", "output", "", "a Real output held by a property"),
    Var("n", "input", "", "an Integer", kind=int),
]


class Plain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.b, self.g, self.y, self.n = 1.0, 2.0, 3, 4.0, 5  # g: an int start value, made a float
        register_variables(self, VARIABLES)

    @property
    def z(self) -> float:
        return self.a + self.b

    def do_step(self, current_time, step_size):
        return True


class Fast(FastRealAccess, Plain):
    pass


def pair() -> tuple[Plain, Fast]:
    return Plain(instance_name="plain"), Fast(instance_name="fast")


VRS = {v.name: vr for vr, v in Plain(instance_name="index").vars.items()}
REAL = [VRS[n] for n in "abgyz"]
ANY_VR = st.sampled_from([*VRS.values(), 99])


def outcome(call, *args):
    try:
        return ("ok", call(*args))
    except Exception as exc:  # the comparison is of pythonfmu's exception type and message
        return (type(exc).__name__, str(exc).replace("'Fast'", "'Plain'"))  # messages may name the class


@settings(max_examples=200)
@given(st.lists(st.lists(ANY_VR, max_size=6), min_size=1, max_size=5))
def test_get_real_matches_pythonfmu_for_any_request_sequence(requests):
    plain, fast = pair()
    for i, vrs in enumerate(requests):
        for s in (plain, fast):
            s.a = 0.5 * i  # values change between requests: nothing is cached but the names
        assert outcome(fast.get_real, list(vrs)) == outcome(plain.get_real, list(vrs))


@settings(max_examples=200)
@given(st.lists(st.tuples(st.lists(ANY_VR, max_size=5), st.floats(-1e3, 1e3)), min_size=1, max_size=5))
def test_set_real_matches_pythonfmu_for_any_request_sequence(requests):
    plain, fast = pair()
    for vrs, x in requests:
        values = [x + j for j in range(len(vrs))]
        assert outcome(fast.set_real, list(vrs), values) == outcome(plain.set_real, list(vrs), values)
        assert fast.get_real(REAL) == plain.get_real(REAL)  # the same values stayed set, even after an error


def test_repeated_request_sees_new_values_and_returns_floats():
    _, fast = pair()
    request = [VRS["y"], VRS["a"], VRS["g"]]
    assert fast.get_real(list(request)) == [4.0, 1.0, 3.0]
    assert all(type(v) is float for v in fast.get_real(list(request)))
    fast.set_real([VRS["a"], VRS["b"]], [7.0, 8.0])
    fast.set_real([VRS["a"], VRS["b"]], [9.0, 10.0])
    fast.y = -1.0
    assert fast.get_real(list(request)) == [-1.0, 9.0, 3.0]
    assert fast.get_real([VRS["z"]]) == [19.0]  # a property goes through pythonfmu's getter


@pytest.mark.parametrize("name", ["y", "z", "n"])
def test_variables_without_a_plain_setter_are_refused_like_pythonfmu(name):
    plain, fast = pair()
    assert outcome(fast.set_real, [VRS[name]], [1.0]) == outcome(plain.set_real, [VRS[name]], [1.0])
