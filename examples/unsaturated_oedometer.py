"""Drainage of a sphere packing in an oedometer: the sample shrinks with suction (DEM + two-phase PFV).

Shows: a dense packing (YADE's 1000-sphere packing of ``tests/data/yade/permeability_walls``,
scaled to grains of ~0.1 mm: Hertz equilibria do not depend on the scale) in a rigid box
with frictionless walls, the lateral and bottom walls fixed and the top wall held at
``SIGMA0`` by a servo (:class:`dem_core.servo.BoxServo`). The pores are saturated with water;
air enters through the top face, water leaves through the bottom (a saturated porous
plate). :class:`flow.UnsaturatedFlowParticipant` holds the phase of every pore at the
imposed capillary pressure ``Pc`` (quasi-static drainage, :mod:`flow.two_phase`) and gives
the spheres the forces of the two static fluids and of the menisci (Yuan & Chareyre 2017,
CMAME 318:1066); :class:`coupling.CouplingManager` couples it to the DEM, the network being
re-triangulated as the packing deforms, each pore keeping its phase.

Check (Bishop's effective stress, chi ~ S_w): the skeleton carries
``sigma' = sigma + S_w Pc`` (compression positive): with the dry oedometric modulus ``M``
of the same packing (a dry load step), the vertical strain is about ``S_w Pc / M``. Below
the air entry (``S_w ~ 1``) the sample shrinks as if loaded by ``Pc``; past it the drained
region carries no suction in this network model (the pendular bridges left at its contacts
are the DEM's capillary law, not included here: see :mod:`flow.unsaturated`), so the sample
swells back as ``S_w Pc`` falls.

Prints the table of ``Pc``, ``S_w``, the vertical strain and ``S_w Pc / M`` and the range of
their ratio (a full run: 0.91-0.97 while S_w > 0.9, 0.91-1.30 over the whole curve, the
drained part stiffer on unloading); writes
``results/unsaturated_oedometer/strain_suction.png`` and the pore phases as a ParaView series
``results/unsaturated_oedometer/vtk/network.pvd`` (one frame per level).
"""
import os
import pathlib

import numpy as np

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.servo import BoxServo
from flow import UnsaturatedFlowParticipant
from flow.two_phase import TwoPhaseState
from multigrain import presets

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
DATA = pathlib.Path(__file__).parents[1] / "tests" / "data" / "yade" / "permeability_walls"
PACKING = DATA / ("packing_N100.txt" if SMOKE else "packing_N1000.txt")
SCALE = 0.1                                  # geometric scale of the packing [-]
YOUNG, POISSON, DENSITY = 5e7, 0.3, 2600.0   # [Pa], [-], [kg/m³]
FRICTION = 0.3                               # sphere-sphere; the walls are frictionless
DAMPING = 0.4                                # Cundall local damping [-]
SIGMA0 = 1e4                                 # vertical load on the top wall [Pa]
DSIGMA = 2e3                                 # dry load step for the modulus M [Pa]
SURFACE_TENSION = 0.0728                     # water-air [N/m]
CONTACT_ANGLE = 0.0                          # [rad]
LEVELS = (0.0, 0.5, 1.0) if SMOKE else (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0, 1.2, 1.5)
#                                            # Pc as fractions of the air entry [-]
SUBSTEPS = 5                                 # DEM steps per coupling window
WINDOWS = 20 if SMOKE else 400               # windows per suction level
SETTLE_STEPS = 100 if SMOKE else 4000        # DEM steps at SIGMA0 before anything
SERVO_GAIN = 0.3
OUT = os.path.join("results", "unsaturated_oedometer")
TOP, BOTTOM = 5, 4                           # wall ids of Scene.add_box: x-, x+, y-, y+, z-, z+


def packed_scene():
    """The scaled packing in its box, frictional, the servo holding SIGMA0 on the top wall."""
    with open(PACKING) as f:
        box = next(line for line in f if line.startswith("# box")).split("=")[1].split()
    hi = np.array([float(v) for v in box[3:]]) * SCALE
    data = np.loadtxt(PACKING)
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DAMPING)
    scene.add_spheres(data[:, :3] * SCALE, data[:, 3] * SCALE,
                      Material(YOUNG, POISSON, DENSITY, FRICTION))
    walls = scene.add_box((0, 0, 0), hi, Material(YOUNG, POISSON, DENSITY, 0.0, name="walls"))
    scene.dt = scene.max_dt()
    servo = BoxServo(scene, gain=SERVO_GAIN, stiffness_every=1)
    servo.fix("x")
    servo.fix("y")
    servo.fix("z_lo")
    servo.set_pressure("z_hi", SIGMA0)
    servo.attach(every=1)
    for _ in range(SETTLE_STEPS):
        scene.step()
    return scene, walls, servo


def height(scene):
    return scene.walls.point[TOP, 2] - scene.walls.point[BOTTOM, 2]


def dry_modulus(scene, servo):
    """Oedometric modulus M = DSIGMA / strain [Pa] of a dry load step (the scene is restored)."""
    state = scene.save_state()
    h0 = height(scene)
    servo.set_pressure("z_hi", SIGMA0 + DSIGMA)
    for _ in range(WINDOWS * SUBSTEPS):
        scene.step()
    modulus = DSIGMA * h0 / (h0 - height(scene))
    servo.set_pressure("z_hi", SIGMA0)
    scene.load_state(state)
    return modulus


def air_entry(network, n_levels=50):
    """Lowest of ``n_levels`` capillary pressures at which the frozen network drains below
    S_w = 0.5 [Pa] (the scale of the levels)."""
    state = TwoPhaseState(network, SURFACE_TENSION, CONTACT_ANGLE)
    top = 8.0 * SURFACE_TENSION / network.triangulation.radii.min()
    for pc in np.linspace(0.0, top, n_levels + 1)[1:]:
        state.drain(pc)
        if state.saturation() < 0.5:
            return pc
    return top


def run():
    scene, walls, servo = packed_scene()
    modulus = dry_modulus(scene, servo)
    lo, hi = scene.box_bounds()
    unsat = UnsaturatedFlowParticipant(scene.particles.position, scene.particles.radius, lo, hi,
                                       SURFACE_TENSION, CONTACT_ANGLE)
    couplings = presets.dem_flow(scene, unsat, velocity=False, walls=walls)
    manager = CouplingManager([scene, unsat], couplings, window=SUBSTEPS * scene.dt,
                              scheme="serial", substeps={"dem": SUBSTEPS})
    manager.run(n_windows=1, progress=False)
    entry = air_entry(unsat.network)
    h0 = height(scene)
    rows = []
    vtk = os.path.join(OUT, "vtk")
    for fraction in LEVELS:
        pc = fraction * entry
        unsat.set_capillary_pressure(pc)
        manager.run(n_windows=WINDOWS, progress=False)
        s_w = unsat.saturation()
        rows.append((pc, s_w, (h0 - height(scene)) / h0, s_w * pc / modulus))
        unsat.write_vtk(vtk)
    servo.detach()
    return dict(rows=np.array(rows), modulus=modulus, entry=entry, unsat=unsat,
                n_spheres=scene.particles.radius.size, manager=manager)


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {PACKING.name}, {len(LEVELS)} suction levels of "
              f"{WINDOWS} windows")
    res = run()
    print(f"packing: {res['n_spheres']} spheres, sigma0 = {SIGMA0:.3g} Pa, dry oedometric "
          f"modulus M = {res['modulus'] / 1e6:.3g} MPa, air entry ~ {res['entry']:.4g} Pa "
          f"(frozen network, S_w = 0.5)")
    print(f"{'Pc [Pa]':>9} {'S_w':>6} {'strain_z':>11} {'S_w Pc / M':>11} {'ratio':>6}")
    for pc, s_w, strain, bishop in res["rows"]:
        ratio = f"{strain / bishop:6.2f}" if bishop > 0 else f"{'-':>6}"
        print(f"{pc:9.4g} {s_w:6.3f} {strain:11.3e} {bishop:11.3e} {ratio}")
    if SMOKE:
        print("smoke run: 100 spheres and few steps per level; the strains are not equilibrated")
    else:
        rows = res["rows"]
        wet = rows[(rows[:, 0] > 0) & (rows[:, 1] > 0.9)]
        ratio = wet[:, 2] / wet[:, 3]
        print(f"Bishop check (chi = S_w) where S_w > 0.9: strain / (S_w Pc / M) in "
              f"[{ratio.min():.2f}, {ratio.max():.2f}] (error up to "
              f"{100 * np.abs(ratio - 1).max():.0f} %); all levels: "
              f"[{(rows[1:, 2] / rows[1:, 3]).min():.2f}, {(rows[1:, 2] / rows[1:, 3]).max():.2f}]")
    print(f"re-triangulations: {res['unsat'].n_triangulations}")
    os.makedirs(OUT, exist_ok=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = res["rows"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(rows[:, 0], rows[:, 2], "o-", label="DEM + two-phase PFV")
    ax[0].plot(rows[:, 0], rows[:, 3], "k--", label="Bishop, chi = S_w: S_w Pc / M")
    ax[0].set(xlabel="capillary pressure Pc [Pa]", ylabel="vertical strain [-]")
    ax[1].plot(rows[:, 0], rows[:, 1], "o-")
    ax[1].set(xlabel="capillary pressure Pc [Pa]", ylabel="saturation S_w [-]", ylim=(0, 1.05))
    ax[0].legend()
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(OUT, "strain_suction.png")
    from coupling.io import atomic_write
    with atomic_write(path, keep_extension=True) as tmp:
        fig.savefig(tmp, dpi=120)
    print(f"wrote {path}")
    print(f"VTK: {os.path.join(OUT, 'vtk', 'network.pvd')}")


if __name__ == "__main__":
    main()
