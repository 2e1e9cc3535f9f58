r"""Quasi-static two-phase flow (drainage and imbibition) on the pore network.

Contract
--------
Two immiscible fluids share the pores of a frozen :class:`~flow.network.PoreNetwork`:
the *wetting* phase (``WETTING`` = 0, e.g. water) and the *non-wetting* phase
(``NON_WETTING`` = 1, e.g. air). Each pore holds one phase. The capillary
pressure :math:`P_c = p_{nw} - p_w > 0` [Pa] (the suction) is imposed between
a non-wetting reservoir beyond the ``inlet`` face and a wetting reservoir beyond
the ``outlet`` face (a porous plate that lets only the wetting phase through).
:class:`TwoPhaseState` moves between equilibrium states as :math:`P_c` is
raised (:meth:`~TwoPhaseState.drain`) or lowered (:meth:`~TwoPhaseState.imbibe`);
:func:`drainage_curve` records the :math:`P_c`--:math:`S_w` curve of a primary
drainage and the following imbibition (:class:`CapillaryCurve`). Nothing here
knows about viscosity or time: the displacement is capillary-controlled.

Entry pressure of a throat (drainage)
-------------------------------------
Mayer--Stowe--Princen (MSP) in the plane of the facet [1]_ [2]_ [3]_, as YADE's
``TwoPhaseFlowEngine`` (``entryPressureMethod=1``) [4]_. The throat section is
the facet triangle with the circular sections (radii :math:`R_i`, centres
:math:`c_i` in the plane) of its three spheres. The non-wetting phase enters as
a prismatic meniscus of radius :math:`r` in the section (:math:`P_c = \gamma/r`):
it fills the middle of the section, the wetting phase keeps the corner between
each pair of spheres :math:`(i, j)` behind a meniscus arc of radius :math:`r`
whose centre :math:`M_{ij}` lies at

.. math:: d_i = |M_{ij} - c_i| = \sqrt{R_i^2 + r^2 + 2 R_i r\cos\theta}

from each sphere centre (the arc meets the grain at the contact angle
:math:`\theta`). The throat is entered at the :math:`r` of the force balance on
the non-wetting region,

.. math:: \frac{\gamma}{r} A_{nw}(r) = \gamma\,\big(L_{nw}(r) + L_{ns}(r)\cos\theta\big),

with :math:`A_{nw}` its area, :math:`L_{nw}` the length of the three menisci and
:math:`L_{ns}` its contact length with the grains. With :math:`e_{ij}` the edge
length, :math:`\varepsilon_i` the angle at :math:`c_i` between the edge and
:math:`M_{ij}`, :math:`\delta_i` the angle at :math:`c_i` between :math:`M_{ij}`
and the contact point :math:`P_i` of the arc with grain ``i``,
:math:`\beta_i = \varepsilon_i - \delta_i` the wetted angle of grain ``i``,
:math:`\eta_i` the angle at :math:`M_{ij}` between :math:`c_i` and :math:`P_i`,
:math:`\omega` the angle at :math:`M_{ij}` between :math:`c_i` and :math:`c_j`
and :math:`\psi = \omega - \eta_i - \eta_j` the arc's angle (all by the law of
cosines), the wetting corner has the area

.. math:: W_{ij} = \tfrac12 e_{ij} d_i \sin\varepsilon_i
    - \tfrac12 R_i d_i \sin\delta_i - \tfrac12 R_j d_j \sin\delta_j
    - \tfrac12\big(\beta_i R_i^2 + \beta_j R_j^2 + \psi r^2\big),

and, with :math:`\alpha_i` the angle of the facet at :math:`c_i` and
:math:`A_f` the fluid area of the section,

.. math:: A_{nw} = A_f - \sum_{ij} W_{ij}, \quad
   L_{nw} = r \sum_{ij} \psi_{ij}, \quad
   L_{ns} = \sum_i R_i \big(\alpha_i - \textstyle\sum_{j} \beta_i^{(ij)}\big).

For :math:`\theta = 0` this is YADE's ``computeDeltaForce``. The root of
:math:`F(r) = A_{nw} - r (L_{nw} + L_{ns}\cos\theta)` is bracketed between
:math:`r_{min}`, the largest radius at which a meniscus cannot bridge a gap
between two spheres (:math:`d_i + d_j = e_{ij}`; the half gap for
:math:`\theta = 0`), and :math:`r_{max}`, the circle inscribed between the three
spheres (Apollonius). If :math:`F(r_{min}) \le 0` the throat is entered at
:math:`r_{min}`, if :math:`F(r_{max}) \ge 0` at :math:`r_{max}`, otherwise at the
root (Illinois regula falsi, relative tolerance 1e-12); :math:`P_e = \gamma/r`.

*Wall throats* (a facet with one or two fictitious wall vertices) follow the
default wall treatment of :class:`~flow.network.PoreNetwork` (``"symmetry"``):
the walls are mirror planes. The section of a facet with real spheres ``a, b``
and one wall is half of the quadrilateral ``a, b, b*, a*`` of the spheres and
their mirror images across the wall; a facet with one sphere ``a`` and two walls
is a quarter of the square ``a, a*1, a*12, a*2``. MSP is solved on that whole
section (two triangles joined as in a pore group, below), so the wall carries
no contact line: two touching spheres of radius :math:`R` resting on a wall make
half of the square throat of four touching spheres, with its entry pressure.
(YADE takes the inscribed circle of wall throats instead.)

Degenerate packings (one pore of several cells)
-----------------------------------------------
In a regular packing (a simple cubic lattice) several cells share one power
centre: Qhull cuts every lattice cube into tetrahedra (some flat) with the same
power centre. Adjacent cells whose power centres lie within
:data:`MERGE_TOLERANCE` mean radii of each other are one *pore group*: the
throats inside a group have entry pressure 0, the group shares one imbibition
threshold (its largest inscribed sphere), and the facets joining two groups
form one throat, whose MSP section is the union of the facets (angles summed per
sphere, wetting corners only on the edges of the union's boundary, the edges
that belong to one facet of the union): two triangles of a lattice square make
the square throat of four spheres. Random packings have no such groups.

Imbibition threshold of a pore
------------------------------
:math:`P_i = 2\gamma\cos\theta / r_{ins}` with :math:`r_{ins}` the radius of the
sphere tangent to the cell's spheres with its centre on the cell's walls (the
walls are mirror planes, as for the throats: the sphere is tangent to the mirror
images too); 3-D Apollonius: three linear equations from differences of the
tangency conditions and the wall planes, then one quadratic, its smallest
positive root. A pore group takes its largest member's. Cells of zero volume
(flat tetrahedra of degenerate packings) have :math:`r_{ins} = 0`,
:math:`P_i = \infty`: they refill as soon as the wetting phase reaches them. In
the cubic lattice every pore, boundary pores included, has
:math:`r_{ins} = (\sqrt3 - 1) R`.

Displacement rules
------------------
*Drainage* to :math:`P_c`: the non-wetting phase connected to the inlet
reservoir enters a wetting pore ``j`` through throat ``t`` if
:math:`P_c \ge \max(P_e(t), P_i(j))` (the throat and the pore body must both let
the meniscus through, YADE's rule with its pore-body radius; it keeps every
drained pore from refilling before :math:`P_c` falls below :math:`P_i`); the pores
touching the inlet face are entered from the reservoir at :math:`P_c \ge P_i(j)`.
Flat cells take no part in the pore-body condition. Pores are invaded one at a
time in order of that threshold (invasion percolation with a binary heap in
Numba; thresholds equal to 1e-11 of the largest one are ties, taken in the
order the pores were reached), so a Haines jump that opens cheaper throats
behind it is followed through them before dearer ones elsewhere. *Imbibition* to
:math:`P_c`: the wetting phase connected to the outlet reservoir refills a
non-wetting pore ``j`` adjacent to it (or touching the outlet face) if
:math:`P_c < P_i(j)`, pores with the highest threshold first.

*Trapping* (``trapping=True``): a defending cluster cut off from its own
reservoir (the wetting phase from the outlet during drainage, the non-wetting
phase from the inlet during imbibition) cannot be displaced. A cluster of the invading
phase that was cut off before (wetting phase trapped by the drainage, met again by the
imbibition) joins the invasion as soon as the invasion reaches it, and the pores around
it are then open to the same step, so one call reaches the equilibrium of its pressure.
The pores touching the
outlet face are the wetting reservoir's layer and never drain (``reservoir_layer``,
default True, as YADE), so the reservoir is reached through them. Each step runs the
invasion without trapping and then, in reverse invasion order, adds the invaded
pores back to a union-find of the defending phase (Wilkinson & Willemsen [5]_):
a pore whose cluster did not reach the reservoir when it was invaded was
trapped and keeps its phase. The pores invaded at one value of the running
maximum of the threshold (a Haines jump and the cheaper pores it opens, or pores
of equal thresholds) count as one event, displaced together: in the cubic
lattice, where every throat has the same entry pressure, no wetting pore is
trapped whatever the order within the event. With ``trapping=False`` the defending
phase leaves any cluster (through films), so the drainage goes on to the pores
the non-wetting phase can reach. Throats of infinite entry pressure (closed by
overlapping spheres) connect neither phase.

References
----------
.. [1] Mason, G. & Morrow, N. R. (1991). Capillary behavior of a perfectly
   wetting liquid in irregular triangular tubes. J. Colloid Interface Sci. 141,
   262-274 (after Mayer & Stowe 1965, Princen 1969).
.. [2] Joekar-Niasar, V., Prodanović, M., Wildenschild, D. & Hassanizadeh, S. M.
   (2010). Network model investigation of interfacial area, capillary pressure
   and saturation relationships in granular porous media. Water Resour. Res. 46,
   W06526.
.. [3] Sweijen, T., Nikooee, E., Hassanizadeh, S. M. & Chareyre, B. (2016). The
   effects of swelling and porosity change on capillarity: DEM coupled with a
   pore-unit assembly method. Transp. Porous Media 113, 207-226.
.. [4] Yuan, C. & Chareyre, B. (2017). A pore-scale method for hydromechanical
   coupling in deformable granular media. Comput. Methods Appl. Mech. Eng. 318,
   1066-1079.
.. [5] Wilkinson, D. & Willemsen, J. F. (1983). Invasion percolation: a new form
   of percolation theory. J. Phys. A 16, 3365-3376.
"""

from __future__ import annotations

import logging
import math
import numbers
import os

import numpy as np

from coupling._jit import JIT_GIL, njit

from ._checks import real_number
from .geometry import vertex_arrays
from .triangulation import FACE_NORMALS, FACES, face_index, face_plane_offsets

logger = logging.getLogger("flow")

__all__ = ["WETTING", "NON_WETTING", "MERGE_TOLERANCE", "CapillaryCurve", "TwoPhaseState",
           "drainage_curve", "entry_pressures", "imbibition_pressures", "inscribed_radii",
           "msp_radius",
           "pore_groups"]

WETTING, NON_WETTING = 0, 1

#: power centres closer than this many mean sphere radii make one pore group
MERGE_TOLERANCE = 1e-9
#: cells whose volume is below this fraction of the mean cell volume are flat
FLAT_TOLERANCE = 1e-9
#: relative width of the bins in which thresholds count as equal (invasion order)
TIE_TOLERANCE = 1e-11


# ----------------------------------------------------------------------------- checks
def _check_network(network):
    for attribute in ("throats", "cells", "geometry", "void_volume", "boundary", "triangulation"):
        if not hasattr(network, attribute):
            raise TypeError(f"network must be a flow.PoreNetwork, got {type(network).__name__} "
                            f"(no attribute {attribute!r})")
    return network


def _check_fluids(surface_tension, contact_angle):
    gamma = real_number(surface_tension, "surface_tension", "N/m", positive=True)
    theta = real_number(contact_angle, "contact_angle", "rad")
    if not 0.0 <= theta < 0.5 * math.pi:
        raise ValueError(f"contact_angle must be in [0, pi/2) rad for the wetting phase, got "
                         f"{theta!r} rad ({math.degrees(theta):.6g} degrees)")
    return gamma, theta


def _check_faces(inlet, outlet):
    i = face_index(inlet, "inlet")
    o = face_index(outlet, "outlet")
    if i == o:
        raise ValueError(f"inlet and outlet must be different faces, got {FACES[i]!r} for both")
    return i, o


# ----------------------------------------------------------------------------- groups
def pore_groups(network) -> np.ndarray:
    """Pore group of every pore (int64, shape (n_pores,), groups numbered from 0).

    Adjacent pores whose power centres lie within :data:`MERGE_TOLERANCE` mean
    sphere radii of each other are one group (module Notes); in a random
    packing every pore is its own group. Cached on the network.
    """
    labels = getattr(network, "_two_phase_groups", None)
    if labels is not None:
        return labels
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tri = network.triangulation
    tol = MERGE_TOLERANCE * float(np.mean(tri.radii))
    same = network.geometry["length"] <= tol
    n = network.n_pores
    t = network.throats[same]
    graph = coo_matrix((np.ones(t.shape[0]), (t[:, 0], t[:, 1])), shape=(n, n))
    labels = connected_components(graph, directed=False)[1].astype(np.int64)
    network._two_phase_groups = labels
    return labels


def _flat_cells(network) -> np.ndarray:
    volume = network.geometry["volume"][network.cells]
    return volume <= FLAT_TOLERANCE * float(np.mean(volume)) if volume.size else volume > 0


# ----------------------------------------------------------------------------- MSP kernel
@njit(**JIT_GIL)
def _acos(x):
    if x > 1.0:
        return 0.0
    if x < -1.0:
        return math.pi
    return math.acos(x)


@njit(**JIT_GIL)
def _angle(a, b, c):
    """Angle between the sides a and b of a triangle, opposite side c [rad] (Kahan's
    formula: accurate for needle-shaped triangles; clipped for impossible ones)."""
    if a < b:
        a, b = b, a
    if b >= c:
        mu = c - (a - b)
    else:
        mu = b - (a - c)
    num = ((a - b) + c) * mu
    den = (a + (b + c)) * ((a - c) + b)
    if num <= 0.0:
        return 0.0 if mu <= 0.0 and (a - b) + c >= 0.0 else math.pi
    if den <= 0.0:
        return math.pi
    return 2.0 * math.atan(math.sqrt(num / den))


@njit(**JIT_GIL)
def _bridge_radius(e, ri, rj, cos_t):
    """Smallest meniscus radius that bridges the gap of edge e: d_i + d_j = e."""
    if ri + rj >= e:
        return 0.0
    if cos_t == 1.0:
        return 0.5 * (e - ri - rj)
    lo, hi = 0.5 * (e - ri - rj), e
    for _ in range(60):
        m = 0.5 * (lo + hi)
        di = math.sqrt(ri * ri + m * m + 2.0 * ri * m * cos_t)
        dj = math.sqrt(rj * rj + m * m + 2.0 * rj * m * cos_t)
        if di + dj >= e:
            hi = m
        else:
            lo = m
    return hi


@njit(**JIT_GIL)
def _msp_force(r, n_edges, ea, eb, elen, n_vert, vrad, valpha, area_void, cos_t, theta, wet):
    """F(r) = A_nw - r (L_nw + L_ns cos theta) of one throat section (module Notes)."""
    for v in range(n_vert):
        wet[v] = 0.0
    w_sum = 0.0
    l_nw = 0.0
    for k in range(n_edges):
        i, j, e = ea[k], eb[k], elen[k]
        ri, rj = vrad[i], vrad[j]
        if cos_t == 1.0:                    # exact: the arc is tangent to the grains
            di = ri + r
            dj = rj + r
        else:
            di = math.sqrt(ri * ri + r * r + 2.0 * ri * r * cos_t)
            dj = math.sqrt(rj * rj + r * r + 2.0 * rj * r * cos_t)
        eps_i = _angle(di, e, dj)
        eps_j = _angle(dj, e, di)
        omega = math.pi - eps_i - eps_j
        if cos_t == 1.0:
            del_i = 0.0
            del_j = 0.0
            notch = 0.0
        else:
            # triangle (c_i, P_i, M): its angle at the contact point P_i is pi - theta
            del_i = _angle(ri, di, r)
            del_j = _angle(rj, dj, r)
            notch = 0.5 * ri * di * math.sin(del_i) + 0.5 * rj * dj * math.sin(del_j)
        eta_i = theta - del_i
        eta_j = theta - del_j
        beta_i = eps_i - del_i
        beta_j = eps_j - del_j
        psi = omega - eta_i - eta_j
        w_sum += (0.5 * e * di * math.sin(eps_i) - notch
                  - 0.5 * (beta_i * ri * ri + beta_j * rj * rj + psi * r * r))
        l_nw += psi * r
        wet[i] += beta_i
        wet[j] += beta_j
    l_ns = 0.0
    for v in range(n_vert):
        l_ns += vrad[v] * (valpha[v] - wet[v])
    return area_void - w_sum - r * (l_nw + l_ns * cos_t)


@njit(**JIT_GIL)
def _incircle(x1, x2, y2, r0, r1, r2):
    """Radius of the circle tangent (outside) to three circles centred at (0, 0),
    (x1, 0), (x2, y2); 0 if there is none."""
    # 2 c_i . p = |c_i|^2 - r_i^2 + r_0^2 - 2 (r_i - r_0) rho
    b1 = x1 * x1 - r1 * r1 + r0 * r0
    g1 = -2.0 * (r1 - r0)
    b2 = x2 * x2 + y2 * y2 - r2 * r2 + r0 * r0
    g2 = -2.0 * (r2 - r0)
    if x1 == 0.0 or y2 == 0.0:
        return 0.0
    ux = b1 / (2.0 * x1)
    vx = g1 / (2.0 * x1)
    uy = (b2 - 2.0 * x2 * ux) / (2.0 * y2)
    vy = (g2 - 2.0 * x2 * vx) / (2.0 * y2)
    qa = vx * vx + vy * vy - 1.0
    qb = 2.0 * (ux * vx + uy * vy - r0)
    qc = ux * ux + uy * uy - r0 * r0
    return _smallest_positive_root(qa, qb, qc)


@njit(**JIT_GIL)
def _smallest_positive_root(qa, qb, qc):
    scale = abs(qa) + abs(qb) + abs(qc)
    if scale == 0.0:
        return 0.0
    if abs(qa) <= 1e-14 * scale:
        if qb == 0.0:
            return 0.0
        x = -qc / qb
        return x if x > 0.0 else 0.0
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return 0.0
    sq = math.sqrt(disc)
    q = -0.5 * (qb + (sq if qb >= 0.0 else -sq))
    x1 = q / qa
    x2 = qc / q if q != 0.0 else x1
    best = 0.0
    for x in (x1, x2):
        if x > 0.0 and (best == 0.0 or x < best):
            best = x
    return best


@njit(**JIT_GIL)
def _entry_radii(indptr, members, fpos, frad, fverts, theta, out_r):
    """MSP entry radius of every throat group (CSR ``indptr``/``members`` of triangles
    of real and mirrored spheres, ``fverts`` their sphere ids)."""
    n_groups = indptr.shape[0] - 1
    cos_t = math.cos(theta)
    local = np.empty(3, np.int64)
    cap = 3 * (indptr[1:] - indptr[:-1]).max() if n_groups > 0 else 3
    vid = np.empty(cap, np.int64)
    vrad = np.empty(cap)
    valpha = np.empty(cap)
    wet = np.empty(cap)
    ea = np.empty(cap, np.int64)
    eb = np.empty(cap, np.int64)
    elen = np.empty(cap)
    ecount = np.empty(cap, np.int64)
    for g in range(n_groups):
        nv = 0
        ne = 0
        area_void = 0.0
        rmax = 0.0
        for m in range(indptr[g], indptr[g + 1]):
            f = members[m]
            rr = _facet_incircle(fpos[f], frad[f])
            if rr > rmax:
                rmax = rr
            for k in range(3):
                s = fverts[f, k]
                found = -1
                for v in range(nv):
                    if vid[v] == s:
                        found = v
                if found < 0:
                    vid[nv] = s
                    vrad[nv] = frad[f, k]
                    valpha[nv] = 0.0
                    found = nv
                    nv += 1
                local[k] = found
            ux = fpos[f, 1, 0] - fpos[f, 0, 0]
            uy = fpos[f, 1, 1] - fpos[f, 0, 1]
            uz = fpos[f, 1, 2] - fpos[f, 0, 2]
            vx = fpos[f, 2, 0] - fpos[f, 0, 0]
            vy = fpos[f, 2, 1] - fpos[f, 0, 1]
            vz = fpos[f, 2, 2] - fpos[f, 0, 2]
            cx = uy * vz - uz * vy
            cy = uz * vx - ux * vz
            cz = ux * vy - uy * vx
            area = 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
            sectors = 0.0
            for k in range(3):
                k1 = (k + 1) % 3
                k2 = (k + 2) % 3
                ax = fpos[f, k1, 0] - fpos[f, k, 0]
                ay = fpos[f, k1, 1] - fpos[f, k, 1]
                az = fpos[f, k1, 2] - fpos[f, k, 2]
                bx = fpos[f, k2, 0] - fpos[f, k, 0]
                by = fpos[f, k2, 1] - fpos[f, k, 1]
                bz = fpos[f, k2, 2] - fpos[f, k, 2]
                la = math.sqrt(ax * ax + ay * ay + az * az)
                lb = math.sqrt(bx * bx + by * by + bz * bz)
                alpha = _acos((ax * bx + ay * by + az * bz) / (la * lb))
                valpha[local[k]] += alpha
                sectors += 0.5 * alpha * frad[f, k] * frad[f, k]
                # edge k -> k1, kept once per group (count occurrences)
                p, q = local[k], local[k1]
                if p > q:
                    p, q = q, p
                found = -1
                for e in range(ne):
                    if ea[e] == p and eb[e] == q:
                        found = e
                if found >= 0:
                    ecount[found] += 1
                else:
                    ea[ne] = p
                    eb[ne] = q
                    elen[ne] = la
                    ecount[ne] = 1
                    ne += 1
            area_void += area - sectors
        # keep the boundary edges of the union (those of one facet)
        nb = 0
        for e in range(ne):
            if ecount[e] == 1:
                ea[nb] = ea[e]
                eb[nb] = eb[e]
                elen[nb] = elen[e]
                nb += 1
        rmin = 0.0
        for e in range(nb):
            rb = _bridge_radius(elen[e], vrad[ea[e]], vrad[eb[e]], cos_t)
            if rb > rmin:
                rmin = rb
        if rmax <= rmin:
            out_r[g] = rmin if rmin > 0.0 else rmax
            continue
        lo = rmin if rmin > 0.0 else 1e-9 * rmax
        f_lo = _msp_force(lo, nb, ea, eb, elen, nv, vrad, valpha, area_void, cos_t, theta, wet)
        if f_lo <= 0.0:
            out_r[g] = lo
            continue
        hi = rmax
        f_hi = _msp_force(hi, nb, ea, eb, elen, nv, vrad, valpha, area_void, cos_t, theta, wet)
        if f_hi >= 0.0:
            out_r[g] = hi
            continue
        side = 0
        x = hi
        for _ in range(200):                        # Illinois regula falsi
            x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            fx = _msp_force(x, nb, ea, eb, elen, nv, vrad, valpha, area_void, cos_t, theta, wet)
            if fx == 0.0 or hi - lo <= 1e-12 * rmax:
                break
            if fx > 0.0:
                lo, f_lo = x, fx
                if side == 1:
                    f_hi *= 0.5
                side = 1
            else:
                hi, f_hi = x, fx
                if side == -1:
                    f_lo *= 0.5
                side = -1
        out_r[g] = x


@njit(**JIT_GIL)
def _facet_incircle(pos, rad):
    ux = pos[1, 0] - pos[0, 0]
    uy = pos[1, 1] - pos[0, 1]
    uz = pos[1, 2] - pos[0, 2]
    vx = pos[2, 0] - pos[0, 0]
    vy = pos[2, 1] - pos[0, 1]
    vz = pos[2, 2] - pos[0, 2]
    x1 = math.sqrt(ux * ux + uy * uy + uz * uz)
    if x1 == 0.0:
        return 0.0
    x2 = (ux * vx + uy * vy + uz * vz) / x1
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    y2 = math.sqrt(cx * cx + cy * cy + cz * cz) / x1
    return _incircle(x1, x2, y2, rad[0], rad[1], rad[2])


def _throat_groups(network):
    """(group of each throat or -1 inside a pore group, CSR indptr, members) of the
    throats joining two pore groups."""
    groups = pore_groups(network)
    ga = groups[network.throats[:, 0]]
    gb = groups[network.throats[:, 1]]
    external = ga != gb
    lo = np.minimum(ga, gb)
    hi = np.maximum(ga, gb)
    key = lo * (int(groups.max()) + 1 if groups.size else 1) + hi
    ext = np.flatnonzero(external)
    uniq, inverse = np.unique(key[ext], return_inverse=True)
    of_throat = np.full(network.n_throats, -1, dtype=np.int64)
    of_throat[ext] = inverse
    order = np.argsort(inverse, kind="stable")
    members = ext[order].astype(np.int64)
    indptr = np.zeros(uniq.size + 1, dtype=np.int64)
    np.cumsum(np.bincount(inverse, minlength=uniq.size), out=indptr[1:])
    return of_throat, indptr, members


def _mirrored_triangles(tri, facets):
    """Triangles of real spheres that tile each facet's section mirrored across its walls.

    Returns ``(owner, position (m, 3, 3), radius (m, 3), ids (m, 3))``: the facet each
    triangle belongs to, its vertices and sphere ids (a mirror image of sphere ``s``
    across wall ``f`` is ``n (1 + f) + s``; across walls ``f < g`` ``n (7 + 6 f + g) + s``).
    """
    n = tri.n_spheres
    normals = FACE_NORMALS
    offsets = face_plane_offsets(tri.lo, tri.hi)
    fict = facets >= n
    m = fict.sum(axis=1)
    order = np.argsort(fict, axis=1, kind="stable")
    v = np.take_along_axis(facets, order, axis=1)           # real vertices first
    owners, positions, radii, ids = [], [], [], []

    def mirror(points, f):
        depth = offsets[f] - np.einsum("ij,ij->i", normals[f], points)
        return points + 2.0 * depth[:, None] * normals[f]

    sel = np.flatnonzero(m == 0)
    owners.append(sel)
    positions.append(tri.centers[v[sel]])
    radii.append(tri.radii[v[sel]])
    ids.append(v[sel])
    sel = np.flatnonzero(m == 1)
    if sel.size:
        a, b, f = v[sel, 0], v[sel, 1], v[sel, 2] - n
        pa, pb = tri.centers[a], tri.centers[b]
        ma, mb = mirror(pa, f), mirror(pb, f)
        ia, ib = n * (1 + f) + a, n * (1 + f) + b
        ra, rb = tri.radii[a], tri.radii[b]
        owners += [sel, sel]
        positions += [np.stack([pa, pb, mb], axis=1), np.stack([pa, mb, ma], axis=1)]
        radii += [np.stack([ra, rb, rb], axis=1), np.stack([ra, rb, ra], axis=1)]
        ids += [np.stack([a, b, ib], axis=1), np.stack([a, ib, ia], axis=1)]
    sel = np.flatnonzero(m == 2)
    if sel.size:
        a = v[sel, 0]
        f = np.minimum(v[sel, 1], v[sel, 2]) - n
        g = np.maximum(v[sel, 1], v[sel, 2]) - n
        pa = tri.centers[a]
        p1, p2 = mirror(pa, f), mirror(pa, g)
        p12 = mirror(p1, g)
        ra = tri.radii[a]
        i1, i2, i12 = n * (1 + f) + a, n * (1 + g) + a, n * (7 + 6 * f + g) + a
        owners += [sel, sel]
        positions += [np.stack([pa, p1, p12], axis=1), np.stack([pa, p12, p2], axis=1)]
        radii += [np.stack([ra, ra, ra], axis=1)] * 2
        ids += [np.stack([a, i1, i12], axis=1), np.stack([a, i12, i2], axis=1)]
    return (np.concatenate(owners).astype(np.int64), np.concatenate(positions),
            np.concatenate(radii), np.concatenate(ids).astype(np.int64))


def msp_radius(position, radius, contact_angle=0.0) -> np.ndarray:
    r"""MSP entry radius :math:`r` [m] of throat sections of three spheres each.

    Parameters
    ----------
    position : array_like, shape (n, 3, 3)
        Centres [m] of the three spheres of each section (they span its plane).
    radius : array_like, shape (n, 3)
        Their radii [m].
    contact_angle : float
        :math:`\theta` [rad] in [0, pi/2).

    Returns
    -------
    ndarray, shape (n,)
        The meniscus radius of the force balance of the module Notes
        (:math:`P_e = \gamma / r`), YADE's ``getMSPRcByPosRadius`` at
        :math:`\theta = 0`.
    """
    theta = real_number(contact_angle, "contact_angle", "rad")
    if not 0.0 <= theta < 0.5 * math.pi:
        raise ValueError(f"contact_angle must be in [0, pi/2) rad for the wetting phase, got "
                         f"{theta!r} rad ({math.degrees(theta):.6g} degrees)")
    pos = np.ascontiguousarray(np.asarray(position, dtype=np.float64).reshape(-1, 3, 3))
    rad = np.ascontiguousarray(np.asarray(radius, dtype=np.float64).reshape(-1, 3))
    if rad.shape[0] != pos.shape[0]:
        raise ValueError(f"need three radii per section: {pos.shape[0]} sections, radius shape "
                         f"{np.shape(radius)}")
    n = pos.shape[0]
    ids = np.ascontiguousarray(np.tile(np.arange(3, dtype=np.int64), (n, 1)))
    out = np.zeros(n)
    if n:
        _entry_radii(np.arange(n + 1, dtype=np.int64), np.arange(n, dtype=np.int64), pos, rad,
                     ids, theta, out)
    return out


def entry_radii(network, contact_angle=0.0):
    """MSP entry radius :math:`r` of every throat [m], shape (n_throats,) (module Notes).

    ``inf`` inside a pore group (entry pressure 0), 0 for a throat closed by overlaps.
    """
    network = _check_network(network)
    theta = real_number(contact_angle, "contact_angle", "rad")
    tri = network.triangulation
    of_throat, indptr, members = _throat_groups(network)
    owner, pos, rad, ids = _mirrored_triangles(tri, tri.facets)
    # triangles of each throat group: CSR over the groups' facets, then their triangles
    group_of_triangle = of_throat[owner]
    keep = group_of_triangle >= 0
    tri_index = np.flatnonzero(keep)
    order = np.argsort(group_of_triangle[keep], kind="stable")
    tri_members = tri_index[order].astype(np.int64)
    n_groups = indptr.size - 1
    tri_indptr = np.zeros(n_groups + 1, dtype=np.int64)
    np.cumsum(np.bincount(group_of_triangle[keep], minlength=n_groups), out=tri_indptr[1:])
    out_r = np.zeros(n_groups)
    if n_groups:
        _entry_radii(tri_indptr, tri_members, np.ascontiguousarray(pos),
                     np.ascontiguousarray(rad), np.ascontiguousarray(ids), theta, out_r)
    radius = np.full(network.n_throats, np.inf)
    ext = of_throat >= 0
    radius[ext] = out_r[of_throat[ext]]
    return radius


def entry_pressures(network, surface_tension, contact_angle=0.0) -> np.ndarray:
    r"""Drainage entry capillary pressure of every throat [Pa], shape (n_throats,).

    Parameters
    ----------
    network : PoreNetwork
    surface_tension : float
        :math:`\gamma` [N/m], > 0.
    contact_angle : float
        :math:`\theta` [rad] of the wetting phase, in [0, pi/2).

    Returns
    -------
    ndarray
        :math:`P_e = \gamma / r` with the Mayer--Stowe--Princen radius :math:`r`
        of the throat section, or :math:`\gamma\cos\theta / r_{ins}` for a wall
        throat (module Notes); 0 inside a pore group of a degenerate packing;
        ``inf`` for a throat closed by overlapping spheres (it cannot be entered).
    """
    network = _check_network(network)
    gamma, theta = _check_fluids(surface_tension, contact_angle)
    with np.errstate(divide="ignore"):
        return gamma / entry_radii(network, theta)


@njit(**JIT_GIL)
def _inscribed_kernel(pos, rad, wal, offsets, normals, out):
    for c in range(pos.shape[0]):
        real = np.empty(4, np.int64)
        walls = np.empty(4, np.int64)
        nr = 0
        nw = 0
        for k in range(4):
            if wal[c, k] < 0:
                real[nr] = k
                nr += 1
            else:
                walls[nw] = wal[c, k]
                nw += 1
        if nr == 0:
            out[c] = 0.0
            continue
        a = real[0]
        r0 = rad[c, a]
        mat = np.zeros((3, 3))
        b = np.zeros(3)
        g = np.zeros(3)
        row = 0
        for q in range(1, nr):
            i = real[q]
            s = 0.0
            for d in range(3):
                dd = pos[c, i, d] - pos[c, a, d]
                mat[row, d] = 2.0 * dd
                s += dd * dd
            ri = rad[c, i]
            b[row] = s - ri * ri + r0 * r0
            g[row] = -2.0 * (ri - r0)
            row += 1
        for q in range(nw):
            f = walls[q]
            depth = offsets[f]
            for d in range(3):
                mat[row, d] = normals[f, d]
                depth -= normals[f, d] * pos[c, a, d]
            b[row] = depth                  # the centre on the wall (a mirror plane)
            g[row] = 0.0
            row += 1
        det = (mat[0, 0] * (mat[1, 1] * mat[2, 2] - mat[1, 2] * mat[2, 1])
               - mat[0, 1] * (mat[1, 0] * mat[2, 2] - mat[1, 2] * mat[2, 0])
               + mat[0, 2] * (mat[1, 0] * mat[2, 1] - mat[1, 1] * mat[2, 0]))
        norm = 1.0
        for i in range(3):
            norm *= math.sqrt(mat[i, 0] ** 2 + mat[i, 1] ** 2 + mat[i, 2] ** 2)
        if norm == 0.0 or abs(det) <= 1e-10 * norm:
            out[c] = 0.0
            continue
        u = np.zeros(3)
        v = np.zeros(3)
        for col in range(3):            # Cramer's rule for y = u + v rho
            m1 = mat.copy()
            m2 = mat.copy()
            for i in range(3):
                m1[i, col] = b[i]
                m2[i, col] = g[i]
            u[col] = (m1[0, 0] * (m1[1, 1] * m1[2, 2] - m1[1, 2] * m1[2, 1])
                      - m1[0, 1] * (m1[1, 0] * m1[2, 2] - m1[1, 2] * m1[2, 0])
                      + m1[0, 2] * (m1[1, 0] * m1[2, 1] - m1[1, 1] * m1[2, 0])) / det
            v[col] = (m2[0, 0] * (m2[1, 1] * m2[2, 2] - m2[1, 2] * m2[2, 1])
                      - m2[0, 1] * (m2[1, 0] * m2[2, 2] - m2[1, 2] * m2[2, 0])
                      + m2[0, 2] * (m2[1, 0] * m2[2, 1] - m2[1, 1] * m2[2, 0])) / det
        qa = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - 1.0
        qb = 2.0 * (u[0] * v[0] + u[1] * v[1] + u[2] * v[2] - r0)
        qc = u[0] * u[0] + u[1] * u[1] + u[2] * u[2] - r0 * r0
        out[c] = _smallest_positive_root(qa, qb, qc)


def inscribed_radii(network) -> np.ndarray:
    """Radius of the sphere inscribed in each pore [m], shape (n_pores,) (module Notes).

    The sphere tangent to the cell's spheres and walls; a pore group takes its
    largest member's; 0 for flat cells. Cached on the network.
    """
    network = _check_network(network)
    cached = getattr(network, "_two_phase_inscribed", None)
    if cached is not None:
        return cached
    tri = network.triangulation
    pos, rad, wal = vertex_arrays(tri, tri.tetra[network.cells])
    out = np.zeros(network.n_pores)
    _inscribed_kernel(np.ascontiguousarray(pos), np.ascontiguousarray(rad),
                      np.ascontiguousarray(wal), face_plane_offsets(tri.lo, tri.hi), FACE_NORMALS,
                      out)
    out[_flat_cells(network)] = 0.0
    groups = pore_groups(network)
    best = np.zeros(int(groups.max()) + 1 if groups.size else 0)
    np.maximum.at(best, groups, out)
    out = np.where(_flat_cells(network), 0.0, best[groups])
    network._two_phase_inscribed = out
    return out


def imbibition_pressures(network, surface_tension, contact_angle=0.0) -> np.ndarray:
    r"""Imbibition threshold of every pore, :math:`2\gamma\cos\theta / r_{ins}` [Pa].

    Shape (n_pores,); the pore refills when :math:`P_c` falls below it (module
    Notes); ``inf`` for flat cells (:math:`r_{ins} = 0`).
    """
    network = _check_network(network)
    gamma, theta = _check_fluids(surface_tension, contact_angle)
    r = inscribed_radii(network)
    with np.errstate(divide="ignore"):
        return 2.0 * gamma * math.cos(theta) / r


# ----------------------------------------------------------------------------- invasion
@njit(**JIT_GIL)
def _heap_push(hq, hs, hp, hc, size, q, s, p, c):
    i = size
    hq[i], hs[i], hp[i], hc[i] = q, s, p, c
    while i > 0:
        parent = (i - 1) // 2
        if hq[parent] < hq[i] or (hq[parent] == hq[i] and hs[parent] < hs[i]):
            break
        hq[i], hq[parent] = hq[parent], hq[i]
        hs[i], hs[parent] = hs[parent], hs[i]
        hp[i], hp[parent] = hp[parent], hp[i]
        hc[i], hc[parent] = hc[parent], hc[i]
        i = parent
    return size + 1


@njit(**JIT_GIL)
def _heap_pop(hq, hs, hp, hc, size):
    size -= 1
    hq[0], hs[0], hp[0], hc[0] = hq[size], hs[size], hp[size], hc[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        best = left
        right = left + 1
        if right < size and (hq[right] < hq[left]
                             or (hq[right] == hq[left] and hs[right] < hs[left])):
            best = right
        if hq[i] < hq[best] or (hq[i] == hq[best] and hs[i] < hs[best]):
            break
        hq[i], hq[best] = hq[best], hq[i]
        hs[i], hs[best] = hs[best], hs[i]
        hp[i], hp[best] = hp[best], hp[i]
        hc[i], hc[best] = hc[best], hc[i]
        i = best
    return size


@njit(**JIT_GIL)
def _connected(indptr, nbr, phase, value, seeds, out):
    """out[i]: pore i of phase `value` is joined through such pores to a seed of it."""
    n = phase.shape[0]
    stack = np.empty(n, np.int64)
    top = 0
    for i in range(n):
        out[i] = False
    for i in range(n):
        if seeds[i] and phase[i] == value:
            out[i] = True
            stack[top] = i
            top += 1
    while top > 0:
        top -= 1
        i = stack[top]
        for m in range(indptr[i], indptr[i + 1]):
            j = nbr[m]
            if not out[j] and phase[j] == value:
                out[j] = True
                stack[top] = j
                top += 1


@njit(**JIT_GIL)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(**JIT_GIL)
def _union(parent, a, b):
    ra = _find(parent, a)
    rb = _find(parent, b)
    if ra != rb:
        parent[ra] = rb


@njit(**JIT_GIL)
def _invade(indptr, nbr, thr, throat_cost, pore_cost, source, sink, phase, invader, level,
            strict, trapping, scale, order, level_of):
    """Invade `phase` with `invader` up to `level` (module Notes); returns the number of
    pores invaded. Cost of entering pore j through throat t: max(throat_cost[t],
    pore_cost[j]); from the reservoir (source pores): pore_cost[j]. Invade while
    cost <= level (cost < level if `strict`). ``order`` and ``level_of`` (n,) receive
    the invaded pores in order and the running maximum of their costs."""
    n = phase.shape[0]
    defender = 1 - invader
    active = np.zeros(n, np.bool_)
    _connected(indptr, nbr, phase, invader, source, active)
    free = np.zeros(n, np.bool_)
    if trapping:
        _connected(indptr, nbr, phase, defender, sink, free)
    else:
        for i in range(n):
            free[i] = phase[i] == defender
    cap = nbr.shape[0] + n + 1
    hq = np.empty(cap)
    hs = np.empty(cap, np.int64)
    hp = np.empty(cap, np.int64)
    hc = np.empty(cap)
    size = 0
    seq = 0
    inv_scale = 1.0 / (TIE_TOLERANCE * scale)
    # only entries this level can take go into the heap (the others would never be popped)
    for i in range(n):
        if source[i] and free[i]:
            c = pore_cost[i]
            if c < level or (c == level and not strict):
                size = _heap_push(hq, hs, hp, hc, size, np.floor(c * inv_scale + 0.5), seq, i,
                                  c)
                seq += 1
    for i in range(n):
        if active[i]:
            for m in range(indptr[i], indptr[i + 1]):
                j = nbr[m]
                if free[j]:
                    c = max(throat_cost[thr[m]], pore_cost[j])
                    if c < level or (c == level and not strict):
                        size = _heap_push(hq, hs, hp, hc, size, np.floor(c * inv_scale + 0.5),
                                          seq, j, c)
                        seq += 1
    stack = np.empty(n, np.int64)
    run_max = -np.inf
    run_cost = -np.inf
    n_inv = 0
    while size > 0:
        c = hc[0]
        j = hp[0]
        qj = hq[0]
        size = _heap_pop(hq, hs, hp, hc, size)
        if phase[j] != defender or not free[j]:
            continue
        phase[j] = invader
        if qj > run_max:
            run_max = qj
            run_cost = c
        order[n_inv] = j
        level_of[n_inv] = run_cost
        n_inv += 1
        active[j] = True
        # j's neighbours, and the invader's clusters j joins to the reservoir (a cluster
        # cut off before, e.g. a wetting phase trapped by the drainage, now reached)
        top = 0
        stack[top] = j
        top += 1
        while top > 0:
            top -= 1
            i = stack[top]
            for m in range(indptr[i], indptr[i + 1]):
                k = nbr[m]
                if phase[k] == invader:
                    if not active[k]:
                        active[k] = True
                        stack[top] = k
                        top += 1
                elif free[k]:
                    if size >= cap:
                        continue    # cannot happen: each pore sends its half-throats once
                    ck = max(throat_cost[thr[m]], pore_cost[k])
                    if ck < level or (ck == level and not strict):
                        size = _heap_push(hq, hs, hp, hc, size, np.floor(ck * inv_scale + 0.5),
                                          seq, k, ck)
                        seq += 1
    if not trapping or n_inv == 0:
        return n_inv
    # reverse invasion order: was the defender's cluster joined to its reservoir?
    parent = np.arange(n + 1)
    present = np.zeros(n, np.bool_)
    for i in range(n):
        if phase[i] == defender:
            present[i] = True
            if sink[i]:
                _union(parent, i, n)
    for i in range(n):
        if present[i]:
            for m in range(indptr[i], indptr[i + 1]):
                j = nbr[m]
                if j > i and present[j]:
                    _union(parent, i, j)
    kept = n_inv
    end = n_inv
    while end > 0:                      # one event (one level of the running maximum)
        start = end - 1
        while start > 0 and level_of[start - 1] == level_of[end - 1]:
            start -= 1
        for q in range(start, end):
            present[order[q]] = True
        for q in range(start, end):
            j = order[q]
            if sink[j]:
                _union(parent, j, n)
            for m in range(indptr[j], indptr[j + 1]):
                k = nbr[m]
                if present[k]:
                    _union(parent, j, k)
        for q in range(start, end):
            j = order[q]
            if _find(parent, j) != _find(parent, n):
                phase[j] = defender
                kept -= 1
        end = start
    return kept


def _adjacency(n, throats):
    """CSR (indptr, neighbour, throat) of the pores through the given throats."""
    t = np.asarray(throats, dtype=np.int64)
    index = np.flatnonzero(np.ones(t.shape[0], dtype=bool))
    rows = np.concatenate([t[:, 0], t[:, 1]])
    cols = np.concatenate([t[:, 1], t[:, 0]])
    ids = np.concatenate([index, index])
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, cols[order].astype(np.int64), ids[order].astype(np.int64)


class TwoPhaseState:
    r"""Phases of the pores of a frozen network at a capillary pressure (module Notes).

    Parameters
    ----------
    network : PoreNetwork
    surface_tension : float
        :math:`\gamma` [N/m], > 0.
    contact_angle : float
        :math:`\theta` [rad] of the wetting phase, in [0, pi/2).
    inlet, outlet : str or int
        Faces (``"x_lo"`` .. ``"z_hi"`` or 0..5) beyond which the non-wetting and
        the wetting reservoirs lie; different faces.
    trapping : bool
        Whether a phase cut off from its reservoir stays (module Notes).
    reservoir_layer : bool
        Whether the pores touching the outlet face belong to the wetting reservoir
        (default True): they are never drained, as YADE's reservoir cells, so the
        wetting phase of the sample stays connected to the reservoir through
        them (a porous plate wetted by its reservoir). False: they drain like any
        pore, and once every outlet pore is non-wetting the remaining wetting
        phase is trapped (with ``trapping``): in a random packing of 1 000
        spheres that stops the drainage at about 0.4 saturation
        (tests/test_yade_unsaturated.py).

    Attributes
    ----------
    network, surface_tension, contact_angle, trapping, reservoir_layer
        As given; ``inlet`` and ``outlet`` as face indices 0..5.
    entry_pressure : ndarray, shape (n_throats,)
        :func:`entry_pressures` [Pa].
    imbibition_pressure : ndarray, shape (n_pores,)
        :func:`imbibition_pressures` [Pa].
    capillary_pressure : float
        Current :math:`P_c` [Pa]; 0 initially, with every pore wetting.
    """

    def __init__(self, network, surface_tension, contact_angle=0.0, *, inlet="z_hi",
                 outlet="z_lo", trapping=True, reservoir_layer=True):
        self.network = _check_network(network)
        self.surface_tension, self.contact_angle = _check_fluids(surface_tension, contact_angle)
        self.inlet, self.outlet = _check_faces(inlet, outlet)
        if not isinstance(trapping, (bool, np.bool_)):
            raise TypeError(f"trapping must be True or False, got {trapping!r}")
        self.trapping = bool(trapping)
        if not isinstance(reservoir_layer, (bool, np.bool_)):
            raise TypeError(f"reservoir_layer must be True or False, got {reservoir_layer!r}")
        self.reservoir_layer = bool(reservoir_layer)
        self.entry_pressure = entry_pressures(network, self.surface_tension, self.contact_angle)
        self.imbibition_pressure = imbibition_pressures(network, self.surface_tension,
                                                        self.contact_angle)
        n = network.n_pores
        self._inlet_pores = np.ascontiguousarray(network.boundary[:, self.inlet])
        self._outlet_pores = np.ascontiguousarray(network.boundary[:, self.outlet])
        if not self._inlet_pores.any():
            raise ValueError(f"no pore touches the inlet face {FACES[self.inlet]}")
        if not self._outlet_pores.any():
            raise ValueError(f"no pore touches the outlet face {FACES[self.outlet]}")
        open_ = np.isfinite(self.entry_pressure)
        self._indptr, self._nbr, local = _adjacency(n, network.throats[open_])
        self._thr = np.ascontiguousarray(np.flatnonzero(open_)[local])
        flat = _flat_cells(network)
        self._drain_pore_cost = np.where(flat, 0.0, self.imbibition_pressure)
        if self.reservoir_layer:
            self._drain_pore_cost[self._outlet_pores] = np.inf
        self._imbibe_pore_cost = -self.imbibition_pressure
        self._imbibe_throat_cost = np.full(network.n_throats, -np.inf)
        finite = np.concatenate([self.entry_pressure[np.isfinite(self.entry_pressure)],
                                 self.imbibition_pressure[np.isfinite(self.imbibition_pressure)]])
        self._scale = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
        self._phase = np.zeros(n, dtype=np.int8)
        self._trapped = None
        self.capillary_pressure = 0.0

    # -- state -----------------------------------------------------------------------------
    @property
    def phase(self) -> np.ndarray:
        """Phase of each pore, ``WETTING`` or ``NON_WETTING`` (int8 copy, shape (n_pores,))."""
        return self._phase.copy()

    @property
    def trapped(self) -> np.ndarray:
        """Pores cut off from the reservoir of their own phase (bool copy, (n_pores,)):
        wetting pores with no wetting path to the outlet, non-wetting pores with no
        non-wetting path to the inlet (evaluated when asked for)."""
        if self._trapped is None:
            w = np.zeros(self._phase.size, dtype=np.bool_)
            nw = np.zeros(self._phase.size, dtype=np.bool_)
            _connected(self._indptr, self._nbr, self._phase, WETTING, self._outlet_pores, w)
            _connected(self._indptr, self._nbr, self._phase, NON_WETTING, self._inlet_pores, nw)
            self._trapped = ~(w | nw)
        return self._trapped.copy()

    def _update_trapped(self):
        self._trapped = None

    def _work(self):
        n = self.network.n_pores
        return np.empty(n, np.int64), np.empty(n)

    def _level(self, pc, name):
        return real_number(pc, name, "Pa", nonnegative=True)

    def drain(self, pc) -> int:
        """Raise the capillary pressure to ``pc`` [Pa] (>= the current one); returns the
        number of pores the non-wetting phase invaded."""
        pc = self._level(pc, "pc")
        if pc < self.capillary_pressure:
            raise ValueError(f"drain needs pc >= the current capillary pressure "
                             f"{self.capillary_pressure:.6g} Pa, got pc={pc!r} Pa (use imbibe)")
        n = _invade(self._indptr, self._nbr, self._thr, self.entry_pressure,
                    self._drain_pore_cost, self._inlet_pores, self._outlet_pores, self._phase,
                    NON_WETTING, pc, False, self.trapping, self._scale, *self._work())
        self.capillary_pressure = pc
        self._update_trapped()
        logger.debug("drainage to %.6g Pa: %d pores invaded", pc, n)
        return int(n)

    def imbibe(self, pc) -> int:
        """Lower the capillary pressure to ``pc`` [Pa] (<= the current one, >= 0); returns
        the number of pores the wetting phase refilled."""
        pc = self._level(pc, "pc")
        if pc > self.capillary_pressure:
            raise ValueError(f"imbibe needs pc <= the current capillary pressure "
                             f"{self.capillary_pressure:.6g} Pa, got pc={pc!r} Pa (use drain)")
        n = _invade(self._indptr, self._nbr, self._thr, self._imbibe_throat_cost,
                    self._imbibe_pore_cost, self._outlet_pores, self._inlet_pores, self._phase,
                    WETTING, -pc, True, self.trapping, self._scale, *self._work())
        self.capillary_pressure = pc
        self._update_trapped()
        logger.debug("imbibition to %.6g Pa: %d pores refilled", pc, n)
        return int(n)

    def _volume_mask(self, boundary):
        if boundary:
            return np.ones(self.network.n_pores, dtype=bool)
        tri = self.network.triangulation
        return tri.n_fictitious[self.network.cells] == 0

    def wetting_volume(self, *, boundary=True) -> float:
        """Void volume of the wetting pores [m³] (``boundary=False``: pores without wall
        vertices only)."""
        mask = self._volume_mask(boundary) & (self._phase == WETTING)
        return float(self.network.void_volume[mask].sum())

    def nonwetting_volume(self, *, boundary=True) -> float:
        """Void volume of the non-wetting pores [m³]."""
        mask = self._volume_mask(boundary) & (self._phase == NON_WETTING)
        return float(self.network.void_volume[mask].sum())

    def saturation(self, *, boundary=True) -> float:
        """Wetting saturation :math:`S_w`: wetting void volume over void volume.

        ``boundary=False`` counts only the pores without wall vertices (YADE's
        ``getSaturation(isSideBoundaryIncluded=False)``): the boundary pores along
        walls hold wetting corners a lattice's interior has not.
        """
        mask = self._volume_mask(boundary)
        total = float(self.network.void_volume[mask].sum())
        return self.wetting_volume(boundary=boundary) / total if total > 0 else 1.0

    def interfaces(self) -> np.ndarray:
        """Throats (int64 indices) between a wetting and a non-wetting pore: the menisci."""
        t = self.network.throats
        return np.flatnonzero(self._phase[t[:, 0]] != self._phase[t[:, 1]]).astype(np.int64)

    # -- re-triangulation and checkpoints ---------------------------------------------------
    def carry_over(self, network) -> "TwoPhaseState":
        """The same fluids at the same capillary pressure on a re-triangulated packing.

        Each new pore takes the phase of the old pore whose power centre is nearest to
        its power centre (a k-d tree); entry and imbibition pressures are those of the
        new network; trapping is evaluated on the new network.
        """
        from scipy.spatial import cKDTree

        new = TwoPhaseState(network, self.surface_tension, self.contact_angle,
                            inlet=self.inlet, outlet=self.outlet, trapping=self.trapping,
                            reservoir_layer=self.reservoir_layer)
        old_centre = self.network.geometry["centre"][self.network.cells]
        new_centre = network.geometry["centre"][network.cells]
        if old_centre.shape[0] and new_centre.shape[0]:
            nearest = cKDTree(old_centre).query(new_centre)[1]
            new._phase = self._phase[nearest].astype(np.int8)
        new.capillary_pressure = self.capillary_pressure
        new._update_trapped()
        return new

    def save_state(self) -> dict:
        """State tree (:mod:`coupling.io.checkpoint`): phases, capillary pressure, settings."""
        return dict(phase=self._phase.copy(), capillary_pressure=float(self.capillary_pressure),
                    surface_tension=self.surface_tension, contact_angle=self.contact_angle,
                    inlet=FACES[self.inlet], outlet=FACES[self.outlet], trapping=self.trapping,
                    reservoir_layer=self.reservoir_layer,
                    n_pores=int(self.network.n_pores))

    def load_state(self, state) -> None:
        """Restore a :meth:`save_state` tree of a state on the same network.

        Raises
        ------
        ValueError
            Missing keys, another number of pores, phases other than 0/1, or
            other fluids or faces than this state's.
        """
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict from save_state(), got {type(state).__name__}")
        missing = [k for k in ("phase", "capillary_pressure") if k not in state]
        if missing:
            raise ValueError(f"state lacks {', '.join(missing)}")
        phase = np.asarray(state["phase"])
        if phase.shape != (self.network.n_pores,):
            raise ValueError(f"state phase must have shape ({self.network.n_pores},), got "
                             f"{phase.shape}")
        if not np.all((phase == WETTING) | (phase == NON_WETTING)):
            raise ValueError("state phase must hold only WETTING (0) and NON_WETTING (1)")
        for key, mine in (("surface_tension", self.surface_tension),
                          ("contact_angle", self.contact_angle),
                          ("inlet", FACES[self.inlet]), ("outlet", FACES[self.outlet]),
                          ("reservoir_layer", self.reservoir_layer)):
            if key in state and state[key] != mine:
                raise ValueError(f"state {key}={state[key]!r} differs from this state's {mine!r}")
        pc = real_number(state["capillary_pressure"], "capillary_pressure", "Pa",
                         nonnegative=True)
        self._phase = phase.astype(np.int8).copy()
        self.capillary_pressure = pc
        self._update_trapped()


# ----------------------------------------------------------------------------- curve
def _levels(state, levels):
    """Drainage levels [Pa]: ``levels`` values from 0.9 of the lowest threshold to 1.25
    times the pressure at which a drainage without trapping (one invasion to the end)
    has invaded 99 % of the void it can reach."""
    if isinstance(levels, (bool, np.bool_)):
        raise TypeError(f"levels must be an int >= 2 or an increasing array of pressures [Pa], "
                        f"got {levels!r}")
    if isinstance(levels, numbers.Integral):
        if levels < 2:
            raise ValueError(f"levels must be >= 2, got {levels!r}")
        pe = state.entry_pressure[np.isfinite(state.entry_pressure) & (state.entry_pressure > 0)]
        pi = state.imbibition_pressure[np.isfinite(state.imbibition_pressure)]
        lows = [a.min() for a in (pe, pi) if a.size]
        lo = 0.9 * min(lows) if lows else 0.0
        phase = np.zeros(state.network.n_pores, dtype=np.int8)
        order, cost = state._work()
        m = _invade(state._indptr, state._nbr, state._thr, state.entry_pressure,
                    state._drain_pore_cost, state._inlet_pores, state._outlet_pores, phase,
                    NON_WETTING, 1e300, False, False, state._scale, order, cost)
        volume = np.cumsum(state.network.void_volume[order[:m]])
        k = int(np.searchsorted(volume, 0.99 * volume[-1])) if m else 0
        hi = float(cost[min(k, m - 1)]) if m else max(lo, 1.0)
        return np.linspace(lo, 1.25 * hi, int(levels))
    values = np.asarray(levels, dtype=np.float64).reshape(-1)
    if values.size < 2 or not np.all(np.isfinite(values)) or np.any(values < 0) \
            or np.any(np.diff(values) <= 0):
        raise ValueError("levels must be finite pressures >= 0 Pa in increasing order, got "
                         f"{values!r}")
    return values


class CapillaryCurve:
    r"""Capillary pressure--saturation curve of a drainage and the imbibition after it.

    Attributes
    ----------
    capillary_pressure : ndarray, shape (n,)
        :math:`P_c` of each level [Pa].
    saturation : ndarray, shape (n,)
        :math:`S_w` at each level (all pores).
    branch : ndarray of int8, shape (n,)
        0 drainage, 1 imbibition.
    phase : ndarray of int8, shape (n, n_pores)
        The phase of every pore at every level.
    network : PoreNetwork
        The network (for :meth:`write_vtk`).
    surface_tension, contact_angle : float
        [N/m], [rad].
    """

    def __init__(self, capillary_pressure, saturation, branch, phase, network, surface_tension,
                 contact_angle):
        self.capillary_pressure = np.asarray(capillary_pressure, dtype=np.float64)
        self.saturation = np.asarray(saturation, dtype=np.float64)
        self.branch = np.asarray(branch, dtype=np.int8)
        self.phase = np.asarray(phase, dtype=np.int8)
        self.network = network
        self.surface_tension = float(surface_tension)
        self.contact_angle = float(contact_angle)

    def __len__(self):
        return self.capillary_pressure.size

    def interfaces(self, level) -> np.ndarray:
        """Throats with a wetting and a non-wetting pore (the menisci) at level
        ``level`` (an index of the curve), int64 array."""
        if isinstance(level, (bool, np.bool_)) or not isinstance(level, numbers.Integral) \
                or not -len(self) <= level < len(self):
            raise ValueError(f"level must be an index of the {len(self)} levels, got {level!r}")
        t = self.network.throats
        phase = self.phase[int(level)]
        return np.flatnonzero(phase[t[:, 0]] != phase[t[:, 1]]).astype(np.int64)

    def write_hdf5(self, path) -> str:
        """Write the curve (and the phases) to an HDF5 file, atomically; returns the path.

        Datasets ``capillary_pressure`` [Pa], ``saturation``, ``branch``, ``phase``,
        ``interface_count`` (menisci at each level); attributes ``surface_tension`` [N/m], ``contact_angle`` [rad].
        """
        import h5py

        from coupling.io.atomic import atomic_write, check_folder

        path = check_folder(os.fspath(path))
        with atomic_write(path) as tmp:
            with h5py.File(tmp, "w") as f:
                f.create_dataset("capillary_pressure", data=self.capillary_pressure)
                f["capillary_pressure"].attrs["unit"] = "Pa"
                f.create_dataset("saturation", data=self.saturation)
                f.create_dataset("branch", data=self.branch)
                f.create_dataset("phase", data=self.phase, compression="gzip")
                f.create_dataset("interface_count",
                                 data=np.array([self.interfaces(k).size for k in range(len(self))],
                                               dtype=np.int64))
                f.attrs["surface_tension"] = self.surface_tension
                f.attrs["contact_angle"] = self.contact_angle
        return path

    def plot(self, path) -> str:
        """Draw :math:`P_c` against :math:`S_w` (drainage and imbibition) to a picture."""
        # a Figure with its own Agg canvas: no pyplot, the process's backend is left alone
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from coupling.io.recorder import check_picture_path

        path = check_picture_path(path)
        fig = Figure(figsize=(5, 4))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        for b, label in ((0, "drainage"), (1, "imbibition")):
            sel = self.branch == b
            if sel.any():
                ax.plot(self.saturation[sel], self.capillary_pressure[sel], "o-", ms=3,
                        label=label)
        ax.set_xlabel("wetting saturation $S_w$")
        ax.set_ylabel("capillary pressure $P_c$ [Pa]")
        ax.set_xlim(0, 1)
        ax.legend()
        fig.tight_layout()
        from coupling.io.atomic import atomic_write

        with atomic_write(path, keep_extension=True) as tmp:
            fig.savefig(tmp)
        return path

    def write_vtk(self, folder) -> str:
        """One ``.vtu`` of the pores per level (cell data ``phase``, ``pore``) and a
        ``phase.pvd`` series (time: the level index), and the menisci: one ``.vtu`` of
        the interface throats per level (their facets as polygons, cell data
        ``throat``, ``entry_pressure`` [Pa]) in ``interfaces.pvd``; returns the path of
        ``phase.pvd``."""
        import meshio

        from coupling.io.pvd import PVDSeries, write_vtu

        from .vtk import facet_polygons, pore_cells

        folder = os.fspath(folder)
        os.makedirs(folder, exist_ok=True)
        net = self.network
        groups = pore_cells(net.triangulation, net.cells)
        points, cells, start, order = [], [], 0, []
        for kind, sel, pts in groups:
            m, nv = pts.shape[:2]
            points.append(pts.reshape(-1, 3))
            cells.append((kind, start + np.arange(m * nv, dtype=np.int64).reshape(m, nv)))
            start += m * nv
            order.append(sel)
        points = np.concatenate(points)
        series = PVDSeries(os.path.join(folder, "phase.pvd"))
        series.rewind(0.0)
        for level in range(len(self)):
            data = dict(phase=[self.phase[level, sel].astype(np.int64) for sel in order],
                        pore=[sel.astype(np.int64) for sel in order])
            mesh = meshio.Mesh(points, cells, cell_data=data)
            mesh.field_data = {}
            name = f"phase_{level:06d}.vtu"
            write_vtu(os.path.join(folder, name), mesh)
            series.add(float(level), name)
        entry = entry_pressures(net, self.surface_tension, self.contact_angle)
        menisci = PVDSeries(os.path.join(folder, "interfaces.pvd"))
        menisci.rewind(0.0)
        for level in range(len(self)):
            throats = self.interfaces(level)
            pts, cells, data_t, start = [np.zeros((0, 3))], [], [], 0
            for kind, sel, poly in facet_polygons(net.triangulation, net.triangulation.facets[throats]):
                m, nv = poly.shape[:2]
                pts.append(poly.reshape(-1, 3))
                cells.append((kind, start + np.arange(m * nv, dtype=np.int64).reshape(m, nv)))
                data_t.append(throats[sel])
                start += m * nv
            if not cells:       # no meniscus: an empty polygon block keeps the file valid
                cells, data_t = [("triangle", np.zeros((0, 3), dtype=np.int64))], [throats]
            mesh = meshio.Mesh(np.concatenate(pts), cells,
                               cell_data=dict(throat=[t.astype(np.int64) for t in data_t],
                                              entry_pressure=[entry[t] for t in data_t]))
            mesh.field_data = {}
            name = f"interfaces_{level:06d}.vtu"
            write_vtu(os.path.join(folder, name), mesh)
            menisci.add(float(level), name)
        return series.path


def drainage_curve(network, surface_tension, contact_angle=0.0, *, levels=50, inlet="z_hi",
                   outlet="z_lo", trapping=True, reservoir_layer=True,
                   imbibition=True) -> CapillaryCurve:
    r"""Primary drainage (and imbibition back) of a network at a series of :math:`P_c`.

    Parameters
    ----------
    network : PoreNetwork
    surface_tension, contact_angle : float
        :math:`\gamma` [N/m] > 0, :math:`\theta` [rad] in [0, pi/2).
    levels : int or array_like
        Number of drainage levels (default 50), spread evenly from 0.9 times the
        lowest threshold to 1.25 times the pressure at which a drainage without
        trapping leaves 1 % of the void it can reach wetting; or the increasing
        pressures [Pa].
    inlet, outlet, trapping, reservoir_layer
        As :class:`TwoPhaseState`.
    imbibition : bool
        Follow the drainage with an imbibition through the same levels in
        reverse (the top one excluded).

    Returns
    -------
    CapillaryCurve
    """
    state = TwoPhaseState(network, surface_tension, contact_angle, inlet=inlet, outlet=outlet,
                          trapping=trapping, reservoir_layer=reservoir_layer)
    if not isinstance(imbibition, (bool, np.bool_)):
        raise TypeError(f"imbibition must be True or False, got {imbibition!r}")
    values = _levels(state, levels)
    pcs, sws, branch, phases = [], [], [], []
    for p in values:
        state.drain(p)
        pcs.append(p)
        sws.append(state.saturation())
        branch.append(0)
        phases.append(state._phase.copy())
    if imbibition:
        for p in values[-2::-1]:
            state.imbibe(p)
            pcs.append(p)
            sws.append(state.saturation())
            branch.append(1)
            phases.append(state._phase.copy())
    return CapillaryCurve(pcs, sws, branch, np.array(phases), network, state.surface_tension,
                          state.contact_angle)
