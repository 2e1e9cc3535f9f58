r"""Contact radius of YADE ThermalEngine's ``useHertzMethod``, from the contact normal
force, ``"yade_hertz_force"``.

.. math:: a = \Big(\frac{3\, F_n^2\, (1/r_i + 1/r_j)}{4 E^*}\Big)^{1/3},
   \qquad E^* = \frac{\bar E}{1 - \bar\nu^2},
   \quad \bar E = \frac{E_i + E_j}{2}, \quad \bar\nu = \frac{\nu_i + \nu_j}{2},

with the contact normal force :math:`F_n` [N] (of the DEM contact law, whatever
it is), the radii [m], Young's moduli [Pa] and Poisson ratios of the two solids.
This is the formula YADE evaluates (Caulk & Chareyre 2019), for reproducing its
results; it is not Hertz's contact radius
:math:`a = (3 F_n R^*/(4 E^*))^{1/3}`, :math:`R^* = r_i r_j/(r_i + r_j)`
(Johnson 1985, §4.2): the force is squared and the radius inverted, so :math:`a`
is not a length (its value "in metres" holds in SI units only) and it does not
follow the overlap of a Hertzian contact law. The physical Hertz radius from the
overlap is the radius model ``"hertz"`` (:math:`a^2 = R^*\delta`). YADE uses it with
the conductance ``"contact_cylinder_undeformed"``, :math:`k_s \pi a^2/(r_i + r_j)`.

The overlap does not determine :math:`a` here: the model's ``radius_squared`` returns
nan, and the contact loops take the conductances computed from the normal forces
(``normal_force``), which :class:`thermal.ThermalParticipant` reads from its
``contact_normal_force`` field (with ``contacts="exchange"``, the route of
:func:`thermal.routes_with_dem` with ``normal_force=True``) and the moduli from its
``young`` and ``poisson`` parameters.

References
----------
.. [1] Caulk, R. & Chareyre, B. (2019). Proceedings of DEM8, Enschede (YADE's
   ThermalEngine, ``useHertzMethod``).
.. [2] Johnson, K. L. (1985). Contact Mechanics. Cambridge University Press, §4.2.
"""

import numpy as np

from coupling._jit import JIT_VECTOR, njit

from .base import RadiusModel


def contact_radius(normal_force, ri, rj, young_i, young_j, poisson_i, poisson_j):
    """:math:`a` [m] of the module docstring (arrays of checked values, no validation)."""
    e_star = 0.5 * (young_i + young_j) / (1.0 - (0.5 * (poisson_i + poisson_j)) ** 2)
    return np.cbrt(3.0 * normal_force * normal_force * (1.0 / ri + 1.0 / rj) / (4.0 * e_star))


def radius_squared_from_force(normal_force, ri, rj, young_i, young_j, poisson_i, poisson_j):
    """:math:`a^2` [m²] of :func:`contact_radius`."""
    a = contact_radius(normal_force, ri, rj, young_i, young_j, poisson_i, poisson_j)
    return a * a


@njit(**JIT_VECTOR)
def radius_squared(ri, rj, delta, d, inv_d):
    """nan: the overlap does not determine this radius (see the module docstring)."""
    return np.nan


MODEL = RadiusModel("yade_hertz_force", radius_squared,
                    "Caulk & Chareyre (2019), DEM8 (YADE ThermalEngine useHertzMethod)",
                    normal_force=radius_squared_from_force)
