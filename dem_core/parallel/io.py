"""Checkpoints and VTK output of a :class:`~dem_core.parallel.scene.DistributedScene`.

Contract
--------
A distributed scene's state is the **serial** state tree: :meth:`save_state`
returns, on every rank, the tree :meth:`dem_core.scene.Scene.save_state` gives
for the same physical state (spheres, candidate pairs with their sliding and
rolling history, bonds, walls, clock, energy accumulators, in serial order), so
a checkpoint restarts on any number of ranks, one included:

* :meth:`save` (collective): rank 0 writes the tree as the serial HDF5
  checkpoint (:meth:`Scene.save`'s format, kind ``"dem.scene"``); the call
  returns on every rank once the file is complete. ``Scene.load`` reads it.
* :meth:`DistributedScene.load` (collective class method): every rank reads the
  file and :func:`~dem_core.parallel.scene.distribute` partitions it afresh
  for the ranks at hand (one rank: the serial :class:`Scene` itself).
* :meth:`load_state` (collective): the tree replaces the scene's state in place
  (callbacks and the VTK series are kept), on the current partition.

Errors are agreed on: a failure on one rank (a missing folder, an unreadable
file, a tree that is not a scene) raises on every rank, with the failing rank
named, instead of leaving the others waiting at the next collective.

:meth:`write_vtk` (collective): every rank writes one ``.vtu`` piece of the
spheres it owns (``particles_<frame>_<rank>.vtu``, the arrays of
:meth:`Scene.write_vtk` plus ``rank``; ``id`` is the serial index) and of the
touching contacts whose first sphere it owns (each contact once) and of its
intact bonds; rank 0 writes the ``.pvtu`` index of the pieces
(:func:`coupling.io.pvtu.write_pvtu`), the walls and facets with their reduced
forces, and appends the frame to the ``.pvd`` series (``particles.pvd``,
``contacts.pvd``, ``walls.pvd``, ``facets.pvd``, ``bonds.pvd``) that ParaView
opens as one data set per time.

The functions are attached to :class:`DistributedScene` as its methods when
:mod:`dem_core.parallel` is imported.
"""
from __future__ import annotations

import importlib
import logging
import os

import numpy as np

from coupling.io.checkpoint import write_checkpoint
from coupling.io.pvd import PVDSeries
from coupling.io.pvtu import pvtu_arrays, write_pvtu

from ..io import vtk
from ..scene import Scene
from ._mpi import world

__all__ = ["agree", "attach", "load", "load_state", "save", "save_state", "write_vtk"]

logger = logging.getLogger("dem_core.parallel")


def _describe(err: BaseException | None):
    if err is None:
        return None
    return (type(err).__module__, type(err).__qualname__, str(err))


def _rebuild_error(module: str, qualname: str, message: str) -> Exception:
    cls = None
    try:
        cls = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
    except (ImportError, AttributeError):
        cls = None
    if not (isinstance(cls, type) and issubclass(cls, Exception)):
        return RuntimeError(message)
    try:
        return cls(message)
    except Exception:           # an exception class whose constructor wants more
        return RuntimeError(message)


def agree(comm, err: BaseException | None, what: str) -> None:
    """Raise on every rank if `err` is set on any (collective; also a barrier).

    Parameters
    ----------
    comm : communicator
        The ranks that must agree.
    err : exception or None
        This rank's failure, if any.
    what : str
        What failed, for the message of the ranks that did not fail.

    Raises
    ------
    Exception
        On the failing rank its own exception; on the others one of the same
        class (RuntimeError if it cannot be rebuilt) naming the first failing
        rank and its message.
    """
    every = comm.allgather(_describe(err))
    failed = [(r, e) for r, e in enumerate(every) if e is not None]
    if not failed:
        return
    if err is not None:
        raise err
    rank, (module, qualname, message) = failed[0]
    raise _rebuild_error(module, qualname, f"{what} failed on rank {rank}: {message}")


# ------------------------------------------------------------------ state
def save_state(self) -> dict:
    """The serial state tree of :meth:`Scene.save_state` for this state (collective).

    Returns
    -------
    dict
        The same tree on every rank; :meth:`Scene.load_state` of it (on one rank)
        or :meth:`load_state` (on any number) continues the run.
    """
    return self.to_serial_state()


def load_state(self, state: dict) -> None:
    """Replace the state by the serial state tree `state` (collective).

    Every rank passes the same tree (what :meth:`save_state` or
    :func:`coupling.io.checkpoint.read_checkpoint` of a :meth:`save` file gave).
    The spheres are distributed on the current partition (re-partitioned at a
    later rebuild if imbalanced); callbacks and VTK series are kept.

    Raises
    ------
    dem_core.io.CheckpointError
        On every rank, if the tree is refused by :meth:`Scene.load_state` on any.
    ValueError
        On every rank, if the ranks passed different trees (e.g. each its own
        rank's ``local.save_state()``: the state of one part of a partition).
    """
    scene = Scene()
    err = None
    try:
        scene.load_state(state)
    except Exception as exc:            # agreed on below, re-raised on every rank
        err = exc
    agree(self.comm, err, "load_state")
    ps = scene.particles
    mine = (ps.n, float(np.sum(ps.position @ np.array([1.0, np.pi, np.e]))) if ps.n else 0.0,
            float(scene.time), int(scene.step_count))
    every = self.comm.allgather(mine)
    for rank, theirs in enumerate(every):
        if theirs != every[0]:
            raise ValueError(
                f"load_state: the ranks passed different state trees: rank 0 has (spheres, position "
                f"checksum, time, step) = {every[0]}, rank {rank} has {theirs}; every rank must pass "
                f"the same serial tree (save_state(), or read_checkpoint of a save() file), not a "
                f"rank's local state")
    kept = {k: self.__dict__[k] for k in ("_callbacks", "_vtk_series") if k in self.__dict__}
    type(self).__init__(self, scene, self.comm, partition=self.partition, rebalance=self.rebalance)
    self.__dict__.update(kept)


def save(self, path) -> None:
    """Write the serial HDF5 checkpoint of the scene to `path` (collective).

    Rank 0 writes :meth:`save_state`'s tree with
    :func:`coupling.io.checkpoint.write_checkpoint` (atomically, kind
    :attr:`Scene.CHECKPOINT_KIND`: the file :meth:`Scene.save` writes for the
    same state); every rank returns once it is complete.

    Parameters
    ----------
    path : str or os.PathLike
        Checkpoint file (``.h5``); its folder must exist on rank 0.

    Raises
    ------
    FileNotFoundError
        On every rank, if rank 0 cannot write `path` (its folder is missing).
    """
    tree = self.to_serial_state()
    err = None
    if self.rank == 0:
        try:
            write_checkpoint(os.fspath(path), tree, kind=Scene.CHECKPOINT_KIND)
        except Exception as exc:
            err = exc
    agree(self.comm, err, f"save({os.fspath(path)!r})")


def load(cls, path, comm=None, *, partition=None, grid=None, rebalance=0.25):
    """Restore a checkpoint of :meth:`save` (or of :meth:`Scene.save`) on the ranks of `comm`.

    Collective: every rank reads the file, then the scene is distributed
    afresh (:func:`~dem_core.parallel.scene.distribute`), so a checkpoint
    written on any number of ranks restarts on any other.

    Parameters
    ----------
    path : str or os.PathLike
        Checkpoint file.
    comm : communicator, optional
        Default :func:`~dem_core.parallel.world`.
    partition, grid, rebalance
        As :func:`~dem_core.parallel.scene.distribute`.

    Returns
    -------
    DistributedScene or Scene
        On one rank the serial :class:`Scene` (the serial path is the serial code).

    Raises
    ------
    FileNotFoundError, dem_core.io.CheckpointError
        On every rank, if any rank cannot read the file (the message names the
        rank and the reason).
    """
    from .scene import distribute

    comm = world(comm)
    scene, err = None, None
    try:
        scene = Scene.load(path)
    except Exception as exc:
        err = exc
    agree(comm, err, f"load({os.fspath(path)!r})")
    return distribute(scene, comm, partition=partition, grid=grid, rebalance=rebalance)


# ------------------------------------------------------------------ VTK
def _bounds(self):
    """Box of the walls' polygons: the box of the scene, else the spheres' extent (collective)."""
    if self.boxes:
        return self.box_bounds()
    ps = self.local.particles
    own = self.owned
    r = float(self.comm.allreduce(float(ps.radius[own].max()) if own.any() else 0.0,
                                  op=_op("max")))
    lo = ps.position[own].min(axis=0) if own.any() else np.full(3, np.inf)
    hi = ps.position[own].max(axis=0) if own.any() else np.full(3, -np.inf)
    every = self.comm.allgather((lo, hi))
    lo = np.min([e[0] for e in every], axis=0) - r
    hi = np.max([e[1] for e in every], axis=0) + r
    if not np.all(np.isfinite(lo)):
        lo, hi = -np.ones(3), np.ones(3)
    return lo, hi


def _op(name):
    from ._mpi import reduce_op

    return reduce_op(name)


def _piece_data(self):
    ps, own = self.local.particles, self.owned
    data = {"velocity": ps.velocity[own], "angular_velocity": ps.angular_velocity[own],
            "force": ps.force[own], "mass": ps.mass[own],
            "material": ps.material[own].astype(np.float64), "temperature": ps.temperature[own],
            "id": self.global_id[own].astype(np.float64),
            "rank": np.full(int(own.sum()), float(self.rank))}
    return ps.position[own], ps.radius[own], data


def _contact_rows(self):
    """Touching pairs of the local scene whose first sphere this rank owns (each pair once)."""
    local = self.local
    cs, ps = local.contacts, local.particles
    touch = local.contact_mask()
    i, j = cs.pair_i[touch], cs.pair_j[touch]
    mine = self.owned[i] if i.size else np.zeros(0, bool)
    i, j = i[mine], j[mine]
    f = cs.pair_force[touch][mine]
    nrm = ps.position[j] - ps.position[i]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
    fn = -np.einsum("ij,ij->i", f, nrm)
    return ps.position[i], ps.position[j], {"normal_force": fn, "force": f}


def _bond_rows(self):
    """Intact bonds of the local scene whose first sphere this rank owns (each bond once)."""
    local = self.local
    bs, ps = local.bonds, local.particles
    mine = self.owned[bs.bond_i] & (bs.state == 0) if bs.n else np.zeros(0, bool)
    i, j = bs.bond_i[mine], bs.bond_j[mine]
    return ps.position[i], ps.position[j], {
        "intact": np.ones(int(mine.sum())), "state": bs.state[mine].astype(np.float64),
        "normal_force": bs.normal_force[mine], "bending_moment": np.linalg.norm(bs.bending[mine], axis=1)}


def write_vtk(self, folder) -> str:
    """Write this step's spheres, contacts, walls, facets and bonds; ParaView opens each as one data set (collective).

    Every rank writes ``particles_<k>_<rank>.vtu`` (its owned spheres),
    ``contacts_<k>_<rank>.vtu`` (the touching contacts whose first sphere it
    owns) and, in a scene with bonds, ``bonds_<k>_<rank>.vtu`` (the intact
    bonds whose first sphere it owns); rank 0 writes the ``.pvtu`` index of
    each kind over the pieces, ``walls_<k>.vtu`` and ``facets_<k>.vtu`` (when
    there are walls or facets: the reduced forces every rank holds) and appends
    them to ``particles.pvd``, ``contacts.pvd``, ``walls.pvd``, ``facets.pvd``
    and ``bonds.pvd``. Broken bonds are not drawn. ``k`` numbers the
    frames; a run restarted at time ``t`` drops the series' frames after ``t``,
    as :meth:`Scene.write_vtk` does.

    Parameters
    ----------
    folder : str or os.PathLike
        Output folder (created if missing), the same on every rank.

    Returns
    -------
    str
        Path of the particle ``.pvtu`` file (on every rank).
    """
    folder = os.fspath(folder)
    err = None
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        err = exc
    agree(self.comm, err, f"write_vtk({folder!r})")
    key = os.path.abspath(folder)
    series = self.__dict__.setdefault("_vtk_series", {})
    frame, err = None, None
    if self.rank == 0:
        try:
            if key not in series:
                series[key] = {k: PVDSeries(os.path.join(folder, f"{k}.pvd"))
                               for k in ("particles", "contacts", "walls")}
                for ser in series[key].values():   # a new run (or a restart) replaces later frames
                    ser.truncate(np.nextafter(self.time, -np.inf))
            for ser in series[key].values():       # after a load_state to an earlier time too
                ser.rewind(self.time)
            frame = len(series[key]["particles"])
        except Exception as exc:
            err = exc
    agree(self.comm, err, f"write_vtk({folder!r})")
    frame = self.comm.bcast(frame, root=0)
    stem = f"{frame:06d}"
    x, r, data = _piece_data(self)
    p0, p1, cdata = _contact_rows(self)
    has_bonds = bool(self.comm.allreduce(int(self.local.bonds.n), op=_op("max")))
    err = None
    try:
        vtk.write_particles_vtu(os.path.join(folder, f"particles_{stem}_{self.rank}.vtu"), x, r, data)
        vtk.write_contacts_vtu(os.path.join(folder, f"contacts_{stem}_{self.rank}.vtu"), p0, p1, cdata)
        if has_bonds:
            b0, b1, bdata = _bond_rows(self)
            vtk.write_contacts_vtu(os.path.join(folder, f"bonds_{stem}_{self.rank}.vtu"), b0, b1, bdata)
    except Exception as exc:
        err = exc
    agree(self.comm, err, f"write_vtk({folder!r})")
    walls = self.walls
    lo, hi = _bounds(self) if walls.n else (None, None)
    time = self.time
    err = None
    if self.rank == 0:
        try:
            pvd = series[key]
            pieces = [f"particles_{stem}_{q}.vtu" for q in range(self.size)]
            write_pvtu(os.path.join(folder, f"particles_{stem}.pvtu"), pieces,
                       pvtu_arrays({"radius": r, **data}))
            pvd["particles"].add(time, f"particles_{stem}.pvtu")
            pieces = [f"contacts_{stem}_{q}.vtu" for q in range(self.size)]
            write_pvtu(os.path.join(folder, f"contacts_{stem}.pvtu"), pieces, {},
                       pvtu_arrays(cdata))
            pvd["contacts"].add(time, f"contacts_{stem}.pvtu")
            if walls.n:
                name = f"walls_{stem}.vtu"
                vtk.write_walls_vtu(os.path.join(folder, name), walls.point, walls.normal, lo, hi,
                                    {"force": walls.force, "velocity": walls.velocity})
                pvd["walls"].add(time, name)
            for kind, present in (("facets", self.facets.n > 0), ("bonds", has_bonds)):
                if present and kind not in pvd:
                    pvd[kind] = PVDSeries(os.path.join(folder, f"{kind}.pvd"))
                    pvd[kind].truncate(np.nextafter(time, -np.inf))
                elif present:
                    pvd[kind].rewind(time)
            if self.facets.n:
                fs = self.facets
                name = f"facets_{stem}.vtu"
                vtk.write_facets_vtu(os.path.join(folder, name), fs.vertices, fs.triangles,
                                     {"force": fs.force, "mesh": fs.facet_mesh.astype(np.float64)})
                pvd["facets"].add(time, name)
            if has_bonds:
                pieces = [f"bonds_{stem}_{q}.vtu" for q in range(self.size)]
                write_pvtu(os.path.join(folder, f"bonds_{stem}.pvtu"), pieces, {}, pvtu_arrays(bdata))
                pvd["bonds"].add(time, f"bonds_{stem}.pvtu")
        except Exception as exc:
            err = exc
    agree(self.comm, err, f"write_vtk({folder!r})")
    return os.path.join(folder, f"particles_{stem}.pvtu")


def attach(cls) -> None:
    """Make the functions of this module methods of `cls` (:class:`DistributedScene`)."""
    for name, func in (("save_state", save_state), ("load_state", load_state), ("save", save),
                       ("write_vtk", write_vtk)):
        setattr(cls, name, func)
    cls.load = classmethod(load)
