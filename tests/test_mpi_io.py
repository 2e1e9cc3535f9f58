"""Checkpoints and VTK output of the distributed scene (dem_core.parallel.io) under mpiexec.

A checkpoint is the serial HDF5 checkpoint of :meth:`Scene.save`, so a run
written on 2 ranks restarts on 1 and on 3 ranks. Tolerance: none (bit for bit).
With one Numba thread per rank the distributed run equals the serial run bit for
bit (each owned sphere sees the serial candidate pairs in the serial order), and
:meth:`Scene.load` restores the candidate lists, contact history and rebuild
schedule exactly, so the restarted runs must reproduce the uninterrupted run's
positions, velocities, spins, contact history and clock exactly; a difference of
one ulp means state was lost in the checkpoint. Only the wall forces, sums over
the ranks' spheres in another order than the serial sum, are compared to a
relative 1e-12 (round-off of a sum of ~100 terms).

The ``.pvtu`` of :meth:`DistributedScene.write_vtk` is read back through VTK's
parallel reader (pyvista): one data set holding every sphere once.
Reference: VTK file formats, parallel XML (PUnstructuredGrid).
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from dem_core.parallel import DistributedScene, SerialComm
from mpi_run import needs_mpi, run_mpi

STEPS_BEFORE, STEPS_AFTER = 120, 120

SCENE = r'''
import numpy as np
from dem_core import Material, Scene


def box_scene():
    """216 polydisperse spheres in a box, random velocities, friction 0.4, gravity, damping."""
    s = Scene(damping=0.2, gravity=(0.0, 0.0, -9.81))
    m = Material(young=5e6, poisson=0.3, density=2500, friction=0.4)
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = 0.0021 * (g + 0.5) + rng.uniform(-2e-4, 2e-4, g.shape)
    s.add_box((0, 0, 0), (0.0126, 0.0126, 0.03), m)
    s.add_spheres(x, rng.uniform(0.0009, 0.00115, len(x)), m, velocity=rng.normal(0, 0.05, (len(x), 3)))
    return s


def final_state(d, path):
    """Rank 0 writes the serial particle and contact arrays of `d` to the .npz `path`."""
    tree = d.to_serial_state() if hasattr(d, "to_serial_state") else d.save_state()
    if getattr(d, "rank", 0) == 0:
        p, c = tree["particles"], tree["contacts"]
        np.savez(path, position=p["position"], velocity=p["velocity"],
                 angular_velocity=p["angular_velocity"], shear=c["shear"], pair_i=c["pair_i"],
                 pair_j=c["pair_j"], clock=np.array([tree["time"], tree["step_count"]]),
                 wall_force=tree["walls"]["force"])
'''

WRITER = SCENE + r'''
import os
from dem_core.parallel import distribute

folder = {folder!r}
d = distribute(box_scene())
dt = 0.5 * d.critical_dt()
d.run({before}, dt, progress=False)
d.save(os.path.join(folder, "checkpoint.h5"))
pvtu = d.write_vtk(os.path.join(folder, "vtk"))
positions = d.gather("position")
if d.rank == 0:
    np.save(os.path.join(folder, "positions_at_checkpoint.npy"), positions)
    print("pvtu", pvtu)
# save_state / load_state in place: 30 steps that are then undone
state = d.save_state()
d.run(30, dt, progress=False)
d.write_vtk(os.path.join(folder, "vtk"))        # a frame the load_state below supersedes
d.load_state(state)
d.write_vtk(os.path.join(folder, "vtk"))        # at the restored time: replaces the later frames
d.run({after}, dt, progress=False)
d.write_vtk(os.path.join(folder, "vtk"))
final_state(d, os.path.join(folder, "uninterrupted.npz"))

# bonds across the ranks' faces and a facet: their VTK
from dem_core import BondParameters
b = Scene(gravity=(0.0, 0.0, -9.81))
m = Material(young=5e6, poisson=0.3, density=2500, friction=0.4)
g = np.stack(np.meshgrid(np.arange(3), np.arange(3), np.arange(6), indexing="ij"), -1).reshape(-1, 3)
b.add_spheres(0.002 * (g + 0.5) + 0.001, 0.001, m)
b.add_bonds(BondParameters(young=5e6, tensile_strength=1e9, shear_strength=1e9), max_gap=1e-6)
b.add_facets([[0.0, 0.0, 0.0005], [0.01, 0.0, 0.0005], [0.0, 0.01, 0.0005]], [[0, 1, 2]], m)
db = distribute(b)
db.run(10, 0.5 * db.critical_dt(), progress=False)
db.write_vtk(os.path.join(folder, "vtk_bonds"))
tree = db.to_serial_state()
if db.rank == 0:
    np.save(os.path.join(folder, "bonds_intact.npy"), np.array([np.sum(tree["bonds"]["state"] == 0)]))
'''

RESTART = SCENE + r'''
import os
from dem_core.parallel import DistributedScene

folder = {folder!r}
d = DistributedScene.load(os.path.join(folder, "checkpoint.h5"))
import sys
sys.stdout.write(f"type {{type(d).__name__}} ranks {{getattr(d, 'size', 1)}}\n")   # one write per rank
dt = 0.5 * d.critical_dt()
d.run({after}, dt, progress=False)
final_state(d, os.path.join(folder, "restart_{ranks}.npz"))
'''


def _same(a, b, where):
    for key in a.files:
        assert a[key].shape == b[key].shape, f"{where}: {key} shapes {a[key].shape} vs {b[key].shape}"
        diff = np.max(np.abs(a[key] - b[key])) if a[key].size else 0.0
        if key == "wall_force":     # a sum over ranks, in another order than the serial sum
            scale = np.max(np.abs(a[key]))
            assert diff <= 1e-12 * scale, f"{where}: wall force differs by {diff!r} (of {scale!r})"
        else:
            assert np.array_equal(a[key], b[key]), f"{where}: {key} differs by up to {diff!r}"


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A 2-rank run: checkpoint after STEPS_BEFORE steps, VTK frames, STEPS_AFTER more steps."""
    if not _mpi():
        pytest.skip("needs MPI")
    folder = tmp_path_factory.mktemp("mpi_io")
    out = run_mpi(WRITER.format(folder=str(folder), before=STEPS_BEFORE, after=STEPS_AFTER), 2,
                  timeout=240)
    return folder, out


def _mpi():
    import mpi_run
    return mpi_run.mpi_available() or mpi_run._on_ci()


@needs_mpi
def test_checkpoint_from_2_ranks_restarts_on_1_and_3_ranks_bit_for_bit(written):
    """Restarts on 1 rank (in this process: the serial Scene) and on 3 ranks continue exactly
    as the uninterrupted 2-rank run, whose own save_state/load_state detour is undone exactly."""
    folder, _ = written
    reference = np.load(folder / "uninterrupted.npz")
    assert reference["clock"][1] == STEPS_BEFORE + STEPS_AFTER
    one = DistributedScene.load(folder / "checkpoint.h5", comm=SerialComm())
    assert type(one).__name__ == "Scene"
    one.run(STEPS_AFTER, 0.5 * one.critical_dt(), progress=False)
    tree = one.save_state()
    p, c = tree["particles"], tree["contacts"]
    np.savez(folder / "restart_1.npz", position=p["position"], velocity=p["velocity"],
             angular_velocity=p["angular_velocity"], shear=c["shear"], pair_i=c["pair_i"],
             pair_j=c["pair_j"], clock=np.array([tree["time"], tree["step_count"]]),
             wall_force=tree["walls"]["force"])
    _same(reference, np.load(folder / "restart_1.npz"), "1 rank")
    out = run_mpi(RESTART.format(folder=str(folder), after=STEPS_AFTER, ranks=3), 3, timeout=240)
    assert out.stdout.count("type DistributedScene ranks 3") == 3
    _same(reference, np.load(folder / "restart_3.npz"), "3 ranks")


@needs_mpi
def test_pvtu_of_2_ranks_opens_as_one_dataset(written):
    """The .pvtu of the 2-rank checkpoint step holds all 216 spheres once (ids 0..215), at the
    gathered positions, from two pieces; the .pvd series lists the two frames of the run (a
    frame written after a save_state is replaced by the frame written at the time load_state
    went back to)."""
    pv = pytest.importorskip("pyvista")
    folder, out = written
    vtk = folder / "vtk"
    assert sorted(f for f in os.listdir(vtk) if f.startswith("particles_000000")) == [
        "particles_000000.pvtu", "particles_000000_0.vtu", "particles_000000_1.vtu"]
    grid = pv.read(vtk / "particles_000000.pvtu")
    assert grid.n_points == 216
    ids = grid.point_data["id"].astype(int)
    assert np.array_equal(np.sort(ids), np.arange(216))
    positions = np.load(folder / "positions_at_checkpoint.npy")
    assert np.array_equal(np.asarray(grid.points), positions[ids])
    assert set(np.unique(grid.point_data["rank"])) == {0.0, 1.0}
    reader = pv.get_reader(vtk / "particles.pvd")
    assert len(reader.time_values) == 2      # the frame written before load_state was replaced
    assert reader.time_values[1] > reader.time_values[0]
    assert pv.read(vtk / "contacts_000000.pvtu").n_cells > 0
    assert (vtk / "walls_000000.vtu").is_file()


@needs_mpi
def test_bonds_and_facets_vtk_of_2_ranks(written):
    """Bonds cut by the ranks' face are drawn once each (the .pvtu holds every intact bond of
    the serial state), the facet mesh once, from rank 0."""
    pv = pytest.importorskip("pyvista")
    folder, _ = written
    vtk = folder / "vtk_bonds"
    intact = int(np.load(folder / "bonds_intact.npy")[0])
    assert intact > 0
    bonds = pv.read(vtk / "bonds_000000.pvtu")
    assert bonds.n_cells == intact
    assert np.all(bonds.cell_data["intact"] == 1.0)
    assert sorted(f for f in os.listdir(vtk) if f.startswith("bonds_000000_")) == [
        "bonds_000000_0.vtu", "bonds_000000_1.vtu"]
    assert pv.read(vtk / "facets_000000.vtu").n_cells == 1
    assert pv.read(vtk / "particles_000000.pvtu").n_points == 54
