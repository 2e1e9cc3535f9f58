"""Drained triaxial compression of a dense polydisperse sphere packing between rigid walls.

Random loose cloud -> frictionless isotropic compaction to sigma3 (dense) ->
friction raised to MU -> axial compression at constant sigma3 (servo-controlled
lateral walls), the axial strain rate ramped up from 0 over RAMP_STRAIN. Prints the
peak state and writes results/triaxial_test.{csv,h5,png} (q-ea and ev-ea). Stresses here are compression positive (soil mechanics).

    python examples/triaxial_test.py            # ~1000 spheres, 10 % axial strain
    MULTIGRAIN_SMOKE=1 python examples/triaxial_test.py   # seconds
"""
import math
import os

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.triaxial import triaxial_test

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) ----------------------------------------------------------
N_SPHERES = 200 if SMOKE else 1000
RADIUS_RANGE = (0.8e-3, 1.2e-3)      # [m], 1:1.5
CLOUD_POROSITY = 0.7                 # loose initial cloud
YOUNG = 1e7                          # [Pa] (linear law: kn = E r)
POISSON = 0.3                        # also ks / kn
DENSITY = 2600.0                     # [kg/m^3]
MU = 0.5                             # interparticle friction during shear
DAMPING = 0.2                        # local damping
SIGMA3 = 1e4                         # confining pressure [Pa], sigma3 / E = 1e-3
AXIAL_STRAIN = 0.01 if SMOKE else 0.10
INERTIAL_NUMBER = 2e-3 if SMOKE else 3e-4
RAMP_STRAIN = 0.001                  # the axial rate rises linearly from 0 over this strain
OUTPUT = os.path.join("results", "triaxial_test")


def main():
    mean_volume = 4.0 / 3.0 * math.pi * (0.5 * sum(RADIUS_RANGE)) ** 3 * 1.04
    side = (N_SPHERES * mean_volume / (1.0 - CLOUD_POROSITY)) ** (1.0 / 3.0)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=N_SPHERES, radius_range=RADIUS_RANGE, seed=4)
    grain = Material(young=YOUNG, poisson=POISSON, density=DENSITY, friction=0.0, name="grain")
    wall = Material(young=YOUNG, poisson=POISSON, density=DENSITY, friction=0.0, name="wall")
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DAMPING)
    scene.add_spheres(centers, radii, grain)
    scene.add_box((0, 0, 0), (side,) * 3, wall)
    out = triaxial_test(scene, SIGMA3, friction=MU, axial_strain=AXIAL_STRAIN,
                        inertial_number=INERTIAL_NUMBER, ramp_strain=RAMP_STRAIN, record_every=200,
                        output=OUTPUT)
    c = out["consolidation"]
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {N_SPHERES} spheres, {100 * AXIAL_STRAIN:g} % "
              "axial strain")
    print(f"{N_SPHERES} spheres consolidated to sigma3 = {SIGMA3:g} Pa in {c['steps']} steps, "
          f"porosity {out['initial_porosity']:.3f}")
    print(f"shear at {out['strain_rate']:.3g} 1/s (inertial number {out['inertial_number']:.1e}), "
          f"{out['steps']} steps, mu = {MU}")
    if SMOKE:
        print("smoke run: peak and dilatancy checks skipped (too few spheres and too little "
              "strain for a peak)")
    else:
        print(f"peak: q = {out['peak_q']:.4g} Pa at ea = {100 * out['peak_axial_strain']:.2f} %, "
              f"p = {out['peak_p']:.4g} Pa, friction angle {out['peak_friction_angle_deg']:.1f} deg")
        psi = out["max_dilatancy_angle_deg"]
        print(f"max dilatancy angle {psi:.1f} deg" if psi is not None
              else "dilatancy: strain too small to fit")
    print(f"final porosity {out['final_porosity']:.3f}; sigma3 held within "
          f"{100 * out['sigma3_max_relative_error']:.2f} % after ea = 0.5 %")
    print("wrote " + ", ".join(out["files"].values()))


if __name__ == "__main__":
    main()
