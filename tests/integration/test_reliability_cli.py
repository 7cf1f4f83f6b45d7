"""What a user of ``cosim`` sees for each bad input and fault of issue 8: one exact ``error:`` line, exit 1.

Each case builds a small SSP from the test FMUs, runs ``cosim`` in-process and compares the first ``error:``
line of stderr with the expected text (``{ssp}``, ``{csv}``: the paths of the case). FMU log lines
(``[component] ...``) and warnings may come before it; a traceback never does. ``docs/reliability.md`` quotes
these lines; this table is what proves them.
"""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path

import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator.cli import main

pytestmark = pytest.mark.usefixtures("private_tmp")


def _gain_with(tmp: Path, fmus, transform=None, drop=None) -> Path:
    folder = write(tmp, signal_gain_ssd(), fmus)
    k.crafted_fmu(fmus["gain"], folder / "resources" / "Gain.fmu", transform, drop)
    return folder


def _zip_plus(tmp: Path, fmus, entry, data: bytes = b"x") -> Path:
    folder = write(tmp, signal_gain_ssd(), fmus)
    ssp = k.zip_dir(folder, tmp / "evil.ssp")
    with zipfile.ZipFile(ssp, "a") as zf:
        zf.writestr(entry, data)
    return ssp


def _symlink(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def _ssd(tmp: Path, fmus, old: str, new: str) -> Path:
    text = signal_gain_ssd()
    assert old in text
    return write(tmp, text.replace(old, new, 1), fmus)


def _doctype(tmp: Path, fmus, doctype: str) -> Path:
    return _ssd(tmp, fmus, "?>\n", "?>\n" + doctype + "\n")


def _faulty(tmp: Path, fmus, mode: int) -> Path:
    values = {"mode": ("Integer", mode), "t_fault": ("Real", 0.5)}
    root = k.system(
        "root", [k.component("faulty", "Faulty.fmu", [k.connector("y", "output")], [k.inline_values(values)])]
    )
    return write(tmp, k.ssd(root, stop=1.0, step=0.1), fmus, ["faulty"])


def _not_a_zip(tmp: Path, fmus) -> Path:
    (tmp / "bad.ssp").write_text("this is not a zip")
    return tmp / "bad.ssp"


def _no_ssd(tmp: Path, fmus) -> Path:
    folder = write(tmp, signal_gain_ssd(), fmus)
    (folder / "SystemStructure.ssd").rename(folder / "Variant.ssd")
    return k.zip_dir(folder, tmp / "variant.ssp")


def _wiring(tmp: Path, fmus, gain_connectors, conns) -> Path:
    sig = k.component("signal", "Signal.fmu", [k.connector("y", "output"), k.connector("count", "output", "Integer")])
    gain = k.component("gain", "Gain.fmu", gain_connectors)
    return write(tmp, k.ssd(k.system("root", [sig, gain], conns)), fmus)


def _corrupt_fmu(tmp: Path, fmus) -> Path:
    folder = write(tmp, signal_gain_ssd(), fmus)
    (folder / "resources" / "Gain.fmu").write_bytes(b"\x00garbage" * 100)
    return folder


XXE = '<!DOCTYPE x [<!ENTITY secret SYSTEM "file:///etc/passwd">]>'
LAUGHS = '<!DOCTYPE x [<!ENTITY a "lol"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;"><!ENTITY c "&b;&b;&b;&b;&b;&b;">]>'
REFUSED_DOCTYPE = (
    "error: {ssp}/SystemStructure.ssd: document has a DOCTYPE declaration; refused (DTDs and entities are not "
    "allowed in SSP/FMI files, they could read local files or expand without bound)"
)
RUN = ("run", "-o", "{csv}")
AT = "error: {ssp}/SystemStructure.ssd: "  # a directory SSP names its SSD

# id: (build(tmp, fmus) -> ssp path, extra argv, the exact first error line)
CASES = {
    "not-a-zip": (_not_a_zip, ("check",), "error: {ssp}: not a zip archive (File is not a zip file)"),
    "missing-file": (lambda t, f: t / "nothing.ssp", ("check",), "error: {ssp}: no such file or directory"),
    "no-ssd": (
        _no_ssd,
        ("check",),
        "error: {ssp}: no SystemStructure.ssd in the SSP (found: Variant.ssd; choose one with --ssd)",
    ),
    "broken-xml": (
        lambda t, f: _ssd(t, f, "</ssd:Elements>", "</ssd:Elemnts>"),
        ("check",),
        "error: {ssp}/SystemStructure.ssd: broken XML at line 2, column 1077: Opening and ending tag mismatch: "
        "Elements line 2 and Elemnts",
    ),
    "schema": (
        lambda t, f: _ssd(t, f, 'kind="output"', 'kind="outgoing"'),
        ("check",),
        "error: {ssp}/SystemStructure.ssd is not valid against the SSP 1.0 schema: {ssp}/SystemStructure.ssd: "
        "line 2, column 0: Element 'ssd:Connector', attribute 'kind': [facet 'enumeration'] The value 'outgoing' "
        "is not an element of the set {{'input', 'output', 'parameter', 'calculatedParameter', 'inout'}}.",
    ),
    "xxe": (lambda t, f: _doctype(t, f, XXE), ("check",), REFUSED_DOCTYPE),
    "billion-laughs": (lambda t, f: _doctype(t, f, LAUGHS), ("check",), REFUSED_DOCTYPE),
    "external-dtd": (
        lambda t, f: _doctype(t, f, '<!DOCTYPE x SYSTEM "http://example.invalid/evil.dtd">'),
        ("check",),
        REFUSED_DOCTYPE,
    ),
    "dotdot-entry": (
        lambda t, f: _zip_plus(t, f, "../evil.txt"),
        ("check",),
        "error: {ssp}: unsafe archive entries refused, nothing extracted: '../evil.txt' contains '..'",
    ),
    "absolute-entry": (
        lambda t, f: _zip_plus(t, f, "/tmp/evil.txt"),
        ("check",),
        "error: {ssp}: unsafe archive entries refused, nothing extracted: '/tmp/evil.txt' is an absolute path",
    ),
    "drive-entry": (
        lambda t, f: _zip_plus(t, f, "C:/evil.txt"),
        ("check",),
        "error: {ssp}: unsafe archive entries refused, nothing extracted: 'C:/evil.txt' has a drive letter or "
        "device name",
    ),
    "symlink-entry": (
        lambda t, f: _zip_plus(t, f, _symlink("resources/passwd"), b"/etc/passwd"),
        ("check",),
        "error: {ssp}: unsafe archive entries refused, nothing extracted: 'resources/passwd' is a symbolic link",
    ),
    "missing-fmu": (
        lambda t, f: write(t, signal_gain_ssd(), f, ["signal"]),
        ("check",),
        AT + "component 'gain': FMU 'resources/Gain.fmu' not found in the SSP",
    ),
    "corrupt-fmu": (
        _corrupt_fmu,
        ("check",),
        AT + "component 'gain': resources/Gain.fmu: not a zip archive (File is not a zip file)",
    ),
    "fmi-1.0": (
        lambda t, f: _gain_with(t, f, lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')),
        ("check",),
        AT + "component 'gain': resources/Gain.fmu: FMI 1.0 FMU; only FMI 2.0 FMUs (Co-Simulation or Model Exchange) "
        "are supported",
    ),
    "fmi-3.0": (
        lambda t, f: _gain_with(t, f, lambda x: x.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"')),
        ("check",),
        AT + "component 'gain': resources/Gain.fmu: invalid FMI 3.0 modelDescription.xml: ERROR (line 2, column 0): "
        "Element 'fmiModelDescription', attribute 'guid': The attribute 'guid' is not allowed. (and 3 more; "
        "`fmpy validate` lists them)",  # an FMI 2.0 file relabeled 3.0 is read, and refused, as FMI 3.0
    ),
    "no-binary": (
        lambda t, f: _gain_with(t, f, drop="binaries/linux64"),
        ("check",),
        AT + "component 'gain': resources/Gain.fmu: no binary for this platform (binaries/linux64/Gain.so); "
        "the FMU has: win64 (source-code FMUs must be compiled first)",
    ),
    "no-such-connector": (
        lambda t, f: _wiring(t, f, [k.connector("u", "input")], [k.connection("signal.y", "gain.w")]),
        ("check",),
        AT + "{ssp}/SystemStructure.ssd line 2: connection signal.y -> gain.w: element 'gain' has no "
        "connector 'w' (declare it in the element's <ssd:Connectors>)",
    ),
    "type-mismatch": (
        lambda t, f: _wiring(t, f, [k.connector("n", "input", "Integer")], [k.connection("signal.y", "gain.n")]),
        ("check",),
        AT + "connection signal.y -> gain.n: type mismatch, Real output to Integer input",
    ),
    "causality-mismatch": (
        lambda t, f: _wiring(t, f, [k.connector("y", "input")], [k.connection("signal.y", "gain.y")]),
        ("check",),
        AT + "component 'gain', connector 'y': kind 'input' does not match the FMU variable's causality 'output'",
    ),
    "param-type": (
        lambda t, f: write(t, signal_gain_ssd(), f),
        ("check", "--param", "gain.k=fast"),
        AT + "parameter 'gain.k' (from --param): 'fast' is not a valid Real value",
    ),
    "param-range": (
        lambda t, f: write(t, signal_gain_ssd(), f),
        ("check", "--param", "gain.k=12"),
        AT + "parameter 'gain.k' = 12.0 (from --param) is above the FMU's declared maximum 10",
    ),
    "ssd-param-range": (
        lambda t, f: write(t, signal_gain_ssd(gain_binds=[k.inline_values({"k": ("Real", -11.0)})]), f),
        ("check",),
        AT + "parameter 'gain.k' = -11.0 (from inline binding on 'gain') is below the FMU's declared minimum -10",
    ),
    "step-zero": (
        lambda t, f: write(t, signal_gain_ssd(), f),
        (*RUN, "--step", "0"),
        "error: step 0 s must be > 0",
    ),
    "stop-before-start": (
        lambda t, f: write(t, signal_gain_ssd(stop=1.0), f),
        (*RUN, "--start-time", "2"),
        "error: stop time 1 s must be after start time 2 s",
    ),
    "exception": (
        lambda t, f: _faulty(t, f, 2),
        RUN,
        # the FMU's own reason, without pythonfmu's "Fatal py exception encountered: [doStep] ..." wrapper
        "error: faulty: fmi2DoStep returned fatal at t=0.5 s: RuntimeError('deliberate exception at t=0.5') "
        "(results up to the failure in {csv})",
    ),
    "nan": (
        lambda t, f: _faulty(t, f, 3),
        RUN,
        "error: faulty.y: fmi2GetReal returned NaN at t=0.6 s (results up to the failure in {csv})",
    ),
    "inf": (
        lambda t, f: _faulty(t, f, 4),
        RUN,
        "error: faulty.y: fmi2GetReal returned Inf at t=0.6 s (results up to the failure in {csv})",
    ),
    "hang": (
        lambda t, f: _faulty(t, f, 6),
        (*RUN, "--step-timeout", "0.5"),
        "error: faulty: fmi2DoStep did not return within the step time limit of 0.5 s at t=0.5 s (results up to "
        "the failure in {csv})",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_bad_input_or_fault_is_one_error_line(tmp_path, test_fmus, capsys, case):
    build, argv, expected = CASES[case]
    ssp = build(tmp_path, test_fmus)
    csv = tmp_path / "out.csv"
    command, *options = argv
    code = main([command, str(ssp), *(o.format(csv=csv) for o in options)])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 1, err
    assert errors, err
    assert errors[0] == expected.format(ssp=ssp, csv=csv)
    assert "Traceback" not in err
