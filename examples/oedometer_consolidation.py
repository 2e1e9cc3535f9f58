"""Terzaghi consolidation of a saturated sphere packing in an oedometer (DEM + transient PFV).

Shows: a dense polydisperse packing (isotropic compression to ``SIGMA0``) in a
rigid box with frictionless side walls, loaded by a servo-controlled top piston
(:class:`dem_core.servo.BoxServo`, the other walls fixed) from ``SIGMA0`` to ``SIGMA0 + DSIGMA``. The pore fluid (viscosity ``mu``, bulk
modulus ``K_f``) drains through the top face only (p = 0 there; the bottom and
the sides are impermeable). DEM and compressible PFV flow
(:class:`flow.FlowParticipant` with ``bulk_modulus``) are staggered by
:class:`coupling.CouplingManager`, one flow step per DEM step.

The prediction is made *before* the coupled run from two measurements on the
same packing: the drained oedometric modulus ``M`` (the same load step, dry) and
the Darcy permeability ``k`` (:func:`flow.permeability` along z). Biot/Terzaghi
with incompressible grains and a compressible fluid of porosity ``n``:

    storage    S   = 1/M + n/K_f                     [1/Pa]
    c_v            = k / (mu S)                      [m²/s]
    settlement s(t) = s_u + (s_d - s_u) U(T),   T = c_v t / H²
    s_d = H dsigma / M,   s_u = H dsigma / (M + K_f / n)
    U(T) = 1 - sum_m 2/M_m² exp(-M_m² T),     M_m = pi (2m + 1) / 2

(Terzaghi 1943, *Theoretical Soil Mechanics*, ch. XIII; the compressible-fluid
storage is Biot 1941, J. Appl. Phys. 12:155, with B = 1/(1 + n M / K_f)).
The viscosity is chosen so that the consolidation lasts ``CONSOLIDATION_STEPS``
DEM steps (slow enough for the skeleton to stay quasi-static).

Prints the measured and predicted degree of consolidation at several time
factors, the final settlement against the drained one, and saves
``results/oedometer/consolidation.png`` (settlement and bottom pore pressure vs
T against Terzaghi).
"""
import math
import os

import numpy as np

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import isotropic_compression
from dem_core.servo import BoxServo
from flow import FlowParticipant, permeability, terzaghi
from multigrain import presets

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

# --- parameters (SI) -----------------------------------------------------
N_SPHERES = 250 if SMOKE else 1000
RADIUS_RANGE = (0.8e-3, 1.2e-3)          # [m]
ASPECT = 2.5                             # initial height / width of the box [-]
CLOUD_POROSITY = 0.7                     # loose cloud before compression [-]
YOUNG, POISSON, DENSITY = 5e7, 0.3, 2600.0   # [Pa], [-], [kg/m³]
FRICTION = 0.3                           # sphere-sphere; the side walls are frictionless
DAMPING = 0.4                            # Cundall local damping [-]
SIGMA0 = 2e4                             # preconsolidation (isotropic) [Pa]
DSIGMA = 1e4                             # load step of the piston [Pa]
BULK_MODULUS_RATIO = 1.0                 # K_f / (n M): Skempton B = 1/(1 + 1/ratio) = 0.5
CONSOLIDATION_STEPS = 2000 if SMOKE else 20000  # DEM steps per unit time factor T
T_END = 0.3 if SMOKE else 2.0            # last time factor [-] (U(2) = 0.995)
DEM_SUBSTEPS = 2                         # DEM steps per flow step (coupling window)
SERVO_GAIN = 0.3                         # piston servo gain [-]
RAMP_STEPS = 200                         # the load step is applied over this many DEM steps
OUT = os.path.join("results", "oedometer")
TOP = 5                                  # wall ids of Scene.add_box: x-, x+, y-, y+, z-, z+


def dense_packing(seed=1):
    """Isotropic compression of a loose cloud to ``SIGMA0``; returns the scene."""
    r_mean = 0.5 * sum(RADIUS_RANGE)
    volume = N_SPHERES * 4.0 / 3.0 * math.pi * r_mean ** 3 / (1.0 - CLOUD_POROSITY)
    width = (volume / ASPECT) ** (1.0 / 3.0)
    hi = np.array([width, width, ASPECT * width])
    centers, radii = random_cloud((0, 0, 0), hi, n=N_SPHERES, radius_range=RADIUS_RANGE, seed=seed)
    scene = Scene(gravity=(0.0, 0.0, 0.0), damping=DAMPING)
    grains = Material(YOUNG, POISSON, DENSITY, 0.0)      # frictionless compression: dense
    scene.add_spheres(centers, radii, grains)
    scene.add_box((0, 0, 0), hi, Material(YOUNG, POISSON, DENSITY, 0.0, name="walls"))
    isotropic_compression(scene, SIGMA0, max_steps=200_000, tolerance=0.005, unbalanced=0.005,
                          progress=False)
    scene.set_material(0, Material(YOUNG, POISSON, DENSITY, FRICTION))  # friction for the test
    scene.dt = scene.max_dt()
    return scene


def piston(scene, target, start=None):
    """The oedometer servo (:class:`dem_core.servo.BoxServo`, YADE's ``TriaxialStressController``
    with the bottom and lateral walls deactivated): the top wall ``z_hi`` holds ``target`` [Pa]
    (compression positive) on its own pressure, ramped from ``start`` over ``RAMP_STEPS``
    steps; the five other walls are fixed."""
    servo = BoxServo(scene, gain=SERVO_GAIN, stiffness_every=1)
    servo.fix("x")
    servo.fix("y")
    servo.fix("z_lo")
    if start is not None:
        servo.set_pressure("z_hi", start)
        servo.set_pressure("z_hi", target, ramp_time=RAMP_STEPS * scene.dt)
    else:
        servo.set_pressure("z_hi", target)
    return servo


def settle_piston(scene, target, n_steps, start=None):
    """Move the piston to ``target`` [Pa] (dry, other walls fixed; ramped from ``start``
    as in the coupled run) for ``n_steps``; return the top wall height [m] history."""
    servo = piston(scene, target, start)
    z = np.empty(n_steps)
    for i in range(n_steps):
        scene.step()
        servo.update(scene.dt)
        z[i] = scene.walls.point[TOP, 2]
    servo.stop()
    return z


def drained_modulus(scene, n_steps):
    """Oedometric modulus M = dsigma / deps_z [Pa] of a dry load step ``DSIGMA`` from the
    current (equilibrated at SIGMA0) state; the scene is left loaded."""
    settle_piston(scene, SIGMA0, n_steps // 4)
    h0 = scene.walls.point[TOP, 2] - scene.walls.point[4, 2]
    z = settle_piston(scene, SIGMA0 + DSIGMA, n_steps, start=SIGMA0)
    strain = (h0 - (z[-1] - scene.walls.point[4, 2])) / h0
    return DSIGMA / strain, h0


def consolidation(scene, modulus, k, porosity, height, n_steps):
    """Coupled consolidation under ``SIGMA0 + DSIGMA`` from the equilibrium at ``SIGMA0``.

    Returns a dict of time [s], time factor, settlement [m], bottom excess pressure [Pa]
    and the predicted quantities.
    """
    lo, hi = scene.box_bounds()
    bulk = BULK_MODULUS_RATIO * porosity * modulus
    storage = 1.0 / modulus + porosity / bulk
    t_c = CONSOLIDATION_STEPS * scene.dt                # time of T = 1 [s]
    viscosity = k * t_c / (height ** 2 * storage)       # c_v = H² / t_c
    flow = FlowParticipant(scene.particles.position, scene.particles.radius, lo, hi,
                           viscosity=viscosity, bulk_modulus=bulk, displacement_tolerance=0.3e-3)
    flow.set_face_pressure("z_hi", 0.0)
    # positions, velocities, the box following its walls (the piston); fluid forces back
    couplings = presets.dem_flow(scene, flow, radius=False, walls=scene.boxes[0])
    manager = CouplingManager([scene, flow], couplings, window=DEM_SUBSTEPS * scene.dt,
                              scheme="serial", substeps={"dem": DEM_SUBSTEPS})
    servo = piston(scene, SIGMA0 + DSIGMA, start=SIGMA0)
    n_windows = n_steps // DEM_SUBSTEPS
    servo.attach(every=1)
    z0 = scene.walls.point[TOP, 2]
    time, settlement, bottom = np.empty(n_windows), np.empty(n_windows), np.empty(n_windows)
    for i in range(n_windows):
        manager.run(n_windows=1, progress=False)
        time[i] = manager.time
        settlement[i] = z0 - scene.walls.point[TOP, 2]
        on_bottom = flow.network.boundary[:, 4]
        bottom[i] = flow.pressure[on_bottom].mean()
    servo.detach()
    s_d = height * DSIGMA / modulus
    s_u = height * DSIGMA / (modulus + bulk / porosity)
    return dict(time=time, time_factor=time / t_c, settlement=settlement, bottom_pressure=bottom,
                drained=s_d, undrained=s_u, skempton=1.0 / (1.0 + porosity * modulus / bulk),
                viscosity=viscosity, bulk_modulus=bulk, c_v=height ** 2 / t_c, manager=manager)


def run(t_end=T_END, seed=1):
    """The whole study: packing, k, M, then the coupled consolidation to ``t_end`` (time
    factor). Returns the :func:`consolidation` dict with ``permeability``, ``modulus``,
    ``porosity``, ``height`` and the measured degree of consolidation ``U`` added."""
    scene = dense_packing(seed)
    state = scene.save_state()
    lo, hi = scene.box_bounds()
    porosity = scene.porosity()
    k = permeability(scene.particles.position, scene.particles.radius, lo, hi, axis="z")
    modulus, height = drained_modulus(scene, CONSOLIDATION_STEPS // 2)
    scene.load_state(state)
    settle_piston(scene, SIGMA0, CONSOLIDATION_STEPS // 20)
    res = consolidation(scene, modulus, k, porosity, height, int(t_end * CONSOLIDATION_STEPS))
    res.update(permeability=k, modulus=modulus, porosity=porosity, height=height,
               U=(res["settlement"] - res["undrained"]) / (res["drained"] - res["undrained"]))
    return res


def at(res, time_factor):
    """Index of the first recorded window at or after ``time_factor``."""
    return min(int(np.searchsorted(res["time_factor"], time_factor)), res["time_factor"].size - 1)


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): {N_SPHERES} spheres, {CONSOLIDATION_STEPS} DEM "
              f"steps per unit time factor, up to T = {T_END}")
    res = run()
    print(f"packing: {N_SPHERES} spheres, porosity {res['porosity']:.3f}, "
          f"height {res['height'] * 1e3:.2f} mm")
    print(f"measured: k = {res['permeability']:.3e} m², drained oedometric modulus "
          f"M = {res['modulus'] / 1e6:.2f} MPa")
    print(f"fluid: K_f = {res['bulk_modulus'] / 1e6:.2f} MPa, mu = {res['viscosity']:.3g} Pa s, "
          f"Skempton B = {res['skempton']:.2f}, c_v = {res['c_v']:.3e} m²/s")
    if SMOKE:
        print(f"smoke run: Terzaghi check skipped (too few spheres and DEM steps: the load ramp "
              f"alone lasts T = {RAMP_STEPS / CONSOLIDATION_STEPS:.2g} of the {T_END} simulated)")
    else:
        print(f"{'T':>6} {'U measured':>11} {'U Terzaghi':>11} {'p_bottom/(B dsigma)':>20} "
              f"{'Terzaghi':>9}")
        for target in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0):
            if target > res["time_factor"][-1] + 1e-9:
                break
            i = at(res, target)
            t = res["time_factor"][i]
            print(f"{t:6.2f} {res['U'][i]:11.3f} {terzaghi.degree(t)[0]:11.3f} "
                  f"{res['bottom_pressure'][i] / (res['skempton'] * DSIGMA):20.3f} "
                  f"{terzaghi.excess_pressure(t, 1.0)[0]:9.3f}")
        print(f"final settlement {res['settlement'][-1] * 1e6:.2f} um; drained prediction "
              f"H dsigma / M = {res['drained'] * 1e6:.2f} um (Terzaghi U(T_end) = "
              f"{terzaghi.degree(res['time_factor'][-1])[0]:.3f})")
    print(res["manager"].timing_table())
    os.makedirs(OUT, exist_ok=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    tf = res["time_factor"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(tf, res["U"], label="DEM–PFV")
    ax[0].plot(tf, terzaghi.degree(tf), "k--", label="Terzaghi")
    ax[0].set(xlabel="time factor T = c_v t / H²", ylabel="degree of consolidation U",
              ylim=(-0.1, 1.1))
    ax[1].plot(tf, res["bottom_pressure"] / DSIGMA, label="DEM–PFV (bottom pores)")
    ax[1].plot(tf, res["skempton"] * terzaghi.excess_pressure(tf, 1.0), "k--", label="Terzaghi")
    ax[1].set(xlabel="time factor T", ylabel="bottom excess pressure / Δσ")
    for a in ax:
        a.legend()
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(OUT, "consolidation.png")
    from coupling.io import atomic_write
    with atomic_write(path, keep_extension=True) as tmp:     # readers never see half a file
        fig.savefig(tmp, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
