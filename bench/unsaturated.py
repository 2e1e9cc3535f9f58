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

Coupled part (:func:`coupled_run`, ``--coupled-n``, default 4000 spheres; 0 skips it): on one
packing, a window (one DEM step, :class:`coupling.CouplingManager`) of DEM +
:class:`flow.UnsaturatedFlowParticipant` (drained to the level where S_w first falls below
0.5) against DEM + transient PFV (:class:`flow.FlowParticipant` with ``bulk_modulus``), both
between re-triangulations (``*_step``: the participant's share of the window), and one
re-triangulation of each (``*_retriangulate``); ``unsaturated_drain_increment`` is one 1 %
rise of the capillary pressure (invasion and forces). Target: ``step_ratio`` =
unsaturated / transient step <= 1 ("with the DEM coupled, the drainage step costs no more
than a transient PFV step").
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
from flow import PoreNetwork, TwoPhaseState, regular_triangulation   # noqa: E402
from flow.two_phase import _levels, entry_pressures, imbibition_pressures   # noqa: E402

DEFAULT_OUT = os.path.join(HERE, "results", "unsaturated.json")
SIZES = (10000,)
GAMMA = 0.072
LEVELS = 50
TARGET = 5.0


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


COLUMNS = ["n_spheres", "n_throats", "triangulate", "geometry", "entry", "choose_levels",
           "invasion", "imbibition", "curve", "curve_with_network"]


def table(rows):
    """Text table of the frozen-packing rows [s]."""
    return numeric_table(rows, COLUMNS, width=18)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, nargs="*", default=list(SIZES))
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--coupled-n", type=int, nargs="*", default=list(COUPLED_SIZES))
    p.add_argument("--coupled-windows", type=int, default=50)
    args = p.parse_args(argv)
    numba.set_num_threads(1)
    rows = []
    coupled = [coupled_run(n, args.coupled_windows, args.repeat) for n in args.coupled_n if n > 0]
    for n in args.n:
        rows.append(run(n, args.repeat))
        doc = dict(meta=dict(machine=platform.machine(), python=platform.python_version(),
                             numpy=np.__version__, numba=numba.__version__,
                             load_1min=os.getloadavg()[0],
                             time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())),
                   units="seconds (best of repeat), Pa, GB", runs=rows, coupled=coupled)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with atomic_write(args.out) as tmp:
            with open(tmp, "w") as f:
                json.dump(doc, f, indent=1)
    print(table(rows))
    if coupled:
        print(coupled_table(coupled))
    for r in rows:
        print(f"n={r['n_spheres']}: drainage curve of {LEVELS} levels {r['curve']:.2f} s "
              f"(target < {TARGET:g} s, triangulation and geometry excluded; "
              f"{r['curve_with_network']:.2f} s with them), residual Sw "
              f"{r['residual_saturation']:.3f}, air entry {r['air_entry_pa']:.0f} Pa")
    for r in coupled:
        print(f"n={r['n_spheres']} coupled: unsaturated step {r['unsaturated_step']:.3g} s, "
              f"transient PFV step {r['transient_step']:.3g} s (ratio {r['step_ratio']:.3g}, "
              f"target <= 1); re-triangulation {r['unsaturated_retriangulate']:.3g} s vs "
              f"{r['transient_retriangulate']:.3g} s; drainage increment "
              f"{r['unsaturated_drain_increment']:.3g} s")
    return 0

# -- coupled part: DEM + unsaturated participant against DEM + transient PFV ------------------

COUPLED_SIZES = (4000,)


def _coupled_window(centers, radii, lo, hi, participant, n_windows):
    """Mean wall seconds per window (one DEM step + one step of ``participant``) after 20
    warm-up windows, split by participant; the participant's re-triangulation is off
    (``displacement_tolerance=inf``: the steady state between triangulations)."""
    import warnings

    from coupling import CouplingManager
    from dem_core import Material, Scene
    from flow.routes import routes_with_dem

    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(centers, radii, Material(1e8, 0.3, 2600.0, 0.5))
    scene.add_box(lo, hi, Material(1e8, 0.3, 2600.0, 0.5))
    scene.dt = scene.max_dt()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")              # a loose cloud: PackingWarning
        m = CouplingManager([scene, participant], routes_with_dem("dem", participant.name,
                                                                  radius=False),
                            window=scene.dt)
        m.run(n_windows=1, progress=False)          # triangulation, state, factor
        m.run(n_windows=20, progress=False)
    before = {k: v["wall_time"] for k, v in m.timing.items()}
    t0 = time.perf_counter()
    m.run(n_windows=n_windows, progress=False)
    total = (time.perf_counter() - t0) / n_windows
    after = m.timing
    out = {"window": total}
    out.update({("flow" if k == participant.name else k):
                (after[k]["wall_time"] - before.get(k, 0.0)) / n_windows for k in after})
    return out


def coupled_run(n, n_windows=50, repeat=3, seed=1):
    """Coupled timings of ``n`` spheres: the unsaturated participant (drained to the level
    where its saturation first falls below 0.5, many interfaces) and a transient PFV
    participant (water, K_f = 2.2 GPa, p = 0 on z_hi) on the same packing; per window and
    per re-triangulation (best of ``repeat``: triangulation, network, and the carried-over
    and re-equilibrated phases, resp. the carried-over pressure; the transient factor is
    built at its next step) and per drainage increment (a 1 % rise of the capillary
    pressure: invasion and forces)."""
    import warnings

    from flow import FlowParticipant, UnsaturatedFlowParticipant
    from flow.two_phase import TwoPhaseState

    centers, radii, lo, hi = packing(n, seed)
    gamma = 0.0728
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        unsat = UnsaturatedFlowParticipant(centers, radii, lo, hi, gamma,
                                           displacement_tolerance=math.inf)
        unsat.step(1.0)
        probe = TwoPhaseState(unsat.network, gamma)
        pc = 0.0
        for pc in np.linspace(0.0, 4.0 * gamma / radii.min(), 51)[1:]:
            probe.drain(pc)
            if probe.saturation() < 0.5:
                break
        unsat.set_capillary_pressure(pc)
        flow = FlowParticipant(centers, radii, lo, hi, viscosity=1e-3, bulk_modulus=2.2e9,
                               displacement_tolerance=math.inf)
        flow.set_face_pressure("z_hi", 0.0)
        flow.step(1e-6)
    out = dict(n_spheres=n, n_pores=int(unsat.network.n_pores), capillary_pressure=float(pc),
               saturation=float(unsat.saturation()),
               n_interfaces=int(unsat.state.interfaces().size))
    best = {}
    for _ in range(repeat):
        for label, participant in (("unsaturated", unsat), ("transient", flow)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                participant.triangulate()
                t = time.perf_counter() - t0
            best[f"{label}_retriangulate"] = min(best.get(f"{label}_retriangulate", np.inf), t)
    out.update(best)
    level = pc
    t0 = time.perf_counter()
    for _ in range(5):                               # five drainage increments of 1 %
        level *= 1.01
        unsat.set_capillary_pressure(level)
    out["unsaturated_drain_increment"] = (time.perf_counter() - t0) / 5
    for label, participant in (("unsaturated", unsat), ("transient", flow)):
        res = _coupled_window(centers, radii, lo, hi, participant, n_windows)
        out[f"{label}_window"] = res["window"]
        out[f"{label}_step"] = res["flow"]
        out[f"{label}_dem"] = res["dem"]
    out["step_ratio"] = out["unsaturated_step"] / out["transient_step"]
    out["retriangulate_ratio"] = out["unsaturated_retriangulate"] / out["transient_retriangulate"]
    return out


COUPLED_COLUMNS = ("n_spheres", "n_pores", "n_interfaces", "unsaturated_step", "transient_step",
                   "step_ratio", "unsaturated_drain_increment", "unsaturated_retriangulate",
                   "transient_retriangulate", "retriangulate_ratio", "unsaturated_dem")


def coupled_table(rows):
    """Text table of :func:`coupled_run` rows (seconds; ratios unsaturated / transient)."""
    return numeric_table(rows, COUPLED_COLUMNS, width=10, digits=".4g")


if __name__ == "__main__":
    sys.exit(main())
