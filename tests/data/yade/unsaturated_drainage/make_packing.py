"""Make the frozen 1 000-sphere packing of this folder with multigrain's own tools.

Run from the repository root:  NUMBA_NUM_THREADS=1 python tests/data/yade/unsaturated_drainage/make_packing.py

A random loose cloud (dem_core.packing.random_cloud, radii uniform in [0.7, 1.3] mm, seed 17,
cloud porosity 0.7) in a cube, compressed isotropically by servo-controlled walls
(dem_core.preparation.isotropic_compression) to 1e4 Pa, frictionless grains (a dense random
state), E = 5e7 Pa. Writes packing_N1000.txt: a '# box' header (the final wall positions
xmin ymin zmin xmax ymax zmax [m]) and 'x y z r' per sphere [m].
"""
import math
import os

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import isotropic_compression

N = 1000
RADIUS_RANGE = (0.7e-3, 1.3e-3)     # [m]
CLOUD_POROSITY = 0.7
YOUNG, POISSON, DENSITY, FRICTION = 5e7, 0.3, 2600.0, 0.0
PRESSURE = 1e4                      # [Pa]
SEED = 17
HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    r_mean = 0.5 * sum(RADIUS_RANGE)
    side = (N * 4.0 / 3.0 * math.pi * r_mean ** 3 * 1.09 / (1.0 - CLOUD_POROSITY)) ** (1 / 3)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=N, radius_range=RADIUS_RANGE, seed=SEED)
    grain = Material(YOUNG, POISSON, DENSITY, FRICTION, name="grain")
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=0.3)
    scene.add_spheres(centers, radii, grain)
    scene.add_box((0, 0, 0), (side,) * 3, grain)
    summary = isotropic_compression(scene, PRESSURE, max_steps=400_000, tolerance=0.02,
                                    unbalanced=0.01, progress=False)
    c = scene.particles.position.copy()
    r = scene.particles.radius.copy()
    lo = np.asarray(summary["box_lo"], float)
    hi = np.asarray(summary["box_hi"], float)
    vol = np.prod(hi - lo)
    por = 1.0 - (4.0 / 3.0 * math.pi * r ** 3).sum() / vol
    out = os.path.join(HERE, "packing_N1000.txt")
    with open(out, "w") as f:
        f.write("# multigrain packing, %d spheres, made by make_packing.py (random_cloud + isotropic_compression)\n" % len(r))
        f.write("# box xmin ymin zmin xmax ymax zmax [m] = %s\n" % " ".join("%.17g" % v for v in (*lo, *hi)))
        f.write("# porosity (sum of sphere volumes / box, overlaps not removed) = %.6f ; mean wall pressure = %.6g Pa ; "
                "unbalanced force = %.3g ; steps = %d ; coordination = %.3f\n"
                % (por, summary["mean_pressure"], summary["unbalanced_force"], summary["steps"],
                   summary["coordination_number"]))
        f.write("# columns: x y z r [m]\n")
        for p, rr in zip(c, r):
            f.write("%.17g %.17g %.17g %.17g\n" % (p[0], p[1], p[2], rr))
    print("wrote", out, summary)


if __name__ == "__main__":
    main()
