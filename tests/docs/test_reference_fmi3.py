"""docs/reference/fmi3/ is ``cosim doc`` of models-fmi3.ssp (the FMI 3.0 editions) and must not drift; the
generator reads FMI 3.0 modelDescriptions (variables as typed elements, ``<Output>`` dependencies by value
reference, FMI 3.0's capability flags), tested here on the built FMUs and on a small hand-written one."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator.cli import main
from orchestrator.reference import CAUSALITIES, read_fmu_doc, render_fmu_page, render_reference, stale_pages

REPO = Path(__file__).resolve().parents[2]
REFERENCE3 = REPO / "docs" / "reference" / "fmi3"
REGENERATE = "run `make docs` (or `cosim doc models-fmi3.ssp --output-dir docs/reference/fmi3` after `make build`)"


@pytest.fixture(scope="module")
def built_ssp3(build_fmu3, tmp_path_factory) -> Path:
    """models-fmi3.ssp packed from the session's FMI 3.0 editions, as ``make build`` packs it."""
    fmus = {name: build_fmu3(name) for name in FMUS}
    return pack_ssp(fmus, tmp_path_factory.mktemp("docs-ssp3") / "models-fmi3.ssp")


def test_committed_fmi3_reference_matches_the_built_fmus(built_ssp3):
    pages = render_reference([built_ssp3])
    committed = sorted(p.name for p in REFERENCE3.glob("*.md"))
    assert committed == sorted(pages), (
        f"docs/reference/fmi3 has {committed}, the FMUs give {sorted(pages)}; {REGENERATE}"
    )
    stale = stale_pages(pages, REFERENCE3)
    assert not stale, f"docs/reference/fmi3 is out of date: {', '.join(stale)}; {REGENERATE}"


def test_every_variable_of_every_fmi3_fmu_is_in_its_page(build_fmu3):
    from fmpy import read_model_description

    titles = dict(CAUSALITIES)
    for name in FMUS:
        path = build_fmu3(name)
        md = read_model_description(str(path))
        page = render_fmu_page(read_fmu_doc(path))
        assert "| FMI version | 3.0 |" in page and "x86_64-linux" in page
        for v in md.modelVariables:
            row = f"| `{v.name}` | {v.valueReference} | {v.type} | {v.unit or ''} |"
            assert row in page, f"{path.name}: {v.name} ({titles[v.causality]}) not in its page as {row!r}"


MD3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Three" instantiationToken="{tok}"
    generationDateAndTime="2024-01-01T00:00:00Z">
  <CoSimulation modelIdentifier="Three" canGetAndSetFMUState="true"/>
  <UnitDefinitions><Unit name="deg"><BaseUnit rad="1" factor="0.0174532925199433"/></Unit></UnitDefinitions>
  <TypeDefinitions><Float64Type name="Angle" unit="deg" min="-180" max="180"/></TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent"/>
    <Float64 name="angle" valueReference="7" causality="input" declaredType="Angle" start="0"/>
    <Int32 name="n" valueReference="8" causality="parameter" variability="fixed" start="3"/>
    <String name="label" valueReference="9" causality="parameter" variability="fixed"><Start value="a b"/></String>
    <Float64 name="vec" valueReference="10" causality="local"><Dimension start="3"/></Float64>
    <Float64 name="y" valueReference="11" causality="output"/>
    <Boolean name="flag" valueReference="12" causality="output"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="11" dependencies="7"/>
    <Output valueReference="12"/>
  </ModelStructure>
</fmiModelDescription>
"""


def test_page_of_a_hand_written_fmi3_model_description(tmp_path):
    path = tmp_path / "three.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", MD3)
        zf.writestr("binaries/x86_64-linux/Three.so", b"")
    page = render_fmu_page(read_fmu_doc(path))
    assert "| `angle` | 7 | Float64 (Angle) | deg | 0 | [-180, 180] | continuous |  |" in page  # from the type
    assert "| `n` | 8 | Int32 |  | 3 | fixed |" in page
    assert "| `label` | 9 | String |  | a b | fixed |" in page  # <Start value=...> child
    assert "| `vec` | 10 | Float64[] |" in page  # an array
    assert "| `flag` | 12 | Boolean |  |  | discrete |" in page  # non-float variability defaults to discrete
    assert "| `y` | `angle` |" in page  # dependencies by value reference
    assert "| `flag` | every input (no `dependencies` attribute: the FMI 3.0 default) |" in page
    assert "| `canGetAndSetFMUState` | true |" in page and "| `hasEventMode` | false (default) |" in page
    assert "| binaries | x86_64-linux |" in page
    assert "{tok}" not in page and "2024" not in page  # no build stamps


def test_cosim_doc_on_an_fmi3_fmu_and_check(build_fmu3, tmp_path):
    fmu = build_fmu3("eso")
    out = tmp_path / "ref"
    assert main(["doc", str(fmu), "--output-dir", str(out)]) == 0
    assert main(["doc", str(fmu), "--output-dir", str(out), "--check"]) == 0
    assert "| FMI version | 3.0 |" in (out / "NonlinearEso.md").read_text(encoding="utf-8")
