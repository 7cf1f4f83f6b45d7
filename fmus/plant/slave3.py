"""pythonfmu3 slave of the BWB aircraft plant: the FMI 3.0 edition of ``BwbAircraft.fmu``.

Staged by ``fmus/build3.py`` as ``ifntsm_plant_fmi3_slave.py``. The FMU's package ``ifntsm_plant_fmi3`` carries the
same core modules as the FMI 2.0 edition, ``fmus/fmi3_support.py`` as its ``fmi_support`` and
``fmus/plant/slave.py`` as its module ``slave`` (imports renamed to ``ifntsm_plant_fmi3``): the class imported below
is therefore the FMI 2.0 edition's slave class, variables and hooks, built on pythonfmu3. This script only names it
for pythonfmu3, which looks for a class whose bases name ``Fmi3Slave``. ``USES_START_TIME`` stays true: its outputs
at t0 follow the time-scheduled uncertainty (t_uncertainty).
"""

from __future__ import annotations

from ifntsm_plant_fmi3.fmi_support import Fmi3Edition
from ifntsm_plant_fmi3.slave import BwbAircraft as _Slave
from pythonfmu3 import Fmi3Slave


class BwbAircraft(Fmi3Edition, _Slave, Fmi3Slave):
    __doc__ = _Slave.__doc__
