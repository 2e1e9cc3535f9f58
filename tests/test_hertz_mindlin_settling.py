r"""A Hertz–Mindlin bed with dashpots comes to rest at the law's default time step.

A damped, passive system cannot gain energy: with gravity, contacts, friction
and the Tsuji dashpots of :mod:`dem_core.laws.hertz_mindlin`, the energy balance
``total = kinetic + gravitational + elastic + dissipated`` of
:meth:`dem_core.Scene.energy` stays at its initial value (the potential energy
of the cloud) and the bed settles (Cundall & Strack 1979; unbalanced force
ratio of YADE).

Why it needs care: the tangential dashpot :math:`c_t = \gamma\sqrt{m^* S_t}` acts,
while a contact sticks, on the spin of the spheres, whose inertia is small
(:math:`r^2/I = 5/(2m)`). Summed over the contacts of a sphere, an explicit
dashpot on predicted velocities is stable only for :math:`dt\sum_c c_t r^2/I < 1`,
on the mid-step velocities :math:`v(t - dt/2)` for :math:`< 2`; the Rayleigh step does
not contain this bound (:math:`c_t \propto \delta^{1/4}`: soft beds with overlaps of
about 1 % of the radius are the worst). In this bed (E = 1 MPa) the sum reaches
1.07 at a quarter of the Rayleigh step (the default): with predicted velocities
the spheres chatter with a period of two steps, the unbalanced force stays near
0.4-0.7 and the energy total grows by about 80 % in 3 000 steps. The tangential
dashpots therefore see :math:`v(t - dt/2)`
(:func:`dem_core.kernels.forces.predicted_velocity`).

References
----------
.. [1] Tsuji, Tanaka, Ishida (1992), Powder Technol. 71:239.
.. [2] Cundall, P. A., Strack, O. D. L. (1979). Géotechnique 29(1), 47–65.
"""
import numpy as np

from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.preparation import kinetic_energy

LO = np.zeros(3)
HI = np.array([0.01, 0.01, 0.03])          # [m]


def _bed():
    """About 200 spheres of radius 0.8-1.2 mm, E = 1 MPa, e = 0.5, mu = 0.3, no local damping."""
    beads = Material(1e6, 0.25, 2500.0, 0.3, law="hertz_mindlin", restitution=0.5, name="beads")
    walls = Material(1e6, 0.25, 2500.0, 0.0, law="hertz_mindlin", restitution=0.5, name="walls")
    centers, radii = random_cloud(LO, HI, porosity=0.7, radius_range=(0.8e-3, 1.2e-3), seed=1)
    scene = Scene(gravity=(0.0, 0.0, -9.81), damping=0.0, track_energy=True)
    scene.add_spheres(centers, radii, beads)
    scene.add_box(LO, HI, walls)
    return scene


def test_hertz_dashpot_bed_settles_without_energy_gain():
    """Energy total constant to 5 % and the bed at rest after 8 000 default steps.

    Tolerances: the balance closes to about 1 % at 0.1 of the Rayleigh step
    (:meth:`Scene.energy`); 5 % leaves room for the coarser default step (the
    chatter gives +80 %). The bed settles in about 3 000 steps (unbalanced force
    8e-3, kinetic ratio 1.4e-5, measured); 8 000 steps and the threshold 0.02 of
    ``examples/batch/settling.py`` leave a margin.
    """
    scene = _bed()
    scene.run(1, progress=False)
    total0 = scene.energy()["total"]
    scene.run(7_999, progress=False)
    total = scene.energy()["total"]
    ps = scene.particles
    kappa = kinetic_energy(scene) / (ps.mass.sum() * 9.81 * 2.0 * ps.radius.mean())
    assert abs(total - total0) < 0.05 * abs(total0), (total0, total)
    assert scene.unbalanced_force() < 0.02
    assert kappa < 1e-4
