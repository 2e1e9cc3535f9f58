"""VTK/PVD output and HDF5 checkpoints of a :class:`fem.solver.QuasiStaticSolver`.

Contract
--------
:func:`write_vtk` appends one data set to two ParaView collections in a folder:

* ``mesh.pvd`` -> ``mesh_<k>.vtu``: the mesh, point data ``displacement``
  (n_nodes, 3) [m]; cell data ``strain``, ``stress`` (Voigt
  ``xx, yy, zz, yz, xz, xy``, engineering shears; [-], [Pa]) and every
  per-point measure, averaged over the Gauss points of the cell with their
  integration weights;
* ``gauss.pvd`` -> ``gauss_<k>.vtu``: one vertex per Gauss point with
  ``strain``, ``stress``, ``weight`` [m^dim] and every measure (``measures()``
  of the points: a generic dict of scalars, e.g. the equivalent plastic
  strain of Drucker–Prager or the void ratio, coordination number, mean
  rotation and fabric anisotropy of an RVE), so a shear band shows at the
  resolution of the integration points.

Both are :class:`coupling.io.pvd.PVDSeries`: an existing series is continued,
and with ``restart`` its entries at or after `time` are dropped first.

:func:`save_checkpoint` writes the whole multiscale state (displacements,
Gauss-point strains and stresses, load factor, step reports, the committed
state of every point: :func:`state_tree`) as one checkpoint of the shared
format (:mod:`coupling.io.checkpoint`, kind ``"fem.solver"``): HDF5 that
h5py alone reads, no pickle, checksummed; :func:`load_checkpoint` checks it
and restores the state into a solver built with the same mesh, order and
material.
Every file is written to a temporary name and renamed
(:func:`coupling.io.atomic.atomic_write`): readers never see half a file.
"""
from __future__ import annotations

import os

import h5py
import meshio
import numpy as np
from skfem.io.meshio import to_meshio

from coupling.io.checkpoint import CheckpointError, read_checkpoint, write_checkpoint
from coupling.io.pvd import PVDSeries, write_vtu


def _cell_average(solver, values: np.ndarray) -> np.ndarray:
    n_el, n_qp = solver.basis.dx.shape
    w = np.asarray(solver.basis.dx)
    v = values.reshape((n_el, n_qp) + values.shape[1:])
    return np.einsum("eq,eq...->e...", w, v) / w.sum(axis=1).reshape((n_el,) + (1,) * (v.ndim - 2))


def _write(path, mesh: meshio.Mesh) -> None:
    write_vtu(path, mesh)


def write_vtk(solver, folder, time: float, restart: bool = False) -> tuple[str, str]:
    """Append the committed state of `solver` at `time` to ``folder/{mesh,gauss}.pvd``.

    Parameters
    ----------
    solver : fem.solver.QuasiStaticSolver
    folder : str or os.PathLike
        Output folder (created if missing).
    time : float
        Time or load factor of the data set (non-decreasing).
    restart : bool
        Drop the entries of existing series at or later than `time` first
        (:meth:`coupling.io.pvd.PVDSeries.rewind`: a new run or a restart
        writing into an old folder); without it the existing series are
        continued and `time` must not precede their last entry.

    Returns
    -------
    (str, str)
        The mesh and Gauss-point VTU files written.
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise NotADirectoryError(f"VTK output folder {folder!r} is a file, not a folder")
    os.makedirs(folder, exist_ok=True)
    mesh_series = PVDSeries(os.path.join(folder, "mesh.pvd"))
    gauss_series = PVDSeries(os.path.join(folder, "gauss.pvd"))
    if restart:
        mesh_series.rewind(time)
        gauss_series.rewind(time)
    measures = solver.measures()
    cell = {"strain": _cell_average(solver, solver.strain), "stress": _cell_average(solver, solver.stress)}
    cell.update({name: _cell_average(solver, v) for name, v in measures.items()})
    m = to_meshio(solver.mesh, point_data={"displacement": solver.displacement},
                  cell_data={name: [v] for name, v in cell.items()}, encode_cell_data=False)
    if m.points.shape[1] == 2:
        m.points = np.column_stack([m.points, np.zeros(len(m.points))])
    mesh_file = os.path.join(folder, mesh_series.frame_name("mesh"))
    _write(mesh_file, m)
    gp = {"strain": solver.strain, "stress": solver.stress,
          "weight": np.asarray(solver.basis.dx).reshape(-1)}
    gp.update(measures)
    cloud = meshio.Mesh(solver.gauss_points, [("vertex", np.arange(solver.n_gauss)[:, None])], point_data=gp)
    gauss_file = os.path.join(folder, gauss_series.frame_name("gauss"))
    _write(gauss_file, cloud)
    mesh_series.add(time, os.path.basename(mesh_file))
    gauss_series.add(time, os.path.basename(gauss_file))
    return mesh_file, gauss_file


#: ``kind`` of a FEM checkpoint (:func:`coupling.io.write_checkpoint`)
KIND = "fem.solver"
#: items of a FEM checkpoint's state tree
_ITEMS = ("load_factor", "order", "intorder", "reports", "mesh/p", "mesh/t", "displacement_dofs",
          "gauss/points", "gauss/strain", "gauss/stress", "gauss/point_states")
#: ``format`` attribute of the FEM checkpoints of older multigrain versions (a pickle inside)
_PICKLE_FORMAT = "multigrain-fem-checkpoint-1"
#: HDF5 user block of those files
_USERBLOCK = 512


def point_states_tree(states: list) -> dict:
    """The committed states of all Gauss points as one state tree.

    Parameters
    ----------
    states : list of dict
        ``evaluator.save_state()``: one state tree per Gauss point.

    Returns
    -------
    dict
        ``layout = "stacked"`` when every state has the same keys and each key
        holds, at every point, an array of one shape and dtype or a scalar of
        one type (``arrays``/``scalars``: one array per key with the points
        along the first axis, e.g. the stresses ``(n, 6)`` [Pa] and equivalent
        plastic strains ``(n,)`` of Drucker–Prager points); else
        ``layout = "list"`` with ``items``, the states themselves (e.g. the
        periodic scenes of DEM RVEs).
    """
    stacked = _stacked(states)
    if stacked is not None:
        return {"layout": "stacked", **stacked}
    return {"layout": "list", "items": list(states)}


def _stacked(states: list) -> dict | None:
    if not states or not all(isinstance(st, dict) for st in states):
        return None
    keys = list(states[0])
    if any(list(st) != keys for st in states):
        return None
    arrays, scalars = {}, {}
    for key in keys:
        values = [st[key] for st in states]
        first = values[0]
        if isinstance(first, np.ndarray):
            if first.dtype.kind not in "biufc" or not all(
                    isinstance(v, np.ndarray) and v.shape == first.shape and v.dtype == first.dtype
                    for v in values):
                return None
            arrays[key] = np.stack(values)
        elif isinstance(first, (bool, int, float, np.bool_, np.integer, np.floating)) and \
                all(type(v) is type(first) for v in values):
            scalars[key] = np.array(values)
            if scalars[key].dtype.kind not in "biuf":
                return None
        else:
            return None
    return {"arrays": arrays, "scalars": scalars}


def point_states_of(tree: dict, path: str = "") -> list:
    """The list of point states stored by :func:`point_states_tree` (new arrays).

    Raises
    ------
    ValueError
        If `tree` is not such a tree (the message starts with `path`).
    """
    layout = tree.get("layout") if isinstance(tree, dict) else None
    if layout == "list" and isinstance(tree.get("items"), list):
        return list(tree["items"])
    if layout != "stacked" or not isinstance(tree.get("arrays"), dict) \
            or not isinstance(tree.get("scalars"), dict):
        raise ValueError(f"{path}'gauss/point_states' is not a tree of point states "
                         f"(layout {layout!r})")
    columns = {**tree["arrays"], **tree["scalars"]}
    sizes = {np.shape(v)[:1] for v in columns.values()}
    if len(sizes) != 1 or not all(isinstance(v, np.ndarray) and v.ndim for v in columns.values()):
        raise ValueError(f"{path}'gauss/point_states' holds arrays of different lengths: "
                         f"{ {k: np.shape(v) for k, v in columns.items()} }")
    n = sizes.pop()[0]
    return [{**{k: np.array(v[g]) for k, v in tree["arrays"].items()},
             **{k: v[g].item() for k, v in tree["scalars"].items()}} for g in range(n)]


def state_tree(solver) -> dict:
    """The multiscale state of `solver` as a state tree (:mod:`coupling.io.checkpoint`).

    Returns
    -------
    dict
        ``load_factor``, ``order``, ``intorder``, ``reports`` (one dict per
        converged step, residual histories as arrays), ``mesh`` (``p``, ``t``
        as scikit-fem stores them), ``displacement_dofs`` [m], and ``gauss``:
        ``points`` [m], ``strain`` [-], ``stress`` [Pa] and ``point_states``
        (:func:`point_states_tree` of the committed point states).
    """
    reports = [{"load_factor": float(r.load_factor), "increment": float(r.increment),
                "iterations": int(r.iterations), "cuts": int(r.cuts),
                "residuals": np.array(r.residuals, dtype=np.float64),
                "failed_residuals": [np.array(f, dtype=np.float64) for f in r.failed_residuals]}
               for r in solver.reports]
    return {"load_factor": float(solver.load_factor), "order": int(solver.order),
            "intorder": int(solver.intorder), "reports": reports,
            "mesh": {"p": np.asarray(solver.mesh.p), "t": np.asarray(solver.mesh.t)},
            "displacement_dofs": np.asarray(solver.displacement_dofs),
            "gauss": {"points": np.asarray(solver.gauss_points), "strain": np.asarray(solver.strain),
                      "stress": np.asarray(solver.stress),
                      "point_states": point_states_tree(solver.evaluator.save_state())}}


def save_checkpoint(solver, path) -> None:
    """Write the multiscale state of `solver` to the checkpoint file `path`, atomically.

    The file is the one checkpoint format of multigrain
    (:func:`coupling.io.write_checkpoint`, kind ``"fem.solver"``) holding
    :func:`state_tree`: HDF5 that h5py alone reads, no pickle, metadata and
    arrays checksummed; temporary file, ``fsync`` and rename.

    Raises
    ------
    FileNotFoundError
        If the folder of `path` does not exist.
    IsADirectoryError
        If `path` is a folder.
    TypeError
        If a point's state is not a state tree (naming the item).
    """
    if os.path.isdir(os.fspath(path)):
        raise IsADirectoryError(f"checkpoint path {os.fspath(path)!r} is a folder; give a file name, "
                                f"e.g. {os.path.join(os.fspath(path), 'state.h5')!r}")
    write_checkpoint(path, state_tree(solver), kind=KIND)


def _item(tree: dict, name: str):
    value = tree
    for part in name.split("/"):
        if not isinstance(value, dict) or part not in value:
            raise KeyError(name)
        value = value[part]
    return value


def _refuse_pickle_format(path: str) -> None:
    """Refuse a FEM checkpoint of an older multigrain (its point states are a pickle, which
    loading must never execute) with a message saying so."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_USERBLOCK)
    except OSError:
        return
    old = head.startswith(b"multigrain-fem-checkpoint sha256")
    if not old:
        try:
            with h5py.File(path, "r") as f:
                old = f.attrs.get("format") in (_PICKLE_FORMAT, _PICKLE_FORMAT.encode())
        except Exception:  # noqa: BLE001 - not readable: read_checkpoint names the problem
            return
    if old:
        raise CheckpointError(f"checkpoint {path!r} is a FEM checkpoint of an older multigrain "
                              f"({_PICKLE_FORMAT!r}), whose point states are a pickle that is not "
                              f"loaded (loading a checkpoint never executes code); re-run to write "
                              f"a new checkpoint")


def load_checkpoint(solver, path) -> None:
    """Restore a checkpoint of :func:`save_checkpoint` into `solver`.

    The file is read with :func:`coupling.io.read_checkpoint` (kind
    ``"fem.solver"``) and checked completely before anything in `solver`
    changes.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    IsADirectoryError
        If `path` is a folder.
    coupling.io.CheckpointError
        A ``ValueError`` naming the file: not HDF5, truncated, corrupted (a
        checksum fails), another kind of checkpoint, a pickle-based FEM
        checkpoint of an older multigrain, or an item missing.
    ValueError
        If the checkpoint was written for a different mesh, order, quadrature
        or material, or holds arrays of the wrong shape or non-finite values;
        the message names the file and what is wrong, and `solver` is then
        unchanged.
    """
    from .solver import StepReport

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r} does not exist")
    if os.path.isdir(path):
        raise IsADirectoryError(f"checkpoint {path!r} is a folder, not a checkpoint file")
    if os.path.getsize(path) == 0:
        raise CheckpointError(f"checkpoint {path!r} is empty (0 bytes), not an HDF5 file")
    _refuse_pickle_format(path)
    tree = read_checkpoint(path, kind=KIND)
    missing = []
    for name in _ITEMS:
        try:
            _item(tree, name)
        except KeyError:
            missing.append(repr(name))
    if missing:
        raise CheckpointError(f"checkpoint {path!r} is incomplete: it lacks {', '.join(missing)}")
    p, t = np.asarray(tree["mesh"]["p"]), np.asarray(tree["mesh"]["t"])
    if p.shape != solver.mesh.p.shape or t.shape != solver.mesh.t.shape or not (
            np.array_equal(t, solver.mesh.t) and np.allclose(p, solver.mesh.p, rtol=0, atol=1e-12 * np.abs(p).max())):
        raise ValueError(f"checkpoint {path!r} was written for a different mesh")
    order, intorder = tree["order"], tree["intorder"]
    if order != solver.order or intorder != solver.intorder:
        raise ValueError(f"checkpoint {path!r} has order/intorder {order}/{intorder}, "
                         f"solver has {solver.order}/{solver.intorder}")
    u = np.asarray(tree["displacement_dofs"])
    strain, stress = np.asarray(tree["gauss"]["strain"]), np.asarray(tree["gauss"]["stress"])
    for name, v, shape in (("displacement_dofs", u, (solver.basis.N,)), ("gauss/strain", strain, (solver.n_gauss, 6)),
                           ("gauss/stress", stress, (solver.n_gauss, 6))):
        if v.shape != shape or v.dtype.kind != "f":
            raise ValueError(f"checkpoint {path!r}: item {name!r} has shape {v.shape} ({v.dtype}), "
                             f"expected {shape} floats")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"checkpoint {path!r}: item {name!r} has non-finite values")
    load_factor = tree["load_factor"]
    if isinstance(load_factor, bool) or not isinstance(load_factor, (int, float)) \
            or not np.isfinite(load_factor):
        raise ValueError(f"checkpoint {path!r}: load_factor is {load_factor!r}")
    try:
        reports = [StepReport(load_factor=float(r["load_factor"]), increment=float(r["increment"]),
                              iterations=int(r["iterations"]), cuts=int(r["cuts"]),
                              residuals=np.asarray(r["residuals"], dtype=np.float64).tolist(),
                              failed_residuals=[np.asarray(f, dtype=np.float64).tolist()
                                                for f in r["failed_residuals"]])
                   for r in tree["reports"]]
    except (KeyError, ValueError, TypeError) as exc:
        raise ValueError(f"checkpoint {path!r}: the step reports cannot be read "
                         f"({type(exc).__name__}: {exc})") from None
    states = point_states_of(tree["gauss"]["point_states"], f"checkpoint {path!r}: ")
    if len(states) != solver.n_gauss:
        raise ValueError(f"checkpoint {path!r} has {len(states)} point states, solver has "
                         f"{solver.n_gauss} Gauss points")
    solver.evaluator.load_state(states)
    solver.displacement_dofs, solver.strain, solver.stress = u, strain, stress
    solver.load_factor, solver.reports = float(load_factor), reports
