"""P_X of eq. (6) for the plant core: in the repository, ``fmus/kinematics.py`` re-exported.

The builder bundles ``fmus/kinematics.py`` itself as ``ifntsm_plant/kinematics.py`` in place of this file
(``fmus.build.FMUS``), so the relative imports of ``dynamics.py`` and ``model.py`` read the same code here and
inside the FMU.
"""

from fmus.kinematics import euler_rates, rate_product

__all__ = ["euler_rates", "rate_product"]
