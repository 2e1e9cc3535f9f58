"""Batch runs (``multigrain batch``): parameters, run folders, failures, resume, kill, workers.

The study scripts here are pure Python/NumPy (no Numba compilation) so that a
run costs one interpreter start. One Dask ``LocalCluster`` of two workers is
shared by the tests of this module; the ``--workers 1`` batch and the killed
batch run ``multigrain batch`` in a process of their own.
"""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import multigrain
from multigrain import study
from multigrain.batch import plan_runs, run_batch
from multigrain.cli import main

REPO = Path(__file__).resolve().parents[1]

SCRIPT = """\
import os, sys, time
import numpy as np
import multigrain
import tiny_state          # next to the script: its folder is first on sys.path

p = multigrain.params(seed=1, scale=1.0, fail=False, sleep=0.0, crash="", hold="")
out = multigrain.output_dir()
counter = os.path.join(out, "count.txt")
n = int(open(counter).read()) + 1 if os.path.exists(counter) else 1
with open(counter, "w") as f:
    f.write(str(n))
with open(os.path.join(out, "pid.txt"), "w") as f:
    f.write(str(os.getpid()))
print("run", dict(p), "cwd", os.getcwd())
time.sleep(p.sleep)
t0 = time.monotonic()
while p.hold and os.path.exists(p.hold) and time.monotonic() < t0 + 60:
    time.sleep(0.05)             # held until the test removes the file
if p.fail:
    raise ValueError(f"failing by design (seed={p.seed})")
if p.crash == "exit":
    os._exit(3)
if p.crash == "sysexit":
    sys.exit(4)
x = np.random.default_rng(p.seed).standard_normal(1000) * p.scale
tiny_state.calls += 1       # 1 in a process of its own; more if runs shared a process
multigrain.result(mean=x.mean(), std=float(x.std()), n=x.size, calls=tiny_state.calls,
                  threads=os.environ["NUMBA_NUM_THREADS"], ok=True)
"""

TABLE = """\
name,seed,scale,fail
a,1,1.0,
b,2,2.0,
c,3,0.5,
d,4,1.0,false
e,5,1.0,true
f,6,3.0,
"""


def _env():
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        filter(None, [str(REPO), os.environ.get("PYTHONPATH")])), MULTIGRAIN_PROGRESS="0")


def _count(folder):
    return int((folder / "count.txt").read_text())


def _results(out):
    return {d.name: json.loads((d / "status.json").read_text())["results"]
            for d in sorted(Path(out).iterdir()) if (d / "status.json").exists()}


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=50)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    (root / "tiny.py").write_text(SCRIPT)
    (root / "tiny_state.py").write_text("calls = 0\n")
    (root / "table.csv").write_text(TABLE)
    return root


# --- the script's side, in this process ------------------------------------------------------

def test_params_outside_a_batch_are_the_defaults(monkeypatch, tmp_path):
    monkeypatch.delenv(study.RUN_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    p = multigrain.params(n=3, friction=0.5, smooth=True, law="hertz")
    assert dict(p) == {"n": 3, "friction": 0.5, "smooth": True, "law": "hertz"}
    assert p.n == p["n"] == 3
    with pytest.raises(AttributeError, match="read-only"):
        p.n = 4
    with pytest.raises(AttributeError, match="no parameter 'm'"):
        p.m
    assert multigrain.output_dir() == "results" and (tmp_path / "results").is_dir()


def test_params_in_a_batch_are_typed_by_the_defaults(monkeypatch, tmp_path):
    row = tmp_path / "params.json"
    row.write_text(json.dumps({"name": "r", "params": {"n": "12", "friction": "1e-1",
                                                       "smooth": "no", "law": 7}}))
    monkeypatch.setenv(study.RUN_ENV, str(row))
    p = multigrain.params(n=3, friction=0.5, smooth=True, law="hertz", seed=9)
    assert dict(p) == {"n": 12, "friction": 0.1, "smooth": False, "law": "7", "seed": 9}
    assert type(p.n) is int and type(p.friction) is float
    assert multigrain.output_dir() == str(tmp_path)
    monkeypatch.setattr(study, "_results", {})
    multigrain.result(porosity=np.float64(0.375), steps=np.int64(10))
    multigrain.result(done=True)
    assert json.loads((tmp_path / "results.json").read_text()) == {
        "porosity": 0.375, "steps": 10, "done": True}


def test_declared_params_read_without_running(tmp_path):
    script = tmp_path / "s.py"
    script.write_text("import multigrain as mg\nraise SystemExit('never run')\n"
                      "p = mg.params(n=-3, x=1.5e-3, flag=False, law='linear')\n")
    assert study.declared_params(str(script)) == {"n": -3, "x": 1.5e-3, "flag": False,
                                                  "law": "linear"}
    script.write_text("from multigrain import params as P\nq = P(a=1)\n")
    assert study.declared_params(str(script)) == {"a": 1}
    script.write_text("import numpy\nprint(1)\n")
    assert study.declared_params(str(script)) is None


def test_run_names_from_the_rows_are_unique_and_safe(tmp_path):
    script = tmp_path / "s.py"
    script.write_text("import multigrain\np = multigrain.params(mu=0.3, law='a b/c')\n")
    table = tmp_path / "t.csv"
    table.write_text("# a comment\nmu,law\n0.1,\n0.1,\n,x/y\n\n,\n")
    declared, runs = plan_runs(str(script), str(table))
    assert [r.name for r in runs] == ["mu=0.1", "mu=0.1-2", "law=x-y"]   # ",": a blank row
    assert [r.where for r in runs] == [f"{table}:{k}" for k in (3, 4, 5)]
    assert runs[2].params == {"mu": 0.3, "law": "x/y"}
    toml = tmp_path / "t.toml"
    toml.write_text('[[run]]\nname = "lo"\nmu = 0.1\n[[run]]\nmu = 2\n[[run]]\n')
    _, runs = plan_runs(str(script), str(toml))
    assert [(r.name, r.params["mu"]) for r in runs] == [("lo", 0.1), ("mu=2", 2.0), ("defaults", 0.3)]


# --- batches on the shared cluster -----------------------------------------------------------

@pytest.fixture(scope="module")
def first_batch(client, study_dir):
    out = study_dir / "out"
    report = run_batch(str(study_dir / "tiny.py"), str(study_dir / "table.csv"), str(out),
                       client=client, threads_per_run=2, progress=False)
    return out, report


def test_six_runs_one_failing_five_results_one_traceback(first_batch):
    out, report = first_batch
    assert report.failed == ["e"]
    with open(out / "summary.csv", newline="") as f:
        rows = {r["name"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["a", "b", "c", "d", "e", "f"]
    assert [n for n, r in rows.items() if r["mean"]] == ["a", "b", "c", "d", "f"]
    assert rows["e"]["status"] == "failed" and rows["e"]["exit_code"] == "1"
    assert "failing by design (seed=5)" in rows["e"]["error"]
    assert rows["b"]["scale"] == "2.0" and rows["a"]["threads"] == "2"
    assert all(rows[n]["calls"] == "1" for n in "abcdf")      # no two runs shared a process
    status = json.loads((out / "e" / "status.json").read_text())
    assert status["traceback"].startswith("Traceback (most recent call last):")
    assert 'tiny.py", line 20' in status["traceback"] and "runpy" not in status["traceback"]
    assert "ValueError: failing by design" in (out / "e" / "log.txt").read_text()
    log = (out / "a" / "log.txt").read_text()       # the run's cwd is its folder
    assert f"cwd {out / 'a'}" in log
    with h5py.File(out / "summary.h5") as f:
        assert [s.decode() for s in f["status"][()]] == ["ok"] * 4 + ["failed", "ok"]
        mean = f["results/mean"][()]
        assert np.isnan(mean[4]) and np.all(np.isfinite(np.delete(mean, 4)))
        assert f["params/seed"].dtype == np.int64 and f["params/fail"].dtype == bool
    expected = np.random.default_rng(2).standard_normal(1000) * 2.0
    assert json.loads((out / "b" / "results.json").read_text())["mean"] == expected.mean()


def test_resume_reruns_only_the_failed_run(first_batch, client, study_dir):
    out, _ = first_batch
    script, table = str(study_dir / "tiny.py"), study_dir / "table.csv"
    report = run_batch(script, str(table), str(out), client=client, threads_per_run=2,
                       resume=True, progress=False)
    assert report.ran == ["e"] and report.failed == ["e"]
    assert {d: _count(out / d) for d in "abcdef"} == dict(a=1, b=1, c=1, d=1, e=2, f=1)
    # the table fixed: the failing row's parameter changed
    table.write_text(TABLE.replace("e,5,1.0,true", "e,5,1.0,false"))
    report = run_batch(script, str(table), str(out), client=client, threads_per_run=2,
                       resume=True, progress=False)
    assert report.ran == ["e"] and report.failed == []
    assert {d: _count(out / d) for d in "abcdef"} == dict(a=1, b=1, c=1, d=1, e=3, f=1)
    with open(out / "summary.csv", newline="") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["ok"] * 6
    # nothing left to do: no run at all
    report = run_batch(script, str(table), str(out), client=client, resume=True,
                       threads_per_run=2, progress=False)
    assert report.ran == [] and len(report.skipped) == 6


def test_workers_1_and_2_give_identical_results(first_batch, study_dir, tmp_path):
    out2, _ = first_batch                   # two workers (after the resume above: all ok)
    table = tmp_path / "table.csv"
    table.write_text(TABLE.replace("e,5,1.0,true", "e,5,1.0,false"))
    out1 = tmp_path / "one"
    report = run_batch(str(study_dir / "tiny.py"), str(table), str(out1), workers=1,
                       threads_per_run=2, progress=False)      # a local cluster of its own
    assert report.failed == []
    one, two = _results(out1), _results(out2)
    assert set(one) == set("abcdef")
    same = [n for n in "abcdef" if two[n]]          # "e" too once the resume test fixed it
    assert len(same) >= 5 and {n: one[n] for n in same} == {n: two[n] for n in same}


def test_command_reports_runs_and_exit_status(first_batch, study_dir, capsys):
    """``multigrain batch --resume`` on a complete batch runs nothing and says so."""
    out, _ = first_batch
    table = study_dir / "table.csv"
    table.write_text(TABLE.replace("e,5,1.0,true", "e,5,1.0,false"))
    assert main(["batch", str(study_dir / "tiny.py"), str(table), "--out", str(out),
                 "--resume"]) == 0
    printed = capsys.readouterr().out
    assert f"{out}: 6 runs, 6 ok, 0 failed, 6 skipped as complete" in printed
    assert f"summary: {out}/summary.csv, {out}/summary.h5" in printed


def test_crash_exit_code_and_timeout_are_failures(client, study_dir, tmp_path):
    table = tmp_path / "t.csv"
    table.write_text("name,crash,sleep\nexit,exit,\nsysexit,sysexit,\nslow,,60\nfine,,\n")
    out = tmp_path / "out"
    t0 = time.monotonic()
    report = run_batch(str(study_dir / "tiny.py"), str(table), str(out), client=client,
                       timeout=4.0, progress=False)
    assert time.monotonic() - t0 < 50                 # the 60 s run was killed
    s = report.statuses
    assert sorted(report.failed) == ["exit", "slow", "sysexit"] and s["fine"]["status"] == "ok"
    assert s["exit"]["exit_code"] == 3 and "exited with status 3 without a Python" in s["exit"]["error"]
    assert s["sysexit"]["exit_code"] == 4 and "SystemExit: 4" in s["sysexit"]["traceback"]
    assert s["slow"]["error"] == "timed out after 4 s (killed)"
    pid = int((out / "slow" / "pid.txt").read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_killed_batch_leaves_consistent_folders_and_resumes(client, study_dir, tmp_path):
    hold = tmp_path / "hold"
    hold.write_text("")
    table = tmp_path / "t.csv"
    names = [f"r{k}" for k in range(1, 5)]
    table.write_text("name,seed,hold\nr1,1,\n" + "".join(f"r{k},{k},{hold}\n" for k in range(2, 5)))
    out = tmp_path / "out"
    errors = open(tmp_path / "stderr.txt", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "multigrain", "batch",
                             str(study_dir / "tiny.py"), str(table), "--out", str(out),
                             "--workers", "1"], cwd=tmp_path, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=errors)
    deadline = time.monotonic() + 120
    while not (out / "r2" / "pid.txt").exists():     # r1 done, r2 running (held)
        assert proc.poll() is None, (tmp_path / "stderr.txt").read_text()[-3000:]
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    errors.close()
    pid = int((out / "r2" / "pid.txt").read_text())
    deadline = time.monotonic() + 10                 # the held run ends with its batch
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, f"run process {pid} outlived its batch"
        time.sleep(0.05)
    assert json.loads((out / "r1" / "status.json").read_text())["status"] == "ok"
    assert not [n for n in names[1:] if (out / n / "status.json").exists()]
    assert not list(out.rglob("*.tmp-*"))
    hold.unlink()
    report = run_batch(str(study_dir / "tiny.py"), str(table), str(out), client=client,
                       resume=True, progress=False)
    assert report.skipped == ["r1"] and report.ran == names[1:] and report.failed == []
    assert [_count(out / n) for n in names] == [1, 2, 1, 1]
    with open(out / "summary.csv", newline="") as f:
        assert [r["status"] for r in csv.DictReader(f)] == ["ok"] * 4


def test_existing_scheduler_by_address(client, study_dir, tmp_path):
    table = tmp_path / "t.toml"
    table.write_text('[[run]]\nseed = 7\n[[run]]\nseed = 8\nscale = 2\n')
    report = run_batch(str(study_dir / "tiny.py"), str(table), str(tmp_path / "out"),
                       scheduler=client.scheduler.address, connect_timeout=10, progress=False)
    assert report.failed == [] and list(report.statuses) == ["seed=7", "seed=8_scale=2"]
    assert report.statuses["seed=8_scale=2"]["params"]["scale"] == 2.0


@pytest.mark.slow
def test_example_batch_runs(tmp_path):
    """The example study over its table, in smoke mode (the DEM kernels compile once)."""
    env = dict(_env(), MULTIGRAIN_SMOKE="1")
    example = REPO / "examples" / "batch"
    proc = subprocess.run([sys.executable, "-m", "multigrain", "batch",
                           str(example / "settling.py"), str(example / "settling.csv"),
                           "--workers", "2"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    with open(tmp_path / "batch-settling" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(r["status"] == "ok" for r in rows)
    assert all(r["porosity"] for r in rows)
