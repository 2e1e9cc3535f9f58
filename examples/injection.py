"""Injection of a viscous fluid into a dry sphere packing: the saturation front.

Shows: a packing settled under gravity in a box (:func:`dem_core.preparation.gravity_deposition`),
its pore network (:class:`flow.PoreNetwork`, regular triangulation with the box walls), and
:class:`flow.Injection`: the fluid enters through the bottom face at ``INLET_PRESSURE``,
the pores ahead of the front stay at zero pressure, every pore's filled volume is
tracked from the throat fluxes and saturated pores pass their excess on. Prints the
front height (against the sharp front of a uniform medium, h = sqrt(2 k p_in t /
(mu n)), Green & Ampt 1911, with the measured permeability k), the saturated
fraction, the injected volume and the mass-balance error (injected = filled +
drained, to solver precision) as the front rises, and the time the fluid needs to
break through at the top (open outlet).

Writes ``results/injection/front.pvd`` (pore network with ``saturation`` and
``pressure``, one frame per report; open it in ParaView, threshold on
``saturation``) and ``results/injection/injected_volume.png`` (injected volume
and front height vs time).
"""
import math
import os

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import gravity_deposition
from flow import Injection, PoreNetwork, permeability
from flow.vtk import NetworkSeries

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
N_SPHERES = 150 if SMOKE else 1000
RADIUS_RANGE = (0.8e-3, 1.2e-3)          # [m]
WIDTH = 12e-3                            # box side in x and y [m]
CLOUD_POROSITY = 0.7                     # loose cloud before deposition [-]
YOUNG, POISSON, DENSITY, FRICTION = 1e7, 0.3, 2600.0, 0.4
DAMPING = 0.4                            # Cundall local damping for the settling [-]
VISCOSITY = 0.1                          # injected fluid (an oil) [Pa s]
INLET_PRESSURE = 100.0                   # above the dry phase [Pa]
N_REPORTS = 6 if SMOKE else 10
OUT = os.path.join("results", "injection")


def settled_packing(seed=3):
    """Spheres deposited under gravity in a box; returns centres, radii and the box
    of the packed region (top wall moved down onto the bed)."""
    r_mean = 0.5 * sum(RADIUS_RANGE)
    height = N_SPHERES * 4.0 / 3.0 * math.pi * r_mean ** 3 / (1.0 - CLOUD_POROSITY) / WIDTH ** 2
    hi = np.array([WIDTH, WIDTH, height])
    centers, radii = random_cloud((0, 0, 0), hi, n=N_SPHERES, radius_range=RADIUS_RANGE,
                                  seed=seed)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=DAMPING)
    m = Material(YOUNG, POISSON, DENSITY, FRICTION)
    scene.add_spheres(centers, radii, m)
    scene.add_box((0, 0, 0), hi, m)
    gravity_deposition(scene, max_steps=300_000)          # a progress bar on a terminal
    x, r = scene.particles.position, scene.particles.radius
    top = float((x[:, 2] + r).max())
    return x.copy(), r.copy(), np.zeros(3), np.array([WIDTH, WIDTH, top])


def pore_heights(net):
    """Height of every pore [m]: the mean z of its sphere vertices (box walls ignored)."""
    tri = net.triangulation
    vert = tri.tetra[net.cells]
    real = vert < tri.n_spheres
    z = np.where(real, tri.centers[np.where(real, vert, 0), 2], 0.0)
    return z.sum(axis=1) / np.maximum(real.sum(axis=1), 1)


def front_height(inj, heights):
    """Mean height of the front pores (dry, next to the saturated set) [m], weighted by
    their void volume; the top of the bed once no front is left."""
    front = inj.front()
    if not front.any():
        return float(heights.max())
    w = inj.network.void_volume[front]
    return float((heights[front] * w).sum() / w.sum())


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {N_SPHERES} spheres, {N_REPORTS} reports")
    centers, radii, lo, hi = settled_packing()
    net = PoreNetwork.from_packing(centers, radii, lo, hi, viscosity=VISCOSITY)
    inj = Injection(net, "z_lo", INLET_PRESSURE, outlet_face="z_hi")
    heights = pore_heights(net)
    # time scale: a sharp front in a uniform medium (Green–Ampt / Washburn) rises as
    # h² = 2 k p_in t / (mu n), so it reaches the top H at t = mu n H² / (2 k p_in)
    k = permeability(centers, radii, lo, hi, axis="z", viscosity=VISCOSITY)
    t_top = VISCOSITY * net.porosity() * hi[2] ** 2 / (2.0 * k * INLET_PRESSURE)
    dt_max = t_top / 400.0
    print(f"{N_SPHERES} spheres, bed height {hi[2] * 1e3:.1f} mm, porosity {net.porosity():.3f}, "
          f"{net.n_pores} pores; viscosity {VISCOSITY} Pa s, inlet {INLET_PRESSURE} Pa, dt <= {dt_max:.3g} s")
    print(f"permeability {k:.3e} m²: a sharp front would reach the top after {t_top:.4g} s")
    print(f"{'time [s]':>10} {'front [mm]':>11} {'sharp front':>12} {'saturated':>10} "
          f"{'injected [mm³]':>15} {'inlet flux [mm³/s]':>19} {'balance err':>12}")
    diffusivity = 2.0 * k * INLET_PRESSURE / (VISCOSITY * net.porosity())   # h² = D t [m²/s]
    series = NetworkSeries(OUT, "front")
    history = []

    def report():
        history.append((inj.time, inj.injected_volume, front_height(inj, heights)))
        print(f"{inj.time:10.4g} {front_height(inj, heights) * 1e3:11.2f} "
              f"{math.sqrt(diffusivity * inj.time) * 1e3:12.2f} {inj.saturated.mean():10.3f} "
              f"{inj.injected_volume * 1e9:15.3f} {inj.inlet_flux * 1e9:19.4g} "
              f"{inj.mass_balance_error():12.2e}")
        series.write(inj.time, net, inj.pressure,
                     pore_data=dict(saturation=inj.filled / net.void_volume,
                                    saturated=inj.saturated))

    report()
    # adaptive step: at most a fifth of the current front's void volume enters per step
    # (the inlet flux ~ 1/h is large while the front is close to the inlet)
    inj.step(1e-6 * dt_max)
    for i in range(1, N_REPORTS + 1):
        t_report = 1.5 * i * t_top / N_REPORTS
        while inj.time < t_report and not (inj.outlet_reached() or inj.complete()):
            room = net.void_volume[inj.front()].sum() - inj.filled[inj.front()].sum()
            dt = min(dt_max, 0.2 * room / max(inj.inlet_flux, 1e-300), t_report - inj.time)
            inj.step(dt)
            history.append((inj.time, inj.injected_volume, front_height(inj, heights)))
        report()
        if inj.outlet_reached() or inj.complete():
            break
    if inj.outlet_reached():
        print(f"breakthrough at the top after {inj.time:.4g} s; injected "
              f"{inj.injected_volume * 1e9:.2f} mm³ = filled {inj.filled_volume * 1e9:.2f} mm³ "
              f"+ drained {inj.drained_volume * 1e9:.2f} mm³")
    else:
        print(f"front at {front_height(inj, heights) * 1e3:.2f} mm of {hi[2] * 1e3:.2f} mm after {inj.time:.4g} s")
    print(f"wrote {os.path.join(OUT, 'front.pvd')} ({len(series.frames)} frames)")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t, v, h = np.array(history).T
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(t, v * 1e9)
    ax[0].set(xlabel="time [s]", ylabel="injected volume [mm³]")
    ax[1].plot(t, h * 1e3)
    ax[1].axhline(hi[2] * 1e3, color="k", ls=":", label="top of the bed")
    ax[1].set(xlabel="time [s]", ylabel="front height [mm]")
    ax[1].legend()
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(OUT, "injected_volume.png")
    from coupling.io import atomic_write
    with atomic_write(path, keep_extension=True) as tmp:     # readers never see half a file
        fig.savefig(tmp, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
