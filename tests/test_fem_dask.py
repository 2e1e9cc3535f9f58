"""Gauss points on Dask: 1 and 2 workers bitwise identical to serial; worker-kill recovery."""
import os
import signal
import time

import numpy as np
import pytest
import skfem

pytest.importorskip("distributed")

from fem import DaskEvaluator, DruckerPragerPoint, QuasiStaticSolver  # noqa: E402

CONFINED = -1e5 * np.array([1, 1, 1, 0, 0, 0.0])


def _problem(evaluator=None, point=None):
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 2, 7)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 2),
         "left": lambda x: np.isclose(x[0], 0), "right": lambda x: np.isclose(x[0], 1)})
    if point is None:
        point = DruckerPragerPoint(1e7, 0.3, 2e3, np.radians(30), np.radians(5), initial_stress=CONFINED)
    s = QuasiStaticSolver(mesh, point, evaluator=evaluator)
    s.fix("bottom", 1, 0.0)
    s.fix(lambda x: np.isclose(x[:, 0], 0) & np.isclose(x[:, 1], 0), 0, 0.0)
    s.fix("top", 1, -0.06)
    s.traction("left", [1e5, 0.0], proportional=False)
    s.traction("right", [-1e5, 0.0], proportional=False)
    return s


@pytest.fixture(scope="module")
def reference():
    s = _problem()
    s.solve(1.0, n_steps=6)
    assert s.measures()["yielding"].max() == 1.0
    return s


def _assert_same(s, ref):
    np.testing.assert_array_equal(s.displacement_dofs, ref.displacement_dofs)
    np.testing.assert_array_equal(s.stress, ref.stress)
    for k, v in ref.measures().items():
        np.testing.assert_array_equal(s.measures()[k], v)
    assert [r.residuals for r in s.reports] == [r.residuals for r in ref.reports]


@pytest.fixture(scope="module")
def two_workers():
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=50) as cluster, Client(cluster) as client:
        yield client


def _worker_settings():
    import dask
    import numba
    return (numba.get_num_threads(), dask.config.get("distributed.worker.profile.enabled"),
            os.environ.get("MALLOC_TRIM_THRESHOLD_"))


def test_dask_one_worker_bitwise_identical_to_serial(reference):
    """One worker: the points live in one actor in another process; exact equality. The
    worker runs this process's NUMBA_NUM_THREADS, no statistical profiler and glibc's
    default malloc thresholds."""
    import numba
    with DaskEvaluator(n_workers=1) as ev:
        s = _problem(ev)
        s.solve(1.0, n_steps=6)
        _assert_same(s, reference)
        assert ev.timing["updates"] == ev.timing["calls"] * s.n_gauss
        # CPU time of the point loops: positive, at most their wall time (one thread each)
        assert 0 < ev.timing["compute_cpu_s"] <= ev.timing["compute_s"] + 1e-3
        (threads, profiling, trim), = ev.client.run(_worker_settings).values()
        assert threads == ev.worker_numba_threads == numba.config.NUMBA_NUM_THREADS
        assert profiling is False
        if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
            assert trim is None


@pytest.mark.parametrize("chunks", [1, 3])
def test_dask_two_workers_bitwise_identical_to_serial(reference, two_workers, chunks):
    """Each point is computed alone from its own committed state, so 2 workers and any number
    of chunks give bit for bit the serial (and 1-worker) result (tolerance: exact equality)."""
    with DaskEvaluator(client=two_workers, chunks_per_worker=chunks) as ev:
        s = _problem(ev)
        s.solve(1.0, n_steps=6)
        _assert_same(s, reference)
        assert len(set(ev._workers)) == 2 and len(ev._chunks) == 2 * chunks


@pytest.mark.parametrize("backup_every, noticed", [(2, False), (None, False), (None, True)])
def test_worker_kill_recovers_from_last_committed_state(reference, backup_every, noticed):
    """SIGKILL of a worker after step 3: its points are rebuilt on a live worker from the last
    backup (or the factory) plus the recorded committed steps; the run ends bitwise identical.
    With `noticed`, the next call is issued only once the scheduler has dropped the dead worker,
    so the actor proxy itself refuses the call (the case a loaded CI machine hit)."""
    with DaskEvaluator(n_workers=2, backup_every=backup_every) as ev:
        s = _problem(ev)

        def kill(solver, report):
            if len(solver.reports) == 3:
                pids = ev.client.run(os.getpid)
                victim = ev._workers[-1]
                os.kill(pids[victim], signal.SIGKILL)
                deadline = time.monotonic() + 30.0
                while noticed and victim in ev.worker_addresses() and time.monotonic() < deadline:
                    time.sleep(0.01)
                assert not noticed or victim not in ev.worker_addresses()

        s.solve(1.0, n_steps=6, callback=kill)
        assert ev.recoveries >= 1
        _assert_same(s, reference)


class _Brittle(DruckerPragerPoint):
    """Refuses increments above 1.5e-3 (stands for an RVE that explodes under a large increment)."""

    def update(self, de):
        from fem.points import PointFailure
        if np.abs(de).max() > 1.5e-3:
            raise PointFailure("increment too large")
        return super().update(de)


def test_point_failure_on_a_worker_cuts_the_step(two_workers):
    """A PointFailure raised inside a worker reaches the solver as such: the step is cut and
    the run ends bitwise equal to the serial run with the same cuts."""
    def make(ev=None):
        return _problem(ev, _Brittle(1e7, 0.3, 2e3, np.radians(30), np.radians(5), initial_stress=CONFINED))
    ref = make()
    ref.solve(1.0, n_steps=2)
    assert sum(r.cuts for r in ref.reports) >= 1
    with DaskEvaluator(client=two_workers) as ev:
        s = make(ev)
        s.solve(1.0, n_steps=2)
        _assert_same(s, ref)
