"""Warm water injected through a cold, confined granular packing (DEM + PFV + heat).

Shows: three participants of one :class:`coupling.CouplingManager` -- the DEM
scene (spheres in a fixed box), the pore-scale flow (:class:`flow.FlowParticipant`,
a flux imposed on x_lo, 0 Pa on x_hi) and the heat network
(:class:`thermal.ThermalParticipant`, implicit, on the flow's network:
particle--fluid exchange by Wakao & Kaguei, advection with the throat fluxes,
inlet water at T_IN, contact conduction from the DEM contacts). The participants
meet only through the manager's routes: the flow publishes its pore network,
pressure and throat fluxes (``thermal.routes_with_flow``), the DEM its positions
and contacts (``thermal.routes_with_dem``). The grains expand (alpha) and their
new radii go back to the DEM and to the flow, which re-triangulates; each new
network reaches the heat network as a new ``network_version``. Prints and plots (``results/thermo_hydro_mechanical/history.png``)
the mean particle and outlet temperatures, the inlet pressure and the solid
volumetric strain 3 alpha (T - T0) against time, the energy balance, and writes VTK
of the particles, pores and temperatures every few windows.
"""
import os

import numpy as np

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from flow import FlowParticipant
from multigrain import presets
from thermal import Fluid, ThermalParticipant

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
BOX = np.array([0.02, 0.008, 0.008])      # [m]
RADIUS_RANGE = (0.8e-3, 1.1e-3)           # [m]
YOUNG, POISSON, DENSITY, FRICTION = 5e6, 0.25, 2600.0, 0.4   # soft grains: larger DEM step
HEAT_CAPACITY, CONDUCTIVITY, ALPHA = 800.0, 2.0, 3e-5   # grains [J/(kg K), W/(m K), 1/K]
T0, T_IN = 290.0, 340.0                   # [K]
INFLOW = 1e-6                             # water injected through x_lo [m³/s]
N_WINDOWS = 3 if SMOKE else 30
WINDOW = 0.1                             # [s] heat and flow time step
OUT = os.path.join("results", "thermo_hydro_mechanical")


def main():
    c, r = random_cloud(np.zeros(3), BOX, porosity=0.7, radius_range=RADIUS_RANGE, seed=4)
    r = 1.04 * r                          # slightly overlapping: conduction through contacts
    grain = Material(young=YOUNG, poisson=POISSON, density=DENSITY, friction=FRICTION)
    dem = Scene(gravity=(0, 0, 0), damping=0.5)
    dem.add_spheres(c, r, grain, temperature=T0)
    dem.add_box(np.zeros(3), BOX, grain)
    dem.dt = 0.5 * dem.critical_dt()
    flow = FlowParticipant(c, r, np.zeros(3), BOX, viscosity=1e-3, displacement_tolerance=1e-5)
    flow.set_face_flux("x_lo", INFLOW)
    flow.set_face_pressure("x_hi", 0.0)
    heat = ThermalParticipant(c, r, np.zeros(3), BOX, density=DENSITY, heat_capacity=HEAT_CAPACITY,
                              conductivity=CONDUCTIVITY, temperature=T0, expansion=ALPHA,
                              fluid=Fluid(), contacts="exchange", scheme="implicit")
    heat.set_inlet_temperature("x_lo", T_IN)
    # DEM-flow (positions, radii; fluid forces back; a steady flow needs no velocities), flow-thermal
    # (network, pressure, fluxes), DEM-thermal (positions, contacts; radii and temperatures back)
    couplings = presets.dem_flow_heat(dem, flow, heat, velocity=False)
    m = CouplingManager([dem, flow, heat], couplings, window=WINDOW, scheme="serial")
    os.makedirs(OUT, exist_ok=True)
    m.write_vtk(OUT, participants=["dem", "flow", "thermal"], every=max(1, N_WINDOWS // 6))
    m.record(os.path.join(OUT, "series.h5"), fields=[("thermal", "temperature")],
             scalars=heat.energy_scalars(), every=1)      # energy bookkeeping per window
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {N_WINDOWS} windows (the energy balance holds "
              "for any run)")
    print(f"{r.size} spheres, window {WINDOW} s, DEM dt {dem.dt:.3g} s "
          f"({WINDOW / dem.dt:.0f} sub-steps per window)")
    hist = []
    for k in range(N_WINDOWS):
        m.run(n_windows=1, progress=False)
        pores = heat.pores                    # the network the heat participant holds
        outlet = pores.boundary[:, 1]
        e = heat.pore_inflow()
        q = np.where(outlet, -e, 0.0).clip(min=0)
        t_out = (q * heat.pore_temperature).sum() / max(q.sum(), 1e-300)
        inlet = pores.boundary[:, 0]
        p_in = float(heat.pressure[inlet].mean())
        strain = float(np.mean(3 * ALPHA * (heat.temperature - T0)))
        hist.append((m.time, heat.temperature.mean(), t_out, p_in, strain))
        if k % max(1, N_WINDOWS // 6) == 0 or k == N_WINDOWS - 1:
            print(f"t = {m.time:6.2f} s  mean T_particles = {hist[-1][1]:7.3f} K  "
                  f"T_outlet = {t_out:7.3f} K  p_inlet = {p_in:8.2f} Pa  "
                  f"solid strain = {strain:.3e}")
    en = heat.energy()
    print(f"energy: stored change {en['stored_change']:.4g} J = advected in {en['advected_in']:.4g}"
          f" - out {en['advected_out']:.4g} + conduction {en['boundary_in']:.3g} + remap "
          f"{en['remap']:.3g} (error {en['balance_error']:.2g} J); "
          f"{flow.n_triangulations} triangulations (network version {heat.network_version})")
    print(m.timing_table())
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h = np.array(hist)
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.5))
    ax[0].plot(h[:, 0], h[:, 1], label="mean particle")
    ax[0].plot(h[:, 0], h[:, 2], label="outlet fluid")
    ax[0].set_ylabel("T [K]")
    ax[0].legend()
    ax[1].plot(h[:, 0], h[:, 3])
    ax[1].set_ylabel("inlet pressure [Pa]")
    ax[2].plot(h[:, 0], h[:, 4])
    ax[2].set_ylabel("solid volumetric strain [-]")
    for a in ax:
        a.set_xlabel("t [s]")
    fig.tight_layout()
    path = os.path.join(OUT, "history.png")
    fig.savefig(path + ".tmp.png", dpi=110)      # complete or absent, never half written
    os.replace(path + ".tmp.png", path)
    print(f"wrote {path} and VTK in {OUT}")


if __name__ == "__main__":
    main()
