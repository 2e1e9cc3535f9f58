"""Porosity of a settled bed against inter-particle friction: one run of a parameter study.

Shows: a study script for ``multigrain batch``. It declares its parameters
with their defaults (:func:`multigrain.params`), writes into its run folder
(:func:`multigrain.output_dir`) and declares its result scalars
(:func:`multigrain.result`), which the batch gathers into one summary table.
Run the whole study, one run per row of ``settling.csv`` (or ``settling.toml``),
on a local Dask cluster::

    multigrain batch examples/batch/settling.py examples/batch/settling.csv --workers 2

which writes ``batch-settling/<run>/`` (log, status, results, the settled
packing) and ``batch-settling/summary.csv`` / ``summary.h5``; ``--resume``
re-runs only the runs that failed or did not finish. Run alone
(``python examples/batch/settling.py``) the script uses its defaults and
writes to ``results/``.

Each run settles a cloud of spheres (linear Cundall–Strack law, local
damping) under gravity in a box
(:func:`dem_core.preparation.gravity_deposition`) and prints the porosity of
the core of the bed and the coordination number: friction keeps grains from
sliding into the gaps, so the porosity grows with the friction coefficient
(about 0.36-0.40 for frictionless spheres towards 0.42-0.45 at high friction,
a looser bed with fewer contacts; a small box like this one is looser near the
walls, hence the core). The physics check of every run is static equilibrium:
the floor carries the weight of the bed, ``F_floor / (m g) = 1``.
"""
import os

import numpy as np

import multigrain
from coupling.io.atomic import atomic_write
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import ConvergenceError, gravity_deposition

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters: the defaults; a batch table overrides any of them by column name ----------
p = multigrain.params(
    friction=0.3,          # Coulomb friction between grains [-]
    damping=0.4,           # Cundall local damping [-]
    seed=1,                # random cloud
    n_steps=60_000,        # most settling steps
)
RADIUS_RANGE = (0.8e-3, 1.2e-3)        # [m]
BOX_HI = np.array([0.008, 0.008, 0.024]) if SMOKE else np.array([0.01, 0.01, 0.03])  # [m]
CLOUD_POROSITY = 0.7                   # initial loose cloud [-]
UNBALANCED = 0.02                      # settled: unbalanced force ratio below this [-]
YOUNG, POISSON, DENSITY = 1e6, 0.25, 2500.0   # soft beads: overlaps < 0.1 % of d [Pa, -, kg/m^3]
MAX_STEPS = 1_500 if SMOKE else p.n_steps


def main():
    out = multigrain.output_dir()
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): a smaller box, at most {MAX_STEPS} steps")
    lo = np.zeros(3)
    beads = Material(YOUNG, POISSON, DENSITY, p.friction, law="linear", name="beads")
    walls = Material(YOUNG, POISSON, DENSITY, 0.0, law="linear", name="smooth walls")
    centers, radii = random_cloud(lo, BOX_HI, porosity=CLOUD_POROSITY, radius_range=RADIUS_RANGE,
                                  seed=p.seed)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=p.damping)
    scene.add_spheres(centers, radii, beads)
    box = scene.add_box(lo, BOX_HI, walls)
    print(f"{scene.particles.n} spheres, friction {p.friction}, damping {p.damping}")
    try:
        summary = gravity_deposition(scene, max_steps=MAX_STEPS, unbalanced=UNBALANCED,
                                     progress=False)
    except ConvergenceError as error:        # smoke runs stop early on purpose
        if not SMOKE:
            raise
        summary = error.summary
    weight = -scene.particles.mass.sum() * scene.gravity[2]
    floor = -scene.walls.force[box["z_lo"], 2]
    ratio = floor / weight
    top = scene.particles.position[:, 2].max()
    margin = 2.0 * RADIUS_RANGE[1]
    core_lo = lo + margin
    core_hi = np.array([BOX_HI[0] - margin, BOX_HI[1] - margin, top - 2.0 * margin])
    porosity = scene.porosity(core_lo, core_hi) if core_hi[2] > core_lo[2] else float("nan")
    coordination = scene.coordination_number()
    print(f"settled: {summary['converged']} after {summary['steps']} steps")
    if summary["converged"]:
        print(f"porosity (core of the bed) {porosity:.3f}, coordination number "
              f"{coordination:.2f}")
        print(f"floor force / weight {ratio:.4f} (static equilibrium: 1, error "
              f"{abs(ratio - 1.0):.1e})")
    else:
        print("smoke run: the bed has not settled; porosity and equilibrium check skipped")
    packing = os.path.join(out, "packing.txt")
    with atomic_write(packing) as tmp:              # complete or absent, never half written
        np.savetxt(tmp, np.column_stack([scene.particles.position, scene.particles.radius]),
                   header="x y z r [m]")
    print(f"wrote {packing}")
    multigrain.result(porosity=porosity, coordination=coordination, floor_over_weight=ratio,
                      settled=bool(summary["converged"]), steps=int(summary["steps"]),
                      n_spheres=int(scene.particles.n))


if __name__ == "__main__":
    main()
