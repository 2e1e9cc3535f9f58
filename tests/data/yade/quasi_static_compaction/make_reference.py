# YADE reference numbers for the quasi-static (incompressible) FlowEngine with the
# pore-volume-rate source (YADE-parity tests of multigrain).
# Run from this folder with:  yade -j1 -n -x make_reference.py
# Our own driver: the 300-sphere packing of ../permeability_walls, six zero-thickness
# walls, spheres not dynamic with an imposed affine velocity v_y = -V (y - ymin) / H and
# the ymax wall moving at -V (a uniform compaction), drained at ymax (p = 0), the other
# faces impermeable; fluidBulkModulus = 0 (YADE's default). Two FlowEngine steps (the
# first builds the triangulation and the volumes, the second sees their rate); then the
# pressures at points on the centre line, averageSlicePressure at the same heights and
# the boundary fluxes. A permeability run along y (1 Pa over the box, same settings)
# gives YADE's own k for the Darcy scale mu V H / (2 k). Writes results.json.
import os, json
import numpy as np
from yade import utils

HERE = os.getcwd()
MU = 1.0e-3        # viscosity [Pa s]
V = 1.0e-4         # speed of the ymax wall [m/s]
DT = 1.0e-5        # time step [s]
HEIGHTS = [0.05, 0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95]   # y / H of the probes

def read_packing(fn):
    box = None
    for line in open(fn):
        if line.startswith('# box'):
            box = [float(v) for v in line.split('=')[1].split()]
    return np.loadtxt(fn), box

def build(spheres, box, velocity):
    O.reset()
    walls = utils.aabbWalls([Vector3(*box[:3]), Vector3(*box[3:])], thickness=0)   # ids 0..5
    O.bodies.append(walls)
    H = box[4] - box[1]
    for x, y, z, r in spheres:
        b = utils.sphere((x, y, z), r, fixed=True)
        if velocity:
            b.state.vel = Vector3(0, -V * (y - box[1]) / H, 0)
        O.bodies.append(b)
    if velocity:
        O.bodies[3].state.vel = Vector3(0, -V, 0)

spheres, box = read_packing(os.path.join(HERE, '..', 'permeability_walls', 'packing_N300.txt'))
L = [box[3] - box[0], box[4] - box[1], box[5] - box[2]]
common = dict(viscosity=MU, slipBoundary=True, boundaryUseMaxMin=[False] * 6, useSolver=3,
              permeabilityFactor=1.0, fluidBulkModulus=0.0, meshUpdateInterval=1000000)

# permeability along y
build(spheres, box, False)
fl = FlowEngine(label='flow', bndCondIsPressure=[False, False, True, True, False, False],
                bndCondValue=[0, 0, 1.0, 0, 0, 0], **common)
O.engines = [ForceResetter(), fl]
O.dt = DT
O.run(1, True)
Q = 0.5 * (abs(fl.getBoundaryFlux(2)) + abs(fl.getBoundaryFlux(3)))
k = Q * MU * L[1] / (L[0] * L[2] * 1.0)

# uniform compaction, drained at ymax
build(spheres, box, True)
fl = FlowEngine(label='flow', bndCondIsPressure=[False, False, False, True, False, False],
                bndCondValue=[0, 0, 0, 0, 0, 0], **common)
O.engines = [ForceResetter(), fl, NewtonIntegrator(damping=0)]
O.dt = DT
O.run(2, True)
ymin = O.bodies[2].state.pos[1]
ymax = O.bodies[3].state.pos[1]
H = ymax - ymin
x0, z0 = box[0] + 0.5 * L[0], box[2] + 0.5 * L[2]
points = [(x0, ymin + h * H, z0) for h in HEIGHTS]
out = {
    'yade_version': version, 'packing': '../permeability_walls/packing_N300.txt',
    'viscosity_Pa_s': MU, 'wall_speed_m_s': V, 'dt_s': DT, 'steps': 2,
    'settings': dict(common, boundaryUseMaxMin=[False] * 6, drained='ymax (id 3), p = 0',
                     compaction_axis='y'),
    'permeability_y_m2': k,
    'box_after': [O.bodies[i].state.pos[i // 2] for i in range(6)],
    'height_after_m': H,
    'darcy_scale_Pa': MU * V * H / (2 * k),
    'probe_heights_over_H': HEIGHTS,
    'probe_points_m': points,
    'getPorePressure_Pa': [fl.getPorePressure(p) for p in points],
    'averageSlicePressure_Pa': [fl.averageSlicePressure(ymin + h * H) for h in HEIGHTS],
    'flux_per_wall_id_0to5': [fl.getBoundaryFlux(i) for i in range(6)],
    'box_volume_rate_m3_s': -V * L[0] * L[2],
}
with open(os.path.join(HERE, 'results.json'), 'w') as f:
    json.dump(out, f, indent=1)
print('RESULT k', k, 'scale', out['darcy_scale_Pa'])
print('RESULT p', out['getPorePressure_Pa'])
print('RESULT slice', out['averageSlicePressure_Pa'])
print('RESULT flux', out['flux_per_wall_id_0to5'], out['box_volume_rate_m3_s'])
print('WROTE results.json')
