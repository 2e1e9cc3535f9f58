"""Compare two benchmark results: a table of each figure old / new, exit 1 on a regression.

Usage::

    python bench/compare.py OLD.json NEW.json [--tolerance 0.03]

Reads the JSON of ``bench/dem.py``, ``bench/dem_extensions.py`` or
``bench/flow.py`` (a ``runs`` list). Runs are matched by the fields that
identify them (``scenario``, ``n_particles`` / ``n_spheres``, ``threads``).
Figures judged, where both runs have them:

* higher is better: ``cundall_number``, ``cundall_best_chunk`` [particle-steps/s];
* lower is better: the flow stages and coupled-window times [s], peak memory
  of a flow run [GB], and ``rss_per_particle_bytes`` of DEM runs with
  n >= 64000 (below that the process baseline dominates, as in ``bench/dem.py``).

A figure is *worse* when it moved the wrong way by more than ``tolerance``
(relative to the old value); the exit status is 1 if any is. Runs found in
one file only are listed, not judged. Timings follow the machine's load:
compare runs made one after the other on the same machine (the load average
of each run is shown when recorded).
"""
from __future__ import annotations

import argparse
import json
import sys

HIGHER = ("cundall_number", "cundall_best_chunk")
LOWER = ("triangulate", "geometry", "factorize", "solve", "resolve", "cg", "total_direct", "total_cg",
         "one_call", "staged_total",
         "coupled_step", "coupled_dem", "coupled_flow", "coupled_manager", "coupled_step_1_thread",
         "peak_rss_gb", "rss_per_particle_bytes")
KEY_FIELDS = ("scenario", "n_particles", "n_spheres", "threads")
#: rss_per_particle_bytes is judged from this size on (bench/dem.py's MEMORY_TARGET_MIN_N)
MEMORY_MIN_N = 64000


def load_runs(path: str) -> dict[tuple, dict]:
    """``{run key: run}`` of a benchmark JSON file; the key is ``((field, value), ...)``."""
    with open(path) as f:
        try:
            doc = json.load(f)
        except json.JSONDecodeError as error:
            raise ValueError(f"{path!r} is not JSON: {error}") from None
    runs = doc.get("runs") if isinstance(doc, dict) else None
    if not isinstance(runs, list):
        raise ValueError(f"{path!r} has no 'runs' list: not a result of bench/dem.py, "
                         "dem_extensions.py or flow.py")
    out = {}
    for run in runs:
        key = tuple((k, run[k]) for k in KEY_FIELDS if k in run)
        if "threads" not in run and isinstance(doc.get("threads"), int):   # dem_extensions: one count per file
            key += (("threads", doc["threads"]),)
        out[key] = run
    return out


def figures(run: dict) -> dict[str, tuple[float, bool]]:
    """``{figure: (value, higher_is_better)}`` of a run."""
    out = {}
    for name in HIGHER + LOWER:
        value = run.get(name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if name == "rss_per_particle_bytes" and run.get("n_particles", 0) < MEMORY_MIN_N:
                continue
            out[name] = (float(value), name in HIGHER)
    return out


def compare(old: dict, new: dict, tolerance: float) -> tuple[list[list[str]], int]:
    """Table rows and the number of figures worse than ``tolerance``."""
    rows = [["run", "figure", "old", "new", "new/old", ""]]
    n_worse = 0
    for key in list(old) + [k for k in new if k not in old]:
        label = " ".join(f"{v}" for _, v in key) or "-"
        if key not in old or key not in new:
            rows.append([label, f"(only in the {'new' if key in new else 'old'} file)", "", "", "", ""])
            continue
        load = [r.get("loadavg_before", r.get("load_average")) for r in (old[key], new[key])]
        if all(isinstance(x, (int, float)) for x in load):
            label += f" (load {load[0]:.1f} / {load[1]:.1f})"
        f_old, f_new = figures(old[key]), figures(new[key])
        for name in (n for n in f_old if n in f_new):
            a, higher = f_old[name]
            b = f_new[name][0]
            ratio = b / a if a else float("inf")
            worse = (ratio < 1.0 - tolerance) if higher else (ratio > 1.0 + tolerance)
            better = (ratio > 1.0 + tolerance) if higher else (ratio < 1.0 - tolerance)
            n_worse += worse
            rows.append([label, name, f"{a:.4g}", f"{b:.4g}", f"{ratio:.3f}",
                         "WORSE" if worse else ("better" if better else "")])
            label = ""
    return rows, n_worse


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--tolerance", type=float, default=0.03,
                   help="allowed relative change for the worse (default %(default)s)")
    args = p.parse_args(argv)
    if not 0.0 <= args.tolerance < 1.0:
        p.error(f"--tolerance must lie in [0, 1), got {args.tolerance}")
    try:
        rows, n_worse = compare(load_runs(args.old), load_runs(args.new), args.tolerance)
    except (OSError, ValueError) as error:
        print(f"compare.py: {error}", file=sys.stderr)
        return 2
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    for k, row in enumerate(rows):
        print("  ".join(c.rjust(w) if 2 <= j <= 4 else c.ljust(w) for j, (c, w) in enumerate(zip(row, widths))))
        if k == 0:
            print("  ".join("-" * w for w in widths))
    print(f"\n{n_worse} figure(s) worse by more than {100 * args.tolerance:g} %")
    return 1 if n_worse else 0


if __name__ == "__main__":
    sys.exit(main())
