"""YADE's triaxial test (``TriaxialStressController``) in multigrain's words.

Shows the YADE script's three stages with their multigrain equivalents:

1. a loose cloud of 300 spheres (the same file YADE reads,
   ``tests/data/yade/triaxial/cloud_N300.txt``) compacted frictionless by radius
   growth with the walls fixed to 10 kPa
   (:func:`dem_core.servo.radius_growth_compaction`, YADE's ``internalCompaction=True``
   with ``maxMultiplier = 1 + 1e5/E``, ``finalMaxMultiplier = 1 + 2e3/E``), with the
   stiffness-based time step (:class:`dem_core.timestep.StiffnessTimeStep`, YADE's
   ``GlobalStiffnessTimeStepper``, safety 0.8, every 100 steps);
2. friction raised to 30 degrees (:func:`dem_core.triaxial.set_friction`);
3. drained compression along y at a strain rate of -1 /s, ramped from 0 over 0.2 %
   of axial strain, x and z held at 10 kPa (:class:`dem_core.servo.BoxServo`,
   ``set_mask(5, [1e4, -1, 1e4])``: YADE's ``stressMask = 5``, ``goal2 = -1``,
   ``goal1 = goal3 = -1e4``; ``gain = 0.75`` is YADE's ``stressDamping = 0.25``) to 10 %.

Prints the compaction state, the peak state (deviator q, mean stress p, peak friction
angle sin(phi) = (s1 - s3)/(s1 + s3)), the largest dilatancy angle, and, in a full run,
the same numbers from YADE 2023.02a on the same cloud
(``tests/data/yade/triaxial/results.json``, made by ``make_reference.py`` there) with
the differences. The two runs start from the same cloud but are different chaotic
trajectories (another wall-contact stiffness, another servo), so the agreement is
statistical: a few degrees on phi, a few per cent on porosity.
Writes ``results/yade_triaxial/path.csv`` (the stress-strain path).

    python examples/yade/triaxial.py                   # a few minutes (40 000 steps of 300 spheres)
    MULTIGRAIN_SMOKE=1 python examples/yade/triaxial.py
"""
import csv
import json
import math
import os
from pathlib import Path

import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.servo import BoxServo, radius_growth_compaction
from dem_core.timestep import StiffnessTimeStep
from dem_core.triaxial import set_friction

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"
ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "tests" / "data" / "yade" / "triaxial"

# --- parameters (SI), those of make_reference.py --------------------------------
YOUNG, POISSON, DENSITY = 5e7, 0.5, 2600.0     # [Pa], ks/kn (YADE's FrictMat poisson), [kg/m^3]
FRICTION_DEG = 30.0                            # during the shear; compaction is frictionless
DAMPING = 0.2                                  # local damping (YADE NewtonIntegrator damping)
PRESSURE = 1e4                                 # confining pressure [Pa], compression positive
RATE = -1.0                                    # axial strain rate [1/s] (inertial number ~1e-3)
RAMP_STRAIN = 0.002                            # the rate rises from 0 over this axial strain
AXIAL_STRAIN = 0.004 if SMOKE else 0.10
RECORD_EVERY = 50 if SMOKE else 100            # steps
OUT = os.path.join("results", "yade_triaxial")


def cloud():
    """The loose cloud: YADE's input file (full run) or a small random one (smoke run)."""
    if SMOKE:
        n, r0, fuzz = 60, 1e-3, 0.3
        side = (n * 4 / 3 * math.pi * r0 ** 3 * (1 + fuzz ** 2) / 0.3) ** (1 / 3)
        c, r = random_cloud((0, 0, 0), (side,) * 3, n=n, radius_range=(0.7e-3, 1.3e-3), seed=13)
        return c, r, np.zeros(3), np.full(3, side)
    path = REFERENCE / "cloud_N300.txt"
    box = [line for line in open(path) if line.startswith("# box")][0]
    b = np.array([float(x) for x in box.split("=")[1].split()])
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], b[:3], b[3:]


def dilatancy_angle(ea, ev, window=0.02):
    """Largest dilatancy angle [deg], sin(psi) = -D / (2 - D), D = d ev / d ea fitted over
    ``window`` of axial strain (None if the path is shorter)."""
    out = []
    for k in range(len(ea)):
        sel = (ea >= ea[k]) & (ea <= ea[k] + window)
        if sel.sum() >= 3 and np.ptp(ea[sel]) > 0.5 * window:
            d = np.polyfit(ea[sel], ev[sel], 1)[0]
            out.append(math.degrees(math.asin(min(1.0, max(-1.0, -d / (2.0 - d))))))
    return max(out) if out else None


def main():
    if SMOKE:
        print(f"smoke run (MULTIGRAIN_SMOKE=1): 60 spheres, {100 * AXIAL_STRAIN:g} % axial strain")
    centers, radii, lo, hi = cloud()
    scene = Scene(gravity=(0, 0, 0), damping=DAMPING)
    scene.add_spheres(centers, radii, Material(YOUNG, POISSON, DENSITY, 0.0, name="grains"))
    scene.add_box(lo, hi, Material(YOUNG, POISSON, DENSITY, 0.0, name="walls"))
    scene.time_stepper = StiffnessTimeStep(safety=0.8, interval=100)

    # 1. internal compaction: radius growth, walls fixed
    comp = radius_growth_compaction(scene, PRESSURE, max_multiplier=1 + 5 * 2e4 / YOUNG,
                                    final_max_multiplier=1 + 2e3 / YOUNG, tolerance=0.01,
                                    max_steps=200_000)
    print(f"compaction: {comp['steps']} steps, mean wall pressure {comp['mean_pressure']:.1f} Pa, "
          f"porosity {comp['porosity']:.4f}, radius factor {comp['radius_factor']:.4f}, "
          f"dt {scene.dt:.3g} s (P-wave estimate {scene._law_critical_dt():.3g} s)")

    # 2. friction for the shear; 3. strain-controlled y, stress-controlled x and z
    set_friction(scene, math.tan(math.radians(FRICTION_DEG)))
    servo = BoxServo(scene, gain=0.75, integral_gain=0.02)
    servo.set_mask(5, [PRESSURE, RATE, PRESSURE])
    servo.set_rate_ramp("y", strain=RAMP_STRAIN)
    path = {k: [] for k in ("step", "axial_strain", "volumetric_strain", "sigma1", "sigma3", "q", "p")}
    steps = 0
    while True:
        p = servo.mean_pressure()                     # means over the record interval
        s1, s3 = float(p[1]), 0.5 * float(p[0] + p[2])
        path["step"].append(steps)
        path["axial_strain"].append(float(-servo.strain()[1]))
        path["volumetric_strain"].append(float(-servo.volumetric_strain()))
        path["sigma1"].append(s1)
        path["sigma3"].append(s3)
        path["q"].append(s1 - s3)
        path["p"].append((s1 + 2 * s3) / 3)
        if path["axial_strain"][-1] >= AXIAL_STRAIN:
            break
        servo.step(RECORD_EVERY)
        steps += RECORD_EVERY
    q = np.array(path["q"])
    k = int(np.argmax(q))
    s1p, s3p = path["sigma1"][k], path["sigma3"][k]
    phi = math.degrees(math.asin((s1p - s3p) / (s1p + s3p)))
    ea, ev = np.array(path["axial_strain"]), np.array(path["volumetric_strain"])
    psi = dilatancy_angle(ea, ev)
    lateral = np.array(path["sigma3"][len(path["sigma3"]) // 2:])
    print(f"shear: {steps} steps to axial strain {100 * ea[-1]:.2f} %, lateral pressure held within "
          f"{100 * np.abs(lateral / PRESSURE - 1).max():.2f} % over the second half")
    print(f"peak: q = {q[k]:.1f} Pa at axial strain {100 * ea[k]:.2f} %, p = {path['p'][k]:.1f} Pa, "
          f"peak friction angle {phi:.1f} deg"
          + (f", largest dilatancy angle {psi:.1f} deg" if psi is not None else ""))
    assert all(math.isfinite(x) for x in q)

    os.makedirs(OUT, exist_ok=True)
    from coupling.io import atomic_write
    target = os.path.join(OUT, "path.csv")
    with atomic_write(target) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(list(path))
            w.writerows(np.column_stack([path[c] for c in path]).tolist())
    print(f"wrote {target}")

    if SMOKE:
        print("smoke run: comparison with YADE skipped (60 spheres, 0.4 % strain: no peak yet)")
        return
    ref_file = REFERENCE / "results.json"
    if not ref_file.exists():
        print(f"no YADE reference at {ref_file}: run make_reference.py there with yade")
        return
    ref = json.loads(ref_file.read_text())
    rows = [("porosity after compaction", comp["porosity"], ref["compaction"]["porosity"]),
            ("peak friction angle [deg]", phi, ref["peak"]["friction_angle_deg"]),
            ("axial strain at peak [%]", 100 * ea[k], 100 * ref["peak"]["axial_strain"]),
            ("peak q [Pa]", q[k], ref["peak"]["q"])]
    print(f"{'':28s} {'multigrain':>11s} {'YADE':>11s} {'difference':>11s}")
    for name, ours, yade in rows:
        print(f"{name:28s} {ours:11.4g} {yade:11.4g} {ours - yade:+11.3g}")


if __name__ == "__main__":
    main()
