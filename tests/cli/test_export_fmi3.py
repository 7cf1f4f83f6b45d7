"""``cosim export DIR --fmi 3``: the FMI 3.0 editions, models-fmi3.ssp, requirements.txt and README.txt."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement

from fmus.build import FMUS
from fmus.export3 import CONFIG3, SSP_NAME
from orchestrator import load_ssp
from orchestrator.cli import main

FILES = {f"{spec.model_identifier}.fmu" for spec in FMUS.values()} | {SSP_NAME, "requirements.txt", "README.txt"}


@pytest.fixture(scope="module")
def built3(build_fmu3) -> Path:
    """The folder holding the five FMI 3.0 editions built for this test session."""
    (folder,) = {build_fmu3(name).parent for name in FMUS}
    return folder


def test_export_fmi3_writes_the_fmus_the_ssp_and_what_they_need(built3, tmp_path, capsys):
    out = tmp_path / "dist" / "fmi3"
    assert main(["export", str(out), "--fmi", "3", "--fmus", str(built3)]) == 0
    said = capsys.readouterr().out
    assert f"ok: exported 5 FMI 3.0 FMUs, {SSP_NAME}, requirements.txt and README.txt to {out}" in said
    assert {p.name for p in out.iterdir()} == FILES
    for spec in FMUS.values():
        fmu = out / f"{spec.model_identifier}.fmu"
        assert fmu.read_bytes() == (built3 / fmu.name).read_bytes(), f"{fmu.name}: not the built file"
        with zipfile.ZipFile(fmu) as z:
            assert CONFIG3 in z.namelist(), f"{fmu.name}: not self-loading"
    lines = (out / "requirements.txt").read_text().splitlines()
    reqs = [Requirement(x.split("#")[0].strip()) for x in lines if x.split("#")[0].strip()]
    assert [r.name for r in reqs] == ["numpy"]
    assert any("any CPython 3.11" in x for x in lines), lines
    readme = (out / "README.txt").read_text()
    assert readme.startswith("FMI 3.0 co-simulation FMUs") and "resourcePath" in readme
    with load_ssp(out / SSP_NAME) as system:
        versions = {getattr(c.fmu, "fmi_version", "2.0") for c in system.components}
    assert versions == {"3.0"}, versions


def test_export_fmi3_refuses_fmi2_files_and_the_2_0_only_options(build_fmu, built3, tmp_path, capsys):
    (folder2,) = {build_fmu(name).parent for name in FMUS}
    assert main(["export", str(tmp_path / "a"), "--fmi", "3", "--fmus", str(folder2)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not FMI 3.0: BwbAircraft.fmu (FMI 2.0)" in err, err
    for flag in ("--self-contained", "--single-fmu"):
        assert main(["export", str(tmp_path / "b"), "--fmi", "3", "--fmus", str(built3), flag]) == 1
        err = capsys.readouterr().err.strip()
        assert f"{flag} is for the FMI 2.0 editions only" in err, err
    assert not (tmp_path / "b").exists()
    assert main(["export", str(tmp_path / "c"), "--fmi", "4"]) == 2  # a usage error
