"""A small fluidised bed: DEM glass beads in air from an unmodified OpenFOAM (DPMFoam).

Shows: :class:`coupling.openfoam.OpenFOAMParticipant` driven with the DEM
through :class:`coupling.CouplingManager` (one DPMFoam restart per window, the
DEM sub-cycling within it), the Ergun/Wen–Yu drag of Gidaspow, and the
bed response to air fed at twice Ergun's minimum fluidisation velocity: the
bed lifts and, in this narrow column (15 mm, 4000 beads), slugs: the bed
height and the pressure drop over the bed oscillate, the pressure drop about
the bed's buoyant weight per area (measured: 0.87 of it on average over the
second half, between the first and last cell rows; the walls carry the rest
when a slug collapses). About 10 minutes on one core; seconds in smoke mode. Prints the minimum fluidisation velocity, the measured
pressure drop against W/A, the bed height, and the time spent per window in
OpenFOAM and the DEM.

Writes ``results/fluidised_bed/`` : ``bed.png`` (bed height and pressure drop
vs time), ``dem/particles.pvd`` (DEM spheres; ParaView Glyph filter), and the
OpenFOAM case ``case/`` (open ``case/case.foam`` in ParaView for the fluid).
Needs OpenFOAM (Debian: ``apt-get install -y openfoam``) and foamlib
(``pip install 'multigrain[openfoam]'``); if either is missing it says which
and exits without error.
"""
import os

import numpy as np

from coupling import CouplingManager
from coupling.openfoam import OpenFOAMParticipant, ergun_minimum_fluidisation_velocity, openfoam_missing
from multigrain import presets

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
DIAMETER = 1.0e-3                      # glass beads [m]
PARTICLE_DENSITY = 2500.0              # [kg/m^3]
YOUNG, POISSON, FRICTION = 5e6, 0.25, 0.3
DAMPING = 0.2                          # Cundall local damping [-]
AIR_DENSITY, AIR_VISCOSITY = 1.2, 1.8e-5
CELL = 5e-3                            # CFD cell size [m] (5 diameters)
CELLS = (3, 3, 16) if not SMOKE else (2, 2, 6)
N_SPHERES = 4000 if not SMOKE else 300
VELOCITY_FACTOR = 2.0                  # inlet velocity / U_mf
WINDOW = 2e-3                          # coupling window [s] (one DPMFoam run)
CFD_DT = 5e-4                          # OpenFOAM time step [s]
END_TIME = 0.6 if not SMOKE else 5 * WINDOW
OUT = os.path.join("results", "fluidised_bed")


def deposit_bed():
    from dem_core import Material, Scene
    from dem_core.packing import random_cloud
    from dem_core.preparation import gravity_deposition

    hi = np.array(CELLS, float) * CELL
    beads = Material(YOUNG, POISSON, PARTICLE_DENSITY, FRICTION, law="linear", name="glass")
    walls = Material(YOUNG, POISSON, PARTICLE_DENSITY, 0.0, law="linear", name="wall")
    r = DIAMETER / 2
    cloud_hi = hi.copy()
    # a loose cloud (porosity 0.75) holding N_SPHERES, deposited onto the distributor
    cloud_hi[2] = N_SPHERES * np.pi / 6 * DIAMETER ** 3 / (0.25 * hi[0] * hi[1])
    centers, radii = random_cloud(np.zeros(3), cloud_hi, n=N_SPHERES, radius=r, seed=2)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=DAMPING)
    scene.add_spheres(centers, radii, beads)
    scene.add_box(np.zeros(3), np.array([hi[0], hi[1], max(hi[2], cloud_hi[2] + r)]), walls)
    try:
        gravity_deposition(scene, max_steps=60_000 if not SMOKE else 3_000, progress=not SMOKE)
    except RuntimeError:  # not fully settled in smoke mode: go on with the state reached
        if not SMOKE:
            raise
    scene.damping = 0.0 if not SMOKE else DAMPING
    return scene, hi


def main():
    missing = openfoam_missing()
    if missing is not None:
        print(f"this example needs OpenFOAM (DPMFoam) and foamlib; {missing}. Nothing to show.")
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scene, hi = deposit_bed()
    n = scene.particles.n
    z = scene.particles.position[:, 2]
    height0 = float(z.max() + DIAMETER / 2)
    area = hi[0] * hi[1]
    eps0 = 1 - n * np.pi / 6 * DIAMETER ** 3 / (area * height0)
    u_mf = ergun_minimum_fluidisation_velocity(eps0, DIAMETER, PARTICLE_DENSITY, AIR_DENSITY, AIR_VISCOSITY)
    weight = n * np.pi / 6 * DIAMETER ** 3 * (PARTICLE_DENSITY - AIR_DENSITY) * 9.81
    print(f"{n} spheres of {DIAMETER * 1e3:.1f} mm, settled bed {height0 * 1e3:.1f} mm high, porosity {eps0:.3f}")
    print(f"Ergun minimum fluidisation velocity U_mf = {u_mf:.3f} m/s; feeding {VELOCITY_FACTOR:g} U_mf")

    os.makedirs(OUT, exist_ok=True)
    of = OpenFOAMParticipant(os.path.join(OUT, "case"), n, box=(np.zeros(3), hi), cells=CELLS,
                             density=AIR_DENSITY, viscosity=AIR_VISCOSITY,
                             inlet_velocity=(0.0, 0.0, VELOCITY_FACTOR * u_mf), drag="ergun_wen_yu",
                             cfd_dt=CFD_DT, overwrite=True, write_format="binary")
    couplings = presets.dem_openfoam(scene, of)     # particles to DPMFoam, fluid forces back
    manager = CouplingManager([scene, of], couplings, window=WINDOW)
    manager.write_vtk(OUT, participants=["dem"], every=max(1, int(round(0.02 / WINDOW))))

    cz = of.cell_centres[:, 2]
    bottom, top = cz <= cz.min() + 1e-9, cz >= cz.max() - 1e-9
    times, heights, drops = [0.0], [height0], [0.0]
    n_windows = int(round(END_TIME / WINDOW))
    every = max(1, n_windows // 60)
    for k in range(0, n_windows, every):
        manager.run(n_windows=min(every, n_windows - k), progress=False)
        p = of.exchange.read("pressure")
        # dynamic pressure drop between the first and last cell rows (hydrostatic air column removed)
        dp = p[bottom].mean() - p[top].mean() - AIR_DENSITY * 9.81 * (cz.max() - cz.min())
        zp = scene.particles.position[:, 2]
        times.append(manager.time)
        heights.append(float(np.percentile(zp, 99) + DIAMETER / 2))
        drops.append(float(dp))

    late = np.array(drops[len(drops) // 2:])
    if SMOKE:
        print(f"smoke run ({n} spheres, {n_windows} windows): the bed is not fluidised yet, "
              "so the pressure-drop check against the buoyant weight is skipped")
    else:
        print(f"pressure drop over the bed, second half: {late.mean():.1f} Pa; buoyant weight / area "
              f"{weight / area:.1f} Pa (ratio {late.mean() * area / weight:.3f})")
    print(f"bed height: {height0 * 1e3:.1f} mm settled, {heights[-1] * 1e3:.1f} mm at t = {manager.time:.3f} s")
    w = max(of.timing["windows"], 1)
    dem = manager.timing["dem"]["wall_time"] / w
    print(f"per window: OpenFOAM write {of.timing['write'] / w:.3f} s, run {of.timing['run'] / w:.3f} s, "
          f"read {of.timing['read'] / w:.3f} s; DEM {dem:.3f} s ({manager.timing['dem']['steps'] // w} sub-steps)")

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    a1.plot(times, np.array(heights) * 1e3)
    a1.set_ylabel("bed height [mm]")
    a2.plot(times, drops, label="OpenFOAM")
    a2.axhline(weight / area, color="k", ls="--", label="buoyant weight / area")
    a2.set_ylabel("pressure drop [Pa]")
    a2.set_xlabel("time [s]")
    a2.legend()
    fig.tight_layout()
    png = os.path.join(OUT, "bed.png")
    fig.savefig(png, dpi=120)
    written = [f for f in (png, os.path.join(OUT, "dem", "particles.pvd")) if os.path.exists(f)]
    print(f"wrote {', '.join(written)} and the OpenFOAM case {OUT}/case (case.foam)")
    return times, heights, drops


if __name__ == "__main__":
    main()
