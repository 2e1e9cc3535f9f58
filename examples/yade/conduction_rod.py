"""YADE's conduction verification rod: heat conduction along a row of spheres vs the
Fourier series and vs YADE 2023.02a's own temperatures.

Shows: a :class:`thermal.ThermalParticipant` on a dry row of 166 spheres (r = 3 mm,
overlap 1e-8 m, k = 2 W/(m K), c_p = 710 J/(kg K), rho = 2600 kg/m³) in a
1 x 0.008 x 0.008 m box, all at 400 K, the two end spheres held at 300 K. The x faces
touch no sphere (the end spheres are 2 mm from them), so the face temperatures are
given with ``nearest=True``: they go to the nearest layer, the end spheres, as YADE
holds them. The contact conductance is the default model ``"sphere_prism"``, YADE's
default :math:`G = 4 k r_i r_j / d` (0.012 W/K per contact, whatever the overlap); the
row then diffuses with :math:`\\alpha = G S^2/(m c_p)` (S the centre spacing, m the
sphere mass) and follows the Fourier series of a rod of length L = 165 S (between the
end centres),

    T = T_B + (T_0 - T_B) sum_odd n 4/(n pi) sin(n pi x/L) exp(-alpha (n pi/L)^2 t).

Prints, at each time, the largest deviation from the series (in % of the 100 K span)
and from YADE's temperatures stored in ``tests/data/yade/conduction_rod/`` (same
explicit step, dt = 1 s), then the per-contact conductance of YADE's three
ThermalEngine variants by our model names (default, ``useKernMethod``,
``useHertzMethod``) beside YADE's. The Hertz variant takes its contact radius from the
contact normal force, so it runs coupled: a DEM scene of the same spheres, held in
place (YADE's ``dynamic=False``), with YADE's FrictMat E = 1e6 Pa, nu = 0.5 (linear law,
k_n = E r: F_n = k_n delta = 3e-5 N), passes pairs, overlaps and normal forces to the
thermal participant (``contact_radius="yade_hertz_force"``) through
``thermal.routes_with_dem(normal_force=True)``; the full run also compares its 1000 s
temperatures with YADE's. Writes the profiles as
``results/conduction_rod/profiles.csv`` (x [m], then T [K] at each time).
"""
import json
import math
import os
import pathlib

import numpy as np

from coupling.manager import CouplingManager
from dem_core import Material, Scene
from thermal import ThermalParticipant, routes_with_dem

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- the case (SI) ------------------------------------------------------------------
N, RADIUS, GAP = 166, 0.003, -1e-8
SPACING = 2 * RADIUS + GAP                        # centre spacing [m]
BOX = (1.0, 0.008, 0.008)                         # [m]
K, CP, RHO = 2.0, 710.0, 2600.0                   # [W/(m K)], [J/(kg K)], [kg/m³]
T0, TB = 400.0, 300.0                             # initial, end temperature [K]
DT = 1.0                                          # explicit step [s], as YADE's run
TIMES = (1000.0,) if SMOKE else (1000.0, 5000.0, 10000.0, 25000.0, 50000.0)
REFERENCE = pathlib.Path(__file__).resolve().parents[2] / "tests" / "data" / "yade" \
    / "conduction_rod" / "results.json"
OUT = os.path.join("results", "conduction_rod")


def centres():
    x0 = (BOX[0] - (N - 1) * SPACING) / 2
    return np.column_stack([x0 + SPACING * np.arange(N), np.full(N, BOX[1] / 2),
                            np.full(N, BOX[2] / 2)])


def rod(model, **kw):
    th = ThermalParticipant(centres(), RADIUS, [0, 0, 0], BOX, density=RHO, heat_capacity=CP,
                            conductivity=K, temperature=T0, contact_model=model, **kw)
    th.set_face_temperature("x_lo", TB, nearest=True)
    th.set_face_temperature("x_hi", TB, nearest=True)
    return th


def coupled_hertz_rod():
    """YADE's ``useHertzMethod``: the DEM's normal forces give the contact radius. The
    spheres are blocked, so their mass does not enter the forces: the DEM density is
    raised until the DEM's critical step exceeds the thermal step DT (one DEM step per
    window)."""
    dem = Scene(gravity=(0.0, 0.0, 0.0))
    dem.add_spheres(centres(), RADIUS, Material(young=1e6, poisson=0.5, density=1e12,
                                                friction=0.5))
    dem.block(np.arange(N), "xyzrxryrz")
    dem.dt = DT
    dem.name = "dem"
    th = rod("contact_cylinder_undeformed", contacts="exchange",
             contact_radius="yade_hertz_force", young=1e6, poisson=0.5)
    manager = CouplingManager([dem, th], routes_with_dem(temperature=False, normal_force=True),
                              window=DT)
    return manager, th


def fourier(t, alpha, length, terms=400):
    x = np.arange(N) * SPACING
    n = np.arange(1, 2 * terms, 2)[:, None]
    return TB + (T0 - TB) * (4 / (n * math.pi) * np.sin(n * math.pi * x / length)
                             * np.exp(-alpha * (n * math.pi / length) ** 2 * t)).sum(axis=0)


def main():
    reference = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else None
    if SMOKE:
        print("smoke run (MULTIGRAIN_SMOKE=1): the first 1000 s only (the full run goes "
              "to 50000 s)")
    th = rod("sphere_prism")
    g = float(th.contact_conductances()[1].mean())
    mass = RHO * 4 / 3 * math.pi * RADIUS ** 3
    alpha, length = g * SPACING ** 2 / (mass * CP), (N - 1) * SPACING
    print(f"{N} spheres, contact conductance {g:.8g} W/K, alpha = G S²/(m c_p) = "
          f"{alpha:.5g} m²/s, explicit stable dt = {th.max_dt():.4g} s (dt = {DT} s)")
    profiles = []
    for t in TIMES:
        while th.time < t - 0.5 * DT:
            th.step(DT)
        err = np.abs(th.temperature - fourier(th.time, alpha, length)).max()
        line = (f"t = {th.time:7.0f} s: max |T - T_Fourier| = {err:.4f} K "
                f"({100 * err / (T0 - TB):.3f} % of the span)")
        if reference is not None:
            yade = np.array(reference["models"]["default"]["snapshots"][str(int(t))]["T_K"])
            line += f", max |T - T_YADE| = {np.abs(th.temperature - yade).max():.2g} K"
        print(line)
        profiles.append(th.temperature.copy())

    # YADE's three conductances by our names, on this rod's contact
    manager, hertz = coupled_hertz_rod()
    manager.run(1, progress=False)             # the DEM's forces reach the thermal participant
    ours = {"default": g,
            "kern": float(rod("contact_prism").contact_conductances()[1].mean()),
            "hertz": float(hertz.contact_conductances()[1].mean())}
    fn = float(manager.participants["dem"].exchange.read("contact_normal_force").mean())
    names = {"default": "sphere_prism", "kern": "contact_prism (intersection radius)",
             "hertz": f"contact_cylinder_undeformed + yade_hertz_force (DEM Fn = {fn:.3g} N)"}
    for key in ("default", "kern", "hertz"):
        line = f"YADE {key:7s} -> {names[key]}: G = {ours[key]:.6g} W/K"
        if reference is not None:
            ref = reference["models"][key]["conductance_per_contact_W_per_K_inferred_from_step1"]
            line += f", YADE {ref:.6g} W/K (relative difference {abs(ours[key] / ref - 1):.1e})"
        print(line)
    if not SMOKE:
        manager.run(int(round(1000.0 / DT)) - 1, progress=False)
        line = (f"YADE hertz at t = {hertz.time:.0f} s: drop of the first free sphere "
                f"{T0 - hertz.temperature[1]:.4f} K")
        if reference is not None:
            yade = np.array(reference["models"]["hertz"]["snapshots"]["1000"]["T_K"])
            line += f", max |T - T_YADE| = {np.abs(hertz.temperature - yade).max():.2g} K"
        print(line)

    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, "profiles.csv")
    header = "x_m," + ",".join(f"T_K_at_{t:.0f}s" for t in TIMES)
    np.savetxt(path, np.column_stack([np.arange(N) * SPACING] + profiles), delimiter=",",
               header=header, comments="")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
