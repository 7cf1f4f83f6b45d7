"""Fixtures shared by the orchestrator's integration and CLI tests (imported by their modules/conftest).

``test_fmus`` builds the test FMUs once per session (each in its own process, see ``buildkit``);
``stock_user_fmu`` builds a user's own PID FMU with stock pythonfmu, ``fixed_user_fmu`` is it after
``cosim fmu fix``;
``private_tmp`` sends the orchestrator's temporary directories to a private folder and asserts that the test
left nothing in it.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from . import buildkit
from . import sspkit as k

_BUILT: dict[str, dict[str, Path]] = {}  # module-level: one build even if several test modules import this


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    """``{"mass": Path, "spring": ..., "gain": ..., "signal": ..., "faulty": ...}``"""
    if "fmus" not in _BUILT:
        _BUILT["fmus"] = buildkit.build_test_fmus(tmp_path_factory.mktemp("cosim_test_fmus"))
    return _BUILT["fmus"]


@pytest.fixture(scope="session")
def stock_user_fmu(tmp_path_factory) -> Path:
    """A user's own PID FMU as stock pythonfmu builds it (``fmus/user_pid.py``; not fixed, never modified)."""
    if "user" not in _BUILT:
        _BUILT["user"] = {"pid": buildkit.build_stock_fmu("user_pid", tmp_path_factory.mktemp("stock_user_fmu"))}
    return _BUILT["user"]["pid"]


@pytest.fixture(scope="session")
def fixed_user_fmu(stock_user_fmu, tmp_path_factory) -> Path:
    """The stock user FMU after ``cosim fmu fix`` (``fmus.fix.fix_fmu``), written to a new file."""
    from fmus.fix import fix_fmu

    if "pid" not in _BUILT.setdefault("fixed", {}):
        out = tmp_path_factory.mktemp("fixed_user_fmu") / stock_user_fmu.name
        _BUILT["fixed"]["pid"] = fix_fmu(stock_user_fmu, out).path
    return _BUILT["fixed"]["pid"]


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """Point ``tempfile`` (and TMPDIR for child processes) at an empty folder; fail if anything is left."""
    d = tmp_path / "private_tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    monkeypatch.setenv("TMPDIR", str(d))
    yield d
    left = sorted(p.name for p in d.iterdir())
    assert not left, f"temporary files left behind: {left}"


# ------------------------------------------------------------------------------------ standard systems

M, K_SPRING, C_DAMP, X0, V0 = 1.0, 4.0, 0.4, 1.0, 0.0


def msd_ssd(stop: float = 2.0, step: float = 0.01, spring_first: bool = False) -> str:
    """Mass-spring-damper split across two FMUs: the mass integrates, the spring-damper closes the loop."""
    mass = k.component(
        "mass",
        "Mass.fmu",
        [
            k.connector("F", "input", unit="N"),
            k.connector("x", "output", unit="m"),
            k.connector("v", "output", unit="m/s"),
        ],
    )
    spring = k.component(
        "spring",
        "SpringDamper.fmu",
        [
            k.connector("x", "input", unit="m"),
            k.connector("v", "input", unit="m/s"),
            k.connector("F", "output", unit="N"),
        ],
    )
    elements = [spring, mass] if spring_first else [mass, spring]
    sys_xml = k.system(
        "msd",
        elements,
        [
            k.connection("mass.x", "spring.x"),
            k.connection("mass.v", "spring.v"),
            k.connection("spring.F", "mass.F"),
        ],
    )
    return k.ssd(sys_xml, stop=stop, step=step)


def msd_exact(t):
    """x(t) of m x'' + c x' + k x = 0, x(0) = X0, x'(0) = V0 (underdamped)."""
    import numpy as np

    wn = np.sqrt(K_SPRING / M)
    zeta = C_DAMP / (2.0 * np.sqrt(K_SPRING * M))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return np.exp(-zeta * wn * t) * (X0 * np.cos(wd * t) + (V0 + zeta * wn * X0) / wd * np.sin(wd * t))


def signal_gain_ssd(
    conn: str | None = None,
    *,
    signal_unit: str | None = None,
    gain_unit: str | None = None,
    unit_defs=None,
    stop: float = 1.0,
    step: float = 0.1,
    gain_binds=(),
    signal_binds=(),
    system_binds=(),
    extra_gain_connectors=(),
    extra_connections=(),
) -> str:
    """signal.y -> gain.u (optionally with a transformation given as the connection XML)."""
    sig = k.component(
        "signal",
        "Signal.fmu",
        [
            k.connector("y", "output", unit=signal_unit),
            k.connector("count", "output", "Integer"),
            k.connector("on", "output", "Boolean"),
        ],
        signal_binds,
    )
    gain = k.component(
        "gain",
        "Gain.fmu",
        [k.connector("u", "input", unit=gain_unit), k.connector("y", "output"), *extra_gain_connectors],
        gain_binds,
    )
    conns = [conn or k.connection("signal.y", "gain.u"), *extra_connections]
    return k.ssd(k.system("root", [sig, gain], conns, binds=system_binds), stop=stop, step=step, unit_defs=unit_defs)


def write(tmp_path: Path, ssd_text: str, fmus: dict[str, Path], names=None, files=None, folder="ssp") -> Path:
    """A directory SSP in ``tmp_path/folder`` holding the named test FMUs (all by default)."""
    chosen = {n: p for n, p in fmus.items() if names is None or n in names}
    return k.write_ssp_dir(tmp_path / folder, ssd_text, chosen, files or {})
