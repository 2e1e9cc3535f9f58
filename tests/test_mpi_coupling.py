"""The coupling manager with a distributed DEM scene under mpiexec: DEM + transient PFV.

Every rank runs the same script: the distributed scene is a participant as the serial
scene is (``step``, ``max_dt``, ``exchange``), its exchange reads gather the serial
arrays (positions, velocities, the box) and its writes scatter the fluid forces, and
every rank runs the same serial :class:`flow.FlowParticipant` on the gathered arrays.
Tolerance: none. With one Numba thread per rank the distributed DEM is bit for bit the
serial one and the flow solver sees the same arrays, so after ten coupling windows
(twenty DEM steps, transient Darcy flow driven by a 100 Pa drop along z) the positions
and the pore pressures of the 2-rank run must equal the serial run's exactly.
"""
from __future__ import annotations

import numpy as np

from mpi_run import needs_mpi, run_mpi

SCRIPT = r'''
import sys
import warnings

import numpy as np

from coupling import CouplingManager
from dem_core import Material, Scene
from dem_core.packing import random_cloud
from dem_core.parallel import distribute
from dem_core.parallel._mpi import world
from flow import FlowParticipant
from multigrain import presets

warnings.simplefilter("ignore")          # the loose cloud is outside the PFV model's porosity range
m = Material(young=1e7, poisson=0.25, density=2500, friction=0.4)
lo, hi = np.zeros(3), np.full(3, 0.01)
c, r = random_cloud(lo, hi, n=300, radius_range=(0.45e-3, 0.55e-3), seed=3)
s = Scene(gravity=(0, 0, -9.81), damping=0.3)
s.add_box(lo, hi, m)
s.add_spheres(c, r, m)
s.dt = 0.5 * s.critical_dt()
s.run(600)
d = distribute(s)
comm = world()
x, radius = (d.gather("position"), d.gather("radius")) if comm.size > 1 else (s.particles.position, s.particles.radius)
flow = FlowParticipant(x, radius, lo, hi, viscosity=1e-3, bulk_modulus=1e7, displacement_tolerance=0.3e-3)
flow.set_face_pressure("z_hi", 0.0)
flow.set_face_pressure("z_lo", 100.0)
manager = CouplingManager([d, flow], presets.dem_flow(d, flow, radius=False), window=2 * s.dt,
                          scheme="serial", substeps={"dem": 2})
manager.run(n_windows=10, progress=False)
if comm.size > 1:                        # gather is collective: every rank calls it
    x, force = d.gather("position"), d.gather("external_force")
else:
    x, force = s.particles.position, s.particles.external_force
if comm.rank == 0:
    np.savez(sys.argv[1], position=x, pressure=flow.pressure, fluid_force=force)
'''


@needs_mpi
def test_manager_with_a_distributed_scene_matches_the_serial_coupling(tmp_path):
    """Serial run and 2-rank run of the same DEM + transient PFV coupling: identical."""
    script = SCRIPT.replace("sys.argv[1]", "OUT")
    out = {n: tmp_path / f"run_{n}.npz" for n in (1, 2)}
    for n, path in out.items():
        run_mpi(script.replace("OUT", repr(str(path))), n)
    one, two = np.load(out[1]), np.load(out[2])
    assert np.abs(one["pressure"]).max() > 1.0                 # the flow is driven
    assert np.abs(one["fluid_force"]).max() > 0.0              # and pushes the spheres
    for name in ("position", "pressure", "fluid_force"):
        np.testing.assert_array_equal(two[name], one[name], err_msg=name)
