r"""PFV flow benchmark: triangulation, geometry, factorisation and solves.

Usage::

    python bench/flow.py                      # n = 1000, 10000, 100000
    python bench/flow.py --n 10000 --repeat 5 --out bench/results/mine.json

Packing: polydisperse spheres (r uniform in [0.8, 1.2] mm) of a random loose
cloud (:func:`dem_core.packing.random_cloud`, porosity 0.7) in a cube; the flow
timings depend on the number of cells (~6.3 per sphere), not on the density.
Boundary conditions: 1 Pa on ``y_lo``, 0 on ``y_hi``, other faces no-flow.
Timed stages (best of ``--repeat`` runs, wall seconds):

* ``triangulate``: :func:`flow.regular_triangulation` (Qhull, 4-D lower hull);
* ``geometry``: :class:`flow.PoreNetwork` (pore/throat geometry, conductances,
  Laplacian);
* ``factorize``: ordering + Cholesky (CHOLMOD; SuperLU without scikit-sparse) of the
  reduced Laplacian, geometric nested dissection as for any one-shot ``StokesSolver``;
* ``solve``: first solve (rhs assembly + triangular solves);
* ``resolve``: a new pressure value on ``y_lo`` with the reused factor (the
  per-step cost of a coupled step with an unchanged triangulation);
* ``cg``: the iterative fallback (Jacobi-preconditioned CG, rtol 1e-10)
  from a zero initial guess;
* ``total_direct`` = triangulate + geometry + factorize + solve;
  ``total_cg`` = triangulate + geometry + cg;
* ``coupled_step``: one window of a DEM + transient-PFV coupling
  (:class:`coupling.CouplingManager`, serial, one DEM step per window) on the
  same spheres with a reused factor and no re-triangulation (the steady state of
  a coupled run between triangulations), split into ``coupled_dem``,
  ``coupled_flow`` (volume rates, backward-Euler solve, fluid forces) and
  ``coupled_manager`` (field copies); mean over ``--coupled-windows`` windows
  after one window that builds the network and factor and 20 warm-up windows
  (the threaded re-solve is built at the factor's 16th solve), with all Numba
  threads (``coupled_threads``; the re-solve runs on them through
  :class:`flow.trisolve.SupernodalSolve`, the operators through
  :class:`flow.sparse.ParallelCSR`), and ``coupled_step_1_thread`` with one
  (CHOLMOD's own solve);
* ``backend``: the direct solver (``cholmod`` when scikit-sparse is installed,
  else ``superlu``; :func:`flow.solver.factorize`).

Direct factorisation is skipped above ``--direct-limit`` unknown pores
(default 1e6 with CHOLMOD, 2e5 with SuperLU: the factor of a 3-D network
grows as ~n^{4/3} in memory and ~n^2 in time; CHOLMOD's METIS ordering keeps
100 000 spheres, 634 000 pores, at 2.4 GB). Peak RSS is recorded. Targets: total < 1 s and
resolve < 20 ms at 10 000 spheres; 100 000 spheres within 12 GB.
"""

import argparse
import json
import math
import os
import platform
import resource
import sys
import time

import numba
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from _common import clock, numeric_table, packing        # noqa: E402
from coupling.io.atomic import atomic_write          # noqa: E402
from flow import FlowParticipant, PoreNetwork, StokesSolver, regular_triangulation   # noqa: E402
from flow.solver import cholmod_available                                 # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "results", "flow.json")
SIZES = (1000, 10000, 100000)


def coupled_step(centers, radii, lo, hi, n_windows):
    """Mean wall seconds per coupling window (DEM step + transient PFV step)."""
    from coupling import Coupling, CouplingManager
    from dem_core import Material, Scene

    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(centers, radii, Material(1e8, 0.3, 2600.0, 0.5))
    scene.add_box(lo, hi, Material(1e8, 0.3, 2600.0, 0.5))
    scene.dt = scene.max_dt()
    flow = FlowParticipant(centers, radii, lo, hi, viscosity=1e-3, bulk_modulus=2.2e9,
                           displacement_tolerance=math.inf)
    flow.set_face_pressure("z_hi", 0.0)
    couplings = [Coupling("dem", "position", "flow", "position"),
                 Coupling("dem", "velocity", "flow", "velocity"),
                 Coupling("flow", "fluid_force", "dem", "external_force")]
    m = CouplingManager([scene, flow], couplings, window=scene.dt)
    m.run(n_windows=1, progress=False)            # triangulation, geometry, factor
    out = {}
    threads = numba.get_num_threads()
    try:
        for nt in sorted({1, threads}, reverse=True):
            numba.set_num_threads(nt)
            m.run(n_windows=20, progress=False)   # warm-up (threaded copy at solve 16)
            before = {k: v["wall_time"] for k, v in m.timing.items()}
            t0 = time.perf_counter()
            m.run(n_windows=n_windows, progress=False)
            total = (time.perf_counter() - t0) / n_windows
            after = m.timing
            if nt == threads:
                out["coupled_step"] = total
                out["coupled_threads"] = nt
                out.update({f"coupled_{k}": (after[k]["wall_time"] - before.get(k, 0.0))
                            / n_windows for k in after})
            if nt == 1:
                out["coupled_step_1_thread"] = total
    finally:
        numba.set_num_threads(threads)
    assert flow.n_triangulations == 1
    return out


def run(n, repeat, direct_limit, coupled_windows=20):
    centers, radii, lo, hi = packing(n)
    best = {}

    def keep(name, seconds):
        best[name] = min(best.get(name, np.inf), seconds)

    for _ in range(repeat):
        t, tri = clock(lambda: regular_triangulation(centers, radii, lo, hi))
        keep("triangulate", t)
        t, net = clock(lambda: (lambda m: (m.laplacian(), m)[1])(PoreNetwork(tri)))
        keep("geometry", t)
        unknown = int((~(net.boundary[:, 2] | net.boundary[:, 3])).sum())
        if unknown <= direct_limit:
            solver = StokesSolver(net, method="direct")
            solver.set_face_pressure("y_lo", 1.0)
            solver.set_face_pressure("y_hi", 0.0)
            keep("factorize", clock(solver.factorize)[0])
            t, p = clock(solver.solve)
            keep("solve", t)
            solver.set_face_pressure("y_lo", 2.0)
            t, p2 = clock(solver.solve)
            keep("resolve", t)
            assert solver.n_factorizations == 1
        cg = StokesSolver(net, method="cg", rtol=1e-10)
        cg.set_face_pressure("y_lo", 1.0)
        cg.set_face_pressure("y_hi", 0.0)
        keep("cg", clock(cg.solve)[0])
    result = dict(n_spheres=n, n_cells=int(tri.n_cells), n_pores=int(net.n_pores),
                  n_throats=int(net.n_throats), n_unknowns=unknown, repeat=repeat, **best)
    if "factorize" in best:
        result["total_direct"] = best["triangulate"] + best["geometry"] + best["factorize"] \
            + best["solve"]
    result["total_cg"] = best["triangulate"] + best["geometry"] + best["cg"]
    if n <= 10000 and coupled_windows > 0:
        result.update(coupled_step(centers, radii, lo, hi, coupled_windows))
    result["backend"] = "cholmod" if cholmod_available() else "superlu"
    result["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return result


def table(rows):
    cols = ["n_spheres", "n_pores", "triangulate", "geometry", "factorize", "solve", "resolve",
            "cg", "total_direct", "total_cg", "coupled_step", "coupled_flow", "coupled_step_1_thread", "peak_rss_gb"]
    return numeric_table(rows, cols)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="*", default=list(SIZES))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--direct-limit", type=int, default=None,
                   help="default 1e6 unknowns with CHOLMOD, 2e5 with SuperLU")
    p.add_argument("--coupled-windows", type=int, default=50)
    p.add_argument("--out", default=DEFAULT_OUT)
    args = p.parse_args(argv)
    if args.direct_limit is None:
        args.direct_limit = 1_000_000 if cholmod_available() else 200_000
    rows = []
    for n in args.n:
        rows.append(run(n, args.repeat if n <= 10000 else 1, args.direct_limit,
                        args.coupled_windows))
        print(table(rows[-1:]).splitlines()[-1] if len(rows) > 1 else table(rows), flush=True)
        doc = dict(meta=dict(machine=platform.machine(), python=platform.python_version(),
                             numpy=np.__version__, load_1min=os.getloadavg()[0],
                             time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())),
                   units="seconds (best of repeat), GB", runs=rows)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with atomic_write(args.out) as tmp:
            with open(tmp, "w") as f:
                json.dump(doc, f, indent=1)
    print()
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
