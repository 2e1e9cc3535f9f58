r"""Regular (weighted, power) Delaunay triangulation of spheres in a box.

Contract
--------
:func:`regular_triangulation` takes sphere centres ``(n, 3)`` [m], radii
``(n,)`` [m] and an axis-aligned box ``[lo, hi]`` [m] and returns a
:class:`Triangulation` of plain arrays. Vertices ``0 .. n-1`` are the spheres;
vertices ``n + f`` (``f = 0..5``, order :data:`FACES`) are six *fictitious
boundary spheres*, one per wall. Nothing here knows about fluids; the pore
geometry is in :mod:`flow.geometry`.

Construction
------------
The regular triangulation of weighted points :math:`(c_i, w_i = r_i^2)` is the
dual of their power (Laguerre) diagram; it is the projection of the lower
convex hull of the lifted points

.. math:: \hat c_i = (x_i, y_i, z_i, |c_i|^2 - r_i^2) \in \mathbb{R}^4,

i.e. of the hull facets whose outward normal has a negative 4th component [1]_.
Qhull (``scipy.spatial.ConvexHull``, options :data:`QHULL_OPTIONS`: ``Qt``
triangulated output) does the hull. Coordinates are centred on the box and scaled by its largest side
first, so that Qhull's tolerances are relative to the packing.

Parallel slabs: from :data:`CANONICAL_MIN_SPHERES` spheres on, with two or more
Numba threads (``numba.get_num_threads()``, one slab of at least
:data:`SLAB_MIN_SPHERES` spheres per thread), the spheres are cut into slabs
along x, each widened by an overlap (:data:`SLAB_OVERLAP` mean spacings plus
twice the largest radius) and triangulated with the six wall spheres in its own
thread (Qhull releases the GIL). A cell of a slab is kept when no sphere outside
the widened slab can violate its orthosphere: its orthocentre :math:`z` (from
the hull plane) lies farther than :math:`\sqrt{W + r_{max}^2}` from each cut
side (:math:`W`: orthoradius squared), since any such sphere has power
:math:`\ge d^2 - r_{max}^2` at :math:`z`. Kept cells are cells of the global
triangulation; their union is all of it when it is closed (each facet shared by
two cells but the eight all-wall facets on the hull's rim), which is checked.
Otherwise (too small an overlap, tried twice) or when two adjacent cells share
an orthosphere (co-spherical centres, e.g. lattices, whose triangulation is not
unique), the one-shot hull is used. From the same size on, the cells are
returned in a canonical order (the spheres ranked along a Morton curve; the
vertices of each cell ascending by rank before orientation, cells sorted by
their rank tuples: neighbouring pores stay close in memory), so that one thread
(one-shot hull) and several (slabs) give identical arrays; below it, Qhull's
order.

Walls are closed as in YADE's FlowEngine [2]_: each wall is a sphere of radius
:math:`R` (``wall_radius_factor`` times the largest box side) whose centre lies
at distance :math:`R` outside the wall plane, opposite the box centre, so that
its surface touches the wall at the centre of the face. As :math:`R \to \infty`
its power function :math:`|x - c|^2 - R^2 \approx 2 R\,\delta(x)` (δ: distance
from the wall into the box) makes its power cell the half-space beyond the wall,
and every power cell of a real sphere is clipped exactly by the walls. Only the
*combinatorics* are taken from the finite-:math:`R` triangulation; all
geometry (:mod:`flow.geometry`) is evaluated in the limit :math:`R \to \infty`,
where a fictitious vertex is a direction (the outward wall normal) and a plane,
so a cell with real vertices ``a, b, c`` and one wall is the prism between
triangle ``abc`` and its projection onto the wall. The sagitta of the finite
sphere, :math:`s^2 / 2R` at distance :math:`s` from the face centre, bounds the
wall misplacement seen by the combinatorics (``L/4000`` at the corners with the
default factor 1e3).

Cells are classified by their number ``k`` of fictitious vertices: ``k = 0``
interior, ``k = 1`` face, ``k = 2`` edge, ``k = 3`` corner cells. Cells with
four fictitious vertices lie outside the box and are marked inactive. A cell
touching two *opposite* walls means a packing one sphere thick; it is rejected.

Limitations: spheres whose power cell is empty (small rattlers hidden by their
neighbours) are not vertices of any cell (``hidden`` lists them); periodic
boundaries are not supported.

References
----------
.. [1] Edelsbrunner, H. & Shah, N. R. (1996). Incremental topological flipping
   works for regular triangulations. Algorithmica 15, 223-241.
.. [2] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
   Pore-scale modeling of viscous flow and induced forces in dense sphere
   packings. Transp. Porous Media 94, 595-615.
"""

from __future__ import annotations

import logging
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from coupling._jit import JIT, JIT_GIL, get_num_threads, njit
from coupling.box import FACE_NORMALS, FACES, face_index  # noqa: F401  (flow's face names)

from ._checks import real_array, real_number

logger = logging.getLogger("flow")

#: local vertex indices of the facet opposite vertex k of a tetrahedron
FACET_VERTICES = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]], dtype=np.int64)


def face_plane_offsets(lo, hi) -> np.ndarray:
    r"""Offsets :math:`h_f` of the six wall planes :math:`n_f \cdot x = h_f` [m], shape (6,)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    return np.array([-lo[0], hi[0], -lo[1], hi[1], -lo[2], hi[2]])


@dataclass(frozen=True)
class Triangulation:
    """Regular triangulation of spheres in a box (arrays only).

    Attributes
    ----------
    centers : ndarray, shape (n_spheres, 3)
        Sphere centres [m] (a copy of the input).
    radii : ndarray, shape (n_spheres,)
        Sphere radii [m].
    lo, hi : ndarray, shape (3,)
        Box corners [m].
    tetra : ndarray of int64, shape (n_cells, 4)
        Vertex indices of each cell, positively oriented (finite-R geometry);
        an index ``>= n_spheres`` is the fictitious sphere of face
        ``index - n_spheres``.
    neighbours : ndarray of int64, shape (n_cells, 4)
        Cell across the facet opposite local vertex ``k``; -1 on the hull.
    n_fictitious : ndarray of int64, shape (n_cells,)
        Number ``k`` of fictitious vertices of each cell.
    active : ndarray of bool, shape (n_cells,)
        Cells that are pores inside the box (``k <= 3``).
    boundary : ndarray of bool, shape (n_cells, 6)
        ``boundary[c, f]``: cell ``c`` touches wall ``f``.
    facets : ndarray of int64, shape (n_facets, 3)
        Vertex indices of each facet between two active cells (each once).
    facet_cells : ndarray of int64, shape (n_facets, 2)
        The two cells sharing each facet, ``facet_cells[:, 0] < facet_cells[:, 1]``.
    hidden : ndarray of int64
        Spheres that are vertices of no cell (empty power cell).
    """

    centers: np.ndarray
    radii: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tetra: np.ndarray
    neighbours: np.ndarray
    n_fictitious: np.ndarray
    active: np.ndarray
    boundary: np.ndarray
    facets: np.ndarray
    facet_cells: np.ndarray
    hidden: np.ndarray

    @property
    def n_spheres(self) -> int:
        """Number of (real) spheres."""
        return self.centers.shape[0]

    @property
    def n_cells(self) -> int:
        """Number of cells (tetrahedra), those with fictitious wall vertices included."""
        return self.tetra.shape[0]

    @property
    def n_facets(self) -> int:
        """Number of facets (triangles shared by two cells)."""
        return self.facets.shape[0]


#: relative spread (of the largest box side) below which the centres count as
#: lying in a plane or on a line (see :func:`validate_packing`)
FLAT_TOLERANCE = 1e-9


def validate_packing(centers, radii, lo, hi):
    """Check and convert a packing; raise ``ValueError`` naming the bad value.

    Refused: arrays of bools, complex numbers or strings (``TypeError``); wrong
    shapes; fewer than 4 spheres; a box without finite ``lo < hi``; non-finite
    centres; radii not finite and > 0; centres outside the box; duplicate
    centres; centres that do not span 3-D space (all collinear or coplanar:
    their spread across the thinnest principal direction, the smallest singular
    value of the centred positions over :math:`\\sqrt n`, is below
    :data:`FLAT_TOLERANCE` times the largest box side).

    Returns ``(centers (n, 3), radii (n,), lo (3,), hi (3,))`` as float64 arrays.
    """
    centers = real_array(centers, "centers", finite=False)
    radii = real_array(radii, "radii", finite=False)
    lo = real_array(lo, "lo", finite=False).reshape(-1)
    hi = real_array(hi, "hi", finite=False).reshape(-1)
    if centers.ndim != 2 or centers.shape[1] != 3:
        raise ValueError(f"centers must have shape (n, 3), got {centers.shape}")
    n = centers.shape[0]
    if radii.shape != (n,):
        raise ValueError(f"radii must have shape ({n},), got {radii.shape}")
    if n < 4:
        raise ValueError(f"need at least 4 spheres to triangulate, got {n}")
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError(f"lo and hi must have 3 components, got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"box needs finite lo < hi on every axis, got lo={lo}, hi={hi}")
    if not np.all(np.isfinite(centers)):
        bad = np.flatnonzero(~np.all(np.isfinite(centers), axis=1))[0]
        raise ValueError(f"centers must be finite, got {centers[bad]} for sphere {bad}")
    if not np.all(np.isfinite(radii)) or np.any(radii <= 0.0):
        bad = np.flatnonzero(~(np.isfinite(radii) & (radii > 0.0)))[0]
        raise ValueError(f"radius must be finite and > 0 m, got {radii[bad]!r} for sphere {bad}")
    outside = np.any((centers <= lo) | (centers >= hi), axis=1)
    if np.any(outside):
        bad = np.flatnonzero(outside)[0]
        raise ValueError(f"sphere {bad} with centre {centers[bad]} m is outside the box "
                         f"lo={lo}, hi={hi}")
    uniq, inverse, counts = np.unique(centers, axis=0, return_inverse=True, return_counts=True)
    if uniq.shape[0] < n:
        dup = np.flatnonzero(counts[inverse.reshape(-1)] > 1)[:2]
        raise ValueError(f"duplicate centres: spheres {dup[0]} and {dup[1]} at {centers[dup[0]]} m")
    spread = np.linalg.svd(centers - centers.mean(axis=0), compute_uv=False) / np.sqrt(n)
    rank = int(np.count_nonzero(spread > FLAT_TOLERANCE * float(np.max(hi - lo))))
    if rank < 3:
        shape = "collinear" if rank == 1 else "coplanar"
        raise ValueError(f"the {n} sphere centres are {shape} (rank {rank}): the regular "
                         "triangulation needs 3-D positions")
    return centers, radii, lo, hi


#: a gap between a face of the flow box and the sphere extents wider than this many
#: mean radii is "wide" (:func:`box_gap_message`)
WIDE_GAP_RATIO = 0.01


def sphere_extent_box(centers, radii):
    """Box spanned by the spheres, ``(min(c - r), max(c + r))`` per axis [m], two (3,) arrays."""
    centers = np.asarray(centers, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    return (centers - radii[:, None]).min(axis=0), (centers + radii[:, None]).max(axis=0)


def box_gaps(centers, radii, lo, hi) -> np.ndarray:
    """Gap between each face of ``[lo, hi]`` and the sphere extents [m], shape (6,),
    order :data:`FACES` (negative where spheres press into the face)."""
    smin, smax = sphere_extent_box(centers, radii)
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    return np.stack([smin - lo, hi - smax], axis=1).reshape(6)


def faces_at_spheres(box_at_spheres) -> tuple:
    """The faces (indices 0..5) a ``box_at_spheres`` option moves to the sphere extents:
    ``False``/``None``: none, ``True``: all six, else an iterable of face names or indices."""
    if box_at_spheres is None or box_at_spheres is False or box_at_spheres is np.False_:
        return ()
    if box_at_spheres is True or box_at_spheres is np.True_:
        return tuple(range(6))
    if isinstance(box_at_spheres, (str, numbers.Integral)):
        box_at_spheres = (box_at_spheres,)
    try:
        faces = list(box_at_spheres)
    except TypeError:
        raise TypeError("box_at_spheres must be True, False or an iterable of faces "
                        f"{', '.join(FACES)}, got {box_at_spheres!r}") from None
    return tuple(sorted({face_index(f) for f in faces}))


def flow_box(centers, radii, lo, hi, box_at_spheres=False):
    r"""Box of the flow domain: the walls, or the sphere extents on chosen faces [m].

    Parameters
    ----------
    centers, radii : array_like, shapes (n, 3), (n,)
        Spheres [m].
    lo, hi : array_like, shape (3,)
        Wall box [m].
    box_at_spheres : bool or iterable of faces
        Faces placed at the sphere extents instead of the walls (YADE's
        ``boundaryUseMaxMin``, per face; its default is all six, ours none):
        ``True`` all, ``False`` none, or names ``"x_lo"`` .. ``"z_hi"`` /
        indices 0..5.

    Returns
    -------
    lo, hi : ndarray, shape (3,)
        The face ``x_lo`` at :math:`\min_i(x_i - r_i)`, ``x_hi`` at
        :math:`\max_i(x_i + r_i)`, and so on for the chosen faces; the wall
        position for the others (``lo, hi`` themselves if no face is chosen).
    """
    faces = faces_at_spheres(box_at_spheres)
    if not faces:
        return lo, hi                       # as given (validated by the triangulation)
    lo = np.array(lo, dtype=np.float64).reshape(-1)
    hi = np.array(hi, dtype=np.float64).reshape(-1)
    smin, smax = sphere_extent_box(centers, radii)
    for f in faces:
        if f % 2 == 0:
            lo[f // 2] = smin[f // 2]
        else:
            hi[f // 2] = smax[f // 2]
    return lo, hi


def box_gap_message(centers, radii, lo, hi, ratio=WIDE_GAP_RATIO, faces=range(6)):
    r"""A warning text naming the faces of ``[lo, hi]`` that leave wide gaps, or None.

    Only ``faces`` (indices 0..5, default all) are checked: the gaps that matter
    are those along the flow, i.e. on the no-flow faces (a gap on an inlet or
    outlet face is a reservoir layer in series with the packing: 0.05 and 0.5
    mean radii there change the permeability by -2 % and +5 %).

    A gap is wide when the distance between a face and the sphere extents exceeds
    ``ratio`` mean radii (:data:`WIDE_GAP_RATIO`, 0.01). The throats along such a
    face are channels free of spheres whose conductance, computed as for throats
    between spheres, grows quickly with the gap: on the 100- and 300-sphere
    packings of ``tests/data/yade/permeability_walls`` the same gap on all six
    faces raises the permeability (almost all of it from the four faces along
    the flow) (relative to the flow box at the sphere
    extents) by 4 % at 0.01 mean radii, 11 % at 0.02, 35 % at 0.05, a factor
    1.9 at 0.1 and 16-19 at 0.5, while the slab of fluid it adds would carry a
    negligible Poiseuille flux (:math:`\propto` gap³). Spheres pressing into a
    face (negative gap) are not reported.
    """
    gaps = box_gaps(centers, radii, lo, hi)
    mean_radius = float(np.mean(radii))
    wide = [f for f in faces if gaps[f] > ratio * mean_radius]
    if not wide:
        return None
    listed = ", ".join(f"{FACES[f]} {gaps[f]:.3g} m" for f in wide)
    return (f"the flow box leaves gaps wider than {ratio:g} mean radii "
            f"(mean radius {mean_radius:.3g} m) "
            f"to the spheres at {listed}; the flux along these faces is overestimated: "
            "place the faces at the sphere extents (box_at_spheres) or move the walls")


def regular_triangulation(centers, radii, lo, hi, *, wall_radius_factor=1e3) -> Triangulation:
    r"""Regular triangulation of spheres in the box ``[lo, hi]`` with wall spheres.

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Sphere centres [m], strictly inside the box, distinct; ``n >= 4``.
    radii : array_like, shape (n,)
        Sphere radii [m], finite and > 0.
    lo, hi : array_like, shape (3,)
        Box corners [m], ``lo < hi``.
    wall_radius_factor : float
        Radius of the fictitious wall spheres in units of the largest box side
        (module Notes) [-]; > 1.

    Returns
    -------
    Triangulation

    Raises
    ------
    ValueError
        Bad input (:func:`validate_packing`: too few spheres, duplicate,
        collinear or coplanar centres, centres outside the box, non-finite or
        non-positive radius), a degenerate packing that Qhull cannot
        triangulate, or a cell touching opposite walls.
    TypeError
        Arrays of bools, complex numbers or strings.
    """
    centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
    big = real_number(wall_radius_factor, "wall_radius_factor")
    if not big > 1.0:
        raise ValueError(f"wall_radius_factor must be > 1, got {wall_radius_factor!r}")
    n = centers.shape[0]
    lifted, rmax = _lifted_points(centers, radii, lo, hi, big)
    tetra = neighbours = None
    if n >= CANONICAL_MIN_SPHERES:
        # spheres in Morton order, so that the canonical order keeps neighbours close
        order = np.concatenate([np.argsort(_morton_keys(lifted[:n, :3]), kind="stable"),
                                np.arange(n, n + 6)])
        sorted_points = lifted[order]
        workers = get_num_threads()
        if workers >= 2:
            tetra, neighbours = _slab_triangulation(sorted_points, n, workers, rmax)
        if tetra is None:
            tetra, neighbours = _canonical(*_lower_hull(sorted_points, n))
        tetra = order[tetra]
    else:
        tetra, neighbours = _lower_hull(lifted, n)
    m = tetra.shape[0]
    n_fict = np.empty(m, dtype=np.int64)
    boundary = np.empty((m, 6), dtype=bool)
    facets = np.empty((2 * m, 3), dtype=np.int64)
    facet_cells = np.empty((2 * m, 2), dtype=np.int64)
    used = np.zeros(n, dtype=bool)
    n_facets, n_opposite = _cells_and_facets(lifted, n, tetra, neighbours, n_fict, boundary,
                                             facets, facet_cells, used)
    if n_opposite:
        raise ValueError(f"packing is too thin: {n_opposite} cells touch two opposite "
                         "walls; add spheres or shrink the box")
    active = n_fict <= 3
    facets = facets[:n_facets]               # 2 m bounds them closely (a closed 4-regular dual
    facet_cells = facet_cells[:n_facets]     # graph but the hull rim): views, no copies
    return Triangulation(centers=centers.copy(), radii=radii.copy(), lo=lo.copy(), hi=hi.copy(),
                         tetra=tetra, neighbours=neighbours, n_fictitious=n_fict, active=active,
                         boundary=boundary, facets=facets, facet_cells=facet_cells,
                         hidden=np.flatnonzero(~used))


#: Qhull options of the lifted hull: ``Qt`` triangulated output of merged facets,
#: ``Q5`` no correction of the outer planes at the end (they only bound the points'
#: distances above the facets; the facets and their order are the same, ~13 % faster)
QHULL_OPTIONS = "Qt Q5"

#: from this many spheres on, the cells are returned in canonical order (vertices of
#: each cell ascending before orientation, cells sorted by their vertex tuple), so that
#: the one-shot hull and the parallel slabs give identical arrays; below it, the order
#: of Qhull's one-shot hull
CANONICAL_MIN_SPHERES = 10_000

#: fewest spheres per slab of :func:`_slab_triangulation` (one slab per Numba thread)
SLAB_MIN_SPHERES = 5_000

#: overlap of neighbouring slabs in mean sphere spacings (plus twice the largest radius)
#: in :func:`_slab_triangulation`; doubled once if some cells cannot be certified
SLAB_OVERLAP = 3.0


def _lifted_points(centers, radii, lo, hi, big):
    """The spheres and the six wall spheres (radius ``big`` box sides) lifted to 4-D,
    ``(n + 6, 4)``, in coordinates centred on the box and scaled by its largest side,
    and the largest scaled radius."""
    n = centers.shape[0]
    mid = 0.5 * (lo + hi)
    scale = float(np.max(hi - lo))
    x = (centers - mid) / scale
    r = radii / scale
    half = 0.5 * (hi - lo) / scale
    # wall sphere f: centre (h_f + R) n_f, radius R  ->  weight |c|^2 - R^2 = h_f^2 + 2 h_f R
    h = np.repeat(half, 2)
    lifted = np.empty((n + 6, 4))
    lifted[:n, :3] = x
    lifted[:n, 3] = np.einsum("ij,ij->i", x, x) - r * r
    lifted[n:, :3] = FACE_NORMALS * (h + big)[:, None]
    lifted[n:, 3] = h * h + 2.0 * h * big
    return lifted, float(np.max(r))


def _hull(points):
    """Lower hull of lifted points: local vertex indices (m, 4), neighbours (m, 4)
    among lower cells (-1 elsewhere), plane equations (m, 5)."""
    try:
        hull = ConvexHull(points, qhull_options=QHULL_OPTIONS)
    except Exception as exc:  # scipy.spatial.QhullError: degenerate input
        raise ValueError(f"packing cannot be triangulated (degenerate): {exc}") from None
    lower = hull.equations[:, 3] < 0.0
    index = np.full(hull.simplices.shape[0], -1, dtype=np.int64)
    index[lower] = np.arange(int(lower.sum()))
    return (hull.simplices[lower].astype(np.int64), index[hull.neighbors[lower]],
            hull.equations[lower])


def _lower_hull(lifted, n):
    """Cells and neighbours of the one-shot lower hull (Qhull's order)."""
    tetra, neighbours, _ = _hull(lifted)
    return tetra, neighbours


def _canonical(tetra, neighbours):
    """The canonical order of a triangulation: each row's vertices ascending (the
    neighbours follow their opposite vertices), rows sorted lexicographically."""
    _sort_rows(tetra, neighbours)
    order = _row_order(tetra)
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    out_t = np.empty_like(tetra)
    out_n = np.empty_like(neighbours)
    _permute_rows(tetra, neighbours, order, rank, out_t, out_n)
    return out_t, out_n


@njit(**JIT)
def _morton_keys(x):
    """Morton (Z-order) keys of points in the scaled box [-1/2, 1/2]^3, 20 bits per axis."""
    key = np.empty(x.shape[0], dtype=np.int64)
    for i in range(x.shape[0]):
        k = 0
        for d in range(3):
            q = int((x[i, d] + 0.5) * 1048576.0)
            q = min(max(q, 0), 1048575)
            for b in range(20):
                k |= ((q >> b) & 1) << (3 * b + d)
        key[i] = k
    return key


@njit(**JIT)
def _sort_rows(tetra, neighbours):
    """Sort the four vertices of each row ascending, the neighbours along (in place)."""
    for c in range(tetra.shape[0]):
        for s in range(1, 4):
            v, o = tetra[c, s], neighbours[c, s]
            t = s - 1
            while t >= 0 and tetra[c, t] > v:
                tetra[c, t + 1] = tetra[c, t]
                neighbours[c, t + 1] = neighbours[c, t]
                t -= 1
            tetra[c, t + 1] = v
            neighbours[c, t + 1] = o


@njit(**JIT)
def _pack_keys(rows, bits):
    """The first three columns of each row as one int64 (``bits`` bits each)."""
    key = np.empty(rows.shape[0], dtype=np.int64)
    for c in range(rows.shape[0]):
        key[c] = (rows[c, 0] << (2 * bits)) | (rows[c, 1] << bits) | rows[c, 2]
    return key


@njit(**JIT)
def _sort_ties(order, key, last):
    """Sort the runs of equal ``key`` (already in ``order``) by ``last`` (in place)."""
    m = order.size
    a = 0
    while a < m:
        b = a + 1
        while b < m and key[order[b]] == key[order[a]]:
            b += 1
        for s in range(a + 1, b):
            v = order[s]
            t = s - 1
            while t >= a and last[order[t]] > last[v]:
                order[t + 1] = order[t]
                t -= 1
            order[t + 1] = v
        a = b


def _row_order(rows):
    """Lexicographic order of the rows of an (m, 4) array of sorted vertex indices."""
    bits = max(int(rows.max(initial=0)).bit_length(), 1)
    if 3 * bits > 62:
        return np.lexsort(rows.T[::-1])
    key = _pack_keys(rows, bits)
    order = np.argsort(key, kind="stable")
    _sort_ties(order, key, np.ascontiguousarray(rows[:, 3]))
    return order


@njit(**JIT)
def _permute_rows(tetra, neighbours, order, rank, out_t, out_n):
    """``out[i] = in[order[i]]`` with neighbour indices renumbered by ``rank``."""
    for i in range(order.size):
        c = order[i]
        for j in range(4):
            out_t[i, j] = tetra[c, j]
            o = neighbours[c, j]
            out_n[i, j] = rank[o] if o >= 0 else -1


def _slab_cells(lifted, n, lo_cut, hi_cut, lo_ext, hi_ext, rmax2):
    """Certified cells of the hull of the spheres with ``lo_ext <= x < hi_ext`` (scaled
    coordinates) and the six wall spheres: global vertices (c, 4), neighbours as
    positions among the certified rows (-1: not certified or none), orthocentres (c, 3)
    and orthoradii squared (c,). A cell is certified when no sphere outside the slab can
    have a power below the cell's orthoradius squared at its orthocentre, i.e. when the
    orthocentre lies farther than ``sqrt(W + rmax^2)`` from each cut side of the slab."""
    x = lifted[:n, 0]
    keep = np.flatnonzero((x >= lo_ext) & (x < hi_ext))
    vertices = np.concatenate([keep, np.arange(n, n + 6)])
    tetra, neighbours, eq = _hull(lifted[vertices])
    z = eq[:, :3] / (-2.0 * eq[:, 3:4])
    w = np.einsum("ij,ij->i", z, z) - eq[:, 4] / eq[:, 3]
    d = np.full(z.shape[0], np.inf)
    if lo_cut:
        d = np.minimum(d, z[:, 0] - lo_ext)
    if hi_cut:
        d = np.minimum(d, hi_ext - z[:, 0])
    bound = np.where(d > 0.0, d, 0.0) ** 2 - rmax2
    ok = bound > w + 1e-9 * (np.abs(w) + rmax2)
    pos = np.full(z.shape[0], -1, dtype=np.int64)
    pos[ok] = np.arange(int(ok.sum()))
    nb = neighbours[ok]
    nb = np.where(nb >= 0, pos[np.maximum(nb, 0)], -1)
    return vertices[tetra[ok]], nb, z[ok], w[ok]


def _slab_triangulation(lifted, n, workers, rmax, n_slabs=None):
    """The lower hull from overlapping slabs along x, triangulated in parallel threads
    (Qhull releases the GIL) and stitched; canonical order (:func:`_canonical`).

    Every certified cell (:func:`_slab_cells`) is a cell of the global triangulation.
    The union of the certified cells is the whole triangulation when it is closed: every
    facet is shared by two of its cells, except the eight all-wall facets on the
    boundary of the lower hull (the lifted hull projects onto the octahedron of the wall
    centres). A union that is not closed is retried with twice the overlap. Returns
    ``(None, None)`` (the caller takes the one-shot hull) if it is still not closed, or
    if two adjacent cells share their orthosphere (co-spherical vertices: the hull
    triangulates such a merged facet arbitrarily, slabs might do it differently).
    """
    from concurrent.futures import ThreadPoolExecutor

    x = lifted[:n, 0]
    if n_slabs is None:
        n_slabs = int(min(workers, max(n // SLAB_MIN_SPHERES, 1)))
    if n_slabs < 2:
        return None, None
    cuts = np.quantile(x, np.arange(1, n_slabs) / n_slabs)
    spacing = float(np.prod(np.ptp(lifted[:n, :3], axis=0)) / n) ** (1.0 / 3.0)
    edges = np.concatenate([[-np.inf], cuts, [np.inf]])
    overlap = SLAB_OVERLAP * spacing + 2.0 * rmax
    for _ in range(2):
        jobs = [(lifted, n, k > 0, k < n_slabs - 1, edges[k] - overlap, edges[k + 1] + overlap,
                 rmax * rmax) for k in range(n_slabs)]
        try:
            with ThreadPoolExecutor(max_workers=min(n_slabs, workers)) as pool:
                parts = list(pool.map(lambda a: _slab_cells(*a), jobs))
        except ValueError:          # a slab Qhull refuses: let the one-shot hull decide
            return None, None
        out = _stitch(parts, n)
        if out == "degenerate":
            logger.debug("slab triangulation: co-spherical cells, one-shot hull used")
            return None, None
        if out is not None:
            return out
        logger.debug("slab triangulation: not closed with overlap %g, retried", overlap)
        overlap *= 2.0
    logger.debug("slab triangulation: not closed, one-shot hull used")
    return None, None


def _stitch(parts, n):
    """Merge the certified cells of the slabs (canonical order); None if the union is
    not closed, ``"degenerate"`` if adjacent cells share an orthosphere
    (:func:`_slab_triangulation`)."""
    offsets = np.cumsum([0] + [p[0].shape[0] for p in parts])
    tetra = np.concatenate([p[0] for p in parts])
    nb = np.concatenate([np.where(p[1] >= 0, p[1] + o, -1) for p, o in zip(parts, offsets)])
    z = np.concatenate([p[2] for p in parts])
    w = np.concatenate([p[3] for p in parts])
    _sort_rows(tetra, nb)
    order = _row_order(tetra)
    gid = np.empty(order.size, dtype=np.int64)
    first = np.empty(order.size, dtype=np.int64)
    m = _dedupe(tetra, order, gid, first)
    first = first[:m]
    unique = tetra[first]
    m = unique.shape[0]
    neighbours = np.full((m, 4), -1, dtype=np.int64)
    bad = _stitch_neighbours(unique, nb, gid, neighbours)
    if _shared_orthospheres(neighbours, z[first], w[first]):
        return "degenerate"
    if bad:
        return None
    # facets left open: pair them by their vertex triples
    cell, slot = np.nonzero(neighbours < 0)
    if cell.size:
        keys = np.empty((cell.size, 3), dtype=np.int64)
        for q in range(3):
            keys[:, q] = unique[cell, np.where(slot > q, q, q + 1)]
        o = np.lexsort(keys.T[::-1])
        ks = keys[o]
        same = np.all(ks[1:] == ks[:-1], axis=1)
        if np.any(same[1:] & same[:-1]):
            return None
        pair = np.flatnonzero(same)
        a, b = o[pair], o[pair + 1]
        neighbours[cell[a], slot[a]] = cell[b]
        neighbours[cell[b], slot[b]] = cell[a]
        opened = np.ones(cell.size, dtype=bool)
        opened[a] = False
        opened[b] = False
        if int(opened.sum()) != 8 or np.any(keys[opened] < n):
            return None
    return unique, neighbours


@njit(**JIT)
def _dedupe(rows, order, gid, first):
    """Number the distinct rows in ``order``: ``gid[c]`` of every row, ``first[g]`` the
    first row of each distinct one; returns their count."""
    m = 0
    for i in range(order.size):
        c = order[i]
        if i > 0:
            p = order[i - 1]
            if (rows[c, 0] == rows[p, 0] and rows[c, 1] == rows[p, 1]
                    and rows[c, 2] == rows[p, 2] and rows[c, 3] == rows[p, 3]):
                gid[c] = m - 1
                continue
        gid[c] = m
        first[m] = c
        m += 1
    return m


#: orthocentres [box side] and orthoradii squared [box side^2] of adjacent cells closer
#: than this count as one sphere (co-spherical vertices: the cells of a facet Qhull
#: merged and triangulated share its plane equation, so their difference is 0)
ORTHOSPHERE_TOLERANCE = 1e-14


@njit(**JIT)
def _shared_orthospheres(neighbours, z, w):
    """True if two adjacent cells have the same orthosphere (to the tolerance)."""
    tol = ORTHOSPHERE_TOLERANCE
    for c in range(neighbours.shape[0]):
        for j in range(4):
            o = neighbours[c, j]
            if o > c:
                if (abs(z[c, 0] - z[o, 0]) <= tol and abs(z[c, 1] - z[o, 1]) <= tol
                        and abs(z[c, 2] - z[o, 2]) <= tol and abs(w[c] - w[o]) <= tol):
                    return True
    return False


@njit(**JIT)
def _stitch_neighbours(unique, nb, gid, neighbours):
    """Neighbours of the merged cells from the slabs' own (copies ``nb`` of rows ``gid``),
    made symmetric where a cell was left open; returns the number of contradictions."""
    bad = 0
    for c in range(nb.shape[0]):
        g = gid[c]
        for j in range(4):
            o = nb[c, j]
            if o >= 0:
                h = gid[o]
                if neighbours[g, j] < 0:
                    neighbours[g, j] = h
                elif neighbours[g, j] != h:
                    bad += 1
    m = unique.shape[0]
    open_ = np.zeros(m, dtype=np.bool_)
    for g in range(m):
        for j in range(4):
            if neighbours[g, j] < 0:
                open_[g] = True
    for g in range(m):
        for j in range(4):
            h = neighbours[g, j]
            if h < 0 or not open_[h]:
                continue
            jj = -1
            for i in range(4):
                v = unique[h, i]
                if (v != unique[g, 0] and v != unique[g, 1] and v != unique[g, 2]
                        and v != unique[g, 3]):
                    jj = i
            if jj < 0:
                bad += 1
            elif neighbours[h, jj] < 0:
                neighbours[h, jj] = g
            elif neighbours[h, jj] != g:
                bad += 1
    return bad


@njit(**JIT_GIL)
def _cells_and_facets(lifted, n, tetra, neighbours, n_fict, boundary, facets, facet_cells, used):
    """Orient cells positively (swap local vertices 0 and 1, and their neighbours),
    count wall vertices, flag walls, list the facets between two active cells once
    and mark the spheres of cells with a real vertex. Returns (facets, cells touching
    two opposite walls)."""
    m = tetra.shape[0]
    opposite = 0
    for c in range(m):
        a, b, cc, d = tetra[c, 0], tetra[c, 1], tetra[c, 2], tetra[c, 3]
        ux, uy, uz = lifted[b, 0] - lifted[a, 0], lifted[b, 1] - lifted[a, 1], lifted[b, 2] - lifted[a, 2]
        vx, vy, vz = lifted[cc, 0] - lifted[a, 0], lifted[cc, 1] - lifted[a, 1], lifted[cc, 2] - lifted[a, 2]
        wx, wy, wz = lifted[d, 0] - lifted[a, 0], lifted[d, 1] - lifted[a, 1], lifted[d, 2] - lifted[a, 2]
        det = ux * (vy * wz - vz * wy) + uy * (vz * wx - vx * wz) + uz * (vx * wy - vy * wx)
        if det < 0.0:
            tetra[c, 0], tetra[c, 1] = b, a
            neighbours[c, 0], neighbours[c, 1] = neighbours[c, 1], neighbours[c, 0]
        k = 0
        for f in range(6):
            boundary[c, f] = False
        for j in range(4):
            if tetra[c, j] >= n:
                k += 1
                boundary[c, tetra[c, j] - n] = True
        n_fict[c] = k
        if k <= 3:
            for f in range(3):
                if boundary[c, 2 * f] and boundary[c, 2 * f + 1]:
                    opposite += 1
                    break
            for j in range(4):
                if tetra[c, j] < n:
                    used[tetra[c, j]] = True
    count = 0
    for c in range(m):
        if n_fict[c] > 3:
            continue
        for j in range(4):
            o = neighbours[c, j]
            if o > c and n_fict[o] <= 3:
                q = 0
                for i in range(4):
                    if i != j:
                        facets[count, q] = tetra[c, i]
                        q += 1
                facet_cells[count, 0] = c
                facet_cells[count, 1] = o
                count += 1
    return count, opposite
