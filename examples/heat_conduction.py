"""Transient heat conduction along a chain of touching glass beads vs Fourier's series.

Shows: a :class:`thermal.ThermalParticipant` on a dry packing (no flow solver):
a row of beads overlapping by 1 % of the diameter, the first held at T_HOT, the
last at T_COLD, all initially at T_COLD. The contact conductance is the default
model, YADE's prism of the beads' square cross-section (4 k r_i r_j / d); the effective diffusivity of
the chain is D = G d² / C (G contact conductance, d spacing, C bead heat
capacity). Prints the largest deviation from the Fourier series of the 1D heat
equation at a few times and the explicit stable time step, and plots the
profiles (``results/heat_conduction/profiles.png``).
"""
import os

import numpy as np

from thermal import ThermalParticipant, contact_conductance, contact_radius

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
N_BEADS = 20 if SMOKE else 60
RADIUS = 1e-3                      # [m]
SPACING = 1.98e-3                  # centre distance [m] (overlap 20 um)
DENSITY, HEAT_CAPACITY, CONDUCTIVITY = 2500.0, 800.0, 1.0   # glass [kg/m³, J/(kg K), W/(m K)]
T_HOT, T_COLD = 350.0, 300.0       # [K]
TIMES = (0.02, 0.1, 0.4)           # in units of L²/D
OUT = os.path.join("results", "heat_conduction")


def fourier(x, t, length, diffusivity):
    k = np.arange(1, 500)[:, None]
    series = (2 / (k * np.pi) * np.sin(k * np.pi * x / length)
              * np.exp(-(k * np.pi) ** 2 * diffusivity * t / length ** 2)).sum(axis=0)
    return T_COLD + (T_HOT - T_COLD) * (1 - x / length - series)


def main():
    n = N_BEADS
    x = np.column_stack([SPACING * np.arange(n) + RADIUS, np.full(n, RADIUS), np.full(n, RADIUS)])
    hi = [SPACING * (n - 1) + 2 * RADIUS, 2 * RADIUS, 2 * RADIUS]
    th = ThermalParticipant(x, RADIUS, [0, 0, 0], hi, density=DENSITY, heat_capacity=HEAT_CAPACITY,
                            conductivity=CONDUCTIVITY, temperature=T_COLD)
    th.set_face_temperature("x_lo", T_HOT)
    th.set_face_temperature("x_hi", T_COLD)
    a = contact_radius([2 * RADIUS - SPACING], [RADIUS], [RADIUS])
    g = contact_conductance(a, [SPACING], [CONDUCTIVITY], [CONDUCTIVITY], radius_i=RADIUS,
                            radius_j=RADIUS)[0]
    cap = DENSITY * HEAT_CAPACITY * 4 / 3 * np.pi * RADIUS ** 3
    diff, length = g * SPACING ** 2 / cap, (n - 1) * SPACING
    dt = th.max_dt()
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {n} beads (the Fourier check holds for any chain)")
    print(f"{n} beads, contact conductance {g:.3g} W/K, D = {diff:.3g} m²/s, "
          f"explicit stable dt = {dt:.3g} s")
    xs = np.arange(n) * SPACING
    profiles = []
    for tau in TIMES:
        t_end = tau * length ** 2 / diff
        while th.time < t_end * (1 - 1e-12):
            th.step(min(dt, t_end - th.time))
        exact = fourier(xs, th.time, length, diff)
        err = np.abs(th.temperature - exact).max() / (T_HOT - T_COLD)
        profiles.append((tau, th.temperature.copy(), exact))
        print(f"t = {th.time:9.1f} s (Dt/L² = {tau}): max |T - T_Fourier| = {100 * err:.2f} % "
              f"of T_hot - T_cold")
    e = th.energy()
    print(f"energy: stored change {e['stored_change']:.4g} J, in through the fixed ends "
          f"{e['boundary_in']:.4g} J (balance error {e['balance_error']:.2g} J)")
    os.makedirs(OUT, exist_ok=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for tau, sim, exact in profiles:
        ax.plot(xs / length, exact, "-", color="0.6")
        ax.plot(xs / length, sim, "o", ms=3, label=f"Dt/L² = {tau}")
    ax.set_xlabel("x / L")
    ax.set_ylabel("T [K]")
    ax.set_title("bead chain (dots) vs Fourier series (lines)")
    ax.legend()
    path = os.path.join(OUT, "profiles.png")
    fig.savefig(path + ".tmp.png", dpi=120)      # complete or absent, never half written
    os.replace(path + ".tmp.png", path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
