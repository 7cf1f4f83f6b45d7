"""Benchmarks of the co-simulation against its performance criteria: scripts that print figures, not tests.

Run them as modules from the repository root (``python -m benchmarks.bench``, ``make bench``); nothing here
edits ``sys.path``. ``bench`` is the whole table of ``docs/performance.md``; ``cores_loop``, ``fmpy_loop`` and
``libcosim_run`` are its configurations (each also runnable alone), ``scenario`` what they share, ``instructions``
the callgrind count, ``master_overhead`` and ``campaign_throughput`` two separate measurements, ``docblock`` the
generated blocks of the Markdown page.
"""
