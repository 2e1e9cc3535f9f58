"""Checkpoint / restart of a Scene (``Scene.save`` / ``Scene.load``, HDF5).

Reference: the uninterrupted run. A scene saved after N steps and loaded
again must continue *bit for bit* like the scene that was never saved
(``np.array_equal`` on every particle, wall and contact array, and ``==`` on
time, step count and every energy term): the checkpoint stores every array
exactly and the restarted run executes the same floating-point operations in
the same order (same thread count). No tolerance is allowed.

File contract (``dem_core/io/hdf5.py``): the file is replaced atomically
(nothing named ``*.tmp-*`` is left behind) and a truncated, corrupted or
foreign file is refused with a ``ValueError`` naming the file.
"""
import os

import h5py
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.io import save_checkpoint
from dem_core.packing import random_cloud

N_BEFORE = 2000
N_AFTER = 500

MATERIALS = {
    "linear_rolling": Material(young=1e6, poisson=0.3, density=2500.0, friction=0.5,
                               rolling_stiffness=0.3, rolling_friction=0.05),
    "hertz_mindlin": Material(young=1e7, poisson=0.3, density=2500.0, friction=0.4,
                              law="hertz_mindlin", restitution=0.7),
    "viscoelastic": Material(young=1e7, poisson=0.3, density=2500.0, friction=0.4,
                             law="viscoelastic", contact_time=2e-4, restitution=0.6),
}


def make_scene(material, seed=0):
    """~400 spheres falling in a box whose lid moves down and one side wall moves in."""
    lo, hi = np.zeros(3), np.array([0.015, 0.015, 0.02])
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(0.8e-3, 1.2e-3), seed=seed)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.05, track_energy=True)
    rng = np.random.default_rng(seed)
    s.add_spheres(centers, radii, material, velocity=rng.normal(0.0, 0.1, (radii.size, 3)))
    ids = s.add_box(lo, hi, material)
    s.set_wall_velocity(ids[5], [0.0, 0.0, -0.2])
    s.set_wall_velocity(ids[1], [-0.05, 0.0, 0.0])
    s.exchange.write("external_force", [1e-6, 0.0, 0.0])
    s.block([0], "xyz", velocity=[0.0, 0.01, 0.0])
    s.dt = 0.4 * s.critical_dt()
    return s


def all_arrays(s):
    out = {}
    for group, state in (("particles", s.particles), ("walls", s.walls), ("contacts", s.contacts)):
        for name, array in state.arrays().items():
            out[f"{group}/{name}"] = array
    return out


def assert_bit_identical(a, b):
    arrays_a, arrays_b = all_arrays(a), all_arrays(b)
    assert arrays_a.keys() == arrays_b.keys()
    for name, x in arrays_a.items():
        y = arrays_b[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y), name
    assert a.time == b.time
    assert a.step_count == b.step_count
    assert a.rebuild_count == b.rebuild_count
    assert a.energy() == b.energy()


@pytest.mark.parametrize("law", sorted(MATERIALS))
def test_restart_continues_bit_for_bit(tmp_path, law):
    path = tmp_path / "restart.h5"
    a = make_scene(MATERIALS[law])
    a.run(N_BEFORE, progress=False)
    # the checkpoint is taken with friction history and moving walls in place
    touching = a.contact_mask()
    assert touching.sum() > 20
    assert np.any(a.contacts.shear[touching] != 0.0)
    a.save(path)
    assert sorted(os.listdir(tmp_path)) == ["restart.h5"]        # atomic: no temporary file left
    a.run(N_AFTER, progress=False)

    b = Scene.load(path)
    assert b.step_count == N_BEFORE
    b.run(N_AFTER, progress=False)
    assert_bit_identical(a, b)
    assert a.energy()["dissipated_friction"] > 0.0
    assert a.energy()["work_walls"] != 0.0


def test_restart_continues_bit_for_bit_with_single_steps(tmp_path):
    """Same with ``step()`` after the restart and a save taken right after a rebuild was flagged."""
    path = tmp_path / "restart.h5"
    a = make_scene(MATERIALS["linear_rolling"], seed=1)
    a.run(N_BEFORE, progress=False)
    a.exchange.write("position", a.exchange.read("position"))     # flags a rebuild
    a.save(path)
    for _ in range(50):
        a.step()
    b = Scene.load(path)
    for _ in range(50):
        b.step()
    assert_bit_identical(a, b)


def test_loaded_scene_equals_saved_scene(tmp_path):
    path = tmp_path / "state.h5"
    a = make_scene(MATERIALS["hertz_mindlin"])
    a.run(100, progress=False)
    a.save(path)
    b = Scene.load(path)
    assert_bit_identical(a, b)
    assert b.materials == a.materials
    assert b.boxes == a.boxes
    assert b.dt == a.dt and b.damping == a.damping and np.array_equal(b.gravity, a.gravity)
    assert b.critical_dt() == a.critical_dt()


def test_save_replaces_existing_file_atomically(tmp_path):
    path = tmp_path / "restart.h5"
    s = make_scene(MATERIALS["linear_rolling"])
    s.run(20, progress=False)
    s.save(path)
    s.run(20, progress=False)
    s.save(path)
    assert sorted(os.listdir(tmp_path)) == ["restart.h5"]
    assert Scene.load(path).step_count == 40


# --------------------------------------------------------------------------- refused files
@pytest.fixture(scope="module")
def checkpoint_bytes(tmp_path_factory):
    path = tmp_path_factory.mktemp("ck") / "good.h5"
    s = make_scene(MATERIALS["linear_rolling"])
    s.run(50, progress=False)
    s.save(path)
    return path.read_bytes()


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_checkpoint_is_refused(tmp_path, checkpoint_bytes, fraction):
    path = tmp_path / "truncated.h5"
    path.write_bytes(checkpoint_bytes[:int(fraction * len(checkpoint_bytes))])
    with pytest.raises(ValueError, match="truncated.h5"):
        Scene.load(path)


def test_checkpoint_with_corrupted_signature_is_refused(tmp_path, checkpoint_bytes):
    data = bytearray(checkpoint_bytes)
    data[0:8] = b"\x00GARBAGE"
    path = tmp_path / "corrupt.h5"
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt.h5"):
        Scene.load(path)


def test_checkpoint_with_corrupted_metadata_is_refused(tmp_path, checkpoint_bytes):
    """Zero the bytes after the superblock (object headers, group B-trees)."""
    data = bytearray(checkpoint_bytes)
    data[96:4096] = bytes(4096 - 96)
    path = tmp_path / "corrupt.h5"
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt.h5"):
        Scene.load(path)


def test_text_file_is_refused(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("not a checkpoint\n")
    with pytest.raises(ValueError, match="notes.h5"):
        Scene.load(path)


def test_foreign_hdf5_file_is_refused(tmp_path):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f["particles/position"] = np.zeros((3, 3))
        f.attrs["format"] = "something-else"
    with pytest.raises(ValueError, match=r"foreign.h5.* not a multigrain checkpoint"):
        Scene.load(path)


def test_checkpoint_of_something_else_is_refused(tmp_path):
    """A valid multigrain checkpoint that is not a DEM scene (e.g. of another solver)."""
    path = tmp_path / "flow.h5"
    save_checkpoint(path, {"pores": {"pressure": np.zeros(4)}}, {"time": 0.0})
    with pytest.raises(ValueError, match=r"flow.h5.* not of a DEM scene"):
        Scene.load(path)


@pytest.mark.parametrize("missing", ["particles/mass", "contacts/shear", "walls/point", "scene/gravity"])
def test_checkpoint_missing_a_dataset_is_refused(tmp_path, checkpoint_bytes, missing):
    path = tmp_path / "partial.h5"
    path.write_bytes(checkpoint_bytes)
    with h5py.File(path, "r+") as f:
        del f[missing]
    with pytest.raises(ValueError, match=rf"partial.h5.*{missing.split('/')[-1]}"):
        Scene.load(path)


@pytest.mark.parametrize("missing", ["damping", "time", "energy"])
def test_checkpoint_missing_an_attribute_is_refused(tmp_path, checkpoint_bytes, missing):
    path = tmp_path / "partial.h5"
    path.write_bytes(checkpoint_bytes)
    with h5py.File(path, "r+") as f:
        del f.attrs[missing]
    with pytest.raises(ValueError, match=rf"partial.h5.*{missing}"):
        Scene.load(path)


def test_checkpoint_with_inconsistent_array_length_is_refused(tmp_path, checkpoint_bytes):
    path = tmp_path / "partial.h5"
    path.write_bytes(checkpoint_bytes)
    with h5py.File(path, "r+") as f:
        radius = f["particles/radius"][...]
        del f["particles/radius"]
        f["particles/radius"] = radius[:-1]
    with pytest.raises(ValueError, match=r"partial.h5.*radius"):
        Scene.load(path)
