"""Shared fixtures: FMUs are built once per test session into a temporary folder, each in its own process."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

from fmus.build import build_fmus

# test_fmus (the small test FMUs, built once per session) and private_tmp, for every tier
pytest_plugins = ["testkit.fixtures"]

# Deterministic property tests: the same examples on every run and machine (CI must not flake on a new seed or a
# slow, shared core); `make fuzz` and COSIM_FUZZ_EXAMPLES explore further.
settings.register_profile("cosim", derandomize=True, deadline=None, database=None)
settings.load_profile("cosim")


@pytest.fixture(scope="session")
def build_fmu(tmp_path_factory):
    """``build_fmu("plant") -> Path`` of the built FMU; builds on first use and caches for the session."""
    dest = tmp_path_factory.mktemp("fmus")
    cache: dict[str, Path] = {}

    def _build(name: str) -> Path:
        if name not in cache:
            cache[name] = build_fmus(dest, [name])[name]
        return cache[name]

    return _build


@pytest.fixture(scope="session")
def build_fmu3(tmp_path_factory):
    """``build_fmu3("plant") -> Path`` of the FMU's FMI 3.0 edition (``fmus.build3``); built once per session."""
    from fmus.build3 import build_fmus3

    dest = tmp_path_factory.mktemp("fmus_fmi3")
    cache: dict[str, Path] = {}

    def _build(name: str) -> Path:
        if name not in cache:
            cache[name] = build_fmus3(dest, [name])[name]
        return cache[name]

    return _build
