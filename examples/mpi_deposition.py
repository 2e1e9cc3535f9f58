"""Gravity deposition on MPI ranks: one script, serial or ``mpiexec -n 4 python examples/mpi_deposition.py``.

Shows: :func:`dem_core.parallel.distribute` of the serial scene every rank
builds (on one rank it returns the scene itself, so ``python
examples/mpi_deposition.py`` runs serially), callbacks and reductions that see
the serial values (the bottom-wall force, the porosity, the unbalanced force),
the decomposition figures (:attr:`DistributedScene.stats`: owned spheres per
rank, ghosts, bytes sent per step, migrations, re-partitions), VTK output as one
``.vtu`` piece per rank under a ``.pvtu`` index, and a checkpoint that restarts
on any number of ranks (:meth:`DistributedScene.load`).
Prints the bottom-wall force against the weight of the spheres and the porosity
of the bed (rank 0 prints; the values are the same on every rank).

Open ``results/mpi_deposition/particles.pvd`` in ParaView (one data set per
frame, colour by ``rank`` to see the subdomains). Restart from the checkpoint on
another number of ranks with ``DistributedScene.load("results/mpi_deposition/deposited.h5")``.
"""
import os

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.parallel import DistributedScene, distribute

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
RADIUS_RANGE = (0.8e-3, 1.2e-3)        # [m]
BOX_HI = np.array([0.01, 0.01, 0.02]) if SMOKE else np.array([0.03, 0.03, 0.06])   # [m]
CLOUD_POROSITY = 0.7                   # initial loose cloud [-]
YOUNG, POISSON, DENSITY, FRICTION = 1e7, 0.25, 2500.0, 0.4
DAMPING = 0.3                          # Cundall local damping [-]
STEPS = 600 if SMOKE else 60_000
FRAME_EVERY = 200 if SMOKE else 5_000  # steps between VTK frames
OUT = os.path.join("results", "mpi_deposition")


def build_scene():
    """The serial scene: the same on every rank (same seed)."""
    beads = Material(YOUNG, POISSON, DENSITY, FRICTION, name="glass")
    walls = Material(YOUNG, POISSON, DENSITY, 0.0, name="smooth wall")
    centers, radii = random_cloud((0, 0, 0), BOX_HI, porosity=CLOUD_POROSITY, radius_range=RADIUS_RANGE,
                                  seed=1)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=DAMPING)
    scene.add_spheres(centers, radii, beads)
    box = scene.add_box((0, 0, 0), BOX_HI, walls)
    return scene, box["z_lo"]


def main():
    scene, bottom = build_scene()
    weight = float(-scene.particles.mass.sum() * scene.gravity[2])
    n = scene.particles.n
    sim = distribute(scene)                   # the scene itself on one rank
    rank, size = getattr(sim, "rank", 0), getattr(sim, "size", 1)

    def say(text):
        if rank == 0:
            print(text, flush=True)

    if SMOKE:
        say(f"smoke run (MULTIGRAIN_SMOKE=1): a small box, {STEPS} steps (the bed does not settle)")
    dt = 0.5 * sim.critical_dt()
    say(f"{n} spheres on {size} rank(s), dt = {dt:.3g} s")
    os.makedirs(OUT, exist_ok=True)
    sim.add_callback(lambda s: s.write_vtk(OUT), every=FRAME_EVERY)
    sim.write_vtk(OUT)
    sim.run(STEPS, dt, progress=False)
    sim.write_vtk(OUT)
    force = -float(sim.walls.force[bottom, 2])   # the bed pushes the bottom wall down (-z)
    position = sim.gather("position")             # every sphere, serial order, on every rank
    top = float(np.max(position[:, 2]))
    core_lo = np.array([2, 2, 2]) * RADIUS_RANGE[1]
    core_hi = np.array([BOX_HI[0], BOX_HI[1], top]) - np.array([2, 2, 4]) * RADIUS_RANGE[1]
    porosity = sim.porosity(core_lo, core_hi) if np.all(core_hi > core_lo) else float("inf")
    unbalanced = sim.unbalanced_force()
    say(f"simulated {sim.time:.4f} s in {sim.step_count} steps")
    say(f"bottom-wall force / weight {force / weight:.4f} (1 once the bed has settled)")
    say(f"porosity (core of the bed) {porosity:.3f}, unbalanced force ratio {unbalanced:.3g}")
    if size > 1:
        stats = sim.stats
        say(f"owned spheres per rank {stats['counts'].tolist()}, ghost fraction "
            f"{stats['ghost_fraction']:.3f}, {stats['bytes_sent_per_step'] / 1e3:.1f} kB sent per step, "
            f"{stats['migrations']} migrations, {stats['rebalances']} re-partitions")
    path = os.path.join(OUT, "deposited.h5")
    sim.save(path)
    restored = DistributedScene.load(path)    # any number of ranks restarts from it
    say(f"checkpoint {path}: restored at t = {restored.time:.4f} s on {getattr(restored, 'size', 1)} rank(s)")
    say(f"VTK series in {OUT}/particles.pvd")
    return sim


if __name__ == "__main__":
    main()
