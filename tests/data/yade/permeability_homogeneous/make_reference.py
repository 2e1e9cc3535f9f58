# YADE reference numbers for the homogeneous-conductivity mode of FlowEngine
# (negative permeabilityFactor), multigrain YADE-parity tests.
# Run from this folder with:  yade -j1 -n -x make_reference.py
# Our own driver: reads ../permeability_walls/packing_N*.txt (x y z r, '# box' header),
# builds six zero-thickness walls on the box and fixed spheres, runs one FlowEngine
# step with a pressure drop along y, writes results.json and throats_N100.csv.
import os, json
import numpy as np
from yade import utils

HERE = os.getcwd()
PACKINGS = os.path.join(HERE, '..', 'permeability_walls')
MU = 1.0e-3            # viscosity [Pa s] (the homogeneous mode should not depend on it)
FACTOR = -1.0e-6       # permeabilityFactor: conductivity -FACTOR [m^2/(Pa s)]
P_IN, P_OUT = 1.0, 0.0

def read_packing(fn):
    box = None
    for line in open(fn):
        if line.startswith('# box'):
            box = [float(v) for v in line.split('=')[1].split()]
    return np.loadtxt(fn), box

def run(spheres, box, clamp):
    O.reset()
    O.bodies.append(utils.aabbWalls([Vector3(*box[:3]), Vector3(*box[3:])], thickness=0))
    for x, y, z, r in spheres:
        O.bodies.append(utils.sphere((x, y, z), r, fixed=True))
    fl = FlowEngine(label='flow', viscosity=MU, boundaryUseMaxMin=[False] * 6,
                    bndCondIsPressure=[False, False, True, True, False, False],
                    bndCondValue=[0, 0, P_IN, P_OUT, 0, 0], useSolver=3,
                    permeabilityFactor=FACTOR, clampKValues=clamp)
    O.engines = [ForceResetter(), fl]
    O.dt = 1e-6
    O.run(1, True)
    return fl

def throats(fl):
    n = fl.nCells()
    verts = [list(fl.getVertices(c)) for c in range(n)]
    rows = []
    for c in range(n):
        vc = verts[c]
        for nb in fl.getNeighbors(c):
            if nb <= c:
                continue
            j = [i for i in range(4) if vc[i] not in set(verts[nb])][0]
            facet = [vc[i] for i in range(4) if i != j]
            rows.append((c, nb, facet, sum(1 for v in facet if v < 6), fl.getConductivity(c, j)))
    return rows

out = {'yade_version': version, 'viscosity_Pa_s': MU, 'permeabilityFactor': FACTOR,
       'p_ymin_Pa': P_IN, 'p_ymax_Pa': P_OUT, 'flow_axis': 'y', 'packings': {}}
for tag in ('N100', 'N300'):
    spheres, box = read_packing(os.path.join(PACKINGS, 'packing_%s.txt' % tag))
    entry = {'file': '../permeability_walls/packing_%s.txt' % tag, 'runs': {}}
    for name, clamp in (('clamp', True), ('noclamp', False)):
        fl = run(spheres, box, clamp)
        q = [fl.getBoundaryFlux(i) for i in range(6)]
        Q = 0.5 * (abs(q[2]) + abs(q[3]))
        L, A = box[4] - box[1], (box[3] - box[0]) * (box[5] - box[2])
        rows = throats(fl)
        ks = np.array([r[4] for r in rows])
        entry['runs'][name] = {'Q_in_ymin': q[2], 'Q_out_ymax': q[3], 'Q_mean_abs': Q,
                               'K_wallbox_m2': Q * MU * L / (A * (P_IN - P_OUT)),
                               'conductivity_times_viscosity_m2': -FACTOR * MU,
                               'n_throats_finite': len(rows), 'k_min': float(ks.min()),
                               'k_max': float(ks.max()), 'k_mean': float(ks.mean())}
        print('RESULT', tag, name, entry['runs'][name])
        if tag == 'N100' and name == 'noclamp':
            with open(os.path.join(HERE, 'throats_N100.csv'), 'w') as f:
                f.write('# YADE %s FlowEngine, packing_N100.txt, wall box, permeabilityFactor %g, clampKValues=False; '
                        'k = getConductivity [m^3/(Pa s)]\n' % (version, FACTOR))
                f.write('# facet vertex ids: 0..5 = walls xmin xmax ymin ymax zmin zmax, 6.. = spheres in file order\n')
                f.write('cell1,cell2,v0,v1,v2,n_wall_vertices,k\n')
                for c, nb, facet, nw, k in rows:
                    f.write('%d,%d,%d,%d,%d,%d,%.17g\n' % (c, nb, facet[0], facet[1], facet[2], nw, k))
    out['packings'][tag] = entry
with open(os.path.join(HERE, 'results.json'), 'w') as f:
    json.dump(out, f, indent=1)
print('done')
