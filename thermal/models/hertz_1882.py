r"""Contact radius of two elastic spheres, Hertz (1882), ``"hertz"``.

.. math:: a^2 = R^* \delta, \qquad R^* = \frac{r_i r_j}{r_i + r_j}

(half the :math:`a^2 \approx 2 R^* \delta` of the geometric intersection of
:mod:`thermal.models.sphere_intersection`: elastic flattening, not
interpenetration).

References
----------
.. [1] Hertz, H. (1882). Über die Berührung fester elastischer Körper. J. reine
   angew. Math. 92:156-171.
.. [2] Johnson, K. L. (1985). Contact Mechanics. Cambridge University Press, §4.2.
"""

from coupling._jit import JIT_VECTOR, njit

from .base import RadiusModel


@njit(**JIT_VECTOR)
def radius_squared(ri, rj, delta, d, inv_d):
    """:math:`a^2 = R^* \\delta` [m²] (see the module docstring)."""
    return ri * rj / (ri + rj) * delta


MODEL = RadiusModel("hertz", radius_squared, "Hertz (1882); Johnson (1985), Contact Mechanics")
