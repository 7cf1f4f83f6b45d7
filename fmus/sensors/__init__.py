"""Core of the sensor FMU: lag, transport delay, bias, seeded white noise and quantization (no FMI here).

Modules import each other relatively, so the same files run as ``fmus.sensors`` in the tests and as the bundled
``ifntsm_sensors`` package inside ``SensorSuite.fmu``.
"""
