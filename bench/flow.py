r"""PFV flow benchmark: triangulation, geometry, factorisation and solves.

Usage::

    python bench/flow.py                      # n = 1000, 10000, 100000
    python bench/flow.py --n 10000 --repeat 5 --out bench/results/mine.json
    python bench/flow.py --n 100000 --coupled-n 100000          # coupled window at 1e5 too
    python bench/flow.py --yade-packing packing.txt [--box 0 0 0 1 1 1]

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
  every repeat orders afresh (the ordering :mod:`flow.solver` keeps from its last
  factorisation is dropped before each timed one);
* ``solve``: first solve (rhs assembly + triangular solves);
* ``resolve``: a new pressure value on ``y_lo`` with the reused factor (the
  per-step cost of a coupled step with an unchanged triangulation);
* ``resolve_reused``: the same with a METIS factor (that of the coupled participant;
  the factor above when it is METIS, else a new one) already re-solved
  :data:`flow.solver.THREADED_SOLVE_AFTER` + 1 times (the re-solve of a long coupled
  run, by the factor's copy with :data:`flow.solver.THREADED_SOLVE`);
* ``cg``: the iterative path (:class:`flow.iterative.Preconditioner`: IC(0) + coarse
  aggregates, rtol 1e-10)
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
  (with :data:`flow.solver.THREADED_SOLVE`, the default, the factor's copy for the
  re-solves is built at its 16th solve), with all Numba threads (``coupled_threads``;
  the operators run on them through :class:`flow.sparse.ParallelCSR`, the re-solve
  through :class:`flow.trisolve.SupernodalSolve` when ``THREADED_SOLVE`` is set, else
  CHOLMOD's own solve), and ``coupled_step_1_thread`` with one; ``coupled_step_cpu``,
  ``coupled_step_1_thread_cpu``: the process CPU seconds per window (all threads; on
  a busy machine closer to the quiet wall time than the wall time itself); the flow
  split per window (:attr:`flow.FlowParticipant.timing`,
  :attr:`flow.transient.TransientSolver.timing`): ``coupled_volume_rate``,
  ``coupled_pressure`` (the backward-Euler step), within it ``coupled_solver_factor_solve``
  (triangular solves with the reused factor) and ``coupled_solver_residual`` (its
  residual check), ``coupled_forces``, ``coupled_triangulate``; and per window
  ``coupled_refinements`` (refinement solves), ``coupled_triangulations`` and
  ``coupled_factorizations`` (0: none inside the timed windows);
* ``backend``: the direct solver ``backend="auto"`` takes (``cvxopt``, else ``cholmod``
  with scikit-sparse, else ``superlu``; :func:`flow.solver.factorize`);
* ``order``, ``symbolic``, ``numeric`` [s], ``nnz_factor`` (entries of L),
  ``flops``, ``backend``, ``ordering``: the split of ``factorize`` from
  :attr:`flow.StokesSolver.factor_info` (of the best repeat) where the solver
  reports it, else absent (``-`` in the table).

The coupled window runs for the sizes of ``--coupled-n`` (default: every size up
to 10 000).

``--yade-packing FILE`` times a given packing instead (an ``x y z r`` text file
[m], lines starting with ``#`` ignored, e.g. written by ``bench/yade/flow_engine.py``
from YADE's ``makeCloud``; box ``--box lo_x lo_y lo_z hi_x hi_y hi_z``, default
the unit box [0, 1]^3 of ``makeCloud``): the stages above on it, and

* ``one_call``: :func:`flow.permeability` along y (defaults: flow box at the
  walls, validity checks on), wall seconds from the call to its return, best of
  ``--repeat``, interleaved with the staged runs; ``k`` its result [m²];
* ``staged_total``: triangulate + geometry + factorize + solve of one repeat, best
  of the repeats (``total_direct`` adds the best of each stage, which is lower on a
  busy machine);
* ``one_call_overhead`` = ``one_call`` - ``staged_total``: what the one call adds
  to the staged pipeline (argument and validity checks, fluxes);
* ``one_call_yade_settings``, ``k_yade_settings``: one call with
  :data:`flow.permeability.YADE_FLOWENGINE` (the flow box at the sphere extents,
  YADE's slip walls and clamping), whose ``k`` compares with FlowEngine's;
* ``jit_warmup``: the seconds of the warm-up calls (the same one-call and staged
  pipeline on a 300-sphere packing, in the same process before any timing), which
  load or compile the Numba kernels: a fresh process pays them once.

Output JSON ``bench/results/flow_yade_packing.json`` unless ``--out`` is given.

Direct factorisation is skipped above ``--direct-limit`` unknown pores
(default 1e6 with CHOLMOD, 2e5 with SuperLU: the factor of a 3-D network
grows as ~n^{4/3} in memory and ~n^2 in time; CHOLMOD's METIS ordering keeps
100 000 spheres, 634 000 pores, at 2.4 GB). Peak RSS is recorded. Targets: total < 1 s and
resolve < 20 ms at 10 000 spheres; 100 000 spheres within 12 GB.
"""

import argparse
import json
import warnings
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

from _common import clock, cpu_model, numeric_table, packing   # noqa: E402
from coupling.io.atomic import atomic_write          # noqa: E402
from flow import (FlowParticipant, PoreNetwork, StokesSolver, permeability,   # noqa: E402
                  regular_triangulation)
from flow.permeability import YADE_FLOWENGINE                             # noqa: E402
from flow.solver import _backend as direct_backend                       # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "results", "flow.json")
DEFAULT_OUT_PACKING = os.path.join(HERE, "results", "flow_yade_packing.json")
SIZES = (1000, 10000, 100000)
UNIT_BOX = (0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
#: keys of ``StokesSolver.factor_info`` copied into a run: JSON key -> info key
FACTOR_INFO = dict(order="order_time", symbolic="symbolic_time", numeric="numeric_time",
                   nnz_factor="nnz_factor", flops="flops", backend="backend",
                   ordering="ordering")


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

    def counters():
        solver = flow.solver
        return dict(flow.timing, **{f"solver_{k}": v for k, v in solver.timing.items()},
                    refinements=solver.n_refinements, triangulations=flow.n_triangulations,
                    factorizations=flow.n_factorizations)

    try:
        for nt in sorted({1, threads}, reverse=True):
            numba.set_num_threads(nt)
            m.run(n_windows=20, progress=False)   # warm-up (the factor's copy at solve 16)
            before = {k: v["wall_time"] for k, v in m.timing.items()}
            split = counters()
            t0, c0 = time.perf_counter(), time.process_time()
            m.run(n_windows=n_windows, progress=False)
            total = (time.perf_counter() - t0) / n_windows
            cpu = (time.process_time() - c0) / n_windows
            after = m.timing
            if nt == threads:
                out["coupled_step"] = total
                out["coupled_step_cpu"] = cpu
                out["coupled_threads"] = nt
                out.update({f"coupled_{k}": (after[k]["wall_time"] - before.get(k, 0.0))
                            / n_windows for k in after})
                out.update({f"coupled_{k}": (v - split[k]) / n_windows
                            for k, v in counters().items()})
            if nt == 1:
                out["coupled_step_1_thread"] = total
                out["coupled_step_1_thread_cpu"] = cpu
    finally:
        numba.set_num_threads(threads)
    assert flow.n_triangulations == 1
    return out


def read_packing(path, box=UNIT_BOX):
    """``(centers, radii, lo, hi)`` of an ``x y z r`` text file [m] and a box
    ``(lo_x, lo_y, lo_z, hi_x, hi_y, hi_z)``."""
    data = np.loadtxt(path, comments="#", ndmin=2)
    if data.shape[1] < 4:
        raise ValueError(f"{path}: need 4 columns x y z r, got {data.shape[1]}")
    box = np.asarray(box, dtype=np.float64)
    return (np.ascontiguousarray(data[:, :3]), np.ascontiguousarray(data[:, 3]),
            box[:3].copy(), box[3:].copy())


def forget_ordering():
    """Drop the fill-reducing ordering :mod:`flow.solver` keeps from its last factorisation
    (a repeat, or the staged run after a one call, would otherwise reuse it and leave the
    ordering out of the timings)."""
    import flow.solver

    cache = getattr(flow.solver, "_ORDER_CACHE", None)
    if cache is not None:
        cache[0] = None


def factor_stages(solver):
    """The ``FACTOR_INFO`` entries of ``solver.factor_info`` (empty if it has none)."""
    info = getattr(solver, "factor_info", None) or {}
    return {key: info[name] for key, name in FACTOR_INFO.items() if name in info}


def one_call(centers, radii, lo, hi, **options):
    """``(seconds, k, warning messages)`` of one :func:`flow.permeability` along y."""
    forget_ordering()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t, k = clock(lambda: permeability(centers, radii, lo, hi, axis="y", **options))
    return t, k, sorted({str(w.message) for w in caught})


def run(n, repeat, direct_limit, coupled_windows=20, coupled=None):
    """The stages of the module docstring on :func:`_common.packing` of ``n`` spheres;
    the coupled window if ``coupled`` (default: ``n <= 10000``)."""
    centers, radii, lo, hi = packing(n)
    if coupled is None:
        coupled = n <= 10000
    return run_packing(centers, radii, lo, hi, repeat, direct_limit,
                       coupled_windows if coupled else 0)


def run_packing(centers, radii, lo, hi, repeat, direct_limit, coupled_windows=20,
                one_call_too=False):
    """The stages on a given packing; with ``one_call_too`` also :func:`flow.permeability`
    (interleaved with the staged runs) and its overhead over them."""
    n = len(radii)
    best = {}
    stages = {}
    extra = {}

    def keep(name, seconds):
        best[name] = min(best.get(name, np.inf), seconds)

    for _ in range(repeat):
        this = {}
        if one_call_too:
            t, k, notes = one_call(centers, radii, lo, hi)
            keep("one_call", t)
            extra.update(k=k, one_call_warnings=notes)
        t, tri = clock(lambda: regular_triangulation(centers, radii, lo, hi))
        keep("triangulate", t)
        this["triangulate"] = t
        t, net = clock(lambda: (lambda m: (m.laplacian(), m)[1])(PoreNetwork(tri)))
        keep("geometry", t)
        this["geometry"] = t
        unknown = int((~(net.boundary[:, 2] | net.boundary[:, 3])).sum())
        if unknown <= direct_limit:
            solver = StokesSolver(net, method="direct")
            solver.set_face_pressure("y_lo", 1.0)
            solver.set_face_pressure("y_hi", 0.0)
            forget_ordering()
            t = clock(solver.factorize)[0]
            if t < best.get("factorize", np.inf):
                stages = factor_stages(solver)
            keep("factorize", t)
            this["factorize"] = t
            t, p = clock(solver.solve)
            keep("solve", t)
            keep("staged_total", sum(this.values()) + t)
            solver.set_face_pressure("y_lo", 2.0)
            t, p2 = clock(solver.solve)
            keep("resolve", t)
            assert solver.n_factorizations == 1
            keep("resolve_reused", reused_resolve(solver, net))
            del solver, p, p2
        if cg_too(unknown, direct_limit, one_call_too):
            cg = StokesSolver(net, method="cg", rtol=1e-10)
            cg.set_face_pressure("y_lo", 1.0)
            cg.set_face_pressure("y_hi", 0.0)
            keep("cg", clock(cg.solve)[0])
            del cg
        n_cells, n_pores, n_throats = int(tri.n_cells), int(net.n_pores), int(net.n_throats)
        del tri, net
    result = dict(n_spheres=n, n_cells=n_cells, n_pores=n_pores,
                  n_throats=n_throats, n_unknowns=unknown, repeat=repeat, **best)
    if "factorize" in best:
        result["total_direct"] = best["triangulate"] + best["geometry"] + best["factorize"] \
            + best["solve"]
        if "one_call" in best:
            result["one_call_overhead"] = best["one_call"] - best["staged_total"]
    if "cg" in best:
        result["total_cg"] = best["triangulate"] + best["geometry"] + best["cg"]
    result.update(extra)
    if coupled_windows > 0:
        result.update(coupled_step(centers, radii, lo, hi, coupled_windows))
    result["backend"] = direct_backend(None)     # what backend="auto" takes here
    result.update(stages)
    result["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return result


def reused_resolve(solver, net):
    """Seconds of a re-solve of a factor as a coupled run re-solves it: METIS (the
    ordering of :class:`flow.FlowParticipant`; `solver`'s own factor if it has it, else a
    new solver), after :data:`flow.solver.THREADED_SOLVE_AFTER` + 1 solves (past the
    switch to the factor's copy when :data:`flow.solver.THREADED_SOLVE` is set)."""
    import flow.solver

    if solver.factor_info.get("ordering") != "metis":
        solver = StokesSolver(net, method="direct", ordering="metis")
        solver.set_face_pressure("y_hi", 0.0)
    for k in range(flow.solver.THREADED_SOLVE_AFTER + 1):
        solver.set_face_pressure("y_lo", 3.0 + k)
        solver.solve()
    solver.set_face_pressure("y_lo", 1.0)
    return clock(solver.solve)[0]


def cg_too(unknown, direct_limit, one_call_too):
    """Whether to time Jacobi-CG: always on the default packings; on a given packing only
    where the direct solve is skipped or the network is small (CG takes ~30 s at 1e5)."""
    return not one_call_too or unknown > direct_limit or unknown <= 200_000


def table(rows):
    cols = ["n_spheres", "n_pores", "triangulate", "geometry", "factorize", "solve", "resolve",
            "cg", "total_direct", "total_cg", "coupled_step", "coupled_flow", "coupled_step_1_thread",
            "coupled_step_cpu", "peak_rss_gb"]
    return numeric_table(rows, cols)


def stage_table(rows):
    """The split of the factorisation (``-`` where the solver does not report it) and,
    on a given packing, the one call."""
    cols = ["n_spheres", "order", "symbolic", "numeric", "nnz_factor", "flops"]
    if any("one_call" in r for r in rows):
        cols += ["one_call", "one_call_overhead", "one_call_yade_settings", "jit_warmup"]
    text = numeric_table(rows, cols, digits=".4g")
    names = "  ".join(f"{r['n_spheres']}: {r.get('backend', '-')}/{r.get('ordering', '-')}"
                      for r in rows)
    return text + "\nbackend/ordering  " + names


def warm_up():
    """Seconds of the one call and the staged pipeline on a 300-sphere packing (loads or
    compiles the Numba kernels before anything is timed)."""
    centers, radii, lo, hi = packing(300)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        permeability(centers, radii, lo, hi, axis="y", check=False)
        permeability(centers, radii, lo, hi, axis="y", check=False, **YADE_FLOWENGINE)
    run_packing(centers, radii, lo, hi, 1, math.inf, 0)
    return time.perf_counter() - t


def run_yade_packing(path, box, repeat, direct_limit, coupled_windows, coupled):
    """Everything of :func:`run_packing` on the packing of ``path`` (``--yade-packing``),
    the one call with YADE's FlowEngine settings, and the JIT warm-up it was preceded by."""
    warm = warm_up()
    centers, radii, lo, hi = read_packing(path, box)
    result = run_packing(centers, radii, lo, hi, repeat, direct_limit,
                         coupled_windows if coupled else 0, one_call_too=True)
    t, k, notes = one_call(centers, radii, lo, hi, **YADE_FLOWENGINE)
    result.update(packing=os.path.abspath(path), box=[float(v) for v in box], jit_warmup=warm,
                  one_call_yade_settings=t, k_yade_settings=k,
                  one_call_yade_settings_warnings=notes)
    result["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return result


def meta():
    return dict(machine=platform.machine(), cpu=cpu_model(), cpus=os.cpu_count(),
                numba_threads=numba.get_num_threads(), python=platform.python_version(),
                numpy=np.__version__, load_1min=os.getloadavg()[0],
                time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))


def write(path, rows):
    doc = dict(meta=meta(), units="seconds (best of repeat), GB", runs=rows)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with atomic_write(path) as tmp:
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=1)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="*", default=list(SIZES))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--direct-limit", type=int, default=None,
                   help="default 1e6 unknowns with CHOLMOD, 2e5 with SuperLU")
    p.add_argument("--coupled-windows", type=int, default=50)
    p.add_argument("--coupled-n", type=int, nargs="*", default=None,
                   help="sizes at which the coupled window runs (default: those <= 10000)")
    p.add_argument("--yade-packing", metavar="FILE",
                   help="time this 'x y z r' packing (and flow.permeability on it) instead")
    p.add_argument("--box", type=float, nargs=6, default=list(UNIT_BOX),
                   metavar=("LO_X", "LO_Y", "LO_Z", "HI_X", "HI_Y", "HI_Z"),
                   help="box of --yade-packing [m] (default the unit box)")
    p.add_argument("--out", default=None, help=f"JSON (default {DEFAULT_OUT}, "
                   f"with --yade-packing {DEFAULT_OUT_PACKING})")
    args = p.parse_args(argv)
    if args.direct_limit is None:
        args.direct_limit = 200_000 if direct_backend(None) == "superlu" else 1_000_000
    if args.yade_packing:
        out = args.out or DEFAULT_OUT_PACKING
        n = len(read_packing(args.yade_packing, args.box)[1])
        coupled = n <= 10000 if args.coupled_n is None else n in args.coupled_n
        rows = [run_yade_packing(args.yade_packing, args.box,
                                 args.repeat if n <= 10000 else 1, args.direct_limit,
                                 args.coupled_windows, coupled)]
        write(out, rows)
        print(table(rows))
        print(stage_table(rows))
        return 0
    out = args.out or DEFAULT_OUT
    rows = []
    for n in args.n:
        coupled = None if args.coupled_n is None else n in args.coupled_n
        rows.append(run(n, args.repeat if n <= 10000 else 1, args.direct_limit,
                        args.coupled_windows, coupled))
        print(table(rows[-1:]).splitlines()[-1] if len(rows) > 1 else table(rows), flush=True)
        write(out, rows)
    print()
    print(table(rows))
    print(stage_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
