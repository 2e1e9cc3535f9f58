r"""A prism of the spheres' square cross-section between the two centres,
``"sphere_prism"`` (YADE ThermalEngine's default contact conductance).

The two solids conduct through a prism of cross-section :math:`(2 r_i)(2 r_j)`
(the square around the spheres, :math:`(2r)^2` for equal spheres) and of the
length of the centre distance :math:`d`, of the series conductivity :math:`k_s`:

.. math:: G = \frac{4 k_s\, r_i r_j}{d}

It does not depend on the size of the contact: a simple cubic lattice of touching
spheres of radius :math:`r` (spacing :math:`2r`) conducts as the bulk solid,
:math:`k_{eff} = G\,2r / (2r)^2 = k_s` for :math:`d = 2r`. It suits grains
whose contacts do not limit the conduction (sintered or cemented grains, grains
bridged by a binder or a liquid) and a DEM whose overlaps are set by a softened
stiffness rather than by the real contact (a conductance from the overlap would
inherit the chosen stiffness); for dry grains touching on small discs the models of
the contact radius (:mod:`.batchelor_obrien_1977`, :mod:`.contact_prism`) are the
physical ones.

YADE's ThermalEngine (``useKernMethod=False``, ``useHertzMethod=False``, its
default) computes :math:`2 (k_i + k_j) r_i r_j / d`: the same with the arithmetic
mean :math:`(k_i + k_j)/2` of the two conductivities instead of the series one
(equal when :math:`k_i = k_j`, as for every body given ``particleK``; two solids in
series conduct with the series mean).

References
----------
.. [1] Caulk, R. & Chareyre, B. (2019). An open framework for the simulation of
   thermal-hydraulic-mechanical processes in discrete element systems. Thermal
   Process Engineering: Proceedings of DEM8, Enschede (YADE's ThermalEngine).
"""

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`4 k_s r_i r_j / d` [W/K] (see the module docstring; ``a2`` unused)."""
    return 4.0 * ks * ri * rj * inv_d


MODEL = ConductanceModel("sphere_prism", conductance,
                         "Caulk & Chareyre (2019), DEM8 (YADE ThermalEngine default)")
