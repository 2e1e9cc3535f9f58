r"""Where a point lies in the pore network, and pressures sampled at points and in slabs.

Contract
--------
Pure functions of a :class:`~flow.network.PoreNetwork` (and, for pressures, a pore
pressure array [Pa] of its pores, e.g. ``FlowParticipant.pressure``); nothing is
stored. Pores are numbered as the network's ``cells``.

Cell regions. A pore is a cell of the regular triangulation; a wall vertex stands
for a direction, the outward normal :math:`n_f` of its wall (:mod:`flow.geometry`),
so the region of a cell in the box is

.. math:: \Big\{\sum_{j\ \mathrm{real}} \lambda_j v_j + \sum_{f\ \mathrm{walls}} \mu_f n_f :
          \ \sum_j \lambda_j = 1,\ \lambda_j \ge 0,\ \mu_f \ge 0\Big\} \cap \mathrm{box},

the tetrahedron of four sphere centres, the prism from a triangle of centres to
its wall, the wedge along a box edge or the cuboid at a corner; these regions tile
the box. The generalised barycentric coordinates :math:`(\lambda, \mu)` of a point
solve one 4x4 system per cell (columns :math:`(v_j, 1)` and :math:`(n_f, 0)`), so
locating a point is YADE's ``locate`` of the tetrahedron that contains it.

Barycentre. YADE's cell barycentre is the mean of the four vertex positions; here a
wall vertex stands for the projection onto its wall of the mean of the cell's sphere
centres, so interior cells get exactly YADE's value and every barycentre lies in its
cell (a mean of points of the convex cell region).

References
----------
.. [1] YADE FlowEngine: ``getPorePressure`` (pressure of the cell containing a point),
   ``getCellBarycenter`` (mean of the cell's vertices), ``averageSlicePressure``
   (mean over a 31 x 31 grid of points in a plane); idea only.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from coupling.box import axis_index

from ._checks import real_array, real_number
from .geometry import vertex_arrays
from .triangulation import FACE_NORMALS, face_plane_offsets

__all__ = ["cell_barycentres", "plane_mean_pressure", "pore_at", "pore_values", "pressure_at",
           "pores_in_box", "slab_pores", "slice_mean_pressure"]

#: generalised barycentric coordinates down to -INSIDE_TOL (of the box size) count as inside
INSIDE_TOL = 1e-9
#: nearest barycentres tried first when locating a point (then every cell)
CANDIDATES = 16


def _cell_vertices(network):
    tri = network.triangulation
    return vertex_arrays(tri, tri.tetra[network.cells])


def cell_barycentres(network) -> np.ndarray:
    """Barycentre of every pore [m], shape (n_pores, 3) (module notes; YADE's
    ``getCellBarycenter`` for cells of four spheres)."""
    position, _, wall = _cell_vertices(network)
    tri = network.triangulation
    real = wall < 0
    n_real = real.sum(axis=1)
    mean = (np.where(real[..., None], position, 0.0).sum(axis=1)
            / np.maximum(n_real, 1)[:, None])
    offsets = face_plane_offsets(tri.lo, tri.hi)
    points = position.copy()
    rows, slots = np.nonzero(~real)
    f = wall[rows, slots]
    normal = FACE_NORMALS[f]
    m = mean[rows]
    # the projection of the centre mean onto the wall plane n_f . x = h_f
    points[rows, slots] = m + (offsets[f] - np.einsum("ij,ij->i", normal, m))[:, None] * normal
    return points.mean(axis=1)


def _inverse_matrices(network):
    """Inverses (n_pores, 4, 4) of the systems of the generalised barycentric
    coordinates, in coordinates scaled by the box size (cached on the network)."""
    cached = getattr(network, "_probe_inverse", None)
    if cached is not None:
        return cached
    tri = network.triangulation
    position, _, wall = _cell_vertices(network)
    scale = float(np.max(tri.hi - tri.lo))
    real = wall < 0
    cols = np.where(real[..., None], (position - tri.lo) / scale,
                    FACE_NORMALS[np.where(real, 0, wall)])
    matrix = np.empty((cols.shape[0], 4, 4))
    matrix[:, :3, :] = np.transpose(cols, (0, 2, 1))
    matrix[:, 3, :] = real
    inverse = np.linalg.pinv(matrix)        # a flat (zero-volume) cell contains no point
    network._probe_inverse = (inverse, matrix, scale)
    return network._probe_inverse


def _margin(inverse, matrix, rhs):
    """Smallest generalised barycentric coordinate of points in cells (any leading shape:
    ``inverse``, ``matrix`` (..., 4, 4), ``rhs`` (..., 4)); -inf where the least-squares
    coordinates do not reproduce the point (a flat cell)."""
    coef = np.einsum("...ij,...j->...i", inverse, rhs)
    residual = np.abs(np.einsum("...ij,...j->...i", matrix, coef) - rhs).max(axis=-1)
    return np.where(residual < 1e-9, coef.min(axis=-1), -np.inf)


def pore_at(network, points) -> np.ndarray:
    """The pore containing each point (YADE's ``locate``).

    Parameters
    ----------
    network : PoreNetwork
    points : array_like, shape (3,) or (m, 3)
        Positions [m] inside the box of the network (its walls included).

    Returns
    -------
    int or ndarray of int64, shape (m,)
        Pore index; a point on a facet shared by two pores goes to the one it lies
        deeper in (largest smallest coordinate), a point in no cell within
        :data:`INSIDE_TOL` (the sagitta of the finite wall spheres near the box
        edges) to the cell it is closest to lying in.

    Raises
    ------
    ValueError
        A point outside the box (names the point and the box), or not 3 finite numbers.
    """
    pts = real_array(points, "point")
    single = pts.ndim == 1
    pts = np.atleast_2d(pts)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"point must have 3 coordinates, got shape {np.shape(points)}")
    tri = network.triangulation
    inverse, matrix, scale = _inverse_matrices(network)
    tol = INSIDE_TOL * scale
    outside = np.any((pts < tri.lo - tol) | (pts > tri.hi + tol), axis=1)
    if outside.any():
        bad = pts[int(np.flatnonzero(outside)[0])]
        raise ValueError(f"point {tuple(float(v) for v in bad)} m lies outside the flow box "
                         f"lo={tuple(float(v) for v in tri.lo)}, "
                         f"hi={tuple(float(v) for v in tri.hi)}")
    k = min(CANDIDATES, network.n_pores)
    near = cKDTree(cell_barycentres(network)).query(pts, k=k)[1].reshape(pts.shape[0], k)
    rhs = np.column_stack([(pts - tri.lo) / scale, np.ones(pts.shape[0])])
    out = np.empty(pts.shape[0], dtype=np.int64)
    for start in range(0, pts.shape[0], 4096):           # bounded memory
        chunk = slice(start, start + 4096)
        cand = near[chunk]
        margin = _margin(inverse[cand], matrix[cand], rhs[chunk, None, :])
        best = np.argmax(margin, axis=1)
        out[chunk] = cand[np.arange(cand.shape[0]), best]
        missed = np.flatnonzero(margin.max(axis=1) < -INSIDE_TOL)
        for i in (missed + start).tolist():               # not among the nearest: every cell
            out[i] = int(np.argmax(_margin(inverse, matrix, rhs[i])))
    return int(out[0]) if single else out


def pore_values(value, network, name="pressure"):
    """One value per pore of ``network`` from ``value``: None (None), a number or an array
    of ``n_pores`` (copied), or a callable of positions (m, 3) [m] evaluated at the pore
    barycentres (:func:`cell_barycentres`; returning m values or one).

    Raises
    ------
    ValueError
        Not finite, or not one value per pore (names ``name`` and the shape).
    """
    if value is None:
        return None
    label = name
    if callable(value):
        value = value(cell_barycentres(network))
        label = f"{name}(positions)"
    values = real_array(value, label)
    n = network.n_pores
    try:
        return np.array(np.broadcast_to(values, (n,)), dtype=np.float64)
    except ValueError:
        raise ValueError(f"{label} must have shape ({n},) (one value per pore) or give one "
                         f"value for all, got shape {values.shape}") from None


def _pressure_of(network, pressure):
    if pressure is None:
        raise ValueError("no pore pressure yet (None): solve or step first")
    p = real_array(pressure, "pressure")
    if p.shape != (network.n_pores,):
        raise ValueError(f"pressure must have shape ({network.n_pores},), got {p.shape}")
    return p


def pressure_at(network, pressure, points):
    """Pressure [Pa] of the pore containing each point (YADE's ``getPorePressure``).

    ``points``: (3,) or (m, 3) [m], see :func:`pore_at` (which raises for a point
    outside the box); returns a float or an array (m,).
    """
    p = _pressure_of(network, pressure)
    pore = pore_at(network, points)
    return float(p[pore]) if np.ndim(pore) == 0 else p[pore]


def pores_in_box(network, lo=None, hi=None) -> np.ndarray:
    """Pores whose barycentre lies in ``[lo, hi]`` [m] (bool, shape (n_pores,)).

    ``lo``, ``hi``: 3 numbers each, ``-inf``/``inf`` allowed (a half-space:
    ``hi=(inf, inf, z0)``); None: unbounded."""
    lo = np.full(3, -np.inf) if lo is None else real_array(lo, "lo", finite=False)
    hi = np.full(3, np.inf) if hi is None else real_array(hi, "hi", finite=False)
    if lo.shape != (3,) or hi.shape != (3,) or np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError(f"lo and hi must be 3 numbers each (inf allowed), got lo={lo!r}, "
                         f"hi={hi!r}")
    if not np.all(lo <= hi):
        raise ValueError(f"box needs lo <= hi on every axis, got lo={lo}, hi={hi}")
    c = cell_barycentres(network)
    return np.all((c >= lo) & (c <= hi), axis=1)


def slab_pores(network, axis, lo, hi) -> np.ndarray:
    """Pores whose barycentre lies in the slab ``lo <= x[axis] < hi`` [m] (bool mask).

    ``axis``: ``"x"``, ``"y"``, ``"z"`` or 0..2 (:func:`coupling.box.axis_index`)."""
    a = axis_index(axis)
    lo = real_number(lo, "slab lo", "m")
    hi = real_number(hi, "slab hi", "m")
    if not lo < hi:
        raise ValueError(f"slab needs lo < hi, got lo={lo!r}, hi={hi!r}")
    c = cell_barycentres(network)[:, a]
    return (c >= lo) & (c < hi)


def slice_mean_pressure(network, pressure, axis, lo, hi) -> float:
    r"""Void-volume-weighted mean pressure [Pa] of the pores in a slab.

    .. math:: \bar p = \sum_{i \in S} V_i p_i \Big/ \sum_{i \in S} V_i,
        \qquad S = \{i : lo \le b_i[\mathrm{axis}] < hi\}

    (:math:`b_i` the barycentre, :func:`slab_pores`; :math:`V_i` the void volume).
    YADE's ``averageSlicePressure(y)`` instead averages the pressures at a 31 x 31
    grid of points of the plane (:func:`plane_mean_pressure`).

    Raises
    ------
    ValueError
        No pore in the slab (names the axis and the slab), a bad axis, ``lo >= hi``.
    """
    p = _pressure_of(network, pressure)
    inside = slab_pores(network, axis, lo, hi)
    if not inside.any():
        raise ValueError(f"no pore barycentre in the slab {lo!r} <= {axis!r} < {hi!r} m")
    v = network.void_volume[inside]
    return float(v @ p[inside] / v.sum())


def plane_mean_pressure(network, pressure, axis, position, n_points=31) -> float:
    """Mean pressure [Pa] at an ``n_points`` x ``n_points`` grid of points of the plane
    ``x[axis] = position`` [m] across the box, corners and edges included (YADE's
    ``averageSlicePressure``: 31 x 31 points, an area-weighted mean over the plane).

    Raises
    ------
    ValueError
        A bad axis, a plane outside the box (names the position), ``n_points`` < 2.
    """
    p = _pressure_of(network, pressure)
    a = axis_index(axis)
    position = real_number(position, "plane position", "m")
    if isinstance(n_points, (bool, np.bool_)) or not isinstance(n_points, (int, np.integer)) \
            or n_points < 2:
        raise ValueError(f"n_points must be an int >= 2, got {n_points!r}")
    tri = network.triangulation
    other = [d for d in range(3) if d != a]
    u = np.linspace(tri.lo[other[0]], tri.hi[other[0]], int(n_points))
    v = np.linspace(tri.lo[other[1]], tri.hi[other[1]], int(n_points))
    points = np.empty((u.size * v.size, 3))
    points[:, a] = position
    points[:, other[0]] = np.repeat(u, v.size)
    points[:, other[1]] = np.tile(v, u.size)
    return float(p[pore_at(network, points)].mean())
