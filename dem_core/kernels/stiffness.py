"""Contact stiffnesses of listed contacts from their laws (for the stiffness-based time step,
:mod:`dem_core.timestep`)."""
from __future__ import annotations

from coupling._jit import JIT, kernel

from .contact_laws import law_stiffness


@kernel(**JIT)
def contact_stiffness(laws, table, mat_a, mat_b, delta, r1, r2, r_eff, m_eff, kn, ks):
    """``kn, ks`` [N/m] of each listed contact: the ``stiffness`` of the law of the pair-table
    row of materials ``mat_a[q], mat_b[q]`` at overlap ``delta[q]`` [m], radii ``r1, r2``,
    effective radius ``r_eff`` [m] and mass ``m_eff`` [kg] (a wall: ``r2 = r_eff = r1``,
    ``m_eff`` the sphere's mass)."""
    for q in range(delta.shape[0]):
        kn[q], ks[q], _ = law_stiffness(laws, table[mat_a[q], mat_b[q]], delta[q], r1[q], r2[q], r_eff[q],
                                        m_eff[q])
