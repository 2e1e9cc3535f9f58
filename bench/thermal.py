"""Thermal update cost per step against the DEM step of the same packing.

For each size ``n`` a packing (``--packing``): ``lattice`` (default), a jittered
simple cubic lattice of overlapping spheres (6 contacts per sphere, at rest: the
DEM step is that of a static dense packing, see :func:`build`), or ``random``, a
random sequential addition cloud (porosity 0.65, radii 0.4--0.6 mm) with the
radii grown by 5 % so that neighbours touch (:func:`build_random`; about 1
contact per sphere, no co-spherical slivers). Timed, per step, median of
``--repeat`` runs of ``--steps`` steps after one warm-up step:

``dem``             ``Scene.step`` (linear law, 1 or 2 threads, as set by ``--threads``)
``contacts_read``   reading ``contact_pairs`` and ``contact_overlap`` from the DEM exchange
                    (the scene's cache is dropped first, as after a DEM step)
``thermal_dry``     writing them into ``ThermalParticipant`` and one explicit step at its
                    stable step (the contact conductances are recomputed every step, as
                    in a coupled run)
``thermal_flow``    the same with the PFV network (particle-fluid links, pore conduction,
                    advection with the steady throat fluxes of a Stokes solve)

``ratio_*`` = (contacts_read + thermal) / dem, the *raw per-call* cost, median over
repeats of the three timed in turn; target < 0.20.

In a coupled run the thermal participant sub-cycles at its own stable step
``thermal_dt_*`` through the coupling manager, i.e. it steps once every
``thermal_dt / dem_dt`` DEM steps (``dem_steps_per_thermal_*``, at least 1), so its
share of the run time is ``ratio_*_amortised = ratio_* / dem_steps_per_thermal_*``
(the contacts are read once per thermal step). Both figures are written; the
amortised one is not a substitute for the raw one.

Which figure meets the target (10 000 and 100 000 spheres, lattice, measured on the
2-core shared machine, see bench/README.md): the raw per-call ratio of the dry step
does **not**, at about 0.25--0.5 (the contact work, about 4 ns per contact in the
thermal step, plus the DEM read and the validated thermal copy of the contacts,
against about 25 ns per contact in the DEM's own contact loop); the raw per-call
ratio of the flow step does **not** either, at about 2--6 (845 000 non-zeros of the
particle--pore, pore--pore and advection operator at 82 000 nodes for 10 648
spheres); the amortised figures **do**, by far (dry, default `sphere_prism` conductance:
one thermal step per 2e5 DEM steps; flow: one per about 190 DEM steps, amortised 0.01--0.03).

``coupled_{dry,flow}_*`` measure the same directly in a coupled run rather than by
division: the packing held by walls, the DEM and the thermal participant in a
serial :class:`coupling.CouplingManager` whose window is the thermal ``max_dt()``
(capped at ``--max-substeps`` DEM steps, default 1000), the DEM sub-cycling at its
step and the contacts copied into the thermal participant every window; ``share`` =
(thermal + field copies) / DEM wall time, from the manager's timing over three
windows after one warm-up window. ``coupled_flow`` uses the frozen Stokes field of
``thermal_flow``; ``coupled_thm`` adds a live :class:`flow.FlowParticipant` (10 Pa
across x, re-solved every window, fluid forces to the DEM; its network, pressure and
fluxes copied to the thermal participant by :func:`thermal.routes_with_flow`), so the
thermal participant re-assembles its operator whenever the throat fluxes change
(``coupled_thm_flow``: the flow participant's own time per DEM step).

``thermal_dt_flow_all_explicit`` is the stable step with ``stiff_pores=0`` (every
pore explicit): on the lattice the sliver tetrahedra set it below the DEM step
(3e-7 s for 10 648 spheres); ``n_stiff`` pores are integrated implicitly by default
(see :mod:`thermal.participant`, *Stiff pores*). Output: a table on stdout and JSON
(``--out``, default ``bench/results/thermal.json``). Timings on a shared machine
are noisy.
"""
import argparse
import json
import os
import statistics
import sys
import time

# this file is named like the package: keep its folder off the import path, and import
# the checkout it belongs to (as the other benchmarks do), not whichever copy is installed
_here = os.path.dirname(os.path.abspath(__file__))
sys.path = [os.path.dirname(_here)] + [p for p in sys.path if os.path.abspath(p or ".") != _here]

import numpy as np


def build(n, seed=0, radius=0.5e-3):
    """About ``n`` spheres on a simple cubic lattice with overlaps of 1 % of the radius
    (6 contacts per sphere, like a dense random packing) and a random jitter of 0.2 %
    of the radius (breaks the co-spherical lattice for the triangulation)."""
    from dem_core.packing import regular_lattice
    k = round(n ** (1 / 3))
    c, r = regular_lattice(np.zeros(3), np.full(3, 2 * k * radius), radius)
    c = c * 0.995 + np.random.default_rng(seed).uniform(-1, 1, c.shape) * 2e-3 * radius
    return c, r, np.zeros(3), np.full(3, 2 * k * radius * 0.995)


def build_random(n, seed=0):
    """About ``n`` spheres of a random sequential addition cloud (porosity 0.65, radii
    0.4--0.6 mm) in a cube, radii grown by 5 % so that neighbours overlap."""
    from dem_core.packing import random_cloud
    side = 0.0215 * (n / 6405) ** (1 / 3)      # 6 405 spheres in a 21.5 mm cube
    lo, hi = np.zeros(3), np.full(3, side)
    c, r = random_cloud(lo, hi, porosity=0.65, radius_range=(0.4e-3, 0.6e-3), seed=seed)
    return c, 1.05 * r, lo, hi


def interleaved(funcs, steps, repeat):
    """Median per-step time of each function, timed in turn within every repeat (so that
    a changing machine load hits all of them alike), and the per-repeat times."""
    for f in funcs:
        f()
    times = [[] for _ in funcs]
    for _ in range(repeat):
        for k, f in enumerate(funcs):
            t0 = time.perf_counter()
            for _ in range(steps):
                f()
            times[k].append((time.perf_counter() - t0) / steps)
    return times


def run(n, steps, repeat, flow, packing="lattice", max_substeps=1000):
    from dem_core import Material, Scene
    from thermal import Fluid, ThermalParticipant
    c, r, lo, hi = build(n) if packing == "lattice" else build_random(n)
    s = Scene(gravity=(0, 0, 0))
    s.add_spheres(c, r, Material(young=1e7, poisson=0.25, density=2500, friction=0.3))
    dt = 0.1 * s.critical_dt()
    s.step(dt)
    row = dict(n=n, n_particles=len(r), packing=packing)
    pairs = s.exchange.read("contact_pairs")
    row["contacts_per_particle"] = 2 * pairs.shape[0] / n

    def read():                  # as after a DEM step (the scene caches them per state)
        s.__dict__.pop("_touching_cache", None)
        s.exchange.read("contact_pairs"), s.exchange.read("contact_overlap")
    overlap = s.exchange.read("contact_overlap")
    solid = dict(density=2500.0, heat_capacity=800.0, conductivity=1.0)
    th = ThermalParticipant(c, r, lo, hi, contacts="exchange", temperature=300.0, **solid)
    th.set_face_temperature("x_lo", 350.0)

    def step(t=th):
        t.exchange.write("contact_pairs", pairs)
        t.exchange.write("contact_overlap", overlap)
        t.step(t.stable_dt())

    def step_flow(t, pairs, overlap):
        t.exchange.write("contact_pairs", pairs)
        t.exchange.write("contact_overlap", overlap)
        t.step(t.stable_dt())
    t_dem, t_read, t_dry = interleaved([lambda: s.step(dt), read, step], steps, repeat)
    row["dem"] = statistics.median(t_dem)
    row["contacts_read"] = statistics.median(t_read)
    row["thermal_dry"] = statistics.median(t_dry)
    row["ratio_dry"] = statistics.median([(a + b) / c for a, b, c in zip(t_read, t_dry, t_dem)])
    row["dem_dt"] = dt
    row["thermal_dt_dry"] = th.stable_dt()
    row["dem_steps_per_thermal_dry"] = max(1.0, row["thermal_dt_dry"] / dt)
    row["ratio_dry_amortised"] = row["ratio_dry"] / row["dem_steps_per_thermal_dry"]
    if flow:
        from flow import PoreNetwork, StokesSolver
        t0 = time.perf_counter()
        net = PoreNetwork.from_packing(c, r, lo, hi)
        sol = StokesSolver(net)
        sol.set_face_pressure("x_lo", 10.0)
        sol.set_face_pressure("x_hi", 0.0)
        p = sol.solve()
        row["network_build_and_solve"] = time.perf_counter() - t0
        row["n_pores"] = net.n_pores
        tf = ThermalParticipant(c, r, lo, hi, contacts="exchange", temperature=300.0,
                                fluid=Fluid(), **solid)
        tf.set_flow(net, p)
        tf.set_inlet_temperature("x_lo", 350.0)
        t_dem, t_read, t_flow = interleaved([lambda: s.step(dt), read,
                                             lambda: step_flow(tf, pairs, overlap)], steps, repeat)
        row["thermal_flow"] = statistics.median(t_flow)
        row["dem_flow_packing"] = statistics.median(t_dem)
        row["ratio_flow"] = statistics.median([(a + b) / c for a, b, c in
                                               zip(t_read, t_flow, t_dem)])
        row["thermal_dt_flow"] = tf.stable_dt()
        row["n_stiff"] = int(tf._op["stiff"].sum())
        row["dem_steps_per_thermal_flow"] = max(1.0, row["thermal_dt_flow"] / dt)
        row["ratio_flow_amortised"] = row["ratio_flow"] / row["dem_steps_per_thermal_flow"]
        explicit = ThermalParticipant(c, r, lo, hi, contacts="exchange", temperature=300.0,
                                      fluid=Fluid(), stiff_pores=0.0, **solid)
        explicit.set_flow(net, p)
        explicit.set_inlet_temperature("x_lo", 350.0)
        explicit.exchange.write("contact_pairs", pairs)
        explicit.exchange.write("contact_overlap", overlap)
        row["thermal_dt_flow_all_explicit"] = explicit.stable_dt()
    def boxed():
        scene = Scene(gravity=(0, 0, 0))          # held by walls: the lattice stays dense
        material = Material(young=1e7, poisson=0.25, density=2500, friction=0.3)
        scene.add_spheres(c, r, material)
        scene.add_box(lo, hi, material)
        return scene

    for label, participant in [("dry", th)] + ([("flow", tf)] if flow else []):
        row.update({f"coupled_{label}_{k}": v for k, v in
                    coupled(boxed(), participant, dt, max_substeps).items()})
    if flow:                                      # the flow field re-solved every window
        from flow import FlowParticipant
        live = FlowParticipant(c, r, lo, hi, viscosity=1e-3, displacement_tolerance=float("inf"))
        live.set_face_pressure("x_lo", 10.0)
        live.set_face_pressure("x_hi", 0.0)
        from thermal import routes_with_flow
        heat = ThermalParticipant(c, r, lo, hi, contacts="exchange", temperature=300.0,
                                  fluid=Fluid(), **solid)
        heat.set_inlet_temperature("x_lo", 350.0)
        scene = boxed()
        live.step(dt)                             # a network for the thermal max_dt
        for source, field, _, target in routes_with_flow(live.name, heat.name):
            if source == live.name:
                heat.exchange.write(target, live.exchange.read(field))
        row.update({f"coupled_thm_{k}": v for k, v in
                    coupled(scene, heat, dt, max_substeps, flow=live).items()})
    return row


def coupled(scene, thermal, dem_dt, max_substeps, n_windows=3, flow=None):
    """Thermal share of a real coupled run: ``scene`` and ``thermal`` in a
    :class:`coupling.CouplingManager` (serial), window = ``min(thermal.max_dt(),
    max_substeps * dem_dt)``, the DEM sub-cycling at ``dem_dt``, the contacts copied
    from the DEM to the thermal participant every window. Returns the DEM steps per
    window, the manager's wall times per DEM step of each participant and of the
    field copies, and ``share`` = (thermal + copies) / DEM."""
    from coupling import Coupling, CouplingManager

    window = min(thermal.max_dt(), max_substeps * dem_dt)
    substeps = max(1, int(round(window / dem_dt)))
    window = substeps * dem_dt
    couplings = [Coupling(scene.name, "contact_pairs", thermal.name, "contact_pairs"),
                 Coupling(scene.name, "contact_overlap", thermal.name, "contact_overlap")]
    participants = [scene, thermal]
    if flow is not None:                  # DEM -> flow -> heat, fluid forces back to the DEM
        from thermal import routes_with_flow
        participants = [scene, flow, thermal]
        couplings += [Coupling(scene.name, "position", flow.name, "position"),
                      Coupling(flow.name, "fluid_force", scene.name, "external_force")]
        couplings += [Coupling(*route) for route in routes_with_flow(flow.name, thermal.name)]
    m = CouplingManager(participants, couplings, window=window, substeps={scene.name: substeps})
    m.run(n_windows=1, progress=False)                              # warm-up
    before = {k: v["wall_time"] for k, v in m.timing.items()}
    m.run(n_windows=n_windows, progress=False)
    wall = {k: v["wall_time"] - before[k] for k, v in m.timing.items()}
    steps = substeps * n_windows
    dem, th, copies = wall[scene.name] / steps, wall[thermal.name] / steps, wall["manager"] / steps
    contacts = 2 * scene.exchange.read("contact_overlap").shape[0] / thermal.n_particles
    out = dict(dem_steps_per_window=substeps, dem=dem, thermal=th, copies=copies,
               share=(th + copies) / dem, contacts_per_particle_end=contacts)
    if flow is not None:
        out["flow"] = wall[flow.name] / steps
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-flow", action="store_true")
    ap.add_argument("--max-substeps", type=int, default=1000,
                    help="cap on the DEM steps per window of the coupled run")
    ap.add_argument("--packing", choices=("lattice", "random"), default="lattice")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "thermal.json"))
    a = ap.parse_args(argv)
    from coupling._jit import set_num_threads
    set_num_threads(a.threads)
    rows = [run(n, a.steps, a.repeat, not a.no_flow, a.packing, a.max_substeps) for n in a.n]
    nan = float("nan")
    print(f"{a.packing}, {a.threads} thread(s); raw = per call, amortised = per DEM step "
          "when sub-cycling at the thermal stable step")
    print(f"{'spheres':>8} {'c/p':>5} {'dem ms':>7} {'read ms':>7} {'dry ms':>7} {'flow ms':>8} "
          f"{'dry/dem':>8} {'flow/dem':>8} {'dt_flow s':>9} {'dry amort':>9} {'flow amort':>10} "
          f"{'dry coupl':>9} {'flow coupl':>10} {'thm coupl':>9}")
    for r in rows:
        print(f"{r['n_particles']:>8} {r['contacts_per_particle']:>5.2f} {1e3 * r['dem']:>7.3f} "
              f"{1e3 * r['contacts_read']:>7.3f} {1e3 * r['thermal_dry']:>7.3f} "
              f"{1e3 * r.get('thermal_flow', nan):>8.3f} {r['ratio_dry']:>8.3f} "
              f"{r.get('ratio_flow', nan):>8.3f} {r.get('thermal_dt_flow', nan):>9.2e} "
              f"{r['ratio_dry_amortised']:>9.1e} {r.get('ratio_flow_amortised', nan):>10.1e} "
              f"{r['coupled_dry_share']:>9.1e} {r.get('coupled_flow_share', nan):>10.1e} "
              f"{r.get('coupled_thm_share', nan):>9.1e}")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    from coupling.io.atomic import write_text
    write_text(a.out, json.dumps(dict(threads=a.threads, load=os.getloadavg()[0], rows=rows), indent=1))


if __name__ == "__main__":
    main()
