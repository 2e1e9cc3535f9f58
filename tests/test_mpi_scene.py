"""The DEM on 1-4 MPI ranks (:mod:`dem_core.parallel.scene`) against the serial run.

Every script builds the same scenes on every rank, runs each serially (the reference,
one Numba thread) and distributed, and compares :meth:`DistributedScene.to_serial_state`
with :meth:`Scene.save_state`. The decomposition keeps, for each owned sphere, the
serial candidate pairs in the serial order and the serial rebuild steps and Verlet
distance, so with one thread per rank the trajectories, contact and rolling history,
bonds, wall forces, clock and rebuild count are equal BIT FOR BIT to the serial run
(and are asserted so); only the energy terms, sums over ranks in another order, are
compared to a relative 1e-12 (round-off of sums of ~1e3 terms). The ranks' sums are
formed in rank order, so every rank holds the same bits.

Scenes (each a few hundred spheres, 100-400 steps; the serial reference runs on rank 0):

- ``linear``: 216 spheres in a box, random velocities, friction 0.4, local damping 0.2,
  energy tracked; 150 steps.
- ``hertz``: the same with Hertz–Mindlin and restitution 0.6 (dashpots), 150 steps,
  energy not tracked (the block fast path).
- ``bonded``: a 4 x 4 x 8 block of bonded spheres (rolling resistance, a blocked sphere,
  a moving wall) pulled apart across a face between two ranks; 300 steps,
  bonds break in tension.
- ``pour``: 300 spheres falling through the ranks' faces into a box over 400 steps and
  ~30 rebuilds (migration, re-partition when imbalanced, shear history carried).
- ``facets``: 200 spheres poured onto a spinning two-triangle plate (a facet mesh) in a box,
  Hertz–Mindlin, energy tracked, the time step from :class:`~dem_core.timestep.StiffnessTimeStep`
  re-evaluated every 10 steps (the global minimum over ranks); 200 steps.
- ``restart``: a scene run 100 steps serially on every rank, then distributed with its
  candidate lists and history, 100 more steps; a callback every 25 steps measures and writes
  through the exchange (external forces; at step 150 radii grown by 1 % and a moving lid).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.parallel import SerialComm
from dem_core.parallel.scene import DistributedScene, distribute
from mpi_run import needs_mpi, run_mpi

SCRIPT = r'''
import json
import sys
import numpy as np
from mpi4py import MPI
from dem_core import BondParameters, Material, Scene
from dem_core.timestep import StiffnessTimeStep
from dem_core.parallel import rcb_partition
from dem_core.parallel.scene import DistributedScene, distribute

comm = MPI.COMM_WORLD


def abort(*error):             # an error on one rank ends every rank (none waits at a collective)
    sys.__excepthook__(*error)
    comm.Abort(1)


sys.excepthook = abort


#: arrays that are sums over ranks (in another order than the serial sums): to a relative 1e-12
SUMS = ("/walls/force", "/facets/force", "/facets/mesh_force", "/facets/mesh_torque")


def mismatches(a, b, path=""):
    """Paths where the state trees differ (bits; energies to a relative 1e-12)."""
    out = []
    if isinstance(a, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        for k in a:
            out += mismatches(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, np.ndarray):
        if a.shape != b.shape or a.dtype != b.dtype:
            out.append(f"{path}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}")
        elif path in SUMS:
            if a.size and np.max(np.abs(a - b)) > 1e-12 * max(np.max(np.abs(b)), 1e-30):
                out.append(f"{path}: max diff {np.max(np.abs(a - b))!r}")
        elif not np.array_equal(a, b, equal_nan=True):
            out.append(f"{path}: max diff {np.nanmax(np.abs(a.astype(float) - b.astype(float)))!r}")
    elif isinstance(a, list):
        if len(a) != len(b):
            out.append(f"{path}: lengths {len(a)} vs {len(b)}")
        else:
            for k, (x, y) in enumerate(zip(a, b)):
                out += mismatches(x, y, f"{path}[{k}]")
    elif path.startswith("/energy"):
        if abs(a - b) > 1e-12 * max(abs(a), abs(b), 1e-30):
            out.append(f"{path}: {a!r} vs {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} vs {b!r}")
    return out


def box(law, track_energy):
    s = Scene(damping=0.2 if law == "linear" else 0.0, track_energy=track_energy)
    extra = {"restitution": 0.6} if law == "hertz_mindlin" else {}
    m = Material(young=5e6, poisson=0.3, density=2500, friction=0.4, law=law, **extra)
    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(*[np.arange(6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = 0.0021 * (g + 0.5) + rng.uniform(-2e-4, 2e-4, g.shape)
    s.add_box((0, 0, 0), (0.0126, 0.0126, 0.03), m)
    s.add_spheres(x, rng.uniform(0.0009, 0.00115, len(x)), m, velocity=rng.normal(0, 0.05, (len(x), 3)))
    return s


def bonded():
    s = Scene(gravity=(0, 0, 0))
    m = Material(young=5e6, poisson=0.3, density=2500, friction=0.4, law="hertz_mindlin", restitution=0.7,
                 rolling_stiffness=0.5, rolling_friction=0.1)
    r = 0.001
    g = np.stack(np.meshgrid(np.arange(4), np.arange(4), np.arange(8), indexing="ij"), -1).reshape(-1, 3)
    x = 2 * r * (g + 0.5) + 0.001
    # torn apart across a face between ranks: the lowest part moves down, the rest up
    part = rcb_partition(x, comm.size).locate(x) if comm.size > 1 else (x[:, 2] > x[:, 2].mean()).astype(int)
    v = np.zeros_like(x)
    v[:, 2] = np.where(part != part[np.argmin(x[:, 2])], 0.05, -0.05)
    v[:, 0] += 0.01 * np.sin(x[:, 2] * 3000)
    walls = s.add_box((0, 0, 0), (0.01, 0.01, 0.02), m)
    s.set_wall_velocity(walls["x_hi"], (-0.01, 0, 0))
    s.add_spheres(x, r, m, velocity=v)
    s.add_bonds(BondParameters(young=5e6, tensile_strength=2e3, shear_strength=4e3), max_gap=1e-6)
    s.block([0], "xyz", velocity=(0, 0, -0.01))
    return s


def pour():
    s = Scene(damping=0.1)
    m = Material(young=5e5, poisson=0.3, density=2500, friction=0.5)
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(np.arange(5), np.arange(5), np.arange(12), indexing="ij"), -1).reshape(-1, 3)
    x = 0.0024 * (g + 0.5) + rng.uniform(-3e-4, 3e-4, g.shape)
    x[:, 2] += 0.004
    s.add_box((0, 0, 0), (0.012, 0.012, 0.036), m)
    v = rng.normal(0, 0.02, (len(x), 3))
    v[:, 2] -= 0.8
    s.add_spheres(x, rng.uniform(0.0008, 0.001, len(x)), m, velocity=v)
    return s


def facets():
    s = Scene(damping=0.05, track_energy=True)
    m = Material(young=5e5, poisson=0.3, density=2500, friction=0.5, law="hertz_mindlin", restitution=0.5)
    rng = np.random.default_rng(5)
    g = np.stack(np.meshgrid(np.arange(5), np.arange(5), np.arange(8), indexing="ij"), -1).reshape(-1, 3)
    x = 0.0024 * (g + 0.5) + rng.uniform(-3e-4, 3e-4, g.shape)
    x[:, 2] += 0.010
    s.add_box((0, 0, 0), (0.012, 0.012, 0.04), m)
    s.add_spheres(x, rng.uniform(0.0008, 0.001, len(x)), m, velocity=(0, 0, -0.5))
    plate = [[0.001, 0.001, 0.004], [0.011, 0.001, 0.008], [0.011, 0.011, 0.008], [0.001, 0.011, 0.004]]
    s.add_facets(plate, [[0, 1, 2], [0, 2, 3]], m, angular_velocity=(0, 0, 20))
    s.time_stepper = StiffnessTimeStep(interval=10)
    return s


def restart_scene():
    s = box("linear", False)
    s.run(100, 0.3 * s.critical_dt(), progress=False)
    return s


def serial_tree(d):
    return d.save_state() if isinstance(d, Scene) else d.to_serial_state()


results = {}
root = comm.rank == 0          # the serial reference runs on rank 0 only
for name, build, steps, frac in (("linear", lambda: box("linear", True), 150, 0.3),
                                 ("hertz", lambda: box("hertz_mindlin", False), 150, 0.2),
                                 ("bonded", bonded, 300, 0.25), ("pour", pour, 400, 0.3),
                                 ("facets", facets, 200, None), ("restart", restart_scene, 100, 0.3)):
    ser = build() if root else None
    d = distribute(build(), comm, rebalance=0.15)
    dt = None if frac is None else frac * d.critical_dt()   # None: the time stepper's
    out = {"distributed": isinstance(d, DistributedScene)}
    pairs0 = d.exchange.read("contact_pairs")
    if root:
        out["pairs0"] = bool(np.array_equal(pairs0, ser.exchange.read("contact_pairs")))
        out["n_pairs0"] = int(pairs0.shape[0])
    if name == "bonded" and out["distributed"]:
        x = d.gather("position")
        owner = d.partition.locate(x)
        bs = d.to_serial_state()["bonds"]
        out["cross_bonds"] = np.flatnonzero(owner[bs["bond_i"]] != owner[bs["bond_j"]]).tolist()
    records = {"ser": [], "dist": []}
    if name == "restart":
        for key, scene in (("ser", ser), ("dist", d)):
            def record(s, key=key):
                records[key].append([s.unbalanced_force(), float(s.walls.force[4, 2]), s.coordination_number(),
                                     s.coordination_number(mechanical=True), s.porosity()])
                f = np.zeros((s.exchange.count("particles"), 3))
                f[::7, 0] = 1e-4 * np.sin(s.step_count)
                s.exchange.write("external_force", f)
                if s.step_count == 150:      # thermal expansion and a moving lid, through the exchange
                    s.exchange.write("radius", 1.01 * s.exchange.read("radius"))
                    v = s.exchange.read("wall_velocity")
                    v[5] = (0.0, 0.0, -0.01)
                    s.exchange.write("wall_velocity", v)
            if scene is not None:
                scene.add_callback(record, every=25)
    if root:
        ser.step(dt)
    d.step(dt)
    if d.track_energy:
        ed = d.energy()
        if root:
            es = ser.energy()
            out["energy1"] = max(abs(es[k] - ed[k]) / max(abs(es[k]), 1e-30) for k in es)
    if root:
        ser.run(steps - 1, dt, progress=False)
    d.run(steps - 1, dt, progress=False)
    tree = serial_tree(d)
    if out["distributed"]:
        st = d.stats
        out["stats"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in st.items()}
        out["owned_total"] = int(comm.allreduce(d.n_owned))
        ids = np.sort(np.concatenate(comm.allgather(d.global_id[d.owned])))
        out["ids_complete"] = bool(np.array_equal(ids, np.arange(d.n)))
    if root:
        out["mismatch"] = mismatches(tree, ser.save_state())
        a, b = np.array(records["ser"]), np.array(records["dist"])
        out["records"] = [len(a), float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-30))) if len(a) else 0.0]
        out["broken"] = np.flatnonzero(ser.bonds.state != 0).tolist()
        out["rebuilds"] = ser.rebuild_count
    results[name] = out
if comm.rank == 0:
    print("RESULT " + json.dumps(results))
'''


@pytest.fixture(scope="module", params=[pytest.param(1, marks=pytest.mark.slow), 2, 3,
                                        pytest.param(4, marks=pytest.mark.slow)])
def mpi_results(request):
    """The results of :data:`SCRIPT` on 1, 2, 3 and 4 ranks (1 and 4: slow; one launch each, ~10-20 s
    on a loaded two-core machine)."""
    out = run_mpi(SCRIPT, request.param, timeout=300)
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("RESULT "))
    return request.param, json.loads(line[len("RESULT "):])


@needs_mpi
def test_runs_on_ranks_equal_the_serial_run_bit_for_bit(mpi_results):
    """Linear and Hertz–Mindlin scenes with friction and walls, a bonded block, a pour, a facet mesh and a
    restart: the whole state tree after 100-400 steps equals the serial one bit for bit
    (energies and the wall, facet and mesh forces, sums over ranks, to a relative 1e-12)."""
    n, results = mpi_results
    for name, out in results.items():
        assert out["distributed"] == (n > 1), name
        assert out["mismatch"] == [], (n, name, out["mismatch"][:5])


@needs_mpi
def test_contacts_and_energy_at_step_zero_equal_the_serial_ones(mpi_results):
    """The touching pairs before the first step are the serial ones (same ids, same order), and
    the energy terms of the first step equal the serial ones to a relative 1e-12 (sums over
    ranks in another order)."""
    n, results = mpi_results
    for name, out in results.items():
        assert out["pairs0"], (n, name)
        assert out["n_pairs0"] > 0 or name in ("pour", "bonded"), (n, name)   # bonded pairs are no candidates
    assert results["linear"]["energy1"] < 1e-12


@needs_mpi
def test_bond_across_ranks_breaks_as_in_the_serial_run(mpi_results):
    """Bonds between spheres on two ranks are computed by both and break at the same step, in the
    same mode, as in the serial run (the bond arrays are part of the compared state tree)."""
    n, results = mpi_results
    out = results["bonded"]
    assert out["broken"], "the bonded block should tear"
    if n > 1:
        assert set(out["broken"]) & set(out["cross_bonds"]), "no bond between two ranks broke"


@needs_mpi
def test_pour_across_faces_loses_no_sphere_and_keeps_history(mpi_results):
    """Spheres falling through the ranks' faces over ~30 rebuilds: every sphere owned by exactly
    one rank, spheres migrated, the partition redone when the counts drifted, and the sliding
    history equal to the serial run's (in the compared tree)."""
    n, results = mpi_results
    out = results["pour"]
    assert out["rebuilds"] > 20
    if n > 1:
        assert out["ids_complete"] and out["owned_total"] == 300
        assert out["stats"]["migrations"] > 0
        assert out["stats"]["rebalances"] > 0
        assert out["stats"]["rebuilds"] == out["rebuilds"]
        assert 0.0 < out["stats"]["ghost_fraction"] < n
        assert out["stats"]["bytes_sent_per_step"] > 0


@needs_mpi
def test_callbacks_and_exchange_writes_see_serial_values(mpi_results):
    """Callbacks on every rank read the serial unbalanced force, wall force, coordination numbers
    and porosity (to a relative 1e-12: sums over ranks), and their exchange writes of external
    forces, radii and a wall velocity act as in the serial run (the compared state tree)."""
    n, results = mpi_results
    count, worst = results["restart"]["records"]
    assert count == 4 and worst < 1e-12, (n, count, worst)


def test_one_rank_returns_the_serial_scene():
    """On one rank :func:`distribute` hands back the scene itself: the serial path is the serial code."""
    scene = Scene()
    scene.add_spheres([[0.0, 0.0, 0.0], [0.003, 0.0, 0.0]], 0.001, Material(young=1e6, poisson=0.3,
                                                                            density=1000, friction=0.3))
    assert distribute(scene, SerialComm()) is scene
    assert not isinstance(scene, DistributedScene)
