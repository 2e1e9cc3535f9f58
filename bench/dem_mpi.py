r"""DEM on MPI ranks: Cundall number on 1 and 2 ranks, ghosts, communication, memory per rank.

Usage::

    python bench/dem_mpi.py                          # 64 000 spheres, 1 and 2 ranks x 1 thread
    python bench/dem_mpi.py --n 64000 --n 1000000    # and 10^6 spheres
    python bench/dem_mpi.py --quick                  # seconds: 3000 spheres, a few steps
    python bench/dem_mpi.py --out bench/results/mine.json

Each run is one ``mpiexec -n P python bench/dem_mpi.py --child ...`` (P = 1: the
serial code, since :func:`dem_core.parallel.distribute` returns the scene itself
on one rank), with ``NUMBA_NUM_THREADS=1``. The runs alternate 1 rank, 2 ranks,
1 rank, ... ``--repeats`` times and the fastest run of each rank count counts:
``speedup_2_ranks`` is the ratio of the two best Cundall numbers of this one
invocation (the per-round ratios are recorded too, as is the 1-minute load
average before and after every run: on a shared machine the ratio follows the
load of the other core).

Packings (``--packing``):

* ``dense`` (default for n <= 64 000): the isotropically compressed packing of
  ``bench/dem.py`` (polydisperse 0.8-1.2 mm, 10 kPa, cached in
  ``bench/results/cache/``; prepared once, not timed, if missing), top wall
  moving down at an inertial number of 1e-4: the ``dense`` scenario of
  ``bench/dem.py``.
* ``lattice`` (default above 64 000, and ``--quick``): equal 1 mm spheres on a
  hexagonal close packed lattice (12 neighbours) with overlaps of 1e-4 d, in a
  box, the same grains, walls and wall motion; made in a second, so 10^6
  spheres need no hours of compression.

Recorded per run (rank 0 collects every rank's figures):

* ``cundall_number`` = n * steps / wall time of ``run(steps)`` between two
  barriers [particle-steps/s];
* ``cpu_s`` of each rank during the timed steps (``time.process_time``); per
  size ``cpu_work_ratio`` (CPU time of both ranks / the serial run's: the
  parallel overhead, MPICH's busy wait included) and ``cpu_share_2_ranks``
  (each rank's CPU time / wall time: below 1 the rank waited for a core);
* ``ghost_fraction`` (ghost copies of all ranks / n), ``bytes_sent_per_step``
  (all ranks: the ghost update and the per-step reductions) and ``imbalance``
  from :attr:`DistributedScene.stats`; 0 on one rank;
* memory: each rank's resident set size, from ``/proc/self/status``: the
  baseline after the kernels are loaded on a tiny scene, and the peak
  (``VmHWM``) during the timed steps, the high-water mark being reset after the
  set-up (``/proc/self/clear_refs``; the freed heap returned first with glibc's
  ``malloc_trim``) because every rank builds the full serial scene before
  :func:`distribute` keeps its part; the window closes after one forced
  candidate-list rebuild (``rebuild()``: on several ranks a migration), so the
  peak holds a rebuild's temporaries (``steps_only_peak_mb``: without it).
  ``bytes_per_particle`` = (step peak - baseline) / particles on the rank
  (owned + ghosts) (``memory_ratio_steps``: the same from the steps-only peak); the target
  compares each rank with the serial run: ``memory_ratio`` = rank bytes /
  (serial bytes per particle x (owned + ghosts)) <= 1.3. ``setup_peak_mb`` is
  the peak including the set-up.

``weak_scaling_64`` (and ``weak_scaling_64_idle``, at 1e7 particle-steps/s per
rank): the weak-scaling efficiency on 64 ranks of 10^5 and 10^6 spheres that the
2-rank ghost layer and the per-step message sizes predict (:func:`weak_scaling`).

Targets: ``speedup_2_ranks`` >= 1.7 at 64 000 and 10^6 spheres;
``memory_ratio`` <= 1.3. Results: a table on stdout and JSON (default
``bench/results/dem_mpi.json``, atomic replace).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEFAULT_OUT = os.path.join(HERE, "results", "dem_mpi.json")
sys.path.insert(0, HERE)
sys.path.insert(1, ROOT)

SPEEDUP_TARGET = 1.7
MEMORY_TARGET = 1.3
DEFAULT_N = (64000,)
QUICK_N = 3000
WARMUP_STEPS = 10
LATTICE_OVERLAP = 1e-4      # overlap of lattice neighbours / diameter [-]
LATTICE_MAX_N = 64000       # --packing default: dense up to this n, lattice above
RANKS = (1, 2)


def default_steps(n: int) -> int:
    """Timed steps: ~1.5e7 particle-steps (20..1000)."""
    return int(min(1000, max(20, round(1.5e7 / n))))


# ============================================================================ child side
def _status_kb(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _trim_heap() -> None:
    """Return the freed heap to the system (glibc ``malloc_trim``), so the step peak does not
    count the serial scene every rank built and freed (glibc keeps freed heap pages otherwise)."""
    import ctypes

    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def lattice_scene(n: int):
    """Equal spheres on an hcp lattice (overlap LATTICE_OVERLAP d) in a box, moving top wall."""
    import numpy as np
    from dem import DENSE_DAMPING, RADIUS, _axial_rate, _materials
    from dem_core import Scene
    from dem_core.packing import regular_lattice

    _, grain, wall = _materials()
    spacing = 2.0 * RADIUS * (1.0 - LATTICE_OVERLAP)
    side = spacing * (n / math.sqrt(0.5)) ** (1.0 / 3.0) + 2.0 * RADIUS   # hcp: a^3 / sqrt(2) per sphere
    hi = np.array([side, side, side])
    for _ in range(50):     # touching spheres of radius spacing / 2, then grown to RADIUS
        centers, _ = regular_lattice((0.0, 0.0, 0.0), hi, 0.5 * spacing, kind="hcp")
        if centers.shape[0] >= n:
            break
        hi[2] += spacing
    order = np.lexsort((centers[:, 0], centers[:, 1], centers[:, 2]))[:n]
    centers = centers[order]
    radii = np.full(n, RADIUS)
    top = float(centers[:, 2].max() + RADIUS * (1.0 - LATTICE_OVERLAP))
    box_hi = (float(hi[0]), float(hi[1]), top)
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DENSE_DAMPING)
    scene.add_spheres(centers, radii, grain)
    scene.add_box((0.0, 0.0, 0.0), box_hi, wall)
    rate = _axial_rate(scene)
    scene.set_wall_velocity(scene.boxes[0][5], (0.0, 0.0, -rate * top))
    return scene


def _warm_up(comm):
    """Load every kernel (serial and distributed path) on a tiny scene before the baseline."""
    import numpy as np
    from dem import DENSITY, POISSON, RADIUS, YOUNG
    from dem_core import Material, Scene
    from dem_core.parallel import distribute

    m = Material(young=YOUNG, poisson=POISSON, density=DENSITY, friction=0.1)
    tiny = Scene(gravity=(0.0, 0.0, 0.0), damping=0.3)
    x = np.array([[1.0, 1.0, 1.0], [3.05, 1.0, 1.0], [5.1, 1.0, 1.0], [7.15, 1.0, 1.0]]) * RADIUS
    tiny.add_spheres(x, RADIUS, m)
    tiny.add_box((0.0, 0.0, 0.0), (9 * RADIUS, 3 * RADIUS, 3 * RADIUS), m)
    d = distribute(tiny, comm)
    d.run(5, 0.5 * d.critical_dt(), progress=False)
    d.coordination_number()
    if hasattr(d, "stats"):
        d.stats
    del d, tiny


def child(args) -> None:
    import gc

    import numba
    from dem import dense_scene
    from dem_core.parallel import distribute, world

    comm = world()
    rank, size = comm.Get_rank(), comm.Get_size()
    threads = numba.get_num_threads()
    _warm_up(comm)
    gc.collect()
    baseline_kb = _status_kb("VmRSS")
    t0 = time.perf_counter()
    scene = lattice_scene(args.n) if args.packing == "lattice" else dense_scene(args.n)
    n = scene.particles.n
    if args.packing == "dense":
        scene.particles.velocity[:] = 0.0
    d = distribute(scene, comm)
    del scene
    gc.collect()
    dt = 0.5 * d.critical_dt()
    d.run(WARMUP_STEPS, dt, progress=False)
    setup_s = time.perf_counter() - t0
    setup_peak_kb = _status_kb("VmHWM")
    _trim_heap()
    reset = _reset_peak()
    load0 = os.getloadavg()[0]
    comm.barrier()
    t = time.perf_counter()
    cpu = time.process_time()
    d.run(args.steps, dt, progress=False)
    cpu_s = time.process_time() - cpu
    comm.barrier()
    wall_s = time.perf_counter() - t
    load1 = os.getloadavg()[0]
    steps_only_kb = _status_kb("VmHWM") if reset else setup_peak_kb
    d.rebuild()             # a candidate-list rebuild (migration on several ranks) is part of a run
    step_peak_kb = _status_kb("VmHWM") if reset else setup_peak_kb
    distributed = size > 1
    stats = d.stats if distributed else {"ghost_fraction": 0.0, "bytes_sent_per_step": 0,
                                         "imbalance": 0.0, "counts": [n], "rebuilds": None,
                                         "migrations": 0, "rebalances": 0}
    z = d.coordination_number()
    local = (d.n_owned, d.n_ghost) if distributed else (n, 0)
    mine = dict(rank=rank, n_owned=int(local[0]), n_ghost=int(local[1]),
                baseline_mb=baseline_kb / 1024, setup_peak_mb=setup_peak_kb / 1024,
                step_peak_mb=step_peak_kb / 1024, steps_only_peak_mb=steps_only_kb / 1024,
                cpu_s=cpu_s,
                peak_reset=reset,
                bytes_per_particle=(step_peak_kb - baseline_kb) * 1024 / max(sum(local), 1))
    ranks = comm.gather(mine, root=0)
    if rank != 0:
        return
    result = dict(n_particles=n, ranks=size, threads=threads, packing=args.packing, steps=args.steps,
                  dt=dt, wall_s=wall_s, cundall_number=n * args.steps / wall_s,
                  contacts_per_particle=z, ghost_fraction=float(stats["ghost_fraction"]),
                  bytes_sent_per_step=int(stats["bytes_sent_per_step"]),
                  bytes_sent_per_particle_step=int(stats["bytes_sent_per_step"]) / n,
                  imbalance=float(stats["imbalance"]), counts=[int(c) for c in stats["counts"]],
                  rebuilds=stats.get("rebuilds"), migrations=stats.get("migrations"),
                  rebalances=stats.get("rebalances"), setup_s=setup_s, per_rank=ranks,
                  loadavg_before=load0, loadavg_after=load1)
    with open(args.child_out, "w") as f:
        json.dump(result, f)


# ============================================================================ parent side
def _mpiexec() -> str:
    here = os.path.join(os.path.dirname(sys.executable), "mpiexec")
    if os.access(here, os.X_OK):
        return here
    import shutil

    found = shutil.which("mpiexec")
    if found is None:
        sys.exit("bench/dem_mpi.py needs mpiexec and mpi4py: pip install 'multigrain[mpi]'")
    return found


def _env() -> dict:
    env = dict(os.environ)
    env["NUMBA_NUM_THREADS"] = "1"
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run_child(n: int, ranks: int, steps: int, packing: str, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "result.json")
        cmd = [_mpiexec(), "-n", str(ranks), sys.executable, os.path.abspath(__file__), "--child",
               "--n", str(n), "--steps", str(steps), "--packing", packing, "--child-out", out]
        proc = subprocess.run(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, timeout=timeout, cwd=ROOT)
        if proc.returncode != 0 or not os.path.exists(out):
            tail = "\n".join(proc.stderr.strip().splitlines()[-20:])
            raise RuntimeError(f"{ranks}-rank run n={n} failed (exit {proc.returncode}):\n{tail}")
        with open(out) as f:
            return json.load(f)


def ensure_packing(n: int, packing: str) -> None:
    if packing != "dense":
        return
    from dem import dense_cache_path

    if os.path.exists(dense_cache_path(n)):
        return
    print(f"preparing the dense packing n={n} with bench/dem.py (isotropic compression, not timed) ...",
          flush=True)
    subprocess.run([sys.executable, os.path.join(HERE, "dem.py"), "--prepare", "--n", str(n),
                    "--child-out", os.devnull], env=_env(), check=True, cwd=ROOT)


def _steps_bytes(rank: dict) -> float:
    """Bytes per particle on a rank from its peak during the timed steps alone (no rebuild)."""
    return (rank["steps_only_peak_mb"] - rank["baseline_mb"]) * 2 ** 20 / max(rank["n_owned"] + rank["n_ghost"], 1)


def judge(case: dict) -> dict:
    """Speedup and memory figures of one size from its 1- and 2-rank runs."""
    best = {p: max(case["runs"][p], key=lambda r: r["cundall_number"]) for p in RANKS
            if case["runs"].get(p)}
    case["best"] = {str(p): r["cundall_number"] for p, r in best.items()}
    if 1 in best and 2 in best:
        case["speedup_2_ranks"] = best[2]["cundall_number"] / best[1]["cundall_number"]
        case["speedup_per_round"] = [b["cundall_number"] / a["cundall_number"]
                                     for a, b in zip(case["runs"][1], case["runs"][2])]
        case["speedup_pass"] = bool(case["speedup_2_ranks"] >= SPEEDUP_TARGET)
        serial = best[1]["per_rank"][0]["bytes_per_particle"]
        ratios = [r["bytes_per_particle"] / serial for r in best[2]["per_rank"]] if serial > 0 else []
        case["serial_bytes_per_particle"] = serial
        case["memory_ratio"] = max(ratios) if ratios else None
        case["memory_pass"] = None if not ratios else bool(max(ratios) <= MEMORY_TARGET)
        # the same without the forced rebuild (steps only)
        steps_bpp = [_steps_bytes(r) for r in best[2]["per_rank"]]
        serial_steps = _steps_bytes(best[1]["per_rank"][0])
        case["serial_steps_bytes_per_particle"] = serial_steps
        case["memory_ratio_steps"] = max(steps_bpp) / serial_steps if serial_steps > 0 else None
        case["ghost_fraction"] = best[2]["ghost_fraction"]
        # CPU seconds of all ranks over the serial run's (1: no parallel overhead; MPICH's busy
        # wait at collectives counts as CPU), and each rank's CPU share of the wall time
        # (below 1: the rank waited for a core, the machine's load)
        case["cpu_work_ratio"] = sum(r["cpu_s"] for r in best[2]["per_rank"]) / best[1]["per_rank"][0]["cpu_s"]
        case["cpu_share_2_ranks"] = [r["cpu_s"] / best[2]["wall_s"] for r in best[2]["per_rank"]]
        case["cpu_share_1_rank"] = best[1]["per_rank"][0]["cpu_s"] / best[1]["wall_s"]
        case["bytes_sent_per_step"] = best[2]["bytes_sent_per_step"]
        case["weak_scaling_64"] = weak_scaling(case["ghost_fraction"], case["n"], best[1]["cundall_number"])
        # the same at the engine's Cundall number on an idle core (README: 1e7 per thread)
        case["weak_scaling_64_idle"] = weak_scaling(case["ghost_fraction"], case["n"], 1e7)
    return case


#: bytes a ghost receives per step: position, velocity, angular velocity (3 each), orientation
#: (4), force, torque (3 each) as float64
GHOST_BYTES = 19 * 8
#: networks of the weak-scaling prediction: (latency [s], bandwidth [B/s] per direction)
NETWORKS = {"infiniband_hdr": (2e-6, 12e9), "ethernet_10g": (30e-6, 1.2e9)}


def weak_scaling(ghost_fraction_2: float, n: int, cundall: float, ranks: int = 64,
                 per_rank=(100_000, 1_000_000), walls: int = 6) -> dict:
    """Weak-scaling efficiency predicted for `ranks` cubic subdomains from the 2-rank ghost layer.

    The 2-rank run cuts a cube of ``n`` spheres (volume ``v`` each) by one plane: its ghost
    fraction ``g2 = 2 t / L`` gives the ghost layer thickness ``t`` (``t / v^(1/3) = g2 n^(1/3) / 2``).
    A rank of ``N`` spheres in a cube of side ``a = (N v)^(1/3)`` inside a ``ranks`` grid holds
    ``g = (1 + 2 t / a)^3 - 1`` ghosts per owned sphere, receives ``g N GHOST_BYTES`` from its
    26 neighbours and ``(ranks - 1) (3 + 3 walls) 8`` bytes of the per-step allgather, and
    computes ``N (1 + g)`` sphere-steps at the serial Cundall number ``cundall``. Efficiency =
    serial step time / (step time with the ghosts + communication time), per network of
    :data:`NETWORKS` (26 + log2(ranks) latencies per step).
    """
    tau = 0.5 * ghost_fraction_2 * n ** (1.0 / 3.0)      # t / v^(1/3)
    out = {"ranks": ranks, "layer_thickness_per_sphere_size": tau, "cundall_number": cundall}
    for size in per_rank:
        a = size ** (1.0 / 3.0)
        g = (1.0 + 2.0 * tau / a) ** 3 - 1.0
        sent = g * size * GHOST_BYTES + (ranks - 1) * (3 + 3 * walls) * 8
        compute = size / cundall
        row = {"ghost_fraction": g, "bytes_per_rank_per_step": sent, "compute_s": compute}
        for name, (latency, bandwidth) in NETWORKS.items():
            comm = (26 + math.log2(ranks)) * latency + sent / bandwidth
            row[f"efficiency_{name}"] = compute / (compute * (1.0 + g) + comm)
        out[str(size)] = row
    return out


def table(cases: list[dict]) -> str:
    from _common import numeric_table

    rows = []
    for case in cases:
        for p in RANKS:
            for k, r in enumerate(case["runs"].get(p, [])):
                rows.append(dict(n=r["n_particles"], ranks=p, round=k, cundall=r["cundall_number"] / 1e6,
                                 ghost_frac=r["ghost_fraction"], kB_sent_step=r["bytes_sent_per_step"] / 1e3,
                                 B_per_part=max(x["bytes_per_particle"] for x in r["per_rank"]),
                                 imbalance=r["imbalance"], load=r["loadavg_after"]))
    text = numeric_table(rows, ["n", "ranks", "round", "cundall", "ghost_frac", "kB_sent_step",
                                "B_per_part", "imbalance", "load"], width=10, digits=".3f")
    lines = [text, "(cundall: 1e6 particle-steps/s; B_per_part: the largest rank's step peak RSS above "
                   "its baseline per particle on the rank)"]
    for case in cases:
        if "speedup_2_ranks" in case:
            mem = "-" if case["memory_ratio"] is None else f"{case['memory_ratio']:.2f}"
            if case.get("memory_ratio_steps") is not None:
                mem += f" ({case['memory_ratio_steps']:.2f} without the rebuild)"
            lines.append(f"n={case['n']}: speedup_2_ranks = {case['speedup_2_ranks']:.2f} "
                         f"(target >= {SPEEDUP_TARGET}: {'pass' if case['speedup_pass'] else 'FAIL'}; "
                         f"per round {', '.join(f'{s:.2f}' for s in case['speedup_per_round'])}), "
                         f"memory_ratio = {mem} (target <= {MEMORY_TARGET}), ghost fraction "
                         f"{case['ghost_fraction']:.3f}, {case['bytes_sent_per_step'] / 1e3:.1f} kB sent per step; "
                         f"CPU: 2 ranks use {case['cpu_work_ratio']:.2f}x the serial CPU time, got "
                         f"{', '.join(f'{c:.2f}' for c in case['cpu_share_2_ranks'])} of a core each "
                         f"(serial {case['cpu_share_1_rank']:.2f})")
        ws = case.get("weak_scaling_64_idle")
        if ws:
            rows = [f"{k} spheres/rank: ghosts {v['ghost_fraction']:.3f}, {v['bytes_per_rank_per_step'] / 1e6:.2f} MB/step, "
                    f"efficiency {v['efficiency_infiniband_hdr']:.2f} (InfiniBand) / {v['efficiency_ethernet_10g']:.2f} (10 GbE)"
                    for k, v in ws.items() if isinstance(v, dict)]
            lines.append(f"  weak scaling predicted for 64 ranks at 1e7 particle-steps/s per rank: " + "; ".join(rows))
    return "\n".join(lines)


def write_json(path: str, payload: dict) -> None:
    from coupling.io.atomic import write_text

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    write_text(path, json.dumps(payload, indent=1))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, action="append", help="spheres (repeatable; default 64000)")
    parser.add_argument("--steps", type=int, help="timed steps (default ~1.5e7 particle-steps)")
    parser.add_argument("--repeats", type=int, default=2, help="alternated 1-/2-rank rounds (default 2)")
    parser.add_argument("--packing", choices=("dense", "lattice"),
                        help="default: dense up to 64000 spheres, lattice above")
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_N} spheres, 20 steps, one round")
    parser.add_argument("--out", default=DEFAULT_OUT, help="JSON file (default %(default)s)")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds per run")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--child-out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        args.n = args.n[0]
        child(args)
        return 0
    if args.quick:
        sizes, repeats = [QUICK_N], 1
    else:
        sizes, repeats = args.n or list(DEFAULT_N), args.repeats
    if repeats < 1:
        parser.error(f"--repeats must be >= 1, got {repeats}")
    if any(n < 2 for n in sizes):
        parser.error(f"--n must be >= 2 (two ranks), got {min(sizes)}")
    cases = []
    payload = dict(benchmark="dem_mpi", speedup_target=SPEEDUP_TARGET, memory_target=MEMORY_TARGET,
                   cpu_count=os.cpu_count(), cases=[])
    from _common import cpu_model

    payload["cpu"] = cpu_model()
    for n in sizes:
        packing = args.packing or ("lattice" if args.quick or n > LATTICE_MAX_N else "dense")
        steps = args.steps or (20 if args.quick else default_steps(n))
        ensure_packing(n, packing)
        case = dict(n=n, packing=packing, steps=steps, runs={1: [], 2: []})
        cases.append(case)
        for k in range(repeats):
            for p in RANKS:
                r = run_child(n, p, steps, packing, args.timeout)
                case["runs"][p].append(r)
                print(f"n={n} ranks={p} round {k}: {r['cundall_number']:.3g} particle-steps/s "
                      f"(load {r['loadavg_after']:.1f})", flush=True)
        judge(case)
        payload["cases"] = [dict(c, runs={str(p): v for p, v in c["runs"].items()}) for c in cases]
        payload["speedup_2_ranks_by_n"] = {str(c["n"]): c.get("speedup_2_ranks") for c in cases}
        payload["speedup_2_ranks"] = cases[0].get("speedup_2_ranks")
        write_json(args.out, payload)
    print(table(cases))
    print(f"JSON: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
