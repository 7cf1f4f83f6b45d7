"""Property: whatever bytes the SSD or the archive holds, the loader raises nothing but a CosimError."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import CosimError, load_ssp

pytestmark = pytest.mark.usefixtures("private_tmp")
# The fixtures hold an SSP folder that every example rewrites; nothing in them needs a reset per example.
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

edits = st.lists(
    st.tuples(
        st.sampled_from(["flip", "delete", "insert", "truncate"]), st.floats(0, 1), st.binary(min_size=1, max_size=8)
    ),
    min_size=1,
    max_size=4,
)


def _mutate(data: bytes, ops) -> bytes:
    for op, where, blob in ops:
        i = int(where * len(data))
        if op == "flip" and data:
            i = min(i, len(data) - 1)
            data = data[:i] + bytes([data[i] ^ blob[0]]) + data[i + 1 :]
        elif op == "delete":
            data = data[:i] + data[i + len(blob) :]
        elif op == "insert":
            data = data[:i] + blob + data[i:]
        else:
            data = data[:i]
    return data


def _load(path: Path) -> None:
    try:
        load_ssp(path).close()
    except CosimError:
        pass  # a clear error is the expected outcome for most mutations


@FUZZ
@given(ops=edits)
def test_mutated_ssd_never_escapes_the_error_family(tmp_path, test_fmus, ops):
    folder = tmp_path / "fuzz"
    if not folder.exists():
        write(tmp_path, signal_gain_ssd(), test_fmus, folder="fuzz")
    text = signal_gain_ssd().encode()
    (folder / "SystemStructure.ssd").write_bytes(_mutate(text, ops))
    _load(folder)


@FUZZ
@given(ops=edits)
def test_mutated_archive_never_escapes_the_error_family(tmp_path, test_fmus, ops):
    base = tmp_path / "base.ssp"
    if not base.exists():
        ssd = k.ssd(k.system("root", [k.component("signal", "Signal.fmu", [k.connector("y", "output")])]))
        k.zip_dir(write(tmp_path, ssd, test_fmus, ["signal"], folder="zsrc"), base)
        shutil.rmtree(tmp_path / "zsrc")
    target = tmp_path / "mutated.ssp"
    data = base.read_bytes()
    head = len(data) - 2048  # mutate the central directory and the last entries, where the structure is
    target.write_bytes(data[:head] + _mutate(data[head:], ops))
    _load(target)
