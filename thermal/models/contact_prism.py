r"""A prism of the square around the contact disc between the two centres,
``"contact_prism"`` (YADE ThermalEngine's ``useKernMethod=True``).

The two solids conduct through a prism of cross-section :math:`(2a)^2` (the
square around the contact disc of radius :math:`a`, from the contact radius
model, YADE's being the intersection circle of :mod:`.sphere_intersection`) and of
the length of the centre distance :math:`d`, of the series conductivity
:math:`k_s`:

.. math:: G = \frac{4 k_s\, a^2}{d}

(:math:`4/\pi` times :mod:`.contact_cylinder`). YADE computes
:math:`2 (k_i + k_j) a^2 / d`, the arithmetic mean of the conductivities instead of
the series one (equal when :math:`k_i = k_j`).

References
----------
.. [1] Caulk, R. & Chareyre, B. (2019). Proceedings of DEM8, Enschede (YADE's
   ThermalEngine, ``useKernMethod``).
.. [2] Kern, W. F. & Bland, J. R. (1948). Solid Mensuration, with Proofs, 2nd ed.
   Wiley (the intersection circle).
"""

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`4 k_s a^2 / d` [W/K] (see the module docstring)."""
    return 4.0 * ks * a2 * inv_d


MODEL = ConductanceModel("contact_prism", conductance,
                         "Caulk & Chareyre (2019), DEM8 (YADE ThermalEngine useKernMethod)")
