"""Pictures of a settling bed, rendered off-screen: a series on a schedule and two stills.

Shows: :class:`multigrain.render.Snapshots` taking a picture of the spheres
coloured by their speed every few hundred steps while glass beads settle in a
box (``results/pictures/snapshot_000000.png``, ...), then
:func:`multigrain.render.snapshot` of the settled bed coloured by the mean
stress of each sphere (from its contact forces, tension positive: the bottom
of the bed is the most compressed) and by height. No display is needed; where
one exists, ``multigrain view results/pictures/bed.h5`` opens a window on the
settled bed, and ``multigrain view results/pictures/bed.h5 --screenshot
OUT.png --color-by force`` renders another picture.

Prints the number of pictures and the mean stress of the bottom and top layers
of the bed against the weight of the spheres above them per area (the order of
magnitude only: a sphere's stress is averaged over its own volume, the stress
in the solid, larger than the bed's by 1 / (1 - porosity); the mean stress
counts the smaller horizontal stresses; the side walls carry part of the
weight, Janssen's effect).
"""
import os

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from multigrain import render

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
RADIUS_RANGE = (0.8e-3, 1.2e-3)                     # [m]
BOX = (np.zeros(3), np.array([0.012, 0.012, 0.03]) if not SMOKE else np.array([6e-3, 6e-3, 1.2e-2]))
YOUNG, POISSON, DENSITY, FRICTION = 1e7, 0.25, 2500.0, 0.4
DAMPING = 0.3                                       # Cundall local damping [-]
STEPS = 30_000 if not SMOKE else 1_200
PICTURE_EVERY = 3_000 if not SMOKE else 600         # steps between pictures
SIZE = (1024, 768) if not SMOKE else (320, 240)     # [pixels]
OUT = os.path.join("results", "pictures")


def main():
    lo, hi = BOX
    beads = Material(YOUNG, POISSON, DENSITY, FRICTION, law="linear", name="glass")
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=RADIUS_RANGE, seed=3)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=DAMPING)
    scene.add_spheres(centers, radii, beads)
    scene.add_box(lo, hi, beads)
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): a small box, {STEPS} steps")
    print(f"{scene.particles.n} spheres settling for {STEPS} steps")

    os.makedirs(OUT, exist_ok=True)
    snaps = render.Snapshots(scene, OUT, every=PICTURE_EVERY, color_by="velocity",
                             window_size=SIZE)
    scene.run(STEPS, dt=0.5 * scene.critical_dt())
    print(f"{len(snaps.files)} pictures coloured by speed: {snaps.files[0]} ... {snaps.files[-1]}")

    stress = render.particle_mean_stress(scene)
    z = scene.particles.position[:, 2]
    top = z.max()
    bottom_layer, top_layer = z < lo[2] + 3 * RADIUS_RANGE[1], z > top - 3 * RADIUS_RANGE[1]
    solid = (scene.particles.mass.sum() / DENSITY) / ((hi[0] - lo[0]) * (hi[1] - lo[1]) * top)
    weight_stress = DENSITY * solid * 9.81 * (top - z[bottom_layer].mean())
    print(f"mean stress, bottom layer {stress[bottom_layer].mean():.4g} Pa, top layer "
          f"{stress[top_layer].mean():.4g} Pa (tension positive); weight of the bed above "
          f"the bottom layer per area {weight_stress:.4g} Pa")
    for field in ("stress", "height"):
        path = render.snapshot(scene, os.path.join(OUT, f"bed_{field}.png"), color_by=field,
                               cmap="coolwarm" if field == "stress" else "viridis",
                               window_size=SIZE, title=f"t = {scene.time:.3g} s")
        print(f"wrote {path}")
    checkpoint = os.path.join(OUT, "bed.h5")
    scene.save(checkpoint)
    print(f"wrote {checkpoint} (multigrain view {checkpoint} --screenshot OUT.png)")
    return scene


if __name__ == "__main__":
    main()
