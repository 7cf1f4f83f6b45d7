"""The compiled cores (``fmus/compile.py``): carried by every FMU beside their sources, used, and never needed.

Each FMU's hot core modules are compiled by Cython under the staged package's name and packed as
``<module><EXT_SUFFIX>`` next to ``<module>.py``. The claims tested here: the extensions are there (both FMI
editions), the FMU imports them, an FMU without them or with another Python's ABI tag loads the ``.py`` and gives
the same outputs bit for bit, compiled functions equal the Python ones on random inputs, the compiled bytes are
reproducible, and a machine without a compiler builds pure-Python FMUs after one warning. The closed loop of
compiled FMUs against the golden trajectory is ``tests/integration/test_golden_trajectory.py``.

Every FMU run happens in a fresh process: one process shares one module cache, so an ``ifntsm_plant`` imported
by an earlier test would decide which files a later FMU uses.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from fmus.build import FMUS, REPO, build_fmus, stage_sources
from fmus.compile import COMPILED, compile_core, ext_suffix, toolchain_problem

SUFFIX = ext_suffix()


def _resources(fmu: Path) -> set[str]:
    with zipfile.ZipFile(fmu) as zf:
        return {n for n in zf.namelist() if n.startswith("resources/")}


def test_this_machine_compiles_the_cores():
    """The rest of this file needs the build's toolchain (Cython from the dev extra, gcc, Python.h)."""
    assert toolchain_problem() is None


@pytest.mark.parametrize("name", sorted(FMUS))
def test_every_fmu_carries_its_compiled_modules_beside_their_sources(build_fmu, name):
    spec = FMUS[name]
    names = _resources(build_fmu(name))
    compiled = {n for n in names if n.endswith(".so")}
    assert compiled == {f"resources/{spec.package}/{Path(m).stem}{SUFFIX}" for m in COMPILED[spec.folder]}
    assert {f"resources/{spec.package}/{m}" for m in COMPILED[spec.folder]} <= names, "the .py fallbacks"
    assert not [n for n in names if n.endswith((".c", ".pxd", ".o"))], "build intermediates in the FMU"


def test_the_fmi3_edition_carries_them_under_its_own_package(build_fmu3):
    names = _resources(build_fmu3("plant"))
    assert {n for n in names if n.endswith(".so")} == {
        f"resources/ifntsm_plant_fmi3/{Path(m).stem}{SUFFIX}" for m in COMPILED["plant"]
    }


RUN_PLANT = textwrap.dedent(
    """
    import json, sys
    from fmpy import simulate_fmu
    result = simulate_fmu(sys.argv[1], stop_time=0.3, output_interval=1e-3, step_size=1e-3,
                          start_values={"p_0": 0.05, "q_0": -0.02, "L_cmd": 2e4, "M_cmd": -1e4, "N_cmd": 5e3})
    files = {n: m.__file__ for n, m in sys.modules.items() if n.startswith("ifntsm_plant.") and m}
    rows = [[float(v).hex() for v in row] for row in result.tolist()]
    print(json.dumps({"files": files, "rows": rows}))
    """
)


def _run_plant(fmu: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", RUN_PLANT, str(fmu)], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _rewrite(fmu: Path, out: Path, rename) -> Path:
    """A copy of ``fmu`` whose compiled modules are renamed by ``rename(name) -> name or None`` (dropped)."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            name = rename(info.filename) if info.filename.endswith(SUFFIX) else info.filename
            if name is not None:
                zout.writestr(name, zin.read(info.filename))
    return out


def test_the_fmu_uses_its_compiled_modules_and_runs_the_same_without_them(build_fmu, tmp_path):
    fmu = build_fmu("plant")
    built = _run_plant(fmu)
    removed = _run_plant(_rewrite(fmu, tmp_path / "removed.fmu", lambda n: None))
    foreign = _run_plant(_rewrite(fmu, tmp_path / "foreign.fmu", lambda n: n.replace("cpython-311", "cpython-399")))
    for m in COMPILED["plant"]:
        module = f"ifntsm_plant.{Path(m).stem}"
        assert built["files"][module].endswith(SUFFIX), f"{module} was not imported from its compiled file"
        assert removed["files"][module].endswith(".py") and foreign["files"][module].endswith(".py"), module
    moving = {row[1] for row in built["rows"]}
    assert len(moving) > 100, "the outputs should move over the run"
    assert removed["rows"] == built["rows"], "the pure-Python fallback differs from the compiled plant"
    assert foreign["rows"] == built["rows"], "a foreign ABI tag must leave the .py in charge, same results"


COMPARE = textwrap.dedent(
    """
    import importlib, json, sys
    import numpy as np
    from benchmarks.cores_loop import compiled_cores
    compiled_cores()  # stages and compiles every FMU's package, puts them on sys.path
    def both(python, staged):
        a, b = importlib.import_module(python), importlib.import_module(staged)
        assert b.__file__.endswith(".so"), b.__file__
        return a, b
    rng = np.random.default_rng(2024)
    u = lambda lo, hi, n=None: rng.uniform(lo, hi, n).tolist() if n else float(rng.uniform(lo, hi))
    counts = {}
    def check(label, f, g, *args):
        counts.setdefault(label, [0, 0])
        counts[label][0] += 1
        counts[label][1] += f(*args) != g(*args)
    pm, cm = both("fmus.plant.model", "ifntsm_plant.model")
    pa, ca = both("fmus.plant.allocation", "ifntsm_plant.allocation")
    params = importlib.import_module("ifntsm_plant.params")
    model = cm.build_model(params.AircraftParams(k_I=0.3, k_C=-0.3, dx_cg=0.78, dz_cg=0.156, t_uncertainty=1.0))
    x0 = cm.initial_state(model).x
    for i in range(300):
        x = list(x0)
        x[0] += u(-20, 20); x[1] = u(-10, 10); x[2] += u(-8, 8); x[3:9] = u(-0.5, 0.5, 6); x[11] += u(-500, 500)
        state = cm.PlantState(tuple(x), tuple(u(-0.3, 0.3, 6)))
        t = 2.0 if i % 2 else 0.5
        cmd = tuple(v * 10 ** u(-3, 0) for v in u(-2e6, 2e6, 3))
        check("outputs", pm.outputs, cm.outputs, model, state, t)
        check("advance", pm.advance, cm.advance, model, state, t, 1e-3, cmd)
        check("allocate_moments", pa.allocate_moments, ca.allocate_moments, cmd, state.x, state.delta,
              model.allocator, 1e-3)
    pl, cl = both("fmus.controller.law", "ifntsm_controller.law")
    cparams = importlib.import_module("ifntsm_controller.params")
    for use_eso in (False, True):
        c = cl.law_constants(cparams.ControllerParams(use_eso=use_eso))
        for _ in range(300):
            v = [tuple(u(-1, 1, 3)) for _ in range(8)]
            v[7] = tuple(u(-5e5, 5e5, 3))
            check("compute_control", pl.compute_control, cl.compute_control, *v, c)
    po, co = both("fmus.eso.observer", "ifntsm_eso.observer")
    gains = co.eso_gains(importlib.import_module("ifntsm_eso.params").EsoParams())
    for _ in range(300):
        z = [tuple(u(-1, 1, 3)) for _ in range(3)]
        check("step_observer", po.step_observer, co.step_observer, z, tuple(u(-1, 1, 3)), tuple(u(-50, 50, 3)),
              1e-3, gains)
    pg, cg = both("fmus.command.generator", "ifntsm_command.generator")
    both("fmus.command.signals", "ifntsm_command.signals"); both("fmus.command.prefilter", "ifntsm_command.prefilter")
    cmd_params = importlib.import_module("ifntsm_command.params")
    for _ in range(100):  # every shape, raw and prefiltered (under-, critically and overdamped)
        p = cmd_params.CommandParams(**{f"{ch}_{k}": v for ch in ("phi", "theta", "psi") for k, v in (
            ("shape", int(rng.integers(0, 4))), ("base", u(-0.2, 0.2)), ("amplitude", u(-0.2, 0.2)),
            ("t_on", u(0, 0.05)), ("t_off", u(0.05, 0.1)), ("frequency", u(1, 20)),
            ("wn", float(rng.choice([0.0, u(1, 30)]))), ("zeta", float(rng.choice([1.0, u(0.2, 3)]))))})
        chans = cg.command_channels(p)
        xs = cg.initial_states(chans, 0.0)
        for k in range(30):
            t = 0.004 * k
            check("references", pg.references, cg.references, xs, chans, t)
            check("advance_states", pg.advance_states, cg.advance_states, xs, chans, t, 0.004)
            xs = cg.advance_states(xs, chans, t, 0.004)
    ps, cs = both("fmus.sensors.suite", "ifntsm_sensors.suite")
    sens_params = importlib.import_module("ifntsm_sensors.params")
    groups = ("angle", "angle_rate", "body_rate")
    for _ in range(30):
        kw = {f"{g}_{k}": v for g in groups for k, v in (("tau", u(0, 0.02)), ("delay", u(0, 0.01)),
              ("noise_std", u(0, 0.01)), ("quantum", float(rng.choice([0.0, u(1e-4, 1e-2)]))))}
        sp = sens_params.SensorParams(seed=int(rng.integers(0, 1000)), phi_bias=u(-0.01, 0.01), **kw)
        c = cs.make_constants(sp, 1e-3)
        state, noise = cs.initial_state(u(-1, 1, 9), c), cs.NoiseSource(sp.seed)
        for _ in range(20):
            v = u(-1, 1, 9)
            check("sample", ps.sample, cs.sample, state, v, c)
            state = cs.sample(state, v, c)
            check("measure", ps.measure, cs.measure, state, c, noise)
    print(json.dumps(counts))
    """
)


def test_compiled_functions_equal_the_python_ones_on_random_inputs():
    """Same operations in the same order: equality of the returned floats, not a tolerance."""
    done = subprocess.run([sys.executable, "-c", COMPARE], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr[-2000:]
    counts = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(counts) == {"outputs", "advance", "allocate_moments", "compute_control", "step_observer",
                           "references", "advance_states", "sample", "measure"}  # fmt: skip
    assert all(n >= 300 and bad == 0 for n, bad in counts.values()), counts


def test_compiled_bytes_do_not_depend_on_the_folder_or_the_cache(tmp_path):
    spec = FMUS["command"]
    first, second = tmp_path / "a", tmp_path / "somewhere" / "else"
    built = []
    for folder, cache in ((first, None), (second, None), (tmp_path / "cached", tmp_path / "cache")):
        stage_sources(spec, folder)
        built.append({p.name: p.read_bytes() for p in compile_core(spec.folder, folder / spec.package, cache)})
    stage_sources(spec, tmp_path / "from_cache")
    again = compile_core(spec.folder, tmp_path / "from_cache" / spec.package, tmp_path / "cache")
    built.append({p.name: p.read_bytes() for p in again})
    assert len(built[0]) == len(COMPILED["command"])
    assert built[0] == built[1] == built[2] == built[3]


def test_without_a_toolchain_the_build_warns_once_and_packs_python(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr("fmus.build.toolchain_problem", lambda: "no C compiler found (set CC or install gcc)")
    fmu = build_fmus(tmp_path, ["eso"])["eso"]
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "no C compiler found" in err, err
    assert not [n for n in _resources(fmu) if n.endswith(".so")]
