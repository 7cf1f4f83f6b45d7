"""Core of the nonlinear extended state observer FMU: fal, observer dynamics and parameters (no FMI here).

Modules import each other relatively, so the same files run as ``fmus.eso`` in the tests and as the bundled
``ifntsm_eso`` package inside ``NonlinearEso.fmu``.
"""
