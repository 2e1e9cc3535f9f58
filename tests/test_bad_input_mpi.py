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
            print("refused:", err)
        else:
            print("ran serially")
    """, 2)
    lines = [line for line in out.stdout.splitlines() if line.startswith(("refused", "ran"))]
    assert len(lines) == 2 and all(line.startswith("refused:") and "multigrain[mpi]" in line
                                   for line in lines), out.stdout
