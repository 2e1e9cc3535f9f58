"""Checkpoint / restart of a Scene (``Scene.save`` / ``Scene.load``, HDF5).

Reference: the uninterrupted run. A scene saved after N steps and loaded
again must continue *bit for bit* like the scene that was never saved
(``np.array_equal`` on every particle, wall and contact array, and ``==`` on
time, step count and every energy term): the checkpoint stores every array
exactly and the restarted run executes the same floating-point operations in
the same order (same thread count). No tolerance is allowed.

File contract (``coupling/io/checkpoint.py``): the file is replaced atomically
(nothing named ``*.tmp-*`` is left behind) and a truncated, corrupted or
foreign file is refused with a ``ValueError`` naming the file.
"""
import os

import h5py
import numpy as np
import pytest

from dem_core import BondParameters, Material, Scene
from dem_core.cell import PeriodicScene
from coupling.io.checkpoint import write_checkpoint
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
    # 0.4 of the critical step; a quarter for Hertz-Mindlin with dashpots, whose tangential
    # dashpots are unstable near half the Rayleigh step (dem_core.laws.hertz_mindlin)
    s.dt = (0.25 if material.law == "hertz_mindlin" else 0.4) * s.critical_dt()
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
    write_checkpoint(path, {"pores": {"pressure": np.zeros(4)}, "time": 0.0}, kind="flow")
    with pytest.raises(ValueError, match=r"flow.h5.* not of a DEM scene"):
        Scene.load(path)


@pytest.mark.parametrize("missing", ["particles/mass", "contacts/shear", "walls/point", "gravity",
                                     "energy"])
def test_checkpoint_missing_a_dataset_is_refused(tmp_path, checkpoint_bytes, missing):
    path = tmp_path / "partial.h5"
    path.write_bytes(checkpoint_bytes)
    with h5py.File(path, "r+") as f:
        del f[missing]
    with pytest.raises(ValueError, match=rf"partial.h5.*{missing.split('/')[-1]}"):
        Scene.load(path)


@pytest.mark.parametrize("missing", ["damping", "time", "step_count"])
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


# ------------------------------------------------------- every kind of scene, before and after a step
# Reference: the same scene never saved. Whatever ``save`` writes, ``load`` reads, whether the scene
# has taken a step or not (candidate lists not built yet), and the loaded scene continues bit for
# bit: every array of every state, the clock and the rebuild count are identical (no tolerance).
SMALL = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4)
R = 1e-3


def _spheres(s, z0=0.003, k=2):
    """k x k x 2 spheres with small gaps and random velocities (contacts form within steps)."""
    rng = np.random.default_rng(4)
    x = (np.arange(k) - (k - 1) / 2) * 2.1 * R
    c = np.array([[a, b, z0 + 2.1 * R * h] for a in x for b in x for h in range(2)])
    s.add_spheres(c, R, SMALL, velocity=rng.normal(0.0, 0.05, c.shape))


def _box():
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.05)
    ids = s.add_box((-0.004, -0.004, 0.0), (0.004, 0.004, 0.01), SMALL)
    s.set_wall_velocity(ids[5], (0.0, 0.0, -0.05))
    _spheres(s)
    return s


def _wall():
    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_wall((0.0, 0.0, 0.0), (0.0, 0.3, 1.0), SMALL)
    _spheres(s, z0=0.0025)
    return s


def _walls_only():
    s = Scene()
    ids = s.add_box((0.0, 0.0, 0.0), (0.01, 0.01, 0.01), SMALL)
    s.set_wall_velocity(ids[1], (-0.1, 0.0, 0.0))
    s.dt = 1e-5
    return s


def _facets():
    s = Scene(gravity=(0.0, 0.0, -9.81))
    v = np.array([[-0.01, -0.01, 0.0], [0.01, -0.01, 0.0], [0.01, 0.01, 0.001], [-0.01, 0.01, 0.0]])
    s.add_facets(v, np.array([[0, 1, 2], [0, 2, 3]]), SMALL, velocity=(0.0, 0.0, 0.01))
    _spheres(s, z0=0.0012)
    return s


def _mesh():
    import meshio
    s = Scene(gravity=(0.0, 0.0, -9.81))
    quad = meshio.Mesh(np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]),
                       [("quad", np.array([[0, 1, 2, 3]]))])
    s.add_mesh(quad, SMALL, scale=0.01, angular_velocity=(0.0, 0.0, 5.0))
    _spheres(s, z0=0.0012)
    return s


def _bonds():
    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_wall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), SMALL)
    s.add_spheres([[0.0, 0.0, 1.5 * R], [2 * R, 0.0, 1.5 * R], [R, 1.7 * R, 1.5 * R]], R, SMALL,
                  velocity=(0.0, 0.0, -0.1))
    s.add_bonds(BondParameters(young=5e6, tensile_strength=2e4, shear_strength=2e4))
    return s


def _clumps():
    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_wall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), SMALL)
    s.add_clump([[0.0, 0.0, 1.2 * R], [1.5 * R, 0.0, 1.6 * R]], [R, 0.8 * R], SMALL,
                velocity=(0.0, 0.0, -0.1), angular_velocity=(3.0, 0.0, 1.0))
    _spheres(s, z0=0.005)
    return s


def _periodic():
    s = PeriodicScene([0.006, 0.006, 0.006], damping=0.1)
    _spheres(s, z0=0.002)
    s.velocity_gradient = np.diag([-2.0, -2.0, -2.0])
    return s


SCENES = {"box": _box, "wall": _wall, "walls_only": _walls_only, "facets": _facets, "mesh": _mesh,
          "bonds": _bonds, "clumps": _clumps, "periodic": _periodic}


def _state(s):
    out = {"time": np.array(s.time), "step_count": np.array(s.step_count),
           "rebuild_count": np.array(s.rebuild_count)}
    for group in ("particles", "walls", "contacts", "bonds", "clumps", "facets"):
        for name, a in getattr(s, group).arrays().items():
            out[f"{group}/{name}"] = a
    if isinstance(s, PeriodicScene):
        out.update({"cell/hsize": s.cell.hsize, "cell/pair_shift": s.pair_shift})
    return out


@pytest.mark.parametrize("steps_before", [0, 20], ids=["before_first_step", "after_steps"])
@pytest.mark.parametrize("kind", sorted(SCENES))
def test_every_saved_scene_loads_and_continues_bit_for_bit(tmp_path, kind, steps_before):
    a = SCENES[kind]()
    if steps_before:
        a.run(steps_before, progress=False)
    path = tmp_path / f"{kind}.h5"
    a.save(path)
    b = type(a).load(path)
    assert type(b) is type(a)
    for s in (a, b):
        s.run(40, progress=False)
    sa, sb = _state(a), _state(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert sa[key].dtype == sb[key].dtype and sa[key].shape == sb[key].shape, key
        assert np.array_equal(sa[key], sb[key], equal_nan=sa[key].dtype.kind == "f"), key
    if a.particles.n:
        assert a.rebuild_count >= 1 and not np.array_equal(a.particles.position, SCENES[kind]().particles.position)
