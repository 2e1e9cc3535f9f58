"""Capillary bridges between wet spheres: the pull-apart force curve and liquid migration.

Shows, in a DEM :class:`~dem_core.Scene` with capillary bridges
(:meth:`~dem_core.Scene.add_capillary`):

1. two water-wet glass spheres (R = 1 mm, contact angle 0.2 rad) pulled apart at constant
   speed with a bridge of constant volume: the bridge force of the DEM step against the
   Laplace-Young solution tabulated by :func:`dem_core.capillary.bridge_model`, the
   closed form of Willett et al. (2000) and the exact touching limit 2 pi R gamma cos(theta)
   (Fisher), then the rupture separation against Lian et al. (1993),
   s_c = (1 + theta/2) V^(1/3);
2. a box of wet spheres shaken by its moving lid at constant liquid volume per bridge:
   bridges break and form, the liquid of a broken bridge goes to the neighbours' bridges
   (or to a film on the sphere), and the total liquid stays what it was to round-off.

Writes ``results/capillary_bridges/force.png`` (force against separation) and
``results/capillary_bridges/vtk/`` (spheres and ``bridges.pvd`` of the shaken box).
"""
import math
import os

import numpy as np

from dem_core import CapillaryParameters, Material, Scene
from dem_core.capillary import bridge_model, rupture_distance_lian
from dem_core.packing import random_cloud

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

R = 1e-3                                # sphere radius [m]
GAMMA = 0.072                           # water-air surface tension [N/m]
THETA = 0.2                             # contact angle [rad]
V0 = 1e-3 * R ** 3                      # liquid volume of a bridge [m^3]
GLASS = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.3)
SPEED = 0.02                            # pull-apart speed [m/s]
DT = 4e-6                               # [s]
N_SPHERES = 60 if SMOKE else 400
SHAKE_STEPS = 2000 if SMOKE else 20000
OUT = os.path.join("results", "capillary_bridges")


def pull_apart(model):
    """Gap [m] and bridge force [N] of every step of two spheres pulled apart."""
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres([[0.0, 0.0, 0.0], [2 * R - 1e-7, 0.0, 0.0]], [R, R], GLASS)
    s.block([0, 1], "xyzrxryrz")
    s.add_capillary(CapillaryParameters(GAMMA, THETA, model=model, mode="volume", liquid_volume=V0))
    s.particles.prescribed_velocity[1] = [SPEED, 0.0, 0.0]
    gaps, forces = [], []
    while True:
        x = s.particles.position
        gap = float(np.linalg.norm(x[1] - x[0]) - 2 * R)
        s.step(DT)
        bridges = s.capillary_bridges()
        if bridges["i"].size == 0:
            return np.array(gaps), np.array(forces), gap
        gaps.append(gap)
        forces.append(float(bridges["force"][0]))


def shaken_box():
    """Wet spheres in a box whose lid oscillates: (bridges formed, broken, liquid drift)."""
    lo = np.zeros(3)
    hi = np.array([0.01, 0.01, 0.01]) if SMOKE else np.array([0.016, 0.016, 0.025])
    centers, radii = random_cloud(lo, hi, n=N_SPHERES, radius_range=(0.8 * R, 1.2 * R), seed=4)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.05)
    rng = np.random.default_rng(4)
    s.add_spheres(centers, radii, GLASS, velocity=rng.normal(0.0, 0.2, (len(radii), 3)))
    walls = s.add_box(lo, hi, GLASS)
    s.add_capillary(CapillaryParameters(GAMMA, THETA, model="willett", mode="volume",
                                        liquid_volume=V0, film_volume=V0))
    liquid0 = s.liquid_volume()
    formed = broken = 0
    previous = _pairs(s)
    period = max(SHAKE_STEPS // 4, 1)
    for k in range(SHAKE_STEPS):
        if k % period == 0:
            s.set_wall_velocity(walls[5], [0.0, 0.0, 0.1 if (k // period) % 2 else -0.1])
        s.step()
        now = _pairs(s)
        formed += len(now - previous)
        broken += len(previous - now)
        previous = now
    os.makedirs(OUT, exist_ok=True)
    s.write_vtk(os.path.join(OUT, "vtk"))
    return formed, broken, liquid0, s.liquid_volume(), len(previous)


def _pairs(s):
    b = s.capillary_bridges()
    return set(zip(b["i"].tolist(), b["j"].tolist(), b["wall"].tolist()))


def main():
    if SMOKE:
        print("smoke run: a smaller box and fewer steps")
    print(f"1. two spheres R = {R * 1e3:g} mm, V = {V0 / R ** 3:g} R^3, gamma = {GAMMA} N/m, "
          f"theta = {THETA} rad, pulled apart at {SPEED} m/s")
    curves = {}
    for model in ("laplace_young", "willett"):
        gaps, forces, rupture = pull_apart(model)
        curves[model] = (gaps, forces)
        print(f"   {model:13s}: touching force {forces[0] * 1e3:.4f} mN, rupture at "
              f"{rupture / R:.4f} R")
    fisher = 2 * math.pi * R * GAMMA * math.cos(THETA)
    lian = rupture_distance_lian(V0 / R ** 3, THETA)
    table = bridge_model("laplace_young", contact_angle=THETA, mode="volume")
    f0 = float(table.force(0.0, V0 / R ** 3, 1.0)[0][()]) * GAMMA * R
    print(f"   check: touching limit 2 pi R gamma cos(theta) = {fisher * 1e3:.4f} mN "
          f"(Laplace-Young at V = {V0 / R ** 3:g} R^3: {f0 * 1e3:.4f} mN, "
          f"{100 * (f0 / fisher - 1):+.2f} %: the limit is that of a vanishing volume)")
    print(f"   check: Lian's rupture distance (1 + theta/2) V^(1/3) = {lian:.4f} R")
    formed, broken, before, after, alive = shaken_box()
    print(f"2. {N_SPHERES} wet spheres shaken for {SHAKE_STEPS} steps: {formed} bridges formed, "
          f"{broken} broken, {alive} at the end")
    print(f"   total liquid {before:.6e} m^3 before, {after:.6e} m^3 after "
          f"(relative change {abs(after / before - 1):.1e}: conserved to round-off)")
    os.makedirs(OUT, exist_ok=True)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for model, (gaps, forces) in curves.items():
        ax.plot(gaps / R, forces * 1e3, label=model)
    ax.axhline(fisher * 1e3, color="0.5", ls=":", label="2πRγ cosθ")
    ax.axvline(lian, color="0.5", ls="--", label="Lian rupture")
    ax.set_xlabel("separation s / R")
    ax.set_ylabel("bridge force [mN]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, "force.png"))
    print(f"wrote {os.path.join(OUT, 'force.png')} and {os.path.join(OUT, 'vtk')}")


if __name__ == "__main__":
    main()
