r"""Linear Cundall–Strack contact law (``"linear"``).

.. math::
    F_n = k_n\delta,\qquad F_s \mathrel{+}= k_s v_t\,dt,\qquad |F_s| \le \mu F_n,

    k_n = \frac{2 E_a r_a\, E_b r_b}{E_a r_a + E_b r_b},\qquad
    k_s = \frac{2 E_a r_a s_a\, E_b r_b s_b}{E_a r_a s_a + E_b r_b s_b},

with ``s`` the shear/normal stiffness ratio of a material (``stiffness_ratio``,
default ``poisson``); a wall counts with the radius of the sphere it touches
(YADE ``Ip2_FrictMat_FrictMat_FrictPhys``). No dashpots: damp with the scene's
local damping. Critical time step: the P-wave estimate
:math:`r\sqrt{\rho/E}` (YADE ``PWaveTimeStep``).

Columns: ``E_a, E_b, E_a s_a, E_b s_b``.

References
----------
.. [1] Cundall, P. A., Strack, O. D. L. (1979). A discrete numerical model for
   granular assemblies. Géotechnique 29(1), 47–65.
"""
from __future__ import annotations

from coupling._jit import JIT_VECTOR, njit

from ..kernels.contact_laws import coulomb_contact
from . import ContactLaw, LawKernels, p_wave_dt, register


@njit(**JIT_VECTOR)
def stiffness(P, base, stride, delta, r1, r2, r_eff, m_eff):
    """``(kn, ks, kn delta)`` of the series springs of the two bodies."""
    e1r1 = P[base + 2 * stride] * r1
    e2r2 = P[base + 3 * stride] * r2
    kn = 2.0 * e1r1 * e2r2 / (e1r1 + e2r2)
    a1 = P[base + 4 * stride] * r1
    a2 = P[base + 5 * stride] * r2
    a12 = a1 + a2
    ks = 2.0 * a1 * a2 / a12 if a12 != 0.0 else 0.0
    return kn, ks, kn * delta


@njit(**JIT_VECTOR)
def dashpots(P, base, stride, delta, kn, ks, r_eff, m_eff):
    """No dashpots."""
    return 0.0, 0.0


@njit(**JIT_VECTOR)
def force(P, base, stride, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff, sx, sy, sz, dt,
          energy):
    """One contact (see :func:`dem_core.kernels.contact_laws.coulomb_contact`)."""
    kn, ks, fel = stiffness(P, base, stride, delta, r1, r2, r_eff, m_eff)
    return coulomb_contact(P[base + stride], fel, 0.5 * kn * delta * delta, 0.0, 0.0, True, ks, vn,
                           vtx, vty, vtz, wtx, wty, wtz, sx, sy, sz, dt, energy, False)


def mix(a, b):
    """Columns of the pair ``(a, b)``."""
    return (a.young, b.young, a.young * a.shear_ratio, b.young * b.shear_ratio)


def check(m):
    """Refuse a negative shear/normal stiffness ratio (the default ``poisson`` may be < 0)."""
    if m.stiffness_ratio is None and m.poisson < 0:
        raise ValueError(f"linear law: stiffness ratio (default poisson) must be >= 0, got {m.poisson!r}")


def critical_dt(m, radius, mass):
    """P-wave estimate :math:`r\\sqrt{\\rho/E}` [s]."""
    return p_wave_dt(m, radius)


LAW = register(ContactLaw(
    name="linear", columns=("young_a", "young_b", "shear_a", "shear_b"), mix=mix, critical_dt=critical_dt,
    kernels=LawKernels(force, stiffness, dashpots), material_parameters=frozenset({"stiffness_ratio"}),
    check=check, block=True, description="Cundall & Strack (1979)"))
