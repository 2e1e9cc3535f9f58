r"""Transient (compressible) PFV flow: pore pressures of a deforming packing.

Contract
--------
Mass balance of every pore of a :class:`~flow.network.PoreNetwork` filled with
a slightly compressible fluid of bulk modulus :math:`K_f` [Pa]:

.. math::
    \frac{V_i}{K_f}\,\frac{dp_i}{dt} = \sum_j g_{ij}(p_j - p_i) - \frac{dV_i}{dt} + s_i,

with :math:`V_i` the pore void volume [m³], :math:`dV_i/dt` [m³/s] its rate of
change from the sphere (and wall) velocities (:func:`pore_volume_rate`) and
:math:`s_i` [m³/s] a source from imposed-flux faces. Pores with an imposed
pressure (faces or chosen pores, as in :class:`~flow.solver.StokesSolver`) are
eliminated. Backward Euler in time,

.. math::
    \Big(\tfrac{1}{\Delta t}\mathsf{C} + \mathsf{L}\Big)\, p^{n+1}
      = \tfrac{1}{\Delta t}\mathsf{C}\, p^n + s - \dot V,
    \qquad \mathsf{C} = \operatorname{diag}(V_i / K_f),

is unconditionally stable; the factorisation of the reduced matrix is kept
while ``dt`` and the Dirichlet set are unchanged (``n_factorizations`` counts
them); one step of iterative refinement, taken when the relative residual of
the solve exceeds :data:`REFINE_TOL`, recovers the digits lost to the condition
number of the matrix (:math:`\sim \Delta t\, g K_f / V`, large for large steps);
the residual check costs one sparse product, the refinement a second solve. A new packing (re-triangulation) needs a new network and solver. No
pressure needs to be imposed anywhere: :math:`\mathsf{C} > 0` makes the system
regular (a sealed packing).

Summing the balance over the pores (:math:`\mathbf 1^T\mathsf L = 0`) gives,
for a sealed packing, the exact discrete law of the volume-weighted mean
pressure :math:`\bar p = \sum V_i p_i / \sum V_i`:

.. math:: \frac{\bar p^{n+1} - \bar p^n}{\Delta t} = -K_f \frac{\sum_i \dot V_i}{\sum_i V_i}.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from coupling._jit import JIT, njit

from ._checks import real_array, real_number
from .geometry import cell_volumes
from .network import PoreNetwork
from .probes import pore_values
from .sparse import ParallelCSR
from .solver import BoundaryConditions, FactorRecord, factorize, reduce_system, single_blas_thread
from .triangulation import FACES

#: relative residual above which :meth:`TransientSolver.step` refines the solution once
REFINE_TOL = 1e-10
#: relative finite-difference step of :func:`pore_volume_rate` (of the box size)
REL_STEP = 1e-6


@njit(**JIT)
def _free_rhs(storage_dt, pressure, rate, extra, source, free, lifted, out):
    """``out[k] = C/dt p - V' + s_extra + s_faces - (A_uk p_k)`` at free pore ``free[k]``
    (the order of the sums of the unfused expression, so bitwise equal to it)."""
    for k in range(free.size):
        i = free[k]
        out[k] = storage_dt[i] * pressure[i] - rate[i] + extra[i] + source[i] - lifted[k]


@njit(**JIT)
def _scatter_free(values, free, x, out):
    """``out = values`` with ``out[free] = x``."""
    out[:] = values
    for k in range(free.size):
        out[free[k]] = x[k]


def void_volumes(triangulation, centers, lo, hi, cells=None):
    """Void volume [m³] of cells of ``triangulation`` with moved ``centers`` and box ``[lo, hi]``.

    The combinatorics (which spheres and walls form each cell) are those of
    ``triangulation``; only positions change. ``cells`` defaults to the active ones.
    """
    tri = triangulation
    cells = np.flatnonzero(tri.active) if cells is None else np.asarray(cells)
    vert = tri.tetra[cells]
    n = tri.n_spheres
    real = vert < n
    idx = np.where(real, vert, 0)
    position = np.where(real[..., None], np.asarray(centers, dtype=np.float64)[idx], 0.0)
    radius = np.where(real, tri.radii[idx], 0.0)
    wall = np.where(real, -1, vert - n)
    return cell_volumes(position, radius, wall, lo, hi)[2]


def pore_volume_rate(triangulation, velocity, lo_velocity=None, hi_velocity=None, *,
                     rel_step=REL_STEP, cells=None):
    r"""Rate of change of the pore void volumes from sphere and wall velocities [m³/s].

    Parameters
    ----------
    triangulation : Triangulation
    velocity : array_like, shape (n_spheres, 3)
        Sphere centre velocities [m/s].
    lo_velocity, hi_velocity : array_like, shape (3,), optional
        Velocities of the box corners [m/s] (moving walls); default 0.
    rel_step : float
        Finite-difference displacement as a fraction of the largest box side.
    cells : array_like of int, optional
        Cells to evaluate (default: the active cells, i.e. the pores in order).

    Returns
    -------
    ndarray, shape (n_cells,)
        :math:`\dot V_i`, positive when the pore opens.

    Notes
    -----
    The void volume :math:`V_i(x)` (:func:`flow.geometry.cell_volumes`, cell
    volume minus sphere sectors) is a smooth function of the vertex positions
    and wall offsets for fixed combinatorics. Its time derivative is the
    directional derivative along the velocity field, evaluated by a central
    difference of the pure geometry function,

    .. math:: \dot V_i = \frac{V_i(x + h v) - V_i(x - h v)}{2h} + O(h^2),

    with :math:`h = \epsilon L / \max|v|` [s] (:math:`\epsilon` = ``rel_step``),
    i.e. displacements of :math:`\epsilon L`. Both the tetrahedron volumes
    (cubic polynomials) and the solid angles are differentiated consistently,
    so :math:`\sum_i \dot V_i` equals the rate of the box volume minus that of
    the (rigid) spheres inside it, up to the :math:`O(h^2)` term.
    """
    tri = triangulation
    velocity = real_array(velocity, "velocity")
    if velocity.shape != tri.centers.shape:
        raise ValueError(f"velocity must have shape {tri.centers.shape}, got {velocity.shape}")
    vlo = np.zeros(3) if lo_velocity is None else real_array(lo_velocity, "lo_velocity")
    vhi = np.zeros(3) if hi_velocity is None else real_array(hi_velocity, "hi_velocity")
    if vlo.shape != (3,) or vhi.shape != (3,):
        raise ValueError("lo_velocity and hi_velocity must have 3 components")
    rel_step = real_number(rel_step, "rel_step", positive=True)
    n_out = np.flatnonzero(tri.active).size if cells is None else np.asarray(cells).size
    vmax = max(float(np.abs(velocity).max(initial=0.0)), float(np.abs(vlo).max()),
               float(np.abs(vhi).max()))
    if vmax == 0.0:
        return np.zeros(n_out)
    h = rel_step * float(np.max(tri.hi - tri.lo)) / vmax
    plus = void_volumes(tri, tri.centers + h * velocity, tri.lo + h * vlo, tri.hi + h * vhi, cells)
    minus = void_volumes(tri, tri.centers - h * velocity, tri.lo - h * vlo, tri.hi - h * vhi,
                         cells)
    return (plus - minus) / (2.0 * h)


class VolumeRate:
    r"""Linear operator :math:`\dot V = \mathsf B\,\dot x + \mathsf B_{lo}\dot x_{lo} + \mathsf B_{hi}\dot x_{hi}`
    of a frozen triangulation (the coupled-step form of :func:`pore_volume_rate`).

    Parameters
    ----------
    triangulation : Triangulation
    centers : array_like, shape (n_spheres, 3), optional
        Sphere centres [m] at which the derivatives are taken (default: those of
        the triangulation); ``lo``, ``hi`` likewise for the box [m].
    rel_step : float
        Central-difference step as a fraction of the largest box side.

    Notes
    -----
    For fixed combinatorics the void volume of pore :math:`i` is a smooth function
    :math:`V_i(x_a, x_b, x_c, x_d, lo, hi)` of its four vertex positions and of the
    box (:func:`flow.geometry.cell_volumes`). Its gradient with respect to each vertex
    slot and each box coordinate is evaluated once, by central differences of the
    pure geometry function in which only that slot of every cell moves (36
    evaluations), and stored as a sparse matrix :math:`\mathsf B` of shape
    ``(n_pores, 3 n_spheres)`` plus two dense ``(n_pores, 3)`` box blocks. A coupled
    step then costs one sparse product instead of two geometry evaluations; the
    result agrees with :func:`pore_volume_rate` to :math:`O(h^2)` at the
    linearisation point (tested), and the gradient is refreshed with the
    triangulation. Identity (rigid motion): :math:`\mathsf B (\mathbf 1 \otimes u) +
    (\mathsf B_{lo} + \mathsf B_{hi}) u = 0` for a translation :math:`u` of
    everything.
    """

    def __init__(self, triangulation, centers=None, lo=None, hi=None, *, rel_step=REL_STEP):
        tri = triangulation
        rel_step = real_number(rel_step, "rel_step", positive=True)
        centers = tri.centers if centers is None else real_array(centers, "centers")
        if centers.shape != tri.centers.shape:
            raise ValueError(f"centers must have shape {tri.centers.shape}, got {centers.shape}")
        lo = tri.lo if lo is None else real_array(lo, "lo")
        hi = tri.hi if hi is None else real_array(hi, "hi")
        cells = np.flatnonzero(tri.active)
        vert = tri.tetra[cells]
        n = tri.n_spheres
        real = vert < n
        idx = np.where(real, vert, 0)
        position = np.where(real[..., None], centers[idx], 0.0)
        radius = np.where(real, tri.radii[idx], 0.0)
        wall = np.where(real, -1, vert - n)
        h = rel_step * float(np.max(hi - lo))
        n_pores = cells.size
        grad = np.zeros((n_pores, 4, 3))
        for k in range(4):
            for d in range(3):
                plus, minus = position.copy(), position.copy()
                plus[:, k, d] += h
                minus[:, k, d] -= h
                grad[:, k, d] = (cell_volumes(plus, radius, wall, lo, hi)[2]
                                 - cell_volumes(minus, radius, wall, lo, hi)[2]) / (2.0 * h)
        self.box_gradient = np.zeros((2, n_pores, 3))
        for c in range(2):
            for d in range(3):
                e = np.zeros(3)
                e[d] = h
                pl = (lo + e, hi) if c == 0 else (lo, hi + e)
                mi = (lo - e, hi) if c == 0 else (lo, hi - e)
                self.box_gradient[c, :, d] = (cell_volumes(position, radius, wall, *pl)[2]
                                              - cell_volumes(position, radius, wall, *mi)[2]) / (2 * h)
        grad[~real] = 0.0
        rows = np.repeat(np.arange(n_pores), 12)
        cols = (3 * idx[..., None] + np.arange(3)).reshape(-1)
        self.matrix = sp.csr_matrix((grad.reshape(-1), (rows, cols)), shape=(n_pores, 3 * n))
        self.matrix.sum_duplicates()
        self._op = ParallelCSR(self.matrix)
        self.n_spheres = n

    def __call__(self, velocity, lo_velocity=None, hi_velocity=None):
        """Pore volume rates [m³/s] for sphere velocities ``(n_spheres, 3)`` [m/s]
        and box-corner velocities (default 0)."""
        v = real_array(velocity, "velocity", finite=False)
        if v.shape != (self.n_spheres, 3):
            raise ValueError(f"velocity must have shape ({self.n_spheres}, 3), got {v.shape}")
        rate = self._op @ v.reshape(-1)
        for c, corner in enumerate((lo_velocity, hi_velocity)):
            if corner is not None:
                u = real_array(corner, "box corner velocity", finite=False)
                if u.shape != (3,):
                    raise ValueError(f"box corner velocity must have 3 components, got {u.shape}")
                if u.any():                             # a fixed wall adds exactly 0
                    rate += self.box_gradient[c] @ u
        return rate


class TransientSolver(FactorRecord, BoundaryConditions):
    r"""Backward-Euler compressible pressure solver on a frozen pore network.

    Parameters
    ----------
    network : PoreNetwork
    bulk_modulus : float
        Fluid bulk modulus :math:`K_f` [Pa], > 0 (water: 2.2e9).
    pressure : float or array_like or callable, optional
        Initial pore pressures [Pa] (YADE's ``pZero``; default 0): one for all pores,
        one per pore (n_pores,), or a callable of positions (m, 3) [m] evaluated at
        the pore barycentres (:func:`flow.probes.pore_values`).

    Notes
    -----
    Set boundary conditions with :meth:`set_face_pressure`,
    :meth:`set_face_flux`, :meth:`set_pore_pressure` (the conventions of
    :class:`~flow.solver.StokesSolver`; no-flow by default), then call
    :meth:`step` with the pore volume rates of the step. Preconditions of
    :meth:`step`: ``dt > 0`` and finite; ``volume_rate`` of shape (n_pores,).
    Dirichlet pores take their imposed value at the end of the step.

    Attributes
    ----------
    n_refinements : int
        Steps that took the refinement solve (relative residual above
        :data:`REFINE_TOL`).
    timing : dict
        Wall seconds of :meth:`step` so far in ``factor_solve`` (the triangular solves
        with the kept factor, refinements included) and ``residual`` (the residual
        check). Not part of any state.
    """

    def __init__(self, network: PoreNetwork, bulk_modulus, pressure=None):
        bulk_modulus = real_number(bulk_modulus, "bulk_modulus", "Pa", positive=True)
        self.network = network
        self.bulk_modulus = bulk_modulus
        n = network.n_pores
        self.storage = network.void_volume / bulk_modulus
        if np.any(self.storage <= 0.0):
            bad = int(np.flatnonzero(self.storage <= 0.0)[0])
            raise ValueError(f"pore {bad} has void volume {network.void_volume[bad]:.3g} m^3 "
                             "<= 0; the storage matrix would be singular")
        self.pressure = np.zeros(n) if pressure is None else pore_values(pressure, network)
        self.time = 0.0
        self._init_boundary_conditions()
        self.n_factorizations = 0
        self._factor_key = None
        self._factor = None
        self._a_uu = None
        self._a_uk = None
        self._fixed = np.zeros(n, dtype=bool)
        self.n_refinements = 0
        self.timing = dict(factor_solve=0.0, residual=0.0)

    def _dirichlet(self):
        return self._imposed_pressures()

    # -- time stepping ---------------------------------------------------------------------
    def matrix(self, dt):
        r""":math:`\mathsf{C}/\Delta t + \mathsf{L}` [m³/(Pa s)], CSR, shape (n_pores, n_pores)."""
        return (self.network.laplacian() + sp.diags(self.storage / dt)).tocsr()

    def _factorize(self, dt, fixed):
        key = (float(dt), fixed.tobytes())
        if key == self._factor_key:
            return
        zeros = np.zeros(self.network.n_pores)
        self._a_uu, _, self._a_uk = reduce_system(self.matrix(dt), fixed, zeros, zeros)
        self._a_uu_op = ParallelCSR(self._a_uu)
        self._a_uk_op = ParallelCSR(self._a_uk)
        self._free_index = np.flatnonzero(~fixed)
        self._fixed_index = np.flatnonzero(fixed)
        self._storage_dt = self.storage / dt
        self._zero = np.zeros(self.network.n_pores)
        self._lifted = None                       # a_uk @ values[fixed], per Dirichlet values
        centre = self.network.geometry["centre"][self.network.cells]
        self._factor = factorize(self._a_uu, centre[~fixed], ordering="metis")
        self.n_factorizations += 1
        self._factor_key = key
        self._counted(key)

    @staticmethod
    def _key_tree(key):
        return dict(fixed=np.frombuffer(key[1], dtype=bool).copy(), dt=key[0])

    @staticmethod
    def _key_of(tree):
        return (float(tree["dt"]), np.asarray(tree["fixed"], dtype=bool).tobytes())

    def step(self, dt, volume_rate=None, source=None):
        r"""Advance the pressures by one backward-Euler step of ``dt`` [s].

        Parameters
        ----------
        dt : float
            Time step [s], > 0.
        volume_rate : array_like, shape (n_pores,), optional
            :math:`\dot V_i` [m³/s] during the step (:func:`pore_volume_rate`);
            default 0 (a rigid packing).
        source : array_like, shape (n_pores,), optional
            Extra volume source [m³/s] added to :math:`s_i`, e.g. the thermal
            expansion of the pore fluid :math:`\beta_f V_i\, dT_i/dt`
            (``thermal``); default 0.

        Returns
        -------
        ndarray, shape (n_pores,)
            The new pore pressures [Pa] (also ``self.pressure``).
        """
        dt = real_number(dt, "dt", "s", positive=True)
        n = self.network.n_pores
        rate = np.zeros(n) if volume_rate is None else real_array(volume_rate, "volume_rate")
        if rate.shape != (n,):
            raise ValueError(f"volume_rate must have shape ({n},), got {rate.shape}")
        if source is not None:
            extra = real_array(source, "source")
            if extra.shape != (n,):
                raise ValueError(f"source must be finite with shape ({n},), "
                                 f"got shape {extra.shape}")
        for f in range(6):
            if self.face_pressure[f] is not None and self.face_flux[f] is not None:
                raise ValueError(f"face {FACES[f]} has both a pressure and a flux")
        fixed, values = self._dirichlet()
        self._factorize(dt, fixed)
        free = self._free_index
        if self._lifted is None or self._lifted[0] is not values:
            self._lifted = (values, self._a_uk_op @ values[self._fixed_index])
        zero = self._zero
        faces = self._source(fixed) if any(f is not None and f != 0.0 for f in self.face_flux) \
            else zero
        b = np.empty(free.size)
        _free_rhs(self._storage_dt, self.pressure, rate, zero if source is None else extra,
                  faces, free, self._lifted[1], b)
        p = np.empty(n)
        if free.size:
            clock = time.perf_counter
            timing = self.timing
            with single_blas_thread():
                t0 = clock()
                x = self._factor(b)
                t1 = clock()
                r = b - self._a_uu_op @ x
                refine = np.sqrt(r @ r) > REFINE_TOL * np.sqrt(b @ b)
                t2 = clock()
                if refine:
                    x += self._factor(r)               # one step of iterative refinement
                    self.n_refinements += 1
                timing["factor_solve"] += (t1 - t0) + (clock() - t2)
                timing["residual"] += t2 - t1
            _scatter_free(values, free, x, p)
        else:
            p[:] = values
        self._previous = self.pressure
        self._rate = rate
        self._fixed = fixed
        self.pressure = p
        self.time += dt
        return p

    def boundary_inflow(self):
        r"""Fluid entering the network at Dirichlet pores during the last step [m³/s].

        :math:`(\mathsf L p)_i` at imposed-pressure pores (0 elsewhere).
        """
        inflow = self.network.laplacian() @ self.pressure
        return np.where(self._fixed, inflow, 0.0)

    def external_inflow(self):
        r"""Fluid entering the network from outside during the last step, per pore [m³/s].

        :math:`(\mathsf L p)_i` at the imposed-pressure pores (:meth:`boundary_inflow`)
        plus the imposed face fluxes spread over the free pores of their faces
        (:math:`s_i`); 0 elsewhere (the storage term :math:`V_i/K_f\,dp_i/dt` is not
        an exchange with the outside). Before the first :meth:`step` (e.g. a solver
        rebuilt from a saved pressure), the imposed-pressure set of the current
        boundary conditions stands for that of the last step.
        """
        fixed = self._fixed if hasattr(self, "_previous") else self._dirichlet()[0]
        inflow = np.where(fixed, self.network.laplacian() @ self.pressure, 0.0)
        if any(f is not None and f != 0.0 for f in self.face_flux):
            inflow = inflow + self._source(fixed)
        return inflow

    def mean_pressure(self):
        """Void-volume-weighted mean pore pressure [Pa]."""
        v = self.network.void_volume
        return float(v @ self.pressure / v.sum())
