r"""Pore network of a packing and its graph Laplacian.

Contract
--------
:func:`laplacian` is a pure function (edges and weights in, CSR matrix out)
shared by every linear transport problem on a network (Stokes flow here; heat
conduction in ``thermal/`` uses it with thermal conductances). A
:class:`PoreNetwork` is the thin object above: it holds the triangulation, the
pore geometry and the throat conductances of one frozen packing and numbers the
pores ``0 .. n_pores-1`` (the active cells of the triangulation, in order).
Re-triangulating a moving packing means building a new ``PoreNetwork``.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from coupling._jit import JIT_GIL, njit

from ._checks import index_array, real_array, real_number
from .conductance import (CLAMP_REFERENCES, CONDUCTANCE_MODELS, HYDRAULIC_RADII, WALL_THROATS,
                          _check_viscosity,
                          check_name, clamp_conductance, homogeneous_conductance,
                          throat_conductance, wall_hydraulic_radius, yade_global_conductance)
from .geometry import pore_geometry
from .triangulation import (FACES, Triangulation, face_index, faces_at_spheres, flow_box,
                            regular_triangulation, validate_packing)


def laplacian(n_nodes, edges, weights):
    r"""Weighted graph Laplacian :math:`\mathsf{L}` as CSR [weights' unit].

    Parameters
    ----------
    n_nodes : int
        Number of nodes.
    edges : ndarray of int, shape (n_edges, 2)
        Node pairs, each edge once.
    weights : ndarray, shape (n_edges,)
        Edge weights, e.g. conductances :math:`g_{ij}` [m³/(Pa s)].

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n_nodes, n_nodes)
        Symmetric, zero row sums:

        .. math:: (\mathsf{L} p)_i = \sum_j g_{ij} (p_i - p_j),

        the net outflow of node i [m³/s] for a potential ``p`` [Pa].
    """
    if isinstance(n_nodes, (bool, np.bool_)) or not isinstance(n_nodes, numbers.Integral):
        raise TypeError(f"n_nodes must be an integer, got {n_nodes!r}")
    if n_nodes < 0:
        raise ValueError(f"n_nodes must be >= 0, got {n_nodes!r}")
    n_nodes = int(n_nodes)
    edges = index_array(edges, "edges").reshape(-1, 2)
    weights = real_array(weights, "weights", finite=False).reshape(-1)
    if weights.shape[0] != edges.shape[0]:
        raise ValueError(f"need one weight per edge: {edges.shape[0]} edges, "
                         f"{weights.shape[0]} weights")
    if edges.size and (edges.min() < 0 or edges.max() >= n_nodes):
        raise ValueError(f"edge node indices must be in [0, {n_nodes}), got "
                         f"[{edges.min()}, {edges.max()}]")
    indptr = np.zeros(n_nodes + 1, dtype=np.int64)
    indices = np.empty(2 * edges.shape[0] + n_nodes, dtype=np.int64)
    data = np.empty(indices.shape[0])
    nnz = _laplacian_csr(n_nodes, edges, weights, indptr, indices, data)
    out = sp.csr_matrix((data[:nnz], indices[:nnz], indptr), shape=(n_nodes, n_nodes))
    out.has_sorted_indices = True
    return out


@njit(**JIT_GIL)
def _laplacian_csr(n_nodes, edges, weights, indptr, indices, data):
    """Fill the CSR arrays of the Laplacian (columns sorted, duplicates summed);
    returns the number of stored entries."""
    count = np.ones(n_nodes, dtype=np.int64)                # the diagonal
    for e in range(edges.shape[0]):
        count[edges[e, 0]] += 1
        count[edges[e, 1]] += 1
    start = np.empty(n_nodes + 1, dtype=np.int64)
    start[0] = 0
    for i in range(n_nodes):
        start[i + 1] = start[i] + count[i]
    fill = start[:-1].copy()
    diag = np.zeros(n_nodes)
    for i in range(n_nodes):
        indices[fill[i]] = i
        data[fill[i]] = 0.0
        fill[i] += 1
    for e in range(edges.shape[0]):
        i, j, g = edges[e, 0], edges[e, 1], weights[e]
        indices[fill[i]] = j
        data[fill[i]] = -g
        fill[i] += 1
        indices[fill[j]] = i
        data[fill[j]] = -g
        fill[j] += 1
        diag[i] += g
        diag[j] += g
    nnz = 0
    for i in range(n_nodes):
        a, b = start[i], start[i + 1]
        for s in range(a + 1, b):                           # insertion sort of a short row
            col, val = indices[s], data[s]
            t = s - 1
            while t >= a and indices[t] > col:
                indices[t + 1] = indices[t]
                data[t + 1] = data[t]
                t -= 1
            indices[t + 1] = col
            data[t + 1] = val
        indptr[i] = nnz
        for s in range(a, b):                               # compact, summing duplicates
            v = diag[i] if indices[s] == i else data[s]
            if nnz > indptr[i] and indices[nnz - 1] == indices[s]:
                if indices[s] != i:
                    data[nnz - 1] += v
            else:
                indices[nnz] = indices[s]
                data[nnz] = v
                nnz += 1
    indptr[n_nodes] = nnz
    return nnz


def open_components(network):
    """Connected-component label of every pore through open throats (conductance > 0).

    ``network`` needs ``n_pores``, ``throats`` and ``conductance`` (a
    :class:`PoreNetwork` or any object with them); the labels, an int array of
    shape (n_pores,), are cached on it.
    """
    labels = getattr(network, "_open_components", None)
    if labels is None:
        open_ = network.conductance > 0.0
        graph = sp.coo_matrix((np.ones(int(open_.sum())), tuple(network.throats[open_].T)),
                              shape=(network.n_pores, network.n_pores))
        labels = connected_components(graph, directed=False)[1]
        network._open_components = labels
    return labels


class PoreNetwork:
    r"""Pores, throats and conductances of a frozen packing in a box.

    Parameters
    ----------
    triangulation : Triangulation
    viscosity : float
        :math:`\mu` [Pa s], > 0.
    alpha : float
        Shape factor of :func:`~flow.conductance.throat_conductance`.
    permeability_factor : float
        Multiplier of every conductance, in either conductance model (YADE
        ``permeabilityFactor`` > 0), > 0.
    min_ratio, max_ratio : float or None
        Clamp the conductances to ``[min_ratio, max_ratio]`` times the
        reference named by `clamp_reference`
        (:func:`~flow.conductance.clamp_conductance`); default None: no
        clamping on that side. YADE clamps by default (``clampKValues=True``,
        ``minKdivKmean=1e-4``, ``maxKdivKmean=100``, relative to its
        ``globalK``); pass ``min_ratio=1e-4, max_ratio=100,
        clamp_reference="yade_global"`` to do the same.
    clamp_reference : {"mean", "yade_global"}
        ``"mean"`` (default): the mean of the unclamped conductances;
        ``"yade_global"``: YADE's ``globalK``
        (:func:`~flow.conductance.yade_global_conductance`; the mean
        conductance in the ``"homogeneous"`` model, as YADE).
    cap_at_mean : bool
        After clamping, cap every conductance at the mean of the unclamped
        ones (what YADE's ``meanKStat=True`` does besides reporting it, with
        its ``K_opt_factor`` 0). Default False.
    hydraulic_radius : {"volume", "voronoi_edge", "area"}
        :math:`R_h` of the Poiseuille law (:data:`flow.conductance.HYDRAULIC_RADII`):
        ``"volume"`` (default, :func:`~flow.geometry.throat_hydraulic_radius`:
        fluid volume over sphere surface in the two pyramids from the facet to
        the power centres), ``"voronoi_edge"`` (the same in the three
        tetrahedra spanned by each facet edge and the two power centres,
        YADE's throat region: it differs from ``"volume"`` where the segment
        between the power centres does not cross the facet, about 30 % of the
        interior throats of a dense packing) or ``"area"`` (:math:`A_f/\chi` of the
        facet section, wall segments counted in the perimeter; only with
        ``wall_throats="symmetry"``). The first two take the wall treatment
        `wall_throats`.
    wall_throats : {"symmetry", "yade_slip", "no_slip"}
        Treatment of the throats whose facet has wall vertices
        (:func:`~flow.conductance.wall_hydraulic_radius`). Default
        ``"symmetry"``: the walls are mirror planes, the permeability does not
        depend on them. ``"yade_slip"``: YADE's default ``slipBoundary=True``;
        ``"no_slip"``: YADE's ``slipBoundary=False``.
    open_faces : iterable of faces
        Faces (names ``"x_lo"`` .. ``"z_hi"`` or 0..5) that are open to a
        fluid reservoir; ``"no_slip"`` counts no wall surface on them. Default
        none. :func:`flow.permeability` passes the inlet and outlet.
    conductance_model : {"poiseuille", "homogeneous"}
        ``"poiseuille"`` (default): :func:`~flow.conductance.throat_conductance`;
        ``"homogeneous"``: :func:`~flow.conductance.homogeneous_conductance`,
        :math:`g = c A / L` (YADE's negative ``permeabilityFactor``).
    conductivity : float or None
        :math:`c = K/\mu` [m²/(Pa s)] of the ``"homogeneous"`` model (required
        there, refused otherwise).
    geometry : dict, optional
        :func:`flow.geometry.pore_geometry` of `triangulation`, if computed.

    Attributes
    ----------
    triangulation : Triangulation
    geometry : dict
        :func:`flow.geometry.pore_geometry` (per cell and per facet).
    cells : ndarray of int64, shape (n_pores,)
        Triangulation cell of each pore.
    throats : ndarray of int64, shape (n_throats, 2)
        Pore pairs (the facets of the triangulation, same order).
    conductance : ndarray, shape (n_throats,)
        :math:`g` [m³/(Pa s)] (:func:`flow.conductance.throat_conductance`).
    hydraulic_radius : ndarray, shape (n_throats,)
        The hydraulic radius :math:`R_h` [m] the conductance uses (volumetric or
        area-based, option ``hydraulic_radius``, with the wall treatment).
    boundary : ndarray of bool, shape (n_pores, 6)
        Pores touching each wall (order :data:`flow.triangulation.FACES`).
    wall_area : ndarray, shape (n_pores, 6)
        Area of each pore on each wall [m²].
    void_volume : ndarray, shape (n_pores,)
        Pore void volume [m³].
    viscosity : float
        [Pa s].
    clamp_value : tuple of float
        The conductances ``(floor, ceiling)`` [m³/(Pa s)] the clamping used
        (``None`` for an open side).
    """

    def __init__(self, triangulation: Triangulation, viscosity=1e-3, *, alpha=0.5,
                 permeability_factor=1.0, min_ratio=None, max_ratio=None,
                 hydraulic_radius="volume", geometry=None, wall_throats="symmetry",
                 open_faces=(), conductance_model="poiseuille", conductivity=None,
                 clamp_reference="mean", cap_at_mean=False):
        """Build from a triangulation; geometry is computed unless given."""
        tri = triangulation
        check_name(hydraulic_radius, "hydraulic_radius", HYDRAULIC_RADII)
        check_name(wall_throats, "wall_throats", WALL_THROATS)
        check_name(conductance_model, "conductance_model", CONDUCTANCE_MODELS)
        check_name(clamp_reference, "clamp_reference", CLAMP_REFERENCES)
        if hydraulic_radius == "area" and wall_throats != "symmetry":
            raise ValueError(f"wall_throats={wall_throats!r} needs hydraulic_radius='volume' "
                             "(the area-based radius counts the walls in its perimeter)")
        if isinstance(open_faces, (str, numbers.Integral)):
            open_faces = (open_faces,)
        try:
            open_faces = list(open_faces)
        except TypeError:
            raise TypeError(f"open_faces must be an iterable of faces {', '.join(FACES)}, "
                            f"got {open_faces!r}") from None
        open_faces = tuple(sorted({face_index(f) for f in open_faces}))
        if not isinstance(cap_at_mean, (bool, np.bool_)):
            raise TypeError(f"cap_at_mean must be True or False, got {cap_at_mean!r}")
        if conductance_model == "homogeneous":
            if conductivity is None:
                raise ValueError("conductance_model='homogeneous' needs conductivity "
                                 "[m²/(Pa s)], got None")
            conductivity = real_number(conductivity, "conductivity", "m²/(Pa s)", positive=True)
        elif conductivity is not None:
            raise ValueError(f"conductivity={conductivity!r} is only used with "
                             "conductance_model='homogeneous'")
        viscosity = _check_viscosity(viscosity)
        permeability_factor = real_number(permeability_factor, "permeability_factor",
                                          positive=True)
        self.triangulation = tri
        edge = hydraulic_radius == "voronoi_edge"
        if geometry is None or (edge and "throat_fluid_volume_edge" not in geometry):
            geometry = pore_geometry(tri, edge_region=edge)
        self.geometry = geometry
        self.cells = np.flatnonzero(tri.active)
        pore_of_cell = np.full(tri.n_cells, -1, dtype=np.int64)
        pore_of_cell[self.cells] = np.arange(self.cells.size)
        self.throats = pore_of_cell[tri.facet_cells]
        g = self.geometry
        suffix = "_edge" if hydraulic_radius == "voronoi_edge" else ""
        phi, chi = g["throat_fluid_volume" + suffix], g["throat_solid_surface" + suffix]
        if hydraulic_radius == "area":
            rh = g["hydraulic_radius"]
        elif wall_throats == "symmetry" and hydraulic_radius == "volume":
            rh = g["hydraulic_radius_volume"]
        else:
            rh = wall_hydraulic_radius(phi, chi, g["throat_wall_surface"], g["n_wall_vertices"],
                                       wall_throats, open_faces=open_faces)
        if conductance_model == "homogeneous":
            cond = permeability_factor * homogeneous_conductance(g["facet_area"], g["length"],
                                                                 conductivity)
        else:
            cond = throat_conductance(g["fluid_area"], rh, g["length"], viscosity,
                                      alpha=alpha, permeability_factor=permeability_factor)
        mean = float(cond.mean()) if cond.size else 0.0
        self.clamp_value = (None, None)
        if min_ratio is not None or max_ratio is not None:
            reference = None
            if clamp_reference == "yade_global" and conductance_model == "poiseuille":
                if wall_throats == "no_slip":
                    walls = g["throat_wall_surface"].copy()
                    walls[:, list(open_faces)] = 0.0
                    chi = chi + walls.sum(axis=1)
                reference = yade_global_conductance(g["length"], phi, chi,
                                                    viscosity,
                                                    permeability_factor=permeability_factor)
            cond = clamp_conductance(cond, min_ratio=min_ratio, max_ratio=max_ratio,
                                     reference=reference)
            ref = mean if reference is None else reference
            self.clamp_value = (None if min_ratio is None else float(min_ratio) * ref,
                                None if max_ratio is None else float(max_ratio) * ref)
        if cap_at_mean:
            cond = np.minimum(cond, mean)
        self.viscosity = float(viscosity)
        self.conductance = cond
        self.hydraulic_radius = rh
        self.wall_throats = wall_throats
        self.open_faces = open_faces
        self.boundary = tri.boundary[self.cells]
        self.wall_area = g["wall_area"][self.cells]
        self.void_volume = g["void_volume"][self.cells]
        self._laplacian = None

    @classmethod
    def from_packing(cls, centers, radii, lo, hi, viscosity=1e-3, **kwargs):
        """Triangulate ``centers, radii`` [m] in the box ``[lo, hi]`` [m] and build the network.

        Keyword arguments go to :class:`PoreNetwork` (``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``, ``clamp_reference``,
        ``cap_at_mean``, ``hydraulic_radius``, ``wall_throats``, ``open_faces``,
        ``conductance_model``, ``conductivity``), except ``box_at_spheres``: the
        faces placed at the sphere extents (:func:`flow.triangulation.flow_box`).
        """
        _check_viscosity(viscosity)
        box_at_spheres = kwargs.pop("box_at_spheres", False)
        if faces_at_spheres(box_at_spheres):
            centers, radii, lo, hi = validate_packing(centers, radii, lo, hi)
            lo, hi = flow_box(centers, radii, lo, hi, box_at_spheres)
        return cls(regular_triangulation(centers, radii, lo, hi), viscosity, **kwargs)

    @property
    def n_pores(self) -> int:
        """Number of pores (finite cells of the triangulation)."""
        return self.cells.size

    @property
    def n_throats(self) -> int:
        """Number of throats (facets between two pores)."""
        return self.throats.shape[0]

    @property
    def faces(self):
        """The box face names, ``x_lo`` .. ``z_hi`` (:data:`flow.triangulation.FACES`)."""
        return FACES

    def laplacian(self):
        """Conductance Laplacian (:func:`laplacian`) [m³/(Pa s)], built once."""
        if self._laplacian is None:
            self._laplacian = laplacian(self.n_pores, self.throats, self.conductance)
        return self._laplacian

    def porosity(self) -> float:
        """Void fraction of the box from the pore volumes (dimensionless)."""
        tri = self.triangulation
        return float(self.void_volume.sum() / np.prod(tri.hi - tri.lo))
