"""VTK output of particles, walls and contacts for ParaView.

Contract
--------
Every writer takes plain arrays (positions ``(n, 3)`` [m], per-item data
``(n,)`` or ``(n, k)``), writes one binary, zlib-compressed VTU file with
meshio's VTU writer, and replaces the target file atomically
(:mod:`coupling.io.atomic`): ParaView never reads a half-written file. Empty
inputs (no particle, wall, contact or facet, e.g. the contacts of step 0) give
files that ParaView and meshio both read and that still declare every data
array, so a time series keeps the same arrays from its first step: since
meshio (5.3) cannot read a VTU file without cells, an empty file holds one
*empty polygon* (a polygon cell with no vertex, invisible in ParaView) whose
data are zero, and is written uncompressed (meshio cannot read compressed
empty arrays either). Count the items of a file by its cells of the writer's
type (``vertex``, ``polygon`` with vertices, ``line``, ``triangle``), not by
its number of cells.

- :func:`write_particles_vtu`: one vertex cell per particle, point data
  ``"radius"`` plus the given arrays (draw spheres in ParaView with the
  *Glyph* filter, sphere glyph scaled by ``radius``, scale factor 2).
- :func:`write_walls_vtu`: one polygon cell per infinite wall, the wall plane
  clipped to an axis-aligned box (:func:`wall_polygon`), cell data ``"normal"``
  plus the given arrays.
- :func:`write_contacts_vtu`: one line cell per contact between two points,
  cell data such as ``"normal_force"``.
- :class:`~coupling.io.pvd.PVDSeries` (the shared series writer, re-exported
  here): a ParaView ``.pvd`` collection listing the files of one kind
  (``particles.pvd``, ``walls.pvd``, ``contacts.pvd``) with their times;
  rewritten atomically after each change, so it is always valid, and resumed
  when it already exists.

Units are SI; the writers do not convert anything.
"""
from __future__ import annotations

import os
from collections.abc import Mapping

import meshio
import numpy as np

from coupling.io.pvd import PVDSeries, write_vtu  # noqa: F401  (PVDSeries re-exported: dem_core.io.PVDSeries)

#: the 12 edges of a box whose corner ``c`` has coordinate ``hi[a]`` iff bit ``a`` of ``c`` is set
_BOX_EDGES = tuple(
    (corner, corner | bit)
    for bit in (1, 2, 4)
    for corner in range(8)
    if not corner & bit
)


def _points(name: str, values, n: int | None = None) -> np.ndarray:
    """`values` as a C-contiguous float64 ``(n, 3)`` array, or ``ValueError``."""
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or (n is not None and array.shape[0] != n):
        expected = f"({'n' if n is None else n}, 3)"
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _data(kind: str, data: Mapping[str, np.ndarray] | None, n: int,
          reserved: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Validate per-item data arrays: numeric (bool stored as uint8), first dimension `n`."""
    result = {}
    for name, values in (data or {}).items():
        if not isinstance(name, str) or not name:
            raise TypeError(f"{kind} data names must be non-empty strings, got {name!r}")
        if name in reserved:
            raise ValueError(f"{kind} data name {name!r} is reserved (written automatically)")
        array = np.asarray(values)
        if array.dtype == np.bool_:
            array = array.astype(np.uint8)
        if array.dtype.kind not in "iuf":
            raise TypeError(f"{kind} data {name!r} must be numeric, got dtype {array.dtype}")
        if array.ndim not in (1, 2) or array.shape[0] != n:
            raise ValueError(
                f"{kind} data {name!r} must have shape ({n},) or ({n}, k), got {array.shape}"
            )
        result[name] = np.ascontiguousarray(array)
    return result


def _empty_polygon_mesh(mesh: meshio.Mesh) -> meshio.Mesh:
    """`mesh` (no cells) with one empty polygon carrying zero-valued cell data."""
    cell_data = {name: [np.zeros((1,) + np.concatenate(blocks).shape[1:],
                                 np.concatenate(blocks).dtype)]
                 for name, blocks in mesh.cell_data.items()}
    return meshio.Mesh(mesh.points, [("polygon", np.zeros((1, 0), np.int64))],
                       point_data=mesh.point_data, cell_data=cell_data)


def _write_vtu(path, mesh: meshio.Mesh) -> None:
    """Write `mesh` as binary VTU to `path`, atomically.

    Compressed (zlib) unless an array is empty; a mesh without cells gets an
    empty polygon (see the module docstring), so that meshio can read it back.
    """
    if sum(len(block.data) for block in mesh.cells) == 0:
        mesh = _empty_polygon_mesh(mesh)
    arrays = [mesh.points, *(block.data for block in mesh.cells), *mesh.point_data.values(),
              *(block for blocks in mesh.cell_data.values() for block in blocks)]
    compression = "zlib" if all(np.size(a) for a in arrays) else None
    write_vtu(path, mesh, compression=compression)


def write_particles_vtu(path: str | os.PathLike, position: np.ndarray, radius: np.ndarray,
                        point_data: Mapping[str, np.ndarray] | None = None) -> None:
    """Write spheres as a VTU point cloud, one vertex cell per particle.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, normally ``*.vtu``; its folder must exist.
    position : ndarray, shape (n, 3)
        Centres [m].
    radius : ndarray, shape (n,)
        Radii [m], stored as point data ``"radius"``.
    point_data : dict of str to ndarray, optional
        More per-particle arrays, each ``(n,)`` or ``(n, k)`` (e.g. ``"velocity"``
        ``(n, 3)`` [m/s]); booleans are stored as uint8, other dtypes as given.

    Raises
    ------
    ValueError
        If a shape does not match, a position is not finite, or `point_data`
        uses the name ``"radius"``.
    TypeError
        If a data array is not numeric.
    FileNotFoundError
        If the folder of `path` does not exist.
    """
    position = _points("position", position)
    n = position.shape[0]
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    if radius.shape != (n,):
        raise ValueError(f"radius must have shape ({n},), got {radius.shape}")
    data = {"radius": radius, **_data("point", point_data, n, reserved=("radius",))}
    cells = [("vertex", np.arange(n, dtype=np.int64).reshape(n, 1))]
    _write_vtu(path, meshio.Mesh(position, cells, point_data=data))


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``u, v`` with ``u x v = normal`` (`normal` a unit vector)."""
    axis = np.zeros(3)
    axis[np.argmin(np.abs(normal))] = 1.0
    u = np.cross(normal, axis)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def _vector(name: str, value) -> np.ndarray:
    """`value` as a finite float64 ``(3,)`` array, or ``ValueError``."""
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return array


def _box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Validated box corners, ``hi > lo`` on every axis."""
    lo, hi = _vector("lo", lo), _vector("hi", hi)
    if not np.all(hi > lo):
        raise ValueError(f"box must have hi > lo on every axis, got lo={lo}, hi={hi}")
    return lo, hi


def _plane_and_box(point, normal, lo, hi):
    """Validated plane (unit normal) and box."""
    point, normal = _vector("point", point), _vector("normal", normal)
    length = np.linalg.norm(normal)
    if length == 0.0:
        raise ValueError("normal must not be the zero vector")
    return (point, normal / length, *_box(lo, hi))


def plane_box_polygon(point, normal, lo, hi) -> np.ndarray:
    r"""Intersection polygon of a plane with an axis-aligned box.

    Parameters
    ----------
    point, normal : array_like, shape (3,)
        A point of the plane [m] and its normal (any length > 0).
    lo, hi : array_like, shape (3,)
        Opposite corners of the box [m], ``hi > lo`` on every axis.

    Returns
    -------
    ndarray, shape (k, 3)
        The vertices of the convex polygon :math:`\{x : n \cdot (x - p) = 0\}
        \cap [lo, hi]`, ``3 <= k <= 6``, ordered counter-clockwise seen from
        the side `normal` points to; shape ``(0, 3)`` when the plane misses the
        box or only touches it at a corner or along an edge.

    Notes
    -----
    With :math:`d_c = n \cdot (c - p)` the signed distance of corner :math:`c`,
    the vertices are the corners with :math:`d_c = 0` and, on every box edge
    :math:`(a, b)` with :math:`d_a d_b < 0`, the point
    :math:`a + \frac{d_a}{d_a - d_b} (b - a)`. They are sorted by angle about
    their centroid in a basis :math:`(u, v)` of the plane with
    :math:`u \times v = n`. Distances below :math:`10^{-12}` of the box size
    (plus the coordinates' magnitude) count as zero.
    """
    point, normal, lo, hi = _plane_and_box(point, normal, lo, hi)
    corners = np.array([[hi[a] if c >> a & 1 else lo[a] for a in range(3)] for c in range(8)])
    distance = (corners - point) @ normal
    scale = np.linalg.norm(hi - lo) + np.max(np.abs(np.concatenate([lo, hi, point])))
    tol = 1e-12 * scale

    candidates = [corners[c] for c in range(8) if abs(distance[c]) <= tol]
    for a, b in _BOX_EDGES:
        da, db = distance[a], distance[b]
        if (da > tol and db < -tol) or (da < -tol and db > tol):
            candidates.append(corners[a] + da / (da - db) * (corners[b] - corners[a]))
    vertices: list[np.ndarray] = []
    for x in candidates:
        if all(np.linalg.norm(x - y) > 1e3 * tol for y in vertices):
            vertices.append(x)
    if len(vertices) < 3:
        return np.zeros((0, 3))

    polygon = np.array(vertices)
    u, v = _plane_basis(normal)
    offset = polygon - polygon.mean(axis=0)
    order = np.argsort(np.arctan2(offset @ v, offset @ u), kind="stable")
    return np.ascontiguousarray(polygon[order])


def wall_polygon(point, normal, lo, hi) -> np.ndarray:
    """Polygon drawn for an infinite wall: the plane clipped to a box.

    Parameters
    ----------
    point, normal : array_like, shape (3,)
        A point of the wall plane [m] and its normal.
    lo, hi : array_like, shape (3,)
        Opposite corners of the drawing box [m], ``hi > lo``.

    Returns
    -------
    ndarray, shape (k, 3)
        :func:`plane_box_polygon` when the plane cuts the box (``3 <= k <= 6``);
        otherwise (``k = 4``) a square in the plane, centred at the projection
        of the box centre onto the plane, with the side of the box's longest
        edge. Counter-clockwise seen from the side `normal` points to.
    """
    polygon = plane_box_polygon(point, normal, lo, hi)
    if polygon.shape[0] >= 3:
        return polygon
    point, normal, lo, hi = _plane_and_box(point, normal, lo, hi)
    centre = 0.5 * (lo + hi)
    centre = centre - ((centre - point) @ normal) * normal
    half = 0.5 * np.max(hi - lo)
    u, v = _plane_basis(normal)
    return np.array([centre + half * (su * u + sv * v)
                     for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def write_walls_vtu(path: str | os.PathLike, point: np.ndarray, normal: np.ndarray,
                    lo, hi, cell_data: Mapping[str, np.ndarray] | None = None) -> None:
    """Write infinite planar walls as polygons clipped to a box.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, normally ``*.vtu``; its folder must exist.
    point, normal : ndarray, shape (m, 3)
        A point of each wall plane [m] and its normal (pointing into the domain).
    lo, hi : array_like, shape (3,)
        Opposite corners of the drawing box [m], ``hi > lo``; typically the
        particles' bounding box with a margin.
    cell_data : dict of str to ndarray, optional
        Per-wall arrays, each ``(m,)`` or ``(m, k)`` (e.g. ``"force"`` ``(m, 3)``
        [N]). The unit normals are always stored as cell data ``"normal"``.

    Raises
    ------
    ValueError
        If a shape does not match, a normal is zero, ``hi <= lo`` on an axis,
        or `cell_data` uses the name ``"normal"``.
    FileNotFoundError
        If the folder of `path` does not exist.

    See Also
    --------
    wall_polygon : the polygon drawn for one wall.
    """
    point = _points("point", point)
    m = point.shape[0]
    normal = _points("normal", normal, m)
    lengths = np.linalg.norm(normal, axis=1)
    if np.any(lengths == 0.0):
        raise ValueError(f"normal of wall {int(np.argmin(lengths))} is the zero vector")
    unit_normal = normal / lengths[:, None]
    lo, hi = _box(lo, hi)
    data = {"normal": unit_normal, **_data("cell", cell_data, m, reserved=("normal",))}

    if m == 0:
        mesh = meshio.Mesh(np.zeros((0, 3)), [("polygon", np.zeros((0, 3), np.int64))],
                           cell_data={name: [values] for name, values in data.items()})
        _write_vtu(path, mesh)
        return
    polygons = [wall_polygon(point[k], unit_normal[k], lo, hi) for k in range(m)]
    points = np.concatenate(polygons)
    start = np.cumsum([0] + [p.shape[0] for p in polygons])
    cells = [("polygon", np.arange(start[k], start[k + 1], dtype=np.int64).reshape(1, -1))
             for k in range(m)]
    cell_blocks = {name: [values[k:k + 1] for k in range(m)] for name, values in data.items()}
    _write_vtu(path, meshio.Mesh(points, cells, cell_data=cell_blocks))


def write_contacts_vtu(path: str | os.PathLike, p0: np.ndarray, p1: np.ndarray,
                       cell_data: Mapping[str, np.ndarray] | None = None) -> None:
    """Write contacts as line segments (a force chain network).

    Parameters
    ----------
    path : str or os.PathLike
        Output file, normally ``*.vtu``; its folder must exist.
    p0, p1 : ndarray, shape (k, 3)
        End points of each segment [m], e.g. the two sphere centres, or a sphere
        centre and its contact point on a wall.
    cell_data : dict of str to ndarray, optional
        Per-contact arrays, each ``(k,)`` or ``(k, c)`` (e.g. ``"normal_force"``
        ``(k,)`` [N], to colour or size tubes in ParaView).

    Raises
    ------
    ValueError
        If a shape does not match or an end point is not finite.
    FileNotFoundError
        If the folder of `path` does not exist.

    Notes
    -----
    Point ``k`` of the file is ``p0[k]`` and point ``n_contacts + k`` is
    ``p1[k]``; cell ``k`` joins them.
    """
    p0 = _points("p0", p0)
    n_contacts = p0.shape[0]
    p1 = _points("p1", p1, n_contacts)
    data = _data("cell", cell_data, n_contacts, reserved=())
    index = np.arange(n_contacts, dtype=np.int64)
    cells = [("line", np.stack([index, index + n_contacts], axis=1))]
    mesh = meshio.Mesh(np.concatenate([p0, p1]), cells,
                       cell_data={name: [values] for name, values in data.items()})
    _write_vtu(path, mesh)


def write_facets_vtu(path: str | os.PathLike, vertices: np.ndarray, triangles: np.ndarray,
                     cell_data: Mapping[str, np.ndarray] | None = None) -> None:
    """Write triangular facets as a VTU surface, one triangle cell per facet.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, normally ``*.vtu``; its folder must exist.
    vertices : ndarray, shape (v, 3)
        Vertex positions [m].
    triangles : ndarray, shape (f, 3)
        Vertex indices of each facet.
    cell_data : dict of str to ndarray, optional
        Per-facet arrays, each ``(f,)`` or ``(f, c)`` (e.g. ``"force"`` [N]).

    Raises
    ------
    ValueError
        If a shape does not match, a vertex is not finite or an index is out of range.
    FileNotFoundError
        If the folder of `path` does not exist.
    """
    vertices = _points("vertices", vertices)
    tri = np.ascontiguousarray(triangles, dtype=np.int64)
    if tri.ndim != 2 or tri.shape[1] != 3:
        raise ValueError(f"triangles must have shape (f, 3), got {tri.shape}")
    if tri.size and (tri.min() < 0 or tri.max() >= vertices.shape[0]):
        raise ValueError(f"triangle vertex index out of range 0..{vertices.shape[0] - 1}")
    data = _data("cell", cell_data, tri.shape[0], reserved=())
    mesh = meshio.Mesh(vertices, [("triangle", tri)],
                       cell_data={name: [values] for name, values in data.items()})
    _write_vtu(path, mesh)
