"""FMI 3.0 in the master: the all-3.0 loop and the mixed loop (the FMI 3.0 controller among FMI 2.0 FMUs) give
the all-2.0 loop's trajectory, and FMI 3.0 features the master does not run are refused by name.

The SSPs are packed from the same ``ssp/`` sources (``fmus.build.pack_ssp``) with the session's builds of each
edition; the comparison covers every recorded variable, a difference at most 1e-12 of that variable's range.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator import Simulation, SspError, load_ssp
from orchestrator.cli import main as cosim
from orchestrator.fmi3 import open_fmu

STOP = 2.0  # s: the controller acts from the first step; 2000 steps of the whole loop


@pytest.fixture(scope="module")
def ssps(build_fmu, build_fmu3, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fmi3_loops")
    fmi2 = {n: build_fmu(n) for n in FMUS}
    fmi3 = {n: build_fmu3(n) for n in FMUS}
    return {
        "fmi2": pack_ssp(fmi2, d / "models.ssp"),
        "fmi3": pack_ssp(fmi3, d / "models-fmi3.ssp"),
        "mixed": pack_ssp({**fmi2, "controller": fmi3["controller"]}, d / "mixed.ssp"),
    }


@pytest.fixture(scope="module")
def reference(ssps) -> np.ndarray:
    return _run(ssps["fmi2"])


def _run(path: Path) -> np.ndarray:
    with load_ssp(path) as system, Simulation(system) as sim:
        return sim.run(stop_time=STOP)


def _assert_same_trajectory(actual: np.ndarray, expected: np.ndarray) -> None:
    assert actual.dtype.names == expected.dtype.names
    assert len(actual) == len(expected) == int(round(STOP / 1e-3)) + 1
    for name in expected.dtype.names:
        span = float(np.ptp(expected[name])) or 1.0  # a constant column: compare absolutely
        worst = float(np.max(np.abs(actual[name] - expected[name])))
        assert worst <= 1e-12 * span, f"{name}: max difference {worst:.3g} > 1e-12 of its range {span:.3g}"


@pytest.mark.parametrize("edition", ["fmi3", "mixed"])
def test_fmi3_loop_matches_the_fmi2_loop(ssps, reference, edition):
    _assert_same_trajectory(_run(ssps[edition]), reference)


def test_mixed_system_holds_both_versions(ssps):
    with load_ssp(ssps["mixed"]) as system:
        versions = {c.name: getattr(c.fmu, "fmi_version", "2.0") for c in system.components}
    assert versions == {**dict.fromkeys(FMUS, "2.0"), "controller": "3.0"}


@pytest.mark.parametrize("command", ["check", "info"])
def test_cli_accepts_the_fmi3_system(ssps, command, capsys):
    assert cosim([command, str(ssps["fmi3"])]) == 0
    assert "error" not in capsys.readouterr().err.lower()


def _doctored(src: Path, dest: Path, edit) -> Path:
    """A copy of the FMU with ``edit(modelDescription text)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
    return dest


def test_event_mode_fmu_is_refused_by_name(build_fmu3, tmp_path):
    fmu = _doctored(
        build_fmu3("controller"),
        tmp_path / "Events.fmu",
        lambda x: x.replace("<CoSimulation ", '<CoSimulation hasEventMode="true" ', 1),
    )
    with pytest.raises(SspError, match="hasEventMode \\(event mode\\)"):
        open_fmu(fmu, "Events.fmu")


def test_clocked_fmu_is_refused_by_name(build_fmu3, tmp_path):
    clock = (
        '<Clock name="tick" valueReference="999" causality="input" variability="discrete" '
        'intervalVariability="constant" intervalDecimal="0.1" description="a clock"/>'
    )

    def edit(xml: str) -> str:
        return re.sub(r"(<ModelVariables>)", r"\1" + clock, xml, count=1)

    fmu = _doctored(build_fmu3("controller"), tmp_path / "Clocked.fmu", edit)
    with pytest.raises(SspError, match="clock"):
        open_fmu(fmu, "Clocked.fmu")
