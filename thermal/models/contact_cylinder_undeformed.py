r"""A cylinder of the contact disc over the undeformed centre distance,
``"contact_cylinder_undeformed"`` (the geometry of YADE ThermalEngine's
``useHertzMethod=True``).

A cylinder of the contact cross-section :math:`\pi a^2` and of the length
:math:`r_i + r_j`, of the series conductivity :math:`k_s`:

.. math:: G = \frac{k_s\, \pi a^2}{r_i + r_j}

With the contact radius model ``"hertz"`` (:math:`a^2 = R^*\delta`, Hertz's
contact radius from the overlap) it is the conductance YADE's ``useHertzMethod``
intends. YADE takes :math:`a` from the normal force instead, as
:math:`a = \big(3 |F_n|^2 (1/r_i + 1/r_j) / (4 E^*)\big)^{1/3}` with
:math:`E^* = \bar E / (1 - \bar\nu^2)` (means of the two materials' moduli and
Poisson ratios): the squared force and the inverse radius make it differ from
Hertz's :math:`a = (3 F_n R^*/(4 E^*))^{1/3}` (and it is not a length);
:func:`thermal.conductance.yade_hertz_contact_radius` reproduces it.
YADE also uses the arithmetic mean of the conductivities instead of the series one
(equal when :math:`k_i = k_j`).

References
----------
.. [1] Caulk, R. & Chareyre, B. (2019). Proceedings of DEM8, Enschede (YADE's
   ThermalEngine, ``useHertzMethod``).
.. [2] Johnson, K. L. (1985). Contact Mechanics. Cambridge University Press, §4.2.
"""

import numpy as np

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`k_s \\pi a^2 / (r_i + r_j)` [W/K] (see the module docstring)."""
    return ks * np.pi * a2 / (ri + rj)


MODEL = ConductanceModel("contact_cylinder_undeformed", conductance,
                         "Caulk & Chareyre (2019), DEM8 (YADE ThermalEngine useHertzMethod)")
