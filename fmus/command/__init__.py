"""Core of the attitude command generator FMU: reference shapes, exact prefilter, parameters (no FMI here).

Modules import each other relatively, so the same files run as ``fmus.command`` in the tests and as the
bundled ``ifntsm_command`` package inside ``AttitudeCommand.fmu``.
"""
