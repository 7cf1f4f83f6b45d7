"""Fixtures of the documentation tests: the project's FMUs built once per session, and models.ssp packed from them."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmus.build import FMUS, pack_ssp


@pytest.fixture(scope="session")
def built_fmus(build_fmu) -> dict[str, Path]:
    """name -> path of every project FMU, built from the current sources (``tests/conftest.py``)."""
    return {name: build_fmu(name) for name in FMUS}


@pytest.fixture(scope="session")
def built_ssp(built_fmus, tmp_path_factory) -> Path:
    """``models.ssp`` packed from the session's FMUs and ``ssp/``, exactly as ``make build`` packs it."""
    return pack_ssp(built_fmus, tmp_path_factory.mktemp("docs-ssp") / "models.ssp")
