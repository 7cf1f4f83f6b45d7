"""BWB aircraft plant: a 6-DoF rigid-body model (eq. 1 of the paper) with aerodynamics, actuators, control
allocation, trim and uncertainty injection, in plain numpy/Python (no FMI).

The modules import each other relatively, so the same files work as ``fmus.plant.*`` (tests, benchmarks) and
as the staged package ``ifntsm_plant.*`` inside ``BwbAircraft.fmu``. ``slave.py`` is the thin pythonfmu
wrapper.
"""
