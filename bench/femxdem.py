r"""FEM x DEM benchmark: Gauss-point updates per second on Dask with 1 and 2 workers.

Usage::

    python bench/femxdem.py                                  # DP point, 8 x 16 Q1, 1 and 2 workers
    python bench/femxdem.py --point elastic --workers 1 2
    python bench/femxdem.py --point drucker_prager --substeps 1000 --steps 2
    python bench/femxdem.py --point dem --spheres 200 --dem-steps 100 --nx 4 --ny 8 --steps 1
    python bench/femxdem.py --point mypackage.module:make_point   # any factory(index, x) -> point
    python bench/femxdem.py --out bench/results/mine.json

Problem: plane-strain biaxial compression of a 1 m x 2 m sample meshed with
``nx x ny`` bilinear quadrilaterals (2 x 2 Gauss points each; 8 x 16 -> 512
points, the size of ``examples/biaxial_femxdem.py``), confining traction 100 kPa (dead
load, in equilibrium with the points' initial stress), axial displacement
``--strain`` x 2 m in ``--steps`` load steps, Newton to ``--tol``.

Points (``--point``):

* ``drucker_prager`` (default): :class:`fem.DruckerPragerPoint`, phi = 30 deg,
  psi = 5 deg, c = 2 kPa, each update integrated in ``--substeps`` sub-increments
  with the exact tangent of the sub-stepped map. This is *not* a DEM RVE: it
  is a real constitutive point whose cost per update is set by the sub-steps
  (~30 us each in NumPy), used to measure how Dask scales for a given cost
  per point. A DEM RVE of a few hundred spheres costs 0.1-10 s per update, far
  more, so its speed-up will be at least the one measured here at the largest
  cost per update.
* ``elastic``: :class:`fem.LinearElasticPoint` (cost ~ 10 us: shows the pure
  Dask overhead).
* ``dem``: :class:`fem.rve.DEMRVE` points, every Gauss point a copy of one
  periodic packing of ``--spheres`` spheres (E = 1e8 Pa, friction 0.3)
  compressed to the confinement (prepared, not timed), driven over
  ``--dem-steps`` DEM steps per increment; Newton to 1e-6 (the contact
  tangent is the unrelaxed one: linear convergence);
* ``module:callable``: ``callable(index, x) -> point`` imported by name.

For each worker count a fresh ``LocalCluster`` (single-threaded worker
processes) is started; set-up and the first (warm-up) load step are not
timed. Recorded per run:

* ``gauss_point_updates_per_s`` = updates / wall time of the
  ``evaluator.update`` calls (all points, all Newton iterations of the timed
  steps); ``speedup_2_workers`` = the 2-worker over the 1-worker value;
  ``speedup_vs_serial`` = each worker count's value over the serial one (what
  a user gains over the in-process evaluator);
* ``dask_overhead_share`` per load step = (update wall time minus the compute
  time of the busiest worker: scheduling, serialisation, transfer) / the step's
  wall time; ``point_share`` = update wall time / step wall time;
  ``fem_share`` = the rest (assembly, linear solves, commits);
* ``compute_s_per_update``: time a worker spends in one point update (it
  grows when the workers compete with other processes for the cores),
  ``cpu_s_per_update`` the CPU time of the same (far less sensitive to the load), and
  ``busy_workers`` = total worker compute time / update wall time (2 means
  both workers computed all the time);
* ``serial`` reference: the same steps with all points in this process.

Timings on the shared 2-core machine are noisy: the 1-minute load average is
recorded with every run.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import skfem  # noqa: E402

from fem import DaskEvaluator, DruckerPragerPoint, LinearElasticPoint, QuasiStaticSolver, SerialEvaluator  # noqa: E402
from fem.evaluator import CopyFactory  # noqa: E402

CONFINEMENT = 1e5          # [Pa]
YOUNG, POISSON = 1e7, 0.3  # [Pa], [-]


def dem_packing(n_spheres: int, seed: int = 1):
    """Periodic packing of `n_spheres` (r in [0.8, 1.2] mm) compressed to CONFINEMENT (not timed)."""
    from dem_core import Material
    from dem_core.cell import PeriodicScene
    from dem_core.packing import random_cloud
    from dem_core.periodic_control import periodic_isotropic_compression

    side = (n_spheres * 4.0 / 3.0 * np.pi * 1e-9 * 1.06 / 0.3) ** (1.0 / 3.0)   # loose cloud, porosity ~0.7
    c, r = random_cloud((0, 0, 0), (side,) * 3, n=n_spheres, radius_range=(0.8e-3, 1.2e-3), seed=seed)
    scene = PeriodicScene(np.diag([side] * 3), damping=0.3)
    scene.add_spheres(c, r, Material(young=1e8, poisson=0.3, density=2600.0, friction=0.3))
    periodic_isotropic_compression(scene, CONFINEMENT, max_steps=200_000)
    return scene


def make_factory(name: str, substeps: int, spheres: int = 200, dem_steps: int = 100):
    initial = -CONFINEMENT * np.array([1, 1, 1, 0, 0, 0.0])
    if name == "dem":
        from fem import RVEPoint
        from fem.rve import DEMRVE
        rve = DEMRVE(dem_packing(spheres), dem_steps)
        return CopyFactory(RVEPoint(rve, dt=dem_steps * rve.max_time_step))
    if name == "drucker_prager":
        return CopyFactory(DruckerPragerPoint(YOUNG, POISSON, 2e3, np.radians(30), np.radians(5),
                                              substeps=substeps, initial_stress=initial))
    if name == "elastic":
        return CopyFactory(LinearElasticPoint(YOUNG, POISSON, initial_stress=initial))
    if ":" in name:
        module, attr = name.split(":", 1)
        return getattr(importlib.import_module(module), attr)
    raise SystemExit(f"unknown --point {name!r}: use drucker_prager, elastic, dem or module:callable")


def build(factory, nx, ny, strain, evaluator):
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, nx + 1), np.linspace(0, 2, ny + 1)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 2),
         "left": lambda x: np.isclose(x[0], 0), "right": lambda x: np.isclose(x[0], 1)})
    s = QuasiStaticSolver(mesh, factory, evaluator=evaluator)
    s.fix("bottom", 1, 0.0)
    s.fix(lambda x: np.isclose(x[:, 0], 0) & np.isclose(x[:, 1], 0), 0, 0.0)
    s.fix("top", 1, -strain * 2.0)
    s.traction("left", [CONFINEMENT, 0.0], proportional=False)
    s.traction("right", [-CONFINEMENT, 0.0], proportional=False)
    return s


def run(factory, evaluator, args) -> dict:
    t0 = time.perf_counter()
    s = build(factory, args.nx, args.ny, args.strain, evaluator)
    setup_s = time.perf_counter() - t0
    n_total = args.steps + 1
    s.solve(1.0 / n_total, n_steps=1, tol=args.tol, max_iter=args.max_iter)   # warm-up step, not timed
    steps = []
    mark = {"t": time.perf_counter(), **{k: evaluator.timing.get(k, 0.0) for k in
                                        ("update_wall_s", "overhead_s", "updates")}}

    def record(solver, report):
        now = time.perf_counter()
        wall = now - mark["t"]
        upd = evaluator.timing["update_wall_s"] - mark["update_wall_s"]
        ovh = evaluator.timing.get("overhead_s", 0.0) - mark["overhead_s"]
        steps.append({"load_factor": report.load_factor, "iterations": report.iterations, "cuts": report.cuts,
                      "wall_s": wall, "point_share": upd / wall, "dask_overhead_share": ovh / wall,
                      "fem_share": 1.0 - upd / wall,
                      "updates": int(evaluator.timing["updates"] - mark["updates"])})
        mark.update(t=now, update_wall_s=evaluator.timing["update_wall_s"],
                    overhead_s=evaluator.timing.get("overhead_s", 0.0), updates=evaluator.timing["updates"])

    t1 = time.perf_counter()
    compute0 = evaluator.timing["compute_s"]
    cpu0 = evaluator.timing["compute_cpu_s"]
    s.solve(1.0, n_steps=args.steps, callback=record, tol=args.tol, max_iter=args.max_iter)
    wall = time.perf_counter() - t1
    updates = sum(st["updates"] for st in steps)
    update_wall = sum(st["point_share"] * st["wall_s"] for st in steps)
    compute = evaluator.timing["compute_s"] - compute0
    cpu = evaluator.timing["compute_cpu_s"] - cpu0
    return {"n_gauss": s.n_gauss, "setup_s": setup_s, "timed_wall_s": wall, "updates": updates,
            "gauss_point_updates_per_s": updates / update_wall,
            "compute_s_per_update": compute / updates,
            "cpu_s_per_update": cpu / updates,
            "worker_numba_threads": getattr(evaluator, "worker_numba_threads", None),
            "busy_workers": compute / update_wall,
            "mean_dask_overhead_share": float(np.mean([st["dask_overhead_share"] for st in steps])),
            "mean_point_share": float(np.mean([st["point_share"] for st in steps])),
            "steps": steps, "final_axial_stress_pa": float(s.stress[:, 1].mean()),
            "load_average_1min": os.getloadavg()[0]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--point", default="drucker_prager")
    ap.add_argument("--substeps", type=int, default=300, help="DP sub-increments per update")
    ap.add_argument("--spheres", type=int, default=200, help="spheres per DEM RVE (--point dem)")
    ap.add_argument("--dem-steps", type=int, default=100, help="DEM steps per strain increment (--point dem)")
    ap.add_argument("--tol", type=float, default=None, help="Newton tolerance (default 1e-10; dem 1e-6)")
    ap.add_argument("--max-iter", type=int, default=None, help="Newton iterations (default 25; dem 60)")
    ap.add_argument("--nx", type=int, default=8)
    ap.add_argument("--ny", type=int, default=16)
    ap.add_argument("--steps", type=int, default=3, help="timed load steps")
    ap.add_argument("--strain", type=float, default=0.02, help="final axial strain [-]")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-serial", action="store_true", help="skip the in-process reference")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results",
                                                  "femxdem.json"))
    args = ap.parse_args(argv)
    dem = args.point == "dem"
    args.tol = args.tol if args.tol is not None else (1e-6 if dem else 1e-10)
    args.max_iter = args.max_iter if args.max_iter is not None else (60 if dem else 25)
    factory = make_factory(args.point, args.substeps, args.spheres, args.dem_steps)
    results = {"config": {k: v for k, v in vars(args).items() if k != "out"},
               "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}, "runs": {}}
    if not args.no_serial:
        results["runs"]["serial"] = run(factory, SerialEvaluator(), args)
    for w in args.workers:
        with DaskEvaluator(n_workers=w) as ev:
            results["runs"][f"{w}_workers"] = run(factory, ev, args)
    if "1_workers" in results["runs"] and "2_workers" in results["runs"]:
        results["speedup_2_workers"] = (results["runs"]["2_workers"]["gauss_point_updates_per_s"]
                                        / results["runs"]["1_workers"]["gauss_point_updates_per_s"])
    if "serial" in results["runs"]:
        serial = results["runs"]["serial"]["gauss_point_updates_per_s"]
        results["speedup_vs_serial"] = {name: r["gauss_point_updates_per_s"] / serial
                                        for name, r in results["runs"].items() if name != "serial"}
    print(f"point={args.point} substeps={args.substeps} mesh={args.nx}x{args.ny} "
          f"gauss points={next(iter(results['runs'].values()))['n_gauss']}")
    print(f"{'run':>10} {'updates/s':>12} {'vs serial':>10} {'ms/update':>10} {'CPU ms/upd':>11} "
          f"{'busy workers':>13} {'point share':>12} {'dask overhead':>14} {'load avg':>9}")
    for name, r in results["runs"].items():
        vs = results.get("speedup_vs_serial", {}).get(name, 1.0 if name == "serial" else float("nan"))
        print(f"{name:>10} {r['gauss_point_updates_per_s']:12.4g} {vs:10.3f} {1e3 * r['compute_s_per_update']:10.3f} "
              f"{1e3 * r['cpu_s_per_update']:11.3f} {r['busy_workers']:13.2f} {r['mean_point_share']:12.3f} "
              f"{r['mean_dask_overhead_share']:14.3f} {r['load_average_1min']:9.2f}")
    if "speedup_2_workers" in results:
        print(f"speedup_2_workers = {results['speedup_2_workers']:.3f}")
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    from coupling.io.atomic import write_text
    write_text(args.out, json.dumps(results, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
