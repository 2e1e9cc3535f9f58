r"""Terzaghi's one-dimensional consolidation, the reference solution of an oedometer.

A saturated layer of height :math:`H`, drained at one face and sealed at the
other, loaded at :math:`t = 0` by a total stress step that the pore fluid first
carries as a uniform excess pressure :math:`u_0`. With the time factor
:math:`T = c_v t / H^2` (:math:`c_v = k M / \mu`: permeability [m²], drained
oedometric modulus [Pa], viscosity [Pa s]) and :math:`M_m = \pi (2m + 1) / 2`:

.. math::

    \frac{u(z, T)}{u_0} = \sum_{m \ge 0} \frac{2}{M_m} \sin\!\Big(M_m \frac{z}{H}\Big)
        e^{-M_m^2 T}, \qquad
    U(T) = 1 - \sum_{m \ge 0} \frac{2}{M_m^2} e^{-M_m^2 T},

:math:`z` measured from the drained face, :math:`U` the average degree of
consolidation (settlement over its drained value; :math:`U(0.197) = 0.5`,
:math:`U(0.848) = 0.9`).

References
----------
.. [1] Terzaghi, K. (1943). Theoretical Soil Mechanics. Wiley, ch. XIII.
.. [2] Verruijt, A. (2012). Soil Mechanics. Delft, ch. 15 (the series and its table).
"""
from __future__ import annotations

import numpy as np

__all__ = ["degree", "excess_pressure"]


def _modes(n_terms: int) -> np.ndarray:
    return np.pi * (2 * np.arange(n_terms)[:, None] + 1) / 2


def degree(time_factor, n_terms: int = 200) -> np.ndarray:
    """Average degree of consolidation :math:`U(T)` (module docstring), shape of
    ``np.atleast_1d(time_factor)``."""
    t = np.atleast_1d(np.asarray(time_factor, dtype=np.float64))
    m = _modes(n_terms)
    return 1.0 - (2.0 / m ** 2 * np.exp(-m ** 2 * t)).sum(axis=0)


def excess_pressure(time_factor, depth_ratio=1.0, n_terms: int = 200) -> np.ndarray:
    """Excess pore pressure over its initial value, :math:`u(z, T)/u_0`, at ``depth_ratio``
    :math:`z/H` from the drained face (1: the sealed face), shape of
    ``np.atleast_1d(time_factor)``."""
    t = np.atleast_1d(np.asarray(time_factor, dtype=np.float64))
    m = _modes(n_terms)
    return (2.0 / m * np.sin(m * depth_ratio) * np.exp(-m ** 2 * t)).sum(axis=0)
