"""The committed SSP source (ssp/): schema-valid, typed, and consistent with the FMUs it wires."""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from fmus.build import FMUS

SSP = Path(__file__).resolve().parents[2] / "ssp"
SCHEMA_DIR = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
MODEL_OF = {name: spec.model_identifier for name, spec in FMUS.items()}


def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMA_DIR / name)))


def _ssv_values(path: Path) -> dict[str, tuple[str, str]]:
    """name -> (type tag, value) of every parameter in an .ssv file."""
    root = ET.parse(path).getroot()
    out = {}
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        (value,) = list(p)
        out[p.get("name")] = (value.tag.split("}")[1], value.get("value"))
    return out


@pytest.fixture(scope="module")
def model_descriptions(build_fmu):
    return {comp: read_model_description(str(build_fmu(comp))) for comp in MODEL_OF}


def test_ssd_and_every_ssv_are_schema_valid():
    ssd_schema = _schema("SystemStructureDescription.xsd")
    ssv_schema = _schema("SystemStructureParameterValues.xsd")
    assert ssd_schema.validate(etree.parse(str(SSP / "SystemStructure.ssd"))), ssd_schema.error_log
    files = sorted((SSP / "resources").glob("*.ssv"))
    assert len(files) >= 8
    for f in files:
        assert ssv_schema.validate(etree.parse(str(f))), f"{f.name}: {ssv_schema.error_log}"


def test_every_connector_is_typed_and_exists_in_its_fmu(model_descriptions):
    root = ET.parse(SSP / "SystemStructure.ssd").getroot()
    units = {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    for comp in root.iterfind(".//ssd:Component", NS):
        name = comp.get("name")
        variables = {v.name: v for v in model_descriptions[name].modelVariables}
        assert comp.get("source") == f"resources/{MODEL_OF[name]}.fmu"
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            (typ,) = list(conn)
            var = variables[conn.get("name")]
            assert typ.tag.endswith("}Real") and var.type == "Real", conn.get("name")
            assert var.causality == conn.get("kind"), f"{name}.{conn.get('name')}"
            # the connector's unit is the FMU's (s_* are in the controller's scaled error units: no unit)
            assert typ.get("unit") == var.unit, f"{name}.{conn.get('name')}: {typ.get('unit')} vs {var.unit}"
            assert typ.get("unit") is None or typ.get("unit") in units


def test_component_parameter_sets_name_real_parameters_of_matching_type(model_descriptions):
    root = ET.parse(SSP / "SystemStructure.ssd").getroot()
    for comp in root.iterfind(".//ssd:Component", NS):
        variables = {v.name: v for v in model_descriptions[comp.get("name")].modelVariables}
        for binding in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for pname, (tag, _) in _ssv_values(SSP / binding.get("source")).items():
                var = variables.get(pname)
                assert var is not None, f"{binding.get('source')}: {pname} is not a variable of {comp.get('name')}"
                assert var.causality == "parameter" and var.type == tag, pname


def _same(tag: str, ssv_value: str, start: str) -> bool:
    if tag == "Real":
        return math.isclose(float(ssv_value), float(start), rel_tol=1e-15, abs_tol=0.0)
    if tag == "Boolean":
        return ssv_value.lower() == str(start).lower()
    return int(ssv_value) == int(start)


def test_aircraft_ssv_holds_exactly_the_fmu_defaults(model_descriptions):
    """libcosim applies only a component's first binding (scenario.ssv); aircraft.ssv must then change nothing."""
    variables = {v.name: v for v in model_descriptions["plant"].modelVariables}
    for pname, (tag, value) in _ssv_values(SSP / "resources" / "aircraft.ssv").items():
        assert _same(tag, value, variables[pname].start), pname


@pytest.mark.parametrize("scenario", ["nominal", "uncertain_plus", "uncertain_minus"])
def test_named_scenarios_use_qualified_names_of_existing_parameters(model_descriptions, scenario):
    values = _ssv_values(SSP / "resources" / f"{scenario}.ssv")
    assert values
    for qname in values:
        comp, var = qname.split(".", 1)
        assert var in {v.name for v in model_descriptions[comp].modelVariables}, qname


def test_uncertain_plus_is_the_papers_upper_bound():
    values = {k: float(v) for k, (_, v) in _ssv_values(SSP / "resources" / "uncertain_plus.ssv").items()}
    c_A = 7.8  # Table 1
    assert values["plant.k_I"] == pytest.approx(0.3) and values["plant.k_C"] == pytest.approx(0.3)
    assert [values[f"plant.d{a}_cg"] for a in "xyz"] == pytest.approx([0.1 * c_A, 0.02 * c_A, 0.02 * c_A])
