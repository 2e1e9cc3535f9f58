"""Faults of files and runs: bad checkpoints, killed writers, diverged runs, empty VTK frames.

References: the error contract of the project style guide (section *Errors*):
a file that cannot be restored is refused with a ``ValueError``
(:class:`dem_core.io.CheckpointError`) whose message names the file, the item
and the bad value (for per-particle arrays the first bad particle); a run whose
state becomes non-finite stops with a ``FloatingPointError``
(:class:`dem_core.NonFiniteStateError`) naming the array, the particle and the
step. Every case matches the message with a regular expression that contains
the item's name and the bad value. Legitimate inputs get the right answer:

* a scene saved before its first step loads and continues bit for bit like the
  scene never saved (no tolerance: the same floating-point operations);
* a writer killed mid-write (``SIGKILL``) leaves the previous complete file
  (or none), and the next write in the folder removes its temporary file
  (:mod:`coupling.io.atomic`);
* a series without contacts has contact frames that meshio reads (no cell of
  the writer's type, every data array declared).
"""
import os
import signal
import subprocess
import sys
import time

import h5py
import meshio
import numpy as np
import pytest

from coupling.io import atomic_write, remove_stale_temporaries, stale_temporary, write_text
from dem_core import BondParameters, Material, NonFiniteStateError, Scene
from dem_core.cell import PeriodicScene
from coupling.io.checkpoint import read_checkpoint, write_checkpoint
from dem_core.io import (CheckpointError, PVDSeries, write_contacts_vtu, write_facets_vtu, write_particles_vtu, write_walls_vtu)

pytestmark = pytest.mark.bad_input

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
R = 1e-3                                 # sphere radius [m]
MAT = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.4)
BOND = BondParameters(young=5e6, tensile_strength=2e4, shear_strength=2e4)


def box_scene():
    """Eight spheres falling in a box with a moving lid (contacts with walls and each other)."""
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.05)
    ids = s.add_box((-0.004, -0.004, 0.0), (0.004, 0.004, 0.01), MAT)
    s.set_wall_velocity(ids[5], (0.0, 0.0, -0.05))
    x = np.array([-1.05, 1.05]) * R
    c = np.array([[a, b, 0.0012 + 2.1 * R * h] for a in x for b in x for h in range(2)])
    s.add_spheres(c, R, MAT, velocity=np.random.default_rng(1).normal(0.0, 0.05, c.shape))
    return s


def dead_pid():
    """The pid of a process that has exited (and been reaped)."""
    out = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                         capture_output=True, text=True, check=True, timeout=60)
    return int(out.stdout)


# ------------------------------------------------------------------ a box saved before its first step
def test_box_scene_saved_before_first_step_loads_and_continues_bit_for_bit(tmp_path):
    """Once refused: ``scene/wall_reference has shape (0, 3), expected (6, 3)``."""
    a = box_scene()
    a.save(tmp_path / "fresh.h5")
    b = Scene.load(tmp_path / "fresh.h5")
    for s in (a, b):
        s.run(60, progress=False)
    assert a.rebuild_count >= 1
    for group in ("particles", "walls", "contacts"):
        for name, x in getattr(a, group).arrays().items():
            assert np.array_equal(x, getattr(b, group).arrays()[name]), f"{group}/{name}"
    assert (a.time, a.step_count) == (b.time, b.step_count)


# ------------------------------------------------------------------ invalid values in checkpoints
@pytest.fixture(scope="module")
def good_files(tmp_path_factory):
    """Valid checkpoints (after some steps) of a box scene, a periodic scene and one with extensions."""
    folder = tmp_path_factory.mktemp("good")
    box = box_scene()
    box.dt = 0.5 * box.critical_dt()
    box.run(30, progress=False)
    box.save(folder / "box.h5")
    per = PeriodicScene([0.006, 0.006, 0.006], damping=0.1)
    per.add_spheres([[0.001, 0.001, 0.001], [0.003, 0.001, 0.001], [0.001, 0.0031, 0.004]], R, MAT)
    per.velocity_gradient = np.diag([-1.0, -1.0, -1.0])
    per.run(10, progress=False)
    per.save(folder / "periodic.h5")
    ext = Scene(gravity=(0.0, 0.0, -9.81))
    ext.add_facets(np.array([[-0.01, -0.01, 0.0], [0.01, -0.01, 0.0], [0.0, 0.01, 0.0]]),
                   np.array([[0, 1, 2]]), MAT)
    ext.add_spheres([[0.0, 0.0, 1.2 * R], [2 * R, 0.0, 1.2 * R]], R, MAT)
    ext.add_bonds(BOND)
    ext.add_clump([[0.0, 0.004, 1.5 * R], [1.5 * R, 0.004, 1.5 * R]], [R, R], MAT)
    ext.run(10, progress=False)
    ext.save(folder / "extensions.h5")
    return folder


def edited(good_files, tmp_path, source, edit):
    """A copy of `source` changed by ``edit(h5py.File)``."""
    path = tmp_path / f"bad_{source}"
    path.write_bytes((good_files / source).read_bytes())
    with h5py.File(path, "r+") as f:
        edit(f)
    return path


def set_item(name, index, value):
    def edit(f):
        f[name][index] = value
    return edit


def set_attr(name, value):
    def edit(f):
        f.attrs[name] = value
    return edit


def del_attr(name):
    def edit(f):
        del f.attrs[name]
    return edit


def set_group_attr(group, name, value):
    def edit(f):
        f[group].attrs[name] = value
    return edit


VALUE_CASES = [
    # (file, edit, regex of the message)
    ("box.h5", set_item("particles/position", (3, 0), np.nan),
     r"particles/position of particle 3 must be finite, got \[nan, "),
    ("box.h5", set_item("particles/velocity", (1, 2), np.inf),
     r"particles/velocity of particle 1 must be finite, got \[.*, inf\]"),
    ("box.h5", set_item("particles/angular_velocity", (6, 1), -np.inf),
     r"particles/angular_velocity of particle 6 must be finite, got \[.*-inf"),
    ("box.h5", set_item("particles/orientation", (2, 0), np.nan),
     r"particles/orientation of particle 2 must be finite, got \[nan"),
    ("box.h5", set_item("particles/external_force", (5, 0), np.nan),
     r"particles/external_force of particle 5 must be finite, got \[nan"),
    ("box.h5", set_item("particles/radius", 2, -0.0079),
     r"particles/radius of particle 2 must be finite and > 0 m, got -0\.0079"),
    ("box.h5", set_item("particles/radius", 0, 0.0),
     r"particles/radius of particle 0 must be finite and > 0 m, got 0\.0"),
    ("box.h5", set_item("particles/radius", 7, np.nan),
     r"particles/radius of particle 7 must be finite and > 0 m, got nan"),
    ("box.h5", set_item("particles/mass", 3, -1.0),
     r"particles/mass of particle 3 must be finite and > 0 kg, got -1\.0"),
    ("box.h5", set_item("particles/inertia", 1, 0.0),
     r"particles/inertia of particle 1 must be finite and > 0 kg m\^2, got 0\.0"),
    ("box.h5", set_item("particles/temperature", 4, -5.0),
     r"particles/temperature of particle 4 must be finite and > 0 K, got -5\.0"),
    ("box.h5", set_item("walls/point", (2, 1), np.nan),
     r"walls/point of wall 2 must be finite, got \[.*nan"),
    ("box.h5", set_item("walls/normal", 0, [0.0, 0.0, 0.0]),
     r"walls/normal of wall 0 must be a unit vector, got \[0\.0, 0\.0, 0\.0\]"),
    ("box.h5", set_item("walls/velocity", (5, 2), np.inf),
     r"walls/velocity of wall 5 must be finite, got \[.*inf\]"),
    ("box.h5", set_item("contacts/shear", (0, 0), np.nan),
     r"contacts/shear of candidate 0 must be finite, got \[nan"),
    ("box.h5", set_item("gravity", 2, np.nan),
     r"gravity must be 3 finite numbers, got \[0\.0, 0\.0, nan\]"),
    ("box.h5", set_attr("time", np.nan), r"time must be finite and >= 0 s, got nan"),
    ("box.h5", set_attr("dt", -0.5), r"dt must be finite and > 0 s \(or None: not set\), got -0\.5"),
    ("box.h5", set_attr("dt", "0.1"), r"dt must be a number, got '0\.1'"),
    ("box.h5", set_attr("damping", 1.5), r"damping must lie in \[0, 1\), got 1\.5"),
    ("box.h5", set_attr("step_count", -3), r"step_count must be an int >= 0, got -3"),
    ("box.h5", set_attr("step_count", 2.5), r"step_count must be an int, got 2\.5"),
    ("box.h5", set_attr("scene_format_version", 99),
     r"scene_format_version 99; this multigrain reads scene_format_version 1, 2; it was written by "
     r"a newer multigrain: upgrade"),
    ("box.h5", set_attr("scene_format_version", 0),
     r"scene_format_version 0; this multigrain reads scene_format_version 1, 2$"),
    ("box.h5", set_attr("scene_format_version", 1.5), r"scene_format_version 1\.5; this multigrain reads"),
    ("box.h5", set_attr("scene_format_version", "1"), r"scene_format_version '1'; this multigrain reads"),
    ("box.h5", del_attr("scene_format_version"), r"has no scene_format_version item"),
    ("box.h5", set_item("boxes", (0, 5), 9),
     r"boxes must list 6 wall ids in 0\.\.5 per box, got \[\[0, 1, 2, 3, 4, 9\]\]"),
    ("box.h5", set_group_attr("energy", "kinetic", "a lot"),
     r"energy must map names to numbers, got \{.*'kinetic': 'a lot'"),
    ("box.h5", set_group_attr("energy", "heat", 1.0), r"energy must map energy terms .* got \{.*'heat': 1\.0"),
    ("box.h5", set_attr("extra", 1.0), r"unknown state item 'extra'"),
    ("box.h5", set_group_attr("materials/0", "young", -1.0), r"stored materials are invalid: .*young"),
    ("periodic.h5", set_item("cell/hsize", (0, 0), np.nan), r"cell/hsize of row 0 must be finite, got \[nan"),
    ("periodic.h5", set_item("cell/velocity_gradient", (2, 2), np.inf),
     r"cell/velocity_gradient of row 2 must be finite, got \[.*inf\]"),
    ("periodic.h5", set_item("cell/hsize", (0, 0), -0.006), r"cell/hsize is inverted \(det = "),
    ("periodic.h5", set_group_attr("control", "gain", 2.0), r"control/gain must lie in \(0, 1\], got 2\.0"),
    ("periodic.h5", set_item("particles/radius", 1, -1e-3),
     r"particles/radius of particle 1 must be finite and > 0 m, got -0\.001"),
    ("extensions.h5", set_item("bonds/rest", 0, np.nan), r"bonds/rest of bond 0 must be finite, got nan"),
    ("extensions.h5", set_item("clumps/mass", 0, -1.0),
     r"clumps/mass of clump 0 must be finite and > 0 kg, got -1\.0"),
    ("extensions.h5", set_item("facets/vertices", (1, 2), np.nan),
     r"facets/vertices of row 1 must be finite, got \[.*nan\]"),
]


@pytest.mark.parametrize("source, edit, message", VALUE_CASES,
                         ids=[f"{c[0][:-3]}-{c[2][:40]}" for c in VALUE_CASES])
def test_checkpoint_with_invalid_value_is_refused(good_files, tmp_path, source, edit, message):
    path = edited(good_files, tmp_path, source, edit)
    cls = PeriodicScene if source == "periodic.h5" else Scene
    with pytest.raises(CheckpointError, match=rf"bad_{source}.*{message}"):
        cls.load(path)


def test_valid_checkpoints_of_the_value_cases_load(good_files):
    """The cases above differ from a loadable file only by the bad value."""
    Scene.load(good_files / "box.h5")
    PeriodicScene.load(good_files / "periodic.h5")
    s = Scene.load(good_files / "extensions.h5")
    assert s.bonds.n and s.clumps.n and s.facets.n


# ------------------------------------------------------------------ corrupted and truncated files
def flipped(data, position, bit):
    out = bytearray(data)
    out[position] ^= 1 << bit
    return bytes(out)


@pytest.mark.parametrize("fraction", [0.0, 0.02, 0.3, 0.7, 0.99])
def test_truncated_checkpoint_is_refused_naming_the_file(good_files, tmp_path, fraction):
    data = (good_files / "box.h5").read_bytes()
    path = tmp_path / "truncated.h5"
    path.write_bytes(data[:int(fraction * len(data))])
    with pytest.raises(CheckpointError, match=r"truncated\.h5' is corrupted or not a multigrain checkpoint"):
        Scene.load(path)


def test_every_bit_flip_is_refused_or_harmless(good_files, tmp_path):
    """One bit flipped at each of 400 places spread over the file: the load either gives the
    very same data (a flip in unused bytes: header space, free space; about 2 in 3 places) or
    refuses the file naming it (checksummed metadata and attributes, Fletcher-32 checksums of
    the arrays). Never a raw h5py error and never silently different data."""
    data = (good_files / "box.h5").read_bytes()
    reference = read_checkpoint(good_files / "box.h5")
    path = tmp_path / "flipped.h5"
    refused = 0
    for position in np.linspace(0, len(data) - 1, 400).astype(int):
        path.write_bytes(flipped(data, int(position), int(position) % 8))
        try:
            tree = read_checkpoint(path)
        except CheckpointError as error:
            assert "flipped.h5" in str(error)
            refused += 1
            continue
        assert_same_tree(tree, reference, position)
    assert refused >= 80


def assert_same_tree(a, b, where=""):
    """`a` and `b` hold the same items and values (arrays bit for bit)."""
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_same_tree(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            assert_same_tree(x, y, f"{where}/{k}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    else:
        assert a == b or (a != a and b != b), where


def test_bit_flipped_checkpoint_chains_the_hdf5_error(good_files, tmp_path):
    """A flipped bit in an array's data: the checksum fails (once a raw h5py error)."""
    with h5py.File(good_files / "box.h5", "r") as f:
        offset = f["particles/position"].id.get_chunk_info(0).byte_offset
    path = tmp_path / "flipped.h5"
    path.write_bytes(flipped((good_files / "box.h5").read_bytes(), offset + 5, 3))
    with pytest.raises(CheckpointError, match=r"flipped\.h5' is corrupted or not a multigrain "
                                              r"checkpoint") as info:
        Scene.load(path)
    assert info.value.__cause__ is not None


def test_bit_flip_in_a_file_without_checksums_is_refused(tmp_path):
    """A checkpoint in HDF5's oldest format (no checksums, as files written before them) whose
    group B-tree is damaged: h5py raises a RuntimeError or OSError, the loader names the file."""
    path = tmp_path / "old.h5"
    with h5py.File(path, "w", libver="earliest") as f:
        f.attrs["format"] = "multigrain-checkpoint"
        f.attrs["format_version"] = 1
        for k in range(40):
            f[f"group/array_{k:02d}"] = np.arange(3.0)
    data = path.read_bytes()
    signature = data.find(b"TREE")
    assert signature > 0
    path.write_bytes(data[:signature] + b"XXXX" + data[signature + 4:])
    with pytest.raises(CheckpointError, match=r"old\.h5' is corrupted or not a multigrain checkpoint") as info:
        read_checkpoint(path)
    assert isinstance(info.value.__cause__, (RuntimeError, OSError))


# ------------------------------------------------------------------ writers killed mid-write
# The child writes a large file through the shared atomic writer in a loop; the parent kills it
# (SIGKILL: no clean-up runs) while a temporary file of the child exists, i.e. mid-write.
CHILD = r"""
import os, sys
import numpy as np
kind, folder, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
if kind == "hdf5":
    from coupling.io.checkpoint import write_checkpoint
    path = os.path.join(folder, "target.h5")
    def write(k):
        write_checkpoint(path, {"data": {"values": np.full(n, float(k))}, "version": k}, kind="test")
else:
    from dem_core.io.vtk import write_particles_vtu
    path = os.path.join(folder, "target.vtu")
    x = np.random.default_rng(0).random((n, 3))
    def write(k):
        write_particles_vtu(path, x, np.full(n, 1e-3), {"version": np.full(n, float(k))})
k = 0
while True:
    k += 1
    write(k)
"""
SIZES = {"hdf5": 2_000_000, "vtk": 300_000}      # 16 MB and ~10 MB per file
TARGETS = {"hdf5": "target.h5", "vtk": "target.vtu"}


def read_version(kind, path):
    """Version of a complete target file (the same value everywhere), or fail."""
    if kind == "hdf5":
        tree = read_checkpoint(path, kind="test")
        values = tree["data"]["values"]
        version = tree["version"]
    else:
        mesh = meshio.read(path)
        values = mesh.point_data["version"]
        version = int(values[0])
        assert mesh.points.shape == (SIZES[kind], 3)
    assert values.shape == (SIZES[kind],) and np.all(values == version)
    return version


def kill_mid_write(kind, folder, complete_versions, timeout=180.0):
    """Start the writer, wait until it wrote `complete_versions` files and is writing again,
    SIGKILL it; returns (pid, names of its temporary files left)."""
    target = os.path.join(folder, TARGETS[kind])
    proc = subprocess.Popen([sys.executable, "-c", CHILD, kind, str(folder), str(SIZES[kind])], cwd=ROOT,
                            env=dict(os.environ, NUMBA_NUM_THREADS="1"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + timeout
    try:
        while True:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the writer did not reach the state to kill it in"
            temps = [name for name in os.listdir(folder) if f".tmp-{proc.pid}" in name]
            if temps and (complete_versions == 0
                          or os.path.exists(target) and read_version(kind, target) >= complete_versions):
                os.kill(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.002)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=60)
        proc.stderr.close()
    return proc.pid, [name for name in os.listdir(folder) if f".tmp-{proc.pid}" in name]


@pytest.mark.parametrize("complete_versions", [0, 2], ids=["first_write", "later_write"])
@pytest.mark.parametrize("kind", ["hdf5", "vtk"])
def test_killed_writer_leaves_previous_file_and_next_write_removes_its_temporary(
        tmp_path, kind, complete_versions):
    for _ in range(5):            # the kill can land between two writes (no temporary then): retry
        folder = tmp_path / f"try{_}"
        folder.mkdir()
        pid, left = kill_mid_write(kind, folder, complete_versions)
        if left:
            break
    else:
        pytest.fail("the kill never landed mid-write")
    target = folder / TARGETS[kind]
    assert target.exists() or complete_versions == 0
    if target.exists():                                 # the previous complete version
        assert read_version(kind, target) >= complete_versions
        before = target.read_bytes()
    assert all(stale_temporary(name) for name in left)
    write_checkpoint(folder / "next.h5", {"g": {"a": np.zeros(3)}}, kind="test")    # any write in the folder
    assert not [name for name in os.listdir(folder) if ".tmp-" in name]
    if target.exists():
        assert target.read_bytes() == before


# ------------------------------------------------------------------ stale temporary files
def test_only_temporaries_of_dead_processes_are_removed(tmp_path):
    dead = dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        names = {
            f"a.h5.tmp-{dead}": False, f"b.png.tmp-{dead}.png": False,       # stale: removed
            f"c.vtu.tmp-{live.pid}": True, f"d.h5.tmp-{os.getpid()}": True,  # live writers
            f"notes.tmp-{dead}.txt": True,          # ".txt" is not the extension of "notes"
            "e.h5.tmp-abc": True, f"e.h5.tmp{dead}": True, "f.h5": True,     # not temporaries
        }
        for name in names:
            (tmp_path / name).write_bytes(b"partial")
        removed = remove_stale_temporaries(tmp_path)
        assert sorted(os.path.basename(p) for p in removed) == sorted(n for n, keep in names.items() if not keep)
        assert sorted(os.listdir(tmp_path)) == sorted(n for n, keep in names.items() if keep)
    finally:
        live.kill()
        live.wait(timeout=60)


def _scene_one_sphere():
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres([[0.0, 0.0, 0.0]], R, MAT)
    s.dt = 0.1 * s.critical_dt()
    return s


def _manager_checkpoint(folder):
    from coupling import CouplingManager
    m = CouplingManager([_scene_one_sphere()], [], window=1e-6)
    m.checkpoint(folder / "target")


def _manager_record(folder):
    from coupling import CouplingManager
    m = CouplingManager([_scene_one_sphere()], [], window=1e-6)
    m.record(folder / "target", fields=["dem.position"], every=1)
    m.run(n_windows=1, progress=False)


def _openfoam_file(folder):
    from coupling.openfoam.case import write_atomic
    write_atomic(folder / "target", "FoamFile {}\n")


def _bond_events(folder):
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres([[0.0, 0.0, 0.0], [2 * R, 0.0, 0.0]], R, MAT)
    s.add_bonds(BOND)
    s.export_bond_events(folder / "target")


def _network_series(folder):
    from flow import PoreNetwork
    from flow.vtk import NetworkSeries
    from dem_core.packing import random_cloud
    c, r = random_cloud((0, 0, 0), (0.01,) * 3, n=30, radius=6e-4, seed=3)
    net = PoreNetwork.from_packing(c, r, (0, 0, 0), (0.01,) * 3)
    NetworkSeries(folder, name="target").write(0.0, net, np.zeros(net.n_pores))


WRITERS = {
    "write_checkpoint": lambda folder: write_checkpoint(folder / "target", {"g": {"a": np.ones(2)}}, kind="test"),
    "Scene.save": lambda folder: _scene_one_sphere().save(folder / "target"),
    "write_particles_vtu": lambda folder: write_particles_vtu(folder / "target", np.zeros((1, 3)), np.ones(1)),
    "PVDSeries.add": lambda folder: PVDSeries(folder / "target").add(0.0, "x.vtu"),
    "Scene.export_bond_events": _bond_events,
    "CouplingManager.checkpoint": _manager_checkpoint,
    "CouplingManager.record": _manager_record,
    "openfoam write_atomic": _openfoam_file,
    "flow NetworkSeries": _network_series,
    "write_text": lambda folder: write_text(folder / "target", "text"),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_every_writer_removes_stale_temporaries_of_its_folder(tmp_path, writer):
    """A killed run left a partial temporary of the very file and of another one."""
    dead = dead_pid()
    stale = [f"target.tmp-{dead}", f"other.vtu.tmp-{dead}"]
    for name in stale:
        (tmp_path / name).write_bytes(b"partial")
    WRITERS[writer](tmp_path)
    assert not [name for name in os.listdir(tmp_path) if ".tmp-" in name]


def test_atomic_write_keeps_the_extension_for_format_sniffing_writers(tmp_path):
    figure = pytest.importorskip("matplotlib.figure")
    fig = figure.Figure()                 # no pyplot: the backend is left alone
    with atomic_write(tmp_path / "plot.png", keep_extension=True) as tmp:
        assert tmp.endswith(f".png.tmp-{os.getpid()}.png")
        fig.savefig(tmp)
    assert (tmp_path / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert os.listdir(tmp_path) == ["plot.png"]


def test_coupling_imports_no_physics_package():
    """``coupling`` (protocol, manager, shared I/O) is importable without any physics package."""
    code = ("import sys, coupling, coupling.io, coupling.manager; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'dem_core', 'flow', 'thermal', 'fem'}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------ non-finite state in a run
def _isolated_sphere_scene(kind):
    """Spheres with contacts plus an isolated sphere (index 4, far from the others)."""
    if kind == "periodic":
        s = PeriodicScene([0.01, 0.01, 0.01])
        s.add_spheres([[0.001, 0.001, 0.001], [0.0029, 0.001, 0.001], [0.001, 0.0029, 0.001],
                       [0.0029, 0.0029, 0.001], [0.006, 0.006, 0.006]], R, MAT)
        return s
    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_box((-0.01, -0.01, 0.0), (0.01, 0.01, 0.02), MAT)
    s.add_spheres([[0.0, 0.0, R], [1.9 * R, 0.0, R], [0.0, 1.9 * R, R], [1.9 * R, 1.9 * R, R],
                   [0.007, 0.007, 0.01]], R, MAT)
    if kind == "extended":
        s.add_bonds(BOND, ids=[0, 1, 2, 3])
    return s


DRIVERS = ["plain", "extended", "periodic"]


@pytest.mark.parametrize("kind", DRIVERS)
def test_non_finite_force_stops_the_run_naming_particle_and_step(kind):
    """NaN in an external force (set behind the exchange's back): the run stops at the next
    check, a list rebuild (NaN displacements request one) or at the latest the callback every
    10 steps, not after 2000 steps."""
    s = _isolated_sphere_scene(kind)
    s.run(5, progress=False)
    s.particles.external_force[4] = [np.nan, 0.0, 0.0]
    s._external_dirty = True
    calls = []
    s.add_callback(calls.append, every=10)
    with pytest.raises(NonFiniteStateError, match=r"position of particle 4 is not finite \(\[nan, .*\) "
                                                  r"at step (6|7|8|9|10) \(t = "):
        s.run(2000, progress=False)
    assert s.step_count <= 10 and not calls          # no callback saw the NaN state


@pytest.mark.parametrize("kind", DRIVERS)
def test_non_finite_position_is_caught_at_the_rebuild(kind):
    s = _isolated_sphere_scene(kind)
    s.run(5, progress=False)
    s.particles.position[4, 2] = np.inf
    s._need_rebuild = True
    with pytest.raises(FloatingPointError, match=r"position of particle 4 is not finite \(\[.*, inf\]\) "
                                                 r"at step 5 "):
        s.run(10, progress=False)
    assert s.step_count == 5


@pytest.mark.parametrize("kind", DRIVERS)
def test_non_finite_velocity_is_caught_at_the_end_of_step(kind):
    s = _isolated_sphere_scene(kind)
    s.step()
    s.particles.angular_velocity[4, 0] = np.nan
    with pytest.raises(NonFiniteStateError, match=r"angular_velocity of particle 4 is not finite \(\[nan, "
                                                  r".*\) at step 2 "):
        s.step()


def test_non_finite_cell_is_caught():
    s = _isolated_sphere_scene("periodic")
    s.cell.velocity_gradient[0, 1] = np.nan
    with pytest.raises(NonFiniteStateError, match=r"velocity gradient L is not finite \(\[\[0\.0, nan"):
        s.run(3, progress=False)


# ------------------------------------------------------------------ empty VTK frames
EMPTY = {
    "contacts": (lambda p: write_contacts_vtu(p, np.zeros((0, 3)), np.zeros((0, 3)),
                                              {"normal_force": np.zeros(0), "force": np.zeros((0, 3))}),
                 "line", [], ["normal_force", "force"]),
    "particles": (lambda p: write_particles_vtu(p, np.zeros((0, 3)), np.zeros(0), {"velocity": np.zeros((0, 3))}),
                  "vertex", ["radius", "velocity"], []),
    "walls": (lambda p: write_walls_vtu(p, np.zeros((0, 3)), np.zeros((0, 3)), -np.ones(3), np.ones(3),
                                        {"force": np.zeros((0, 3))}),
              "polygon", [], ["normal", "force"]),
    "facets": (lambda p: write_facets_vtu(p, np.eye(3), np.zeros((0, 3)), {"force": np.zeros((0, 3))}),
               "triangle", [], ["force"]),
}


@pytest.mark.parametrize("kind", sorted(EMPTY))
def test_empty_vtk_file_reads_back_with_meshio(tmp_path, kind):
    write, cell_type, point_arrays, cell_arrays = EMPTY[kind]
    path = tmp_path / f"{kind}.vtu"
    write(path)
    mesh = meshio.read(path)
    assert not [b for b in mesh.cells if b.type == cell_type and b.data.shape[1] > 0]
    assert sorted(mesh.point_data) == sorted(point_arrays)
    assert sorted(mesh.cell_data) == sorted(cell_arrays)


def test_every_frame_of_a_series_without_contacts_reads_back_with_meshio(tmp_path):
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_box((0.0, 0.0, 0.0), (0.02, 0.02, 0.02), MAT)
    s.add_spheres([[0.005, 0.005, 0.005], [0.015, 0.015, 0.015]], R, MAT, velocity=(0.01, 0.0, 0.0))
    s.write_vtk(tmp_path)
    s.run(5, progress=False)
    s.write_vtk(tmp_path)
    frames = sorted(name for name in os.listdir(tmp_path) if name.endswith(".vtu"))
    assert len(frames) == 6
    for name in frames:
        mesh = meshio.read(tmp_path / name)
        if name.startswith("contacts"):
            assert mesh.points.shape == (0, 3)
            assert not [b for b in mesh.cells if b.type == "line"]
            assert sorted(mesh.cell_data) == ["force", "normal_force"]
        elif name.startswith("particles"):
            assert mesh.points.shape == (2, 3)
            assert np.array_equal(mesh.point_data["radius"], [R, R])
