"""The coupling manager's HDF5 time series: appended in place, readable after a kill.

References: the contract of :mod:`coupling.io.timeseries` (rows appended to
resizable datasets, ``n_rows`` counts complete rows, a flush per row) and the
manager's restart rule (rows at or after the time of a new row are dropped).
"""
import math
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from coupling import CouplingManager, Exchange, Field
from coupling.io.timeseries import TimeSeries, read_series

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_rows_are_appended_in_place(tmp_path):
    """200 rows: the file is never replaced (same inode), and its size grows by chunks, not
    by copies (below 64 kB for 200 rows of 4 numbers)."""
    path = tmp_path / "s.h5"
    series = TimeSeries(path)
    series.append(0.0, {"window": 0, "scalars/a": 1.0, "fields/p/x": np.zeros((2, 3))})
    inode = os.stat(path).st_ino
    for k in range(1, 200):
        series.append(0.1 * k, {"window": k, "scalars/a": 1.0 + k, "fields/p/x": np.full((2, 3), k)})
        assert os.stat(path).st_ino == inode
    series.close()
    assert os.path.getsize(path) < 64_000
    data = read_series(path)
    assert data["window"].dtype == np.int64 and np.array_equal(data["window"], np.arange(200))
    assert np.array_equal(data["fields/p/x"][:, 0, 0], np.arange(200.0))
    with h5py.File(path, "r") as f:
        assert f.attrs["n_rows"] == 200 and f["time"].maxshape == (None,)


def test_restart_drops_rows_at_or_after_the_new_time(tmp_path):
    """A row at a time already stored replaces that row and every later one."""
    path = tmp_path / "s.h5"
    with TimeSeries(path) as series:
        for k in range(6):
            series.append(float(k), {"v": 10.0 * k})
    with TimeSeries(path) as series:              # a restarted run opens the same file
        series.append(3.0, {"v": -3.0})
        series.append(4.0, {"v": -4.0})
    data = read_series(path)
    assert np.array_equal(data["time"], [0.0, 1.0, 2.0, 3.0, 4.0])
    assert np.array_equal(data["v"], [0.0, 10.0, 20.0, -3.0, -4.0])


def test_torn_row_is_dropped_on_reopen(tmp_path):
    """Datasets extended beyond n_rows (a row torn by a kill) are cut back to n_rows."""
    path = tmp_path / "s.h5"
    with TimeSeries(path) as series:
        for k in range(3):
            series.append(float(k), {"v": float(k), "w": float(-k)})
    with h5py.File(path, "a") as f:               # what a kill between two writes leaves
        f["time"].resize(4, axis=0)
        f["time"][3] = 3.0
        f["v"].resize(4, axis=0)
    assert read_series(path)["v"].shape == (3,)
    with TimeSeries(path) as series:
        series.append(3.0, {"v": 30.0, "w": -30.0})
    data = read_series(path)
    assert np.array_equal(data["v"], [0.0, 1.0, 2.0, 30.0])
    assert np.array_equal(data["w"], [0.0, -1.0, -2.0, -30.0])


def test_columns_are_fixed_by_the_first_row(tmp_path):
    path = tmp_path / "s.h5"
    with TimeSeries(path) as series:
        series.append(0.0, {"v": 1.0, "x": np.zeros(3)})
        with pytest.raises(ValueError, match=r"has no column 'q'"):
            series.append(1.0, {"v": 1.0, "x": np.zeros(3), "q": 2.0})
        with pytest.raises(ValueError, match=r"column 'x' has item shape \(4,\)"):
            series.append(1.0, {"v": 1.0, "x": np.zeros(4)})
        with pytest.raises(ValueError, match=r"lacks the columns \['x'\]"):
            series.append(1.0, {"v": 1.0})
        with pytest.raises(TypeError, match=r"column 'v' must hold real numbers"):
            series.append(1.0, {"v": "a", "x": np.zeros(3)})
    assert read_series(path)["v"].shape == (1,)


WRITER = textwrap.dedent("""
    import math, sys
    sys.path.insert(0, {root!r})
    import numpy as np
    from coupling import CouplingManager, Exchange, Field

    class Counter:
        '''u = number of steps taken (a row is consistent when u == window index).'''
        name = "counter"

        def __init__(self):
            self.exchange = Exchange([Field("u", "points", (3,), "m", False, "r")], {{"points": 4}})

        def max_dt(self):
            return math.inf

        def step(self, dt):
            self.exchange.set("u", self.exchange.array("u") + 1.0)

        def save_state(self):
            return self.exchange.snapshot()

        def load_state(self, state):
            self.exchange.restore(state)

    m = CouplingManager([Counter()], [], window=0.5)
    m.record({path!r}, fields=["counter.u"], scalars={{"t2": lambda mm: 2 * mm.time}}, every=1)
    m.run(10 ** 9, progress=False, callback=lambda mm: print(mm.window_index, flush=True))
""")


def test_killed_writer_leaves_every_flushed_row(tmp_path):
    """SIGKILL a recording run after at least 40 rows: h5py reads the file, it holds at
    least every row reported before the kill (a row is reported after it was flushed), and
    every row is finite and consistent (time = 0.5 window, u = window, t2 = 2 time)."""
    path = str(tmp_path / "series.h5")
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(root=ROOT, path=path))
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
    last = 0
    try:
        for line in proc.stdout:
            last = int(line)
            if last >= 40:
                break
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=60)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL and last >= 40
    data = read_series(path)
    n = data["time"].shape[0]
    assert n >= last
    assert all(np.all(np.isfinite(v)) for v in data.values())
    window = np.arange(1, n + 1)
    assert np.array_equal(data["window"], window)
    assert np.array_equal(data["time"], 0.5 * window)
    assert np.array_equal(data["fields/counter/u"], np.broadcast_to(window[:, None, None], (n, 4, 3)))
    assert np.array_equal(data["scalars/t2"], 2 * data["time"])
    with TimeSeries(path) as series:              # and the file can be continued
        assert series.n_rows == n


def test_fsync_rows_read_back(tmp_path):
    """With fsync=True every row is also fsynced; the rows are the same."""
    path = tmp_path / "s.h5"
    with TimeSeries(path, fsync=True) as series:
        for k in range(3):
            series.append(float(k), {"v": np.arange(2.0) + k})
    assert np.array_equal(read_series(path)["v"], [[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]])
