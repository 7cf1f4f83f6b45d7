"""The CLI tests use the orchestrator's test FMUs and fixtures (tests/integration/fmus)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration" / "fmus"))
pytest.register_assert_rewrite("cosim_fixtures")

from cosim_fixtures import private_tmp, test_fmus  # noqa: E402,F401
