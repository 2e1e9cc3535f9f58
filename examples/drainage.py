"""Quasi-static drainage and imbibition of a frozen sphere packing (capillary hysteresis).

Shows: the primary drainage of a random loose packing (:func:`dem_core.packing.random_cloud`,
frozen) by air entering from the top face ``z_hi`` against water held by a porous
plate at ``z_lo``, then the imbibition back (:func:`flow.drainage_curve`). Every
throat's entry pressure comes from the Mayer-Stowe-Princen force balance in its
section, every pore's imbibition threshold from its inscribed sphere
(:mod:`flow.two_phase`). Prints the capillary pressure - saturation curve, the
air-entry value, the residual (trapped) water saturation with and without
trapping, and the physics check: a simple cubic lattice of touching spheres,
whose every throat is the square section of four spheres, drains entirely at
that square's MSP entry pressure, the root of its force balance written out in
:func:`multigrain.validation.unsaturated_cases.square_throat_entry_radius`.

Writes ``results/drainage/curve.h5`` (the curve and the phase of every pore at every
level), ``results/drainage/curve.png`` and ``results/drainage/vtk/phase.pvd`` (one
``.vtu`` per level: open it in ParaView and colour by ``phase``, 0 water, 1 air).
"""
import os

import numpy as np

from dem_core.packing import random_cloud
from flow import PoreNetwork, TwoPhaseState, drainage_curve
from multigrain.validation.unsaturated_cases import square_throat_entry_radius

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
SIDE = 0.006 if SMOKE else 0.012       # cube side [m]
RADIUS_RANGE = (0.4e-3, 0.6e-3)        # [m]
POROSITY = 0.68 if SMOKE else 0.64      # loose random cloud [-] (small boxes jam earlier)
SURFACE_TENSION = 0.072                # water-air [N/m]
CONTACT_ANGLE = 0.0                    # [rad]
LEVELS = 12 if SMOKE else 50           # drainage pressures
LATTICE_N = 3 if SMOKE else 6          # spheres per side of the check lattice
LATTICE_R = 1e-3                       # [m]
OUT = os.path.join("results", "drainage")


def lattice_check():
    """Drain a cubic lattice at 0.99 and 1.01 times the square's MSP entry pressure."""
    g = (np.arange(LATTICE_N) + 0.5) * 2 * LATTICE_R
    c = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    net = PoreNetwork.from_packing(c, np.full(len(c), LATTICE_R), (0, 0, 0),
                                   (2 * LATTICE_R * LATTICE_N,) * 3)
    state = TwoPhaseState(net, SURFACE_TENSION, CONTACT_ANGLE)
    reference = SURFACE_TENSION / square_throat_entry_radius(CONTACT_ANGLE, LATTICE_R)
    ours = state.entry_pressure[state.entry_pressure > 0]
    state.drain(0.99 * reference)
    before = state.saturation(boundary=False)
    state.drain(1.01 * reference)
    sample = ~net.boundary[:, state.outlet]           # the outlet layer is the water reservoir's
    volume = net.void_volume[sample]
    after = volume[state.phase[sample] == 0].sum() / volume.sum()
    print(f"check: {LATTICE_N}^3 cubic lattice of touching spheres (R = {LATTICE_R * 1e3:g} mm)")
    print(f"  MSP entry pressure of the square throat: reference {reference:.6g} Pa, ours "
          f"{ours.min():.6g}..{ours.max():.6g} Pa (error {abs(ours / reference - 1).max():.1e})")
    print(f"  Sw of the interior pores at 0.99 Pe: {before:.4f} (expected 1); Sw above the "
          f"outlet layer at 1.01 Pe: {after:.4f} (expected 0)")


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): a {SIDE * 1e3:g} mm box, {LEVELS} levels, a "
              f"{LATTICE_N}^3 lattice")
    centers, radii = random_cloud((0, 0, 0), (SIDE,) * 3, porosity=POROSITY,
                                  radius_range=RADIUS_RANGE, seed=3)
    network = PoreNetwork.from_packing(centers, radii, (0, 0, 0), (SIDE,) * 3)
    print(f"{radii.size} spheres, {network.n_pores} pores, {network.n_throats} throats, "
          f"porosity {network.porosity():.3f}")
    curve = drainage_curve(network, SURFACE_TENSION, CONTACT_ANGLE, levels=LEVELS)
    free = drainage_curve(network, SURFACE_TENSION, CONTACT_ANGLE,
                          levels=curve.capillary_pressure[curve.branch == 0], trapping=False,
                          imbibition=False)
    print(" branch       Pc [Pa]     Sw")
    step = max(1, len(curve) // 16)
    for k in range(0, len(curve), step):
        name = "drainage" if curve.branch[k] == 0 else "imbibition"
        print(f" {name:<10} {curve.capillary_pressure[k]:9.1f}   {curve.saturation[k]:.3f}")
    drainage = curve.branch == 0
    sw = curve.saturation[drainage]
    air_entry = curve.capillary_pressure[drainage][np.argmax(sw < 0.99)]
    print(f"air entry (Sw < 0.99) at {air_entry:.1f} Pa; residual water saturation "
          f"{sw[-1]:.3f} with trapping, {free.saturation[-1]:.3f} without; "
          f"air left after imbibition {1 - curve.saturation[-1]:.3f}")
    lattice_check()
    os.makedirs(OUT, exist_ok=True)
    h5 = curve.write_hdf5(os.path.join(OUT, "curve.h5"))
    png = curve.plot(os.path.join(OUT, "curve.png"))
    pvd = curve.write_vtk(os.path.join(OUT, "vtk"))
    print(f"wrote {h5}, {png}, {pvd}")


if __name__ == "__main__":
    main()
