"""P_X of eq. (6) for the controller core: in the repository, ``fmus/kinematics.py`` re-exported.

The builder bundles ``fmus/kinematics.py`` itself as ``ifntsm_controller/kinematics.py`` in place of this file
(``fmus.build.FMUS``), so ``law.py``'s relative import reads the same code here and inside the FMU.
"""

from fmus.kinematics import body_rates, euler_rates_tan, rate_product

__all__ = ["body_rates", "euler_rates_tan", "rate_product"]
