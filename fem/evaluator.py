r"""Evaluation of all Gauss points, in this process or on Dask workers.

Contract
--------
An evaluator owns the constitutive points of one problem (see
:mod:`fem.points` for the point contract) and applies it to all of them:

``setup(factory, points)``
    Build point ``g`` as ``factory(g, points[g])`` (``points`` (n, 3) [m]).
    With Dask the factory is shipped once and the points are built on the
    workers, so large states (DEM packings) never travel at set-up.
``update(strain_increments) -> (stress, tangent)``
    ``(n, 6)`` increments from the committed states -> ``(n, 6)`` [Pa] and
    ``(n, 6, 6)`` [Pa]; raises :class:`fem.points.PointFailure` if a point does.
``commit()`` / ``rollback()``
    On every point; ``commit`` also records the step for recovery.
``measures() -> dict[str, ndarray (n,)]``
    Union of the points' measures (NaN where a point lacks one).
``save_state() -> list`` / ``load_state(list)``
    Committed states of all points (state trees, :mod:`coupling.io.checkpoint`),
    in Gauss-point order.
``close()``
    Release workers/cluster (context manager as well).

Results never depend on the evaluator or the number of workers: each point
is computed independently from its own committed state, with the same
arithmetic, so 1 and 2 workers agree bit for bit with the serial evaluator
(for points whose arithmetic depends on the Numba thread count, such as DEM
RVEs of at least ``Scene.parallel_threshold`` spheres, every process runs the
same count: the workers inherit ``NUMBA_NUM_THREADS``).

:class:`DaskEvaluator` keeps the points in Dask actors (one per chunk of
points, pinned to a worker, by default one chunk per worker), so the point
states stay on their worker. Per Newton iteration each actor gets one call:
the strain increments of its points go out as one ``(m, 6)`` array and their
stresses ``(m, 6)`` and tangents ``(m, 6, 6)`` come back as arrays; the
client blocks on the calls (no polling loop competing with the workers for
the cores). The workers of its own ``LocalCluster`` run without Dask's
statistical profiler and work stealing, with glibc's default malloc
thresholds and slower system and memory monitors; they inherit this process's
environment, hence its ``NUMBA_NUM_THREADS`` (default: the cores). Recovery: every
``backup_every`` commits the committed states of each chunk are copied to the
client; the strain increments of the commits since that backup are kept on
the client (``(n, 6)`` floats per step). If a worker dies, its chunks are
rebuilt on a live worker from the backup (or from the factory when there is
no backup yet), the recorded committed steps are replayed
(``update`` + ``commit`` each) and the current call is re-issued, so the
lost points continue from their last committed state with bitwise the same
numbers.
"""
from __future__ import annotations

import copy
import math
import os
import pickle
import time
from collections.abc import Callable, Sequence

import numpy as np

from coupling.scheduler import probe_scheduler

from .points import PointFailure


class CopyFactory:
    """Picklable factory returning deep copies of one prototype point."""

    def __init__(self, prototype):
        self.prototype = prototype

    def __call__(self, index: int, x: np.ndarray):
        return copy.deepcopy(self.prototype)


def _check_points(points) -> np.ndarray:
    x = np.asarray(points, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
        raise ValueError(f"points must have shape (n, 3) with n >= 1, got {x.shape}")
    return x


class PointGroup:
    """A list of points evaluated together (the body of a Dask actor).

    Parameters
    ----------
    factory : callable
        ``factory(index, x) -> point``.
    indices : sequence of int
        Global Gauss-point numbers of the group.
    points : ndarray, shape (len(indices), 3)
        Their coordinates [m].
    states : bytes or None
        Pickled committed states to load (recovery), else fresh points.
    """

    def __init__(self, factory, indices, points, states=None):
        self.indices = np.asarray(indices, dtype=np.int64)
        self.points = [factory(int(g), x) for g, x in zip(self.indices, points)]
        for g, p in zip(self.indices, self.points):
            if not all(callable(getattr(p, m, None)) for m in ("update", "commit", "rollback")):
                raise TypeError(f"the point factory returned {type(p).__name__} for Gauss point {int(g)}, "
                                f"not a point with update/commit/rollback")
        if states is not None:
            self.load_state(pickle.loads(states))

    def update(self, strain_increments):
        """Update every point; returns (stress, tangent, compute seconds, CPU seconds)."""
        t0 = time.perf_counter()
        c0 = time.thread_time()
        de = np.asarray(strain_increments, dtype=float)
        n = len(self.points)
        stress = np.empty((n, 6))
        tangent = np.empty((n, 6, 6))
        for k, p in enumerate(self.points):
            try:
                s, d = p.update(de[k])
            except PointFailure as exc:
                raise PointFailure(f"Gauss point {int(self.indices[k])}: {exc}") from None
            stress[k] = s
            tangent[k] = d
        bad = ~(np.isfinite(stress).all(axis=1) & np.isfinite(tangent).all(axis=(1, 2)))
        if bad.any():
            raise PointFailure(f"non-finite stress or tangent at Gauss point(s) {self.indices[bad][:10].tolist()}")
        return stress, tangent, time.perf_counter() - t0, time.thread_time() - c0

    def commit(self, backup=False):
        """Commit every point; with ``backup``, return their committed states pickled."""
        for p in self.points:
            p.commit()
        return pickle.dumps(self.save_state()) if backup else None

    def rollback(self):
        """Discard the trial state of every point."""
        for p in self.points:
            p.rollback()

    def replay(self, steps):
        """Apply committed steps ``[strain_increments, ...]`` (recovery)."""
        for de in steps:
            self.update(de)
            self.commit()

    def measures(self):
        """The scalar measures of each point, one dict per point."""
        return [p.measures() for p in self.points]

    def save_state(self):
        """The committed state of each point, one state tree per point."""
        return [p.save_state() for p in self.points]

    def load_state(self, states):
        """Load committed states, one per point; points with ``check_state`` check all of
        theirs first, so that a refused state changes none of them."""
        if len(states) != len(self.points):
            raise ValueError(f"expected {len(self.points)} point states, got {len(states)}")
        for g, p, s in zip(self.indices, self.points, states):
            if hasattr(p, "check_state"):
                try:
                    p.check_state(s)
                except ValueError as exc:
                    raise ValueError(f"Gauss point {int(g)}: {exc}") from None
        for p, s in zip(self.points, states):
            p.load_state(s)


def _merge_measures(per_point: Sequence[dict]) -> dict[str, np.ndarray]:
    names = sorted({k for m in per_point for k in m})
    return {k: np.array([float(m.get(k, np.nan)) for m in per_point]) for k in names}


class SerialEvaluator:
    """All points in this process, one after the other (the reference)."""

    def __init__(self):
        self.group: PointGroup | None = None
        self.timing = {"update_wall_s": 0.0, "compute_s": 0.0, "compute_cpu_s": 0.0, "updates": 0}

    @property
    def n_points(self) -> int:
        """Number of Gauss points (0 before :meth:`setup`)."""
        return 0 if self.group is None else len(self.group.points)

    def setup(self, factory: Callable, points) -> None:
        """Make one point per row of ``points`` (n, 3) [m] with ``factory(index, x)``."""
        x = _check_points(points)
        self.group = PointGroup(factory, np.arange(len(x)), x)

    def _require_setup(self) -> None:
        if self.n_points == 0:
            raise RuntimeError(f"{type(self).__name__} has no points: call setup(factory, points) first")

    @property
    def _group(self) -> PointGroup:
        self._require_setup()
        return self.group

    def _check_increments(self, strain_increments) -> np.ndarray:
        self._require_setup()
        de = np.asarray(strain_increments, dtype=float)
        if de.shape != (self.n_points, 6):
            raise ValueError(f"strain_increments must have shape ({self.n_points}, 6), got {de.shape}")
        return de

    def update(self, strain_increments):
        """Trial update of every point by its strain increment (n, 6) [-]; returns the
        stresses (n, 6) [Pa] and tangents (n, 6, 6) [Pa]."""
        t0 = time.perf_counter()
        s, d, tc, cpu = self._group.update(self._check_increments(strain_increments))
        self.timing["update_wall_s"] += time.perf_counter() - t0
        self.timing["compute_cpu_s"] += cpu
        self.timing["compute_s"] += tc
        self.timing["updates"] += len(s)
        return s, d

    def commit(self) -> None:
        """Make the trial states of the last :meth:`update` the committed ones."""
        self._group.commit()

    def rollback(self) -> None:
        """Discard the trial states of the last :meth:`update`."""
        self._group.rollback()

    def measures(self) -> dict[str, np.ndarray]:
        """Each scalar measure of the committed states, as an array over the points."""
        return _merge_measures(self._group.measures())

    def save_state(self) -> list:
        """The committed state of every point (a list of state trees)."""
        return self._group.save_state()

    def load_state(self, states) -> None:
        """Load the committed states of :meth:`save_state`, one per point."""
        self._group.load_state(list(states))

    def close(self) -> None:
        """Release the evaluator's resources (nothing here; the Dask cluster or client there)."""
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: address schemes a DaskEvaluator connects to by itself (TLS needs ``client=``);
#: ``inproc`` (a cluster in this process) is not probed
_SCHEMES = ("tcp", "ws", "inproc")


def _check_address(address) -> str:
    """Validate a scheduler address ``scheme://host:port``; returns the scheme."""
    if not isinstance(address, str):
        raise TypeError(f"address must be a string like 'tcp://host:8786', got {type(address).__name__}")
    scheme, sep, loc = address.partition("://")
    if not sep:
        raise ValueError(f"address must be 'scheme://host:port' like 'tcp://host:8786', got {address!r} "
                         f"(no scheme)")
    if scheme not in _SCHEMES:
        raise ValueError(f"address scheme must be one of {list(_SCHEMES)}, got {scheme!r} in {address!r} "
                         f"(for TLS pass client=distributed.Client(address, security=...))")
    if scheme == "inproc":
        return scheme
    if loc.startswith("["):                       # IPv6: [::1]:8786
        close = loc.find("]")
        host, rest = (loc[1:close], loc[close + 1:]) if close > 0 else ("", loc)
        colon, port = rest[:1], rest[1:]
        colon = colon if colon == ":" else ""
    else:
        host, colon, port = loc.rpartition(":")
        if not colon:
            host = loc
        elif ":" in host:
            raise ValueError(f"address {address!r}: write an IPv6 host in brackets, e.g. 'tcp://[::1]:8786'")
    if not host:
        raise ValueError(f"address {address!r} has no host (expected 'scheme://host:port')")
    if not colon:
        raise ValueError(f"address {address!r} has no port (expected 'scheme://host:port', "
                         f"the scheduler listens on 8786 by default)")
    if not (len(port) <= 5 and port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
        raise ValueError(f"address {address!r}: port must be an integer in [1, 65535], got {port!r}")
    return scheme


def _count(name: str, value, none: str = "") -> int:
    """An integer >= 1 (bools and non-integral numbers refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(value) and value == int(value) and value >= 1):
        raise ValueError(f"{name} must be {none}an integer >= 1, got {value!r}")
    return int(value)


def _check_timeout(connect_timeout) -> float:
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float, np.integer, np.floating)):
        raise TypeError(f"connect_timeout must be a number of seconds, got {connect_timeout!r}")
    if not (math.isfinite(connect_timeout) and connect_timeout > 0):
        raise ValueError(f"connect_timeout must be finite and > 0 s, got {connect_timeout!r}")
    return float(connect_timeout)


class DaskEvaluator(SerialEvaluator):
    """Points in Dask actors on a :class:`distributed.LocalCluster` or a remote scheduler.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``"tcp://host:8786"``). ``None`` starts a
        ``LocalCluster`` of `n_workers` single-threaded worker processes.
        Workers of a remote cluster must be able to import multigrain (the
        actors are :class:`PointGroup` objects) and the point factory.
    n_workers : int, optional
        Workers of the local cluster (default 2), single-threaded processes running this process's
        ``NUMBA_NUM_THREADS`` Numba threads each (the variable set before the first Numba
        call: the cores by default); ignored with `address`.
    chunks_per_worker : int, optional
        Actors per worker (default 1); more chunks balance uneven points.
    backup_every : int or None, optional
        Copy committed states to the client every this many commits (default
        10). ``None``: never; recovery then replays every step from the factory.
    connect_timeout : float, optional
        Seconds to wait for the scheduler [s] (default 10), > 0. A probe
        connection must get the scheduler's answer within it (plus 1 s for the
        handshake), then the client connects with the same time-out.
    client : distributed.Client, optional
        Use this client instead (not closed by :meth:`close`).

    Raises
    ------
    ConnectionError
        If no Dask scheduler answers at `address` within `connect_timeout`:
        nothing listens there, the peer is silent, speaks another protocol
        (HTTP) or is a worker; the message names the address, the time-out
        and which of these happened.
    ValueError
        For an address that is not ``scheme://host:port`` (scheme ``tcp``,
        ``ws`` or ``inproc``; port in [1, 65535]), a non-positive time-out or
        counts.
    TypeError
        For an address that is not a string or a time-out that is not a number.
    """

    def __init__(self, address: str | None = None, n_workers: int = 2, chunks_per_worker: int = 1,
                 backup_every: int | None = 10, connect_timeout: float = 10.0, client=None):
        super().__init__()
        from distributed import Client, LocalCluster

        n_workers = _count("n_workers", n_workers)
        self.chunks_per_worker = _count("chunks_per_worker", chunks_per_worker)
        self.backup_every = None if backup_every is None else _count("backup_every", backup_every, "None or ")
        self._own_cluster = self._own_client = None
        #: Numba threads of each worker of the local cluster (None: workers not ours)
        self.worker_numba_threads = None
        if client is not None:
            self.client = client
        elif address is None:
            import dask

            # the workers inherit this process's environment, NUMBA_NUM_THREADS with it
            # (setting it for them through the nanny's env changed it under a running Numba)
            from numba import config

            self.worker_numba_threads = int(config.NUMBA_NUM_THREADS)
            # no statistical profiler sampling the point loops; glibc's own malloc trim and mmap
            # thresholds (Dask sets MALLOC_TRIM_THRESHOLD_, which fixes the mmap threshold too:
            # every large DEM state array is then a fresh mmap, 3x the page faults); no work
            # stealing (the actors are pinned) and slower monitors (an idle cluster took 4 % of
            # a core in this process and 2 % in each worker, 2.7 % and 1.5 % so)
            with dask.config.set({"distributed.worker.profile.enabled": False,
                                  "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                                  "distributed.scheduler.work-stealing": False,
                                  "distributed.admin.system-monitor.interval": "5s",
                                  "distributed.worker.memory.monitor-interval": "1s"}):
                self._own_cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1, processes=True,
                                                 dashboard_address=":0", silence_logs=50)
            self.client = self._own_client = Client(self._own_cluster)
        else:
            scheme = _check_address(address)
            connect_timeout = _check_timeout(connect_timeout)
            if scheme != "inproc":
                probe_scheduler(address, connect_timeout, label="connect_timeout=")
            try:
                self.client = self._own_client = Client(address, timeout=connect_timeout)
            except (OSError, TimeoutError, MemoryError) as exc:
                probed = "it answered a first probe, then " if scheme != "inproc" else ""
                raise ConnectionError(f"cannot reach the Dask scheduler at {address!r} within connect_timeout="
                                      f"{connect_timeout:g} s: {probed}the client failed: "
                                      f"{type(exc).__name__}: {exc}") from None
        self._chunks: list[np.ndarray] = []
        self._actors: list = []
        self._workers: list[str] = []
        self._backup: list[bytes | None] = []
        self._since_backup: list[list] = []
        self._factory = None
        self._x = None
        self._commits = 0
        self.recoveries = 0
        #: seconds between checks that the workers of pending calls are alive
        self.liveness_interval = 0.5
        self.timing.update(overhead_s=0.0, calls=0)

    @property
    def n_points(self) -> int:
        return 0 if self._x is None else len(self._x)

    def worker_addresses(self) -> list[str]:
        """Addresses of the live workers, sorted."""
        return sorted(self.client.scheduler_info()["workers"])

    def _start_actor(self, k: int, worker: str):
        from distributed import wait

        idx = self._chunks[k]
        fut = self.client.submit(PointGroup, self._factory, idx, self._x[idx], self._backup[k],
                                 actor=True, workers=[worker], allow_other_workers=False, pure=False)
        wait(fut)
        with self.client.as_current():      # the proxy binds to the current client: ours
            self._actors[k] = fut.result()
        self._workers[k] = worker
        if self._since_backup[k]:
            self._actors[k].replay([de[idx] for de in self._since_backup[k]]).result()

    def setup(self, factory: Callable, points) -> None:
        self._x = _check_points(points)
        self._factory = factory
        workers = self.worker_addresses()
        if not workers:
            raise ConnectionError("the Dask cluster has no workers")
        n_chunks = min(len(self._x), len(workers) * self.chunks_per_worker)
        self._chunks = [c for c in np.array_split(np.arange(len(self._x)), n_chunks)]
        self._actors = [None] * n_chunks
        self._workers = [""] * n_chunks
        self._backup = [None] * n_chunks
        self._since_backup = [[] for _ in range(n_chunks)]
        # contiguous blocks of chunks per worker
        for k in range(n_chunks):
            self._start_actor(k, workers[k * len(workers) // n_chunks])

    def _recover(self, failed: set[int]) -> None:
        """Rebuild on live workers the actors whose worker is gone and those whose call
        failed (`failed`)."""
        deadline = time.monotonic() + 60.0
        live = self.worker_addresses()
        while not live and time.monotonic() < deadline:
            time.sleep(0.2)
            live = self.worker_addresses()
        if not live:
            raise ConnectionError("all Dask workers were lost")
        lost = sorted({k for k, w in enumerate(self._workers) if w not in live} | set(failed))
        for j, k in enumerate(lost):
            # a failed actor's worker may still be listed for a moment: prefer another one
            others = [w for w in live if w != self._workers[k]] or live
            self._start_actor(k, others[j % len(others)])
        self.recoveries += len(lost)

    def _gather(self, futures) -> tuple[list, set[int], Exception | None]:
        """Results of actor futures (None: not issued), the indices whose worker was lost and
        the last error seen; waits on one pending call at a time for at most
        :attr:`liveness_interval` and then checks the workers, so a dead worker is noticed
        even if its future hangs."""
        results = [None] * len(futures)
        pending = {k for k, f in enumerate(futures) if f is not None}
        lost, error = set(), None
        next_check = time.monotonic() + self.liveness_interval
        while pending:
            # block on one pending call (no busy polling: the cores belong to the workers)
            wait_for = min(pending)
            try:
                futures[wait_for].result(timeout=max(1e-3, next_check - time.monotonic()))
            except PointFailure:
                raise
            except Exception:       # sorted out below: a time-out leaves the future pending
                pass
            for k in [k for k in pending if futures[k].done()]:
                pending.discard(k)
                try:
                    results[k] = futures[k].result()
                except PointFailure:
                    raise
                except (OSError, RuntimeError) as exc:   # the actor's worker is gone
                    lost.add(k)
                    error = exc
            if pending and time.monotonic() >= next_check:
                live = set(self.worker_addresses())
                dead = {k for k in pending if self._workers[k] not in live}
                lost |= dead
                pending -= dead
                next_check = time.monotonic() + self.liveness_interval
        return results, lost, error

    def _call_all(self, method: str, args_of: Callable[[int], tuple]):
        """Call `method` on every actor (in parallel) and gather, recovering lost workers.

        Every method is idempotent with respect to the committed state (``update`` starts
        from it, ``commit``/``rollback`` are no-ops the second time), so after a recovery
        the call is simply re-issued on all actors.
        """
        self._require_setup()
        error = None
        for _ in range(3):
            futures, refused = [], set()
            for k, a in enumerate(self._actors):
                try:
                    futures.append(getattr(a, method)(*args_of(k)))
                except (OSError, RuntimeError) as exc:   # the proxy knows its worker died
                    futures.append(None)
                    refused.add(k)
                    error = exc
            results, lost, gathered_error = self._gather(futures)
            lost |= refused
            error = gathered_error or error
            if not lost:
                return results
            self._recover(lost)
        raise RuntimeError(f"Dask call {method!r} kept failing after worker recovery") from error

    def update(self, strain_increments):
        t0 = time.perf_counter()
        de = self._check_increments(strain_increments)
        self._pending = de.copy()
        results = self._call_all("update", lambda k: (de[self._chunks[k]],))
        stress = np.empty((self.n_points, 6))
        tangent = np.empty((self.n_points, 6, 6))
        compute = []
        cpu = 0.0
        for k, (s, d, tc, c) in enumerate(results):
            cpu += c
            stress[self._chunks[k]] = s
            tangent[self._chunks[k]] = d
            compute.append(tc)
        wall = time.perf_counter() - t0
        self.timing["update_wall_s"] += wall
        self.timing["compute_s"] += float(sum(compute))
        self.timing["compute_cpu_s"] += cpu
        # time not spent computing on the busiest worker: scheduling, serialisation, transfer
        per_worker = {}
        for w, tc in zip(self._workers, compute):
            per_worker[w] = per_worker.get(w, 0.0) + tc
        self.timing["overhead_s"] += max(0.0, wall - max(per_worker.values()))
        self.timing["updates"] += self.n_points
        self.timing["calls"] += 1
        return stress, tangent

    def commit(self) -> None:
        self._commits += 1
        backup = self.backup_every is not None and self._commits % self.backup_every == 0
        pending = self._pending
        # record first: an actor rebuilt during the commit replays this step too
        for k in range(len(self._actors)):
            self._since_backup[k].append(pending)
        results = self._call_all("commit", lambda k: (backup,))
        if backup:
            self._backup = list(results)
            self._since_backup = [[] for _ in self._actors]

    def rollback(self) -> None:
        self._call_all("rollback", lambda k: ())

    def measures(self) -> dict[str, np.ndarray]:
        per_point = [None] * self.n_points
        for k, ms in enumerate(self._call_all("measures", lambda k: ())):
            for g, m in zip(self._chunks[k], ms):
                per_point[g] = m
        return _merge_measures(per_point)

    def save_state(self) -> list:
        states = [None] * self.n_points
        for k, ss in enumerate(self._call_all("save_state", lambda k: ())):
            for g, s in zip(self._chunks[k], ss):
                states[g] = s
        return states

    def load_state(self, states) -> None:
        states = list(states)
        if len(states) != self.n_points:
            raise ValueError(f"expected {self.n_points} point states, got {len(states)}")
        self._call_all("load_state", lambda k: ([states[g] for g in self._chunks[k]],))
        self._backup = [pickle.dumps([states[g] for g in c]) for c in self._chunks]
        self._since_backup = [[] for _ in self._actors]

    def close(self) -> None:
        self._actors = []
        if self._own_client is not None:
            self._own_client.close()
            self._own_client = None
        if self._own_cluster is not None:
            self._own_cluster.close()
            self._own_cluster = None
