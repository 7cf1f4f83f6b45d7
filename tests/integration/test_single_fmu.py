"""``cosim export --single-fmu``: the system of models.ssp as one FMU container (fmus/single.py).

The single FMU must reproduce the orchestrator: ``cosim run --algorithm jacobi`` (and Gauss-Seidel in the
container's order) to 1e-9 of each output's range, with a scenario's parameters applied; expose every output
as ``component.variable`` with its unit; be ``fmpy validate`` clean and byte-reproducible; and run in a plain C
host that loads it with ``dlopen(RTLD_NOW | RTLD_LOCAL)`` under ``env -i`` (no environment variable at all).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path
from types import SimpleNamespace
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmus.build import FMUS, pack_ssp
from fmus.single import SingleFmuError, build_single_fmu, check_supported, embedding_order, simulate_single
from orchestrator import load_ssp, simulate_ssp
from orchestrator.cli import main
from studies.scenarios import run_for

HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmu_host.c"
SCENARIO = "ntsm-nominal"  # not the SSP's default (IFNTSM-ESO, +30 %): shows that the parameters are applied
STOP = 1.5  # s: the first roll/pitch pulses and the controller's reaction
H = 1e-3
# The container executes the same FMU code on the same inputs in the same order as the orchestrator, so the
# runs are bit-identical in practice; the criterion, 1e-9 of an output's range, is what is asserted.
RTOL = 1e-9


def scenario_layers():
    run = run_for(SCENARIO)
    return [("scenario", s) for s in run.parameter_sets], dict(run.params)


def assert_matches(reference: np.ndarray, result: np.ndarray, what: str) -> None:
    assert len(result) == len(reference), f"{what}: {len(result)} rows instead of {len(reference)}"
    np.testing.assert_allclose(result["time"], reference["time"], rtol=0, atol=1e-12)
    for name in reference.dtype.names[1:]:
        assert name in result.dtype.names, f"{what}: output {name} not exposed"
        ref, res = np.asarray(reference[name], float), np.asarray(result[name], float)
        scale = float(np.ptp(ref)) or float(np.max(np.abs(ref))) or 1.0
        worst = float(np.max(np.abs(res - ref)))
        assert worst <= RTOL * scale, f"{what}: {name} differs by {worst:.3g} (range {scale:.3g})"


@pytest.fixture(scope="module")
def system_ssp(build_fmu, tmp_path_factory) -> Path:
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("single") / "models.ssp")


@pytest.fixture(scope="module")
def jacobi_fmu(system_ssp, tmp_path_factory):
    sets, params = scenario_layers()
    dest = tmp_path_factory.mktemp("single_jacobi")
    return build_single_fmu(system_ssp, dest, parameter_sets=sets, params=params, verify_time=0)


@pytest.fixture(scope="module")
def jacobi_reference(system_ssp) -> np.ndarray:
    sets, params = scenario_layers()
    return simulate_ssp(system_ssp, stop_time=STOP, algorithm="jacobi", parameter_sets=sets, params=params)


def test_single_fmu_matches_cosim_run_jacobi(jacobi_fmu, jacobi_reference):
    result = simulate_single(jacobi_fmu.path, STOP, H)
    assert_matches(jacobi_reference, result, "jacobi")


def test_the_scenario_parameters_are_applied(system_ssp, jacobi_reference):
    """Without the scenario the run is another one: the comparison above would catch unapplied parameters."""
    default = simulate_ssp(system_ssp, stop_time=STOP, algorithm="jacobi")
    name = "controller.M_cmd"
    scale = float(np.ptp(jacobi_reference[name]))
    assert np.max(np.abs(default[name] - jacobi_reference[name])) > 1e-3 * scale


def test_gauss_seidel_matches_cosim_run_in_the_embedding_order(system_ssp, tmp_path):
    sets, params = scenario_layers()
    single = build_single_fmu(
        system_ssp, tmp_path, parameter_sets=sets, params=params, algorithm="gauss-seidel", verify_time=0
    )
    stop = 1.0
    reference = simulate_ssp(
        system_ssp,
        stop_time=stop,
        algorithm="gauss-seidel",
        order=list(single.order),
        parameter_sets=sets,
        params=params,
    )
    assert_matches(reference, simulate_single(single.path, stop, H), "gauss-seidel")


def test_embedding_order_initializes_producers_first(system_ssp):
    """A valid Gauss-Seidel order (every feedthrough input read from a component placed before), with the plant
    before the observer: the observer's initial state is the plant's measured attitude."""
    with load_ssp(system_ssp) as system:
        order = embedding_order(system)
        assert sorted(order) == sorted(c.name for c in system.components)
        assert order.index("plant") < order.index("eso")
        for lk in system.links:
            fmu = system.component(lk.dst).fmu
            through = any(
                fmu.dependencies.get(out) is None or lk.dst_var in fmu.dependencies[out] for out in fmu.output_names()
            )
            if through:
                assert order.index(lk.src) < order.index(lk.dst), f"{lk.describe()} goes backwards in {order}"


def test_every_output_exposed_with_its_unit_and_the_step_stated(jacobi_fmu, system_ssp):
    md = fmpy.read_model_description(str(jacobi_fmu.path))
    exposed = {v.name: v for v in md.modelVariables if v.causality == "output"}
    with load_ssp(system_ssp) as system:
        expected = {
            f"{c.name}.{v.name}": v.unit
            for c in system.components
            for v in c.fmu.variables.values()
            if v.causality == "output"
        }
    assert set(exposed) == set(expected)
    assert {n: exposed[n].unit for n in expected} == expected
    assert float(md.defaultExperiment.stepSize) == pytest.approx(H, rel=0, abs=1e-15)
    assert f"step {H:g} s" in md.description and ", ".join(jacobi_fmu.order) in md.description
    with zipfile.ZipFile(jacobi_fmu.path) as z:
        doc = z.read("documentation/index.html").decode()
    assert "controller.law" in doc and "Jacobi" in md.description


def test_fmpy_validate_clean_and_byte_reproducible(jacobi_fmu, system_ssp, tmp_path):
    assert validate_fmu(str(jacobi_fmu.path)) == []
    sets, params = scenario_layers()
    again = build_single_fmu(system_ssp, tmp_path, parameter_sets=sets, params=params, verify_time=0)
    assert again.path.read_bytes() == jacobi_fmu.path.read_bytes()


def test_refuses_links_the_container_cannot_copy():
    """The rule itself, on a stand-in system (no SSP with a unit conversion to build)."""
    link = SimpleNamespace(parameter=False, identity=False, a=0.01, b=0.0, describe=lambda: "a.x -> b.u")
    system = SimpleNamespace(label="s.ssp", links=[link])
    with pytest.raises(SingleFmuError, match=r"a\.x -> b\.u: a unit conversion"):
        check_supported(system)


# ------------------------------------------------------------------------------------------- plain C host


@pytest.fixture(scope="module")
def plain_host(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: the plain-host test compiles tests/integration/c_host/fmu_host.c")
    exe = tmp_path_factory.mktemp("single_host") / "fmu_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    done = subprocess.run(
        [gcc, "-std=c99", "-O2", "-I", str(headers), "-o", str(exe), str(HOST_SOURCE), "-ldl"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, f"gcc failed:\n{done.stderr}"
    return exe


def test_plain_c_host_under_env_i_gives_the_fmpy_run(plain_host, jacobi_fmu, tmp_path):
    """dlopen(RTLD_NOW | RTLD_LOCAL), no environment at all: the embedded FMUs are the self-loading ones."""
    pytest.importorskip("fmus.selfload", reason="the self-loading shim (fmus/selfload.py) is not in this tree")
    folder = tmp_path / "single"
    with zipfile.ZipFile(jacobi_fmu.path) as z:
        z.extractall(folder)
    root = ET.parse(folder / "modelDescription.xml").getroot()
    wanted = ["plant.theta", "plant.phi", "controller.M_cmd", "eso.D_hat_theta"]
    vrs = {sv.get("name"): sv.get("valueReference") for sv in root.iter("ScalarVariable")}
    steps = 1000
    cmd = ["env", "-i", str(plain_host), str(folder), "--guid", root.get("guid"), "--step", repr(H)]
    cmd += ["--steps", str(steps), "--output", ",".join(vrs[n] for n in wanted)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"host failed ({done.returncode}):\n{done.stderr[-3000:]}"
    rows = np.array([[float(x) for x in line.split(",")] for line in done.stdout.strip().splitlines()[1:]])
    expected = simulate_single(jacobi_fmu.path, steps * H, H)
    assert rows.shape == (steps + 1, len(wanted) + 1)
    for j, name in enumerate(wanted, start=1):
        # the same machine code on the same inputs: equal to the last bit in practice (libm may differ per process)
        np.testing.assert_allclose(rows[:, j], expected[name], rtol=1e-12, atol=0, err_msg=name)


# ------------------------------------------------------------------------------------------------ the CLI


def test_cosim_export_single_fmu(system_ssp, tmp_path, capsys):
    code = main(["export", str(tmp_path), "--single-fmu", "--ssp", str(system_ssp), "--scenario", SCENARIO])
    out = capsys.readouterr().out
    assert code == 0, out
    assert (tmp_path / "ClosedLoop.fmu").is_file()
    assert "ok:" in out and "matches cosim run" in out


def test_cosim_export_single_fmu_unknown_scenario_is_one_line(system_ssp, tmp_path, capsys):
    code = main(["export", str(tmp_path), "--single-fmu", "--ssp", str(system_ssp), "--scenario", "nope"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith("error: --scenario nope: not an .ssv of models.ssp") and len(err.strip().splitlines()) == 1
