"""Bad input to the MPI layer (dem_core.parallel): clear errors, never a hang at a collective."""
import re
import sys

import numpy as np
import pytest

from dem_core.parallel import Partition, rcb_partition, require_mpi, world
from mpi_run import needs_mpi, run_mpi

pytestmark = pytest.mark.bad_input

HINT = re.escape("pip install 'multigrain[mpi]'")


def _cloud(n=20, seed=0):
    return np.random.default_rng(seed).random((n, 3))


def _with(index, value, n=20):
    x = _cloud(n)
    x[index] = value
    return x


@pytest.mark.parametrize("positions, n_parts, kwargs, error, match", [
    (_cloud(3), 4, {}, ValueError, r"fewer particles \(3\) than ranks \(4\)"),
    (np.zeros((0, 3)), 1, {}, ValueError, r"fewer particles \(0\) than ranks \(1\)"),
    (_cloud(), 0, {}, ValueError, r"n_parts must be >= 1, got 0"),
    (_cloud(), 2.5, {}, TypeError, r"n_parts must be an integer, got 2.5"),
    (_cloud(), "2", {}, TypeError, r"n_parts must be an integer, got '2'"),
    (_with(7, np.nan), 2, {}, ValueError, r"positions must be finite, got \[nan.*at index 7"),
    (_with(11, np.inf), 2, {}, ValueError, r"positions must be finite, got \[inf.*at index 11"),
    (_cloud()[:, :2], 2, {}, ValueError, r"positions must have shape \(n, 3\), got \(20, 2\)"),
    (np.full((20, 3), "a"), 2, {}, TypeError, r"positions must be real numbers.*string"),
    (np.zeros((4, 3)), 2, {}, ValueError, r"cannot split 4 particles into 2 ranks: their positions coincide"),
    (_cloud(), 6, {"grid": (2, 2, 2)}, ValueError, r"grid \(2, 2, 2\) has 8 cells, not the 6 ranks"),
    (_cloud(), 3, {"grid": (2, 2, 1)}, ValueError, r"grid \(2, 2, 1\) has 4 cells, not the 3 ranks"),
    (_cloud(), 2, {"grid": (2, 1)}, ValueError, r"grid must be three integers.*\(2, 1\)"),
    (_cloud(), 2, {"grid": (2, 1, 0)}, ValueError, r"grid\[2\] must be >= 1, got 0"),
    (_cloud(), 2, {"grid": (2.5, 1, 1)}, TypeError, r"grid\[0\] must be an integer, got 2.5"),
    (_cloud(), 2, {"grid": "2x1x1"}, TypeError, r"grid must be three integers \(gx, gy, gz\), got '2x1x1'"),
    (_cloud(), 2, {"weights": np.ones(19)}, ValueError, r"weights must have shape \(20,\).*got \(19,\)"),
    (_cloud(), 2, {"weights": -np.arange(20.0)}, ValueError, r"weights must be >= 0, got -19.0 at index 19"),
    (_cloud(), 2, {"weights": np.r_[np.ones(19), np.nan]}, ValueError, r"weights must be finite, got nan at index 19"),
    (_cloud(), 2, {"weights": ["a"] * 20}, TypeError, r"weights must be real numbers.*string"),
])
def test_rcb_partition_refuses(positions, n_parts, kwargs, error, match):
    with pytest.raises(error, match=match):
        rcb_partition(positions, n_parts, **kwargs)


@pytest.mark.parametrize("call, error, match", [
    (lambda p: p.locate(np.zeros((2, 2))), ValueError, r"positions must have shape \(n, 3\), got \(2, 2\)"),
    (lambda p: p.locate([[0.0, np.nan, 0.0]]), ValueError, r"positions must be finite.*at index 0"),
    (lambda p: p.neighbours(_cloud(), -1e-3), ValueError, r"reach must be >= 0 m, got -0.001"),
    (lambda p: p.neighbours(_cloud(), np.ones(3)), ValueError, r"reach must be a scalar or have shape \(20,\), got shape \(3,\)"),
    (lambda p: p.neighbours(_cloud(), np.nan), ValueError, r"reach must be finite, got nan"),
    (lambda p: p.counts([0, 1, 2]), ValueError, r"owner must lie in \[0, 2\), got 2"),
    (lambda p: p.counts([0, -1]), ValueError, r"owner must lie in \[0, 2\), got -1"),
    (lambda p: p.counts([0.0, 1.0]), TypeError, r"owner must be a 1-d integer array, got dtype float64"),
    (lambda p: Partition.imbalance([]), ValueError, r"counts must be a non-empty 1-d array, got shape \(0,\)"),
])
def test_partition_queries_refuse(call, error, match):
    with pytest.raises(error, match=match):
        call(rcb_partition(_cloud(), 2))


def _tree(**changes):
    tree = rcb_partition(_cloud(), 3).to_tree()
    for key, value in changes.items():
        if value is None:
            del tree[key]
        else:
            tree[key] = value
    return tree


@pytest.mark.parametrize("tree, match", [
    (_tree(cut=None), r"partition tree misses cut"),
    (_tree(n_parts=4), r"partition tree: lo must have shape \(4, 3\), got \(3, 3\)"),
    (_tree(left=np.zeros(2, dtype=np.int32)), r"partition tree: left must have shape \(5,\), got \(2,\)"),
    (_tree(axis=np.array([5, -1, 0, -1, -1], dtype=np.int32)), r"do not form a cut tree"),
    (_tree(part=np.array([-1, 0, -1, 0, 1], dtype=np.int32)), r"do not form a cut tree"),
])
def test_partition_from_tree_refuses(tree, match):
    """A checkpoint's partition that is not a cut tree with n_parts leaves."""
    with pytest.raises(ValueError, match=match):
        Partition.from_tree(tree)


def _hide_mpi4py(monkeypatch):
    """Make ``from mpi4py import MPI`` fail as it does when mpi4py is not installed."""
    for name in ("mpi4py", "mpi4py.MPI"):
        monkeypatch.setitem(sys.modules, name, None)


def _serial_environment(monkeypatch):
    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MV2_COMM_WORLD_SIZE",
                 "MPI_LOCALNRANKS", "SLURM_STEP_ID", "SLURM_NTASKS"):
        monkeypatch.delenv(name, raising=False)


@pytest.mark.parametrize("missing", ["mpi4py"])
def test_require_mpi_without_mpi4py_gives_install_hint(monkeypatch, missing):
    """MPI not installed: ImportError with the pip line, chained to the original error."""
    _hide_mpi4py(monkeypatch)
    with pytest.raises(ImportError, match=rf"needs {missing} and an MPI library: {HINT}") as info:
        require_mpi()
    assert isinstance(info.value.__cause__, ImportError)


@pytest.mark.parametrize("variable, size", [("PMI_SIZE", "2"), ("OMPI_COMM_WORLD_SIZE", "4"),
                                            ("PMIX_SIZE", "3")])
def test_world_under_mpiexec_without_mpi4py_raises(monkeypatch, variable, size):
    """Launched on several ranks without mpi4py: an error, not n copies of the serial run."""
    _serial_environment(monkeypatch)
    monkeypatch.setenv(variable, size)
    _hide_mpi4py(monkeypatch)
    with pytest.raises(ImportError, match=HINT):
        world()


@needs_mpi
def test_real_mpiexec_without_mpi4py_raises_on_every_rank():
    """Under a real `mpiexec -n 2` with mpi4py hidden, every rank gets the ImportError."""
    out = run_mpi("""
        import sys
        sys.modules["mpi4py"] = None
        sys.modules["mpi4py.MPI"] = None
        from dem_core.parallel import world
        try:
            world()
        except ImportError as err:
            line = f"refused: {err}"
        else:
            line = "ran serially"
        sys.stdout.write(line.replace("\\n", " ") + "\\n")     # one write: lines do not interleave
    """, 2)
    lines = [line for line in out.stdout.splitlines() if line.startswith(("refused", "ran"))]
    assert len(lines) == 2 and all(line.startswith("refused:") and "multigrain[mpi]" in line
                                   for line in lines), out.stdout


# ------------------------------------------------------------- the scene on 2 ranks
BAD_SCENES = r'''
import os
import sys
import numpy as np
from coupling.io import write_checkpoint
from dem_core import Material, Scene
from dem_core.parallel import DistributedScene, distribute, rcb_partition, world

comm = world()
rank = comm.rank
folder = {folder!r}


def scene(n=40, extra=0):
    s = Scene(gravity=(0.0, 0.0, -9.81))
    m = Material(young=5e6, poisson=0.3, density=2500, friction=0.4)
    rng = np.random.default_rng(2)
    x = rng.random((n + extra, 3)) * 0.02
    s.add_spheres(x, 5e-4, m)
    s.add_box((-0.001, -0.001, -0.001), (0.021, 0.021, 0.021), m)
    return s


def case(name, func):
    try:
        func()
    except Exception as err:
        line = f"{{name}}|{{rank}}|{{type(err).__name__}}|{{err}}".replace("\n", " ")
    else:
        line = f"{{name}}|{{rank}}|none|"
    sys.stdout.write(line + "\n")     # one write: the ranks' lines do not interleave
    sys.stdout.flush()
    comm.barrier()


good = distribute(scene())
good.save(os.path.join(folder, "good.h5"))
write_checkpoint(os.path.join(folder, "other_kind.h5"), {{"x": np.zeros(3)}}, kind="flow.network")
open(os.path.join(folder, "a_file"), "w").close()

case("different_scenes", lambda: distribute(scene(extra=rank)))
case("fewer_particles", lambda: distribute(scene(n=1)))
case("grid_not_ranks", lambda: distribute(scene(), grid=(3, 1, 1)))
case("partition_parts", lambda: distribute(scene(), partition=rcb_partition(scene().particles.position, 3)))
case("state_of_a_rank", lambda: good.load_state(good.local.save_state()))
case("state_not_scene", lambda: good.load_state({{"particles": {{"position": np.zeros(3)}}}}))
case("save_missing_folder", lambda: good.save(os.path.join(folder, "missing", "x.h5")))
case("load_missing_file", lambda: DistributedScene.load(os.path.join(folder, "missing.h5")))
case("load_missing_on_rank_1", lambda: DistributedScene.load(
    os.path.join(folder, "good.h5" if rank == 0 else "missing.h5")))
case("load_other_kind", lambda: DistributedScene.load(os.path.join(folder, "other_kind.h5")))
case("vtk_folder_is_a_file", lambda: good.write_vtk(os.path.join(folder, "a_file")))
case("still_working", lambda: good.run(5, progress=False))
'''


@pytest.fixture(scope="module")
def bad_scene_output(tmp_path_factory):
    import mpi_run
    if not (mpi_run.mpi_available() or mpi_run._on_ci()):
        pytest.skip("needs MPI")
    folder = tmp_path_factory.mktemp("bad_mpi")
    out = run_mpi(BAD_SCENES.format(folder=str(folder)), 2, timeout=180)
    rows = {}
    for line in out.stdout.splitlines():
        parts = line.split("|", 3)
        if len(parts) == 4:
            rows.setdefault(parts[0], {})[int(parts[1])] = (parts[2], parts[3])
    return rows


@needs_mpi
@pytest.mark.parametrize("name, error, match", [
    ("different_scenes", "ValueError", r"ranks built different scenes"),
    ("fewer_particles", "ValueError", r"fewer particles \(1\) than ranks \(2\)"),
    ("grid_not_ranks", "ValueError", r"grid \(3, 1, 1\) has 3 cells, not the 2 ranks"),
    ("partition_parts", "ValueError", r"partition has 3 parts.*2 ranks"),
    ("state_of_a_rank", "ValueError", r"load_state: the ranks passed different state trees.*not a rank's local state"),
    ("state_not_scene", "CheckpointError", r"load_state"),
    ("save_missing_folder", "FileNotFoundError", r"missing"),
    ("load_missing_file", "FileNotFoundError", r"missing\.h5"),
    ("load_missing_on_rank_1", "FileNotFoundError", r"missing\.h5"),
    ("load_other_kind", "CheckpointError", r"'flow\.network' checkpoint, not of a DEM scene"),
    ("vtk_folder_is_a_file", "FileExistsError", r"a_file"),
])
def test_distributed_scene_refuses_on_every_rank(bad_scene_output, name, error, match):
    """Each bad call raises the same error class on both ranks (none waits at a collective:
    the script reaches its end), the message naming the value."""
    rows = bad_scene_output[name]
    assert set(rows) == {0, 1}, rows
    for rank, (kind, message) in rows.items():
        assert kind == error, f"rank {rank}: {kind}: {message}"
        assert re.search(match, message), f"rank {rank}: {message}"
    if name == "load_missing_on_rank_1":
        assert "failed on rank 1" in rows[0][1]
    assert bad_scene_output["still_working"] == {0: ("none", ""), 1: ("none", "")}


def _one_sphere_scene():
    from dem_core import Material, Scene

    s = Scene()
    s.add_spheres([[0.0, 0.0, 0.0]], [1e-3], Material(young=1e7, poisson=0.3, density=2500, friction=0.3))
    return s


@pytest.mark.parametrize("args, error, match", [
    ((3,), TypeError, r"name must be a str.*got 3"),
    (("posn",), ValueError, r"no particle array 'posn'; valid: position, velocity"),
    (("position", 1), ValueError, r"root must be an integer in \[0, 0\], got 1"),
    (("position", 0.5), TypeError, r"root must be an integer.*0.5"),
])
def test_serial_gather_refuses_what_the_distributed_one_refuses(args, error, match):
    """Scene.gather, the one-rank form of DistributedScene.gather, checks its arguments alike."""
    with pytest.raises(error, match=match):
        _one_sphere_scene().gather(*args)

