r"""Two-phase (unsaturated) pore-network benchmark: the drainage curve of a frozen packing.

Usage::

    python bench/unsaturated.py                   # n = 10000, 50 levels, one thread
    python bench/unsaturated.py --n 1000 10000 --repeat 3 --out bench/results/mine.json

Packing: polydisperse spheres (r uniform in [0.8, 1.2] mm) of a random loose
cloud (:func:`dem_core.packing.random_cloud`, porosity 0.7) in a cube, as
``bench/flow.py``; drainage from ``z_hi`` with the wetting reservoir at
``z_lo``, trapping on, water--air (0.072 N/m, contact angle 0). Numba runs on
one thread (``numba.set_num_threads(1)``). Timed stages (best of ``--repeat``
runs, wall seconds, after one untimed run that compiles or loads the kernels):

* ``triangulate``: :func:`flow.regular_triangulation`;
* ``geometry``: :class:`flow.PoreNetwork` (pore and throat geometry, conductances);
* ``entry``: :func:`flow.two_phase.entry_pressures` (MSP of every throat) and
  :func:`flow.two_phase.imbibition_pressures` (inscribed spheres), on a fresh
  network each time (no cached pore groups or inscribed radii);
* ``choose_levels``: the choice of the 50 pressures (:func:`flow.drainage_curve` with an
  integer ``levels``: a drainage without trapping at up to 41 quantiles of the
  thresholds);
* ``invasion``: the 50 drainage steps :meth:`flow.TwoPhaseState.drain` with
  trapping (invasion percolation, reverse union-find, trapped flags, Sw);
* ``imbibition``: the 49 imbibition steps back (not part of the target);
* ``curve`` = entry + choose_levels + invasion: :func:`flow.drainage_curve`
  (``imbibition=False``) of an existing network, the target of the issue ("the
  full drainage curve (50 capillary pressure levels) of a 10 000-sphere packing,
  frozen, in under 5 s on one thread"); ``curve_with_network`` adds
  ``triangulate`` and ``geometry`` (the packing's network built from scratch).
"""

import argparse
import json
import os
import platform
import resource
import sys
import time

import numba
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from coupling.io.atomic import atomic_write          # noqa: E402
from dem_core.packing import random_cloud            # noqa: E402
from flow import PoreNetwork, TwoPhaseState, regular_triangulation   # noqa: E402
from flow.two_phase import _levels, entry_pressures, imbibition_pressures   # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "results", "unsaturated.json")
SIZES = (10000,)
R0 = 1e-3
GAMMA = 0.072
LEVELS = 50
TARGET = 5.0


def packing(n, seed=1):
    side = (n * 4.0 / 3.0 * np.pi * R0 ** 3 / (1.0 - 0.7)) ** (1.0 / 3.0)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(0.8 * R0, 1.2 * R0),
                                  seed=seed)
    return centers, radii, np.zeros(3), np.full(3, side)


def clock(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def run(n, repeat):
    centers, radii, lo, hi = packing(n)
    best = {}

    def keep(name, seconds):
        best[name] = min(best.get(name, np.inf), seconds)

    for attempt in range(repeat + 1):
        t_tri, tri = clock(lambda: regular_triangulation(centers, radii, lo, hi))
        t_geo, net = clock(lambda: PoreNetwork(tri))
        t_entry, _ = clock(lambda: (entry_pressures(net, GAMMA), imbibition_pressures(net, GAMMA)))
        state = TwoPhaseState(net, GAMMA)
        t_levels, levels = clock(lambda: _levels(state, LEVELS))

        def drain_all():
            return [(state.drain(p), state.saturation())[1] for p in levels]

        t_inv, sw = clock(drain_all)

        def imbibe_all():
            return [(state.imbibe(p), state.saturation())[1] for p in levels[-2::-1]]

        t_imb, sw_imb = clock(imbibe_all)
        if attempt == 0:
            continue                                  # compile / load the kernels
        for name, t in (("triangulate", t_tri), ("geometry", t_geo), ("entry", t_entry),
                        ("choose_levels", t_levels), ("invasion", t_inv), ("imbibition", t_imb)):
            keep(name, t)
    best["curve"] = best["entry"] + best["choose_levels"] + best["invasion"]
    best["curve_with_network"] = best["curve"] + best["triangulate"] + best["geometry"]
    return dict(n_spheres=n, n_pores=int(net.n_pores), n_throats=int(net.n_throats),
                n_levels=LEVELS, repeat=repeat, threads=numba.get_num_threads(),
                residual_saturation=float(sw[-1]), final_imbibition_saturation=float(sw_imb[-1]),
                air_entry_pa=float(levels[int(np.argmax(np.asarray(sw) < 0.5))]),
                target_s=TARGET, curve_within_target=bool(best["curve"] < TARGET),
                peak_rss_gb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6, **best)


COLUMNS = ["n_spheres", "n_throats", "triangulate", "geometry", "entry", "choose_levels", "invasion",
           "imbibition", "curve", "curve_with_network"]


def table(rows):
    lines = ["  ".join(f"{c:>18}" for c in COLUMNS)]
    for r in rows:
        cells = []
        for c in COLUMNS:
            v = r.get(c)
            cells.append(f"{'-':>18}" if v is None else
                         f"{v:>18d}" if isinstance(v, int) else f"{v:>18.4f}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="*", default=list(SIZES))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out", default=DEFAULT_OUT)
    args = p.parse_args(argv)
    numba.set_num_threads(1)
    rows = []
    for n in args.n:
        rows.append(run(n, args.repeat))
        doc = dict(meta=dict(machine=platform.machine(), python=platform.python_version(),
                             numpy=np.__version__, numba=numba.__version__,
                             load_1min=os.getloadavg()[0],
                             time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())),
                   units="seconds (best of repeat), Pa, GB", runs=rows)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with atomic_write(args.out) as tmp:
            with open(tmp, "w") as f:
                json.dump(doc, f, indent=1)
    print(table(rows))
    for r in rows:
        print(f"n={r['n_spheres']}: drainage curve of {LEVELS} levels {r['curve']:.2f} s "
              f"(target < {TARGET:g} s, triangulation and geometry excluded; "
              f"{r['curve_with_network']:.2f} s with them), residual Sw "
              f"{r['residual_saturation']:.3f}, air entry {r['air_entry_pa']:.0f} Pa")
    return 0


if __name__ == "__main__":
    sys.exit(main())
