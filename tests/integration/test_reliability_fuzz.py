"""Fuzzing the loader with mutations of models.ssp's own files (ssp/SystemStructure.ssd and ssp/resources/*.ssv).

Property: whatever the mutation, loading (and the planning a run does before it instantiates anything: time
grid, stepping order, recorded variables) either succeeds or raises a :class:`~orchestrator.CosimError`, each
of whose problems is one line; never another exception, never a file left in the temporary folder. The
mutations know XML: elements deleted, duplicated or renamed, attributes dropped, renamed, swapped or set to
garbage, numbers perturbed; a few byte-level edits (flips, truncation) on top.

The suite runs a few hundred derandomized examples (deterministic in CI); ``make fuzz`` sets
``COSIM_FUZZ_EXAMPLES`` (e.g. 5000) and explores randomly.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lxml import etree

from fmus.build import FMUS
from orchestrator import CosimError, ValidationError, load_ssp
from orchestrator.order import gauss_seidel_order
from orchestrator.plan import select_variables
from orchestrator.stepping import make_grid

pytestmark = pytest.mark.usefixtures("private_tmp")

SSP_SOURCE = Path(__file__).resolve().parents[2] / "ssp"
SSV_FILES = sorted(p.name for p in (SSP_SOURCE / "resources").glob("*.ssv"))
SCENARIOS = ("nominal", "uncertain_plus", "uncertain_minus")  # not bound by the SSD: loaded by name
_EXAMPLES = int(os.environ.get("COSIM_FUZZ_EXAMPLES", "0"))


def fuzz_settings(n: int):
    """``n`` derandomized examples, or ``COSIM_FUZZ_EXAMPLES`` random ones (``make fuzz``)."""
    return settings(
        max_examples=_EXAMPLES or n,
        derandomize=not _EXAMPLES,
        database=None,
        deadline=None,
        print_blob=True,
        # the SSP copy is module-scoped and restored after every example; private_tmp only checks at the end
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )


@pytest.fixture(scope="module")
def models_dir(build_fmu, tmp_path_factory) -> Path:
    """A directory SSP: the committed ssp/ folder plus the four FMUs built from this checkout."""
    folder = tmp_path_factory.mktemp("models_fuzz") / "models"
    shutil.copytree(SSP_SOURCE, folder)
    for name in FMUS:
        fmu = build_fmu(name)
        shutil.copy2(fmu, folder / "resources" / fmu.name)
    return folder


# ------------------------------------------------------------------------------------------ mutations

GARBAGE = st.one_of(
    st.sampled_from(
        [
            "",
            " ",
            "nan",
            "NaN",
            "inf",
            "-inf",
            "1e999",
            "-1e999",
            "0",
            "-0",
            "-1",
            "1e-320",
            "1,5",
            "0x10",
            "true",
            "false",
            "2",
            "9" * 400,
            "abc",
            "a.b.c",
            "resources/../../../etc/passwd",
            "/etc/passwd",
            "file:///etc/passwd",
            "http://example.invalid/x.fmu",
            "resources/Missing.fmu",
            "resources/nominal.ssv",
            "application/x-ssp-package",
            "ModelExchange",
            "input",
            "output",
            "parameter",
            "closed_loop",
            "controller",
            "plant.theta",
            "ä€𝔘",
        ]
    ),
    st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
)

TREE_OPS = ("delete", "duplicate", "rename_tag", "drop_attr", "rename_attr", "set_attr", "swap_attr", "perturb")
tree_op = st.tuples(st.sampled_from(TREE_OPS), st.integers(0, 10**6), st.integers(0, 10**6), GARBAGE)
byte_op = st.tuples(
    st.sampled_from(["flip", "insert", "delete", "truncate"]), st.floats(0, 1), st.binary(min_size=1, max_size=8)
)
mutations = st.tuples(st.lists(tree_op, min_size=1, max_size=4), st.lists(byte_op, max_size=1))


def _elements(root) -> list:
    return list(root.iter(etree.Element))


def _set(el, key: str, value: str) -> None:
    try:
        el.set(key, value)
    except ValueError:  # lxml refuses strings XML cannot hold; such bytes are the byte ops' business
        pass


def _perturbed(value: str, j: int) -> str:
    try:
        x = float(value)
    except ValueError:
        return value + "0"
    factors = (-1.0, 0.0, 1e-9, 1.0 + 1e-12, 3.0, 1e300, math.nan)
    y = x * factors[j % len(factors)]
    return str(int(y)) if value.lstrip("-").isdigit() and math.isfinite(y) else repr(y)


def _apply_tree_op(root, op: str, i: int, j: int, text: str) -> None:
    els = _elements(root)
    el = els[i % len(els)]
    attrs = sorted(el.attrib.keys())
    if op in ("delete", "duplicate") and el is not root:
        parent = el.getparent()
        if op == "delete":
            parent.remove(el)
        else:
            parent.insert(parent.index(el) + 1, etree.fromstring(etree.tostring(el)))
    elif op == "rename_tag":
        tags = sorted({e.tag for e in els})
        ns = etree.QName(el).namespace
        el.tag = tags[j % len(tags)] if j % 3 else etree.QName(ns, "Bogus").text
    elif op == "drop_attr" and attrs:
        del el.attrib[attrs[j % len(attrs)]]
    elif op == "rename_attr" and attrs:
        names = sorted({k for e in els for k in e.attrib.keys()})
        old = attrs[j % len(attrs)]
        value = el.attrib.pop(old)
        _set(el, names[(i + j) % len(names)] if j % 3 else "bogus", value)
    elif op == "set_attr":
        names = attrs or sorted({k for e in els for k in e.attrib.keys()})
        _set(el, names[j % len(names)], text)
    elif op == "swap_attr":
        pairs = [(e, k) for e in els for k in sorted(e.attrib.keys())]
        (e1, k1), (e2, k2) = pairs[i % len(pairs)], pairs[j % len(pairs)]
        v1, v2 = e1.get(k1), e2.get(k2)
        e1.set(k1, v2)
        e2.set(k2, v1)
    elif op == "perturb":
        numeric = [(e, k) for e in els for k, v in sorted(e.attrib.items()) if _is_number(v)]
        if numeric:
            e, k = numeric[i % len(numeric)]
            e.set(k, _perturbed(e.get(k), j))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _apply_byte_op(data: bytes, op: str, where: float, blob: bytes) -> bytes:
    i = int(where * len(data))
    if op == "flip" and data:
        i = min(i, len(data) - 1)
        return data[:i] + bytes([data[i] ^ blob[0]]) + data[i + 1 :]
    if op == "delete":
        return data[:i] + data[i + len(blob) :]
    if op == "insert":
        return data[:i] + blob + data[i:]
    return data[:i]


def mutate(original: bytes, ops) -> bytes:
    tree_ops, byte_ops = ops
    root = etree.fromstring(original)
    for op in tree_ops:
        _apply_tree_op(root, *op)
    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    for op in byte_ops:
        data = _apply_byte_op(data, *op)
    return data


# ----------------------------------------------------------------------------------------- the property


def load_and_plan(folder: Path, parameter_sets=(), params=None) -> str:
    """Load like ``cosim run`` and plan the run (no FMU instantiated); "ok" or the CosimError's message.

    Fails the test on any other exception (the property) and on an error that is not one line per problem.
    """
    try:
        with load_ssp(folder, parameter_sets=list(parameter_sets), params=params) as system:
            exp = system.experiment
            if exp.stop is not None and exp.step is not None:
                make_grid(exp.start or 0.0, exp.stop, exp.step, None)
            gauss_seidel_order(system.components, system.links)
            select_variables(system, None)
            system.resolve_parameters([])
    # .strip(): libxml2 ends a few messages with a newline ("Char 0x0 out of allowed range\n", found by
    # `make fuzz`), which xmlsafe passes on; a trailing blank line, not a second line of text
    except ValidationError as exc:
        assert exc.problems and all("\n" not in p.strip() for p in exc.problems), exc.problems
        return str(exc)
    except CosimError as exc:
        assert "\n" not in str(exc).strip(), str(exc)
        return str(exc)
    return "ok"


def _rewrite(path: Path, data: bytes, folder: Path, **load) -> str:
    original = path.read_bytes()
    path.write_bytes(data)
    try:
        return load_and_plan(folder, **load)
    finally:
        path.write_bytes(original)


def test_the_unmutated_files_load(models_dir):
    """Without this the property below would hold trivially (every example an error)."""
    assert load_and_plan(models_dir) == "ok"
    for name in SCENARIOS:
        assert load_and_plan(models_dir, parameter_sets=[("scenario", name)]) == "ok"


def test_an_identity_round_trip_of_the_mutator_still_loads(models_dir):
    ssd = models_dir / "SystemStructure.ssd"
    same = etree.tostring(etree.fromstring(ssd.read_bytes()), xml_declaration=True, encoding="UTF-8")
    assert _rewrite(ssd, same, models_dir) == "ok"  # the serializer itself breaks nothing


@fuzz_settings(150)
@given(ops=mutations)
def test_mutated_models_ssd_loads_or_gives_a_clear_error(models_dir, ops):
    ssd = models_dir / "SystemStructure.ssd"
    _rewrite(ssd, mutate(ssd.read_bytes(), ops), models_dir)


@fuzz_settings(120)
@given(name=st.sampled_from(SSV_FILES), ops=mutations)
def test_mutated_models_ssv_loads_or_gives_a_clear_error(models_dir, name, ops):
    path = models_dir / "resources" / name
    stem = name.removesuffix(".ssv")
    sets = [("scenario", stem)] if stem in SCENARIOS else []
    _rewrite(path, mutate(path.read_bytes(), ops), models_dir, parameter_sets=sets)


PARAM_NAMES = [
    "controller.beta",
    "controller.h",
    "controller.use_eso",
    "controller.law",
    "eso.alpha2",
    "plant.k_I",
    "plant.theta",
    "command.phi_t_on",
    "nothing.x",
    "controller",
    "",
]


@fuzz_settings(60)
@given(
    name=st.sampled_from(PARAM_NAMES),
    value=GARBAGE,
    sep=st.sampled_from(["=", "==", " = ", ""]),
)
def test_any_param_text_loads_or_gives_a_clear_error(models_dir, name, value, sep):
    """``--param`` strings as a user may type them."""
    load_and_plan(models_dir, params=[f"{name}{sep}{value}"])
