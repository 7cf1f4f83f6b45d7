"""pythonfmu3 slave of the sensor suite: the FMI 3.0 edition of ``SensorSuite.fmu``.

Staged by ``fmus/build3.py`` as ``ifntsm_sensors_fmi3_slave.py``. The FMU's package ``ifntsm_sensors_fmi3`` carries
the same core modules as the FMI 2.0 edition, ``fmus/fmi3_support.py`` as its ``fmi_support`` and
``fmus/sensors/slave.py`` as its module ``slave`` (imports renamed to ``ifntsm_sensors_fmi3``): the class imported
below is therefore the FMI 2.0 edition's slave class, variables and hooks, built on pythonfmu3. This script only
names it for pythonfmu3, which looks for a class whose bases name ``Fmi3Slave``. ``USES_START_TIME`` stays true: its
samples are taken on a time grid.
"""

from __future__ import annotations

from ifntsm_sensors_fmi3.fmi_support import Fmi3Edition
from ifntsm_sensors_fmi3.slave import SensorSuite as _Slave
from pythonfmu3 import Fmi3Slave


class SensorSuite(Fmi3Edition, _Slave, Fmi3Slave):
    __doc__ = _Slave.__doc__
