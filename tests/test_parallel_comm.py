"""The communicator of a run (dem_core.parallel._mpi): mpi4py's, or the serial stand-in.

Reference: the mpi4py lower-case (pickle-based) collectives on a one-rank
communicator return the value itself (a copy), lists of one for the gathers.
"""
import sys

import numpy as np
import pytest

from dem_core.parallel import SerialComm, reduce_op, under_mpiexec, world


def _hide_mpi4py(monkeypatch):
    for name in ("mpi4py", "mpi4py.MPI"):
        monkeypatch.setitem(sys.modules, name, None)


def test_serial_comm_collectives():
    """Rank 0 of 1; the collectives return copies (as pickling mpi4py does)."""
    comm = SerialComm()
    assert (comm.rank, comm.size, comm.Get_rank(), comm.Get_size()) == (0, 1, 0, 1)
    a = np.arange(3.0)
    out = comm.allreduce(a, op=reduce_op("sum"))
    assert np.array_equal(out, a) and out is not a
    assert comm.bcast({"x": 1}) == {"x": 1}
    assert comm.allgather(5) == [5] and comm.gather(5) == [5]
    assert comm.scatter([7]) == 7 and comm.alltoall([8]) == [8]
    assert comm.reduce(2.5) == 2.5
    assert comm.barrier() is None


def test_world_returns_given_comm():
    comm = SerialComm()
    assert world(comm) is comm


def test_world_without_mpi4py_is_serial(monkeypatch):
    """A serial run without mpi4py gets the one-rank stand-in."""
    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MV2_COMM_WORLD_SIZE",
                 "MPI_LOCALNRANKS", "SLURM_STEP_ID"):
        monkeypatch.delenv(name, raising=False)
    _hide_mpi4py(monkeypatch)
    comm = world()
    assert isinstance(comm, SerialComm)
    assert reduce_op("max") == "MAX"


def test_world_with_mpi4py_is_comm_world():
    MPI = pytest.importorskip("mpi4py.MPI")
    assert world() is MPI.COMM_WORLD
    assert reduce_op("sum") is MPI.SUM


@pytest.mark.parametrize("environ, expected", [
    ({}, False),
    ({"PMI_SIZE": "1", "PMI_RANK": "0"}, False),
    ({"PMI_SIZE": "2", "PMI_RANK": "1"}, True),
    ({"OMPI_COMM_WORLD_SIZE": "4"}, True),
    ({"PMIX_SIZE": "3"}, True),
    ({"MPI_LOCALNRANKS": "2"}, True),
    ({"SLURM_NTASKS": "8"}, False),                       # an allocation, not a job step
    ({"SLURM_NTASKS": "8", "SLURM_STEP_ID": "0"}, True),  # srun python script.py
    ({"PMI_SIZE": "many"}, False),
])
def test_under_mpiexec_reads_launcher_environment(environ, expected):
    assert under_mpiexec(environ) is expected


def _one_sphere_scene():
    from dem_core import Material, Scene

    s = Scene()
    s.add_spheres([[0.0, 0.0, 0.0]], [1e-3], Material(young=1e7, poisson=0.3, density=2500, friction=0.3))
    return s


def test_serial_gather_returns_a_copy():
    """What a one-rank script reads through Scene.gather cannot change the scene."""
    s = _one_sphere_scene()
    x = s.gather("position", root=0)
    x[:] = 1.0
    assert np.array_equal(s.particles.position, np.zeros((1, 3)))
