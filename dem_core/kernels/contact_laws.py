r"""What every contact law shares: the spring rotation, Coulomb friction with
dashpots, rolling resistance, the released spring energy and the dispatch on
the law slot of a pair.

The laws themselves are plug-ins (:mod:`dem_core.laws`): each gives its
stiffness, dashpots and force of one contact as compiled functions, and the
loops receive them as one :class:`~dem_core.laws.SceneLaws` (``laws``,
the functions of each slot) and call :func:`law_force` & co., which pick the law of column 0
of the pair row ``p``.

Symbols (kernels only): ``delta`` overlap [m] (> 0 in contact), ``vn`` normal
relative velocity of ``j`` with respect to ``i`` [m/s] (> 0 separating),
``vt`` its tangential part, ``r1, r2`` radii (a wall: ``r2 = r1``), ``r_eff``
the effective radius ``R*``, ``m_eff`` the effective mass ``m*`` [kg], ``p``
one row of :func:`dem_core.materials.pair_table`, ``P[base + c * stride]``
its column ``c`` (see :mod:`dem_core.laws`).

The helpers are branch-free where the fast path needs them to vectorise
(selects instead of early returns); the results are those of the branching
forms.
"""
from __future__ import annotations

import math

from coupling._jit import JIT, JIT_VECTOR, kernel, njit


@njit(**JIT_VECTOR)
def rotate_spring(sx, sy, sz, nx, ny, nz, twist):
    r"""Carry a tangential vector into the new tangent plane.

    The vector is first turned by the small angle ``twist`` [rad] about the
    normal (the mean spin of the two bodies during the step, to first order:
    :math:`s \mathrel{+}= \theta\, n\times s`), then its component along the new
    normal is removed and its length restored, which rotates it with the
    change of the contact normal and keeps the stored elastic energy. A zero
    vector stays zero.
    """
    s2 = sx * sx + sy * sy + sz * sz
    cx = ny * sz - nz * sy
    cy = nz * sx - nx * sz
    cz = nx * sy - ny * sx
    sx += twist * cx
    sy += twist * cy
    sz += twist * cz
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    p2 = sx * sx + sy * sy + sz * sz
    f = math.sqrt(s2 / p2) if (p2 > 0.0) & (p2 != s2) else 1.0
    f = 0.0 if s2 == 0.0 else f
    return sx * f, sy * f, sz * f


@njit(**JIT_VECTOR)
def coulomb_contact(mu, fel, e_n, cn, ct, clamp, ks, vn, vtx, vty, vtz, wtx, wty, wtz, sx, sy, sz, dt, energy,
                    dashpots=True, ks_old=0.0):
    r"""Normal dashpot, incremental tangential spring and Coulomb friction of one contact.

    .. math::
        F_n = F_{el} - c_n v_n \;(\ge 0 \text{ if } clamp),\qquad
        F_s \mathrel{+}= k_s v_t\,dt,\qquad
        |F_s| \le \mu F_n,

    the tangential dashpot :math:`c_t w_t` acting while the contact sticks.
    ``fel`` is the elastic normal force [N], ``e_n`` its energy [J], ``vt`` the
    tangential velocity at ``t - dt/2`` (spring increment), ``vn, wt`` the
    velocities seen by the dashpots. Returns ``(fn, ftx, fty, ftz, sx, sy, sz,
    ks, e_n, e_s, d_fric, d_visc)``: ``fn`` the repulsive normal force magnitude
    (the force on ``i`` is ``-fn n + ft``), ``ft`` the total tangential force on
    ``i``, ``s`` the new elastic spring, ``e_s`` its energy, ``d_fric, d_visc``
    the energy [J] dissipated during the step by sliding and by the dashpots.
    Without ``energy`` (the fast path, a constant ``False``: the terms are
    compiled away, which keeps its loop vectorisable) ``e_s, d_fric, d_visc`` are 0.
    ``dashpots=False`` (a law without any, a constant): ``cn, ct`` are not read.

    ``ks_old`` (energy only): the tangential stiffness of the previous step, for
    a law whose stiffness follows the overlap (0: the same as ``ks``). The
    incremental spring keeps its force when the stiffness changes, so its
    stored energy :math:`|s|^2/2k_s` changes by
    :math:`\tfrac12|s|^2(1/k_s - 1/k_s^{old})` without any work: the spring is
    hypoelastic, not path-independent (Mindlin & Deresiewicz 1953). That change
    is counted in ``d_fric`` (positive while the contact loads, negative while
    it unloads), so the energy balance closes at any time step.
    """
    fn = fel - cn * vn if dashpots else fel
    fn = 0.0 if clamp and fn < 0.0 else fn
    ox = sx
    oy = sy
    oz = sz
    sx += ks * vtx * dt
    sy += ks * vty * dt
    sz += ks * vtz * dt
    s2 = sx * sx + sy * sy + sz * sz
    fmax = mu * fn
    fmax = 0.0 if fmax < 0.0 else fmax
    slide = s2 > fmax * fmax
    s = math.sqrt(s2)
    d_fric = 0.0
    d_visc = 0.0
    if energy:
        d_visc = (fel - fn) * vn * dt  # dashpot power: -(F_d) . v
        # work of the mean spring force on the slip, (s_trial - s_new).(s_old + s_new) / (2 ks)
        if slide and ks > 0.0:
            d_fric = 0.5 * (s - fmax) * (fmax + (ox * sx + oy * sy + oz * sz) / s) / ks
        if dashpots and not slide:
            d_visc += ct * (wtx * wtx + wty * wty + wtz * wtz) * dt
        if ks_old > 0.0 and ks > 0.0:
            d_fric += 0.5 * (ox * ox + oy * oy + oz * oz) * (1.0 / ks_old - 1.0 / ks)
    scale = fmax / s if slide else 1.0
    sx *= scale
    sy *= scale
    sz *= scale
    ftx = sx if slide or not dashpots else sx + ct * wtx
    fty = sy if slide or not dashpots else sy + ct * wty
    ftz = sz if slide or not dashpots else sz + ct * wtz
    e_s = 0.0
    if energy and ks > 0.0:
        e_s = 0.5 * (sx * sx + sy * sy + sz * sz) / ks
    return fn, ftx, fty, ftz, sx, sy, sz, ks, e_n, e_s, d_fric, d_visc


@kernel(**JIT_VECTOR)
def law_force(laws, p, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff, sx, sy, sz, dt,
              energy=True):
    """``force`` of the law of pair row ``p`` (slot in column 0); ``energy`` False: without
    the energy terms (returned as 0; the forces are the same)."""
    slot = p[0]
    if slot == 1.0:
        return laws.force1(p, 0, 1, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff,
                             sx, sy, sz, dt, energy)
    if slot == 2.0:
        return laws.force2(p, 0, 1, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff,
                             sx, sy, sz, dt, energy)
    if slot == 3.0:
        return laws.force3(p, 0, 1, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff,
                             sx, sy, sz, dt, energy)
    return laws.force0(p, 0, 1, delta, vtx, vty, vtz, vn, wtx, wty, wtz, r1, r2, r_eff, m_eff,
                         sx, sy, sz, dt, energy)


@kernel(**JIT_VECTOR)
def law_stiffness(laws, p, delta, r1, r2, r_eff, m_eff):
    """``stiffness`` ``(kn, ks, fel)`` of the law of pair row ``p``."""
    slot = p[0]
    if slot == 1.0:
        return laws.stiffness1(p, 0, 1, delta, r1, r2, r_eff, m_eff)
    if slot == 2.0:
        return laws.stiffness2(p, 0, 1, delta, r1, r2, r_eff, m_eff)
    if slot == 3.0:
        return laws.stiffness3(p, 0, 1, delta, r1, r2, r_eff, m_eff)
    return laws.stiffness0(p, 0, 1, delta, r1, r2, r_eff, m_eff)


@kernel(**JIT_VECTOR)
def law_dashpots(laws, p, delta, kn, ks, r_eff, m_eff):
    """``dashpots`` ``(cn, ct)`` of the law of pair row ``p``."""
    slot = p[0]
    if slot == 1.0:
        return laws.dashpots1(p, 0, 1, delta, kn, ks, r_eff, m_eff)
    if slot == 2.0:
        return laws.dashpots2(p, 0, 1, delta, kn, ks, r_eff, m_eff)
    if slot == 3.0:
        return laws.dashpots3(p, 0, 1, delta, kn, ks, r_eff, m_eff)
    return laws.dashpots0(p, 0, 1, delta, kn, ks, r_eff, m_eff)


@njit(**JIT)
def rolling_moment(p, ks, fn, r_eff, wx, wy, wz, mx, my, mz, dt):
    """Elastic–plastic rolling resistance (YADE ``CohesionMoment`` without cohesion).

    ``w`` is the rolling part of the relative angular velocity of ``j`` with
    respect to ``i`` [rad/s] (normal component removed), ``m`` the elastic moment
    on ``i`` of the previous step, rotated into the current frame [N m].
    :math:`M \\mathrel{+}= k_r w\\,dt`, :math:`k_r = \\alpha_r k_s R^{*2}`,
    :math:`|M| \\le \\eta_r F_n R^*`. Returns ``(mx, my, mz, e_r, d_r)``.
    """
    kr = p[9] * ks * r_eff * r_eff
    if kr <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    ox = mx
    oy = my
    oz = mz
    mx += kr * wx * dt
    my += kr * wy * dt
    mz += kr * wz * dt
    m2 = mx * mx + my * my + mz * mz
    mmax = p[10] * fn * r_eff
    if mmax < 0.0:
        mmax = 0.0
    d_r = 0.0
    if m2 > mmax * mmax:
        m = math.sqrt(m2)
        d_r = 0.5 * (m - mmax) * (mmax + (ox * mx + oy * my + oz * mz) / m) / kr
        f = mmax / m
        mx *= f
        my *= f
        mz *= f
    e_r = 0.5 * (mx * mx + my * my + mz * mz) / kr
    return mx, my, mz, e_r, d_r


@kernel(**JIT)
def released_energy(laws, p, r1, r2, r_eff, m_eff, sx, sy, sz, mx, my, mz):
    r"""Elastic energy [J] left in the tangential and rolling springs of a contact that opens.

    The springs are reset when the bodies separate, so this energy is counted as
    dissipated. It uses the law's tangential stiffness at zero overlap: a
    constant stiffness for the linear and viscoelastic laws; 0 for a
    Hertz–Mindlin spring (bounded by :math:`\mu F_n \to 0` with a stiffness
    :math:`\propto \sqrt\delta`, its energy vanishes as :math:`\delta^{5/2}`).
    """
    s2 = sx * sx + sy * sy + sz * sz
    m2 = mx * mx + my * my + mz * mz
    if s2 == 0.0 and m2 == 0.0:
        return 0.0
    _, ks, _ = law_stiffness(laws, p, 0.0, r1, r2, r_eff, m_eff)
    if ks <= 0.0:
        return 0.0
    e = 0.5 * s2 / ks
    kr = p[9] * ks * r_eff * r_eff
    if kr > 0.0:
        e += 0.5 * m2 / kr
    return e
