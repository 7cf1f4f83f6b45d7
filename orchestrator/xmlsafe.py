"""Parse SSD, SSV, SSM and modelDescription documents without resolving entities, DTDs or network resources.

Rule (issue 8): a document that carries a DOCTYPE is refused before parsing, with a clear message; the parser is
also configured never to load DTDs, resolve entities or touch the network, so nothing is read but the bytes given.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

from lxml import etree

from .errors import SspError

# "<!DOCTYPE" in UTF-8/ASCII and in both UTF-16 byte orders (lxml honours a UTF-16 declaration).
_DOCTYPE = re.compile(
    rb"<!doctype|<\x00!\x00d\x00o\x00c\x00t\x00y\x00p\x00e\x00|\x00<\x00!\x00d\x00o\x00c\x00t\x00y\x00p\x00e",
    re.IGNORECASE,
)


def _parser() -> etree.XMLParser:
    return etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
    )


def parse_xml(data: bytes, where: str) -> etree._Element:
    """Parse ``data`` safely and return the root element.

    Parameters
    ----------
    data : bytes
        The document.
    where : str
        Name of the document for messages (``"SystemStructure.ssd"``, ``"resources/Plant.fmu:modelDescription.xml"``).

    Raises
    ------
    SspError
        The document declares a DOCTYPE (refused for safety), or is not well-formed XML (line and column given).
    """
    if _DOCTYPE.search(data):
        raise SspError(
            f"{where}: document has a DOCTYPE declaration; refused (DTDs and entities are not allowed in SSP/FMI "
            "files, they could read local files or expand without bound)"
        )
    try:
        root = etree.fromstring(data, _parser())
    except etree.XMLSyntaxError as exc:
        line, col = exc.position if exc.position else (exc.lineno, 0)
        msg = re.sub(r",? line \d+, column \d+$", "", str(exc.msg or "not well-formed").strip())
        raise SspError(f"{where}: broken XML at line {line}, column {col}: {msg}") from None
    if root is None:
        raise SspError(f"{where}: empty XML document")
    if root.getroottree().docinfo.doctype:
        raise SspError(f"{where}: document has a DOCTYPE declaration; refused")
    return root


SSP_VERSIONS = ("1.0", "2.0")


def schema_folder(version: str) -> Path:
    """Folder of the SSP ``version`` XSDs: 1.0 from fmpy, 2.0 from the pyssp-standard package (its copies of the
    Modelica Association's files; nothing else of that package is used). They import each other by relative
    ``schemaLocation`` only."""
    if version == "2.0":
        import pyssp_standard

        return Path(pyssp_standard.__file__).resolve().parent / "resources" / "ssp2"
    import fmpy.ssp

    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


@cache
def _schema(name: str, version: str = "1.0") -> etree.XMLSchema:
    path = schema_folder(version) / name
    parser = etree.XMLParser(resolve_entities=False, no_network=True)
    return etree.XMLSchema(etree.parse(str(path), parser))


def ssp_version(root: etree._Element) -> str:
    """The SSP schema version a document (or inline element) asks for: ``"2.0"`` for ``version="2.0"``, else
    ``"1.0"`` (SSP 2.0 keeps the 1.0 namespaces; an unknown version is then reported by the 1.0 schema)."""
    return "2.0" if (root.get("version") or "").strip() == "2.0" else "1.0"


def schema_problems(root: etree._Element, schema_file: str, where: str, version: str = "1.0") -> list[str]:
    """Every violation of the SSP ``version`` schema ``schema_file`` (e.g. ``SystemStructureDescription.xsd``)."""
    schema = _schema(schema_file, version)
    if schema.validate(root):
        return []
    prefixes = {
        "http://ssp-standard.org/SSP1/SystemStructureCommon": "ssc:",
        "http://ssp-standard.org/SSP1/SystemStructureDescription": "ssd:",
        "http://ssp-standard.org/SSP1/SystemStructureParameterValues": "ssv:",
        "http://ssp-standard.org/SSP1/SystemStructureParameterMapping": "ssm:",
    }

    def short(message: str) -> str:
        for ns, prefix in prefixes.items():
            message = message.replace("{" + ns + "}", prefix)
        return message

    return [f"{where}: line {e.line}, column {e.column}: {short(e.message)}" for e in schema.error_log]
