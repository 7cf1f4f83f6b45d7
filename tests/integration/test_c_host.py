"""The FMUs in a non-Python host: a small C program (``c_host/fmu_host.c``) drives each FMU's binary through
the FMI 2.0 C API, loading it with ``dlopen(RTLD_NOW | RTLD_LOCAL)`` as the standard's compliance checker does,
and its results must match a Python (fmpy) run of the same FMU bit for bit.

The host is compiled by the test with gcc. It knows nothing about Python, and it runs with an empty
environment (``env -i``: no ``LD_PRELOAD``, no ``PYTHONPATH``, no ``PATH``): the FMUs are self-loading
(``fmus/selfload.py``), their shim finds libpython, the standard library and numpy itself. Also checked: a
``PATH`` that leads to another Python first (Debian's ``/usr/bin/python3``), the override variables, the
system's libpython instead of the build interpreter's, an in-process Python of the wrong version, no usable
Python at all, every FMU and a user's FMU fixed by ``cosim fmu fix`` in one process.

Every case runs 1000 steps of 1 ms. Inputs are piecewise constant in time, the same rule in C and in Python
(value ``v_i`` from time ``t_i`` on; switching times lie between communication points).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import struct
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus.build import FMUS

HERE = Path(__file__).resolve().parent
HOST_SOURCE = HERE / "c_host" / "fmu_host.c"
DOC = HERE.parents[1] / "docs" / "other-tools.md"

H = 1e-3  # communication step, s
STEPS = 1000
SAVE_STEP = 500  # --state-check: save after 0.5 s

# Input amplitudes by unit: large enough to move each FMU well away from its trim, small enough to stay in
# the aircraft's flight envelope for 1 s (1e5 N.m is a strong but sane pitch moment for the BWB).
AMPLITUDE = {
    "N.m": 1e5,
    "rad": 0.05,
    "rad/s": 0.1,
    "rad/s2": 0.5,
    "1/s2": 0.5,
    "N": 1e3,
    "m/s": 1.0,
    "m": 10.0,
}
WEIGHTS = (1.0, -0.7, 0.5, -0.3)  # different magnitude and sign per input, so that swapped inputs show

# "Same binary, same math": the host and fmpy execute the same machine code on the same inputs, so the
# results are bit-identical in practice; 1e-12 relative leaves room only for a libm differing per process.
RTOL = 1e-12

# What a crash at unload prints (glibc heap checks, the kernel's signal, Python's fatal handler).
CRASH_MARKERS = ("free()", "Segmentation", "corrupted", "double free", "Fatal Python error", "Aborted")

Schedule = tuple[tuple[float, float], ...]  # (t_from, value) pairs, increasing t_from; 0 before the first


@dataclass(frozen=True)
class Case:
    """One host run: which FMU, Real inputs by value reference, Real parameters by value reference."""

    name: str
    fmu: str
    inputs: Mapping[int, Schedule] = field(default_factory=dict)
    params: Mapping[int, float] = field(default_factory=dict)


@dataclass(frozen=True)
class HostRun:
    returncode: int
    stdout: str
    stderr: str

    def table(self) -> np.ndarray:
        """The CSV as an array (rows: t0 and after each step; columns: time, outputs)."""
        lines = self.stdout.strip().splitlines()
        return np.array([[float(x) for x in line.split(",")] for line in lines[1:]])


# ----------------------------------------------------------------------------------------- environment

OTHER_PYTHON = Path("/usr/bin/python3")  # a Python the FMUs were not built with (Debian's, on the test machine)
SYSTEM_LIBPYTHON = Path(f"/usr/lib/x86_64-linux-gnu/libpython{sys.version_info[0]}.{sys.version_info[1]}.so.1.0")


def libpython_path() -> Path:
    """The shared libpython of the interpreter running the tests (the one that builds the FMUs)."""
    libdir, name = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    path = Path(libdir or "", name or "")
    if not (name or "").endswith(".so") or not path.is_file():
        pytest.fail(
            f"{sys.executable} has no shared libpython (LDLIBRARY={name!r} in {libdir!r}): a foreign host "
            "cannot run pythonfmu FMUs built with it; use a Python built with --enable-shared"
        )
    return path


def plain_env(**extra: str) -> dict[str, str]:
    """The environment of a plain host process: nothing at all (``env -i``), plus ``extra``."""
    return dict(extra)


def other_python_first() -> dict[str, str]:
    """``PATH`` leading to another Python first: a bare ``Py_Initialize`` would take its standard library."""
    if not OTHER_PYTHON.is_file() or OTHER_PYTHON.resolve().parent == Path(sys.base_prefix, "bin").resolve():
        pytest.skip(f"{OTHER_PYTHON}: no Python other than the build's on this machine")
    return plain_env(PATH=f"{OTHER_PYTHON.parent}:/bin")


@pytest.fixture(scope="module")
def fmu_host(tmp_path_factory) -> Path:
    """The C host, compiled with gcc against fmpy's FMI 2.0 headers."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: the C host test compiles tests/integration/c_host/fmu_host.c")
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path_factory.mktemp("c_host") / "fmu_host"
    cmd = [
        gcc,
        "-std=c99",
        "-O2",
        "-Wall",
        "-Wextra",
        "-I",
        str(headers),
        "-o",
        str(exe),
        str(HOST_SOURCE),
        "-ldl",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, f"gcc failed:\n{done.stderr}"
    return exe


@pytest.fixture(scope="module")
def extracted(build_fmu, fixed_user_fmu, tmp_path_factory):
    """``extracted(name) -> (folder, model description)`` of the built FMU (``"user"``: the user's PID FMU after
    ``cosim fmu fix``), extracted once per module."""
    cache: dict[str, tuple[Path, object]] = {}

    def _extract(name: str):
        if name not in cache:
            fmu = fixed_user_fmu if name == "user" else build_fmu(name)
            folder = tmp_path_factory.mktemp(f"{name}_fmu")
            with zipfile.ZipFile(fmu) as z:
                z.extractall(folder)
            cache[name] = (folder, read_model_description(str(fmu)))
        return cache[name]

    return _extract


# ------------------------------------------------------------------------------------------------ cases


def real_vars(md, causality: str) -> list:
    return [v for v in md.modelVariables if v.causality == causality and v.type == "Real"]


def start_of(var) -> float:
    return float(var.start) if var.start is not None else 0.0


def amplitude(var, i: int) -> float:
    return AMPLITUDE.get(var.unit or "", 0.1) * WEIGHTS[i % len(WEIGHTS)]


def constant_inputs(md) -> dict[int, Schedule]:
    """Every Real input held at start + amplitude from t = 0."""
    return {
        v.valueReference: ((-math.inf, start_of(v) + amplitude(v, i)),) for i, v in enumerate(real_vars(md, "input"))
    }


def doublet_inputs(md) -> dict[int, Schedule]:
    """Every Real input: +A from 0.1 s, -A from 0.3 s, back to start from 0.5 s (switches between steps)."""
    out = {}
    for i, v in enumerate(real_vars(md, "input")):
        s, a = start_of(v), amplitude(v, i)
        out[v.valueReference] = ((-math.inf, s), (0.1005, s + a), (0.3005, s - a), (0.5005, s))
    return out


def zero_moment_inputs(md) -> dict[int, Schedule]:
    """Moment commands (N.m inputs) explicitly zero; any other input left at its start value."""
    return {v.valueReference: ((-math.inf, 0.0),) for v in real_vars(md, "input") if v.unit == "N.m"}


def mass_parameter(md) -> dict[int, float]:
    """A 2 % heavier aircraft, to exercise --param (no parameter with unit kg: nothing set)."""
    for v in real_vars(md, "parameter"):
        if v.unit == "kg" and start_of(v) > 0:
            return {v.valueReference: start_of(v) * 1.02}
    return {}


# The command FMU has no inputs and its default commands start at 2 s: move them into the 1 s run, through the
# prefilters (hidden state), with Real parameters only (fmu_host sets Reals).
COMMAND_PARAMS = {
    "phi_t_on": 0.2,
    "phi_t_off": 0.7,
    "phi_wn": 8.0,
    "theta_t_on": 0.3,
    "theta_t_off": 0.6,
    "theta_wn": 5.0,
    "theta_zeta": 0.7,
}


def real_params_by_name(md, values: Mapping[str, float]) -> dict[int, float]:
    by_name = {v.name: v for v in real_vars(md, "parameter")}
    missing = sorted(set(values) - set(by_name))
    assert not missing, f"{md.modelName}: no Real parameters {missing}"
    return {by_name[n].valueReference: float(x) for n, x in values.items()}


def make_case(name: str, md) -> Case:
    if name == "plant-zero-moments":
        return Case(name, "plant", zero_moment_inputs(md), mass_parameter(md))
    if name == "plant-moment-doublets":
        return Case(name, "plant", doublet_inputs(md), mass_parameter(md))
    if name == "controller-doublets":  # memoryless law: constant inputs would give constant outputs
        return Case(name, "controller", doublet_inputs(md))
    if name == "command-prefiltered":
        return Case(name, "command", {}, real_params_by_name(md, COMMAND_PARAMS))
    if name == "user-pid":  # set point steps, a measurement that follows late; saturates at u_max = 10
        vr = {v.name: v.valueReference for v in real_vars(md, "input")}
        return Case(name, "user", {vr["r"]: ((0.1005, 1.0), (0.6005, -6.0)), vr["y"]: ((0.3005, 0.4),)})
    fmu = name.split("-")[0]
    if name.endswith("-doublets"):
        return Case(name, fmu, doublet_inputs(md))
    return Case(name, fmu, constant_inputs(md))


# One case per FMU (the one the state, heap and PATH checks rerun); any FMU added to FMUS gets doublets.
STATE_CASES = {
    "plant": "plant-moment-doublets",
    "controller": "controller-doublets",
    "eso": "eso-constant",
    "command": "command-prefiltered",
}
STATE_CASES = {name: STATE_CASES.get(name, f"{name}-doublets") for name in FMUS}
CASES = ["plant-zero-moments", *STATE_CASES.values(), "user-pid"]
ALL_FMUS = [*FMUS, "user"]


def schedule_value(schedule: Schedule, t: float) -> float:
    """Same rule as fmu_host.c's input_value."""
    value = 0.0
    for t_from, v in schedule:
        if t_from > t:
            break
        value = v
    return value


def host_arg(vr: int, schedule: Schedule) -> str:
    """fmu_host's --input: ``VR=VALUE`` (constant) or ``VR=V1@T1,V2@T2,...`` (-inf written as -1e300)."""
    if len(schedule) == 1 and schedule[0][0] == -math.inf:
        return f"{vr}={schedule[0][1]!r}"
    return f"{vr}=" + ",".join(f"{v!r}@{max(t, -1e300)!r}" for t, v in schedule)


# ------------------------------------------------------------------------------------------------ runs


def host_command(exe: Path, folder: Path, md, case: Case, extra: tuple[str, ...] = ()) -> list[str]:
    outputs = [v.valueReference for v in real_vars(md, "output")]
    cmd = [
        str(exe),
        str(folder),
        "--name",
        case.name,
        "--guid",
        md.guid,
        "--step",
        repr(H),
        "--steps",
        str(STEPS),
        "--output",
        ",".join(map(str, outputs)),
    ]
    cmd += [a for vr, s in case.inputs.items() for a in ("--input", host_arg(vr, s))]
    cmd += [a for vr, v in case.params.items() for a in ("--param", f"{vr}={v!r}")]
    return cmd + list(extra)


def run_host(cmd: list[str], env: dict[str, str]) -> HostRun:
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    return HostRun(done.returncode, done.stdout, done.stderr)


def assert_clean_exit(run: HostRun, what: str) -> None:
    crash = [m for m in CRASH_MARKERS if m in run.stderr]
    clean = run.returncode == 0 and not crash
    assert clean, (
        f"{what}: fmu_host exited with {run.returncode} (negative: killed by signal), crash markers {crash}; "
        f"stderr:\n{run.stderr[-3000:]}"
    )


def run_fmpy(folder: Path, md, case: Case) -> np.ndarray:
    """The same call sequence as fmu_host.c, through fmpy's FMU2Slave in this process."""
    outputs = [v.valueReference for v in real_vars(md, "output")]
    in_vrs = list(case.inputs)
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(folder),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=case.name,
    )
    slave.instantiate()

    def set_inputs(t: float) -> None:
        if in_vrs:
            slave.setReal(in_vrs, [schedule_value(case.inputs[vr], t) for vr in in_vrs])

    # No try/finally: after a failed call (fmi2Fatal) FMI 2.0 forbids fmi2FreeInstance, and pythonfmu 0.7.0
    # would release the slave's Python objects a second time; the failed instance is left allocated.
    if case.params:
        slave.setReal(list(case.params), list(case.params.values()))
    slave.setupExperiment(startTime=0.0, stopTime=STEPS * H)
    slave.enterInitializationMode()
    set_inputs(0.0)
    slave.exitInitializationMode()
    rows = [[0.0, *slave.getReal(outputs)]]
    for k in range(STEPS):
        t, t_next = k * H, (k + 1) * H
        set_inputs(t)
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
        rows.append([t_next, *slave.getReal(outputs)])
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


@pytest.fixture(scope="module")
def host_runs(fmu_host, extracted):
    """``host_runs(case_name) -> HostRun`` under ``env -i``, cached: several tests read the same run."""
    cache: dict[str, HostRun] = {}

    def _run(name: str) -> HostRun:
        if name not in cache:
            folder, md = extracted(name.split("-")[0])
            cache[name] = run_host(host_command(fmu_host, folder, md, make_case(name, md)), plain_env())
        return cache[name]

    return _run


def case_of(fmu: str) -> str:
    return "user-pid" if fmu == "user" else STATE_CASES[fmu]


def copy_with_config(folder: Path, dest: Path, **settings: str) -> Path:
    """A copy of the extracted FMU whose selfload.cfg has ``settings`` (key=value) replaced."""
    shutil.copytree(folder, dest)
    cfg = dest / "binaries" / "linux64" / "pythonfmu" / "selfload.cfg"
    lines = cfg.read_text().splitlines()
    lines = [f"{k}={settings[k]}" if (k := line.partition("=")[0]) in settings else line for line in lines]
    cfg.write_text("\n".join(lines) + "\n")
    return dest


# ----------------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("name", CASES)
def test_host_run_matches_fmpy(name, host_runs, extracted):
    folder, md = extracted(name.split("-")[0])
    run = host_runs(name)
    assert_clean_exit(run, name)
    header = run.stdout.splitlines()[0].split(",")
    assert header == ["time"] + [str(v.valueReference) for v in real_vars(md, "output")]
    host = run.table()
    expected = run_fmpy(folder, md, make_case(name, md))
    assert host.shape == expected.shape == (STEPS + 1, len(header))
    assert np.all(np.isfinite(host)), f"{name}: non-finite outputs in the host run"
    assert np.ptp(host[:, 1:], axis=0).max() > 0, f"{name}: every output constant; the comparison would be weak"
    np.testing.assert_allclose(host, expected, rtol=RTOL, atol=0, err_msg=f"{name}: C host differs from fmpy")


def test_plant_moment_doublets_move_the_aircraft(host_runs):
    """The doublet case is not a second zero-input run: the moments reach the dynamics (same parameters in
    both cases, so only the inputs differ; 1e-6 is far above rounding, far below the response to 1e5 N.m)."""
    zero, doublet = host_runs("plant-zero-moments").table(), host_runs("plant-moment-doublets").table()
    assert zero.shape == doublet.shape
    changed = np.abs(doublet[:, 1:] - zero[:, 1:]).max(axis=0)
    assert changed.max() > 1e-6, "the plant's outputs do not react to its inputs in the C host"


@pytest.mark.parametrize("fmu", ALL_FMUS)
def test_path_leading_to_another_python_gives_the_same_run(fmu, fmu_host, extracted, host_runs):
    """With ``/usr/bin`` (Debian's python3, another installation) first on PATH, a bare ``Py_Initialize`` ran
    that installation's standard library under the build's libpython (``No module named 'math'``); the shim
    sets the home and an absolute program name, so PATH plays no part."""
    folder, md = extracted(fmu)
    run = run_host(host_command(fmu_host, folder, md, make_case(case_of(fmu), md)), other_python_first())
    assert_clean_exit(run, f"{fmu} with PATH={OTHER_PYTHON.parent} first")
    np.testing.assert_array_equal(run.table(), host_runs(case_of(fmu)).table())


def test_every_fmu_and_a_user_fmu_in_one_process(fmu_host, extracted, host_runs, tmp_path):
    """All FMUs (and the fixed user FMU, which imports numpy too) loaded, instantiated and stepped in lockstep
    in one process under ``env -i``: the first shim starts Python, the others find it in the process; each
    FMU's bootstrap runs in its own namespace. Each result equals its one-FMU run, which equals fmpy's."""
    cmd = [str(fmu_host)]
    for i, fmu in enumerate(ALL_FMUS):
        folder, md = extracted(fmu)
        group = host_command(fmu_host, folder, md, make_case(case_of(fmu), md), ("--csv", str(tmp_path / fmu)))
        cmd += (["--next"] if i else []) + group[1:]
    run = run_host(cmd, plain_env())
    assert_clean_exit(run, "all FMUs in one process")
    for fmu in ALL_FMUS:
        alone = host_runs(case_of(fmu))
        together = HostRun(0, (tmp_path / fmu).read_text(), "")
        np.testing.assert_array_equal(together.table(), alone.table(), err_msg=f"{fmu}: differs in one process")


def test_override_variables_choose_the_python(fmu_host, extracted, host_runs):
    """``COSIM_LIBPYTHON`` (and ``COSIM_PYTHONHOME``) pick the libpython, ahead of the recorded one: here the
    build's own, so the run is the same; a missing file is a final, logged failure (no other search)."""
    folder, md = extracted("plant")
    cmd = host_command(fmu_host, folder, md, make_case("plant-moment-doublets", md))
    env = plain_env(COSIM_LIBPYTHON=str(libpython_path()), COSIM_PYTHONHOME=sys.base_prefix)
    run = run_host(cmd, env)
    assert_clean_exit(run, "COSIM_LIBPYTHON")
    np.testing.assert_array_equal(run.table(), host_runs("plant-moment-doublets").table())
    missing = run_host(cmd, plain_env(COSIM_LIBPYTHON="/nonexistent/libpython3.11.so.1.0"))
    assert missing.returncode == 1 and "fmi2Instantiate failed" in missing.stderr, missing.stderr
    assert "COSIM_LIBPYTHON /nonexistent/libpython3.11.so.1.0: no such file" in missing.stderr
    assert "the system's" not in missing.stderr, "an explicit override must not fall back to a search"


def test_the_systems_python_runs_the_fmu_when_the_builds_is_gone(fmu_host, extracted, host_runs, tmp_path):
    """The build interpreter's libpython recorded in selfload.cfg is missing (another machine): the shim takes
    the system's libpython3.11 (Debian's 3.11.2 here, not the 3.11.7 that built the FMU) with its own standard
    library, and numpy from the build's site-packages. Same machine code for the model: same results."""
    if not SYSTEM_LIBPYTHON.is_file():
        pytest.skip(f"{SYSTEM_LIBPYTHON}: no system libpython on this machine")
    if SYSTEM_LIBPYTHON.resolve() == libpython_path().resolve():
        pytest.skip("the system's libpython is the build's")
    folder, md = extracted("plant")
    moved = copy_with_config(folder, tmp_path / "plant", libpython="/nonexistent/libpython3.11.so.1.0", home="")
    run = run_host(host_command(fmu_host, moved, md, make_case("plant-moment-doublets", md)), other_python_first())
    assert_clean_exit(run, "system libpython")
    np.testing.assert_allclose(run.table(), host_runs("plant-moment-doublets").table(), rtol=RTOL, atol=0)


def test_no_usable_python_fails_instantiate_with_one_message(fmu_host, extracted, tmp_path):
    """An FMU asking for a Python the machine does not have (3.99): fmi2Instantiate returns NULL after one
    logged message that names every place searched and what to install; the host exits normally."""
    folder, md = extracted("eso")
    moved = copy_with_config(folder, tmp_path / "eso", python="3.99")
    run = run_host(host_command(fmu_host, moved, md, make_case("eso-constant", md)), plain_env())
    assert run.returncode == 1, run.stderr
    assert not [m for m in CRASH_MARKERS if m in run.stderr], run.stderr
    messages = [line for line in run.stderr.splitlines() if line.startswith("[")]
    assert len(messages) == 1, run.stderr
    (message,) = messages
    for searched in ("in the process: none", "COSIM_LIBPYTHON: not set", "own runtime", "the build's Python",
                     "the system's libpython3.99.so.1.0", "apt install libpython3.99"):  # fmt: skip
        assert searched in message, f"{searched!r} not in {message!r}"
    assert "fmu_host: fmi2Instantiate failed" in run.stderr


def test_an_in_process_python_of_another_version_is_refused(fmu_host, extracted):
    """A host that embeds Python 3.12: the FMU (3.11) must not start a second interpreter or use that one."""
    other = sorted(Path(sys.base_prefix).parent.glob("3.12*/lib/libpython3.12.so.1.0"))
    if not other:
        pytest.skip("no libpython3.12 next to the build interpreter")
    folder, md = extracted("eso")
    run = run_host(
        host_command(fmu_host, folder, md, make_case("eso-constant", md), ("--libpython", str(other[0]))),
        plain_env(),
    )
    assert run.returncode == 1 and "already runs Python 3.12" in run.stderr, run.stderr


@pytest.mark.parametrize("fmu", ALL_FMUS)
def test_version_queries_need_no_python(fmu, fmu_host, extracted):
    """fmi2GetVersion and fmi2GetTypesPlatform are answered by the shim: no libpython enters the process."""
    folder, _ = extracted(fmu)
    run = run_host([str(fmu_host), "--query", str(folder)], plain_env())
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == [
        "fmi2GetVersion=2.0",
        "fmi2GetTypesPlatform=default",
        "libpython in process=no",
    ]


def test_host_that_loads_libpython_itself_gives_the_same_run(fmu_host, extracted, host_runs):
    """``--libpython``: dlopen(RTLD_GLOBAL) by the host before the FMU (a host that embeds Python): the shim
    finds it in the process and uses it as it is."""
    folder, md = extracted("plant")
    cmd = host_command(
        fmu_host, folder, md, make_case("plant-moment-doublets", md), ("--libpython", str(libpython_path()))
    )
    run = run_host(cmd, plain_env())
    assert_clean_exit(run, "--libpython")
    np.testing.assert_array_equal(run.table(), host_runs("plant-moment-doublets").table())


@pytest.mark.parametrize("fmu", ALL_FMUS)
def test_fmu_state_round_trip_from_c(fmu, fmu_host, extracted):
    """fmi2GetFMUstate at 0.5 s, run to 1 s, fmi2SetFMUstate, rerun; then the same through serialization:
    the host requires bit-identical outputs (exit 3 otherwise). The user's FMU declares no FMU-state support
    (stock pythonfmu), so it is skipped."""
    if fmu == "user":
        pytest.skip("the stock user FMU has canGetAndSetFMUstate=false")
    folder, md = extracted(fmu)
    case = make_case(STATE_CASES[fmu], md)
    run = run_host(host_command(fmu_host, folder, md, case, ("--state-check", str(SAVE_STEP))), plain_env())
    status = run.returncode
    assert status != 3, f"{fmu}: restored FMU state does not reproduce the run:\n{run.stderr[-2000:]}"
    assert_clean_exit(run, f"{fmu} --state-check")
    assert run.stderr.count("identical") == 2, run.stderr


@pytest.mark.parametrize("fmu", ALL_FMUS)
def test_fmu_exits_cleanly_with_a_strict_heap(fmu, fmu_host, extracted, host_runs):
    """Without glibc's per-thread cache every free reaches the shared bins, as in a host with a busy heap: a
    write into freed memory at process exit then aborts (pythonfmu 0.7.0's unload hook did, for the plant)."""
    folder, md = extracted(fmu)
    env = plain_env(GLIBC_TUNABLES="glibc.malloc.tcache_count=0")
    run = run_host(host_command(fmu_host, folder, md, make_case(case_of(fmu), md)), env)
    assert_clean_exit(run, f"{fmu} with glibc.malloc.tcache_count=0")
    np.testing.assert_array_equal(run.table(), host_runs(case_of(fmu)).table())


UNLOAD_HOOK = "_ZN12_GLOBAL__N_115onLibraryUnloadEv"  # pythonfmu 0.7.0: (anonymous namespace)::onLibraryUnload


def fini_array_targets(elf: bytes) -> list[str]:
    """Names of the functions the loader calls from .fini_array (little-endian ELF64, RELATIVE relocs)."""
    (shoff,) = struct.unpack_from("<Q", elf, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", elf, 0x3A)
    headers = [struct.unpack_from("<IIQQQQI", elf, shoff + i * shentsize) for i in range(shnum)]

    def cstr(at: int) -> str:
        return elf[at : elf.index(b"\0", at)].decode()

    sections = {cstr(headers[shstrndx][4] + h[0]): h for h in headers}
    symtab = sections[".symtab"]
    strtab = headers[symtab[6]][4]
    names = {}
    for o in range(symtab[4], symtab[4] + symtab[5], 24):
        st_name, _, _, _, value, _ = struct.unpack_from("<IBBHQQ", elf, o)
        names.setdefault(value, cstr(strtab + st_name))
    fini, rela = sections[".fini_array"], sections[".rela.dyn"]
    targets = []
    for o in range(rela[4], rela[4] + rela[5], 24):
        offset, info, addend = struct.unpack_from("<QQq", elf, o)
        if fini[3] <= offset < fini[3] + fini[5] and info & 0xFFFFFFFF == 8:  # R_X86_64_RELATIVE
            targets.append(names.get(addend, hex(addend)))
    return targets


def pythonfmu_binary(folder: Path, md) -> Path:
    """pythonfmu's own binary in the self-loading layout (behind the shim)."""
    return folder / "binaries" / "linux64" / "pythonfmu" / f"{md.coSimulation.modelIdentifier}.so"


@pytest.mark.parametrize("fmu", ALL_FMUS)
def test_binary_has_no_unload_hook_that_uses_freed_memory(fmu, extracted):
    """pythonfmu 0.7.0 resets its interpreter's shared_ptr in a .fini_array hook that, since glibc never
    unloads the library (STB_GNU_UNIQUE symbols), runs at exit *after* the shared_ptr's destructor: a use
    after free (valgrind: "Invalid read ... finalizePythonInterpreter"). The build (and cosim fmu fix) must
    neutralise it."""
    folder, md = extracted(fmu)
    binary = pythonfmu_binary(folder, md)
    targets = fini_array_targets(binary.read_bytes())
    assert targets, f"{binary}: no .fini_array entries found; the ELF reader is wrong"
    assert UNLOAD_HOOK not in targets, (
        f"{fmu}: {binary.name} still runs pythonfmu's onLibraryUnload at exit (use after free); "
        "fmus/elfpatch.py should point that .fini_array entry at _fini"
    )


def test_pythonfmu_binary_alone_cannot_load_in_a_plain_host(fmu_host, extracted):
    """Why the shim: pythonfmu's binary, loaded directly, leaves the Py_* symbols to the process."""
    folder, md = extracted("eso")
    extra = ("--binary", str(pythonfmu_binary(folder, md)))
    run = run_host(host_command(fmu_host, folder, md, Case("no-shim", "eso"), extra), plain_env())
    assert run.returncode == 1, run.stderr
    assert re.search(r"undefined symbol: _?Py", run.stderr), run.stderr


def documented_recipe() -> str:
    text = DOC.read_text()
    found = re.search(r"<!-- tested-recipe:begin -->\s*```sh\n(.*?)```\s*<!-- tested-recipe:end -->", text, re.S)
    assert found, f"{DOC}: no shell block between <!-- tested-recipe:begin --> and <!-- tested-recipe:end -->"
    return found.group(1)


def test_documented_recipe_runs(build_fmu, tmp_path):
    """The shell snippet of docs/other-tools.md, run as written (PY, FMU pointed at this session's build)."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc not found: the documented recipe compiles the C host")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "PYTHONPATH", "LD_PRELOAD")}
    env.update(PY=sys.executable, FMU=str(build_fmu("plant")), WORK=str(tmp_path))
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", documented_recipe()],
        cwd=HERE.parents[1],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"documented recipe failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    csv = (tmp_path / "plant.csv").read_text().splitlines()
    assert len(csv) == STEPS + 2 and csv[0].startswith("time,"), csv[:3]
    assert not [m for m in CRASH_MARKERS if m in done.stderr], done.stderr
