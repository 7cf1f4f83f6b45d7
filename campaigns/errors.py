"""The campaigns' error: one type, in the orchestrator's family, so that the ``cosim`` CLI prints it on one line
and exits 1 (usage errors found by argparse exit 2 before any of these is raised)."""

from __future__ import annotations

from orchestrator import CosimError


class CampaignError(CosimError, ValueError):
    """A campaign cannot be set up or continued (bad specification, folder in the way, spec changed)."""
