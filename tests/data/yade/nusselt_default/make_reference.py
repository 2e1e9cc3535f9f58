# YADE reference numbers for ThermalEngine's default Nusselt number (uniformReynolds = -1),
# YADE-parity tests of multigrain. Run from this folder with:  yade -j1 -n -x make_reference.py
# Our own driver. The scene of ../particle_fluid_exchange/make_reference.py (packing
# ../permeability_walls/packing_N100.txt, fluid at rest, particles 400 K, fluid 300 K, one step),
# run with uniformReynolds = -1 (Re from the flow field) and 0. Prints and stores utils.porosity()
# (YADE's porosity of the scene's bounding box) and the ratio of the total exchange sum(hA)
# of the two runs. Writes results.json.
import os, json
import numpy as np
from yade import utils

HERE = os.getcwd()
PACK = os.path.join(HERE, '..', 'permeability_walls', 'packing_N100.txt')
MU, RHO_F, CP_F, K_F = 1.0e-3, 1000.0, 4181.3, 0.58
RHO_S, CP_S, K_S = 2600.0, 710.0, 2.0
TP0, TF0, DT = 400.0, 300.0, 1.0e-3
d = np.loadtxt(PACK)
box = [float(v) for v in [l for l in open(PACK) if l.startswith('# box')][0].split('=')[1].split()]

def run(re):
    O.reset()
    O.materials.append(FrictMat(young=1e7, poisson=0.5, frictionAngle=0, density=RHO_S, label='grains'))
    O.bodies.append(utils.aabbWalls([Vector3(*box[:3]), Vector3(*box[3:])], thickness=0))
    ids = [O.bodies.append(utils.sphere((x, y, z), r, material='grains')) for x, y, z, r in d]
    for i in ids:
        O.bodies[i].dynamic = False
    O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
                 InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                                 [Ip2_FrictMat_FrictMat_FrictPhys()], [Law2_ScGeom_FrictPhys_CundallStrack()]),
                 FlowEngine(dead=1, label='flow'), ThermalEngine(dead=1, label='thermal'), NewtonIntegrator(damping=0.2)]
    flow.dead = 0
    flow.viscosity = MU; flow.fluidRho = RHO_F; flow.fluidCp = CP_F
    flow.bndCondIsPressure = [False, False, True, True, False, False]; flow.bndCondValue = [0] * 6
    flow.boundaryUseMaxMin = [False] * 6
    flow.thermalEngine = True; flow.tZero = TF0
    th = thermal
    th.dead = 0
    th.conduction = True; th.ignoreFictiousConduction = True
    th.fluidConduction = False; th.advection = True
    th.thermoMech = False; th.fluidThermoMech = False; th.solidThermoMech = False
    th.particleT0 = TP0; th.particleDensity = RHO_S; th.particleCp = CP_S; th.particleK = K_S; th.fluidK = K_F
    th.tsSafetyFactor = 0; th.uniformReynolds = re
    flow.updateTriangulation = True
    O.dt = DT; O.dynDt = False
    flow.emulateAction()
    porosity_alt = utils.porosity()
    O.run(1, True)
    T = np.array([O.bodies[i].state.temp for i in ids])
    m = np.array([O.bodies[i].state.mass for i in ids])
    return m * CP_S * (TP0 - T) / (DT * (TP0 - TF0)), porosity_alt

h_default, phi_alt = run(-1.0)
h_zero, _ = run(0.0)
out = {'yade_version': version, 'packing': '../permeability_walls/packing_N100.txt',
       'utils_porosity': phi_alt,
       'sum_hA_default_W_per_K': float(h_default.sum()), 'sum_hA_Re0_W_per_K': float(h_zero.sum()),
       'sum_hA_ratio_default_to_Re0': float(h_default.sum() / h_zero.sum()),
       'per_particle_ratio_min_max': [float((h_default / h_zero).min()), float((h_default / h_zero).max())]}
print(out)
with open(os.path.join(HERE, 'results.json'), 'w') as f:
    json.dump(out, f, indent=1)
print('WROTE results.json')
