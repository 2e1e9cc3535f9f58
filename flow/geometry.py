r"""Pore and throat geometry of a regular triangulation (pure, vectorized numpy).

Contract
--------
Pores are the cells (tetrahedra) of :mod:`flow.triangulation`, throats the
facets between two cells. Every function takes arrays and returns arrays in SI
units; :func:`pore_geometry` evaluates all of them for a
:class:`~flow.triangulation.Triangulation`. The per-cell and per-facet formulas run
in two compiled kernels that read the vertices by index and are threaded over
chunks of cells or facets (each item on its own: the same bits on any number of
Numba threads).

A cell's vertices are given as ``position (..., 4, 3)`` [m], ``radius (..., 4)``
[m] and ``wall (..., 4)`` (int, -1 for a sphere, else the face index 0..5 of a
fictitious wall sphere). A fictitious vertex is evaluated in the limit of an
infinite wall sphere (see :mod:`flow.triangulation`): it is the outward unit
normal :math:`n_f` of its wall as a direction and the plane
:math:`n_f \cdot x = h_f` as a boundary, so that

* the region of a cell in the box is the convex hull of its real vertices swept
  along the normals of its walls and clipped by those walls (``k = 1``: a prism
  between triangle ``abc`` and its projection onto the wall; ``k = 2``: a wedge
  along a box edge; ``k = 3``: the cuboid between a sphere centre and a box
  corner); these regions tile the box;
* the solid angle at a real vertex is spanned by the edges to the other real
  vertices and the wall normals (Van Oosterom & Strackee [1]_);
* the power (orthogonal) centre satisfies one wall-plane equation per wall.

Sign conventions: :math:`\delta_i^f = h_f - n_f\cdot c_i` is the distance of
centre ``i`` from wall ``f``, positive inside the box.

Approximations (as in PFV [2]_): the solid in a pore is the sum of the sphere
sectors :math:`\Omega_i r_i^3 / 3`, so overlapping spheres (lenses) and parts
of spheres beyond a wall or beyond the cell's opposite facet are not corrected;
the fluid area of a throat subtracts circular sectors :math:`\theta_i r_i^2/2`
of the sphere cross-sections (the centres lie in the facet plane).

References
----------
.. [1] Van Oosterom, A. & Strackee, J. (1983). The solid angle of a plane
   triangle. IEEE Trans. Biomed. Eng. BME-30(2), 125-126.
.. [2] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
   Pore-scale modeling of viscous flow and induced forces in dense sphere
   packings. Transp. Porous Media 94, 595-615.
"""

from __future__ import annotations

import numpy as np

from coupling._jit import JIT_GIL, JIT_PARALLEL, njit, prange

from .triangulation import FACE_NORMALS, Triangulation, face_plane_offsets


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _norm(a):
    return np.sqrt(_dot(a, a))


def _cross(a, b):
    """Cross product of (..., 3) arrays (faster than ``numpy.cross`` for many rows)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = ay * bz - az * by
    out[..., 1] = az * bx - ax * bz
    out[..., 2] = ax * by - ay * bx
    return out


@njit(**JIT_GIL, fastmath=False)
def _solid_angle_rows(u, v, w, out):
    """Van Oosterom–Strackee formula row by row over contiguous (m, 3) arrays."""
    for k in range(u.shape[0]):
        ux, uy, uz = u[k, 0], u[k, 1], u[k, 2]
        vx, vy, vz = v[k, 0], v[k, 1], v[k, 2]
        wx, wy, wz = w[k, 0], w[k, 1], w[k, 2]
        lu = np.sqrt(ux * ux + uy * uy + uz * uz)
        lv = np.sqrt(vx * vx + vy * vy + vz * vz)
        lw = np.sqrt(wx * wx + wy * wy + wz * wz)
        num = abs(ux * (vy * wz - vz * wy) + uy * (vz * wx - vx * wz) + uz * (vx * wy - vy * wx))
        den = (lu * lv * lw + (ux * vx + uy * vy + uz * vz) * lw
               + (ux * wx + uy * wy + uz * wz) * lv + (vx * wx + vy * wy + vz * wz) * lu)
        out[k] = 2.0 * np.arctan2(num, den)


def solid_angle(u, v, w):
    r"""Solid angle of the trihedral cone spanned by three vectors [sr].

    Parameters
    ----------
    u, v, w : ndarray, shape (..., 3)
        Edge vectors from the apex, in any length unit [m] (not coplanar).

    Returns
    -------
    ndarray, shape (...)
        Solid angle :math:`\Omega \in [0, 2\pi)` [sr].

    Notes
    -----
    Van Oosterom & Strackee [1]_:

    .. math:: \tan\frac{\Omega}{2} = \frac{|u\cdot(v\times w)|}
       {|u||v||w| + (u\cdot v)|w| + (u\cdot w)|v| + (v\cdot w)|u|}

    evaluated with ``arctan2`` so that obtuse cones (negative denominator) are
    handled. A regular tetrahedron has :math:`\Omega = \arccos(23/27)` at each
    vertex.
    """
    u, v, w = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64),
                                  np.asarray(w, dtype=np.float64))
    shape = u.shape[:-1]
    out = np.empty(int(np.prod(shape)))
    _solid_angle_rows(*(np.ascontiguousarray(a).reshape(-1, 3) for a in (u, v, w)), out)
    return out.reshape(shape)


def tetrahedron_volume(a, b, c, d):
    r"""Volume :math:`|(b-a)\cdot((c-a)\times(d-a))|/6` of tetrahedra [m³], shape (...)."""
    return np.abs(_dot(b - a, _cross(c - a, d - a))) / 6.0


def triangle_angles(a, b, c):
    r"""Interior angles [rad] at ``a, b, c`` of triangles, shape (..., 3)."""
    def angle(p, q, r):
        u, v = q - p, r - p
        return np.arctan2(_norm(_cross(u, v)), _dot(u, v))
    return np.stack([angle(a, b, c), angle(b, c, a), angle(c, a, b)], axis=-1)


# -- compiled kernels (one cell or facet per iteration; vertices sorted real-first) --------

@njit(**JIT_GIL)
def _edge_to(p, w, normals, i, j, e):
    """Edge vector from real vertex i to vertex j (the wall normal for a fictitious j)."""
    for d in range(3):
        e[d] = normals[w[j], d] if w[j] >= 0 else p[j, d] - p[i, d]


@njit(**JIT_GIL)
def _delta(p, w, offsets, normals, i, j):
    """Distance of real vertex i from the wall of fictitious vertex j (> 0 inside)."""
    f = w[j]
    return offsets[f] - (normals[f, 0] * p[i, 0] + normals[f, 1] * p[i, 1]
                         + normals[f, 2] * p[i, 2])


@njit(**JIT_GIL)
def _cross3(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(**JIT_GIL)
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**JIT_GIL)
def _omega(u, v, w):
    """Van Oosterom–Strackee solid angle of the cone spanned by u, v, w [sr]."""
    lu = np.sqrt(_dot3(u, u))
    lv = np.sqrt(_dot3(v, v))
    lw = np.sqrt(_dot3(w, w))
    num = abs(u[0] * (v[1] * w[2] - v[2] * w[1]) + u[1] * (v[2] * w[0] - v[0] * w[2])
              + u[2] * (v[0] * w[1] - v[1] * w[0]))
    den = lu * lv * lw + _dot3(u, v) * lw + _dot3(u, w) * lv + _dot3(v, w) * lu
    return 2.0 * np.arctan2(num, den)


#: items per task of the threaded geometry kernels
CHUNK = 4096


@njit(**JIT_GIL, inline="always")
def _gather_real_first(vertices, centers, radii, n_spheres, p, r, w):
    """Vertices ``vertices`` (indices: spheres below ``n_spheres``, then walls) into
    ``p, r, w`` with the real ones first (stable); returns the number of walls."""
    m = vertices.shape[0]
    k = 0
    for j in range(m):
        q = vertices[j]
        if q < n_spheres:
            for d in range(3):
                p[k, d] = centers[q, d]
            r[k] = radii[q]
            w[k] = -1
            k += 1
    n_real = k
    for j in range(m):
        q = vertices[j]
        if q >= n_spheres:
            for d in range(3):
                p[k, d] = 0.0
            r[k] = 0.0
            w[k] = q - n_spheres
            k += 1
    return m - n_real



@njit(**JIT_PARALLEL)
def _cell_kernel(tetra, centers, radii, n_spheres, offsets, normals, volume, solid, centre,
                 wall_area):
    """Volume, sphere-sector volume, power centre and wall areas of each cell
    (formulas of :func:`cell_volumes`, :func:`power_centres`, :func:`wall_areas`).

    ``tetra`` (m, 4) holds vertex indices: spheres ``centers, radii`` below
    ``n_spheres``, the wall of face ``f`` as ``n_spheres + f``. Threaded over chunks
    of :data:`CHUNK` cells (each cell on its own: bit for bit on any thread count)."""
    n_items = tetra.shape[0]
    for chunk in prange((n_items + CHUNK - 1) // CHUNK):
        p = np.empty((4, 3))
        r = np.empty(4)
        w = np.empty(4, dtype=np.int64)
        e = np.empty((3, 3))
        t = np.empty(3)
        u = np.empty(3)
        mat = np.empty((3, 3))
        rhs = np.empty(3)
        for c in range(chunk * CHUNK, min(n_items, (chunk + 1) * CHUNK)):
            k = _gather_real_first(tetra[c], centers, radii, n_spheres, p, r, w)
            for f in range(6):
                wall_area[c, f] = 0.0
            if k == 4:                  # all-fictitious (inactive) cell: no geometry
                volume[c] = 0.0
                solid[c] = 0.0
                for d in range(3):
                    centre[c, d] = 0.0
                continue
            for d in range(3):
                e[0, d] = p[1, d] - p[0, d]
                e[1, d] = p[2, d] - p[0, d]
                e[2, d] = p[3, d] - p[0, d]
            vol = 0.0
            if k == 0:
                _cross3(e[1], e[2], t)
                vol = abs(_dot3(e[0], t)) / 6.0
            elif k == 1:
                _cross3(e[0], e[1], t)
                area = 0.5 * abs(_dot3(t, normals[w[3]]))
                vol = area * (_delta(p, w, offsets, normals, 0, 3)
                              + _delta(p, w, offsets, normals, 1, 3)
                              + _delta(p, w, offsets, normals, 2, 3)) / 3.0
                wall_area[c, w[3]] = area
            elif k == 2:
                _cross3(normals[w[2]], normals[w[3]], t)
                length = abs(_dot3(e[0], t))
                a1 = _delta(p, w, offsets, normals, 0, 2)
                a2 = _delta(p, w, offsets, normals, 0, 3)
                b1 = _delta(p, w, offsets, normals, 1, 2)
                b2 = _delta(p, w, offsets, normals, 1, 3)
                vol = length * ((a1 * a2 + b1 * b2) / 3.0 + (a1 * b2 + b1 * a2) / 6.0)
                wall_area[c, w[2]] = length * (a2 + b2) / 2.0
                wall_area[c, w[3]] = length * (a1 + b1) / 2.0
            elif k == 3:
                d1 = _delta(p, w, offsets, normals, 0, 1)
                d2 = _delta(p, w, offsets, normals, 0, 2)
                d3 = _delta(p, w, offsets, normals, 0, 3)
                vol = d1 * d2 * d3
                wall_area[c, w[1]] = d2 * d3
                wall_area[c, w[2]] = d1 * d3
                wall_area[c, w[3]] = d1 * d2
            volume[c] = vol
            # sphere sectors at the real vertices
            s = 0.0
            for i in range(4 - k):
                m = 0
                for j in range(4):
                    if j != i:
                        _edge_to(p, w, normals, i, j, e[m])
                        m += 1
                s += _omega(e[0], e[1], e[2]) * r[i] ** 3 / 3.0
            solid[c] = s
            # power centre: 3x3 system in y = x - a0, Gaussian elimination with partial pivoting
            scale = 0.0
            for row in range(3):
                j = row + 1
                if w[j] < 0:
                    ee = 0.0
                    for d in range(3):
                        u[d] = p[j, d] - p[0, d]
                        mat[row, d] = 2.0 * u[d]
                        ee += u[d] * u[d]
                    rhs[row] = ee - r[j] ** 2 + r[0] ** 2
                else:
                    for d in range(3):
                        mat[row, d] = normals[w[j], d]
                    rhs[row] = _delta(p, w, offsets, normals, 0, j)
                for d in range(3):
                    scale = max(scale, abs(mat[row, d]))
            scale = max(scale, 1e-300)
            det = (mat[0, 0] * (mat[1, 1] * mat[2, 2] - mat[1, 2] * mat[2, 1])
                   - mat[0, 1] * (mat[1, 0] * mat[2, 2] - mat[1, 2] * mat[2, 0])
                   + mat[0, 2] * (mat[1, 0] * mat[2, 1] - mat[1, 1] * mat[2, 0])) / scale ** 3
            if abs(det) < 1e-12:        # flat cell: centroid of the real vertices
                for d in range(3):
                    acc = 0.0
                    for i in range(4 - k):
                        acc += p[i, d]
                    centre[c, d] = acc / max(4 - k, 1)
                continue
            for col in range(3):
                piv = col
                for row in range(col + 1, 3):
                    if abs(mat[row, col]) > abs(mat[piv, col]):
                        piv = row
                if piv != col:
                    for d in range(3):
                        mat[col, d], mat[piv, d] = mat[piv, d], mat[col, d]
                    rhs[col], rhs[piv] = rhs[piv], rhs[col]
                for row in range(col + 1, 3):
                    f = mat[row, col] / mat[col, col]
                    for d in range(col, 3):
                        mat[row, d] -= f * mat[col, d]
                    rhs[row] -= f * rhs[col]
            for row in range(2, -1, -1):
                acc = rhs[row]
                for d in range(row + 1, 3):
                    acc -= mat[row, d] * u[d]
                u[row] = acc / mat[row, row]
            for d in range(3):
                centre[c, d] = p[0, d] + u[d]


@njit(**JIT_PARALLEL)
def _facet_kernel(facets, centers, radii, n_spheres, offsets, normals, apex, facet_cells,
                  with_apex, area_in, use_area_in, with_edge, area, fluid, perimeter, hydraulic,
                  volumetric, length, fluid_volume, solid_surface, wall_surface, edge_volume,
                  edge_surface):
    """Throat cross-section, wetted perimeter and hydraulic radii of each facet
    (formulas of :func:`facet_geometry` and, if ``with_apex``, of
    :func:`throat_hydraulic_radius` and :func:`throat_wall_surface`, with the
    facet area ``area_in`` if ``use_area_in`` else the one computed here).

    ``facets`` (m, 3) holds vertex indices as in :func:`_cell_kernel`; the power centres
    of the two cells of facet ``c`` are ``apex[facet_cells[c, 0]]`` and
    ``apex[facet_cells[c, 1]]``. Threaded over chunks of :data:`CHUNK` facets."""
    n_items = facets.shape[0]
    for chunk in prange((n_items + CHUNK - 1) // CHUNK):
        p = np.empty((3, 3))
        r = np.empty(3)
        w = np.empty(3, dtype=np.int64)
        e = np.empty(3)
        g = np.empty(3)
        t = np.empty(3)
        nu = np.empty(3)
        v = np.empty(3)
        for c in range(chunk * CHUNK, min(n_items, (chunk + 1) * CHUNK)):
            k = _gather_real_first(facets[c], centers, radii, n_spheres, p, r, w)
            ia = facet_cells[c, 0] if with_apex else 0
            ib = facet_cells[c, 1] if with_apex else 0
            a = 0.0
            sector = 0.0
            arcs = 0.0
            walls = 0.0
            if k == 0:
                for d in range(3):
                    e[d] = p[1, d] - p[0, d]
                    g[d] = p[2, d] - p[0, d]
                _cross3(e, g, t)
                a = 0.5 * np.sqrt(_dot3(t, t))
                for i in range(3):
                    for d in range(3):
                        e[d] = p[(i + 1) % 3, d] - p[i, d]
                        g[d] = p[(i + 2) % 3, d] - p[i, d]
                    _cross3(e, g, t)
                    theta = np.arctan2(np.sqrt(_dot3(t, t)), _dot3(e, g))
                    sector += 0.5 * theta * r[i] * r[i]
                    arcs += theta * r[i]
            elif k == 1:
                nrm = normals[w[2]]
                for d in range(3):
                    e[d] = p[1, d] - p[0, d]
                en = _dot3(e, nrm)
                for d in range(3):
                    g[d] = e[d] - en * nrm[d]
                width = np.sqrt(_dot3(g, g))
                a = width * (_delta(p, w, offsets, normals, 0, 2)
                             + _delta(p, w, offsets, normals, 1, 2)) / 2.0
                _cross3(e, nrm, t)
                en_norm = np.sqrt(_dot3(t, t))
                ta = np.arctan2(en_norm, en)
                tb = np.arctan2(en_norm, -en)
                sector = 0.5 * (ta * r[0] ** 2 + tb * r[1] ** 2)
                arcs = ta * r[0] + tb * r[1]
                walls = width
            elif k == 2:
                d1 = _delta(p, w, offsets, normals, 0, 1)
                d2 = _delta(p, w, offsets, normals, 0, 2)
                _cross3(normals[w[1]], normals[w[2]], t)
                theta = np.arctan2(np.sqrt(_dot3(t, t)), _dot3(normals[w[1]], normals[w[2]]))
                a = d1 * d2
                sector = 0.5 * theta * r[0] * r[0]
                arcs = theta * r[0]
                walls = d1 + d2
            area[c] = a
            fl = max(a - sector, 0.0)
            per = arcs + walls
            fluid[c] = fl
            perimeter[c] = per
            hydraulic[c] = fl / per if per > 0.0 else 0.0
            if not with_apex:
                continue
            if use_area_in:
                a = area_in[c]
            ll = 0.0
            for d in range(3):
                ll += (apex[ia, d] - apex[ib, d]) ** 2
            length[c] = np.sqrt(ll)
            # volumetric hydraulic radius: the two pyramids facet -> power centres
            _edge_to(p, w, normals, 0, 1, e)
            _edge_to(p, w, normals, 0, 2, g)
            _cross3(e, g, nu)
            s = max(np.sqrt(_dot3(nu, nu)), 1e-300)
            for d in range(3):
                nu[d] /= s
            phi = 0.0
            chi = 0.0
            for side in range(2):
                apex_row = ia if side == 0 else ib
                for d in range(3):
                    v[d] = apex[apex_row, d] - p[0, d]
                phi += a * abs(_dot3(v, nu)) / 3.0
                for i in range(3 - k):
                    _edge_to(p, w, normals, i, (i + 1) % 3, e)
                    _edge_to(p, w, normals, i, (i + 2) % 3, g)
                    for d in range(3):
                        v[d] = apex[apex_row, d] - p[i, d]
                    om = _omega(e, g, v)
                    phi -= om * r[i] ** 3 / 3.0
                    chi += om * r[i] ** 2
            phi = max(phi, 0.0)
            volumetric[c] = phi / chi if chi > 0.0 else 0.0
            fluid_volume[c] = phi
            solid_surface[c] = chi
            # footprint of the throat region on its walls (the power centres lie on them)
            for f in range(6):
                wall_surface[c, f] = 0.0
            if k == 1:
                for d in range(3):
                    v[d] = apex[ia, d] - apex[ib, d]
                    e[d] = p[0, d] - p[1, d]
                _cross3(v, e, t)
                wall_surface[c, w[2]] = 0.5 * abs(_dot3(t, normals[w[2]]))
            elif k == 2:
                for d in range(3):
                    v[d] = apex[ia, d] - apex[ib, d]
                    e[d] = p[0, d] - apex[ib, d]
                _cross3(v, e, t)
                wall_surface[c, w[1]] = 0.5 * abs(_dot3(t, normals[w[1]]))
                wall_surface[c, w[2]] = 0.5 * abs(_dot3(t, normals[w[2]]))
            if with_edge:
                # the same over the tetrahedra (edge of the facet, power centre a, power centre b)
                for d in range(3):
                    v[d] = apex[ia, d] - apex[ib, d]
                phi = a * abs(_dot3(v, nu)) / 3.0
                chi = 0.0
                for i in range(3 - k):
                    for d in range(3):
                        v[d] = apex[ia, d] - p[i, d]
                        t[d] = apex[ib, d] - p[i, d]
                    for jj in range(1, 3):
                        _edge_to(p, w, normals, i, (i + jj) % 3, e)
                        om = _omega(e, v, t)
                        phi -= om * r[i] ** 3 / 3.0
                        chi += om * r[i] ** 2
                edge_volume[c] = max(phi, 0.0)
                edge_surface[c] = chi


@njit(**JIT_GIL)
def _gather_vertices(vertices, centers, radii, n_spheres, position, radius, wall):
    """Positions, radii and wall indices of vertex indices (rows of ``vertices``)."""
    for c in range(vertices.shape[0]):
        for j in range(vertices.shape[1]):
            v = vertices[c, j]
            if v < n_spheres:
                for d in range(3):
                    position[c, j, d] = centers[v, d]
                radius[c, j] = radii[v]
                wall[c, j] = -1
            else:
                for d in range(3):
                    position[c, j, d] = 0.0
                radius[c, j] = 0.0
                wall[c, j] = v - n_spheres


def _as_vertices(position, radius, wall, m):
    pos = np.ascontiguousarray(position, dtype=np.float64).reshape(-1, m, 3)
    rad = np.ascontiguousarray(np.broadcast_to(radius, np.shape(wall)),
                               dtype=np.float64).reshape(-1, m)
    wal = np.ascontiguousarray(wall, dtype=np.int64).reshape(-1, m)
    return pos, rad, wal


def _indexed(pos, rad, wal):
    """Vertex arrays ``(n, m, 3), (n, m), (n, m)`` as the kernels' indexed form:
    ``(indices (n, m), centres (n m, 3), radii (n m,), number of spheres n m)``."""
    n, m = wal.shape
    count = n * m
    index = np.where(wal >= 0, count + wal, np.arange(count, dtype=np.int64).reshape(n, m))
    return index, pos.reshape(count, 3), rad.reshape(count), count


def _cells(position, radius, wall, lo, hi):
    index, centers, radii, count = _indexed(*_as_vertices(position, radius, wall, 4))
    n = index.shape[0]
    volume, solid = np.empty(n), np.empty(n)
    centre, areas = np.empty((n, 3)), np.empty((n, 6))
    _cell_kernel(index, centers, radii, count, face_plane_offsets(lo, hi), FACE_NORMALS, volume,
                 solid, centre, areas)
    return volume, solid, centre, areas


def cell_volumes(position, radius, wall, lo, hi):
    r"""Total, solid and void volume of cells (pores) [m³].

    Parameters
    ----------
    position : ndarray, shape (n_cells, 4, 3)
        Vertex positions [m] (ignored for fictitious vertices).
    radius : ndarray, shape (n_cells, 4)
        Vertex radii [m] (ignored for fictitious vertices).
    wall : ndarray of int, shape (n_cells, 4)
        -1 for a sphere, else the face index of a fictitious vertex.
    lo, hi : array_like, shape (3,)
        Box corners [m].

    Returns
    -------
    volume, solid, void : ndarray, shape (n_cells,)
        Cell volume in the box, sphere sectors in it, and ``volume - solid``.

    Notes
    -----
    With ``k`` walls, real vertices :math:`a, b, c`, normals :math:`n_f` and
    distances :math:`\delta` to the walls:

    .. math::
        V_0 &= |(b-a)\cdot((c-a)\times(d-a))|/6, \\
        V_1 &= \tfrac12 |((b-a)\times(c-a))\cdot n|\;
               \tfrac13(\delta_a + \delta_b + \delta_c), \\
        V_2 &= |(b-a)\cdot(n_1\times n_2)|\,\left[\tfrac13(\delta^1_a\delta^2_a
               + \delta^1_b\delta^2_b) + \tfrac16(\delta^1_a\delta^2_b
               + \delta^1_b\delta^2_a)\right], \\
        V_3 &= \delta^1_a \delta^2_a \delta^3_a,

    (:math:`V_2` integrates the rectangle :math:`\delta^1\delta^2` along the
    edge). Solid: :math:`V_s = \sum_{i\ \mathrm{real}} \Omega_i r_i^3 / 3`
    with :math:`\Omega_i` from :func:`solid_angle`. Compiled (``_cell_kernel``).
    """
    volume, solid, _, _ = _cells(position, radius, wall, lo, hi)
    shape = np.shape(wall)[:-1]
    return volume.reshape(shape), solid.reshape(shape), (volume - solid).reshape(shape)


def power_centres(position, radius, wall, lo, hi):
    r"""Power (orthogonal, Voronoi-vertex) centres of cells [m], shape (n_cells, 3).

    Notes
    -----
    The centre :math:`x = a_0 + y` has equal power
    :math:`|x - a_i|^2 - r_i^2` with respect to all real vertices and lies on
    every wall plane of the cell:

    .. math::
        2 (a_i - a_0)\cdot y &= |a_i - a_0|^2 - r_i^2 + r_0^2, \\
        n_f \cdot y &= \delta^f_0,

    one 3x3 system per cell (Gaussian elimination with partial pivoting).
    Degenerate (flat) cells, whose scaled determinant is below 1e-12, get the
    centroid of their real vertices.
    """
    return _cells(position, radius, wall, lo, hi)[2].reshape(np.shape(wall)[:-1] + (3,))


def _facets(pos, rad, wal, offsets, apex_a=None, apex_b=None, facet_area=None, with_edge=False):
    """area, fluid area, perimeter, hydraulic radius, volumetric hydraulic radius,
    length, fluid volume, solid surface (n,), wall surface (n, 6), and the fluid
    volume and solid surface of the edge region (n,) of facets."""
    n = pos.shape[0]
    out = [np.zeros(n) for _ in range(8)] + [np.zeros((n, 6)), np.zeros(n), np.zeros(n)]
    with_apex = apex_a is not None
    if with_apex:
        apex = np.concatenate([np.asarray(apex_a, dtype=np.float64).reshape(n, 3),
                               np.asarray(apex_b, dtype=np.float64).reshape(n, 3)])
        cells = np.stack([np.arange(n), n + np.arange(n)], axis=1)
    else:
        apex = np.zeros((0, 3))
        cells = np.zeros((0, 2), dtype=np.int64)
    use_area_in = facet_area is not None
    area_in = (np.ascontiguousarray(facet_area, dtype=np.float64).reshape(n) if use_area_in
               else np.zeros(0))
    index, centers, radii, count = _indexed(pos, rad, wal)
    _facet_kernel(index, centers, radii, count, offsets, FACE_NORMALS, apex, cells, with_apex,
                  area_in, use_area_in, with_edge, *out)
    return out


def facet_geometry(position, radius, wall, lo, hi):
    r"""Fluid cross-section, wetted perimeter and hydraulic radius of throats.

    Parameters
    ----------
    position : ndarray, shape (n_facets, 3, 3)
        Facet vertex positions [m] (ignored for fictitious vertices).
    radius : ndarray, shape (n_facets, 3)
        Facet vertex radii [m].
    wall : ndarray of int, shape (n_facets, 3)
        -1 for a sphere, else the face index of a fictitious vertex.
    lo, hi : array_like, shape (3,)
        Box corners [m].

    Returns
    -------
    area : ndarray, shape (n_facets,)
        Facet area in the box [m²] (the polygon, before subtracting solid).
    fluid_area : ndarray, shape (n_facets,)
        :math:`A_f` [m²], clipped at 0 (a throat closed by overlaps).
    perimeter : ndarray, shape (n_facets,)
        Wetted perimeter :math:`\chi` [m]: sphere arcs plus wall segments.
    hydraulic_radius : ndarray, shape (n_facets,)
        :math:`R_h = A_f / \chi` [m].

    Notes
    -----
    With ``m`` walls on the facet (real vertices :math:`a, b, c`, angles
    :math:`\theta_i` between the facet edges at vertex ``i``):

    .. math::
        m=0:&\quad A = \tfrac12|(b-a)\times(c-a)|, \\
        m=1:&\quad A = w\,(\delta_a + \delta_b)/2,\quad
             w = |(b-a) - ((b-a)\cdot n)\,n|, \\
        m=2:&\quad A = \delta^1_a \delta^2_a,

    .. math:: A_f = A - \sum_i \theta_i r_i^2/2, \qquad
       \chi = \sum_i \theta_i r_i + \text{wall segments}\ (w;\ \delta^1_a + \delta^2_a).

    Facets with three fictitious vertices have zero area. Compiled
    (``_facet_kernel``).
    """
    pos, rad, wal = _as_vertices(position, radius, wall, 3)
    area, fluid, perimeter, hydraulic = _facets(pos, rad, wal, face_plane_offsets(lo, hi))[:4]
    return area, fluid, perimeter, hydraulic


def throat_hydraulic_radius(position, radius, wall, apex_a, apex_b, facet_area):
    r"""Volumetric hydraulic radius of throats (Chareyre et al. 2012) [m].

    Parameters
    ----------
    position, radius, wall : ndarray, shapes (n, 3, 3), (n, 3), (n, 3)
        Facet vertices as in :func:`facet_geometry`: positions [m], radii [m], wall face
        index (-1: a sphere).
    apex_a, apex_b : ndarray, shape (n, 3)
        Power centres of the two pores sharing the facet [m].
    facet_area : ndarray, shape (n,)
        Facet area :math:`A` (:func:`facet_geometry`) [m²].

    Returns
    -------
    ndarray, shape (n,)
        :math:`R_h = \phi / \chi`: fluid volume over solid (sphere) surface in
        the throat region :math:`\Omega`, the two pyramids with the facet as
        base and the pores' power centres as apexes [2]_.

    Notes
    -----
    .. math::
        \phi = \sum_{v\in\{a,b\}} \Big(\tfrac13 A\, h_v
              - \sum_i \Omega_{i,v}\, r_i^3/3\Big), \qquad
        \chi = \sum_{v} \sum_i \Omega_{i,v}\, r_i^2,

    with :math:`h_v` the distance of apex ``v`` from the facet plane and
    :math:`\Omega_{i,v}` the solid angle at sphere ``i`` spanned by the two
    facet edges at ``i`` (a wall normal for a fictitious vertex) and
    :math:`v - c_i`. Wall surfaces are not counted in :math:`\chi`, and the
    fluid volume is clipped at 0.
    """
    pos, rad, wal = _as_vertices(position, radius, wall, 3)
    # the box offsets only enter the facet area, replaced here by ``facet_area``
    return _facets(pos, rad, wal, np.zeros(6), apex_a, apex_b, facet_area)[4]


def wall_areas(position, wall, lo, hi):
    r"""Area [m²] of each cell on each wall, shape (n_cells, 6).

    Used to distribute an imposed flux over the boundary cells of a face. In the
    limit of infinite wall spheres these areas tile every face:

    .. math::
        k=1:\ \tfrac12|((b-a)\times(c-a))\cdot n|, \quad
        k=2:\ |(b-a)\cdot t|\,(\delta^{g}_a + \delta^{g}_b)/2 \text{ on wall } f, \quad
        k=3:\ \delta^{g}_a \delta^{h}_a \text{ on wall } f,

    with :math:`t = n_1 \times n_2` and :math:`g, h` the cell's other walls.
    """
    return _cells(position, np.zeros(np.shape(wall)), wall, lo, hi)[3]


def vertex_arrays(tri: Triangulation, vertices):
    """Positions, radii and wall indices of triangulation vertices (any shape)."""
    vertices = np.asarray(vertices, dtype=np.int64)
    flat = np.ascontiguousarray(vertices.reshape(-1, vertices.shape[-1] if vertices.ndim else 1))
    position = np.empty(flat.shape + (3,))
    radius = np.empty(flat.shape)
    wall = np.empty(flat.shape, dtype=np.int64)
    _gather_vertices(flat, tri.centers, tri.radii, tri.n_spheres, position, radius, wall)
    return (position.reshape(vertices.shape + (3,)), radius.reshape(vertices.shape),
            wall.reshape(vertices.shape))


def pore_geometry(tri: Triangulation, *, edge_region=False) -> dict:
    r"""All pore and throat geometry of a triangulation, as a dict of arrays.

    Returns
    -------
    dict
        Per cell (shape (n_cells,), zero for inactive cells): ``volume``,
        ``solid_volume``, ``void_volume`` [m³], ``centre`` (n_cells, 3) power
        centres [m], ``wall_area`` (n_cells, 6) [m²]. Per facet (order of
        ``tri.facets``): ``facet_area``, ``fluid_area`` [m²], ``perimeter``,
        ``hydraulic_radius`` (:math:`A_f/\chi`), ``hydraulic_radius_volume``
        (:func:`throat_hydraulic_radius`), ``length`` [m] (distance between the power
        centres of the two cells), ``throat_fluid_volume`` :math:`\phi` [m³] and
        ``throat_solid_surface`` :math:`\chi` [m²] of that hydraulic radius,
        ``throat_wall_surface`` (n_facets, 6) [m²], the footprint of the throat
        region on each wall (Notes), and ``n_wall_vertices`` (int, 0..2), the
        number of fictitious vertices of each facet. With `edge_region` also
        ``throat_fluid_volume_edge`` and ``throat_solid_surface_edge``:
        :math:`\phi` and :math:`\chi` over the three tetrahedra spanned by each
        facet edge (a wall normal for a wall vertex) and the two power centres,
        YADE's throat region (``hydraulic_radius="voronoi_edge"`` of
        :class:`~flow.network.PoreNetwork`); their solid angles are those of the
        cones from each sphere centre through the edge and the two power
        centres.

    Notes
    -----
    The throat region of a facet with wall vertices touches its walls (the power
    centres :math:`p_a, p_b` of the two cells lie on them). With one wall
    :math:`f` and real vertices :math:`a, b` its footprint is the quadrilateral
    :math:`(p_a, a', p_b, b')` in the wall plane (primes: projections onto it),
    with two walls the triangle :math:`(p_a, p_b, a)` projected onto each:

    .. math::
        S_f = \tfrac12 |((p_a - p_b)\times(a - b))\cdot n_f|, \qquad
        S_f = \tfrac12 |((p_a - p_b)\times(a - p_b))\cdot n_f| .

    It is the wall surface a no-slip treatment adds to :math:`\chi`
    (:func:`flow.conductance.wall_hydraulic_radius`).
    """
    offsets = face_plane_offsets(tri.lo, tri.hi)
    centers = np.ascontiguousarray(tri.centers, dtype=np.float64)
    radii = np.ascontiguousarray(tri.radii, dtype=np.float64)
    tetra = np.ascontiguousarray(tri.tetra, dtype=np.int64)
    m = tetra.shape[0]
    # inactive cells (four wall vertices) come out as zeros from the kernel
    volume, solid, centre, areas = np.empty(m), np.empty(m), np.empty((m, 3)), np.empty((m, 6))
    _cell_kernel(tetra, centers, radii, tri.n_spheres, offsets, FACE_NORMALS, volume, solid,
                 centre, areas)
    nf = tri.facets.shape[0]
    (farea, fluid, perimeter, hydraulic, volumetric, length, fluid_volume,
     solid_surface) = (np.empty(nf) for _ in range(8))
    wall_surface = np.empty((nf, 6))
    edge_volume, edge_surface = (np.empty(nf if edge_region else 0) for _ in range(2))
    _facet_kernel(np.ascontiguousarray(tri.facets, dtype=np.int64), centers, radii,
                  tri.n_spheres, offsets, FACE_NORMALS, centre,
                  np.ascontiguousarray(tri.facet_cells, dtype=np.int64), True, np.zeros(0),
                  False, bool(edge_region), farea, fluid, perimeter, hydraulic, volumetric,
                  length, fluid_volume, solid_surface, wall_surface, edge_volume, edge_surface)
    return dict(volume=volume, solid_volume=solid, void_volume=volume - solid, centre=centre,
                wall_area=areas, facet_area=farea, fluid_area=fluid, perimeter=perimeter,
                hydraulic_radius=hydraulic, hydraulic_radius_volume=volumetric, length=length,
                throat_fluid_volume=fluid_volume, throat_solid_surface=solid_surface,
                throat_wall_surface=wall_surface,
                n_wall_vertices=(tri.facets >= tri.n_spheres).sum(axis=1).astype(np.int64),
                **(dict(throat_fluid_volume_edge=edge_volume, throat_solid_surface_edge=edge_surface)
                   if edge_region else {}))


def _edge_vectors(position, wall, i, j):
    """Edge from vertex slot ``i`` to slot ``j`` of each cell [m]; a wall vertex ``j``
    contributes its inward normal (the edge direction that spans the solid angle)."""
    out = position[:, j] - position[:, i]
    rows = np.flatnonzero(wall[:, j] >= 0)
    if rows.size:
        out[rows] = FACE_NORMALS[wall[rows, j]]
    return out


def pore_particle_links(network):
    r"""Sphere--pore links of a :class:`~flow.network.PoreNetwork` and their areas.

    Parameters
    ----------
    network : PoreNetwork

    Returns
    -------
    particle, pore : ndarray of int64, shape (n_links,)
        Each sphere vertex of each pore (pores numbered as in ``network``), grouped
        by vertex slot of the cell.
    area : ndarray, shape (n_links,)
        Sphere surface inside the pore, :math:`\Omega r^2` [m²], with :math:`\Omega`
        the solid angle [sr] of the cell at the sphere centre (:func:`solid_angle`;
        a wall vertex spans its normal).
    """
    tri = network.triangulation
    vert = tri.tetra[network.cells]
    pos, rad, wal = vertex_arrays(tri, vert)
    particle, pore, area = [], [], []
    index = np.arange(vert.shape[0])
    for k in range(4):
        real = wal[:, k] < 0
        if not real.any():
            continue
        p, w = pos[real], wal[real]
        omega = solid_angle(*[_edge_vectors(p, w, k, j) for j in range(4) if j != k])
        particle.append(vert[real, k])
        pore.append(index[real])
        area.append(omega * rad[real, k] ** 2)
    if not particle:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    return (np.concatenate(particle).astype(np.int64), np.concatenate(pore).astype(np.int64),
            np.concatenate(area))
