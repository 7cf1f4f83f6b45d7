"""Campaigns: parameter sweeps and Monte Carlo over any SSP, from one core to a Dask cluster.

Each run is a full co-simulation of the SSP with its own parameter values; a metrics plug-in
(:mod:`campaigns.metrics`) turns its result into a few numbers, written with the parameters and a status to one
table. The package knows nothing of the aircraft: the paper's metrics are one plug-in (``cosim.metrics`` entry
point ``paper``), and a built-in ``generic`` one works on any SSP.

Modules, from the data up:

- :mod:`campaigns.spec`: what is varied (grids, distributions, variants) and the deterministic list of runs;
- :mod:`campaigns.metrics`: the plug-in interface, the registry and the generic plug-in;
- :mod:`campaigns.worker`: one loaded SSP running one task after another (local processes and Dask workers);
- :mod:`campaigns.executor`, :mod:`campaigns.cluster`: local worker processes, a Dask cluster;
- :mod:`campaigns.store`: the campaign folder (journal, table, resume);
- :mod:`campaigns.stats`, :mod:`campaigns.plots`, :mod:`campaigns.summary`: the numbers, the figures, summary.md;
- :mod:`campaigns.run`: :func:`~campaigns.run.run_campaign`, the one entry point of the library;
- :mod:`campaigns.cli`: ``cosim sweep`` and ``cosim montecarlo`` (the only module importing the orchestrator CLI).

Nothing is imported here, so that ``cosim`` (which imports :mod:`campaigns.cli` to register its subcommands)
starts without loading the campaign machinery.
"""
