"""The MPI benchmark script (``bench/dem_mpi.py``): its lattice packing, its judging of the
runs, and a smoke run of ``--quick`` (1 and 2 ranks). Nothing is timed here.

Reference: hexagonal close packing, 12 touching neighbours per interior sphere and a
volume of d^3 / sqrt(2) per sphere (Conway & Sloane, Sphere Packings, Lattices and
Groups, 1999, ch. 1).
"""
import importlib.util
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from mpi_run import needs_mpi

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def bench():
    folder = os.path.join(ROOT, "bench")
    if folder not in sys.path:
        sys.path.append(folder)
    spec = importlib.util.spec_from_file_location("bench_dem_mpi_script", os.path.join(folder, "dem_mpi.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_lattice_packing_is_hcp_with_small_overlaps(bench):
    """n spheres of 1 mm, neighbours overlapping by LATTICE_OVERLAP d, 12 neighbours inside,
    in the box (touching walls overlapped by at most that much), the top wall moving down."""
    scene = bench.lattice_scene(2000)
    ps = scene.particles
    assert ps.n == 2000 and np.all(ps.radius == 1e-3)
    from scipy.spatial import cKDTree

    d = 2.0 * float(ps.radius[0])
    pairs = cKDTree(ps.position).query_pairs(d * (1.0 + 1e-9), output_type="ndarray")
    gap = np.linalg.norm(ps.position[pairs[:, 0]] - ps.position[pairs[:, 1]], axis=1) - d
    assert np.allclose(gap, -bench.LATTICE_OVERLAP * d, rtol=1e-6)
    z = np.bincount(pairs.ravel(), minlength=ps.n)
    assert z.max() == 12
    lo, hi = scene.box_bounds()
    slack = bench.LATTICE_OVERLAP * d * (1.0 + 1e-6)
    assert np.all(ps.position - ps.radius[:, None] >= lo - slack)
    assert np.all(ps.position + ps.radius[:, None] <= hi + slack)
    assert scene.walls.velocity[:, 2].min() < 0.0


def _run(cundall, bpp, ghosts=100):
    per_rank = [dict(bytes_per_particle=b, n_owned=500, n_ghost=ghosts, baseline_mb=100.0, cpu_s=1.0,
                     steps_only_peak_mb=100.0 + b * (500 + ghosts) / 2 ** 20) for b in bpp]
    return dict(cundall_number=cundall, per_rank=per_rank, ghost_fraction=0.1, bytes_sent_per_step=1000,
                wall_s=2.0)


def test_judge_takes_the_best_of_each_rank_count(bench):
    """speedup_2_ranks = best 2-rank / best 1-rank Cundall number; memory ratio against the
    serial bytes per particle of the best 1-rank run."""
    case = dict(n=1000, runs={1: [_run(1e6, [800.0]), _run(1.2e6, [700.0])],
                              2: [_run(2.1e6, [840.0, 910.0]), _run(1.9e6, [900.0, 900.0])]})
    bench.judge(case)
    assert case["speedup_2_ranks"] == pytest.approx(2.1 / 1.2)
    assert case["speedup_per_round"] == pytest.approx([2.1, 1.9 / 1.2])
    assert case["speedup_pass"] is True
    assert case["memory_ratio"] == pytest.approx(910.0 / 700.0)
    assert case["memory_pass"] is (910.0 / 700.0 <= bench.MEMORY_TARGET)
    assert case["cpu_work_ratio"] == 2.0 and case["cpu_share_2_ranks"] == [0.5, 0.5]
    assert case["memory_ratio_steps"] == pytest.approx(910.0 / 700.0, rel=1e-9)


@pytest.mark.slow
@needs_mpi
def test_quick_run_writes_json(tmp_path, bench):
    """--quick: one round of 1 and 2 ranks; the JSON holds the speedup, ghosts, bytes and memory."""
    out = tmp_path / "dem_mpi.json"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "dem_mpi.py"), "--quick",
                           "--out", str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "speedup_2_ranks" in proc.stdout
    data = json.loads(out.read_text())
    assert math.isfinite(data["speedup_2_ranks"]) and data["speedup_2_ranks"] > 0
    case = data["cases"][0]
    one, two = case["runs"]["1"][0], case["runs"]["2"][0]
    n = case["n"]
    assert one["ghost_fraction"] == 0.0 and one["bytes_sent_per_step"] == 0
    assert 0.0 < two["ghost_fraction"] < 1.0 and two["bytes_sent_per_step"] > 0
    assert sum(two["counts"]) == n and len(two["per_rank"]) == 2
    assert sum(r["n_owned"] for r in two["per_rank"]) == n
    assert case["memory_ratio"] is not None and case["memory_ratio"] > 0


def test_weak_scaling_prediction_from_the_ghost_layer(bench):
    """The 2-rank ghost fraction g2 of a cube of n spheres gives the layer t = g2 L / 2; a cubic
    subdomain of N spheres then holds (1 + 2t/a)^3 - 1 ghosts per sphere (a = side), fewer
    per sphere for larger N, and the efficiency stays below 1 / (1 + g), lower on the slower
    network."""
    ws = bench.weak_scaling(0.1, 8000, 1e7, ranks=64, per_rank=(1000, 8000), walls=6)
    tau = 0.5 * 0.1 * 20.0
    small, large = ws["1000"], ws["8000"]
    assert small["ghost_fraction"] == pytest.approx((1 + 2 * tau / 10.0) ** 3 - 1)
    assert large["ghost_fraction"] < small["ghost_fraction"]
    assert large["bytes_per_rank_per_step"] == pytest.approx(
        large["ghost_fraction"] * 8000 * 152 + 63 * 21 * 8)
    for row in (small, large):
        assert row["efficiency_ethernet_10g"] < row["efficiency_infiniband_hdr"] < 1 / (1 + row["ghost_fraction"])
