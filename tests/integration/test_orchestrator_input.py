"""Malformed and hostile input: every case gets one clear message, nothing unsafe is extracted or parsed."""

from __future__ import annotations

import logging
import re
import stat
import zipfile
from pathlib import Path

import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import ArchiveLimits, CosimError, SspError, ValidationError, load_ssp

pytestmark = pytest.mark.usefixtures("private_tmp")


def _problems(exc: pytest.ExceptionInfo) -> str:
    return str(exc.value)


def gain_only_ssp(tmp_path: Path, fmu: Path, folder: str = "ssp") -> Path:
    root = k.system("root", [k.component("gain", "Gain.fmu", [k.connector("u", "input")])])
    return k.write_ssp_dir(tmp_path / folder, k.ssd(root), {"gain": fmu})


# ------------------------------------------------------------------------------------- SSP files


def test_not_a_zip(tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_text("this is not a zip")
    with pytest.raises(SspError, match=r"bad\.ssp: not a zip archive"):
        load_ssp(bad)


def test_missing_file(tmp_path):
    with pytest.raises(SspError, match=r"nothing\.ssp: no such file or directory"):
        load_ssp(tmp_path / "nothing.ssp")


def test_no_system_structure_ssd(tmp_path, test_fmus):
    folder = write(tmp_path, signal_gain_ssd(), test_fmus)
    (folder / "SystemStructure.ssd").rename(folder / "VariantB.ssd")
    zipped = k.zip_dir(folder, tmp_path / "v.ssp")
    with pytest.raises(
        SspError,
        match=r"v\.ssp: no SystemStructure\.ssd in the SSP \(found: VariantB\.ssd; "
        r"choose one with --ssd\)",
    ):
        load_ssp(zipped)
    with load_ssp(zipped, ssd="VariantB.ssd") as system:  # an SSD variant by name...
        assert len(system.components) == 2
    with load_ssp(folder / "VariantB.ssd") as system:  # ... or by path
        assert len(system.components) == 2


def test_broken_xml_gives_line_and_column(tmp_path, test_fmus):
    text = signal_gain_ssd().replace("</ssd:Elements>", "</ssd:Elemnts>")
    with pytest.raises(
        SspError,
        match=r"SystemStructure\.ssd: broken XML at line 2, column \d+: Opening and "
        r"ending tag mismatch",
    ):
        load_ssp(write(tmp_path, text, test_fmus))


def test_schema_violations_are_all_listed(tmp_path, test_fmus):
    text = signal_gain_ssd().replace('source="resources/Gain.fmu"', 'sorce="resources/Gain.fmu"')
    text = text.replace('kind="output"', 'kind="outgoing"', 1)
    with pytest.raises(ValidationError, match="is not valid against the SSP 1.0 schema") as info:
        load_ssp(write(tmp_path, text, test_fmus))
    problems = info.value.problems
    assert len(problems) == 3, problems  # unknown attribute 'sorce', missing 'source', bad 'kind' value
    assert any("'sorce' is not allowed" in p for p in problems)
    assert any("'source' is required" in p for p in problems)
    assert any("'outgoing' is not an element of the set" in p for p in problems)
    assert all(re.search(r"line \d+, column \d+", p) for p in problems)


@pytest.mark.parametrize(
    "doctype",
    [
        '<!DOCTYPE x [<!ENTITY secret SYSTEM "file:///etc/passwd">]>',
        '<!DOCTYPE x [<!ENTITY a "lol"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;">]>',
        '<!DOCTYPE x SYSTEM "http://example.invalid/evil.dtd">',
    ],
)
def test_ssd_with_a_doctype_is_refused_before_parsing(tmp_path, test_fmus, doctype):
    text = signal_gain_ssd().replace('name="test"', 'name="&secret;"')
    text = text.replace("?>\n", "?>\n" + doctype + "\n", 1)
    with pytest.raises(SspError, match=r"SystemStructure\.ssd: document has a DOCTYPE declaration; refused") as info:
        load_ssp(write(tmp_path, text, test_fmus))
    assert "root:" not in str(info.value)


def test_ssv_and_model_description_with_a_doctype_are_refused(tmp_path, test_fmus):
    xxe = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY s SYSTEM "file:///etc/passwd">]>\n'
    files = {
        "resources/evil.ssv": k.parameter_set({"k": ("Real", 1.0)}).replace(
            '<?xml version="1.0" encoding="UTF-8"?>\n', xxe
        )
    }
    ssp = write(tmp_path, signal_gain_ssd(gain_binds=[k.file_binding("resources/evil.ssv")]), test_fmus, files=files)
    with pytest.raises(ValidationError, match=r"resources/evil\.ssv: document has a DOCTYPE declaration; refused"):
        load_ssp(ssp)
    evil = k.crafted_fmu(
        test_fmus["gain"],
        tmp_path / "Gain.fmu",
        lambda xml: xml.replace(b"?>\n", b"?>\n<!DOCTYPE x SYSTEM 'file:///etc/passwd'>\n", 1),
    )
    with pytest.raises(ValidationError, match=r"Gain\.fmu:modelDescription\.xml: document has a DOCTYPE"):
        load_ssp(gain_only_ssp(tmp_path, evil))


def test_unsupported_references(tmp_path, test_fmus):
    text = signal_gain_ssd().replace('source="resources/Gain.fmu"', 'source="../Gain.fmu"')
    with pytest.raises(ValidationError) as info:
        load_ssp(write(tmp_path, text, test_fmus))
    text = _problems(info)
    assert "component 'gain': source '../Gain.fmu' leaves the SSP folder; refused" in text


# ------------------------------------------------------------------------------------------- FMUs


@pytest.mark.parametrize(
    ("transform", "expected"),
    [
        (
            lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"'),
            r"Gain\.fmu: FMI 1\.0 FMU; only FMI 2\.0 FMUs \(Co-Simulation or Model Exchange\) are supported",
        ),
        (
            lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"'),
            r"Gain\.fmu: invalid FMI 3\.0 modelDescription\.xml: .*'guid' is not allowed\. \(and \d+ more",
        ),
        (
            lambda x: x.replace(b"<ModelVariables>", b"<ModelVariablez>", 1),
            r"Gain\.fmu:modelDescription\.xml: broken XML at line \d+, column \d+",
        ),
    ],
)
def test_unsupported_or_broken_fmus(tmp_path, test_fmus, transform, expected):
    fmu = k.crafted_fmu(test_fmus["gain"], tmp_path / "Gain.fmu", transform)
    with pytest.raises(ValidationError, match=r"component 'gain': resources/" + expected):
        load_ssp(gain_only_ssp(tmp_path, fmu))


def test_missing_corrupt_or_binaryless_fmu(tmp_path, test_fmus):
    folder = write(tmp_path, signal_gain_ssd(), test_fmus, ["signal"])
    with pytest.raises(ValidationError, match=r"component 'gain': FMU 'resources/Gain\.fmu' not found in the SSP"):
        load_ssp(folder)
    (folder / "resources" / "Gain.fmu").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(ValidationError, match=r"component 'gain': resources/Gain\.fmu: not a zip archive"):
        load_ssp(folder)
    k.crafted_fmu(test_fmus["gain"], folder / "resources" / "Gain.fmu", drop="modelDescription.xml")
    with pytest.raises(ValidationError, match=r"resources/Gain\.fmu: not an FMU \(no modelDescription\.xml"):
        load_ssp(folder)
    k.crafted_fmu(test_fmus["gain"], folder / "resources" / "Gain.fmu", drop="binaries/linux64")
    with pytest.raises(
        ValidationError,
        match=r"no binary for this platform \(binaries/linux64/Gain\.so\); "
        r"the FMU has: win64",
    ):
        load_ssp(folder)


# ------------------------------------------------------------------------------------------ wiring


def test_wiring_problems_are_all_listed_with_component_and_connector(tmp_path, test_fmus):
    sig = k.component("signal", "Signal.fmu", [k.connector("y", "output"), k.connector("count", "input", "Integer")])
    sig2 = k.component("signal2", "Signal.fmu", [k.connector("y", "output")])
    gain = k.component(
        "gain",
        "Gain.fmu",
        [
            k.connector("u", "input"),
            k.connector("uu", "input"),
            k.connector("y", "output", "Integer"),
            k.connector("n", "input", "Integer"),
        ],
    )
    root = k.system(
        "root",
        [sig, sig2, gain],
        [
            k.connection("signal.y", "gain.u"),
            k.connection("signal2.y", "gain.u"),  # driven twice
            k.connection("signal.y", "gain.w"),  # undeclared connector
            k.connection("signal2.y", "gain.y"),  # output to output
            k.connection("signal.y", "gain.n"),  # Real to Integer
        ],
    )
    with pytest.raises(ValidationError) as info:
        load_ssp(write(tmp_path, k.ssd(root), test_fmus))
    problems = info.value.problems
    expected = [
        "connection signal.y -> gain.w: element 'gain' has no connector 'w' (declare it",
        "connection signal2.y -> gain.y: both ends are outputs (an output is wired to an output)",
        "'gain.u' is driven by 2 connections (signal.y -> gain.u; signal2.y -> gain.u)",
        "component 'signal', connector 'count': kind 'input' does not match the FMU variable's causality 'output'",
        "component 'signal', connector 'count': kind 'input' does not match",
        "component 'gain', connector 'uu': no variable 'uu' in resources/Gain.fmu (did you mean 'u'?)",
        "component 'gain', connector 'y': type Integer does not match the FMU variable's type Real",
        "connection signal.y -> gain.n: type mismatch, Real output to Integer input",
    ]
    for e in expected:
        assert any(e in p for p in problems), (e, problems)
    assert len(problems) == 7, problems


def test_unconnected_inputs_are_notes_unless_declared_as_connectors(tmp_path, test_fmus, caplog):
    with caplog.at_level(logging.INFO, logger="orchestrator"):
        with load_ssp(write(tmp_path, signal_gain_ssd(), test_fmus)) as system:
            assert system.warnings == [
                "component 'gain': input 'n' is not connected (not a connector of the SSD); it keeps its start "
                "value 0 unless a parameter sets it",
                "component 'gain': input 'enable' is not connected (not a connector of the SSD); it keeps its "
                "start value True unless a parameter sets it",
            ]
    # left out of the SSD on purpose: reported, but not as a warning on every run
    assert {r.levelno for r in caplog.records if "not connected" in r.getMessage()} == {logging.INFO}


def test_unconnected_declared_connector_is_a_warning(tmp_path, test_fmus, caplog):
    extra = (k.connector("n", "input", "Integer"),)
    with caplog.at_level(logging.INFO, logger="orchestrator"):
        with load_ssp(write(tmp_path / "d", signal_gain_ssd(extra_gain_connectors=extra), test_fmus)) as system:
            assert system.warnings[0] == (
                "component 'gain': input 'n' is not connected; it keeps its start value 0 unless a parameter sets it"
            )
    levels = {r.getMessage().split("'")[3]: r.levelno for r in caplog.records if "not connected" in r.getMessage()}
    assert levels == {"n": logging.WARNING, "enable": logging.INFO}


# ---------------------------------------------------------------------------------------- archives


def _zip_with(tmp_path: Path, name: str, entries: list[tuple[zipfile.ZipInfo | str, bytes]]) -> Path:
    folder = tmp_path / "base"
    path = tmp_path / name
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        if folder.exists():
            for p in sorted(folder.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(folder).as_posix())
        for info, data in entries:
            zf.writestr(info, data)
    return path


def _symlink(name: str, target: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.mark.parametrize(
    ("entry", "why"),
    [
        ("../evil.txt", "contains '..'"),
        ("resources/../../evil.txt", "contains '..'"),
        ("/tmp/evil.txt", "is an absolute path"),
        ("C:/evil.txt", "has a drive letter or device name"),
        ("..\\evil.txt", "contains '..'"),
        (_symlink("resources/passwd", "/etc/passwd"), "is a symbolic link"),
    ],
)
def test_unsafe_archive_entries_are_refused_and_nothing_is_extracted(tmp_path, test_fmus, entry, why):
    write(tmp_path, signal_gain_ssd(), test_fmus, folder="base")
    ssp = _zip_with(tmp_path, "evil.ssp", [(entry, b"/etc/passwd")])
    name = entry.filename if isinstance(entry, zipfile.ZipInfo) else entry
    with pytest.raises(
        SspError,
        match="unsafe archive entries refused, nothing extracted: '" + re.escape(name) + "' " + re.escape(why),
    ):
        load_ssp(ssp)
    assert not (tmp_path / "evil.txt").exists()


def test_unsafe_entry_inside_an_fmu_is_refused(tmp_path, test_fmus):
    evil = k.crafted_fmu(test_fmus["gain"], tmp_path / "Gain.fmu", extra={"../../evil.txt": b"x"})
    with pytest.raises(ValidationError, match=r"resources/Gain\.fmu: unsafe archive entries refused"):
        load_ssp(gain_only_ssp(tmp_path, evil))


def test_zip_bomb_is_refused_before_extraction(tmp_path, test_fmus):
    write(tmp_path, signal_gain_ssd(), test_fmus, folder="base")
    ssp = _zip_with(tmp_path, "bomb.ssp", [("resources/zeros.bin", bytes(16 * 2**20))])
    with pytest.raises(
        SspError,
        match=r"entry 'resources/zeros\.bin' is compressed \d+ times \(limit 100\); "
        r"refused as a possible zip bomb",
    ):
        load_ssp(ssp, limits=ArchiveLimits(max_ratio=100, ratio_min_bytes=2**20))
    with pytest.raises(SspError, match=r"would unpack to 1\d\.\d MiB, over the limit of 8\.0 MiB; refused"):
        load_ssp(ssp, limits=ArchiveLimits(max_total_bytes=8 * 2**20))
    with pytest.raises(SspError, match=r"is compressed 10\d\d times \(limit 1000\)"):
        load_ssp(ssp)  # the default ratio check covers every entry over 1 MiB: 16 MiB of zeros is ~1030:1
    with load_ssp(ssp, limits=ArchiveLimits(max_ratio=2000)) as system:  # a raised limit lets it through
        assert (system.root / "resources" / "zeros.bin").stat().st_size == 16 * 2**20


def test_errors_name_the_thing_and_never_leak_a_traceback_type(tmp_path, test_fmus):
    # every failure above is a CosimError; a plain ValueError/KeyError here would be a bug
    text = signal_gain_ssd().replace('name="test" version="1.0"', 'name="test" version="3.0"')
    with pytest.raises(CosimError, match="is not valid against the SSP 1.0 schema"):
        load_ssp(write(tmp_path, text, test_fmus))


def test_corrupt_compressed_data_is_a_clear_error(tmp_path):
    # Regression (found by test_orchestrator_fuzz): a damaged deflate stream raised zlib.error out of load_ssp.
    path = tmp_path / "corrupt.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", b"<ssd/>" * 5000)
    data = bytearray(path.read_bytes())
    start = 30 + len("SystemStructure.ssd")  # local header, then the compressed stream
    for i in range(start + 20, start + 60):
        data[i] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(SspError, match=r"corrupt\.ssp: corrupt or unsupported archive entry 'SystemStructure\.ssd'"):
        load_ssp(path)
