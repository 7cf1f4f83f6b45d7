"""Benchmarks of the co-simulation against its limits (scripts that print figures; not tests, see ``bench.py``)."""
