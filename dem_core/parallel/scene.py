"""The DEM scene on several MPI ranks: :func:`distribute` and :class:`DistributedScene`.

Contract
--------
Every rank builds the same serial :class:`~dem_core.scene.Scene` (the same script
runs serially or under ``mpiexec``) and calls :func:`distribute`; on one rank it
returns the scene itself, on several a :class:`DistributedScene`. Space is cut
into one box per rank (:class:`~dem_core.parallel.partition.Partition`); a rank
*owns* the spheres whose centre lies in its box at the last candidate-list
rebuild and holds *ghost* copies of the spheres of other ranks within the
interaction range of its box. Its :attr:`DistributedScene.local` is an ordinary
serial scene of owned and ghost spheres in ascending global id, so the pairs keep
the serial orientation ``i < j`` and every sphere sums its forces in the serial
order.

One step (:meth:`DistributedScene.step`)::

    if any rank asks for a candidate-list rebuild (collective):
        Verlet distance of the next list (the serial rule, on reduced counts)
        owners by Partition.locate; re-partition if max/mean - 1 > rebalance
        migrate the owned spheres with their contact, wall-, facet-contact and bond rows
        ghosts: Partition.neighbours(x, r + r_max + verlet_distance), bonded partners
        local rebuild (history carried by global ids); drop ghost-ghost, ghost-wall
        and ghost-facet candidates
    one kernel step of the local scene (owned-ghost pairs and bonds on both ranks)
    ghosts' position, velocity, angular velocity, orientation, force, torque <- owners
    one allgather: wall, facet and mesh forces, the largest owned displacement, bonds broken

Every rank then sees the serial values of the clock, the wall forces and the
rebuild decision; measures (:meth:`~DistributedScene.energy`,
:meth:`~DistributedScene.stress`, ...) are collective calls that return the
serial value on every rank (sums over ranks in rank order, so the value is the
same bit for bit on every rank and equal to the serial one to round-off).
With one Numba thread per rank the trajectories equal the serial run's (one
thread) bit for bit: the kernels see, for each owned sphere, the serial pairs in
the serial order.

The energy terms of a pair or bond held by two ranks are counted by the owner of its
first sphere (the other rank evaluates them once more on copies before the step and
takes them off), and a ghost's leapfrog terms by its owner.

Carried across ranks: spheres, planar walls and boxes, facet meshes (known to every rank),
bonds, sliding and rolling contact history, energy tracking,
:class:`~dem_core.timestep.StiffnessTimeStep` (the smallest estimate of all ranks). Not
carried (:func:`distribute` raises NotImplementedError on every rank): clumps, capillary
bridges, periodic cells, other time steppers, callbacks registered on the serial scene.
Measures and :meth:`DistributedScene.gather` are collective: every rank calls them (a
callback runs on every rank).
"""
from __future__ import annotations

import logging
import math
from dataclasses import fields
from typing import Callable

import numpy as np

from coupling._jit import JIT, njit
from coupling.exchange import Exchange
from coupling.progress import bar as _progress_bar

from .. import _checks as chk
from .. import materials as mat
from ..bonds import BondState
from ..kernels import forces, neighbors
from ..kernels.cohesion import bond_forces
from ..scene import _ENERGY_KEYS, _PARTICLE_FIELDS, NonFiniteStateError, Scene, _check_radius, \
    _check_temperature
from ..state import ContactState, ParticleState
from ._mpi import require_mpi, world
from .partition import Partition, rcb_partition

__all__ = ["DistributedScene", "distribute"]

logger = logging.getLogger("dem_core.parallel")

#: the per-sphere arrays a migrating sphere carries (every ParticleState field)
PARTICLE_NAMES = tuple(f.name for f in fields(ParticleState))
#: the per-bond arrays a migrating bond carries
BOND_NAMES = tuple(f.name for f in fields(BondState))
#: what a ghost gets from its owner after every step, and the float64 columns of each
GHOST_FIELDS = (("position", 3), ("velocity", 3), ("angular_velocity", 3), ("orientation", 4),
                ("force", 3), ("torque", 3))
_GHOST_WIDTH = sum(w for _, w in GHOST_FIELDS)
#: the per-candidate arrays of the sphere-facet candidates (FacetState), rows of owned spheres
FACET_CANDIDATE_NAMES = ("particle", "index", "shear", "rolling", "contact_force", "point", "dist", "region")
_TAG_GHOST = 71


@njit(**JIT)
def largest_displacement2(position, reference, rows):
    """Largest squared displacement [m^2] of the spheres `rows` from `reference` (the leapfrog's
    sum ``dx*dx + dy*dy + dz*dz``), ``inf`` if one is NaN."""
    dmax = 0.0
    for k in range(rows.shape[0]):
        i = rows[k]
        dx = position[i, 0] - reference[i, 0]
        dy = position[i, 1] - reference[i, 1]
        dz = position[i, 2] - reference[i, 2]
        dd = dx * dx + dy * dy + dz * dz
        if dd > dmax:
            dmax = dd
        elif dd != dd:
            dmax = math.inf
    return dmax


def distribute(scene: Scene, comm=None, *, partition: Partition | None = None, grid=None,
               rebalance: float | None = 0.25):
    """The scene on the ranks of `comm`: `scene` itself on one rank, else a :class:`DistributedScene`.

    Every rank passes the same scene (built by the same script); the ranks check that
    they agree (sphere count and a checksum of positions and radii).

    Parameters
    ----------
    scene : Scene
        The serial scene, the same on every rank.
    comm : communicator, optional
        Default :func:`~dem_core.parallel.world` (``MPI.COMM_WORLD``, or a one-rank
        communicator without mpi4py).
    partition : Partition, optional
        The cut of space into one box per rank; default
        :func:`~dem_core.parallel.rcb_partition` of the sphere centres.
    grid : tuple of 3 int, optional
        ``(gx, gy, gz)``: a regular grid of boxes instead of bisection
        (``gx * gy * gz`` must be the number of ranks).
    rebalance : float or None
        Re-partition (recursive bisection of the current centres) at a candidate-list
        rebuild when the owned counts' imbalance ``max / mean - 1`` [-] exceeds it,
        >= 0; None: never. Logged (``dem_core.parallel`` logger, INFO) with the
        counts before and after.

    Returns
    -------
    Scene or DistributedScene

    Raises
    ------
    TypeError
        `scene` is not a :class:`~dem_core.scene.Scene`, `partition` not a Partition.
    ValueError
        The ranks built different scenes, fewer spheres than ranks, a partition of
        another number of parts, a bad `grid` or `rebalance`.
    NotImplementedError
        The scene uses a feature not carried across ranks (clumps, capillary
        bridges, a periodic cell, a time stepper other than
        :class:`~dem_core.timestep.StiffnessTimeStep`, callbacks).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a dem_core.Scene, got {type(scene).__name__}")
    comm = world(comm)
    if comm.Get_size() == 1:
        return scene
    return DistributedScene(scene, comm, partition=partition, grid=grid, rebalance=rebalance)


def _refuse_unsupported(scene: Scene) -> None:
    """NotImplementedError naming the features of `scene` that are not carried across ranks."""
    from ..cell import PeriodicScene

    found = []
    if isinstance(scene, PeriodicScene):
        found.append("a periodic cell (PeriodicScene)")
    if scene.clumps.n:
        found.append(f"clumps ({scene.clumps.n})")
    if scene._capillary_parameters:
        found.append("capillary bridges")
    from ..timestep import StiffnessTimeStep

    if scene.time_stepper is not None and not isinstance(scene.time_stepper, StiffnessTimeStep):
        found.append(f"the time stepper {scene.time_stepper!r} (StiffnessTimeStep is carried)")
    if scene._callbacks:
        found.append(f"callbacks on the serial scene ({len(scene._callbacks)}; add them with "
                     "DistributedScene.add_callback)")
    if found:
        raise NotImplementedError("distribute: not carried across MPI ranks yet: " + ", ".join(found)
                                  + "; run this scene serially (one rank)")


def _take(arrays: dict, rows) -> dict:
    """Rows `rows` of every array of `arrays` (C-contiguous copies)."""
    return {k: np.ascontiguousarray(v[rows]) for k, v in arrays.items()}


def _concat(parts: list[dict], names, template: dict) -> dict:
    """Concatenate the dicts of arrays `parts` per name (the dtype and trailing shape of `template`)."""
    out = {}
    for k in names:
        chunks = [p[k] for p in parts if k in p and p[k].shape[0]]
        ref = template[k]
        out[k] = (np.ascontiguousarray(np.concatenate(chunks), dtype=ref.dtype) if chunks
                  else np.zeros((0,) + ref.shape[1:], ref.dtype))
    return out


class DistributedScene:
    """A scene split over the ranks of an MPI communicator (made by :func:`distribute`).

    Every method is collective (every rank calls it, in the same order), except the
    attributes below, which each rank reads locally. Names follow
    :class:`~dem_core.scene.Scene`; every value returned is the serial value, the same
    on every rank.

    Attributes
    ----------
    comm : communicator
    rank, size : int
    partition : Partition
        The current boxes (replaced at a re-partition).
    local : Scene
        This rank's scene: owned and ghost spheres in ascending global id.
    owned : ndarray, shape (n_local,), bool
        The spheres of :attr:`local` this rank owns.
    global_id : ndarray, shape (n_local,), int64
        The serial index of each sphere of :attr:`local`.
    rebalance : float or None
        See :func:`distribute`.
    """

    def __init__(self, scene: Scene, comm, *, partition=None, grid=None, rebalance=0.25):
        self.comm = comm
        self.rank = comm.Get_rank()
        self.size = comm.Get_size()
        # every check raises on every rank when it fails on one (no rank left at a collective)
        self.rebalance = self._collective(self._check_arguments, scene, partition, rebalance)
        self._check_agreement(scene)
        ps = scene.particles
        n = ps.n
        if partition is None:
            partition = self._collective(lambda: rcb_partition(ps.position, self.size, grid=grid))
        self.partition = partition
        self._stepper = scene.time_stepper
        self.n = n
        self._r_max = float(ps.radius.max())
        self._r_min = float(ps.radius.min())
        self._auto = bool(scene._verlet_rule["auto"])
        self._rebuild_step = float(scene._verlet_rule["rebuild_step"])
        self._margin_value = scene.verlet_distance
        self._callbacks: list[tuple[int, Callable]] = []
        self._critical: float | None = None
        self._stats = {"migrations": 0, "rebalances": 0, "rebuilds": 0}
        self._bond_archive = {k: v[:0].copy() for k, v in scene.bonds.arrays().items()}
        self._bond_archive_gid = np.zeros(0, np.int64)
        self.name = scene.name
        self._build_from_serial(scene)
        self.exchange = self._new_exchange()

    # ------------------------------------------------------------------ set-up
    @property
    def _mpi(self):
        """The mpi4py.MPI module."""
        return require_mpi()

    def _check_arguments(self, scene, partition, rebalance):
        """The checks of :func:`distribute`'s arguments; returns ``rebalance``."""
        _refuse_unsupported(scene)
        if rebalance is not None:
            rebalance = chk.real_scalar("rebalance", rebalance, lo=0.0)
        if partition is not None:
            if not isinstance(partition, Partition):
                raise TypeError(f"partition must be a dem_core.parallel.Partition, got "
                                f"{type(partition).__name__}")
            if partition.n_parts != self.size:
                raise ValueError(f"partition has {partition.n_parts} parts, but the communicator has "
                                 f"{self.size} ranks")
        return rebalance

    def _check_agreement(self, scene: Scene) -> None:
        """ValueError on every rank if the ranks built different scenes."""
        ps = scene.particles
        weights = np.array([1.0, math.pi, math.e])
        mine = (ps.n, float(np.sum(ps.position @ weights)) if ps.n else 0.0,
                float(np.sum(ps.radius)), scene.walls.n, scene.bonds.n)
        every = self.comm.allgather(mine)
        for r, theirs in enumerate(every):
            if theirs != every[0]:
                raise ValueError(
                    f"distribute: the ranks built different scenes: rank 0 has (spheres, position "
                    f"checksum, radius sum, walls, bonds) = {every[0]}, rank {r} has {theirs}; every rank "
                    f"must build the same scene (same script, same seeds)")

    def _build_from_serial(self, scene: Scene) -> None:
        """This rank's local scene from the full serial scene (which every rank holds)."""
        ps, part = scene.particles, self.partition
        n, rank = ps.n, self.rank
        owner = part.locate(ps.position)
        lists_ok = (not scene._need_rebuild and scene._reference.shape[0] == n
                    and scene.verlet_distance is not None)
        # the serial list's pairs may have closed in by up to a margin since it was built (each sphere
        # moved less than half of it): ghosts within r + r_max + 2 margin hold all of them
        margin = scene.verlet_distance if scene.verlet_distance is not None else \
            neighbors.VERLET_INITIAL * self._r_min
        ghost_p, ghost_q = self._ghost_targets(ps.position, ps.radius, owner, np.arange(n),
                                               scene.bonds.bond_i[scene.bonds.state == 0].astype(np.int64),
                                               scene.bonds.bond_j[scene.bonds.state == 0].astype(np.int64),
                                               2.0 * margin)
        mine = np.flatnonzero(owner == rank)
        ghosts = np.unique(ghost_p[ghost_q == rank])
        ids = np.union1d(mine, ghosts).astype(np.int64)
        tree = scene.save_state()
        local_of = np.full(n, -1, np.int64)
        local_of[ids] = np.arange(ids.size)
        owned = owner[ids] == rank
        tree["particles"] = _take(tree["particles"], ids)
        cs = tree["contacts"]
        pi, pj = cs["pair_i"].astype(np.int64), cs["pair_j"].astype(np.int64)
        keep = (local_of[pi] >= 0) & (local_of[pj] >= 0)
        keep[keep] &= owned[local_of[pi[keep]]] | owned[local_of[pj[keep]]]
        wp = cs["wall_particle"].astype(np.int64)
        wkeep = local_of[wp] >= 0
        wkeep[wkeep] &= owned[local_of[wp[wkeep]]]
        pair_rows = {k: cs[k] for k in ("pair_i", "pair_j", "shear", "pair_force")}
        wall_rows = {k: cs[k] for k in ("wall_particle", "wall_index", "wall_shear", "wall_force")}
        new = _take(pair_rows, keep)
        new.update(_take(wall_rows, wkeep))
        for key, rows, sel in (("rolling", pi.size, keep), ("wall_rolling", wp.size, wkeep)):
            new[key] = np.ascontiguousarray(cs[key][sel]) if cs[key].shape[0] == rows and rows else \
                np.zeros((0, 3))
        new["pair_i"] = local_of[new["pair_i"]].astype(np.int32)
        new["pair_j"] = local_of[new["pair_j"]].astype(np.int32)
        new["wall_particle"] = local_of[new["wall_particle"]].astype(np.int32)
        tree["contacts"] = new
        bs = tree["bonds"]
        bi, bj = bs["bond_i"].astype(np.int64), bs["bond_j"].astype(np.int64)
        intact = bs["state"] == 0
        both = (local_of[bi] >= 0) & (local_of[bj] >= 0)
        mine_b = np.zeros(bi.size, bool)
        mine_b[both] = owned[local_of[bi[both]]] | owned[local_of[bj[both]]]
        local_b = intact & mine_b
        # broken bonds: kept aside on the rank that owns their first sphere
        archive = ~intact & (owner[bi] == rank) if bi.size else np.zeros(0, bool)
        self._bond_archive = _take(bs, archive)
        self._bond_archive["bond_i"] = bi[archive].astype(np.int32)
        self._bond_archive["bond_j"] = bj[archive].astype(np.int32)
        self._bond_archive_gid = np.flatnonzero(archive).astype(np.int64)
        lb = _take(bs, local_b)
        lb["bond_i"] = local_of[bi[local_b]].astype(np.int32)
        lb["bond_j"] = local_of[bj[local_b]].astype(np.int32)
        tree["bonds"] = lb
        self._bond_gid = np.flatnonzero(local_b).astype(np.int64)
        fs = tree["facets"]
        fp = fs["particle"].astype(np.int64)
        fkeep = local_of[fp] >= 0
        fkeep[fkeep] &= owned[local_of[fp[fkeep]]]
        for key in FACET_CANDIDATE_NAMES:
            if fs[key].shape[0] == fp.size:
                fs[key] = np.ascontiguousarray(fs[key][fkeep])
        fs["particle"] = local_of[fs["particle"].astype(np.int64)].astype(np.int32)
        # the last list's references and rows: the next rebuild's Verlet distance is chosen from them
        tree["reference"] = np.ascontiguousarray(tree["reference"][ids]) if tree["reference"].shape[0] == n \
            else np.zeros((0, 3))
        tree["pair_start"] = neighbors.row_starts(new["pair_i"], ids.size)
        tree["wall_start"] = neighbors.row_starts(new["wall_particle"], ids.size)
        tree["need_rebuild"] = not lists_ok
        if rank != 0:   # the energy accumulated so far is counted once, on rank 0
            tree["energy"] = dict.fromkeys(tree["energy"], 0.0)
        local = Scene()
        local.load_state(tree)
        local.parallel_threshold = scene.parallel_threshold
        local._verlet_rule = {"auto": 0.0, "rebuild_step": -1.0}   # the margin is chosen here, globally
        local._need_rebuild = False
        self.local = local
        self.global_id = ids
        self.owned = owned
        self._owner_of_local = owner[ids].astype(np.int32)
        self._need_rebuild = not lists_ok
        mine_p = owner[ghost_p] == rank
        self._send_plan = {int(q): local_of[ghost_p[mine_p & (ghost_q == q)]]
                           for q in np.unique(ghost_q[mine_p]).tolist()}
        self._plan_ghost_exchange()
        self._stats["counts"] = part.counts(owner)

    def _ghost_targets(self, position, radius, owner, gid, bond_i, bond_j, margin):
        """``(p, q)``: sphere rows `p` (of `position`) that must be ghosts on rank `q`.

        A sphere is a ghost on every other rank whose box lies within
        ``r + r_max + margin`` of its centre (a candidate pair there), and on the rank
        of each bonded partner (`bond_i`, `bond_j`: rows of intact bonds, -1: not here).
        """
        reach = radius + self._r_max + margin
        ptr, parts = self.partition.neighbours(position, reach)
        p = np.repeat(np.arange(position.shape[0]), np.diff(ptr))
        q = parts.astype(np.int64)
        if bond_i.size:
            ok = (bond_i >= 0) & (bond_j >= 0)
            bi, bj = bond_i[ok], bond_j[ok]
            cross = owner[bi] != owner[bj]
            p = np.concatenate([p, bi[cross], bj[cross]])
            q = np.concatenate([q, owner[bj[cross]], owner[bi[cross]]])
        if p.size:
            key = np.unique(p * self.size + q)
            p, q = key // self.size, key % self.size
        return p, q

    def _plan_ghost_exchange(self) -> None:
        """The per-step send and receive lists (local rows, ascending global id) of each neighbour."""
        self._owned_rows = np.flatnonzero(self.owned)
        self._recv = []
        ghost = np.flatnonzero(~self.owned)
        for q in np.unique(self._owner_of_local[ghost]).tolist():
            self._recv.append((int(q), ghost[self._owner_of_local[ghost] == q]))
        self._send = [(q, idx) for q, idx in getattr(self, "_send_plan", {}).items()]

    # ---------------------------------------------------------------- attributes
    @property
    def n_owned(self) -> int:
        """Spheres this rank owns."""
        return int(self.owned.sum())

    @property
    def n_ghost(self) -> int:
        """Ghost spheres this rank holds."""
        return int(self.owned.size - self.owned.sum())

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.local.time

    @property
    def step_count(self) -> int:
        """Steps done."""
        return self.local.step_count

    @property
    def rebuild_count(self) -> int:
        """Candidate-list rebuilds done (as the serial scene counts them)."""
        return self.local.rebuild_count

    @property
    def dt(self) -> float | None:
        """The time step [s] :meth:`step` uses when given none (None: from :meth:`critical_dt`)."""
        return self.local.dt

    @dt.setter
    def dt(self, value) -> None:
        self.local.dt = None if value is None else chk.real_scalar("dt", value, lo=0.0, lo_open=True, unit="s")

    @property
    def materials(self):
        """The materials (as the serial scene's)."""
        return self.local.materials

    @property
    def walls(self):
        """The walls, known to every rank; ``walls.force`` is the force of all ranks' spheres [N]."""
        return self.local.walls

    @property
    def facets(self):
        """The facets (none: facets are not carried across ranks)."""
        return self.local.facets

    @property
    def gravity(self) -> np.ndarray:
        """Gravitational acceleration [m/s^2]."""
        return self.local.gravity

    @property
    def track_energy(self) -> bool:
        """Whether the energy terms are tracked."""
        return self.local.track_energy

    @property
    def verlet_distance(self) -> float | None:
        """Verlet distance [m] of the current candidate lists (None before the first)."""
        return self._margin_value

    @property
    def boxes(self):
        """Wall ids of each box."""
        return self.local.boxes

    def box_bounds(self, box: int = 0):
        """Current ``(lo, hi)`` of box ``box`` [m]."""
        return self.local.box_bounds(box)

    def set_wall_velocity(self, wall: int, velocity) -> None:
        """Prescribe the translation velocity [m/s] of a wall (on every rank)."""
        self.local.set_wall_velocity(wall, velocity)

    @property
    def stats(self) -> dict:
        """Decomposition figures (collective): ``ghost_fraction`` (ghosts of all ranks / spheres
        [-]), ``bytes_sent_per_step`` (all ranks, the ghost update and the per-step allgather
        [B]), ``imbalance`` (owned counts' max / mean - 1 [-]), ``counts`` (owned spheres per
        rank), ``migrations`` (spheres that changed rank), ``rebalances``, ``rebuilds``
        (global candidate-list rebuilds since :func:`distribute`)."""
        mine = (self.n_owned, self.n_ghost, sum(idx.size for _, idx in self._send))
        every = self.comm.allgather(mine)
        counts = np.array([e[0] for e in every], np.int64)
        ghosts = sum(e[1] for e in every)
        sent = sum(e[2] for e in every) * _GHOST_WIDTH * 8 + self.size * (self.size - 1) * \
            self._reduction_width() * 8
        return {"ghost_fraction": ghosts / self.n, "bytes_sent_per_step": int(sent),
                "imbalance": Partition.imbalance(counts), "counts": counts,
                "migrations": self._stats["migrations"], "rebalances": self._stats["rebalances"],
                "rebuilds": self._stats["rebuilds"]}

    def __repr__(self) -> str:
        return (f"DistributedScene(rank={self.rank}/{self.size}, n_particles={self.n}, "
                f"n_owned={self.n_owned}, n_ghost={self.n_ghost}, time={self.time:.6g} s, "
                f"step={self.step_count})")

    # ------------------------------------------------------------- collectives
    def _allgather_array(self, values) -> np.ndarray:
        """``(size, k)`` float64: every rank's `values` (k,), in rank order."""
        send = np.ascontiguousarray(values, dtype=np.float64).ravel()
        recv = np.empty((self.size, send.size))
        self.comm.Allgather(send, recv)
        return recv

    def _sum(self, values) -> np.ndarray:
        """The sum over ranks of `values` (float64), in rank order (the same bits on every rank)."""
        every = self._allgather_array(values)
        out = every[0].copy()
        for r in range(1, self.size):
            out += every[r]
        return out.reshape(np.shape(values))

    def _collective(self, func, *args):
        """``func(*args)`` on every rank; if it raised on any rank, raise on every rank
        (the error of the lowest failing rank: its own error there, the same type with
        its message elsewhere), so that no rank waits at the next collective."""
        try:
            result, error = func(*args), None
        except Exception as exc:   # noqa: BLE001 - re-raised on every rank below
            result, error = None, exc
        every = self.comm.allgather(None if error is None else (type(error), str(error)))
        for r, item in enumerate(every):
            if item is not None:
                if error is not None and r == self.rank:
                    raise error
                kind, message = item
                try:
                    exc = kind(f"on rank {r}: {message}")
                except Exception:   # noqa: BLE001 - an exception type with another signature
                    exc = RuntimeError(f"on rank {r}: {kind.__name__}: {message}")
                raise exc
        return result

    # ----------------------------------------------------------------- stepping
    def _min(self, value: float) -> float:
        """The smallest `value` of all ranks."""
        return float(self._allgather_array([value]).min())

    def _law_critical_dt(self) -> float:
        """The contact laws' critical step [s] of all spheres (and bonds'), cached."""
        if self._critical is None or self.local._critical_dt is None:
            self._critical = self._min(self.local._law_critical_dt())
        return self._critical

    def critical_dt(self) -> float:
        """Critical time step [s] of the whole scene (the serial estimate; with a
        :class:`~dem_core.timestep.StiffnessTimeStep`, its estimate from all contacts)."""
        if self._stepper is not None:
            return self._stepper_evaluate()[0]
        return self._law_critical_dt()

    def _stepper_key(self) -> tuple:
        """The state a time-stepper evaluation belongs to (as ``StiffnessTimeStep._key``)."""
        return (self.step_count, self.time, self.local._writes, self.rebuild_count)

    def _stepper_evaluate(self) -> tuple[float, bool]:
        """:meth:`StiffnessTimeStep._evaluate` of the whole scene: ``(critical, from_contacts)``,
        cached per state. A ghost sees only some of its contacts, so its estimate is never the
        smallest; the smallest over ranks is the serial one."""
        from ..timestep import stiffness_critical_dt

        key = self._stepper_key()
        cached = self.__dict__.get("_stepper_cache")
        if cached is not None and cached[0] == key:
            return cached[1]
        self._ensure_lists()      # as the serial estimate, which rebuilds the lists if due
        crit = self._min(stiffness_critical_dt(self.local))
        contacts = math.isfinite(crit)
        if contacts:
            crit = min(crit, self._min(self.local._extensions_critical_dt()))
        else:
            crit = self._law_critical_dt()
        self._stepper_cache = (key, (crit, contacts))
        return crit, contacts

    def _default_dt(self) -> float:
        local = self.local
        if self._stepper is not None:    # StiffnessTimeStep.time_step of the whole scene
            st = self._stepper
            if local.dt is not None and self.step_count % st.interval != 0 \
                    and local.dt <= self._stepper_evaluate()[0]:
                return local.dt
            key = self._stepper_key()
            if local.dt is not None and self.__dict__.get("_stepper_chosen") == key:
                return local.dt
            crit, contacts = self._stepper_evaluate()
            if contacts:
                dt = st.safety * crit
                if local.dt is not None:
                    dt = min(dt, st.max_growth * local.dt)
            else:
                used, _ = mat.scene_laws(local.materials)
                dt = min((law.dt_fraction for law in used), default=0.5) * crit
            local.dt = dt
            self._stepper_chosen = key
            return dt
        if local.dt is not None:
            return local.dt
        used, _ = mat.scene_laws(local.materials)
        return min((law.dt_fraction for law in used), default=0.5) * self.critical_dt()

    def max_dt(self) -> float:
        """Largest step [s] a coupling manager may take (as :meth:`Scene.max_dt`)."""
        return self._default_dt()

    def _step_dt(self, dt) -> float:
        if dt is None:
            dt = self._default_dt()
        dt = chk.real_scalar("dt", dt, lo=0.0, lo_open=True, unit="s")
        crit = self.critical_dt()
        if dt > crit:
            raise ValueError(f"dt = {dt:.4g} s is above the critical time step {crit:.4g} s")
        return dt

    def add_callback(self, func: Callable[["DistributedScene"], None], every: int = 1) -> None:
        """Call ``func(dscene)`` on every rank after every ``every``-th step."""
        if not callable(func):
            raise TypeError(f"callback must be callable, got {func!r}")
        self._callbacks.append((chk.integer("every", every, lo=1), func))

    def _after_step(self) -> None:
        for every, func in self._callbacks:
            if self.step_count % every == 0:
                func(self)
                self.local._external_dirty = True

    def step(self, dt: float | None = None) -> None:
        """Advance by one time step ``dt`` [s] (default: :attr:`dt`, else the serial default).

        Raises
        ------
        ValueError
            ``dt`` not positive or above :meth:`critical_dt`.
        NonFiniteStateError
            The state became non-finite (on every rank).
        """
        dt = self._step_dt(dt)
        self._one_step(dt)
        self._after_step()

    def advance(self, n_steps: int, dt: float) -> None:
        """``n_steps`` steps of ``dt`` [s] (for a coupling manager's sub-steps)."""
        self.run(n_steps, dt, progress=False)

    def run(self, n_steps: int | None = None, dt: float | None = None, *, t_end: float | None = None,
            progress: bool = True) -> None:
        """Run ``n_steps`` steps of ``dt`` [s], or steps until the first step end >= ``t_end`` [s]
        (as :meth:`Scene.run`; the progress bar is shown by rank 0)."""
        if (n_steps is None) == (t_end is None):
            raise ValueError(f"give exactly one of n_steps and t_end, got n_steps={n_steps!r}, "
                             f"t_end={t_end!r}")
        if n_steps is not None:
            n_steps = chk.integer("n_steps", n_steps, lo=0)
        else:
            t_end = chk.real_scalar("t_end", t_end, unit="s")
        progress = chk.flag("progress", progress)
        adaptive = dt is None and self._stepper is not None
        dt = self._step_dt(dt)
        if n_steps is None:
            n_steps = max(0, math.ceil((t_end - self.time) / dt - 1e-9))
        until_time = adaptive and t_end is not None
        bar = None
        if n_steps >= 100 and not until_time:
            bar = _progress_bar(n_steps, progress=progress and self.rank == 0)
        # the serial run evaluates its time stepper at the start of each chunk of steps: at the
        # first step, at multiples of the interval and of the callbacks' periods, and every
        # n_steps // 100 steps when it shows a progress bar
        from coupling.progress import enabled

        chunk = 0
        if adaptive and n_steps >= 100 and not until_time and max(self.comm.allgather(enabled(progress))):
            chunk = max(1, n_steps // 100)
        done = 0
        try:
            while True:             # chunks of steps as the serial run's (time-stepper evaluations)
                if adaptive:
                    dt = self._step_dt(None)
                if until_time:
                    if self.time >= t_end - 1e-9 * dt:
                        break
                    k = max(1, math.ceil((t_end - self.time) / dt - 1e-9))
                else:
                    k = n_steps - done
                    if k <= 0:
                        break
                if adaptive:
                    k = min(k, self._stepper.interval - self.step_count % self._stepper.interval)
                for every, _ in self._callbacks:
                    k = min(k, every - self.step_count % every)
                if chunk:
                    k = min(k, chunk)
                for _ in range(k):
                    self._one_step(dt)
                    self._after_step()
                done += k
                if bar is not None:
                    bar.update(k)
        finally:
            if bar is not None:
                bar.close()

    def _one_step(self, dt: float) -> None:
        """One kernel step of the local scene, the ghost update and the step's reduction."""
        if self._need_rebuild:
            self._rebuild()
        local = self.local
        ps = local.particles
        if self.__dict__.get("_kernel_settings") is None:    # fixed for a scene (its materials)
            use_rolling = bool(np.any(local._table[..., mat.C_ROLL_K] > 0))
            predict = local._has_dashpots()
            self._kernel_settings = (local._law_kernels(), use_rolling, predict,
                                     local._fast_path(use_rolling, predict))
        laws, use_rolling, predict, fast = self._kernel_settings
        energy = local.track_energy
        # the kernel accumulates the contact energy terms unless on the fast path (Scene._fold_energy)
        duplicate = self._duplicate_energy(laws, use_rolling, predict, dt) if energy or not fast else None
        if energy:
            ghost = np.flatnonzero(~self.owned)
            before = (ps.velocity[ghost].copy(), ps.angular_velocity[ghost].copy(), ps.position[ghost].copy())
        from coupling._jit import get_num_threads, set_num_threads
        global_threads = get_num_threads()
        threads = local.threads()
        if threads != global_threads:
            set_num_threads(threads)
        try:
            clock = np.array([local.time, float(local.step_count)])
            _, again, broken = local._advance_kernel(laws, 1, dt, clock, use_rolling, predict, fast)
        finally:
            if threads != global_threads:
                set_num_threads(global_threads)
        local.time = float(clock[0])
        local.step_count = int(clock[1])
        if duplicate is not None:
            local._bufs["ec"][0, :] -= duplicate
        if energy:
            self._correct_energy(ghost, before, dt)
        owned = self.owned
        disp2 = float(largest_displacement2(ps.position, local._reference, self._owned_rows))
        bad = 0.0
        if again and not (math.isfinite(disp2) and np.isfinite(ps.velocity[owned]).all()
                          and np.isfinite(ps.angular_velocity[owned]).all()):
            bad = 1.0
        if not math.isfinite(disp2):
            disp2 = math.inf
        ws, fs = local.walls, local.facets
        reduced = (ws.force, fs.force, fs.mesh_force, fs.mesh_torque)
        vec = np.concatenate([[disp2, float(broken), bad]] + [a.ravel() for a in reduced])
        every = np.empty((self.size, vec.size))
        # one round of messages per step: the reduction travels with the ghost update
        self._update_ghosts(self.comm.Iallgather(vec, every))
        total = every[0, 3:].copy()
        for r in range(1, self.size):
            total += every[r, 3:]
        c = 0
        for a in reduced:     # the serial values: sums over ranks of the owned spheres' forces
            a.ravel()[:] = total[c:c + a.size]
            c += a.size
        if every[:, 2].any():
            self._raise_nonfinite(every[:, 2])
        dmax = float(every[:, 0].max())
        n_broken = int(every[:, 1].max())
        wdisp = 0.0
        if ws.n:
            dn = ws.point - local._wall_reference
            wdisp = float(np.max(np.abs(dn[:, 0] * ws.normal[:, 0] + dn[:, 1] * ws.normal[:, 1]
                                        + dn[:, 2] * ws.normal[:, 2])))
        if fs.mesh_center.shape[0]:
            dv = fs.vertices - fs.vertex_reference
            wdisp = max(wdisp, math.sqrt(float(np.max(dv[:, 0] * dv[:, 0] + dv[:, 1] * dv[:, 1]
                                                      + dv[:, 2] * dv[:, 2]))))
        disp = math.sqrt(dmax)
        margin = local.verlet_distance
        if n_broken > 0 or 2.0 * disp > margin or disp + wdisp > margin:
            self._need_rebuild = True
        if n_broken:
            local._critical_dt = None
            self._critical = None
            self.__dict__.pop("_stepper_cache", None)

    def _reduction_width(self) -> int:
        fs = self.local.facets
        return 3 + 3 * self.local.walls.n + 3 * fs.n + 6 * fs.mesh_center.shape[0]

    def _raise_nonfinite(self, flags) -> None:
        ps = self.local.particles
        owned = np.flatnonzero(self.owned)
        if flags[self.rank]:
            for name in ("position", "velocity", "angular_velocity"):
                values = getattr(ps, name)[owned]
                bad = ~np.isfinite(values).all(axis=1)
                if bad.any():
                    k = int(np.argmax(bad))
                    raise NonFiniteStateError(
                        f"{name} of particle {int(self.global_id[owned[k]])} is not finite "
                        f"({values[k].tolist()!r}) at step {self.step_count} (t = {self.time:.6g} s), on "
                        f"rank {self.rank}: the run diverged (time step too large, a non-finite external "
                        f"force or far too large overlaps)")
        ranks = [r for r, f in enumerate(flags) if f]
        raise NonFiniteStateError(f"the state became non-finite on rank(s) {ranks} at step "
                                  f"{self.step_count} (t = {self.time:.6g} s): the run diverged")

    def _update_ghosts(self, *pending) -> None:
        """Ghost rows <- their owners' rows (:data:`GHOST_FIELDS`), point to point; `pending`:
        requests completed with them."""
        ps = self.local.particles
        mpi = self._mpi
        requests, incoming = list(pending), []
        for q, idx in self._recv:
            buf = np.empty((idx.size, _GHOST_WIDTH))
            incoming.append((idx, buf))
            requests.append(self.comm.Irecv(buf, source=q, tag=_TAG_GHOST))
        for q, idx in self._send:
            buf = np.concatenate([getattr(ps, name)[idx] for name, _ in GHOST_FIELDS], axis=1)
            requests.append(self.comm.Isend(buf, dest=q, tag=_TAG_GHOST))
            incoming.append((None, buf))   # keep the send buffer alive until Waitall
        mpi.Request.Waitall(requests)
        for idx, buf in incoming:
            if idx is None:
                continue
            c = 0
            for name, width in GHOST_FIELDS:
                getattr(ps, name)[idx] = buf[:, c:c + width]
                c += width

    # ------------------------------------------------------------------ energy
    def _duplicate_energy(self, laws, use_rolling, predict, dt) -> np.ndarray:
        """Energy terms ``(elastic normal, elastic shear, friction, viscous)`` [J] of the pairs and
        bonds this rank computes but does not count (their first sphere is a ghost here: its owner
        counts them), evaluated on copies before the step."""
        local = self.local
        ps, cs, bs = local.particles, local.contacts, local.bonds
        b = local._buffers()
        nt = b["f"].shape[0]
        out = np.zeros((nt, 4))
        sel = np.flatnonzero(~self.owned[cs.pair_i]) if cs.pair_i.size else np.zeros(0, np.int64)
        fbuf = np.zeros_like(b["f"])
        tbuf = np.zeros_like(b["t"])
        if sel.size:
            pi, pj = np.ascontiguousarray(cs.pair_i[sel]), np.ascontiguousarray(cs.pair_j[sel])
            rolling = cs.rolling[sel].copy() if use_rolling else cs.rolling.copy()
            pred = b.get("predicted", forces.NO_PREDICTED)
            forces.sphere_sphere_forces(laws, ps.position, ps.velocity, ps.angular_velocity, ps.radius, ps.mass,
                                        ps.material, local._table, pi, pj, cs.shear[sel].copy(), rolling,
                                        cs.pair_force[sel].copy(), use_rolling, dt, fbuf, tbuf, out, predict,
                                        ps.force, ps.torque, ps.inertia, ps.blocked, local.gravity, False,
                                        b["scratch"], b["selected"], pred)
        bsel = np.flatnonzero(~self.owned[bs.bond_i]) if bs.n else np.zeros(0, np.int64)
        if bsel.size:
            c = {k: np.ascontiguousarray(v[bsel]).copy() for k, v in bs.arrays().items()}
            bond_forces(ps.position, ps.velocity, ps.angular_velocity, ps.radius, c["bond_i"], c["bond_j"],
                        c["rest"], c["kn"], c["ks"], c["kr"], c["kt"], c["fn_max"], c["fs_max"], c["mb_max"],
                        c["mt_max"], c["friction"], c["fragile"], c["shear"], c["bending"], c["twisting"],
                        c["normal_force"], c["state"], c["break_time"], c["break_position"], local.time, dt,
                        fbuf, tbuf, out)
        return out.sum(axis=0)

    def _correct_energy(self, ghost, before, dt) -> None:
        """Remove from this rank's energy buffers the leapfrog terms of its ghosts (their owners
        count them), recomputed from the state `before` the step as
        :func:`~dem_core.kernels.integrate.leapfrog` computed them."""
        local = self.local
        ei = local._bufs["ei"]
        if ghost.size == 0:
            return
        ps = local.particles
        v0, w0, x0 = before
        m = ps.mass[ghost][:, None]
        inertia = ps.inertia[ghost][:, None]
        blocked = ps.blocked[ghost].astype(np.int64)
        g = local.gravity
        has_external = local._has_external()
        ext = ps.external_force[ghost] if has_external else np.zeros_like(v0)
        ext_t = ps.external_torque[ghost] if has_external else np.zeros_like(v0)
        f = ps.force[ghost] + (ext + m * g)
        t = ps.torque[ghost] + ext_t
        v1, w1 = ps.velocity[ghost], ps.angular_velocity[ghost]
        damping = local.damping

        def damped(force, v, inv):
            if damping <= 0.0:
                return force
            s = force * (v + 0.5 * dt * force * inv)
            return np.where(s == 0.0, force, force * (1.0 - damping * np.copysign(1.0, s)))

        df = damped(f, v0, 1.0 / m)
        dtq = damped(t, w0, 1.0 / inertia)
        mid = 0.5 * (v0 + v1)
        amid = 0.5 * (w0 + w1)
        kinetic = float(np.sum(0.5 * m[:, 0] * np.sum(mid * mid, axis=1))
                        + np.sum(0.5 * inertia[:, 0] * np.sum(amid * amid, axis=1)))
        potential = float(-np.sum(m[:, 0] * (x0 @ g)))
        w_damp = float(np.sum((f - df) * mid) + np.sum((t - dtq) * amid)) * dt
        w_ext = float(np.sum(ext * mid) + np.sum(ext_t * amid)) * dt
        bits = np.stack([(blocked >> k) & 1 for k in range(6)], axis=1).astype(bool)
        w_con = float(np.sum(np.where(bits[:, :3], (m * (v1 - v0) / dt - f) * mid, 0.0))
                      - np.sum(np.where(bits[:, 3:], t * amid, 0.0))) * dt
        ei[0, 0] -= kinetic
        ei[0, 1] -= potential
        ei[0, 2] -= w_damp
        ei[0, 3] -= w_ext
        ei[0, 4] -= w_con

    def energy(self) -> dict[str, float]:
        """Energy terms [J] of the whole scene (as :meth:`Scene.energy`; collective)."""
        if not self.local.track_energy:
            raise ValueError("energy tracking is off; create the Scene with track_energy=True")
        self.local._fold_energy()
        total = self._sum([self.local._energy[k] for k in _ENERGY_KEYS])
        e = {k: float(v) for k, v in zip(_ENERGY_KEYS, total)}
        e["elastic"] = e["elastic_normal"] + e["elastic_shear"]
        e["dissipated"] = e["dissipated_damping"] + e["dissipated_friction"] + e["dissipated_viscous"]
        e["work"] = e["work_external"] + e["work_walls"] + e["work_constraints"]
        e["total"] = e["kinetic"] + e["gravitational"] + e["elastic"] + e["dissipated"] - e["work"]
        return e

    # ------------------------------------------------------------------ rebuild
    def rebuild(self) -> None:
        """Rebuild the candidate lists now (migrating spheres; collective)."""
        self._rebuild()

    def _ensure_lists(self) -> None:
        if self._need_rebuild:
            self._rebuild()

    def _next_margin(self) -> float:
        """The Verlet distance of the list about to be built: the serial rule
        (:meth:`Scene._adapt_verlet_distance`) on counts and displacements reduced over ranks."""
        if not self._auto:
            return float(self._margin_value)
        if self._margin_value is None:
            return neighbors.VERLET_INITIAL * self._r_min
        local = self.local
        ps, cs, ws = local.particles, local.contacts, local.walls
        last = int(self._rebuild_step)
        steps = self.step_count - last
        if last < 0 or steps <= 0:
            return float(self._margin_value)
        owned = self.owned
        moved2 = 0.0
        if local._reference.shape[0] == ps.n and ps.n:
            d = ps.position[owned] - local._reference[owned]
            moved2 = float(np.max(np.sum(d * d, axis=1))) if d.shape[0] else 0.0
        sel = owned[cs.pair_i] if cs.pair_i.size else np.zeros(0, bool)
        pi, pj = np.ascontiguousarray(cs.pair_i[sel]), np.ascontiguousarray(cs.pair_j[sel])
        touching, outer = neighbors.count_gaps(ps.position, ps.radius, pi, pj, self._margin_value)
        every = self._allgather_array([moved2, touching, outer, pi.size])
        moved = math.sqrt(float(every[:, 0].max()))
        touching, outer, candidates = (int(every[:, k].sum()) for k in (1, 2, 3))
        walls = 0.0
        if ws.n and local._wall_reference.shape == ws.point.shape:
            walls = float(np.max(np.abs(np.einsum("ij,ij->i", ws.point - local._wall_reference, ws.normal))))
        fs = local.facets
        if fs.n and fs.vertex_reference.shape == fs.vertices.shape:
            walls = max(walls, float(np.sqrt(np.max(np.sum((fs.vertices - fs.vertex_reference) ** 2, axis=1)))))
        closing = max(2.0 * moved, moved + walls) / steps
        return neighbors.adapt_margin(self._margin_value, self.n, candidates - touching, outer, closing,
                                      self._r_min)

    def _rebuild(self) -> None:
        """The global candidate-list rebuild: margin, owners (re-partition), migration, ghosts,
        local rebuild with the history carried by global ids."""
        local = self.local
        ps = local.particles
        self._collective(self._check_finite_owned)
        margin = self._next_margin()
        owned_rows = np.flatnonzero(self.owned)
        new_owner = self.partition.locate(ps.position)
        counts = self._sum(np.bincount(new_owner[owned_rows], minlength=self.size).astype(np.float64))
        counts = counts.astype(np.int64)
        imbalance = Partition.imbalance(counts)
        if self.rebalance is not None and imbalance > self.rebalance:
            pieces = self.comm.allgather((self.global_id[owned_rows], ps.position[owned_rows]))
            gid = np.concatenate([p[0] for p in pieces])
            x = np.concatenate([p[1] for p in pieces])
            x = x[np.argsort(gid, kind="stable")]
            self.partition = rcb_partition(x, self.size)
            new_owner = self.partition.locate(ps.position)
            after = self._sum(np.bincount(new_owner[owned_rows], minlength=self.size).astype(np.float64))
            after = after.astype(np.int64)
            self._stats["rebalances"] += 1
            if self.rank == 0:
                logger.info("re-partition at step %d: owned counts %s (imbalance %.3g > %.3g) -> %s "
                            "(imbalance %.3g)", self.step_count, counts.tolist(), imbalance, self.rebalance,
                            after.tolist(), Partition.imbalance(after))
            counts = after
        self._migrate(new_owner, margin)
        self._stats["counts"] = counts
        self._stats["rebuilds"] += 1

    def _check_finite_owned(self) -> None:
        ps = self.local.particles
        owned = np.flatnonzero(self.owned)
        for name in ("position", "velocity", "angular_velocity"):
            values = getattr(ps, name)[owned]
            if values.size and not math.isfinite(float(values.sum())):
                k = int(np.argwhere(~np.isfinite(values))[0, 0])
                raise NonFiniteStateError(
                    f"{name} of particle {int(self.global_id[owned[k]])} is not finite "
                    f"({values[k].tolist()!r}) at step {self.step_count} (t = {self.time:.6g} s): the "
                    f"run diverged; the scene is left as it is for inspection")

    def _migrate(self, new_owner: np.ndarray, margin: float) -> None:
        """Move the owned spheres to their new owners with their rows, exchange the ghosts and
        rebuild the local lists (`new_owner`: the owner of every local sphere)."""
        local = self.local
        local._fold_energy()
        ps, cs, bs = local.particles, local.contacts, local.bonds
        gid, owned, size, rank = self.global_id, self.owned, self.size, self.rank
        use_rolling = bool(np.any(local._table[..., mat.C_ROLL_K] > 0))
        parts = ps.arrays()
        out = [dict() for _ in range(size)]
        orows = np.flatnonzero(owned)
        moved = int(np.count_nonzero(new_owner[orows] != rank))
        # spheres
        for d in range(size):
            rows = orows[new_owner[orows] == d]
            out[d]["particles"] = _take(parts, rows)
            out[d]["gid"] = gid[rows]
        # sphere-sphere history: the owner of the first sphere sends it to both new owners
        pi, pj = cs.pair_i.astype(np.int64), cs.pair_j.astype(np.int64)
        has_rolling = cs.rolling.shape[0] == pi.size and pi.size > 0
        live = owned[pi] & (np.any(cs.shear != 0.0, axis=1) | np.any(cs.pair_force != 0.0, axis=1)
                            | (np.any(cs.rolling != 0.0, axis=1) if has_rolling else False))
        rows = np.flatnonzero(live)
        hist = {"i": gid[pi[rows]], "j": gid[pj[rows]], "shear": cs.shear[rows], "force": cs.pair_force[rows],
                "rolling": cs.rolling[rows] if has_rolling else np.zeros((rows.size, 3))}
        di, dj = new_owner[pi[rows]], new_owner[pj[rows]]
        # sphere-wall history goes with the sphere
        wp = cs.wall_particle.astype(np.int64)
        has_wrolling = cs.wall_rolling.shape[0] == wp.size and wp.size > 0
        wlive = owned[wp] & (np.any(cs.wall_shear != 0.0, axis=1) | np.any(cs.wall_force != 0.0, axis=1)
                             | (np.any(cs.wall_rolling != 0.0, axis=1) if has_wrolling else False))
        wrows = np.flatnonzero(wlive)
        whist = {"p": gid[wp[wrows]], "w": cs.wall_index[wrows], "shear": cs.wall_shear[wrows],
                 "force": cs.wall_force[wrows],
                 "rolling": cs.wall_rolling[wrows] if has_wrolling else np.zeros((wrows.size, 3))}
        dw = new_owner[wp[wrows]]
        # sphere-facet history goes with the sphere
        fs = local.facets
        fpart = fs.particle.astype(np.int64)
        has_frolling = fs.rolling.shape[0] == fpart.size and fpart.size > 0
        flive = owned[fpart] & (np.any(fs.shear != 0.0, axis=1) | np.any(fs.contact_force != 0.0, axis=1)
                                | (np.any(fs.rolling != 0.0, axis=1) if has_frolling else False))
        frows = np.flatnonzero(flive)
        fhist = {"p": gid[fpart[frows]], "f": fs.index[frows], "shear": fs.shear[frows],
                 "force": fs.contact_force[frows],
                 "rolling": fs.rolling[frows] if has_frolling else np.zeros((frows.size, 3))}
        dfacet = new_owner[fpart[frows]]
        # bonds: the owner of the first sphere sends intact ones to both new owners, keeps broken ones
        bi, bj = bs.bond_i.astype(np.int64), bs.bond_j.astype(np.int64)
        barr = bs.arrays()
        auth = owned[bi] if bs.n else np.zeros(0, bool)
        intact = bs.state == 0
        broken_rows = np.flatnonzero(auth & ~intact)
        if broken_rows.size:
            arch = _take(barr, broken_rows)
            arch["bond_i"] = gid[bi[broken_rows]].astype(np.int32)
            arch["bond_j"] = gid[bj[broken_rows]].astype(np.int32)
            self._bond_archive = _concat([self._bond_archive, arch], BOND_NAMES, barr)
            self._bond_archive_gid = np.concatenate([self._bond_archive_gid, self._bond_gid[broken_rows]])
        brows = np.flatnonzero(auth & intact)
        bond_rows = _take(barr, brows)
        bond_rows["bond_i"] = gid[bi[brows]].astype(np.int32)
        bond_rows["bond_j"] = gid[bj[brows]].astype(np.int32)
        bond_owner_i, bond_owner_j = new_owner[bi[brows]], new_owner[bj[brows]]
        for d in range(size):
            s = (di == d) | (dj == d)
            out[d]["pairs"] = {k: np.ascontiguousarray(v[s]) for k, v in hist.items()}
            out[d]["walls"] = {k: np.ascontiguousarray(v[dw == d]) for k, v in whist.items()}
            out[d]["facets"] = {k: np.ascontiguousarray(v[dfacet == d]) for k, v in fhist.items()}
            sb = (bond_owner_i == d) | (bond_owner_j == d)
            out[d]["bonds"] = _take(bond_rows, sb)
            out[d]["bond_gid"] = self._bond_gid[brows[sb]]
            out[d]["bond_owner"] = np.stack([bond_owner_i[sb], bond_owner_j[sb]], axis=1).astype(np.int64)
        own = out[rank]           # what stays here is not sent (no pickled copy of the owned rows)
        out[rank] = None
        got = self.comm.alltoall(out)
        got[rank] = own
        # the old state is in the packets now: free it before the new one is assembled
        template = {k: v[:0].copy() for k, v in parts.items()}
        bond_template = {k: v[:0].copy() for k, v in barr.items()}
        hist_keys, whist_keys, fhist_keys = tuple(hist), tuple(whist), tuple(fhist)
        del out, own, parts, barr, hist, whist, fhist, bond_rows, ps, cs, bs
        local.particles, local.contacts, local._bufs = ParticleState(), ContactState(), None
        # the new owned spheres (in arrival order; sorted with the ghosts below)
        mine = _concat([g["particles"] for g in got], PARTICLE_NAMES, template)
        mgid = np.concatenate([g["gid"] for g in got]).astype(np.int64)
        for g in got:
            del g["particles"]
        bonds = _concat([g["bonds"] for g in got], BOND_NAMES, bond_template)
        bgid = np.concatenate([g["bond_gid"] for g in got]).astype(np.int64)
        bown = np.concatenate([g["bond_owner"] for g in got]).reshape(-1, 2)
        border = np.argsort(bgid, kind="stable")
        bonds, bgid, bown = _take(bonds, border), bgid[border], bown[border]
        # ghosts: the new owner sends each of its spheres to the ranks within reach and to the
        # ranks of its bonded partners
        reach = mine["radius"] + self._r_max + margin
        ptr, nparts = self.partition.neighbours(mine["position"], reach)
        gp = np.repeat(np.arange(mgid.size), np.diff(ptr))
        gq = nparts.astype(np.int64)
        if bgid.size:
            row_of = {g: k for k, g in enumerate(mgid.tolist())}
            for (gi, gj), (oi, oj) in zip(zip(bonds["bond_i"].tolist(), bonds["bond_j"].tolist()), bown.tolist()):
                if oi == oj:
                    continue
                if oi == rank:
                    gp, gq = np.append(gp, row_of[gi]), np.append(gq, oj)
                elif oj == rank:
                    gp, gq = np.append(gp, row_of[gj]), np.append(gq, oi)
        if gp.size:
            key = np.unique(gp * size + gq)
            gp, gq = key // size, key % size
        gout = []
        send_plan = {}
        for d in range(size):
            rows = gp[gq == d]
            gout.append((mgid[rows], _take(mine, rows)) if rows.size else None)
            if rows.size:
                send_plan[d] = rows
        gin = self.comm.alltoall(gout)
        ghost_parts, ghost_gid, ghost_owner = [], [], []
        for q, item in enumerate(gin):
            if item is None:
                continue
            ghost_gid.append(item[0])
            ghost_parts.append(item[1])
            ghost_owner.append(np.full(item[0].size, q, np.int32))
        del gin, gout
        all_gid = np.concatenate([mgid] + ghost_gid).astype(np.int64)
        own_of = np.concatenate([np.full(mgid.size, rank, np.int32)] + ghost_owner)
        order = np.argsort(all_gid, kind="stable")
        all_gid, own_of = all_gid[order], own_of[order]
        arrays = {}
        for k in PARTICLE_NAMES:     # one array at a time: no second copy of the whole state
            column = np.concatenate([mine.pop(k)] + [g.pop(k) for g in ghost_parts])
            arrays[k] = np.ascontiguousarray(column[order], dtype=template[k].dtype)
            del column
        del mine, ghost_parts
        n_local = all_gid.size
        self._stats["migrations"] += int(self.comm.allreduce(moved))
        # the local scene: the new spheres and the old history in local rows, then a rebuild
        lookup = _Lookup(all_gid)
        local.particles = ParticleState(**arrays)
        hist_in = {k: np.concatenate([g["pairs"].pop(k) for g in got]) for k in hist_keys}
        li, lj = lookup(hist_in["i"]), lookup(hist_in["j"])
        ok = np.flatnonzero((li >= 0) & (lj >= 0))
        ok = ok[np.lexsort((lj[ok], li[ok]))]     # the rows kept, in (i, j) order
        o = slice(None)
        pair_i = np.ascontiguousarray(li[ok], np.int32)
        pair_j = np.ascontiguousarray(lj[ok], np.int32)
        del li, lj
        whist_in = {k: np.concatenate([g["walls"][k] for g in got]) for k in whist_keys}
        lw = lookup(whist_in["p"])
        wok = lw >= 0
        wo = np.lexsort((whist_in["w"][wok], lw[wok]))
        wall_particle = np.ascontiguousarray(lw[wok][wo], np.int32)
        rolling = np.ascontiguousarray(hist_in["rolling"][ok][o]) if use_rolling else np.zeros((0, 3))
        wrolling = np.ascontiguousarray(whist_in["rolling"][wok][wo]) if use_rolling else np.zeros((0, 3))
        local.contacts = ContactState(
            pair_i, pair_j, np.ascontiguousarray(hist_in["shear"][ok][o]), rolling,
            np.ascontiguousarray(hist_in["force"][ok][o]), wall_particle,
            np.ascontiguousarray(whist_in["w"][wok][wo], np.int32),
            np.ascontiguousarray(whist_in["shear"][wok][wo]), wrolling,
            np.ascontiguousarray(whist_in["force"][wok][wo]))
        local._pair_start = neighbors.row_starts(pair_i, n_local)
        local._wall_start = neighbors.row_starts(wall_particle, n_local)
        fhist_in = {k: np.concatenate([g["facets"][k] for g in got]) for k in fhist_keys}
        lf = lookup(fhist_in["p"])
        fok = lf >= 0
        fo = np.lexsort((fhist_in["f"][fok], lf[fok]))
        fs.particle = np.ascontiguousarray(lf[fok][fo], np.int32)
        fs.index = np.ascontiguousarray(fhist_in["f"][fok][fo], np.int32)
        fs.shear = np.ascontiguousarray(fhist_in["shear"][fok][fo])
        fs.contact_force = np.ascontiguousarray(fhist_in["force"][fok][fo])
        fs.rolling = np.ascontiguousarray(fhist_in["rolling"][fok][fo]) if use_rolling else np.zeros((0, 3))
        bonds["bond_i"] = lookup(bonds["bond_i"].astype(np.int64)).astype(np.int32)
        bonds["bond_j"] = lookup(bonds["bond_j"].astype(np.int64)).astype(np.int32)
        local.bonds = BondState(**bonds)
        self._bond_gid = bgid
        self.global_id = all_gid
        self.owned = own_of == rank
        self._owner_of_local = own_of
        local._bufs = None
        local._critical_dt = None
        local.__dict__.pop("_touching_cache", None)
        local.__dict__.pop("_normal_force_cache", None)
        del got, hist_in, whist_in, fhist_in, bonds, arrays      # held by the local scene now
        # the local rebuild at the global margin, history carried; then the pairs no rank needs here
        local.verlet_distance = margin
        local._verlet_rule = {"auto": 0.0, "rebuild_step": -1.0}
        local.rebuild()
        self._drop_ghost_pairs()
        local._need_rebuild = False
        self._margin_value = margin
        if self._auto:
            self._rebuild_step = float(self.step_count)
        self._send_plan = {d: np.sort(lookup(mgid[rows])) for d, rows in send_plan.items()}
        self._plan_ghost_exchange()
        self._need_rebuild = False

    def _drop_ghost_pairs(self) -> None:
        """Drop the ghost-ghost sphere pairs and the ghost-wall pairs of the local lists."""
        local = self.local
        cs, owned = local.contacts, self.owned
        n_local = owned.size
        keep = owned[cs.pair_i] | owned[cs.pair_j]
        wkeep = owned[cs.wall_particle]
        if not keep.all():
            rolling = cs.rolling[keep] if cs.rolling.shape[0] == keep.size else cs.rolling
            cs.pair_i, cs.pair_j = np.ascontiguousarray(cs.pair_i[keep]), np.ascontiguousarray(cs.pair_j[keep])
            cs.shear, cs.pair_force = np.ascontiguousarray(cs.shear[keep]), np.ascontiguousarray(cs.pair_force[keep])
            cs.rolling = np.ascontiguousarray(rolling)
            local._pair_start = neighbors.row_starts(cs.pair_i, n_local)
        if not wkeep.all():
            wrolling = cs.wall_rolling[wkeep] if cs.wall_rolling.shape[0] == wkeep.size else cs.wall_rolling
            cs.wall_particle = np.ascontiguousarray(cs.wall_particle[wkeep])
            cs.wall_index = np.ascontiguousarray(cs.wall_index[wkeep])
            cs.wall_shear = np.ascontiguousarray(cs.wall_shear[wkeep])
            cs.wall_force = np.ascontiguousarray(cs.wall_force[wkeep])
            cs.wall_rolling = np.ascontiguousarray(wrolling)
            local._wall_start = neighbors.row_starts(cs.wall_particle, n_local)
        fs = local.facets
        if fs.particle.size:
            fkeep = owned[fs.particle]
            if not fkeep.all():
                q = fs.particle.size
                for key in FACET_CANDIDATE_NAMES:
                    value = getattr(fs, key)
                    if value.shape[0] == q:
                        setattr(fs, key, np.ascontiguousarray(value[fkeep]))

    # --------------------------------------------------------------- gather etc.
    def _particle_name(self, name) -> str:
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, the name of a particle array, got {name!r}")
        if name not in PARTICLE_NAMES:
            raise ValueError(f"no particle array {name!r}; valid: {', '.join(PARTICLE_NAMES)}")
        return name

    def gather(self, name: str, root: int | None = None):
        """The particle array `name` (a :class:`~dem_core.state.ParticleState` field) of the
        whole scene, in serial order.

        Parameters
        ----------
        name : str
        root : int, optional
            None: the array on every rank; else only on rank `root` (None elsewhere).
        """
        name = self._particle_name(name)
        if root is not None:
            root = chk.integer("root", root, lo=0, hi=self.size - 1)
        values = getattr(self.local.particles, name)
        mine = (self.global_id[self.owned], values[self.owned])
        pieces = self.comm.allgather(mine) if root is None else self.comm.gather(mine, root=root)
        if pieces is None:
            return None
        out = np.empty((self.n,) + values.shape[1:], values.dtype)
        for g, v in pieces:
            out[g] = v
        return out

    def scatter(self, name: str, values) -> None:
        """Set the particle array `name` from the global array `values` (the same on every rank,
        serial order): each rank keeps the rows of its spheres, ghosts included. Writing
        ``radius`` keeps the mass and updates the inertia (as the exchange of a serial scene);
        ``position`` and ``radius`` rebuild the candidate lists at the next step. Written radii and
        positions are checked as the serial exchange checks them (a radius changed by more than
        :data:`~dem_core.scene.MAX_RADIUS_FACTOR` or wider than its box, a centre behind a wall or
        on another centre: ValueError on every rank); the overlap a write deepens is not checked."""
        name = self._particle_name(name)
        ps = self.local.particles
        old = getattr(ps, name)
        arr = np.asarray(values)
        if arr.shape != (self.n,) + old.shape[1:]:
            raise ValueError(f"{name} must have shape {(self.n,) + old.shape[1:]}, got {arr.shape}")
        rows = arr[self.global_id].astype(old.dtype)
        if name in ("radius", "position"):   # the serial exchange's checks, on every rank's spheres
            check = self.local._check_radius_write if name == "radius" else self.local._check_position_write
            self._collective(self._checked_write, check, rows)
        old[:] = rows
        local = self.local
        if name == "radius":
            ps.inertia[:] = 0.4 * ps.mass * ps.radius ** 2
            self._r_max = float(np.max(arr))
            self._r_min = float(np.min(arr))
        if name in ("radius", "mass", "inertia"):
            local._critical_dt = None
            self._critical = None
        if name in ("position", "radius"):
            self._need_rebuild = True
        if name in ("external_force", "external_torque"):
            local._external_dirty = True
        local._writes += 1

    def _checked_write(self, check, rows) -> None:
        """``check(rows)`` of the local scene, its message naming global sphere ids."""
        import re

        try:
            check(rows)
        except ValueError as error:
            gid = self.global_id
            message = re.sub(r"particle (\d+)", lambda m: f"particle {int(gid[int(m.group(1))])}", str(error))
            message = re.sub(r"particles (\d+) and (\d+)",
                             lambda m: f"particles {int(gid[int(m.group(1))])} and {int(gid[int(m.group(2))])}",
                             message)
            raise ValueError(message) from None

    def _new_exchange(self) -> Exchange:
        """The serial scene's exchange fields: particle fields gathered on reading and scattered on
        writing, walls from the replicated walls, contacts gathered (global ids)."""
        from functools import partial

        get, put = {}, {}
        for f in _PARTICLE_FIELDS:
            if f.location == "particles":
                get[f.name] = partial(self.gather, f.name)
                if "w" in f.access:
                    put[f.name] = partial(self._exchange_write, f.name)
        get["wall_force"] = lambda: self.local.walls.force
        get["wall_position"] = lambda: self.local.walls.point
        get["wall_velocity"] = lambda: self.local.walls.velocity
        put["wall_velocity"] = self._write_wall_velocity
        get["contact_pairs"] = lambda: self._touching()[0]
        get["contact_overlap"] = lambda: self._touching()[1]
        get["contact_normal_force"] = lambda: self._touching()[2]
        counts = {"particles": lambda: self.n, "walls": lambda: self.local.walls.n,
                  "contacts": lambda: self._touching()[0].shape[0]}
        return Exchange(_PARTICLE_FIELDS, counts, get=get, set=put,
                        check={"radius": _check_radius, "temperature": _check_temperature})

    def _exchange_write(self, name, values) -> None:
        self.scatter(name, values)

    def _write_wall_velocity(self, values) -> None:
        self.local.walls.velocity[:] = values

    def _touching(self):
        """Touching pairs (global ids, (k, 2) int64, serial order), their overlaps [m] and normal
        forces [N] (collective; computed once per state)."""
        self._ensure_lists()
        key = (self.step_count, self.rebuild_count, self.local._writes, self._stats["rebuilds"])
        cached = self.__dict__.get("_touching_cache")
        if cached is not None and cached[0] == key:
            return cached[1]
        local = self.local
        pairs, overlap = local._touching()
        normal = local._touching_normal_force()
        sel = self.owned[pairs[:, 0]] if pairs.size else np.zeros(0, bool)
        g = self.global_id[pairs[sel]] if pairs.size else np.zeros((0, 2), np.int64)
        pieces = self.comm.allgather((g, overlap[sel], normal[sel]))
        g = np.concatenate([p[0] for p in pieces]).reshape(-1, 2)
        o = np.lexsort((g[:, 1], g[:, 0]))
        result = (np.ascontiguousarray(g[o], np.int64), np.concatenate([p[1] for p in pieces])[o],
                  np.concatenate([p[2] for p in pieces])[o])
        self._touching_cache = (key, result)
        return result

    # ------------------------------------------------------------------ measures
    def _owned_pairs_touching(self):
        """Local rows of the candidate pairs this rank counts (first sphere owned) and whether they touch."""
        local = self.local
        self._ensure_lists()
        ps, cs = local.particles, local.contacts
        sel = np.flatnonzero(self.owned[cs.pair_i]) if cs.pair_i.size else np.zeros(0, np.int64)
        d = ps.position[cs.pair_j[sel]] - ps.position[cs.pair_i[sel]]
        touch = np.einsum("ij,ij->i", d, d) < (ps.radius[cs.pair_i[sel]] + ps.radius[cs.pair_j[sel]]) ** 2
        return sel, touch

    def stress(self, volume: float | None = None, kinetic: bool = True) -> np.ndarray:
        """Love–Weber stress tensor [Pa] of the whole assembly (as :meth:`Scene.stress`)."""
        if volume is None:
            lo, hi = self.local.box_bounds()
            volume = float(np.prod(hi - lo))
        if not volume > 0:
            raise ValueError(f"volume must be > 0 m^3, got {volume!r}")
        local = self.local
        self._ensure_lists()
        ps, cs = local.particles, local.contacts
        sel = self.owned[cs.pair_i] if cs.pair_i.size else np.zeros(0, bool)
        l = ps.position[cs.pair_j[sel]] - ps.position[cs.pair_i[sel]]
        s = np.einsum("ka,kb->ab", cs.pair_force[sel], l)
        if kinetic:
            o = self.owned
            s -= np.einsum("k,ka,kb->ab", ps.mass[o], ps.velocity[o], ps.velocity[o])
        return self._sum(s) / volume

    def unbalanced_force(self) -> float:
        """Mean resultant force on spheres over mean contact force (as :meth:`Scene.unbalanced_force`)."""
        local = self.local
        sel, touch = self._owned_pairs_touching()
        ps, cs = local.particles, local.contacts
        fc = np.linalg.norm(cs.pair_force[sel[touch]], axis=1)
        o = self.owned & (ps.blocked == 0)
        res = ps.force[o] + ps.external_force[o] + ps.mass[o][:, None] * local.gravity
        r = np.linalg.norm(res, axis=1)
        s = self._sum([fc.sum(), fc.size, r.sum(), r.size])
        if s[1] == 0 or not s[0] / s[1] > 0.0:
            return math.inf
        return float((s[2] / s[3]) / (s[0] / s[1]))

    def contact_count(self) -> int:
        """Number of touching sphere pairs of the whole scene."""
        _, touch = self._owned_pairs_touching()
        return int(self._sum([touch.sum()])[0])

    def coordination_number(self, mechanical: bool = False) -> float:
        """Mean sphere–sphere contacts per sphere (as :meth:`Scene.coordination_number`)."""
        local = self.local
        sel, touch = self._owned_pairs_touching()
        if not mechanical:
            return 2.0 * float(self._sum([touch.sum()])[0]) / self.n
        ps, cs, ws = local.particles, local.contacts, local.walls
        rows = sel[touch]
        pairs = self.global_id[np.stack([cs.pair_i[rows], cs.pair_j[rows]], axis=1)] if rows.size else \
            np.zeros((0, 2), np.int64)
        wall_touch = []
        if cs.wall_particle.size:
            wd = np.einsum("ij,ij->i", ps.position[cs.wall_particle] - ws.point[cs.wall_index],
                           ws.normal[cs.wall_index])
            wall_touch = self.global_id[cs.wall_particle[wd < ps.radius[cs.wall_particle]]]
        pieces = self.comm.allgather((pairs, np.asarray(wall_touch, np.int64)))
        p = np.concatenate([x[0] for x in pieces]).reshape(-1, 2)
        i, j = p[:, 0], p[:, 1]
        n = self.n
        wt = np.bincount(np.concatenate([x[1] for x in pieces]), minlength=n)
        from ..measures_geometry import mechanical_coordination

        return mechanical_coordination(i, j, wt, n)

    def porosity(self, lo=None, hi=None) -> float:
        """Porosity of the box ``[lo, hi]`` (default: the first box), spheres cut at its faces."""
        from ..measures_geometry import sphere_volume_in_box

        if lo is None or hi is None:
            lo, hi = self.local.box_bounds()
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        ps = self.local.particles
        o = self.owned
        solid = float(np.sum(sphere_volume_in_box(ps.position[o], ps.radius[o], lo, hi))) if o.any() else 0.0
        return 1.0 - float(self._sum([solid])[0]) / float(np.prod(hi - lo))

    # ------------------------------------------------------------------- state
    def to_serial_state(self) -> dict:
        """The state tree :meth:`Scene.save_state` gives for the same physical state, on every rank
        (collective): spheres, candidate pairs with their history, bonds in serial order."""
        local = self.local
        self._ensure_lists()
        tree = local.save_state()
        ps, cs, bs = local.particles, local.contacts, local.bonds
        o = self.owned
        gid = self.global_id
        parts = {k: v[o] for k, v in ps.arrays().items()}
        ref = local._reference[o] if local._reference.shape[0] == ps.n else np.zeros((0, 3))
        psel = o[cs.pair_i] if cs.pair_i.size else np.zeros(0, bool)
        has_rolling = cs.rolling.shape[0] == cs.pair_i.size and cs.pair_i.size > 0
        pairs = {"i": gid[cs.pair_i[psel]], "j": gid[cs.pair_j[psel]], "shear": cs.shear[psel],
                 "force": cs.pair_force[psel], "rolling": cs.rolling[psel] if has_rolling else None}
        wsel = o[cs.wall_particle] if cs.wall_particle.size else np.zeros(0, bool)
        has_wrolling = cs.wall_rolling.shape[0] == cs.wall_particle.size and cs.wall_particle.size > 0
        walls = {"p": gid[cs.wall_particle[wsel]], "w": cs.wall_index[wsel], "shear": cs.wall_shear[wsel],
                 "force": cs.wall_force[wsel], "rolling": cs.wall_rolling[wsel] if has_wrolling else None}
        bsel = o[bs.bond_i] if bs.n else np.zeros(0, bool)
        bonds = {k: v[bsel] for k, v in bs.arrays().items()}
        bonds["bond_i"] = gid[bs.bond_i[bsel]]
        bonds["bond_j"] = gid[bs.bond_j[bsel]]
        fs = local.facets
        fsel = o[fs.particle] if fs.particle.size else np.zeros(0, bool)
        facet_rows = {k: getattr(fs, k)[fsel] for k in FACET_CANDIDATE_NAMES
                      if getattr(fs, k).shape[0] == fs.particle.size}
        facet_rows["particle"] = gid[fs.particle[fsel]]
        local._fold_energy()
        mine = dict(gid=gid[o], particles=parts, facets=facet_rows, reference=ref, pairs=pairs, walls=walls,
                    bonds=bonds, bond_gid=self._bond_gid[bsel], archive=self._bond_archive, archive_gid=self._bond_archive_gid,
                    energy=[local._energy[k] for k in _ENERGY_KEYS])
        every = self.comm.allgather(mine)
        g = np.concatenate([e["gid"] for e in every])
        order = np.argsort(g, kind="stable")
        tree["particles"] = {k: np.ascontiguousarray(np.concatenate([e["particles"][k] for e in every])[order])
                             for k in parts}
        refs = [e["reference"] for e in every]
        tree["reference"] = np.ascontiguousarray(np.concatenate(refs)[order]) if all(
            r.shape[0] == e["gid"].size for r, e in zip(refs, every)) else np.zeros((0, 3))
        pi = np.concatenate([e["pairs"]["i"] for e in every]).astype(np.int64)
        pj = np.concatenate([e["pairs"]["j"] for e in every]).astype(np.int64)
        po = np.lexsort((pj, pi))
        contacts = {"pair_i": pi[po].astype(np.int32), "pair_j": pj[po].astype(np.int32),
                    "shear": np.concatenate([e["pairs"]["shear"] for e in every])[po],
                    "pair_force": np.concatenate([e["pairs"]["force"] for e in every])[po]}
        contacts["rolling"] = np.zeros((0, 3))
        if any(e["pairs"]["rolling"] is not None for e in every):
            contacts["rolling"] = np.concatenate([e["pairs"]["rolling"] if e["pairs"]["rolling"] is not None
                                                  else np.zeros((e["pairs"]["i"].size, 3)) for e in every])[po]
        wp = np.concatenate([e["walls"]["p"] for e in every]).astype(np.int64)
        ww = np.concatenate([e["walls"]["w"] for e in every]).astype(np.int64)
        wo = np.lexsort((ww, wp))
        contacts.update({"wall_particle": wp[wo].astype(np.int32), "wall_index": ww[wo].astype(np.int32),
                         "wall_shear": np.concatenate([e["walls"]["shear"] for e in every])[wo],
                         "wall_force": np.concatenate([e["walls"]["force"] for e in every])[wo],
                         "wall_rolling": np.zeros((0, 3))})
        if any(e["walls"]["rolling"] is not None for e in every):
            contacts["wall_rolling"] = np.concatenate([e["walls"]["rolling"] if e["walls"]["rolling"] is not None
                                                       else np.zeros((e["walls"]["p"].size, 3))
                                                       for e in every])[wo]
        tree["contacts"] = contacts
        fp = np.concatenate([e["facets"]["particle"] for e in every]).astype(np.int64)
        fi = np.concatenate([e["facets"]["index"] for e in every]).astype(np.int64)
        fo = np.lexsort((fi, fp))
        for key in FACET_CANDIDATE_NAMES:
            if all(key in e["facets"] for e in every):
                column = np.concatenate([e["facets"][key] for e in every])
                tree["facets"][key] = np.ascontiguousarray(column[fo]).astype(tree["facets"][key].dtype)
            else:
                tree["facets"][key] = tree["facets"][key][:0]
        tree["facets"]["particle"] = fp[fo].astype(np.int32)
        blist = [e["bonds"] for e in every] + [e["archive"] for e in every]
        bg = np.concatenate([e["bond_gid"] for e in every] + [e["archive_gid"] for e in every])
        bo = np.argsort(bg, kind="stable")
        tree["bonds"] = {k: np.ascontiguousarray(np.concatenate([b[k] for b in blist])[bo]).astype(
            bs.arrays()[k].dtype) for k in BOND_NAMES}
        n = self.n
        tree["pair_start"] = neighbors.row_starts(contacts["pair_i"], n)
        tree["wall_start"] = neighbors.row_starts(contacts["wall_particle"], n)
        energy = np.array([e["energy"] for e in every])
        total = energy[0].copy()
        for r in range(1, self.size):
            total += energy[r]
        tree["energy"] = {k: float(v) for k, v in zip(_ENERGY_KEYS, total)}
        tree["verlet_distance"] = self._margin_value
        tree["verlet_rule"] = {"auto": 1.0 if self._auto else 0.0, "rebuild_step": float(self._rebuild_step)}
        tree["need_rebuild"] = bool(self._need_rebuild)
        return tree


class _Lookup:
    """Local row of global ids (-1: not on this rank), by binary search in the sorted ids."""

    def __init__(self, ids: np.ndarray):
        self.ids = ids

    def __call__(self, g) -> np.ndarray:
        g = np.asarray(g, np.int64)
        if self.ids.size == 0 or g.size == 0:
            return np.full(g.shape, -1, np.int64)
        k = np.searchsorted(self.ids, g)
        k = np.minimum(k, self.ids.size - 1)
        return np.where(self.ids[k] == g, k, -1).astype(np.int64)
