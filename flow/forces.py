r"""Fluid forces on the spheres from a solved pore-pressure field (PFV).

Contract
--------
Pure functions over a :class:`~flow.network.PoreNetwork` (its triangulation and
geometry) and a pore pressure array ``(n_pores,)`` [Pa]; the results are plain
arrays in N. Nothing here knows about the DEM.

Formula
-------
Let facet :math:`f` separate pores :math:`i` (``throats[f, 0]``) and :math:`j`
(``throats[f, 1]``), with unit normal :math:`n_f` pointing from :math:`i` to
:math:`j` (:func:`facet_normals`), area :math:`A_f` and fluid area
:math:`A^{fl}_f` (:func:`flow.geometry.facet_geometry`), and let
:math:`\Delta p_f = p_i - p_j`. The force on sphere :math:`k` is [1]_, [2]_

.. math::
    F_k = \sum_{f \ni k} \Delta p_f \Big( A^s_{k,f}
          + A^{fl}_f \frac{S_{k,f}}{\sum_{l \in f} S_{l,f}} \Big)\, n_f ,

* **pressure term** :math:`\Delta p_f A^s_{k,f} n_f`: :math:`A^s_{k,f}` is the
  solid cross-section of sphere :math:`k` in the facet (the circular sector
  :math:`\theta_k r_k^2 / 2`, :math:`\theta_k` the facet angle at :math:`k`;
  :func:`facet_solid_areas`). Why: the part of sphere :math:`k` in pore
  :math:`i` is closed by its cap and by its planar sectors on the facets of
  :math:`i` through :math:`k`; since :math:`\oint n\,dS = 0`, the uniform
  pressure :math:`p_i` on the cap gives :math:`p_i \sum_f A^s_{k,f}\, n_f^{out}`.
  A facet is seen from both pores with opposite normals, hence
  :math:`(p_i - p_j)`.
* **viscous term**: the shear stress on the solid walls of throat :math:`f` is
  :math:`\tau_f = \Delta p_f R_h / L` over its wetted sphere surface
  :math:`S_f = \sum_l S_{l,f}` (Chareyre et al. 2012 [1]_), with the
  hydraulic radius taken as :math:`R_h = A^{fl}_f L / S_f` (the fluid volume of
  a prismatic throat over its wetted surface), i.e. the total shear on the
  throat is the momentum balance of its fluid, :math:`\Delta p_f A^{fl}_f`,
  shared between its spheres in proportion to their wetted surfaces
  :math:`S_{k,f} = \sum_{v} \Omega_{k,v} r_k^2` (solid angles towards the two
  pore centres :math:`v`, as in :func:`flow.geometry.throat_hydraulic_radius`;
  :func:`facet_wetted_surfaces`). It acts along :math:`n_f`. Walls carry no
  shear (their surface is not wetted in :math:`\chi`, as in the conductance).

If overlaps make :math:`\sum_k A^s_{k,f} > A_f` (fluid area clipped at 0), the
sectors are scaled down to :math:`A_f`, so :math:`\sum_k A^s_{k,f} + A^{fl}_f
= A_f` always.

Momentum balance
----------------
Every cell is a closed polyhedron (facets and wall faces,
:func:`flow.geometry.wall_areas`), so :math:`\sum_{\partial i} A\,n = 0` and

.. math::
    \sum_k F_k = \sum_f \Delta p_f A_f n_f
              = -\sum_i p_i \sum_w A_{w,i}\, n_w = -\sum_w F_w ,

with :math:`F_w = \sum_i p_i A_{w,i} n_w` the pressure force of the fluid on
box face :math:`w` (:func:`wall_pressure_forces`, outward normals). For an
imposed drop :math:`\Delta p` between the two faces of one axis (other faces
no-flow) the spheres carry exactly :math:`\Delta p\,A` along it: the no-flow
walls have no component along the axis; transversally the spheres and the
side walls balance. This holds to round-off for any packing.

References
----------
.. [1] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
   Pore-scale modeling of viscous flow and induced forces in dense sphere
   packings. Transp. Porous Media 94, 595-615.
.. [2] Catalano, E., Chareyre, B. & Barthélémy, E. (2014). Pore-scale
   modeling of fluid-particles interaction and emerging poromechanical
   effects. Int. J. Numer. Anal. Meth. Geomech. 38, 51-71.
"""

from __future__ import annotations

import numpy as np

from ._checks import real_array
from .geometry import _cross, _dot, _norm, solid_angle
from .triangulation import FACE_NORMALS

__all__ = ["facet_normals", "facet_solid_areas", "facet_wetted_surfaces", "fluid_force_operator",
           "fluid_forces", "wall_pressure_forces"]


def _facet_edges(tri, vertices):
    """Positions, edge vectors and realness of facet vertices.

    Returns ``pos (m, 3, 3)``, ``real (m, 3)`` and ``edge(s, t)``: the vector from
    slot ``s`` to slot ``t`` (the wall normal if ``t`` is fictitious).
    """
    n = tri.n_spheres
    real = vertices < n
    pos = np.where(real[..., None], tri.centers[np.where(real, vertices, 0)], 0.0)
    wall = np.where(real, 0, vertices - n)

    def edge(s, t):
        out = pos[:, t] - pos[:, s]
        return np.where(real[:, t, None], out, FACE_NORMALS[wall[:, t]])
    return pos, real, edge


def facet_normals(tri):
    r"""Unit normal of every facet, from ``facet_cells[:, 0]`` to ``facet_cells[:, 1]``.

    Parameters
    ----------
    tri : Triangulation

    Returns
    -------
    ndarray, shape (n_facets, 3)
        Unit normals [-].

    Notes
    -----
    With :math:`a` the first real vertex and :math:`u, v` the edges to the two
    others (wall normals for fictitious vertices, the infinite-wall limit of
    :mod:`flow.triangulation`), :math:`n \propto u \times v`; the sign is chosen
    so that :math:`n` points away from the vertex of the first cell opposite the
    facet (its edge from :math:`a`, or its wall normal).
    """
    facets = tri.facets
    n = tri.n_spheres
    real = facets < n
    # rotate slots so that slot 0 is real (every facet between active cells has one)
    first = np.argmax(real, axis=1)
    roll = (first[:, None] + np.arange(3)[None, :]) % 3
    verts = np.take_along_axis(facets, roll, axis=1)
    pos, real, edge = _facet_edges(tri, verts)
    nrm = _cross(edge(0, 1), edge(0, 2))
    nrm /= np.maximum(_norm(nrm), 1e-300)[:, None]
    cell = tri.tetra[tri.facet_cells[:, 0]]
    missing = ~(cell[:, :, None] == facets[:, None, :]).any(axis=2)     # (m, 4)
    opposite = cell[np.arange(cell.shape[0]), np.argmax(missing, axis=1)]
    opp_real = opposite < n
    d = np.where(opp_real[:, None], tri.centers[np.where(opp_real, opposite, 0)] - pos[:, 0],
                 FACE_NORMALS[np.where(opp_real, 0, opposite - n)])
    sign = np.where(_dot(nrm, d) > 0.0, -1.0, 1.0)
    return nrm * sign[:, None]


def facet_solid_areas(tri, facet_area=None):
    r"""Solid cross-section :math:`A^s_{k,f}` of each facet vertex [m²], shape (n_facets, 3).

    Parameters
    ----------
    tri : Triangulation
    facet_area : ndarray, shape (n_facets,), optional
        Facet areas :math:`A_f` [m²]; if given, sectors of a facet whose sum
        exceeds :math:`A_f` are scaled down to :math:`A_f` (module Notes).

    Notes
    -----
    :math:`A^s_{k,f} = \theta_k r_k^2 / 2`, :math:`\theta_k` the angle at
    :math:`k` between the edges to the two other facet vertices (wall normals
    for fictitious ones); 0 for a fictitious vertex. Columns follow
    ``tri.facets``.
    """
    pos, real, edge = _facet_edges(tri, tri.facets)
    radius = np.where(real, tri.radii[np.where(real, tri.facets, 0)], 0.0)
    out = np.zeros(tri.facets.shape, dtype=np.float64)
    for s in range(3):
        u, v = edge(s, (s + 1) % 3), edge(s, (s + 2) % 3)
        theta = np.arctan2(_norm(_cross(u, v)), _dot(u, v))
        out[:, s] = 0.5 * theta * radius[:, s] ** 2
    out[~real] = 0.0
    if facet_area is not None:
        total = out.sum(axis=1)
        scale = np.where(total > facet_area, facet_area / np.where(total > 0, total, 1.0), 1.0)
        out *= scale[:, None]
    return out


def facet_wetted_surfaces(tri, centre):
    r"""Wetted sphere surface :math:`S_{k,f}` of each facet vertex in its throat [m²].

    Parameters
    ----------
    tri : Triangulation
    centre : ndarray, shape (n_cells, 3)
        Power centres of the cells [m] (``pore_geometry(tri)["centre"]``).

    Returns
    -------
    ndarray, shape (n_facets, 3)
        :math:`S_{k,f} = \sum_{v \in \{c_i, c_j\}} \Omega_{k,v} r_k^2`, with
        :math:`\Omega_{k,v}` the solid angle at :math:`k` spanned by the two
        facet edges at :math:`k` and :math:`v - x_k` (0 for fictitious vertices).
    """
    pos, real, edge = _facet_edges(tri, tri.facets)
    radius = np.where(real, tri.radii[np.where(real, tri.facets, 0)], 0.0)
    out = np.zeros(tri.facets.shape, dtype=np.float64)
    for apex in (centre[tri.facet_cells[:, 0]], centre[tri.facet_cells[:, 1]]):
        for s in range(3):
            omega = solid_angle(edge(s, (s + 1) % 3), edge(s, (s + 2) % 3), apex - pos[:, s])
            out[:, s] += omega * radius[:, s] ** 2
    out[~real] = 0.0
    return out


def wall_pressure_forces(network, pressure):
    r"""Pressure force of the fluid on each box face [N], shape (6, 3).

    :math:`F_w = \sum_i p_i A_{w,i}\, n_w` (outward normals :math:`n_w`, order
    :data:`flow.triangulation.FACES`). On a face with imposed pressure this is
    the force on the reservoir boundary. Depends on the pressure datum.
    """
    p = _check_pressure(network, pressure)
    return (network.wall_area * p[:, None]).sum(axis=0)[:, None] * FACE_NORMALS


def _check_pressure(network, pressure):
    p = real_array(pressure, "pressure")
    if p.shape != (network.n_pores,):
        raise ValueError(f"pressure must have shape ({network.n_pores},), got {p.shape}")
    return p


def fluid_forces(network, pressure, *, viscous=True, full_output=False):
    r"""Fluid force on every sphere [N] (pressure + viscous shear; module Notes).

    Parameters
    ----------
    network : PoreNetwork
        The (frozen) network the pressure was solved on.
    pressure : ndarray, shape (n_pores,)
        Pore pressures [Pa].
    viscous : bool
        Include the viscous shear term.
    full_output : bool
        Also return a dict with ``pressure`` and ``viscous`` parts (n_spheres, 3)
        and ``wall`` (:func:`wall_pressure_forces`, (6, 3)) [N].

    Returns
    -------
    ndarray, shape (n_spheres, 3)
        Zero for hidden spheres (vertices of no cell).
    """
    p = _check_pressure(network, pressure)
    tri = network.triangulation
    normal, solid, shear_area = _force_areas(network)
    dp = p[network.throats[:, 0]] - p[network.throats[:, 1]]
    n = tri.n_spheres
    idx = tri.facets.reshape(-1)
    keep = idx < n

    def gather(area):
        vec = (dp[:, None, None] * area[:, :, None] * normal[:, None, :]).reshape(-1, 3)
        out = np.zeros((n, 3))
        for c in range(3):
            out[:, c] = np.bincount(idx[keep], vec[keep, c], minlength=n)
        return out
    f_pressure = gather(solid)
    f_viscous = gather(shear_area) if viscous else np.zeros((n, 3))
    force = f_pressure + f_viscous
    if full_output:
        return force, dict(pressure=f_pressure, viscous=f_viscous,
                           wall=wall_pressure_forces(network, p))
    return force


def _force_areas(network):
    """Facet normals, solid sectors and viscous shear areas of ``network`` (cached on it)."""
    cache = getattr(network, "_force_cache", None)
    if cache is None:
        tri = network.triangulation
        g = network.geometry
        solid = facet_solid_areas(tri, g["facet_area"])
        wetted = facet_wetted_surfaces(tri, g["centre"])
        total = wetted.sum(axis=1)
        share = np.where(total[:, None] > 0, wetted / np.where(total > 0, total, 1.0)[:, None],
                         np.where(tri.facets < tri.n_spheres, 1.0, 0.0)
                         / np.maximum((tri.facets < tri.n_spheres).sum(axis=1), 1)[:, None])
        cache = (facet_normals(tri), solid, g["fluid_area"][:, None] * share)
        network._force_cache = cache
    return cache


def fluid_force_operator(network, *, viscous=True):
    r"""Sparse matrix :math:`\mathsf F` with ``(F @ p).reshape(n_spheres, 3)`` = :func:`fluid_forces`.

    For a frozen network the force is linear in the pore pressures (module
    Notes): row :math:`3k + c` holds :math:`\pm (A^s_{k,f} + A^{fl}_f S_{k,f}/S_f)
    n_{f,c}` in the columns of the two pores of every facet :math:`f` through
    sphere :math:`k`. A coupled step then costs one sparse product [N/Pa → N].
    Cached on ``network``.
    """
    key = "_force_operator_viscous" if viscous else "_force_operator_inviscid"
    cached = getattr(network, key, None)
    if cached is not None:
        return cached
    import scipy.sparse as sp

    tri = network.triangulation
    normal, solid, shear_area = _force_areas(network)
    area = solid + shear_area if viscous else solid
    n = tri.n_spheres
    sphere = tri.facets                                   # (n_facets, 3)
    keep = sphere < n
    coef = area[:, :, None] * normal[:, None, :]          # (n_facets, 3 slots, 3 comps)
    rows = 3 * np.where(keep, sphere, 0)[:, :, None] + np.arange(3)
    fi = np.broadcast_to(network.throats[:, 0][:, None, None], rows.shape)
    fj = np.broadcast_to(network.throats[:, 1][:, None, None], rows.shape)
    mask = np.broadcast_to(keep[:, :, None], rows.shape)
    r = np.concatenate([rows[mask], rows[mask]])
    c = np.concatenate([fi[mask], fj[mask]])
    v = np.concatenate([coef[mask], -coef[mask]])
    op = sp.csr_matrix((v, (r, c)), shape=(3 * n, network.n_pores))
    op.sum_duplicates()
    setattr(network, key, op)
    return op
