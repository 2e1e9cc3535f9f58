r"""A cylinder of the contact disc between the two centres, ``"contact_cylinder"``.

A cylinder of the contact cross-section :math:`\pi a^2` (the contact radius
:math:`a` from the contact radius model) and of the length of the centre
distance :math:`d`, of the series conductivity :math:`k_s` of the two solids:

.. math:: G = \frac{k_s\, \pi a^2}{d}

(:math:`1/d` from the loops, with :math:`d` clamped below at 1e-300 m, for a sphere
centred inside the other). It is :math:`\pi a / (4 d)` times the disc spreading
conductance :math:`2 k_s a` of :mod:`.batchelor_obrien_1977`: far below it for a
small disc, so a packing with overlaps much smaller than the radii barely conducts.
YADE's ThermalEngine keeps this formula as a comment beside its ``useKernMethod``
one (:mod:`.contact_prism`, the same with the square :math:`(2a)^2` for the disc).
"""

import numpy as np

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`k_s \\pi a^2 / d` [W/K] (see the module docstring)."""
    return ks * np.pi * a2 * inv_d


MODEL = ConductanceModel("contact_cylinder", conductance,
                         "a cylinder of the contact disc over the centre distance")
