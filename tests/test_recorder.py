"""The recorder of named scalar series: appended in place, readable while written and after a kill.

References: the contract of :mod:`coupling.io.recorder` (rows of named scalars in
``yade.plot.addData`` style, NaN for a column absent from a row or not yet
created, datasets extended in place, ``n_rows`` counts the complete rows, a
flush every ``flush_every`` rows, pictures written atomically) and of
``multigrain plot``. The plots are checked on the PNG: it exists, decodes and is
not blank (its pixels vary: a blank figure is one colour).
"""
import csv
import math
import os
import signal
import subprocess
import sys
import textwrap
import warnings

import h5py
import numpy as np
import pytest

from coupling.io import Recorder, plot_record, read_record
from multigrain.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def no_display(monkeypatch):
    """The test machine has no display: matplotlib's Agg backend, PNG output."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg", force=True)


def pixels(path):
    """The PNG at ``path`` as an (h, w, channels) float array in [0, 1]."""
    import matplotlib.image

    return matplotlib.image.imread(os.fspath(path))


def assert_not_blank(path):
    """A drawn plot has dark axes and coloured lines on white: many pixels differ from the
    most common colour (a blank figure has none)."""
    img = pixels(path)[..., :3]
    assert img.shape[0] > 100 and img.shape[1] > 100
    assert float(img.std()) > 0.05
    assert np.count_nonzero(np.any(np.abs(img - img[0, 0]) > 0.2, axis=-1)) > 500


# ------------------------------------------------------------------ rows and columns
def test_rows_read_back_in_order(tmp_path):
    """Every added row comes back, columns in order of appearance, ints exact as floats."""
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        for k in range(5):
            rec.add(step=k, time=0.1 * k, energy=np.float32(k) ** 2)
        assert rec.n_rows == 5 and rec.columns == ["step", "time", "energy"]
    data = read_record(path)
    assert list(data) == ["step", "time", "energy"]
    assert np.array_equal(data["step"], np.arange(5.0))
    assert np.array_equal(data["time"], 0.1 * np.arange(5))
    assert np.array_equal(data["energy"], np.arange(5.0) ** 2)
    assert all(a.dtype == np.float64 for a in data.values())


def test_columns_appearing_later_and_missing_are_nan(tmp_path):
    """yade.plot.addData fills with NaN: a column first given at row 3 is NaN before, a column
    left out of a row is NaN in it, and a NaN value is kept as missing."""
    path = tmp_path / "r.h5"
    with Recorder(path, flush_every=2) as rec:
        for k in range(3):
            rec.add(t=k, a=10 + k)
        rec.add(t=3, b=-1.0)                 # a missing, b appears
        rec.add(t=4, a=14, b=math.nan)
        rec.add(t=5, a=15, b=-5.0)
    data = read_record(path)
    assert list(data) == ["t", "a", "b"]
    assert np.array_equal(data["t"], np.arange(6.0))
    np.testing.assert_array_equal(data["a"], [10, 11, 12, np.nan, 14, 15])
    np.testing.assert_array_equal(data["b"], [np.nan] * 3 + [-1.0, np.nan, -5.0])


def test_rows_are_appended_in_place(tmp_path):
    """The file is never replaced (same inode) nor rewritten: the first data chunk of a column
    stays at its byte offset while 3 x 512 rows are appended, and the size grows by whole chunks
    (256 rows of 2 columns = 4 kB), not by copies: the growth per 512 rows (two chunks per
    column) stays the same to within a B-tree node of each column (~ 10 kB)."""
    path = tmp_path / "r.h5"
    rec = Recorder(path)
    rec.add(t=0.0, e=0.0)
    inode = os.stat(path).st_ino
    with h5py.File(path, "r", locking=False) as f:
        offset = f["columns/t"].id.get_chunk_info(0).byte_offset
    sizes = []
    for block in range(3):
        for k in range(512):
            rec.add(t=512.0 * block + k + 1, e=float(k))
        sizes.append(os.path.getsize(path))
        assert os.stat(path).st_ino == inode
    with h5py.File(path, "r", locking=False) as f:
        assert f["columns/t"].id.get_chunk_info(0).byte_offset == offset
        assert f["columns/t"][0] == 0.0 and f["columns/t"][1536] == 1536.0
    rec.close()
    growth = np.diff(sizes)
    assert np.all(growth > 0)
    assert abs(growth[1] - growth[0]) < 10_000
    assert sizes[-1] < 1537 * 2 * 8 * 2 + 20_000         # no copy of the data ever kept
    assert read_record(path)["t"].shape == (1537,)


def test_read_while_writing_sees_flushed_rows(tmp_path):
    """A reader opening the file while the recorder holds it sees the flushed rows only:
    flush_every=3 puts rows on disk three at a time, close() the rest."""
    path = tmp_path / "r.h5"
    rec = Recorder(path, flush_every=3)
    seen = []
    for k in range(7):
        rec.add(k=k, k2=k * k)
        data = read_record(path)               # no column before the first flush
        seen.append(data["k"].shape[0] if data else 0)
    assert seen == [0, 0, 3, 3, 3, 6, 6]
    assert rec.n_rows == 7 and np.array_equal(rec.data()["k2"], np.arange(7.0) ** 2)
    rec.close()
    assert np.array_equal(read_record(path)["k2"], np.arange(7.0) ** 2)


def test_mode_a_continues_and_mode_w_restarts(tmp_path):
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        rec.add(t=0.0, a=1.0)
    with Recorder(path, mode="a") as rec:
        assert rec.n_rows == 1
        rec.add(t=1.0, b=2.0)
    np.testing.assert_array_equal(read_record(path)["b"], [np.nan, 2.0])
    with Recorder(path) as rec:               # "w": a new series
        rec.add(t=5.0)
    data = read_record(path)
    assert list(data) == ["t"] and np.array_equal(data["t"], [5.0])


def test_fsync_and_a_recorder_never_closed(tmp_path):
    """fsync=True rows read back the same; a recorder dropped without close() still flushes
    its pending rows when it is garbage-collected."""
    with Recorder(tmp_path / "a.h5", fsync=True) as rec:
        rec.add(t=1.0)
        rec.add(t=2.0)
    assert read_record(tmp_path / "a.h5")["t"].tolist() == [1.0, 2.0]
    rec = Recorder(tmp_path / "b.h5", flush_every=10)
    rec.add(t=3.0)
    del rec
    assert read_record(tmp_path / "b.h5")["t"].tolist() == [3.0]


def test_units_stored_on_the_datasets(tmp_path):
    path = tmp_path / "r.h5"
    with Recorder(path, units={"time": "s"}) as rec:
        rec.add(time=1.0, e=2.0)
    with h5py.File(path, "r") as f:
        assert f["columns/time"].attrs["unit"] == "s" and "unit" not in f["columns/e"].attrs
        assert f.attrs["format"] == "multigrain-recorder" and f.attrs["n_rows"] == 1


def test_allow_inf_records_infinities(tmp_path):
    path = tmp_path / "r.h5"
    with Recorder(path, allow_inf=True) as rec:
        rec.add(t=0.0, unbalanced=math.inf)
        rec.add(t=1.0, unbalanced=0.5)
    np.testing.assert_array_equal(read_record(path)["unbalanced"], [math.inf, 0.5])


# ------------------------------------------------------------------ callbacks
def test_callback_records_a_dem_scene(tmp_path):
    """Scene.add_callback(rec.callback(f), every=5): one row after every 5th of 20 steps, the
    step counts 5, 10, 15, 20; a free-falling sphere's z velocity is -g t to within g dt
    (leapfrog: the velocity is the half-step value)."""
    from dem_core import Material, Scene

    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(np.array([[0.0, 0.0, 1.0]]), np.array([1e-3]), Material(1e7, 0.25, 2500.0, 0.3))
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        scene.add_callback(rec.callback(lambda s: {"step": s.step_count, "time": s.time,
                                                   "vz": s.particles.velocity[0, 2]}), every=5)
        scene.run(20, dt=1e-5, progress=False)
    data = read_record(path)
    assert np.array_equal(data["step"], [5, 10, 15, 20])
    np.testing.assert_allclose(data["time"], 1e-5 * data["step"], rtol=1e-12)
    np.testing.assert_allclose(data["vz"], -9.81 * data["time"], atol=9.81 * 1e-5)


def test_callback_records_coupling_windows(tmp_path):
    """CouplingManager.run(callback=rec.callback(f)): one row after each of 4 windows, and a
    callback returning None adds no row (the odd windows here)."""
    from coupling import CouplingManager, Exchange, Field

    class Idle:
        name = "idle"

        def __init__(self):
            self.exchange = Exchange([Field("u", "points", (1,), "m", False, "r")], {"points": 1})

        def max_dt(self):
            return math.inf

        def step(self, dt):
            pass

        def save_state(self):
            return {}

        def load_state(self, state):
            pass

    manager = CouplingManager([Idle()], [], window=0.25)
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        cb = rec.callback(lambda m: {"window": m.window_index, "time": m.time}
                          if m.window_index % 2 == 0 else None)
        manager.run(4, progress=False, callback=cb)
    data = read_record(path)
    assert np.array_equal(data["window"], [2, 4]) and np.array_equal(data["time"], [0.5, 1.0])


# ------------------------------------------------------------------ export and plots
def test_csv_round_trip(tmp_path):
    """CSV of every column: header of names, values read back bit for bit (repr of floats),
    missing values as nan, no temporary file left."""
    path = tmp_path / "r.h5"
    rng = np.random.default_rng(3)
    values = rng.standard_normal((20, 2)) * 10.0 ** rng.integers(-20, 20, (20, 2))
    with Recorder(path) as rec:
        for k, (a, b) in enumerate(values):
            rec.add(k=k, a=a, **({"b": b} if k >= 4 else {}))
        out = rec.to_csv(tmp_path / "r.csv")
    with open(out, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["k", "a", "b"] and len(rows) == 21
    back = np.array([[float(v) for v in row] for row in rows[1:]])
    assert np.array_equal(back[:, 1], values[:, 0])
    assert np.array_equal(back[4:, 2], values[4:, 1]) and np.all(np.isnan(back[:4, 2]))
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.h5"]


def test_plot_writes_a_png_that_is_not_blank(tmp_path):
    path = tmp_path / "r.h5"
    with Recorder(path, units={"t": "s"}) as rec:
        for k in range(50):
            rec.add(t=0.01 * k, e=math.exp(-0.1 * k), f=math.cos(0.2 * k) ** 2 + 0.1)
        png = rec.plot("t", "e", "f", out=tmp_path / "p.png", logy=True)
        assert png == str(tmp_path / "p.png")
        # no display and no out: <file>.png
        assert rec.plot("t", "e", subplots=True) == str(tmp_path / "r.png")
    assert_not_blank(tmp_path / "p.png")
    assert_not_blank(tmp_path / "r.png")
    assert not [p for p in os.listdir(tmp_path) if ".tmp-" in p]


def test_plot_record_of_a_file(tmp_path):
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        for k in range(10):
            rec.add(x=k, y=k * k)
    assert plot_record(path, "x", "y") == str(tmp_path / "r.png")
    assert_not_blank(tmp_path / "r.png")


def test_live_plot_without_display_rewrites_the_png(tmp_path):
    """live=True without a display: the PNG is drawn once rows exist (none yet at the call),
    redrawn as rows come (interval 1e-9 s: every flush) and at close."""
    path = tmp_path / "r.h5"
    png = tmp_path / "live.png"
    rec = Recorder(path)
    assert rec.plot("t", "e", out=png, live=True, interval=1e-9) == str(png)
    assert not png.exists()
    rec.add(t=0.0, e=1.0)
    rec.add(t=1.0, e=3.0)
    first = png.read_bytes()
    rec.add(t=2.0, e=2.0)
    assert png.read_bytes() != first          # redrawn with the third point
    rec.close()
    assert_not_blank(png)


def test_window_with_a_display(tmp_path, monkeypatch):
    """With a display (simulated: display_available() True, the figures drawn by Agg): a live
    plot is a pyplot figure redrawn as rows come (its line holds every row), a figure the user
    closed is not reopened, and a plot that is not live shows the rows so far."""
    import matplotlib.pyplot as plt

    from coupling.io import recorder

    monkeypatch.setattr(recorder, "display_available", lambda: True)
    plt.close("all")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*non-interactive")  # Agg cannot show
        rec = Recorder(tmp_path / "r.h5")
        assert rec.plot("t", "e", live=True, interval=1e-9) is None
        assert plt.get_fignums() == []           # drawn once rows exist
        rec.add(t=0.0, e=1.0)
        rec.add(t=1.0, e=2.0)
        (number,) = plt.get_fignums()
        line = plt.figure(number).axes[0].lines[0]
        assert line.get_xdata().tolist() == [0.0, 1.0] and line.get_ydata().tolist() == [1.0, 2.0]
        plt.close(number)                         # the user closes the window
        rec.add(t=2.0, e=4.0)
        assert plt.get_fignums() == []
        assert rec.plot("t", "e") is None        # shown (blocking with a real display)
        (number,) = plt.get_fignums()
        assert plt.figure(number).axes[0].lines[0].get_ydata().tolist() == [1.0, 2.0, 4.0]
        rec.close()
    plt.close("all")
    assert not (tmp_path / "r.png").exists()


# ------------------------------------------------------------------ command line
def test_cli_plot_writes_png_and_csv(tmp_path, capsys):
    path = tmp_path / "r.h5"
    with Recorder(path) as rec:
        for k in range(30):
            rec.add(time=k * 0.1, a=math.sin(k / 5), b=math.cos(k / 5))
    out, table = tmp_path / "ab.png", tmp_path / "ab.csv"
    assert main(["plot", str(path), "time", "a", "b", "--out", str(out), "--csv", str(table)]) == 0
    printed = capsys.readouterr().out
    assert str(out) in printed and str(table) in printed
    assert_not_blank(out)
    assert table.read_text().splitlines()[0] == "time,a,b"
    assert main(["plot", str(path), "time", "a", "--logy", "--subplots"]) == 0   # no display
    assert_not_blank(tmp_path / "r.png")


# ------------------------------------------------------------------ a killed writer
WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {root!r})
    from coupling.io import Recorder

    rec = Recorder({path!r}, flush_every={flush_every})
    k = 0
    while True:
        row = dict(k=k, twice=2 * k)
        if k >= 10:
            row["late"] = -k                 # a column appearing at row 10
        rec.add(**row)
        k += 1
        if k % {flush_every} == 0:
            print(k, flush=True)             # rows flushed so far
""")


@pytest.mark.parametrize("flush_every", [1, 4])
def test_killed_writer_leaves_every_flushed_row(tmp_path, flush_every):
    """Reads while a writer appends in another process see complete, consistent rows. SIGKILL
    the writer after it reported at least 60 flushed rows: the file reads, holds
    every row reported before the kill and a multiple of flush_every rows, all consistent
    (twice = 2 k, late = -k from row 10, NaN before), and can be continued (mode="a")."""
    path = str(tmp_path / "r.h5")
    script = tmp_path / "writer.py"
    script.write_text(WRITER.format(root=ROOT, path=path, flush_every=flush_every))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    last, reads = 0, []
    try:
        for line in proc.stdout:
            last = int(line)
            if last >= 20 and len(reads) < 5:       # read while the writer appends
                reads.append(read_record(path))
            if last >= 60:
                break
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=60)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL and last >= 60
    for seen in reads:                          # each read: complete, consistent rows
        k = np.arange(seen["k"].shape[0], dtype=float)
        assert k.size >= 20 and np.array_equal(seen["twice"], 2 * seen["k"])
        assert np.array_equal(seen["k"], k) and np.array_equal(seen["late"][10:], -k[10:])
    data = read_record(path)
    n = data["k"].shape[0]
    assert n >= last and n % flush_every == 0
    k = np.arange(n, dtype=float)
    assert np.array_equal(data["k"], k) and np.array_equal(data["twice"], 2 * k)
    assert np.all(np.isnan(data["late"][:10])) and np.array_equal(data["late"][10:], -k[10:])
    with Recorder(path, mode="a") as rec:
        assert rec.n_rows == n
        rec.add(k=n)
    assert read_record(path)["k"].shape == (n + 1,)
