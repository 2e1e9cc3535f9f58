"""Smoke tests of the flow benchmark's packing mode and of the YADE side-by-side summary.

``bench/flow.py --yade-packing FILE`` reads an ``x y z r`` file and writes the one-call
and staged timings with the keys ``bench/flow_vs_yade.py`` reads; ``compare`` of
``bench/flow_vs_yade.py`` turns the two JSON documents into ratios. Nothing is timed
here: the tests check the file format, the keys and the arithmetic of the ratios.
"""
import importlib.util
import json
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(name, path):
    """A bench script as a module (``bench/flow.py`` would shadow the ``flow`` package;
    ``bench/`` goes last on the path for its ``_common``)."""
    bench = os.path.join(ROOT, "bench")
    if bench not in sys.path:
        sys.path.append(bench)
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, path))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench_flow():
    return _load("bench_flow_script", os.path.join("bench", "flow.py"))


@pytest.fixture(scope="module")
def flow_vs_yade():
    return _load("bench_flow_vs_yade_script", os.path.join("bench", "flow_vs_yade.py"))


def _write_packing(path, n=200):
    from dem_core.packing import random_cloud

    centers, radii = random_cloud((0, 0, 0), (1, 1, 1), n=n, radius_range=(0.065, 0.08), seed=3)
    with open(path, "w") as f:
        f.write("# box xmin ymin zmin xmax ymax zmax [m] = 0 0 0 1 1 1\n# columns: x y z r [m]\n")
        for c, r in zip(centers, radii):
            f.write("%.17g %.17g %.17g %.17g\n" % (*c, r))
    return centers, radii


def test_read_packing_reads_xyzr_and_box(bench_flow, tmp_path):
    """Comment lines are skipped, the values are exact (%.17g), the box is the given one."""
    path = str(tmp_path / "p.txt")
    centers, radii = _write_packing(path, n=30)
    c, r, lo, hi = bench_flow.read_packing(path, (0, 0, 0, 2, 1, 1))
    assert np.array_equal(c, centers) and np.array_equal(r, radii)
    assert lo.tolist() == [0, 0, 0] and hi.tolist() == [2, 1, 1]


def test_yade_packing_mode_writes_the_one_call_and_stage_keys(bench_flow, tmp_path):
    """One repeat on a 200-sphere packing: the JSON has the keys flow_vs_yade reads, the
    one-call permeability equals the staged runs' problem (k > 0) and the overhead is the
    one call minus one repeat's stages."""
    path = str(tmp_path / "p.txt")
    _write_packing(path)
    out = str(tmp_path / "out.json")
    assert bench_flow.main(["--yade-packing", path, "--repeat", "1", "--coupled-n",
                            "--out", out]) == 0
    with open(out) as f:
        run = json.load(f)["runs"][0]
    for key in ("one_call", "staged_total", "one_call_overhead", "triangulate", "geometry",
                "factorize", "solve", "resolve", "k", "k_yade_settings", "jit_warmup",
                "one_call_yade_settings", "backend"):
        assert key in run, key
    assert run["n_spheres"] == 200 and run["k"] > 0 and run["k_yade_settings"] > 0
    assert run["one_call_overhead"] == pytest.approx(run["one_call"] - run["staged_total"])
    assert "coupled_step" not in run


def test_compare_ratios(flow_vs_yade):
    """Ratios are ours over YADE's; the flow-only first step leaves out YADE's forces."""
    yade = dict(first_step=4.0, resolve_step=0.05, k_sphere_extent_box=2e-5,
                first_step_stages={"Triangulating": 1.0, "Factorize + Solve": 2.5,
                                   "compute_Forces": 0.5},
                resolve_step_stages={"Factorize + Solve": 0.04})
    ours = dict(one_call=1.0, resolve=0.01, triangulate=0.3, k_yade_settings=2.2e-5)
    out = flow_vs_yade.compare(yade, ours)
    assert out["ratio_first_step"] == pytest.approx(0.25)
    assert out["ratio_first_step_flow"] == pytest.approx(1.0 / 3.5)
    assert out["ratio_resolve"] == pytest.approx(0.2)
    assert out["ratio_resolve_solver"] == pytest.approx(0.25)
    assert out["k_ratio"] == pytest.approx(1.1)
    assert out["stages"]["yade_first_step_triangulate"] == 1.0
    assert out["stages"]["ours_triangulate"] == 0.3
