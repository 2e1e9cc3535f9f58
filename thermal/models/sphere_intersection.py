r"""Contact radius of two overlapping spheres: the circle where their surfaces
meet, ``"intersection"`` (used by Caulk et al. 2020).

With the centre distance :math:`d = r_i + r_j - \delta`, the circle of
intersection of two sphere surfaces has the radius (Kern & Bland 1948, the
lens of two spheres)

.. math:: a^2 = \frac{(-d + r_i - r_j)(-d - r_i + r_j)(-d + r_i + r_j)(d + r_i + r_j)}{4 d^2},

:math:`a^2 \approx 2 R^* \delta` for small :math:`\delta`,
:math:`R^* = r_i r_j/(r_i + r_j)`. A sphere inside the other
(:math:`d \le |r_i - r_j|`) touches on its whole cross-section,
:math:`a = \min(r_i, r_j)`.

References
----------
.. [1] Kern, W. F. & Bland, J. R. (1948). Solid Mensuration, with Proofs,
   2nd ed. Wiley, New York.
.. [2] Caulk, R., Scholtès, L., Krzaczek, M. & Chareyre, B. (2020).
   Computers and Geotechnics 123:103541.
"""

from coupling._jit import JIT_VECTOR, njit

from .base import RadiusModel


@njit(**JIT_VECTOR)
def radius_squared(ri, rj, delta, d, inv_d):
    """:math:`a^2` [m²] of the intersection circle (see the module docstring)."""
    if d > abs(ri - rj):
        prod = max((-d + ri - rj) * (-d - ri + rj) * (-d + ri + rj) * (d + ri + rj), 0.0)
        return 0.25 * prod * inv_d * inv_d
    rmin = min(ri, rj)
    return rmin * rmin


MODEL = RadiusModel("intersection", radius_squared,
                    "Kern & Bland (1948), Solid Mensuration (intersection of two spheres)")
