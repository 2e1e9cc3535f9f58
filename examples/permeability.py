"""Darcy permeability of a dense random sphere packing along x, y and z.

Shows: a loose polydisperse cloud (:func:`dem_core.packing.random_cloud`)
compressed isotropically by servo-controlled walls
(:func:`dem_core.preparation.isotropic_compression`), then the one-call pore-scale
flow permeability :func:`flow.permeability` of the frozen packing along each
axis (1 Pa on the ``lo`` face, 0 on the ``hi`` face, the other faces no-flow).
Prints the three permeabilities against Kozeny–Carman,

    k_KC = d² φ³ / (180 (1 − φ)²),

with the Sauter mean diameter d = 2 Σr³ / Σr² and the porosity φ of the pore
network, and writes the pore network with the y-flow pressure field as VTK.

Open ``results/permeability/network_y.vtu`` in ParaView and colour by
``pressure`` or ``velocity_magnitude`` (the throats, with ``flux`` and
``conductance``, are in ``network_y_throats.vtu``). The packing is saved as
``packing.txt`` (rows ``x y z r``) for
``multigrain permeability results/permeability/packing.txt --box ...``.
"""
import math
import os

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import isotropic_compression
from flow import PoreNetwork, StokesSolver, permeability
from flow.vtk import write_network_vtu

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
N_SPHERES = 60 if SMOKE else 800
RADIUS_RANGE = (0.8e-3, 1.2e-3)        # [m]
CLOUD_POROSITY = 0.7                   # initial loose cloud [-]
YOUNG, POISSON, DENSITY, FRICTION = 1e8, 0.3, 2600.0, 0.0   # frictionless: dense state
DAMPING = 0.3                          # Cundall local damping [-]
CONFINING_PRESSURE = 1e5               # [Pa], compression positive (p / E = 1e-3: overlaps ~0.1 % of d)
MAX_STEPS = 3_000 if SMOKE else 60_000
VISCOSITY = 1e-3                       # water [Pa s]
CARMAN = 180.0                         # Kozeny–Carman constant [-]
OUT = os.path.join("results", "permeability")


def dense_packing():
    """Compress a loose cloud isotropically; return centres, radii [m], box lo, hi [m]."""
    r_mean = 0.5 * sum(RADIUS_RANGE)
    side = (N_SPHERES * 4.0 / 3.0 * math.pi * r_mean ** 3 / (1.0 - CLOUD_POROSITY)) ** (1 / 3)
    centers, radii = random_cloud((0, 0, 0), (side,) * 3, n=N_SPHERES,
                                  radius_range=RADIUS_RANGE, seed=1)
    grain = Material(YOUNG, POISSON, DENSITY, FRICTION, name="grain")
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DAMPING)
    scene.add_spheres(centers, radii, grain)
    scene.add_box((0, 0, 0), (side,) * 3, grain)
    try:
        summary = isotropic_compression(scene, CONFINING_PRESSURE, max_steps=MAX_STEPS,
                                        tolerance=0.05, unbalanced=0.05, progress=not SMOKE)
    except RuntimeError as error:      # ConvergenceError: smoke runs stop early on purpose
        if not SMOKE:
            raise
        summary = error.summary
    print(f"{scene.particles.n} spheres compressed to {summary['mean_pressure']:.3g} Pa "
          f"in {summary['steps']} steps (converged: {summary['converged']})")
    return (scene.particles.position.copy(), scene.particles.radius.copy(),
            np.asarray(summary["box_lo"], dtype=float), np.asarray(summary["box_hi"], dtype=float))


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {N_SPHERES} spheres, at most {MAX_STEPS} "
              "compression steps (the packing may stay looser than a converged one)")
    centers, radii, lo, hi = dense_packing()
    os.makedirs(OUT, exist_ok=True)
    packing = os.path.join(OUT, "packing.txt")
    np.savetxt(packing + ".tmp", np.column_stack([centers, radii]), header="x y z r [m]")
    os.replace(packing + ".tmp", packing)       # complete or absent, never half written

    network = PoreNetwork.from_packing(centers, radii, lo, hi, VISCOSITY)
    phi = network.porosity()
    d = 2.0 * (radii ** 3).sum() / (radii ** 2).sum()
    k_kc = d ** 2 * phi ** 3 / (CARMAN * (1.0 - phi) ** 2)
    print(f"{network.n_pores} pores, {network.n_throats} throats, porosity {phi:.4f}, "
          f"Sauter diameter {d * 1e3:.3f} mm")
    print(f"Kozeny-Carman (C = {CARMAN:g}): k = {k_kc:.4g} m^2")
    print(" axis   k [m^2]      k / k_KC")
    for axis in "xyz":
        k = permeability(centers, radii, lo, hi, axis=axis, viscosity=VISCOSITY)
        print(f"  {axis}    {k:.4g}   {k / k_kc:.3f}")

    solver = StokesSolver(network)
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    pores, throats = write_network_vtu(os.path.join(OUT, "network_y.vtu"), network,
                                       solver.solve())
    box = " ".join(repr(float(v)) for v in (*lo, *hi))
    print(f"VTK: {pores}, {throats}")
    print(f"same k_y from the command line: multigrain permeability "
          f"{os.path.join(OUT, 'packing.txt')} --box {box} --axis y")


if __name__ == "__main__":
    main()
