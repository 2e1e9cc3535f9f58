r"""Conduction through a contact disc between two half-spaces, Batchelor &
O'Brien (1977), ``"disc_spreading"``.

Two solids of series conductivity :math:`k_s` touching on a disc of radius
:math:`a \ll r` conduct as two half-spaces fed through that disc (the
spreading resistance :math:`1/(4 k a)` of each side):

.. math:: G = 2 k_s a

References
----------
.. [1] Batchelor, G. K. & O'Brien, R. W. (1977). Thermal or electrical
   conduction through a granular material. Proc. R. Soc. Lond. A 355:313-333.
"""

import numpy as np

from coupling._jit import JIT_VECTOR, njit

from .base import ConductanceModel


@njit(**JIT_VECTOR)
def conductance(ks, a2, d, inv_d, ri, rj):
    """:math:`2 k_s a` [W/K], :math:`a = \\sqrt{a^2}` (see the module docstring)."""
    return 2.0 * ks * np.sqrt(a2)


MODEL = ConductanceModel("disc_spreading", conductance,
                         "Batchelor & O'Brien (1977), Proc. R. Soc. Lond. A 355:313-333")
