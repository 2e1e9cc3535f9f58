# YADE FlowEngine timing on a frozen sphere packing, for bench/flow_vs_yade.py.
# Written for the multigrain project against YADE's Python API (our own driver, no YADE code).
#
# Run with YADE 2023.02a (one thread):
#
#     yade -j1 -n -x bench/yade/flow_engine.py --n 10000 --export packing.txt --out yade.json
#     yade -j1 -n -x bench/yade/flow_engine.py --packing packing.txt --out yade.json
#     yade -j1 -n -x bench/yade/flow_engine.py --n 100000 --export packing.txt --no-flow
#
# Packing: pack.SpherePack.makeCloud in the box (default the unit box [0, 1]^3), n spheres,
# rMean=-1 (the radius follows from n and the porosity), rRelFuzz=FUZZ (radii uniform in
# rMean (1 +- 0.2), the spread of bench/flow.py's own packing), porosity 0.7, seed 1: a loose
# random cloud like bench/flow.py's. makeCloud keeps every sphere inside the box. Or
# --packing FILE: an 'x y z r' text file (lines starting with '#' ignored), box from --box.
# --export FILE writes the packing as 'x y z r' with %.17g (exact doubles) and a '# box' line.
#
# Flow: six zero-thickness walls on the box (aabbWalls, ids 0..5 = xmin xmax ymin ymax zmin zmax,
# FlowEngine's default wallIds), spheres fixed, engines [ForceResetter, FlowEngine] only (nothing
# moves), O.dt = 1e-6. FlowEngine at its 2023.02a defaults (useSolver=3: CHOLMOD, METIS ordering;
# boundaryUseMaxMin=[True]*6: the flow box at the sphere extents; slipBoundary=True;
# clampKValues=True; multithread=False, numFactorizeThreads=numSolveThreads=1) except what the
# comparison needs: viscosity 1e-3 Pa s, bndCondIsPressure=[0,0,1,1,0,0],
# bndCondValue=[0,0,1,0,0,0] (1 Pa on ymin, 0 on ymax, x and z faces no-flow).
#
# Timed (wall seconds, time.perf_counter around O.step(): O.run(1, True) waits for the step in
# polls that put a floor of ~40 ms under any step, recorded as resolve_step_run_wait):
#   first_step: the first FlowEngine step (triangulation, volumes, conductances + linear system,
#               CHOLMOD ordering + factorisation, solve, fluid forces on the spheres);
#   resolve_step: a step after a new bndCondValue on ymin (2 Pa, then 1 Pa, ...) and updateBCs():
#               same triangulation, the factor kept (best of --resolve-repeat steps).
# The split of each step comes from YADE's own timers (O.timingEnabled, FlowEngine.timingDeltas:
# 'Triangulating', 'Update_Volumes', 'Factorize + Solve', 'compute_Forces', ...) and from
# getCHOLMODPerfTimings=True, whose 'CHOLMOD Time to build linear equations <us>' line (C++
# stdout) is captured; YADE prints no separate ordering/factorisation/solve times on this path.
import argparse
import json
import math
import os
import platform
import re
import sys
import tempfile
import time

from yade import pack, timing, utils

MU = 1.0e-3      # viscosity [Pa s]
P_IN = 1.0       # pressure on ymin [Pa]
FUZZ = 0.2       # relative radius spread of makeCloud
POROSITY = 0.7   # porosity of makeCloud (rMean = -1: the radius follows from it)


def parse(argv):
    p = argparse.ArgumentParser(description="Time YADE FlowEngine's first step and a re-solve.")
    p.add_argument("--n", type=int, default=10000, help="spheres of makeCloud")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--fuzz", type=float, default=FUZZ)
    p.add_argument("--porosity", type=float, default=POROSITY)
    p.add_argument("--packing", help="read 'x y z r' from this file instead of makeCloud")
    p.add_argument("--box", type=float, nargs=6, default=[0, 0, 0, 1, 1, 1],
                   metavar=("LO_X", "LO_Y", "LO_Z", "HI_X", "HI_Y", "HI_Z"))
    p.add_argument("--export", help="write the packing as 'x y z r' here")
    p.add_argument("--no-flow", action="store_true", help="only make (and export) the packing")
    p.add_argument("--resolve-repeat", type=int, default=3)
    p.add_argument("--out", help="JSON file of the results")
    return p.parse_args(argv)


def make_cloud(args):
    lo, hi = Vector3(*args.box[:3]), Vector3(*args.box[3:])
    sp = pack.SpherePack()
    t = time.perf_counter()
    sp.makeCloud(lo, hi, -1, args.fuzz, args.n, False, args.porosity, seed=args.seed)
    t = time.perf_counter() - t
    return [(c[0], c[1], c[2], r) for c, r in sp], t


def read_packing(path):
    rows = []
    with open(path) as f:
        for line in f:
            s = line.split()
            if s and not s[0].startswith("#"):
                rows.append(tuple(float(v) for v in s[:4]))
    return rows


def export(path, spheres, box, note):
    with open(path + ".tmp", "w") as f:
        f.write("# %s\n" % note)
        f.write("# box xmin ymin zmin xmax ymax zmax [m] = %s\n" % " ".join("%.17g" % v for v in box))
        f.write("# columns: x y z r [m]\n")
        for s in spheres:
            f.write("%.17g %.17g %.17g %.17g\n" % s)
    os.replace(path + ".tmp", path)


class CaptureStdout:
    """C++ stdout (file descriptor 1) of a block into ``self.text``."""

    def __enter__(self):
        sys.stdout.flush()
        self._file = tempfile.TemporaryFile(mode="w+")
        self._saved = os.dup(1)
        os.dup2(self._file.fileno(), 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read()
        self._file.close()
        sys.stdout.write(self.text)


def timed_step(flow, wait=False):
    """Wall seconds of one O.step() (``wait``: O.run(1, True)), YADE's per-label timers [s]
    and CHOLMOD's printed times."""
    timing.reset()
    with CaptureStdout() as cap:
        t = time.perf_counter()
        if wait:
            O.run(1, True)
        else:
            O.step()
        wall = time.perf_counter() - t
    stages = {}
    for label, nsec, count in flow.timingDeltas.data:
        stages[label] = stages.get(label, 0.0) + nsec * 1e-9
    cholmod = {m.group(1).strip(): int(m.group(2)) * 1e-6
               for m in re.finditer(r"CHOLMOD Time to ([^\n]*?)\s+(\d+)\s*$", cap.text, re.M)}
    return wall, stages, cholmod


def main(argv):
    args = parse(argv)
    box = list(args.box)
    if args.packing:
        spheres, t_cloud = read_packing(args.packing), None
        source = dict(file=os.path.abspath(args.packing))
    else:
        spheres, t_cloud = make_cloud(args)
        source = dict(makeCloud=dict(rMean=-1, rRelFuzz=args.fuzz, num=args.n, periodic=False,
                                     porosity=args.porosity, seed=args.seed))
    if args.export:
        export(args.export, spheres, box, "YADE %s makeCloud packing, %d spheres, %s"
               % (version, len(spheres), json.dumps(source)))
    if args.no_flow:
        print("YADE_PACKING %d spheres, makeCloud %s s" % (len(spheres), t_cloud))
        return
    O.reset()
    O.bodies.append(utils.aabbWalls([Vector3(*box[:3]), Vector3(*box[3:])], thickness=0))
    O.bodies.append([utils.sphere((x, y, z), r, fixed=True) for x, y, z, r in spheres])
    flow = FlowEngine(label="flow", viscosity=MU, bndCondIsPressure=[0, 0, 1, 1, 0, 0],
                      bndCondValue=[0, 0, P_IN, 0, 0, 0], getCHOLMODPerfTimings=True)
    O.engines = [ForceResetter(), flow]
    O.dt = 1e-6
    O.timingEnabled = True
    first, first_stages, first_cholmod = timed_step(flow)
    q = flow.getBoundaryFlux(3)           # out of ymax, positive
    lo = [min(s[i] - s[3] for s in spheres) for i in range(3)]
    hi = [max(s[i] + s[3] for s in spheres) for i in range(3)]
    span = [h - l for l, h in zip(lo, hi)]
    k_extent = q * MU * span[1] / (span[0] * span[2] * P_IN)
    resolves = []
    for i in range(args.resolve_repeat):
        value = 2.0 * P_IN if i % 2 == 0 else P_IN
        flow.bndCondValue = [0, 0, value, 0, 0, 0]
        flow.updateBCs()
        wall, stages, cholmod = timed_step(flow)
        q_i = flow.getBoundaryFlux(3)
        resolves.append(dict(wall=wall, stages=stages, cholmod=cholmod,
                             flux_ratio=q_i / q, pressure_ratio=value / P_IN))
    best = min(resolves, key=lambda r: r["wall"])
    flow.bndCondValue = [0, 0, 3.0 * P_IN, 0, 0, 0]
    flow.updateBCs()
    run_wait = timed_step(flow, wait=True)[0]
    linear = abs(best["flux_ratio"] / best["pressure_ratio"] - 1.0)
    res = dict(
        yade_version=version, python=platform.python_version(), packing=source, box=box,
        n_spheres=len(spheres), n_cells=flow.nCells(), makecloud_time=t_cloud,
        settings=dict(viscosity=MU, bndCondIsPressure=[0, 0, 1, 1, 0, 0],
                      bndCondValue=[0, 0, P_IN, 0, 0, 0], useSolver=flow.useSolver,
                      boundaryUseMaxMin=list(flow.boundaryUseMaxMin),
                      slipBoundary=flow.slipBoundary, clampKValues=flow.clampKValues,
                      multithread=flow.multithread, numFactorizeThreads=flow.numFactorizeThreads,
                      meshUpdateInterval=flow.meshUpdateInterval, threads="yade -j1"),
        flux=q, k_sphere_extent_box=k_extent,
        first_step=first, first_step_stages=first_stages, first_step_cholmod=first_cholmod,
        resolve_step=best["wall"], resolve_step_stages=best["stages"],
        resolve_step_cholmod=best["cholmod"],
        resolve_steps=[r["wall"] for r in resolves], resolve_step_run_wait=run_wait,
        resolve_flux_linearity=linear,
        load_1min=os.getloadavg()[0])
    text = json.dumps(res, indent=1)
    print("YADE_RESULT " + json.dumps(dict(n=res["n_spheres"], cells=res["n_cells"],
                                           first_step=first, resolve_step=best["wall"],
                                           k=k_extent)))
    if args.out:
        with open(args.out + ".tmp", "w") as f:
            f.write(text)
        os.replace(args.out + ".tmp", args.out)
    return 0


main(sys.argv[1:])
