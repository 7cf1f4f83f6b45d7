"""Standards checks of what the project ships: the four FMUs (FMI 2.0) and models.ssp (SSP 1.0).

Every FMU: ``fmpy validate`` finds no problem; modelDescription.xml is valid against the FMI 2.0 XSD that fmpy
ships; every variable has a description; every Real has a unit defined in ``<UnitDefinitions>`` unless it is in
:data:`DIMENSIONLESS` (which is kept exact: an entry that gained a unit, or that does not exist, fails); start
values are present exactly where FMI 2.0 requires them; outputs read in Initialization Mode are already the
initial values (they are InitialUnknowns). models.ssp (packed from ``ssp/`` and these FMUs): the SSD
is valid against the SSP 1.0 XSD, every connector has a type element and a unit defined in ``ssd:Units`` (or is a
dimensionless FMU variable), and every ``.ssv`` inside is valid against the SSV XSD with units matching the FMU's.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from lxml import etree

from fmus.build import FMUS, pack_ssp

FMI2_XSD = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
SSP_XSD = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
SSC_TYPES = {f"{{{NS['ssc']}}}{t}" for t in ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")}

# Real variables without a unit, by design. Only two kinds qualify:
#  - pure numbers: aerodynamic coefficients that multiply no angle or rate (C_L0, C_D0, Cm_0, K_D), the Mach
#    number, relative uncertainties, allocation weights, damping ratios, fal exponents;
#  - the controller's quantities in *scaled error units* (error_scale * e, degrees by default, see
#    fmus/controller/params.py): their unit follows the error_scale parameter and the surface uses fractional
#    powers h/g, so no fixed FMI unit exists; likewise the observer's beta2/beta3 carry rad^(1-alpha)
#    (fractional exponents; FMI BaseUnit exponents are integers).
# Everything with a definite SI unit (rates, moments, inertias, 1/rad derivatives, ...) must carry it.
DIMENSIONLESS: dict[str, dict[str, str]] = {
    "plant": {
        "Ma_0": "Mach number",
        "C_L0": "lift coefficient",
        "C_D0": "drag coefficient",
        "K_D": "induced drag factor (C_D per C_L^2)",
        "Cm_0": "pitching moment coefficient",
        "k_I": "relative inertia uncertainty",
        "k_C": "relative aerodynamic moment uncertainty",
        "w_ie": "allocation weight",
        "w_oe": "allocation weight",
        "w_dr": "allocation weight",
        "zeta_act": "damping ratio of the second-order actuators",
    },
    "sensors": {},
    "controller": {
        "error_scale": "scaled error units per rad (180/pi: degrees); a ratio of angle units",
        "alpha": "surface gain, scaled error units",
        "beta": "surface gain of e_dot^(h/g): fractional power of time",
        "gamma": "surface gain, scaled error units",
        "epsilon_phi": "switching gain, scaled error units/s^2 (follows error_scale)",
        "epsilon_theta": "switching gain, scaled error units/s^2 (follows error_scale)",
        "epsilon_psi": "switching gain, scaled error units/s^2 (follows error_scale)",
        "sigma": "boundary layer on s, scaled error units",
        "s_phi": "sliding variable, scaled error units with fractional powers",
        "s_theta": "sliding variable, scaled error units with fractional powers",
        "s_psi": "sliding variable, scaled error units with fractional powers",
    },
    "eso": {
        "beta2": "gain on fal(e, alpha2): rad^(1-alpha2)/s^2, fractional exponent",
        "beta3": "gain on fal(e, alpha3): rad^(1-alpha3)/s^3, fractional exponent",
        "alpha2": "exponent of fal",
        "alpha3": "exponent of fal",
    },
    "command": {
        "phi_zeta": "prefilter damping ratio",
        "theta_zeta": "prefilter damping ratio",
        "psi_zeta": "prefilter damping ratio",
    },
}


def _schema(path: Path) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(path)))


def _model_description(fmu: Path) -> etree._Element:
    with zipfile.ZipFile(fmu) as zf:
        return etree.fromstring(zf.read("modelDescription.xml"))


@pytest.fixture(scope="module")
def fmus(build_fmu) -> dict[str, Path]:
    return {name: build_fmu(name) for name in FMUS}


@pytest.fixture(scope="module")
def models_ssp(fmus, tmp_path_factory) -> Path:
    return pack_ssp(fmus, tmp_path_factory.mktemp("ssp") / "models.ssp")


# ------------------------------------------------------------------------------------------------ FMUs


@pytest.mark.parametrize("name", list(FMUS))
def test_fmpy_validate_finds_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name])) == []
    cli = subprocess.run(
        [sys.executable, "-m", "fmpy", "validate", str(fmus[name])], capture_output=True, text=True, timeout=60
    )
    assert cli.returncode == 0, cli.stdout + cli.stderr
    assert "No problems found." in cli.stdout


@pytest.mark.parametrize("name", list(FMUS))
def test_model_description_is_valid_against_the_fmi2_xsd(fmus, name):
    schema = _schema(FMI2_XSD)
    assert schema.validate(etree.ElementTree(_model_description(fmus[name]))), schema.error_log


@pytest.mark.parametrize("name", list(FMUS))
def test_every_variable_has_a_description(fmus, name):
    root = _model_description(fmus[name])
    assert (root.get("description") or "").strip(), f"{name}: the model has no description"
    missing = [sv.get("name") for sv in root.iter("ScalarVariable") if not (sv.get("description") or "").strip()]
    assert missing == [], f"{name}: variables without a description: {missing}"


@pytest.mark.parametrize("name", list(FMUS))
def test_every_real_has_a_defined_unit_or_is_dimensionless_by_design(fmus, name):
    root = _model_description(fmus[name])
    defined = {u.get("name") for u in root.iterfind("UnitDefinitions/Unit")}
    unitless, undefined = [], []
    reals = {}
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        reals[sv.get("name")] = real.get("unit")
        if real.get("unit") is None:
            unitless.append(sv.get("name"))
        elif real.get("unit") not in defined:
            undefined.append(f"{sv.get('name')} [{real.get('unit')}]")
    assert undefined == [], f"{name}: units not in <UnitDefinitions>: {undefined}"
    allowed = DIMENSIONLESS[name]
    assert sorted(set(unitless) - set(allowed)) == [], f"{name}: Real variables without a unit"
    # the allow-list stays exact: no entry for a variable that is gone or that has a unit now
    stale = {v: reals.get(v, "missing") for v in allowed if reals.get(v, "missing") is not None}
    assert stale == {}, f"{name}: DIMENSIONLESS entries that are not unit-less Reals: {stale}"


def _effective_initial(causality: str, variability: str, initial: str | None) -> str | None:
    """FMI 2.0 section 2.2.7: the ``initial`` a variable has when the attribute is absent (None: not allowed)."""
    if initial is not None:
        return initial
    if causality in ("input", "independent"):
        return None
    if variability == "constant":
        return "exact"
    if causality == "parameter":
        return "exact"
    return "calculated"  # calculatedParameter, output and local (fixed, tunable, discrete, continuous)


@pytest.mark.parametrize("name", list(FMUS))
def test_start_values_where_fmi2_requires_them_and_nowhere_it_forbids(fmus, name):
    problems = []
    for sv in _model_description(fmus[name]).iter("ScalarVariable"):
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        initial = _effective_initial(causality, variability, sv.get("initial"))
        has_start = sv[0].get("start") is not None
        required = initial in ("exact", "approx") or causality in ("input", "parameter") or variability == "constant"
        forbidden = initial == "calculated" or causality == "independent"
        if required and not has_start:
            problems.append(f"{sv.get('name')} ({causality}, initial={initial}) needs a start value")
        if forbidden and has_start:
            problems.append(f"{sv.get('name')} ({causality}, initial={initial}) must not have a start value")
    assert problems == [], f"{name}: {problems}"


# Inputs for the initialization check, by unit and scaled by position (so that, e.g., angle and reference
# differ): away from zero so that a law or observer has something to do, small enough for every FMU to stay in
# its valid range.
INIT_INPUT = {"rad": 0.05, "rad/s": 0.02, "rad/s2": 0.1, "N.m": 1e4}


@pytest.mark.parametrize("name", list(FMUS))
def test_outputs_read_in_initialization_mode_are_the_initial_values(fmus, name, tmp_path):
    """FMI 2.0, section 2.2.8: outputs with initial="calculated" are InitialUnknowns, which the FMU computes in
    Initialization Mode from the parameters and inputs set there. A master that reads them there (libcosim
    does, and propagates them through its initialization iterations) must get the values the FMU starts with,
    not placeholders that change at fmi2ExitInitializationMode without any input changing.
    """
    md = read_model_description(str(fmus[name]))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(str(fmus[name]), unzipdir=str(tmp_path / name)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="init-check",
    )
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal(
            [v.valueReference for v in inputs],
            [INIT_INPUT.get(v.unit, 0.0) * (1 + i / 8) for i, v in enumerate(inputs)],
        )
        in_init = slave.getReal([v.valueReference for v in outputs])
        slave.exitInitializationMode()
        after = slave.getReal([v.valueReference for v in outputs])
        slave.terminate()
    finally:
        slave.freeInstance()
    changed = {
        v.name: (a, b)
        for v, a, b in zip(outputs, in_init, after, strict=True)
        if not np.isclose(a, b, rtol=1e-12, atol=0.0)
    }
    assert changed == {}, f"{name}: outputs (in init mode, after exit) that changed without any input change"


# ------------------------------------------------------------------------------------------ models.ssp


def _read(ssp: Path, entry: str) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf:
        return etree.fromstring(zf.read(entry))


def test_ssd_is_valid_against_the_ssp10_xsd(models_ssp):
    schema = _schema(SSP_XSD / "SystemStructureDescription.xsd")
    ssd = _read(models_ssp, "SystemStructure.ssd")
    assert ssd.get("version") == "1.0"
    assert schema.validate(etree.ElementTree(ssd)), schema.error_log


def _fmu_units(fmus) -> dict[tuple[str, str], str | None]:
    out = {}
    for comp, path in fmus.items():
        for sv in _model_description(path).iter("ScalarVariable"):
            real = sv.find("Real")
            out[(comp, sv.get("name"))] = real.get("unit") if real is not None else None
    return out


def test_every_connector_is_typed_and_has_a_defined_unit(models_ssp, fmus):
    ssd = _read(models_ssp, "SystemStructure.ssd")
    defined = {u.get("name") for u in ssd.iterfind("ssd:Units/ssc:Unit", NS)}
    fmu_units = _fmu_units(fmus)
    problems, n = [], 0
    for comp in ssd.iterfind(".//ssd:Component", NS):
        cname = comp.get("name")
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            n += 1
            where = f"{cname}.{conn.get('name')}"
            types = [c for c in conn if c.tag in SSC_TYPES]
            if len(types) != 1:
                problems.append(f"{where}: {len(types)} type elements")
                continue
            unit = types[0].get("unit")
            if unit is None and conn.get("name") not in DIMENSIONLESS[cname]:
                problems.append(f"{where}: no unit")
            if unit is not None and unit not in defined:
                problems.append(f"{where}: unit {unit} not in ssd:Units")
            if unit != fmu_units[(cname, conn.get("name"))]:
                problems.append(f"{where}: unit {unit} but the FMU says {fmu_units[(cname, conn.get('name'))]}")
    assert n >= 90 and problems == []


def test_every_parameter_set_is_valid_against_the_ssv_xsd_with_the_fmus_units(models_ssp, fmus):
    schema = _schema(SSP_XSD / "SystemStructureParameterValues.xsd")
    ssd = _read(models_ssp, "SystemStructure.ssd")
    bound = {  # .ssv bound to one component: plain names; the named scenarios use component.variable
        b.get("source"): comp.get("name")
        for comp in ssd.iterfind(".//ssd:Component", NS)
        for b in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS)
    }
    fmu_units = _fmu_units(fmus)
    with zipfile.ZipFile(models_ssp) as zf:
        files = sorted(n for n in zf.namelist() if n.endswith(".ssv"))
    assert len(files) >= 8
    problems = []
    for entry in files:
        ssv = _read(models_ssp, entry)
        if not schema.validate(etree.ElementTree(ssv)):
            problems.append(f"{entry}: {schema.error_log}")
        defined = {u.get("name") for u in ssv.iterfind("ssv:Units/ssc:Unit", NS)}
        for p in ssv.iterfind("ssv:Parameters/ssv:Parameter", NS):
            real = p.find("ssv:Real", NS)
            if real is None:
                continue
            key = (bound[entry], p.get("name")) if entry in bound else tuple(p.get("name").split(".", 1))
            if real.get("unit") != fmu_units[key]:
                problems.append(f"{entry}: {p.get('name')} unit {real.get('unit')}, FMU {fmu_units[key]}")
            if real.get("unit") is not None and real.get("unit") not in defined:
                problems.append(f"{entry}: {p.get('name')} unit {real.get('unit')} not in ssv:Units")
    assert problems == []
