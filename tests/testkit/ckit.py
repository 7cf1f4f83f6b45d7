"""Build the C test FMU ``Decay`` (``cfmus/decay.c``) with gcc and the FMI 2.0 headers that ship with fmpy.

One binary, several modelDescriptions: :func:`decay_fmu` writes an FMU with the Co-Simulation interface, the Model
Exchange interface or both, optionally with the flaws some exporters produce (for the ``--validation warn`` tests).
pythonfmu builds Co-Simulation FMUs only and its ``fmi2GetBooleanStatus`` answers no status inquiry, so the FMI
behaviours that need those (Model Exchange, an FMU ending the simulation) are tested on this one.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy

SOURCE = Path(__file__).resolve().parent / "cfmus" / "decay.c"
IDENTIFIER = "Decay"
GUID = "{6b3c1e2a-0d5f-4c7e-9a41-decay0000001}"

_VARIABLES = """
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="calculated"
        description="the state"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="a" valueReference="1" causality="parameter" variability="tunable" description="rate">
        <Real start="1.0" unit="1/s"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="2" causality="parameter" variability="fixed"
        description="initial state"><Real start="1.0" unit="m"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="3" causality="input" variability="continuous"
        description="forcing"><Real start="0.0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="4" causality="local" variability="continuous"
        initial="calculated"><Real derivative="1" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="t_kick" valueReference="5" causality="parameter" variability="fixed"
        description="time event: x jumps to x_kick (none when negative)"><Real start="-1.0" unit="s"/></ScalarVariable>
    <ScalarVariable name="x_kick" valueReference="6" causality="parameter" variability="fixed">
        <Real start="0.0" unit="m"/></ScalarVariable>
    <ScalarVariable name="t_end" valueReference="7" causality="parameter" variability="fixed"
        description="Co-Simulation: the FMU ends the simulation here (none when 0)"><Real start="0.0" unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="time_out" valueReference="8" causality="output" variability="continuous"
        initial="calculated"><Real unit="s"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="0" causality="parameter" variability="fixed"
        description="0: end with fmi2Terminated, 1: a plain discard"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="1" causality="output" variability="discrete" initial="calculated">
        <Integer/></ScalarVariable>
    <ScalarVariable name="label" valueReference="0" causality="parameter" variability="fixed">
        <String start="decay"/></ScalarVariable>
    <ScalarVariable name="tag" valueReference="1" causality="output" variability="discrete" initial="calculated">
        <String/></ScalarVariable>
"""

_STRUCTURE = """
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="9" dependencies=""/>
      <Unknown index="11" dependencies=""/><Unknown index="13" dependencies=""/></Outputs>
    <Derivatives><Unknown index="5" dependencies="1 4"/></Derivatives>
    <InitialUnknowns><Unknown index="1"/><Unknown index="5"/><Unknown index="9"/><Unknown index="11"/>
      <Unknown index="13"/></InitialUnknowns>
"""

#: flaw name -> (old text, new text) in the modelDescription: what some exporters write and fmpy's
#: ``validate=False`` runs anyway
FLAWS = {
    "integer_continuous": (
        '<ScalarVariable name="steps" valueReference="1" causality="output" variability="discrete"',
        '<ScalarVariable name="steps" valueReference="1" causality="output" variability="continuous"',
    ),
    "calculated_with_start": (
        'initial="calculated"><Real unit="s"/>',
        'initial="calculated"><Real start="0" unit="s"/>',
    ),
    "constant_parameter": (
        'name="mode" valueReference="0" causality="parameter" variability="fixed"',
        'name="mode" valueReference="0" causality="parameter" variability="constant" initial="exact"',
    ),
}


def model_description(interfaces: str = "cs", *, flaws: tuple[str, ...] = (), variable_step: bool = True) -> str:
    """modelDescription.xml of ``Decay``: ``interfaces`` is ``"cs"``, ``"me"`` or ``"both"``."""
    me = f'<ModelExchange modelIdentifier="{IDENTIFIER}"/>'
    step = str(variable_step).lower()
    cs = f'<CoSimulation modelIdentifier="{IDENTIFIER}" canHandleVariableCommunicationStepSize="{step}"/>'
    parts = {"cs": cs, "me": me, "both": me + cs}[interfaces]
    text = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="Decay" guid="{GUID}" '
        f'numberOfEventIndicators="0" variableNamingConvention="structured">{parts}'
        '<UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>'
        '<Unit name="s"><BaseUnit s="1"/></Unit><Unit name="1/s"><BaseUnit s="-1"/></Unit></UnitDefinitions>'
        '<DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>'
        f"<ModelVariables>{_VARIABLES}</ModelVariables><ModelStructure>{_STRUCTURE}</ModelStructure>"
        "</fmiModelDescription>\n"
    )
    for flaw in flaws:
        old, new = FLAWS[flaw]
        assert old in text, flaw
        text = text.replace(old, new, 1)
    return text


def compile_decay(dest: Path) -> Path:
    """Compile ``decay.c`` into ``dest/Decay.so`` (once per destination)."""
    lib = Path(dest) / f"{IDENTIFIER}{fmpy.sharedLibraryExtension}"
    if not lib.exists():
        if shutil.which("gcc") is None:
            raise RuntimeError("gcc is needed to build the C test FMU")
        headers = Path(fmpy.__file__).resolve().parent / "c-code"
        lib.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            ["gcc", "-shared", "-fPIC", "-O1", "-I", str(headers), "-o", str(lib), str(SOURCE), "-lm"],
            check=True,
            capture_output=True,
        )
    return lib


def decay_fmu(
    dest: Path, interfaces: str = "cs", *, flaws: tuple[str, ...] = (), name: str | None = None, variable_step=True
) -> Path:
    """``dest/<name>.fmu``: the compiled binary with the chosen interfaces' modelDescription."""
    dest = Path(dest)
    lib = compile_decay(dest / "_build")
    fmu = dest / f"{name or 'Decay_' + interfaces}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", model_description(interfaces, flaws=flaws, variable_step=variable_step))
        zf.write(lib, f"binaries/{fmpy.platform}/{lib.name}")
    return fmu
