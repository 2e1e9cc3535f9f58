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

import numpy as np
import scipy.sparse as sp

from .conductance import clamp_conductance, throat_conductance
from .geometry import pore_geometry
from .triangulation import FACES, Triangulation, regular_triangulation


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
    edges = np.asarray(edges, dtype=np.int64)
    weights = np.asarray(weights, dtype=np.float64)
    i, j = edges[:, 0], edges[:, 1]
    diag = np.bincount(i, weights, minlength=n_nodes) + np.bincount(j, weights, minlength=n_nodes)
    rows = np.concatenate([i, j, np.arange(n_nodes)])
    cols = np.concatenate([j, i, np.arange(n_nodes)])
    vals = np.concatenate([-weights, -weights, diag])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n_nodes, n_nodes))


class PoreNetwork:
    """Pores, throats and conductances of a frozen packing in a box.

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
    boundary : ndarray of bool, shape (n_pores, 6)
        Pores touching each wall (order :data:`flow.triangulation.FACES`).
    wall_area : ndarray, shape (n_pores, 6)
        Area of each pore on each wall [m²].
    void_volume : ndarray, shape (n_pores,)
        Pore void volume [m³].
    viscosity : float
        [Pa s].
    """

    def __init__(self, triangulation: Triangulation, viscosity=1e-3, *, alpha=0.5,
                 permeability_factor=1.0, min_ratio=None, max_ratio=None,
                 hydraulic_radius="volume", geometry=None):
        """Build from a triangulation; geometry is computed unless given."""
        tri = triangulation
        self.triangulation = tri
        self.geometry = pore_geometry(tri) if geometry is None else geometry
        self.cells = np.flatnonzero(tri.active)
        pore_of_cell = np.full(tri.n_cells, -1, dtype=np.int64)
        pore_of_cell[self.cells] = np.arange(self.cells.size)
        self.throats = pore_of_cell[tri.facet_cells]
        g = self.geometry
        if hydraulic_radius not in ("volume", "area"):
            raise ValueError("hydraulic_radius must be 'volume' or 'area', "
                             f"got {hydraulic_radius!r}")
        rh = g["hydraulic_radius_volume" if hydraulic_radius == "volume" else "hydraulic_radius"]
        cond = throat_conductance(g["fluid_area"], rh, g["length"], viscosity,
                                  alpha=alpha, permeability_factor=permeability_factor)
        if min_ratio is not None or max_ratio is not None:
            cond = clamp_conductance(cond, min_ratio=min_ratio, max_ratio=max_ratio)
        self.viscosity = float(viscosity)
        self.conductance = cond
        self.boundary = tri.boundary[self.cells]
        self.wall_area = g["wall_area"][self.cells]
        self.void_volume = g["void_volume"][self.cells]
        self._laplacian = None

    @classmethod
    def from_packing(cls, centers, radii, lo, hi, viscosity=1e-3, **kwargs):
        """Triangulate ``centers, radii`` [m] in the box ``[lo, hi]`` [m] and build the network.

        Keyword arguments go to :class:`PoreNetwork` (``alpha``,
        ``permeability_factor``, ``min_ratio``, ``max_ratio``).
        """
        from .conductance import _check_viscosity
        _check_viscosity(viscosity)
        return cls(regular_triangulation(centers, radii, lo, hi), viscosity, **kwargs)

    @property
    def n_pores(self) -> int:
        return self.cells.size

    @property
    def n_throats(self) -> int:
        return self.throats.shape[0]

    @property
    def faces(self):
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
