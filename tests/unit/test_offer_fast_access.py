"""What a slave offers the self-loading shim (``slave_common.offer_fast_access``): the layout the C side reads.

The slaves run in-process here (no FMI, no shim): the registry the shim would create is a plain dict put into
``sys`` by the test. That the shim then answers the calls is ``tests/fmu/test_fast_access.py``'s part.
"""

from __future__ import annotations

import sys
import threading
from dataclasses import dataclass, field

import pytest

from fmus import fmi3_support, fmi_support
from fmus.slave_common import SHIM_REGISTRY, Var, parameter_vars


@dataclass(frozen=True)
class Params:
    gain: float = field(default=2.0, metadata={"unit": "", "description": "a gain"})
    order: int = field(default=1, metadata={"unit": "", "description": "an Integer parameter"})


IO = [Var("u", "input", "", "a Real input"), Var("y", "output", "", "a Real output")]


def slave_class(binding):
    class Slave(binding.SlaveBase):
        COMPONENT = "test"
        PARAMS = Params
        VARIABLES = parameter_vars(Params) + IO

        def do_step(self, current_time, step_size):
            return True

    return Slave


@pytest.fixture
def registry(monkeypatch) -> dict:
    offered: dict = {}
    monkeypatch.setattr(sys, SHIM_REGISTRY, offered, raising=False)
    return offered


@pytest.mark.parametrize("binding", [fmi_support, fmi3_support], ids=["fmi2", "fmi3"])
def test_the_offer_is_the_tuple_the_shim_reads(binding, registry):
    slave = slave_class(binding)(instance_name="offer")
    attrs, names, settable, get_hooks, set_hooks, who = registry.pop(threading.get_ident())
    assert not registry and who is slave and attrs is slave.__dict__
    by_name = {v.name: vr for vr, v in slave.vars.items()}
    assert len(names) == len(settable) == max(slave.vars) + 1
    assert all(n is None or type(n) is str for n in (*names, *settable, *get_hooks, *set_hooks))
    for name in ("gain", "u", "y"):
        assert names[by_name[name]] == name and type(attrs[name]) is float
    assert names[by_name["order"]] is None, "an Integer is not a real get's"
    assert settable[by_name["u"]] == "u" and settable == tuple(
        slave._fmi_real_settable.get(vr) for vr in range(len(names))
    )
    expected = (("get_real",), ("set_real",)) if binding is fmi_support else (
        ("get_float64", "get_real"), ("set_float64", "set_real"))  # fmt: skip
    assert (get_hooks, set_hooks) == expected
    for hook in (*get_hooks, *set_hooks):
        assert hasattr(slave, hook) and hook not in attrs


def test_nothing_is_offered_without_a_shim(monkeypatch):
    monkeypatch.delattr(sys, SHIM_REGISTRY, raising=False)
    slave_class(fmi_support)(instance_name="alone")
    assert not hasattr(sys, SHIM_REGISTRY)


def test_a_class_with_its_own_get_real_offers_nothing(registry):
    class Own(slave_class(fmi_support)):
        def get_real(self, vrs):
            return [0.0] * len(vrs)

    Own(instance_name="own")
    assert registry == {}
    slave_class(fmi_support)(instance_name="plain")
    assert list(registry) == [threading.get_ident()]
