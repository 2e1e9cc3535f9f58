"""Gravity deposition of a polydisperse cloud of glass beads into a box.

Shows: a random loose cloud (:func:`dem_core.packing.random_cloud`), the
linear Cundall–Strack law with local damping, a progress bar, VTK/PVD output
every few milliseconds of simulated time, a recorder of the kinetic energy and
the unbalanced force (:class:`coupling.io.Recorder`, plotted to PNG) and an
HDF5 checkpoint at the end.
Prints the settled porosity, coordination number and the bottom-wall force
against the weight of the packing.

Open ``results/gravity_deposition/particles.pvd`` in ParaView (Glyph filter,
sphere glyphs scaled by ``radius``) to watch the deposition, and
``multigrain plot results/gravity_deposition/history.h5 time kinetic_energy`` to
plot the recorded history again.
"""
import os

import numpy as np

from coupling.io import Recorder
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import gravity_deposition, kinetic_energy

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
RADIUS_RANGE = (0.8e-3, 1.2e-3)        # [m]
BOX = (np.zeros(3), np.array([0.02, 0.02, 0.04]) if not SMOKE else np.array([0.01, 0.01, 0.02]))
CLOUD_POROSITY = 0.7                   # initial loose cloud [-]
YOUNG, POISSON, DENSITY, FRICTION = 1e7, 0.25, 2500.0, 0.4
DAMPING = 0.3                          # Cundall local damping [-]
MAX_STEPS = 200_000 if not SMOKE else 4_000
FRAME_EVERY = 2_000                    # steps between VTK frames
RECORD_EVERY = 100                     # steps between recorded rows
OUT = os.path.join("results", "gravity_deposition")


def main():
    lo, hi = BOX
    beads = Material(YOUNG, POISSON, DENSITY, FRICTION, law="linear", name="glass")
    walls = Material(YOUNG, POISSON, DENSITY, 0.0, law="linear", name="smooth wall")
    centers, radii = random_cloud(lo, hi, porosity=CLOUD_POROSITY, radius_range=RADIUS_RANGE, seed=1)

    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=DAMPING)
    scene.add_spheres(centers, radii, beads)
    box = scene.add_box(lo, hi, walls)
    dt = 0.5 * scene.critical_dt()
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): a smaller box, at most {MAX_STEPS} steps")
    print(f"{scene.particles.n} spheres, dt = {dt:.3g} s (half the P-wave step)")

    os.makedirs(OUT, exist_ok=True)
    scene.add_callback(lambda s: s.write_vtk(OUT), every=FRAME_EVERY)
    # the unbalanced force is inf until the first contact carries force
    history = Recorder(os.path.join(OUT, "history.h5"), allow_inf=True,
                       units={"time": "s", "kinetic_energy": "J", "unbalanced_force": "-"})
    scene.add_callback(history.callback(lambda s: {
        "time": s.time, "kinetic_energy": kinetic_energy(s),
        "unbalanced_force": s.unbalanced_force()}), every=RECORD_EVERY)
    scene.write_vtk(OUT)
    try:
        summary = gravity_deposition(scene, max_steps=MAX_STEPS, dt=dt, progress=True)
    except RuntimeError as error:   # ConvergenceError: report and keep the state
        if not SMOKE:
            raise
        summary = error.summary
    scene.write_vtk(OUT)
    print(f"settled: {summary['converged']} after {summary['steps']} steps")

    weight = -scene.particles.mass.sum() * scene.gravity[2]
    bottom = scene.walls.force[box["z_lo"], 2]
    top = scene.particles.position[:, 2].max()
    sub_lo = lo + np.array([2, 2, 2]) * RADIUS_RANGE[1]
    sub_hi = np.array([hi[0], hi[1], top]) - np.array([2, 2, 4]) * RADIUS_RANGE[1]
    print(f"simulated {scene.time:.3f} s, {scene.rebuild_count} neighbour-list rebuilds")
    print(f"unbalanced force ratio     {scene.unbalanced_force():.3g}")
    if SMOKE and not summary["converged"]:
        print(f"smoke run: the bed has not settled in {summary['steps']} steps; porosity, "
              "coordination and wall-force checks skipped")
    else:
        print(f"porosity (core of the bed) {scene.porosity(sub_lo, sub_hi):.3f}")
        print(f"coordination number        {scene.coordination_number():.2f}")
        print(f"bottom-wall force / weight {-bottom / weight:.4f}")
    path = os.path.join(OUT, "deposited.h5")
    scene.save(path)
    print(f"VTK series in {OUT}/particles.pvd, checkpoint {path}")
    picture = history.plot("time", "kinetic_energy", "unbalanced_force", logy=True, subplots=True,
                           out=os.path.join(OUT, "history.png"))
    history.close()
    energy = history.data()["kinetic_energy"]
    print(f"history: {history.n_rows} rows in {history.path} (kinetic energy peak "
          f"{np.nanmax(energy):.3g} J, last {energy[-1]:.3g} J), plot {picture}")
    return scene


if __name__ == "__main__":
    main()
