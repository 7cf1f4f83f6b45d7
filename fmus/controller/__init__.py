"""Core of the IFNTSM attitude controller FMU: sliding surfaces, control laws and parameters (no FMI here).

Modules import each other relatively, so the same files run as ``fmus.controller`` in the tests and as the
bundled ``ifntsm_controller`` package inside ``IfntsmController.fmu``.
"""
