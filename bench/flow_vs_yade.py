r"""Pore-scale flow side by side with YADE's FlowEngine: one run, same packing, same machine.

Usage::

    python bench/flow_vs_yade.py                       # n = 10000, 100000
    python bench/flow_vs_yade.py --n 10000 --repeat 3 --out bench/results/mine.json

For each size: the packing is YADE's ``makeCloud`` in the unit box (``n`` spheres,
radii uniform in rMean (1 +- 0.2), porosity 0.7, seed 1; ``bench/yade/flow_engine.py``),
written once as an ``x y z r`` file in ``--packing-dir`` and reused from there (making
it takes YADE ~2 s at 10 000 spheres and ~1-3 min at 100 000). Then, one after the
other on the same machine, each in its own process with one thread:

1. YADE 2023.02a (``yade -j1 -n -x bench/yade/flow_engine.py --packing FILE``): the
   first FlowEngine step (``O.step()``: triangulation, volumes, linear system, CHOLMOD ordering and
   factorisation, solve, fluid forces) and a step with a new boundary pressure on the
   same triangulation and factor (best of 3), split by YADE's own timers;
2. ours (``bench/flow.py --yade-packing FILE``, ``NUMBA_NUM_THREADS=1``): the one call
   :func:`flow.permeability` (wall time from the call to its return, after a JIT
   warm-up in the same process), the staged pipeline (``triangulate``, ``geometry``,
   ``factorize``, ``solve``, ``resolve`` with the reused factor, and the split of
   ``factorize`` where the solver reports it), best of ``--repeat`` (1 above 10 000).

YADE and ours run in turn ``--rounds`` times (default 2 up to 10 000 spheres, else 1);
each side's best round is kept (``yade_first_steps``, ``ours_one_calls``: every round).

JSON (``bench/results/flow_vs_yade.json``): ``meta`` (CPU model of /proc/cpuinfo, cores),
the load average after each process (``load``, its maximum ``load_between``) and the
available memory before each size and per size ``yade`` and ``ours``
(everything each script wrote), ``stages`` (one key per stage: ``yade_<stage>`` from
YADE's timers, ``ours_<stage>``) and the ratios (ours / YADE, below 1: we are faster):

* ``ratio_first_step`` = ``one_call`` / YADE ``first_step`` (its whole first step, what
  a YADE user waits for to get the first pressure field);
* ``ratio_first_step_flow``: the same over YADE's first step without its fluid forces
  (``compute_Forces``, which the one call does not compute);
* ``ratio_resolve`` = ``resolve`` / YADE ``resolve_step`` (its whole step with the kept
  factor), and ``ratio_resolve_solver`` over its ``Factorize + Solve`` timer of that step
  (rebuild of the right-hand side and solve only); ``ratio_resolve_reused`` =
  ``resolve_reused`` (the re-solve of a long coupled run, METIS factor past its switch to
  the copy) / YADE ``resolve_step``;
* ``k_ratio``: our permeability with YADE's settings
  (:data:`flow.permeability.YADE_FLOWENGINE`) over YADE's (both with the flow box at the
  sphere extents): the two solve the same problem.

Memory: a size runs only with ``--min-free-gb`` available per 100 000 spheres (default
12 GB, MemAvailable of /proc/meminfo), each process under an address-space limit
(``--limit-gb``, default 14): a 100 000-sphere run takes 3 GB in YADE and 3-9 GB here.
"""

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from _common import cpu_model, numeric_table           # noqa: E402
from coupling.io.atomic import atomic_write             # noqa: E402

YADE_SCRIPT = os.path.join(HERE, "yade", "flow_engine.py")
OURS_SCRIPT = os.path.join(HERE, "flow.py")
DEFAULT_OUT = os.path.join(HERE, "results", "flow_vs_yade.json")
DEFAULT_PACKINGS = os.path.join(HERE, "results", "yade_packings")
SIZES = (10000, 100000)
#: YADE timer label -> stage name
YADE_STAGES = {"Triangulating": "triangulate", "Update_Volumes": "volumes",
               "Factorize + Solve": "factorize_solve", "compute_Forces": "forces"}
#: our stage keys copied into ``stages``
OUR_STAGES = ("one_call", "one_call_overhead", "staged_total", "triangulate", "geometry", "factorize",
              "order", "symbolic", "numeric", "solve", "resolve", "resolve_reused", "total_direct")
ONE_THREAD = dict(NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                  MKL_NUM_THREADS="1")



def available_gb():
    """MemAvailable of /proc/meminfo [GB] (None where unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1e6
    except OSError:
        pass
    return None


def limited(gb):
    """``preexec_fn`` putting the child under an address-space limit of ``gb`` GB."""
    def apply():
        limit = int(gb * 1e9)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return apply


def run(cmd, limit_gb, log):
    """Run ``cmd`` with one thread, output to ``log``; wall seconds and the exit status."""
    env = dict(os.environ, **ONE_THREAD)
    t = time.perf_counter()
    with open(log, "w") as f:
        status = subprocess.call(cmd, env=env, stdout=f, stderr=subprocess.STDOUT,
                                 preexec_fn=limited(limit_gb), cwd=os.path.dirname(HERE))
    return time.perf_counter() - t, status


def tail(path, lines=15):
    with open(path) as f:
        return "".join(f.readlines()[-lines:])


def make_packing(yade, n, path, limit_gb, work):
    """YADE's makeCloud of ``n`` spheres written to ``path`` (kept if it exists)."""
    if os.path.exists(path):
        return False
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    log = os.path.join(work, f"make_{n}.log")
    _, status = run([yade, "-j1", "-n", "-x", YADE_SCRIPT, "--n", str(n), "--export", path,
                     "--no-flow"], limit_gb, log)
    if status != 0 or not os.path.exists(path):
        raise RuntimeError(f"YADE could not make the {n}-sphere packing:\n{tail(log)}")
    return True


def compare(yade, ours):
    """Stage keys and ratios of one size from the two JSON documents."""
    stages = {}
    for label, name in YADE_STAGES.items():
        for step in ("first_step", "resolve_step"):
            value = yade.get(f"{step}_stages", {}).get(label)
            if value is not None:
                stages[f"yade_{step}_{name}"] = value
    stages["yade_first_step"] = yade["first_step"]
    stages["yade_resolve_step"] = yade["resolve_step"]
    for key in OUR_STAGES:
        if key in ours:
            stages[f"ours_{key}"] = ours[key]
    forces = yade["first_step_stages"].get("compute_Forces", 0.0) \
        + yade["first_step_stages"].get("Applying Forces", 0.0)
    out = dict(stages=stages)
    if "one_call" in ours:
        out["ratio_first_step"] = ours["one_call"] / yade["first_step"]
        out["ratio_first_step_flow"] = ours["one_call"] / (yade["first_step"] - forces)
    if "resolve_reused" in ours:
        out["ratio_resolve_reused"] = ours["resolve_reused"] / yade["resolve_step"]
    if "resolve" in ours:
        out["ratio_resolve"] = ours["resolve"] / yade["resolve_step"]
        solver = yade["resolve_step_stages"].get("Factorize + Solve")
        if solver:
            out["ratio_resolve_solver"] = ours["resolve"] / solver
    if ours.get("k_yade_settings") and yade.get("k_sphere_extent_box"):
        out["k_ratio"] = ours["k_yade_settings"] / yade["k_sphere_extent_box"]
    return out


def one_size(args, n, work):
    """Packing, then YADE and ours in turn ``--rounds`` times for ``n`` spheres (each side's
    best round kept: least first step, least one call); the entry of the JSON."""
    path = os.path.join(args.packing_dir, f"makecloud_n{n}_seed1.txt")
    made = make_packing(args.yade, n, path, args.limit_gb, work)
    rounds = args.rounds if args.rounds else (2 if n <= 10000 else 1)
    entry = dict(n=n, packing=os.path.abspath(path), packing_made_in_this_run=made,
                 rounds=rounds, load_before=os.getloadavg()[0],
                 available_gb_before=available_gb(), load=[])
    yade = ours = ours_meta = None
    first_steps, one_calls = [], []
    for i in range(rounds):
        yade_json = os.path.join(work, f"yade_{n}_{i}.json")
        ours_json = os.path.join(work, f"ours_{n}_{i}.json")
        log = os.path.join(work, f"yade_{n}.log")
        _, status = run([args.yade, "-j1", "-n", "-x", YADE_SCRIPT, "--packing", path,
                         "--out", yade_json], args.limit_gb, log)
        if status != 0 or not os.path.exists(yade_json):
            raise RuntimeError(f"YADE's run failed at n = {n}:\n{tail(log)}")
        entry["load"].append(os.getloadavg()[0])
        log = os.path.join(work, f"ours_{n}.log")
        cmd = [sys.executable, OURS_SCRIPT, "--yade-packing", path, "--coupled-n",
               "--repeat", str(args.repeat if n <= 10000 else 1), "--out", ours_json]
        _, status = run(cmd, args.limit_gb, log)
        if status != 0 or not os.path.exists(ours_json):
            raise RuntimeError(f"bench/flow.py failed at n = {n}:\n{tail(log)}")
        entry["load"].append(os.getloadavg()[0])
        with open(yade_json) as f:
            y = json.load(f)
        with open(ours_json) as f:
            doc = json.load(f)
        o = doc["runs"][0]
        first_steps.append(y["first_step"])
        one_calls.append(o.get("one_call"))
        if yade is None or y["first_step"] < yade["first_step"]:
            yade = y
        if ours is None or o.get("one_call", 0.0) < ours.get("one_call", 0.0):
            ours, ours_meta = o, doc["meta"]
    entry["load_between"] = max(entry["load"])
    entry.update(yade_first_steps=first_steps, ours_one_calls=one_calls)
    entry.update(compare(yade, ours))
    entry.update(yade=yade, ours=ours, ours_meta=ours_meta)
    return entry


def table(entries):
    rows = []
    for e in entries:
        s = e["stages"]
        rows.append(dict(n_spheres=e["n"], yade_first=s["yade_first_step"],
                         ours_one_call=s.get("ours_one_call"),
                         ratio_first=e.get("ratio_first_step"),
                         yade_tri=s.get("yade_first_step_triangulate"),
                         ours_tri=s.get("ours_triangulate"),
                         yade_fact_solve=s.get("yade_first_step_factorize_solve"),
                         ours_fact=s.get("ours_factorize"),
                         yade_resolve=s["yade_resolve_step"], ours_resolve=s.get("ours_resolve"),
                         ratio_resolve=e.get("ratio_resolve"), k_ratio=e.get("k_ratio"),
                         load=e["load_between"]))
    cols = ["n_spheres", "yade_first", "ours_one_call", "ratio_first", "yade_tri", "ours_tri",
            "yade_fact_solve", "ours_fact", "yade_resolve", "ours_resolve", "ratio_resolve",
            "k_ratio", "load"]
    return numeric_table(rows, cols, width=9)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="*", default=list(SIZES))
    p.add_argument("--repeat", type=int, default=3, help="our repeats up to 10 000 spheres")
    p.add_argument("--rounds", type=int, default=None,
                   help="YADE-then-ours rounds (default 2 up to 10 000 spheres, else 1)")
    p.add_argument("--packing-dir", default=DEFAULT_PACKINGS)
    p.add_argument("--yade", default="yade", help="the YADE executable")
    p.add_argument("--min-free-gb", type=float, default=12.0,
                   help="available memory needed per 100 000 spheres [GB]")
    p.add_argument("--limit-gb", type=float, default=14.0,
                   help="address-space limit of each process [GB]")
    p.add_argument("--out", default=DEFAULT_OUT)
    args = p.parse_args(argv)
    if shutil.which(args.yade) is None:
        print(f"YADE not found ({args.yade!r}): install YADE 2023.02a or pass --yade")
        return 2
    meta = dict(cpu=cpu_model(), cpus=os.cpu_count(), machine=platform.machine(),
                python=platform.python_version(), threads=1,
                time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    entries = []
    with tempfile.TemporaryDirectory(prefix="flow_vs_yade_") as work:
        for n in args.n:
            need = args.min_free_gb * max(n, 1) / 100_000
            free = available_gb()
            if free is not None and n >= 50_000 and free < need:
                print(f"n = {n}: skipped, {free:.1f} GB available, {need:.1f} GB needed")
                continue
            entries.append(one_size(args, n, work))
            doc = dict(meta=meta, units="seconds, ratios ours / YADE", sizes=entries)
            os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
            with atomic_write(args.out) as tmp:
                with open(tmp, "w") as f:
                    json.dump(doc, f, indent=1)
            print(table(entries[-1:]), flush=True)
    print()
    print(f"{meta['cpu']}, {meta['cpus']} cores, one thread each")
    print(table(entries))
    return 0


if __name__ == "__main__":
    sys.exit(main())
