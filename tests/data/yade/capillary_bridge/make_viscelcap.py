# YADE reference: capillary force of Law2_ScGeom_ViscElCapPhys_Basic (ViscElCap models).
# Run from this folder:  yade -j1 -n -x make_viscelcap.py      -> viscelcap.csv, viscelcap.json
# Written for the multigrain project (our own driver, not YADE code).
#
# Two fixed bodies (sphere-sphere, or sphere and an infinite wall) are put in contact
# (penetration depth >= 0, which creates the liquid bridge), then the second body is
# moved to each separation s of a grid (increasing) and one step is run; the force is
# |phys.normalForce| of the interaction (the bridge force; the viscous capillary damping
# dcap = 0). phys.sCrit is the rupture distance YADE uses; the grid goes a little past it
# and a missing interaction (bridge broken) is recorded as force 0, exists 0.
import os, json, math

HERE = os.getcwd()
GAMMA = 0.0728          # surface tension [N/m]
R1 = 1.0e-3             # smaller radius [m]
TYPES = ["Willett_numeric", "Willett_analytic", "Rabinovich", "Lambert", "Weigert", "Soulie"]
THETAS_DEG = [0.0, 30.0]
VSTARS = [1e-3, 1e-2, 5e-2]            # V / R1^3
CASES = [("sphere_sphere", 1.0), ("sphere_sphere", 0.5), ("sphere_sphere", 1e-4), ("sphere_wall", 0.0)]  # (geometry, R1/R2)
FRACS = [1e-6, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 1.01]


def run_case(ctype, theta_deg, vstar, geom, ratio):
    O.reset()
    vb = vstar * R1**3
    mat = O.materials.append(ViscElCapMat(frictionAngle=0.0, density=2600, Vb=vb, gamma=GAMMA, theta=theta_deg,
                                          Capillar=True, CapillarType=ctype, tc=1e-4, en=0.7, et=0.7, dcap=0.0))
    b1 = O.bodies.append(sphere(center=(0, 0, 0), radius=R1, material=mat, fixed=True))
    if geom == "sphere_sphere":
        R2 = R1 / ratio
        z0 = R1 + R2
        b2 = O.bodies.append(sphere(center=(0, 0, z0), radius=R2, material=mat, fixed=True))
        R_yade = 2 * R1 * R2 / (R1 + R2)
    else:
        R2 = float("inf")
        z0 = R1
        b2 = O.bodies.append(wall((0, 0, z0), axis=2, sense=-1, material=mat))
        O.bodies[b2].state.blockedDOFs = "xyzXYZ"
        R_yade = R1
    O.engines = [ForceResetter(),
                 InsertionSortCollider([Bo1_Sphere_Aabb(aabbEnlargeFactor=2.0), Bo1_Wall_Aabb()], verletDist=0.0),
                 InteractionLoop([Ig2_Sphere_Sphere_ScGeom(interactionDetectionFactor=2.0), Ig2_Wall_Sphere_ScGeom()],
                                 [Ip2_ViscElCapMat_ViscElCapMat_ViscElCapPhys()],
                                 [Law2_ScGeom_ViscElCapPhys_Basic()]),
                 NewtonIntegrator(damping=0, gravity=(0, 0, 0))]
    O.dt = 1e-9
    O.bodies[b2].state.pos = (0, 0, z0 - 1e-9 * R1)   # touching: bridge created
    O.step()
    i = O.interactions[b1, b2]
    scrit = i.phys.sCrit
    rows = []
    for f in FRACS:
        s = f * scrit
        O.bodies[b2].state.pos = (0, 0, z0 + s)
        O.step()
        try:
            ii = O.interactions[b1, b2]
            ok = ii.isReal
            F = ii.phys.normalForce.norm() if ok else 0.0
        except IndexError:
            ok, F = False, 0.0
        rows.append(dict(model=ctype, geometry=geom, ratio=ratio, theta_deg=theta_deg, theta_rad=math.radians(theta_deg),
                         R1=R1, R2=R2, R_yade=R_yade, gamma=GAMMA, volume=vb, volume_star=vstar,
                         separation=s, separation_star=s / R1, force=F, force_star=F / (GAMMA * R1),
                         exists=int(ok), s_crit=scrit, s_crit_star=scrit / R1))
    return rows


allrows = []
for ctype in TYPES:
    for th in THETAS_DEG:
        for vs in VSTARS:
            for geom, ratio in CASES:
                allrows.extend(run_case(ctype, th, vs, geom, ratio))

cols = ["model", "geometry", "ratio", "theta_deg", "volume_star", "separation_star", "force_star", "exists",
        "s_crit_star", "R_yade_star"]
for r in allrows:
    r["R_yade_star"] = r["R_yade"] / R1
with open(os.path.join(HERE, "viscelcap.csv"), "w") as f:
    f.write("# YADE %s Law2_ScGeom_ViscElCapPhys_Basic; R1 = %g m, gamma = %g N/m; *_star scaled by R1 (lengths), R1^3 (volume), gamma*R1 (force)\n" % (version, R1, GAMMA))
    f.write(",".join(cols) + "\n")
    for r in allrows:
        f.write(",".join(("%.12g" % r[c]) if isinstance(r[c], float) else str(r[c]) for c in cols) + "\n")
print("VISCELCAP rows", len(allrows), "version", version)
