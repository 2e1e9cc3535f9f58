# Drained triaxial compression in YADE, for comparison with examples/yade/triaxial.py.
# Run from this folder:  yade -j1 -n -x make_reference.py
# Written for the multigrain project (our own driver, not YADE code).
# Input: cloud_N300.txt (a loose random cloud made by multigrain's random_cloud, the
# same file the example reads). Stages: radius growth with the walls fixed
# (TriaxialStressController internalCompaction, frictionless) to 1e4 Pa; then friction
# 30 deg, walls servoed: x and z at 1e4 Pa (stressMask=5), y compressed at the strain
# rate RATE, to 10 % axial strain. Output: results.json (compaction state, peak state,
# the path every 100 iterations).
import json, math, os
from yade import utils

HERE = os.getcwd()
YOUNG, POISSON, DENSITY = 5.0e7, 0.5, 2600.0
FRICTION_DEG = 30.0
DAMPING = 0.2
P = 1.0e4
RATE = -1.0            # axial (y) strain rate [1/s]: inertial number ~1e-3 for 2 mm grains at 1e4 Pa
EA_END = 0.10

rows = [l.split() for l in open(os.path.join(HERE, 'cloud_N300.txt')) if not l.startswith('#')]
box = [l for l in open(os.path.join(HERE, 'cloud_N300.txt')) if l.startswith('# box')][0]
b = [float(x) for x in box.split('=')[1].split()]
O.materials.append(FrictMat(young=YOUNG, poisson=POISSON, frictionAngle=0.0, density=DENSITY, label='grains'))
O.materials.append(FrictMat(young=YOUNG, poisson=POISSON, frictionAngle=0.0, density=0.0, label='walls'))
O.bodies.append(utils.aabbWalls([Vector3(b[0], b[1], b[2]), Vector3(b[3], b[4], b[5])], thickness=0, material='walls'))
for r in rows:
    O.bodies.append(utils.sphere(Vector3(float(r[0]), float(r[1]), float(r[2])), float(r[3]), material='grains'))

triax = TriaxialStressController(internalCompaction=True, stressMask=7, thickness=0,
                                 maxMultiplier=1.0 + 5 * 2e4 / YOUNG, finalMaxMultiplier=1.0 + 2e3 / YOUNG,
                                 goal1=-P, goal2=-P, goal3=-P, label='triax')
O.engines = [ForceResetter(),
             InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                             [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
             GlobalStiffnessTimeStepper(active=1, timeStepUpdateInterval=100, timestepSafetyCoefficient=0.8),
             triax,
             NewtonIntegrator(damping=DAMPING)]
for it in range(400):
    O.run(500, True)
    if utils.unbalancedForce() < 0.01 and abs(triax.meanStress + P) / P < 0.01:
        break
compaction = dict(iterations=O.iter, porosity=triax.porosity, mean_stress=-triax.meanStress,
                  unbalanced=utils.unbalancedForce(), dt=O.dt)
print('COMPACTION', compaction)

triax.internalCompaction = False
utils.setContactFriction(math.radians(FRICTION_DEG))
O.materials[0].frictionAngle = math.radians(FRICTION_DEG)
triax.stressMask = 5
triax.goal1 = -P
triax.goal3 = -P
triax.goal2 = RATE
triax.height0, triax.width0, triax.depth0 = triax.height, triax.width, triax.depth
path = {k: [] for k in ('iteration', 'time', 'axial_strain', 'volumetric_strain', 'sigma1', 'sigma3', 'q', 'p', 'porosity')}
t0 = O.time
v0 = triax.width * triax.height * triax.depth
h0 = triax.height


def record():
    s1 = -0.5 * (triax.stress(2)[1] + triax.stress(3)[1])
    s3 = -0.25 * (triax.stress(0)[0] + triax.stress(1)[0] + triax.stress(4)[2] + triax.stress(5)[2])
    path['iteration'].append(O.iter)
    path['time'].append(O.time - t0)
    path['axial_strain'].append(1.0 - triax.height / h0)
    path['volumetric_strain'].append(1.0 - triax.width * triax.height * triax.depth / v0)
    path['sigma1'].append(s1)
    path['sigma3'].append(s3)
    path['q'].append(s1 - s3)
    path['p'].append((s1 + 2 * s3) / 3)
    path['porosity'].append(triax.porosity)


record()
while path['axial_strain'][-1] < EA_END:
    O.run(100, True)
    record()
k = max(range(len(path['q'])), key=lambda i: path['q'][i])
s1, s3 = path['sigma1'][k], path['sigma3'][k]
peak = dict(q=path['q'][k], p=path['p'][k], axial_strain=path['axial_strain'][k],
            friction_angle_deg=math.degrees(math.asin((s1 - s3) / (s1 + s3))))
out = dict(yade_version=version, settings=dict(young=YOUNG, poisson=POISSON, density=DENSITY,
                                               friction_deg=FRICTION_DEG, damping=DAMPING, pressure=P,
                                               rate=RATE, axial_strain_end=EA_END),
           compaction=compaction, peak=peak, final_porosity=path['porosity'][-1], path=path)
json.dump(out, open(os.path.join(HERE, 'results.json'), 'w'), indent=1)
print('PEAK', peak)
