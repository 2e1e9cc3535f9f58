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
Qhull (``scipy.spatial.ConvexHull``, option ``Qt``: triangulated output) does
the hull. Coordinates are centred on the box and scaled by its largest side
first, so that Qhull's tolerances are relative to the packing.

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

import numbers
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from coupling._jit import JIT_GIL, njit
from coupling.box import FACE_NORMALS, FACES, face_index  # noqa: F401  (flow's face names)

from ._checks import real_array, real_number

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
    mid = 0.5 * (lo + hi)
    scale = float(np.max(hi - lo))
    x = (centers - mid) / scale
    r = radii / scale
    half = 0.5 * (hi - lo) / scale
    # wall sphere f: centre (h_f + R) n_f, radius R  ->  weight |c|^2 - R^2 = h_f^2 + 2 h_f R
    h = np.repeat(half, 2)
    wall_centres = FACE_NORMALS * (h + big)[:, None]
    wall_weight = h * h + 2.0 * h * big
    lifted = np.empty((n + 6, 4))
    lifted[:n, :3] = x
    lifted[:n, 3] = np.einsum("ij,ij->i", x, x) - r * r
    lifted[n:, :3] = wall_centres
    lifted[n:, 3] = wall_weight
    try:
        hull = ConvexHull(lifted, qhull_options="Qt")
    except Exception as exc:  # scipy.spatial.QhullError: degenerate input
        raise ValueError(f"packing cannot be triangulated (degenerate): {exc}") from None
    lower = hull.equations[:, 3] < 0.0
    index = np.full(hull.simplices.shape[0], -1, dtype=np.int64)
    index[lower] = np.arange(int(lower.sum()))
    tetra = hull.simplices[lower].astype(np.int64)
    neighbours = index[hull.neighbors[lower]]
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
    facets = facets[:n_facets].copy()
    facet_cells = facet_cells[:n_facets].copy()
    return Triangulation(centers=centers.copy(), radii=radii.copy(), lo=lo.copy(), hi=hi.copy(),
                         tetra=tetra, neighbours=neighbours, n_fictitious=n_fict, active=active,
                         boundary=boundary, facets=facets, facet_cells=facet_cells,
                         hidden=np.flatnonzero(~used))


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
