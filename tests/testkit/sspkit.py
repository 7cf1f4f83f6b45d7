"""Write small SSPs for the orchestrator tests: SSD text from a few building blocks, folders and zips."""

from __future__ import annotations

import shutil
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.sax.saxutils import quoteattr

NS = (
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
    'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"'
)


def connector(name: str, kind: str, type_: str | None = "Real", unit: str | None = None) -> str:
    if type_ is None:
        return f"<ssd:Connector name={quoteattr(name)} kind={quoteattr(kind)}/>"
    u = f" unit={quoteattr(unit)}" if unit else ""
    return f"<ssd:Connector name={quoteattr(name)} kind={quoteattr(kind)}><ssc:{type_}{u}/></ssd:Connector>"


def connectors(items: Iterable[str]) -> str:
    items = list(items)
    return f"<ssd:Connectors>{''.join(items)}</ssd:Connectors>" if items else ""


def inline_values(values: Mapping[str, tuple], prefix: str | None = None) -> str:
    """An inline ``ssd:ParameterBinding`` with ``{name: (type, value[, unit])}``."""
    p = f" prefix={quoteattr(prefix)}" if prefix else ""
    return (
        f"<ssd:ParameterBinding{p}><ssd:ParameterValues>{parameter_set(values, bare=True)}"
        "</ssd:ParameterValues></ssd:ParameterBinding>"
    )


def file_binding(source: str, prefix: str | None = None, mapping: str | None = None) -> str:
    p = f" prefix={quoteattr(prefix)}" if prefix else ""
    m = f"<ssd:ParameterMapping source={quoteattr(mapping)}/>" if mapping else ""
    return f"<ssd:ParameterBinding source={quoteattr(source)}{p}>{m}</ssd:ParameterBinding>"


def bindings(items: Iterable[str]) -> str:
    items = list(items)
    return f"<ssd:ParameterBindings>{''.join(items)}</ssd:ParameterBindings>" if items else ""


def component(name: str, fmu: str, conns: Iterable[str] = (), binds: Iterable[str] = (), **attrs) -> str:
    extra = "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())
    return (
        f'<ssd:Component name={quoteattr(name)} type="application/x-fmu-sharedlibrary" '
        f"source={quoteattr('resources/' + fmu)}{extra}>{connectors(conns)}{bindings(binds)}</ssd:Component>"
    )


def connection(
    start: str, end: str, factor: float | None = None, offset: float | None = None, suppress: bool = False
) -> str:
    def split(ref):
        el, _, con = ref.rpartition(".")
        return (f' startElement="{el}"' if el else "", con)

    (se, sc), (ee, ec) = split(start), split(end)
    ee = ee.replace("startElement", "endElement")
    s = ' suppressUnitConversion="true"' if suppress else ""
    lt = ""
    if factor is not None or offset is not None:
        lt = f'<ssc:LinearTransformation factor="{factor or 1.0}" offset="{offset or 0.0}"/>'
    body = f">{lt}</ssd:Connection>" if lt else "/>"
    return f'<ssd:Connection{se} startConnector="{sc}"{ee} endConnector="{ec}"{s}{body}'


def system(
    name: str,
    elements: Iterable[str],
    conns: Iterable[str] = (),
    sys_connectors: Iterable[str] = (),
    binds: Iterable[str] = (),
    annotations: str = "",
) -> str:
    conns = list(conns)
    cx = f"<ssd:Connections>{''.join(conns)}</ssd:Connections>" if conns else ""
    return (
        f"<ssd:System name={quoteattr(name)}>{connectors(sys_connectors)}{bindings(binds)}"
        f"<ssd:Elements>{''.join(elements)}</ssd:Elements>{cx}{annotations}</ssd:System>"
    )


def units(defs: Mapping[str, dict]) -> str:
    """``{name: {"m": 1, "factor": 0.001}}`` as ``ssd:Units``."""
    out = []
    for name, base in defs.items():
        attrs = "".join(f' {k}="{v}"' for k, v in base.items())
        out.append(f'<ssc:Unit name="{name}"><ssc:BaseUnit{attrs}/></ssc:Unit>')
    return f"<ssd:Units>{''.join(out)}</ssd:Units>" if out else ""


def ssd(
    system_xml: str,
    *,
    start: float | None = 0.0,
    stop: float | None = 1.0,
    step: float | None = 0.01,
    unit_defs: Mapping[str, dict] | None = None,
    name: str = "test",
    oms_step: float | None = None,
) -> str:
    attrs = "".join(f' {k}="{v!r}"' for k, v in (("startTime", start), ("stopTime", stop)) if v is not None)
    ann = ""
    if step is not None:
        ann = (
            '<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
            f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm></ssc:Annotation>'
            "</ssd:Annotations>"
        )
    if oms_step is not None:
        system_xml = system_xml.replace(
            "</ssd:System>",
            '<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations '
            'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd">'
            f'<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" stepSize="{oms_step!r}"/>'
            "</oms:SimulationInformation></oms:Annotations></ssc:Annotation></ssd:Annotations></ssd:System>",
            1,
        )
    exp = f"<ssd:DefaultExperiment{attrs}>{ann}</ssd:DefaultExperiment>"
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} name="{name}" '
        f'version="1.0">{system_xml}{units(unit_defs or {})}{exp}</ssd:SystemStructureDescription>\n'
    )


def parameter_set(values: Mapping[str, tuple], name: str = "params", bare: bool = False) -> str:
    """``{name: (type, value[, unit])}`` as an ``ssv:ParameterSet`` (a whole document unless ``bare``)."""
    ps = []
    for pname, spec in values.items():
        type_, value = spec[0], spec[1]
        if type_ == "Boolean":
            value = "true" if value else "false"
        u = f' unit="{spec[2]}"' if len(spec) > 2 else ""
        ps.append(f'<ssv:Parameter name="{pname}"><ssv:{type_} value="{value}"{u}/></ssv:Parameter>')
    body = (
        f'<ssv:ParameterSet {NS} version="1.0" name="{name}"><ssv:Parameters>{"".join(ps)}'
        "</ssv:Parameters></ssv:ParameterSet>"
    )
    return body if bare else '<?xml version="1.0" encoding="UTF-8"?>\n' + body + "\n"


def parameter_mapping(entries: Iterable[tuple[str, str]]) -> str:
    es = "".join(f'<ssm:MappingEntry source="{s}" target="{t}"/>' for s, t in entries)
    return (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssm:ParameterMapping {NS} version="1.0">{es}'
        "</ssm:ParameterMapping>\n"
    )


def write_ssp_dir(folder: Path, ssd_text: str, fmus: Mapping[str, Path], files: Mapping[str, str] = ()) -> Path:
    """A directory SSP: ``SystemStructure.ssd``, ``resources/<fmu>`` and extra text files."""
    folder = Path(folder)
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(ssd_text)
    for fmu in fmus.values():
        shutil.copy2(fmu, folder / "resources" / Path(fmu).name)
    for rel, text in dict(files).items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    return folder


def zip_dir(folder: Path, target: Path) -> Path:
    """Zip a directory SSP into ``target`` (a ``.ssp`` file)."""
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(Path(folder).rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())
    return target


def crafted_fmu(src: Path, dest: Path, transform=None, drop: str | None = None, extra: dict | None = None) -> Path:
    """Copy of an FMU with its modelDescription transformed, entries dropped or added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if drop and item.filename.startswith(drop):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and transform:
                data = transform(data)
            zout.writestr(item, data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return dest
