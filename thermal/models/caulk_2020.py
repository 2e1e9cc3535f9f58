r"""The "thermal pipe" contact conductance of Caulk et al. (2020), ``"pipe"``.

A cylinder of the contact cross-section :math:`\pi a^2` and of the length of
the centre distance :math:`d`, of the series conductivity :math:`k_s` of the
two solids:

.. math:: G = \frac{k_s\, \pi a^2}{d}

(:math:`1/d` from the loops, with :math:`d` clamped below at 1e-300 m, for a sphere
centred inside the other).

References
----------
.. [1] Caulk, R., Scholtès, L., Krzaczek, M. & Chareyre, B. (2020). A pore-scale
   thermo-hydro-mechanical model for particulate systems. Computers and
   Geotechnics 123:103541 (YADE's ThermalEngine).
"""

import numpy as np

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`k_s \\pi a^2 / d` [W/K] (see the module docstring)."""
    return ks * np.pi * a2 * inv_d


MODEL = ConductanceModel("pipe", conductance,
                         "Caulk et al. (2020), Computers and Geotechnics 123:103541")
