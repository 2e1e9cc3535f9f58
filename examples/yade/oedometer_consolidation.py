"""YADE's oedometer with PFV flow (FluidCouplingPFV/oedometer.py), in our words: quasi-static
incompressible consolidation against Terzaghi.

Shows: a dense packing (YADE's own 1000-sphere packing of ``tests/data/yade/permeability_walls``,
compacted by radius growth to 1e4 Pa) in a rigid box with frictionless walls. As in YADE's
script: friction is switched on, the drained oedometric modulus ``M`` is measured by dry
load/unload cycles of the top wall between ``SIGMA0`` and ``SIGMA0 + DSIGMA`` (the bottom
wall fixed), the Darcy permeability ``k`` by a steady flow along z, then the piston load
steps to ``SIGMA0 + DSIGMA`` with the pore fluid draining through the top face only
(p = 0 there; bottom and sides impermeable). The flow is
:class:`flow.FlowParticipant` in ``mode="quasi_static"``: an incompressible solve per
step with the pore-volume rate of the moving spheres as the source (YADE's FlowEngine
with ``fluidBulkModulus=0``), staggered with the DEM by :class:`coupling.CouplingManager`,
one flow step per DEM step.

Prediction (Terzaghi 1943, *Theoretical Soil Mechanics*, ch. XIII; single drainage,
incompressible fluid and grains, so all the load goes to the fluid at first, B = 1):

    c_v = k M / mu                       [m²/s]
    settlement s(t) = s_d U(T),   T = c_v t / H²,   s_d = H dsigma / M
    U(T) = 1 - sum_m 2/M_m² exp(-M_m² T),     M_m = pi (2m + 1) / 2
    bottom excess pressure p(T) = dsigma sum_m 2/M_m sin(M_m) exp(-M_m² T)

The drained pores (p = 0) reach a little below the top wall; as in YADE's script that
layer is taken to drain at once and the rest, the wet height, to consolidate
(:func:`prediction`). The viscosity is chosen so that T = 1 lasts ``CONSOLIDATION_STEPS``
DEM steps. Prints U and the bottom pressure (the mean of the pores of the lowest tenth,
``slice_mean_pressure``, and YADE's ``getPorePressure`` at a point 0.1 H above the bottom,
``pressure_at``) against Terzaghi at several T, with the error, and saves
``results/yade_oedometer/consolidation.png``.
"""
import math
import os
import pathlib

import numpy as np

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.preparation import wall_stiffness
from flow import FlowParticipant, permeability, terzaghi
from multigrain import presets

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
DATA = pathlib.Path(__file__).parents[2] / "tests" / "data" / "yade" / "permeability_walls"
PACKING = DATA / ("packing_N100.txt" if SMOKE else "packing_N1000.txt")
YOUNG, POISSON, DENSITY = 5e7, 0.5, 2600.0   # the packing's material (linear law, as FrictMat)
FRICTION = math.tan(math.radians(30.0))  # sphere-sphere for the test (YADE: 30 degrees)
DAMPING = 0.2                            # Cundall local damping of the dry phases [-]
SIGMA0 = 1e4                             # stress of the packing [Pa]
DSIGMA = 1e3                             # load step of the piston [Pa] (YADE: 10 -> 11 kPa)
CONSOLIDATION_STEPS = 300 if SMOKE else 4000   # DEM steps per unit time factor T
T_END = 0.2 if SMOKE else 1.5            # last time factor [-]
DRY_STEPS = 200 if SMOKE else 3000       # DEM steps per dry load or unload phase
SERVO_GAIN = 0.3                         # piston servo gain [-]
MAX_WALL_STEP = 1e-3                     # largest piston move per step / smallest radius [-]
TOP, BOTTOM = 5, 4                       # wall ids of Scene.add_box: x-, x+, y-, y+, z-, z+
OUT = os.path.join("results", "yade_oedometer")


def load_packing(path=PACKING):
    """Centres (n, 3), radii (n,) [m] and the box (lo, hi) [m] of a stored YADE packing."""
    box = None
    for line in open(path):
        if line.startswith("# box"):
            box = np.array(line.split("=")[1].split(), dtype=np.float64)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


def packed_scene(packing=PACKING):
    """The packing in its box of six frictionless walls, friction on (as YADE's script)."""
    centers, radii, lo, hi = load_packing(packing)   # the spheres press into the walls a little
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DAMPING)
    scene.add_spheres(centers, radii, Material(YOUNG, POISSON, DENSITY, FRICTION))
    scene.add_box(lo, hi, Material(YOUNG, POISSON, DENSITY, 0.0, name="walls"))
    scene.dt = 0.5 * scene.max_dt()
    return scene


class TopServo:
    r"""Velocity of the top wall (along -z) holding its normal stress at ``target`` [Pa]:
    :math:`v = g(\sigma^* - \sigma) A / (K \Delta t)`, :math:`K` the secant stiffness of its
    contacts (:func:`dem_core.preparation.wall_stiffness`), at most ``MAX_WALL_STEP`` of the
    smallest radius per step; the other walls stay fixed."""

    def __init__(self, target, gain=SERVO_GAIN):
        self.target, self.gain = float(target), float(gain)

    def stress(self, scene):
        lo, hi = scene.box_bounds()
        return scene.walls.force[TOP, 2] / ((hi[0] - lo[0]) * (hi[1] - lo[1]))

    def __call__(self, scene):
        lo, hi = scene.box_bounds()
        area = (hi[0] - lo[0]) * (hi[1] - lo[1])
        stiffness = max(wall_stiffness(scene)[TOP], 1e-30)
        v = self.gain * (self.target - self.stress(scene)) * area / (stiffness * scene.dt)
        v_max = MAX_WALL_STEP * float(scene.particles.radius.min()) / scene.dt
        scene.set_wall_velocity(TOP, (0.0, 0.0, -float(np.clip(v, -v_max, v_max))))


def dry_phase(scene, target, n_steps=DRY_STEPS):
    """Servo the top wall to ``target`` [Pa] for ``n_steps`` dry steps; returns the height [m]."""
    servo = TopServo(target)
    for _ in range(n_steps):
        scene.step()
        servo(scene)
    scene.set_wall_velocity(TOP, (0.0, 0.0, 0.0))
    return scene.walls.point[TOP, 2] - scene.walls.point[BOTTOM, 2]


def drained_modulus(scene, n_steps=DRY_STEPS):
    """YADE's load/unload cycles of ``n_steps`` each: settle at SIGMA0, load, unload, load
    (height h1), unload (height h0); M = DSIGMA h0 / (h0 - h1) [Pa], the modulus of elastic
    reloading."""
    dry_phase(scene, SIGMA0, n_steps)
    dry_phase(scene, SIGMA0 + DSIGMA, n_steps)
    dry_phase(scene, SIGMA0, n_steps)
    h1 = dry_phase(scene, SIGMA0 + DSIGMA, n_steps)
    h0 = dry_phase(scene, SIGMA0, n_steps)
    return DSIGMA * h0 / (h0 - h1), h0


def prediction(res, time_factor):
    """Terzaghi for the wet height: the drained pores (p = 0) reach ``drained_layer`` below
    the top wall, so that layer (fraction f of the height) drains at once and the rest, of
    height H (1 - f), consolidates (YADE's script does the same with a guessed f = 0.05).
    Returns U, the bottom-slab pressure and the probe pressure / DSIGMA at ``time_factor``
    (based on the full height H)."""
    f = res["drained_layer"] / res["height"]
    t = np.asarray(time_factor) / (1.0 - f) ** 2
    u = f + (1.0 - f) * terzaghi.degree(t)
    wet = res["height"] * (1.0 - f)
    slab = terzaghi.excess_pressure(t, (0.95 * res["height"] - res["drained_layer"]) / wet)
    point = terzaghi.excess_pressure(t, (0.9 * res["height"] - res["drained_layer"]) / wet)
    return u, slab, point


def consolidation(scene, modulus, k, height, t_end=T_END, steps_per_t=CONSOLIDATION_STEPS):
    """The coupled consolidation under SIGMA0 + DSIGMA from equilibrium at SIGMA0; returns a
    dict of time factor, settlement [m], bottom pressures [Pa] and the predictions."""
    lo, hi = scene.box_bounds()
    t_c = steps_per_t * scene.dt                     # time of T = 1 [s]
    viscosity = t_c * k * modulus / height ** 2      # c_v = k M / mu = H² / t_c
    flow = FlowParticipant(scene.particles.position, scene.particles.radius, lo, hi,
                           viscosity=viscosity, mode="quasi_static",
                           displacement_tolerance=0.2 * float(scene.particles.radius.min()))
    flow.set_face_pressure("z_hi", 0.0)
    # positions, velocities, the box following its walls (the piston); fluid forces back
    couplings = presets.dem_flow(scene, flow, radius=False, walls=scene.boxes[0])
    manager = CouplingManager([scene, flow], couplings, window=scene.dt, scheme="serial")
    servo = TopServo(SIGMA0 + DSIGMA)
    scene.add_callback(servo, every=1)
    z0 = scene.walls.point[TOP, 2]
    n = int(round(t_end * steps_per_t))
    settlement, slab, point = np.empty(n), np.empty(n), np.empty(n)
    probe = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2] + 0.1 * (hi[2] - lo[2]))
    for i in range(n):
        manager.run(n_windows=1, progress=False)
        settlement[i] = z0 - scene.walls.point[TOP, 2]
        bottom = scene.walls.point[BOTTOM, 2]
        h = scene.walls.point[TOP, 2] - bottom
        slab[i] = flow.slice_mean_pressure("z", bottom, bottom + 0.1 * h)
        point[i] = flow.pressure_at(probe)
    scene._callbacks.remove((1, servo))
    net = flow.network
    drained = net.boundary[:, 5]
    depth = scene.walls.point[TOP, 2] - flow.cell_barycentres()[drained, 2]
    void = net.void_volume[drained]
    return dict(drained_layer=float(void @ depth / void.sum()),
                time_factor=np.arange(1, n + 1) / steps_per_t, settlement=settlement,
                bottom_pressure=slab, probe_pressure=point, probe=probe,
                drained=height * DSIGMA / modulus, viscosity=viscosity,
                c_v=height ** 2 / t_c, manager=manager, flow=flow)


def run(t_end=T_END, packing=PACKING, steps_per_t=CONSOLIDATION_STEPS, dry_steps=DRY_STEPS):
    """The whole study: packing, M (dry cycles of ``dry_steps``), k, then the consolidation
    to ``t_end`` with ``steps_per_t`` DEM steps per unit time factor. Returns the
    :func:`consolidation` dict with ``modulus``, ``permeability``, ``height`` and the
    degree of consolidation ``U`` = settlement / drained settlement."""
    scene = packed_scene(packing)
    modulus, height = drained_modulus(scene, dry_steps)
    lo, hi = scene.box_bounds()
    k = permeability(scene.particles.position, scene.particles.radius, lo, hi, axis="z")
    scene.damping = 0.0                              # as YADE's script: the fluid damps
    res = consolidation(scene, modulus, k, height, t_end, steps_per_t)
    res.update(modulus=modulus, permeability=k, height=height,
               U=res["settlement"] / res["drained"], n_spheres=scene.particles.n)
    return res


def at(res, time_factor):
    """Index of the first recorded step at or after ``time_factor``."""
    return min(int(np.searchsorted(res["time_factor"], time_factor)), res["time_factor"].size - 1)


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {PACKING.name}, {CONSOLIDATION_STEPS} DEM steps "
              f"per unit time factor, up to T = {T_END}")
    res = run()
    print(f"packing: {res['n_spheres']} spheres, height {res['height'] * 1e3:.2f} mm; measured "
          f"k = {res['permeability']:.3e} m², drained oedometric modulus M = "
          f"{res['modulus'] / 1e6:.2f} MPa; mu = {res['viscosity']:.3g} Pa s, "
          f"c_v = {res['c_v']:.3e} m²/s")
    if SMOKE:
        print("smoke run: a 100-sphere packing and a few hundred steps show that the coupling "
              "runs; the errors below do not test the consolidation law")
    print(f"drained layer: the p = 0 pores reach {res['drained_layer'] * 1e3:.3f} mm below the "
          f"top wall ({100 * res['drained_layer'] / res['height']:.1f} % of the height)")
    print(f"{'T':>5} {'U':>7} {'Terzaghi':>8} {'error':>7} {'p_slab':>7} {'Terzaghi':>8} "
          f"{'error':>7} {'p_point':>7} {'Terzaghi':>8} {'error':>7}   (pressures / dsigma)")
    worst_u = worst_p = 0.0
    for target in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5):
        if target > res["time_factor"][-1] + 1e-9:
            break
        i = at(res, target)
        t = res["time_factor"][i]
        u, slab, point = (v[0] for v in prediction(res, t))
        ps, pp = res["bottom_pressure"][i] / DSIGMA, res["probe_pressure"][i] / DSIGMA
        worst_u = max(worst_u, abs(res["U"][i] - u))
        worst_p = max(worst_p, abs(ps - slab)) if target >= 0.1 else worst_p
        print(f"{t:5.2f} {res['U'][i]:7.3f} {u:8.3f} {res['U'][i] - u:+7.3f} {ps:7.3f} {slab:8.3f} "
              f"{ps - slab:+7.3f} {pp:7.3f} {point:8.3f} {pp - point:+7.3f}")
    print(f"largest error vs Terzaghi: U {worst_u:.3f}, bottom pressure (T >= 0.1) "
          f"{worst_p:.3f} dsigma")
    os.makedirs(OUT, exist_ok=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coupling.io import atomic_write
    tf = res["time_factor"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(tf, res["U"], label="DEM–PFV quasi-static")
    u, slab, _ = prediction(res, tf)
    ax[0].plot(tf, u, "k--", label="Terzaghi")
    ax[0].set(xlabel="time factor T = c_v t / H²", ylabel="degree of consolidation U")
    ax[1].plot(tf, res["bottom_pressure"] / DSIGMA, label="lowest tenth of the pores")
    ax[1].plot(tf, res["probe_pressure"] / DSIGMA, label="pore at the probe point")
    ax[1].plot(tf, slab, "k--", label="Terzaghi (lowest tenth)")
    ax[1].set(xlabel="time factor T", ylabel="bottom excess pressure / Δσ")
    for a in ax:
        a.legend()
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(OUT, "consolidation.png")
    with atomic_write(path, keep_extension=True) as tmp:
        fig.savefig(tmp, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
