"""The mpiexec test runner (tests/mpi_run.py) and the communicator under mpiexec.

Reference: MPI-4.1 standard, MPI_Allreduce (every rank receives the sum) and
MPI_COMM_WORLD (ranks 0..n-1 of one communicator).
"""
import os
import time

import pytest

import mpi_run
from mpi_run import needs_mpi, run_mpi


@needs_mpi
def test_two_ranks_see_comm_world_and_allreduce():
    """Two ranks: world() is COMM_WORLD of size 2, under_mpiexec() is true, allreduce sums."""
    out = run_mpi("""
        from dem_core.parallel import reduce_op, under_mpiexec, world
        comm = world()
        total = comm.allreduce(comm.rank + 1, op=reduce_op("sum"))
        import sys
        sys.stdout.write(f"rank {comm.rank} of {comm.size} under {under_mpiexec()} total {total}\\n")
    """, 2)
    lines = sorted(line for line in out.stdout.splitlines() if line.startswith("rank"))
    assert lines == ["rank 0 of 2 under True total 3", "rank 1 of 2 under True total 3"]


@needs_mpi
def test_failing_rank_fails_the_test_with_its_output():
    """A rank that raises makes run_mpi fail, and the failure shows the traceback."""
    with pytest.raises(pytest.fail.Exception, match=r"(?s)exit status.*ValueError: rank one broke"):
        run_mpi("""
            from dem_core.parallel import world
            if world().rank == 1:
                raise ValueError("rank one broke")
        """, 2)


@pytest.mark.slow
@needs_mpi
def test_hung_collective_is_killed_at_the_timeout():
    """Rank 0 waits at a barrier rank 1 never reaches: killed after the timeout, output kept."""
    start = time.monotonic()
    with pytest.raises(pytest.fail.Exception, match=r"(?s)timed out after 5 s.*waiting"):
        run_mpi("""
            import time
            from dem_core.parallel import world
            comm = world()
            print("waiting", flush=True)
            if comm.rank == 0:
                comm.barrier()
            else:
                time.sleep(300)
        """, 2, timeout=5)
    assert time.monotonic() - start < 60     # not the 300 s of the sleeping rank


def test_needs_mpi_skips_locally_and_fails_on_ci(monkeypatch):
    """Without MPI: a skip mark outside CI, a failing test under CI=true."""
    monkeypatch.setattr(mpi_run, "mpi_available", lambda: False)

    def probe():
        return "ran"

    monkeypatch.delenv("CI", raising=False)
    skipped = mpi_run.needs_mpi(probe)
    names = [m.name for m in skipped.pytestmark]
    assert "mpi" in names and "skip" in names
    monkeypatch.setenv("CI", "true")
    failing = mpi_run.needs_mpi(probe)
    with pytest.raises(pytest.fail.Exception, match=r"CI installs the mpi extra"):
        failing()
    assert "mpi" in [m.name for m in failing.pytestmark]


def test_runner_uses_this_checkout():
    """Scripts import the packages of the checkout the tests run from."""
    assert (mpi_run.ROOT / "dem_core" / "parallel" / "_mpi.py").is_file()
    assert os.path.samefile(mpi_run.ROOT, os.path.join(os.path.dirname(__file__), ".."))
