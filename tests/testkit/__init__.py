"""Test support shared by the test tiers: small FMUs (``fmus/cosimtest_*.py``) and their builder
(:mod:`testkit.buildkit`), SSP writers (:mod:`testkit.sspkit`) and pytest fixtures (:mod:`testkit.fixtures`).

Importable as ``testkit`` because pytest puts ``tests/`` on ``sys.path`` (``pythonpath`` in pyproject.toml).
"""
