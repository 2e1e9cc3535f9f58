r"""Injection of a viscous fluid into a dry packing (a moving saturation front).

Contract
--------
The pores of a :class:`~flow.network.PoreNetwork` are either *saturated*
(full of the injected, incompressible fluid) or *dry* (the displaced phase,
inviscid, at zero pressure). Each dry pore ``i`` holds a filled volume
:math:`f_i \in [0, V_i)` [m³]; a saturated pore has :math:`f_i = V_i`.
Initially the pores touching the inlet face are saturated, and so are the pores of
an optional initial saturated region (``initial_saturated``: a mask, or a callable of
the pore barycentres, e.g. :func:`flow.probes.pores_in_box` for a box or a
half-space); their content is the initial state, not counted as injected
(``filled_volume`` excludes it). The front starts at the boundary of that set: the
dry pores sharing an open throat with it. A saturated group that no open throat
joins to the inlet, the outlet or a dry pore (sealed by closed throats) holds its
fluid at pressure 0 and takes no part in the flow.
One step of
:meth:`Injection.step`:

1. *Pressure.* On the saturated set :math:`S` the steady mass balance
   :math:`\sum_j g_{ij}(p_i - p_j) = 0` is solved with
   :math:`p = p_{in}` on the inlet pores, :math:`p = 0` on the *front* (dry
   pores sharing an open throat, :math:`g > 0`, with :math:`S`) and, once
   reached, :math:`p = 0` on saturated pores touching the outlet face (an open
   outlet: fluid leaves the box there). Dry pores off the front are not part
   of the system.
2. *Filling.* Each front pore receives its inflow
   :math:`q_i = \sum_{j\in S} g_{ij} p_j` during ``dt``:
   :math:`f_i \leftarrow f_i + q_i\,\Delta t`; saturated outlet pores pass
   their inflow out of the box (``drained_volume``).
3. *Overflow rule.* A pore with :math:`f_i \ge V_i` becomes saturated and
   keeps :math:`V_i`; its excess :math:`e = f_i - V_i` goes to its dry
   neighbours (open throats) in proportion to the throat conductances
   :math:`g_{ij}` (the flux split it would see at equal downstream pressure),
   repeated until no pore overflows. A saturated pore with no dry neighbour
   passes its excess to the whole front in proportion to the front inflows
   :math:`q_i` of the step; if there is no front left, the excess leaves
   through the outlet (``drained_volume``) or, without an outlet, is kept as
   ``overflow_volume`` (it is zero unless the last dry pore fills exactly as
   the inlet flux stops).

The injected volume :math:`\int Q_{in}\,dt` (inlet flux from the solved
pressures) then equals ``filled_volume + drained_volume + overflow_volume``
to solver precision at every step (:meth:`Injection.mass_balance_error`).
The Dirichlet set changes whenever a pore saturates, so the reduced system is
refactorised then (:func:`flow.solver.factorize`: CHOLMOD or SuperLU) and reused
otherwise.

References
----------
.. [1] Yade's ``checkDEM-PFVPressureInjection`` script (idea only): a
   saturation front advancing from an inlet with dry pores at zero pressure.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from coupling.progress import bar as progress_bar

from ._checks import real_number
from .network import PoreNetwork, open_components
from .solver import factorize, reduce_system
from .triangulation import FACES, face_index


def _initial_mask(initial, network) -> np.ndarray:
    """The bool mask (n_pores,) of ``initial_saturated`` (None: no pore)."""
    n = network.n_pores
    if initial is None:
        return np.zeros(n, dtype=bool)
    label = "initial_saturated"
    if callable(initial):
        from .probes import cell_barycentres

        initial = initial(cell_barycentres(network))
        label = "initial_saturated(barycentres)"
    mask = np.asarray(initial)
    if mask.dtype != np.bool_:
        raise TypeError(f"{label} must be a bool mask of the {n} pores, got dtype {mask.dtype}")
    if mask.shape != (n,):
        raise ValueError(f"{label} must have shape ({n},), got {mask.shape}")
    return mask.copy()


class Injection:
    r"""Saturation front of a viscous fluid injected into a dry packing.

    Parameters
    ----------
    network : PoreNetwork
    inlet_face : str or int
        Face (:data:`flow.triangulation.FACES`) held at ``inlet_pressure``.
    inlet_pressure : float
        :math:`p_{in}` [Pa] above the dry-phase pressure (0), >= 0.
    outlet_face : str or int, optional
        Open face at pressure 0 where fluid leaves once the front reaches it;
        not ``inlet_face``. Default: no outlet (the box fills up).
    initial_saturated : array_like of bool or callable, optional
        Pores saturated at the start besides the inlet pores: a bool mask of shape
        (n_pores,), or a callable mapping the pore barycentres (n_pores, 3) [m]
        (:func:`flow.probes.cell_barycentres`) to such a mask, e.g.
        ``lambda x: x[:, 2] < 0.004`` (a half-space); a box:
        ``flow.probes.pores_in_box(network, lo, hi)``. Default: none.

    Attributes
    ----------
    saturated : ndarray of bool, shape (n_pores,)
    filled : ndarray, shape (n_pores,)
        Filled volume :math:`f_i` [m³].
    pressure : ndarray, shape (n_pores,)
        Pressures of the last solve [Pa] (0 off the saturated set).
    injected_volume, drained_volume, overflow_volume : float
        [m³], see the module notes.
    initial_volume : float
        Fluid of the initially saturated pores (inlet pores and ``initial_saturated``) [m³].
    time : float
        [s].
    inlet_flux : float
        :math:`Q_{in}` of the last step [m³/s].
    """

    def __init__(self, network: PoreNetwork, inlet_face, inlet_pressure, outlet_face=None, *,
                 initial_saturated=None):
        self.network = network
        self.inlet_face = face_index(inlet_face, "inlet_face")
        inlet_pressure = real_number(inlet_pressure, "inlet_pressure", "Pa", nonnegative=True)
        self.inlet_pressure = inlet_pressure
        self.outlet_face = None if outlet_face is None else face_index(outlet_face, "outlet_face")
        if self.outlet_face == self.inlet_face:
            raise ValueError(f"outlet_face must differ from inlet_face {FACES[self.inlet_face]}")
        self.inlet = network.boundary[:, self.inlet_face].copy()
        if not self.inlet.any():
            raise ValueError(f"no pore touches the inlet face {FACES[self.inlet_face]}")
        n = network.n_pores
        self.outlet = (np.zeros(n, dtype=bool) if self.outlet_face is None
                       else network.boundary[:, self.outlet_face] & ~self.inlet)
        open_ = network.conductance > 0.0
        self._throats = network.throats[open_]
        self._g = network.conductance[open_]
        self._adjacency = sp.coo_matrix(
            (np.concatenate([self._g, self._g]),
             (np.concatenate(self._throats.T[::-1]), np.concatenate(self._throats.T))),
            shape=(n, n)).tocsr()
        self._lap = network.laplacian()
        self.saturated = self.inlet | _initial_mask(initial_saturated, network)
        self.filled = np.where(self.saturated, network.void_volume, 0.0)
        self.pressure = np.zeros(n)
        self.injected_volume = 0.0
        self.drained_volume = 0.0
        self.overflow_volume = 0.0
        self.initial_volume = float(self.filled.sum())
        self.time = 0.0
        self.inlet_flux = 0.0
        self.n_factorizations = 0
        self._factor_key = None

    # -- state -----------------------------------------------------------------------------
    def front(self):
        """Dry pores sharing an open throat with a saturated pore, bool (n_pores,)."""
        touched = self._adjacency @ self.saturated.astype(np.float64) > 0.0
        return touched & ~self.saturated

    @property
    def filled_volume(self) -> float:
        """Fluid in the box that came through the inlet [m³] (initial inlet pores excluded)."""
        return float(self.filled.sum()) - self.initial_volume

    def outlet_reached(self) -> bool:
        """Whether a saturated pore touches the outlet face (False without an outlet)."""
        return bool(np.any(self.saturated & self.network.boundary[:, self.outlet_face])) \
            if self.outlet_face is not None else False

    def complete(self) -> bool:
        """No dry pore is reachable any more."""
        return not self.front().any()

    def mass_balance_error(self) -> float:
        r"""``|injected - (filled + drained + overflow)| / max(injected, tiny)``."""
        stored = self.filled_volume + self.drained_volume + self.overflow_volume
        return abs(self.injected_volume - stored) / max(self.injected_volume, 1e-300)

    # -- pressure --------------------------------------------------------------------------
    def solve_pressure(self):
        r"""Pressures on the saturated set with the front at 0 [Pa]; returns them.

        Unknowns: saturated pores that are neither inlet nor (saturated) outlet
        pores. Everything else is Dirichlet (inlet :math:`p_{in}`, front,
        saturated outlet and dry pores 0); dry pores off the front have no
        throat to an unknown, so they do not enter the equations.
        """
        unknown = self.saturated & ~self.inlet & ~self.outlet
        fixed = ~unknown
        # a saturated group with no fixed pore through open throats holds p = 0
        comp = open_components(self.network)
        anchored = np.zeros(comp.max() + 1, dtype=bool)
        anchored[comp[fixed]] = True
        unknown &= anchored[comp]
        fixed = ~unknown
        values = np.where(self.inlet, self.inlet_pressure, 0.0)
        key = fixed.tobytes()
        if key != self._factor_key:
            zeros = np.zeros(self.network.n_pores)
            self._a_uu, _, self._a_uk = reduce_system(self._lap, fixed, zeros, zeros)
            if unknown.any():
                centre = self.network.geometry["centre"][self.network.cells]
                self._factor = factorize(self._a_uu, centre[unknown], ordering="geometric")
                self.n_factorizations += 1
            self._factor_key = key
        p = values.copy()
        if unknown.any():
            b = -(self._a_uk @ values[fixed])
            x = self._factor(b)
            x += self._factor(b - self._a_uu @ x)      # iterative refinement
            p[unknown] = x
        self.pressure = p
        return p

    def _inflow(self, p):
        """Net inflow of every pore through throats with a saturated end [m³/s]."""
        i, j = self._throats[:, 0], self._throats[:, 1]
        si, sj = self.saturated[i], self.saturated[j]
        q = self._g * (p[i] - p[j])                  # i -> j
        q = np.where(si | sj, q, 0.0)             # dry-dry throats carry nothing
        n = self.network.n_pores
        return np.bincount(j, q, minlength=n) - np.bincount(i, q, minlength=n)

    # -- time stepping ---------------------------------------------------------------------
    def step(self, dt):
        """Advance the front by ``dt`` [s] (module notes); returns the inlet flux [m³/s]."""
        dt = real_number(dt, "dt", "s", positive=True)
        p = self.solve_pressure()
        inflow = self._inflow(p)
        q_in = float(-inflow[self.inlet].sum())
        front = self.front()
        # p >= 0 on S (maximum principle) and 0 on the front: no back-flow into the front
        q_front = np.where(front, inflow, 0.0)
        self.filled += q_front * dt
        self.drained_volume += float(inflow[self.outlet & self.saturated].sum()) * dt
        self.inlet_flux = q_in
        self.injected_volume += q_in * dt
        self._overflow(np.maximum(q_front, 0.0))
        self.time += dt
        return q_in

    def _overflow(self, weights_front):
        net = self.network
        volume = net.void_volume
        indptr, indices, data = self._adjacency.indptr, self._adjacency.indices, \
            self._adjacency.data
        for _ in range(net.n_pores + 1):
            over = np.flatnonzero(~self.saturated & (self.filled >= volume))
            if over.size == 0:
                return
            for i in over.tolist():
                excess = self.filled[i] - volume[i]
                self.filled[i] = volume[i]
                self.saturated[i] = True
                nb = indices[indptr[i]:indptr[i + 1]]
                g = data[indptr[i]:indptr[i + 1]]
                dry = ~self.saturated[nb]
                if dry.any():
                    w = g[dry]
                    self.filled[nb[dry]] += excess * w / w.sum()
                    continue
                front = self.front()
                w = np.where(front, weights_front, 0.0)
                if w.sum() <= 0.0:
                    w = np.where(front, 1.0, 0.0)
                if w.sum() > 0.0:
                    self.filled += excess * w / w.sum()
                elif self.outlet_face is not None:
                    self.drained_volume += excess
                else:
                    self.overflow_volume += excess
        raise RuntimeError("overflow cascade did not terminate")  # pragma: no cover

    def run(self, n_steps=None, dt=None, *, t_end=None, stop_at_outlet=True, progress=True,
            callback=None):
        """Take ``n_steps`` steps of ``dt`` [s], or step until ``t_end`` [s]; stop earlier
        when the outlet is reached (if ``stop_at_outlet``) or no dry pore is reachable.

        Parameters
        ----------
        n_steps : int, optional
            Number of steps; give exactly one of ``n_steps`` and ``t_end``.
        dt : float
            Time step [s], > 0 (required: the injection has no stability limit).
        t_end : float, optional
            End time [s]; the last step is shortened to end there.
        stop_at_outlet : bool
            Stop once a saturated pore touches the outlet face.
        progress : bool
            Show a progress bar (tqdm, on stderr) over steps or over time where
            :mod:`coupling.progress` allows it (stderr a terminal,
            ``MULTIGRAIN_PROGRESS`` not 0).
        callback : callable(injection), optional
            Called after every step.

        Returns
        -------
        Injection
            ``self``.

        Raises
        ------
        ValueError
            Both or neither of ``n_steps`` and ``t_end``, ``dt`` missing or
            <= 0, ``n_steps`` < 0, a non-finite ``t_end``.
        TypeError
            ``n_steps`` not an int, ``dt`` or ``t_end`` not a real number,
            ``callback`` not callable.
        """
        if (n_steps is None) == (t_end is None):
            raise ValueError(f"give exactly one of n_steps and t_end, got n_steps={n_steps!r}, "
                             f"t_end={t_end!r}")
        if n_steps is not None:
            if isinstance(n_steps, (bool, np.bool_)) or not isinstance(n_steps, (int, np.integer)):
                raise TypeError(f"n_steps must be an int >= 0, got {n_steps!r} "
                                f"({type(n_steps).__name__})")
            if n_steps < 0:
                raise ValueError(f"n_steps must be an int >= 0, got {n_steps!r}")
        if dt is None:
            raise ValueError("dt [s] is required: an injection has no default time step")
        dt = real_number(dt, "dt", "s", positive=True)
        if t_end is not None:
            t_end = real_number(t_end, "t_end", "s")
        if callback is not None and not callable(callback):
            raise TypeError(f"callback must be callable(injection), got {callback!r}")
        bar = progress_bar(int(n_steps) if n_steps is not None else max(t_end - self.time, 0.0), "injection",
                           unit="step" if n_steps is not None else "s", progress=progress)
        done = 0
        try:
            while (done < n_steps if n_steps is not None else self.time < t_end * (1.0 - 1e-12)) \
                    and not self.complete():
                if stop_at_outlet and self.outlet_reached():
                    break
                t_before = self.time
                self.step(dt if n_steps is not None else min(dt, t_end - self.time))
                done += 1
                if callback is not None:
                    callback(self)
                if bar is not None:
                    bar.update(1 if n_steps is not None else self.time - t_before)
        finally:
            if bar is not None:
                bar.close()
        return self
