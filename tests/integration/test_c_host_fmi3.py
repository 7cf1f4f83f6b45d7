"""The FMI 3.0 editions in a non-Python host: ``c_host/fmu3_host.c`` drives each FMU's binary through the FMI
3.0 C API, loaded with ``dlopen(RTLD_NOW | RTLD_LOCAL)`` under an empty environment (``env -i``), and its
results must equal a Python (fmpy ``FMU3Slave``) run of the same FMU bit for bit.

The FMI 3.0 editions are self-loading like the 2.0 ones (``fmus/build3.py`` puts the shim's FMI 3.0 edition,
``fmus/shim/fmi3.h``, in front of pythonfmu3's binary): the shim finds libpython, the standard library and numpy.
The search itself (overrides, the system's libpython, refusals) is the same C code as for 2.0 and is tested
there (``test_c_host.py``); here: every FMU's run, the FMU state from C, the version query without Python,
and that pythonfmu3's own binary alone does not load in such a host.

Every case runs 1000 steps of 1 ms from t = 0 s (pythonfmu3 0.3.4 drops the start time: ``docs/fmi3.md``).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave

from fmus.build import FMUS

HERE = Path(__file__).resolve().parent
HOST_SOURCE = HERE / "c_host" / "fmu3_host.c"
BINARY_DIR = "binaries/x86_64-linux"

H = 1e-3  # communication step, s
STEPS = 1000
SAVE_STEP = 500

# Input amplitudes by unit (as in test_c_host.py): well away from trim, inside the envelope for 1 s.
AMPLITUDE = {"N.m": 1e5, "rad": 0.05, "rad/s": 0.1, "rad/s2": 0.5, "1/s2": 0.5, "N": 1e3, "m/s": 1.0, "m": 10.0}
WEIGHTS = (1.0, -0.7, 0.5, -0.3)

# The command FMU has no inputs and its commands start at 2 s: move them into the 1 s run (Float64 parameters).
COMMAND_PARAMS = {"phi_t_on": 0.2, "phi_t_off": 0.7, "phi_wn": 8.0, "theta_t_on": 0.3, "theta_t_off": 0.6}

CRASH_MARKERS = ("free()", "Segmentation", "corrupted", "double free", "Fatal Python error", "Aborted")

Schedule = tuple[tuple[float, float], ...]  # (t_from, value), increasing t_from; 0 before the first


@dataclass(frozen=True)
class Case:
    fmu: str
    inputs: Mapping[int, Schedule] = field(default_factory=dict)
    params: Mapping[int, float] = field(default_factory=dict)


@pytest.fixture(scope="module")
def fmu3_host(tmp_path_factory) -> Path:
    """The FMI 3.0 C host, compiled with gcc against fmpy's FMI 3.0 headers."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: this test compiles tests/integration/c_host/fmu3_host.c")
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path_factory.mktemp("c_host3") / "fmu3_host"
    cmd = [gcc, "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(headers), "-o", str(exe)]
    done = subprocess.run([*cmd, str(HOST_SOURCE), "-ldl"], capture_output=True, text=True)
    assert done.returncode == 0, f"gcc failed:\n{done.stderr}"
    return exe


@pytest.fixture(scope="module")
def extracted3(build_fmu3, tmp_path_factory):
    """``extracted3(name) -> (folder, model description)`` of the FMU's FMI 3.0 edition, once per module."""
    cache: dict[str, tuple[Path, object]] = {}

    def _extract(name: str):
        if name not in cache:
            fmu = build_fmu3(name)
            folder = tmp_path_factory.mktemp(f"{name}_fmu3")
            with zipfile.ZipFile(fmu) as z:
                z.extractall(folder)
            cache[name] = (folder, read_model_description(str(fmu)))
        return cache[name]

    return _extract


def float_vars(md, causality: str) -> list:
    return [v for v in md.modelVariables if v.causality == causality and v.type == "Float64"]


def make_case(fmu: str, md) -> Case:
    """Doublets on every Float64 input (+A from 0.1 s, -A from 0.3 s, back from 0.5 s; switches between
    communication points); the command FMU: parameters that put its commands into the run."""
    if fmu == "command":
        by_name = {v.name: v.valueReference for v in float_vars(md, "parameter")}
        return Case(fmu, {}, {by_name[n]: x for n, x in COMMAND_PARAMS.items()})
    inputs = {}
    for i, v in enumerate(float_vars(md, "input")):
        s = float(v.start) if v.start is not None else 0.0
        a = AMPLITUDE.get(v.unit or "", 0.1) * WEIGHTS[i % len(WEIGHTS)]
        inputs[v.valueReference] = ((-math.inf, s), (0.1005, s + a), (0.3005, s - a), (0.5005, s))
    return Case(fmu, inputs)


def schedule_value(schedule: Schedule, t: float) -> float:
    """Same rule as fmu3_host.c's input_value."""
    value = 0.0
    for t_from, v in schedule:
        if t_from > t:
            break
        value = v
    return value


def host_command(exe: Path, folder: Path, md, case: Case, extra: tuple[str, ...] = ()) -> list[str]:
    outputs = [v.valueReference for v in float_vars(md, "output")]
    cmd = [str(exe), str(folder), "--name", case.fmu, "--token", md.guid, "--step", repr(H), "--steps", str(STEPS)]
    cmd += ["--output", ",".join(map(str, outputs))]
    for vr, schedule in case.inputs.items():
        cmd += ["--input", f"{vr}=" + ",".join(f"{v!r}@{max(t, -1e300)!r}" for t, v in schedule)]
    cmd += [a for vr, v in case.params.items() for a in ("--param", f"{vr}={v!r}")]
    return cmd + list(extra)


def run_host(cmd: list[str]) -> subprocess.CompletedProcess:
    """The host under ``env -i``: no PATH, no PYTHONPATH, no LD_LIBRARY_PATH."""
    return subprocess.run(cmd, capture_output=True, text=True, env={}, timeout=120)


def assert_clean_exit(run: subprocess.CompletedProcess, what: str) -> None:
    crash = [m for m in CRASH_MARKERS if m in run.stderr]
    assert run.returncode == 0 and not crash, f"{what}: exit {run.returncode}, {crash}:\n{run.stderr[-3000:]}"


def table(stdout: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split(",")] for line in stdout.strip().splitlines()[1:]])


def run_fmpy(folder: Path, md, case: Case) -> np.ndarray:
    """The same call sequence as fmu3_host.c, through fmpy's FMU3Slave in this process."""
    outputs = [v.valueReference for v in float_vars(md, "output")]
    in_vrs = list(case.inputs)
    slave = FMU3Slave(
        guid=md.guid,
        unzipDirectory=str(folder),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=case.fmu,
    )
    slave.instantiate()

    def set_inputs(t: float) -> None:
        if in_vrs:
            slave.setFloat64(in_vrs, [schedule_value(case.inputs[vr], t) for vr in in_vrs])

    if case.params:
        slave.setFloat64(list(case.params), list(case.params.values()))
    slave.enterInitializationMode(startTime=0.0, stopTime=STEPS * H)
    set_inputs(0.0)
    slave.exitInitializationMode()
    rows = [[0.0, *slave.getFloat64(outputs)]]
    for k in range(STEPS):
        t, t_next = k * H, (k + 1) * H
        set_inputs(t)
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
        rows.append([t_next, *slave.getFloat64(outputs)])
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


@pytest.mark.parametrize("fmu", list(FMUS))
def test_fmi3_host_run_equals_fmpy_bit_for_bit(fmu, fmu3_host, extracted3):
    """Same binary, same inputs: the C host's outputs (printed with 17 digits, parsed back) have the bit
    patterns of fmpy's."""
    folder, md = extracted3(fmu)
    case = make_case(fmu, md)
    run = run_host(host_command(fmu3_host, folder, md, case))
    assert_clean_exit(run, fmu)
    header = run.stdout.splitlines()[0].split(",")
    assert header == ["time"] + [str(v.valueReference) for v in float_vars(md, "output")]
    host, expected = table(run.stdout), run_fmpy(folder, md, case)
    assert host.shape == expected.shape == (STEPS + 1, len(header))
    assert np.all(np.isfinite(host)), f"{fmu}: non-finite outputs in the host run"
    assert np.ptp(host[:, 1:], axis=0).max() > 0, f"{fmu}: every output constant; the comparison would be weak"
    differ = np.argwhere(host.view(np.uint64) != expected.view(np.uint64))
    assert differ.size == 0, f"{fmu}: C host differs from fmpy at (row, column) {differ[:5].tolist()}"


@pytest.mark.parametrize("fmu", ["plant", "command"])
def test_fmi3_fmu_state_round_trip_from_c(fmu, fmu3_host, extracted3):
    """fmi3GetFMUState at 0.5 s, run to 1 s, fmi3SetFMUState, rerun; then through serialization: the host
    requires bit-identical outputs (exit 3 otherwise)."""
    folder, md = extracted3(fmu)
    run = run_host(host_command(fmu3_host, folder, md, make_case(fmu, md), ("--state-check", str(SAVE_STEP))))
    assert run.returncode != 3, f"{fmu}: restored FMU state does not reproduce the run:\n{run.stderr[-2000:]}"
    assert_clean_exit(run, f"{fmu} --state-check")
    assert run.stderr.count("identical") == 2, run.stderr


def test_fmi3_version_query_needs_no_python(fmu3_host, extracted3):
    """fmi3GetVersion is answered by the shim: no libpython enters the process."""
    folder, _ = extracted3("eso")
    run = run_host([str(fmu3_host), "--query", str(folder)])
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["fmi3GetVersion=3.0", "libpython in process=no"]


def test_pythonfmu3_binary_alone_cannot_load_in_a_plain_host(fmu3_host, extracted3):
    """The reason for the shim: pythonfmu3's binary leaves the Py_* symbols to the host process."""
    folder, md = extracted3("eso")
    original = folder / BINARY_DIR / "pythonfmu" / f"{md.coSimulation.modelIdentifier}.so"
    assert original.is_file(), "the FMI 3.0 edition is not in the self-loading layout"
    run = run_host([str(fmu3_host), "--query", "--binary", str(original), str(folder)])
    assert run.returncode == 1 and "undefined symbol" in run.stderr, run.stderr
