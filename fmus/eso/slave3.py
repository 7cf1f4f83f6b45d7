"""pythonfmu3 slave of Han's nonlinear ESO: the FMI 3.0 edition of ``NonlinearEso.fmu``.

Staged by ``fmus/build3.py`` as ``ifntsm_eso_fmi3_slave.py``. The FMU's package ``ifntsm_eso_fmi3`` carries the same
core modules as the FMI 2.0 edition, ``fmus/fmi3_support.py`` as its ``fmi_support`` and ``fmus/eso/slave.py`` as
its module ``slave`` (imports renamed to ``ifntsm_eso_fmi3``): the class imported below is therefore the FMI 2.0
edition's slave class, variables and hooks, built on pythonfmu3. This script only names it for pythonfmu3, which
looks for a class whose bases name ``Fmi3Slave``.
"""

from __future__ import annotations

from ifntsm_eso_fmi3.fmi_support import Fmi3Edition
from ifntsm_eso_fmi3.slave import NonlinearEso as _Slave
from pythonfmu3 import Fmi3Slave


class NonlinearEso(Fmi3Edition, _Slave, Fmi3Slave):
    __doc__ = _Slave.__doc__
    USES_START_TIME = False  # its outputs depend on its inputs and state alone
