# Gravity deposition of 400 glass beads in a closed box, in YADE 2023.02a.
# Run: yade -j1 -n -x docs/yade/deposition.py [seed]
import math
import sys

from yade import pack, plot, utils

SEED = int(sys.argv[1]) if len(sys.argv) > 1 else 1
LO, HI = (0, 0, 0), (0.012, 0.012, 0.04)            # box [m]
glass = O.materials.append(FrictMat(young=1e7, poisson=0.25, density=2500,
                                    frictionAngle=math.atan(0.4)))
for axis in range(3):                                 # six infinite walls
    O.bodies.append(utils.wall(LO[axis], axis=axis, sense=1, material=glass))
    O.bodies.append(utils.wall(HI[axis], axis=axis, sense=-1, material=glass))
sp = pack.SpherePack()
sp.makeCloud(LO, HI, rMean=1e-3, rRelFuzz=0.2, num=400, seed=SEED)
sp.toSimulation(material=glass)

O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                    [Ip2_FrictMat_FrictMat_FrictPhys()],
                    [Law2_ScGeom_FrictPhys_CundallStrack()]),
    NewtonIntegrator(damping=0.3, gravity=(0, 0, -9.81)),
    PyRunner(command="record()", iterPeriod=1000),
]
O.dt = 0.5 * PWaveTimeStep()


def record():
    plot.addData(t=O.time, Ek=utils.kineticEnergy(), unbalanced=utils.unbalancedForce())


O.run(int(0.4 / O.dt), True)                          # 0.4 s of settling
plot.saveDataTxt("deposition.txt")
spheres = [b for b in O.bodies if isinstance(b.shape, Sphere)]
top = max(b.state.pos[2] + b.shape.radius for b in spheres)
solid = sum(4 / 3 * math.pi * b.shape.radius ** 3 for b in spheres)
print(f"{len(spheres)} spheres, dt = {O.dt:.3g} s, {O.iter} steps")
print(f"porosity below the top sphere {1 - solid / (HI[0] * HI[1] * top):.3f}")
print(f"mean centre height {sum(b.state.pos[2] for b in spheres) / len(spheres) * 1e3:.2f} mm")
print(f"unbalanced force {utils.unbalancedForce():.3g}, kinetic energy {utils.kineticEnergy():.3g} J")
