r"""The pore network as VTK unstructured grids, for ParaView.

Contract
--------
:func:`pore_cells` and :func:`facet_centroids` are pure geometry (a
:class:`~flow.triangulation.Triangulation` and arrays in, arrays out);
:func:`write_network_vtu` writes two ``.vtu`` files for a
:class:`~flow.network.PoreNetwork` and a pressure field:

* **pores** (``path``): one volume cell per pore, the pore's region *inside the
  box* in the limit of infinite wall spheres (:mod:`flow.triangulation`):
  a tetrahedron (interior, ``k = 0``), a wedge between triangle ``abc`` and its
  projection onto the wall (``k = 1``), or a hexahedron (``k = 2``: the segment
  ``ab`` swept over the rectangle spanned by its two walls; ``k = 3``: the
  cuboid between a sphere centre and a box corner). These cells tile the box.
  Cell data: ``pressure`` [Pa], ``velocity`` (3,) and ``velocity_magnitude``
  [m/s], ``porosity`` (void / total volume of the pore), ``void_volume``
  [m³], ``inflow`` (net inflow from outside the network [m³/s], nonzero only
  on pores with an imposed pressure or flux), ``pore`` (pore index),
  ``n_walls`` (``k``).
* **throats** (``throats_path``, default ``path`` with ``_throats`` before the
  suffix): one line per throat between the power centres of its two pores.
  Cell data: ``flux`` [m³/s] (from ``throats[:, 0]`` to ``throats[:, 1]``),
  ``conductance`` [m³/(Pa s)], ``fluid_area`` [m²], ``throat``.

Cells are grouped by type (tetra, wedge, hexahedron), so the file order of the
pores is the order of the ``pore`` array, not 0..n-1. Points are not shared
between cells. Both files are written to a temporary name in the same folder
and moved into place (:func:`coupling.io.atomic.atomic_write`), so a reader
never sees a partial file. meshio writes the files; nothing here imports
``dem_core``.

Pore velocity
-------------
For a divergence-free velocity :math:`u` in a pore :math:`P`,
:math:`\int_P u\,dV = \oint_{\partial P} x\,(u\cdot n)\,dA`, so the mean
interstitial velocity of a pore is estimated from its fluxes as

.. math:: \bar u_P = \frac{1}{V^{void}_P}\sum_{f} q_f\,(x_f - x_P),

with :math:`q_f` the outflow through facet ``f`` (:math:`x_f`: the mean of the
facet's vertices in the box, :func:`facet_centroids`), the boundary inflow
counted as an outflow of :math:`-q` through the pore's wall faces (at the
area-weighted mean of their approximate centres) and :math:`x_P` the pore's
power centre (the sum is independent of :math:`x_P` when the fluxes balance).
Vertex means stand in for exact centroids, so this is an estimate: over a
random packing the pore velocities integrate to the Darcy flux within a few
per cent (``tests/test_flow_vtk.py``).
"""

from __future__ import annotations

import os

import meshio
import numpy as np

from coupling.io.pvd import PVDSeries, write_vtu

from .triangulation import FACE_NORMALS, Triangulation, face_plane_offsets

_TYPES = ((0, "tetra"), (1, "wedge"), (2, "hexahedron"), (3, "hexahedron"))


def _project(points, walls, offsets):
    """Project points ``(m, 3)`` onto the planes of ``walls`` (m,) [m]."""
    normal = FACE_NORMALS[walls]
    depth = offsets[walls] - np.einsum("ij,ij->i", normal, points)
    return points + depth[:, None] * normal


def _sorted_cell_vertices(tri: Triangulation, cells):
    """Real vertices first, then wall indices (stable), for cells ``(m,)``."""
    tetra = tri.tetra[cells]
    fict = tetra >= tri.n_spheres
    order = np.argsort(fict, axis=1, kind="stable")
    return np.take_along_axis(tetra, order, axis=1)


def pore_cells(tri: Triangulation, cells):
    r"""Vertices of the box part of each cell.

    Parameters
    ----------
    tri : Triangulation
    cells : ndarray of int, shape (m,)
        Active cells of `tri`.

    Returns
    -------
    list of (str, ndarray, ndarray)
        ``(cell_type, selection, points)`` per group: the meshio cell type
        (``"tetra"``, ``"wedge"``, ``"hexahedron"``), the positions in `cells`
        of its members, and their vertices ``(n_members, 4 | 6 | 8, 3)`` [m]
        in VTK order.
    """
    cells = np.asarray(cells, dtype=np.int64)
    n = tri.n_spheres
    offsets = face_plane_offsets(tri.lo, tri.hi)
    verts = _sorted_cell_vertices(tri, cells)
    k = tri.n_fictitious[cells]
    groups = []
    for kk, kind in _TYPES:
        sel = np.flatnonzero(k == kk)
        if sel.size == 0:
            continue
        v = verts[sel]
        if kk == 0:
            pts = tri.centers[v]
        elif kk == 1:
            a = tri.centers[v[:, :3]].reshape(-1, 3)
            w = np.repeat(v[:, 3] - n, 3)
            pts = np.concatenate([a.reshape(-1, 3, 3),
                                  _project(a, w, offsets).reshape(-1, 3, 3)], axis=1)
        elif kk == 2:
            w1, w2 = v[:, 2] - n, v[:, 3] - n
            rows = []
            for i in (0, 1):                      # rectangle a, a1, a12, a2 at each end
                a = tri.centers[v[:, i]]
                a1 = _project(a, w1, offsets)
                a2 = _project(a, w2, offsets)
                rows += [a, a1, _project(a1, w2, offsets), a2]
            pts = np.stack(rows, axis=1)
        else:
            w1, w2, w3 = v[:, 1] - n, v[:, 2] - n, v[:, 3] - n
            a = tri.centers[v[:, 0]]
            a1, a2, a3 = (_project(a, w, offsets) for w in (w1, w2, w3))
            a12 = _project(a1, w2, offsets)
            pts = np.stack([a, a1, a12, a2, a3, _project(a1, w3, offsets),
                            _project(a12, w3, offsets), _project(a2, w3, offsets)], axis=1)
        if groups and groups[-1][0] == kind:        # k = 2 and k = 3 share one block
            groups[-1] = (kind, np.concatenate([groups[-1][1], sel]),
                          np.concatenate([groups[-1][2], pts]))
        else:
            groups.append((kind, sel, pts))
    return groups


def facet_centroids(tri: Triangulation, facets=None):
    """Mean of the vertices of the box part of each facet [m], shape (n_facets, 3).

    A facet with ``m`` wall vertices is a triangle (``m = 0``), the quadrilateral
    between edge ``ab`` and its projection onto the wall (``m = 1``), or the
    rectangle between a sphere centre and a box edge (``m = 2``).
    """
    facets = tri.facets if facets is None else np.asarray(facets)
    n = tri.n_spheres
    offsets = face_plane_offsets(tri.lo, tri.hi)
    fict = facets >= n
    order = np.argsort(fict, axis=1, kind="stable")
    v = np.take_along_axis(facets, order, axis=1)
    m = fict.sum(axis=1)
    out = np.zeros((facets.shape[0], 3))
    sel = np.flatnonzero(m == 0)
    out[sel] = tri.centers[v[sel]].mean(axis=1)
    sel = np.flatnonzero(m == 1)
    if sel.size:
        a, b = tri.centers[v[sel, 0]], tri.centers[v[sel, 1]]
        w = v[sel, 2] - n
        out[sel] = (a + b + _project(a, w, offsets) + _project(b, w, offsets)) / 4.0
    sel = np.flatnonzero(m == 2)
    if sel.size:
        a = tri.centers[v[sel, 0]]
        w1, w2 = v[sel, 1] - n, v[sel, 2] - n
        a1 = _project(a, w1, offsets)
        out[sel] = (a + a1 + _project(a, w2, offsets) + _project(a1, w2, offsets)) / 4.0
    return out


def facet_polygons(tri: Triangulation, facets=None):
    """The box part of each facet as a polygon, for VTK (see :func:`facet_centroids`).

    Returns
    -------
    list of (str, ndarray, ndarray)
        ``(cell_type, selection, points)`` per group: ``"triangle"`` for facets of
        three spheres, ``"quad"`` for facets with one or two wall vertices (the
        quadrilateral down to the wall, the rectangle to the box edge), the
        positions in `facets` of the members and their vertices ``(m, 3 | 4, 3)`` [m].
    """
    facets = tri.facets if facets is None else np.asarray(facets, dtype=np.int64).reshape(-1, 3)
    n = tri.n_spheres
    offsets = face_plane_offsets(tri.lo, tri.hi)
    fict = facets >= n
    v = np.take_along_axis(facets, np.argsort(fict, axis=1, kind="stable"), axis=1)
    m = fict.sum(axis=1)
    groups = []
    sel = np.flatnonzero(m == 0)
    if sel.size:
        groups.append(("triangle", sel, tri.centers[v[sel]]))
    quads, pts = [], []
    sel = np.flatnonzero(m == 1)
    if sel.size:
        a, b = tri.centers[v[sel, 0]], tri.centers[v[sel, 1]]
        w = v[sel, 2] - n
        quads.append(sel)
        pts.append(np.stack([a, b, _project(b, w, offsets), _project(a, w, offsets)], axis=1))
    sel = np.flatnonzero(m == 2)
    if sel.size:
        a = tri.centers[v[sel, 0]]
        w1, w2 = v[sel, 1] - n, v[sel, 2] - n
        a1 = _project(a, w1, offsets)
        quads.append(sel)
        pts.append(np.stack([a, a1, _project(a1, w2, offsets), _project(a, w2, offsets)], axis=1))
    if quads:
        groups.append(("quad", np.concatenate(quads), np.concatenate(pts)))
    return groups


def pore_velocity(network, flux, inflow, wall_centroid):
    r"""Mean interstitial velocity of each pore [m/s], shape (n_pores, 3) (module Notes).

    Parameters
    ----------
    network : PoreNetwork
    flux : ndarray, shape (n_throats,)
        Throat fluxes from ``throats[:, 0]`` to ``throats[:, 1]`` [m³/s].
    inflow : ndarray, shape (n_pores,)
        Inflow from outside the network into each pore [m³/s].
    wall_centroid : ndarray, shape (n_pores, 3)
        Where that inflow enters [m].
    """
    t = network.throats
    centre = network.geometry["centre"][network.cells]
    xf = facet_centroids(network.triangulation)
    moment = np.zeros((network.n_pores, 3))
    for side, sign in ((0, 1.0), (1, -1.0)):
        np.add.at(moment, t[:, side], sign * flux[:, None] * (xf - centre[t[:, side]]))
    moment -= inflow[:, None] * (wall_centroid - centre)
    void = network.void_volume
    return np.where(void[:, None] > 0.0, moment / np.where(void > 0.0, void, 1.0)[:, None], 0.0)


def _wall_centroids(network, groups):
    """Area-weighted mean of each pore's wall-face centres [m] (pore centre if none).

    A wall face's centre is taken as the projection of the cell's vertex mean
    onto that wall. `groups` is :func:`pore_cells` of ``network.cells``.
    """
    tri = network.triangulation
    out = network.geometry["centre"][network.cells].copy()
    area = network.wall_area
    total = area.sum(axis=1)
    offsets = face_plane_offsets(tri.lo, tri.hi)
    acc = np.zeros_like(out)
    for _, pores, pts in groups:
        mean = pts.mean(axis=1)
        for f in range(6):
            w = area[pores, f]
            on = w > 0.0
            if np.any(on):
                proj = _project(mean[on], np.full(int(on.sum()), f), offsets)
                acc[pores[on]] += w[on, None] * proj
    has = total > 0.0
    out[has] = acc[has] / total[has, None]
    return out


def _replace_write(path, mesh):
    write_vtu(path, mesh)


def write_network_vtu(path, network, pressure, flux=None, *, throats_path=None, pore_data=None):
    r"""Write the pores and throats of a network with a pressure field as VTU.

    Parameters
    ----------
    path : str or os.PathLike
        Pore file (``*.vtu``); its folder must exist.
    network : PoreNetwork
    pressure : array_like, shape (n_pores,)
        Pore pressures [Pa], e.g. ``StokesSolver.solve()``.
    flux : array_like, shape (n_throats,), optional
        Throat fluxes [m³/s] from ``throats[:, 0]`` to ``throats[:, 1]``;
        default :math:`g_{ij}(p_i - p_j)` from `pressure` (steady flow).
    throats_path : str or os.PathLike, optional
        Throat file; default `path` with ``_throats`` inserted before ``.vtu``.
    pore_data : dict of str -> array_like, optional
        Extra per-pore fields, each of shape ``(n_pores,)`` or ``(n_pores, k)``
        (e.g. ``saturation`` of an injection).

    Returns
    -------
    (str, str)
        The pore and throat file names.

    Raises
    ------
    ValueError
        If `pressure` or `flux` has the wrong shape or is not finite.
    FileNotFoundError
        If the folder of a file does not exist.

    Notes
    -----
    The inflow from outside is the throat imbalance of each pore,
    :math:`s_i = \sum_j q_{ij}` (outflows positive), which for a steady field
    is zero except on pores with imposed pressure or flux.
    """
    net = network
    pressure = np.asarray(pressure, dtype=np.float64)
    if pressure.shape != (net.n_pores,):
        raise ValueError(f"pressure must have shape ({net.n_pores},), got {pressure.shape}")
    if not np.all(np.isfinite(pressure)):
        raise ValueError("pressure must be finite")
    t = net.throats
    if flux is None:
        flux = net.conductance * (pressure[t[:, 0]] - pressure[t[:, 1]])
    flux = np.asarray(flux, dtype=np.float64)
    if flux.shape != (net.n_throats,):
        raise ValueError(f"flux must have shape ({net.n_throats},), got {flux.shape}")
    if not np.all(np.isfinite(flux)):
        raise ValueError("flux must be finite")
    path = os.fspath(path)
    if throats_path is None:
        stem, ext = os.path.splitext(path)
        throats_path = f"{stem}_throats{ext or '.vtu'}"
    throats_path = os.fspath(throats_path)

    tri = net.triangulation
    geo = net.geometry
    groups = pore_cells(tri, net.cells)           # selections are pore indices
    inflow = (np.bincount(t[:, 0], flux, minlength=net.n_pores)
              - np.bincount(t[:, 1], flux, minlength=net.n_pores))
    velocity = pore_velocity(net, flux, inflow, _wall_centroids(net, groups))
    volume = geo["volume"][net.cells]
    porosity = np.where(volume > 0.0, net.void_volume / np.where(volume > 0.0, volume, 1.0), 0.0)
    fields = dict(pressure=pressure, velocity=velocity,
                  velocity_magnitude=np.linalg.norm(velocity, axis=1), porosity=porosity,
                  void_volume=net.void_volume, inflow=inflow,
                  pore=np.arange(net.n_pores, dtype=np.int64),
                  n_walls=tri.n_fictitious[net.cells].astype(np.int64))
    for name, values in (pore_data or {}).items():
        arr = np.asarray(values)
        if arr.shape[:1] != (net.n_pores,):
            raise ValueError(f"pore_data {name!r} must have {net.n_pores} rows, got shape {arr.shape}")
        if arr.dtype.kind == "b":
            arr = arr.astype(np.int64)
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ValueError(f"pore_data {name!r} must be finite")
        fields[str(name)] = arr
    points, cells, data, start = [], [], {name: [] for name in fields}, 0
    for kind, sel, pts in groups:
        m, nv = pts.shape[:2]
        points.append(pts.reshape(-1, 3))
        cells.append((kind, start + np.arange(m * nv, dtype=np.int64).reshape(m, nv)))
        start += m * nv
        for name, values in fields.items():
            data[name].append(np.ascontiguousarray(values[sel]))
    _replace_write(path, meshio.Mesh(np.concatenate(points), cells, cell_data=data))

    centre = geo["centre"][net.cells]
    n_t = net.n_throats
    line_points = np.concatenate([centre[t[:, 0]], centre[t[:, 1]]]) if n_t else np.zeros((0, 3))
    lines = np.stack([np.arange(n_t), n_t + np.arange(n_t)], axis=1).astype(np.int64)
    throat_data = dict(flux=[flux], conductance=[np.asarray(net.conductance, dtype=np.float64)],
                       fluid_area=[np.asarray(geo["fluid_area"], dtype=np.float64)],
                       throat=[np.arange(n_t, dtype=np.int64)])
    _replace_write(throats_path, meshio.Mesh(line_points, [("line", lines)],
                                             cell_data=throat_data))
    return path, throats_path


class NetworkSeries:
    """ParaView ``.pvd`` time series of a pore network: pores and throats.

    Two :class:`coupling.io.pvd.PVDSeries` in ``folder``: ``<name>.pvd`` lists
    the pore files ``<name>_NNNNNN.vtu`` and ``<name>_throats.pvd`` the throat
    files ``<name>_NNNNNN_throats.vtu`` (:func:`write_network_vtu`). Existing
    series are resumed; a frame at time ``t`` drops the entries at or after
    ``t`` first (a restart, or a new run in an old folder), and both ``.pvd``
    files are rewritten atomically after each frame.

    Parameters
    ----------
    folder : str or os.PathLike
        Created if missing.
    name : str
        File stem (default ``"network"``).

    Attributes
    ----------
    pores, throats : coupling.io.pvd.PVDSeries
        The two series.
    """

    def __init__(self, folder, name="network"):
        self.folder = os.fspath(folder)
        self.name = str(name)
        os.makedirs(self.folder, exist_ok=True)
        self.pores = PVDSeries(os.path.join(self.folder, f"{self.name}.pvd"))
        self.throats = PVDSeries(os.path.join(self.folder, f"{self.name}_throats.pvd"))

    @property
    def frames(self) -> list[tuple[float, str]]:
        """``(time [s], pore file)`` of every frame, in time order."""
        return [(time, file) for time, file, _ in self.pores.entries]

    def write(self, time, network, pressure, flux=None, pore_data=None):
        """Write one frame at ``time`` [s] (:func:`write_network_vtu`) and add it to both
        series; returns the pore file.

        Raises
        ------
        ValueError
            If `time` is not finite, and as :func:`write_network_vtu`.
        """
        time = float(time)
        if not np.isfinite(time):
            raise ValueError(f"time must be finite, got {time!r}")
        self.pores.rewind(time)
        self.throats.rewind(time)
        name = self.pores.frame_name(self.name)
        path = os.path.join(self.folder, name)
        _, throats_path = write_network_vtu(path, network, pressure, flux, pore_data=pore_data)
        self.pores.add(time, name)
        self.throats.add(time, os.path.basename(throats_path))
        return path
