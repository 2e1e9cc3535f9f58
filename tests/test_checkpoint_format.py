"""Every participant's state is a state tree, stored in the one checkpoint format.

Contract (:mod:`coupling.io.checkpoint`): ``save_state()`` returns a state tree
(``check_tree`` passes), a checkpoint written from it holds only numeric, boolean
and byte-string datasets and attributes (no opaque, object or pickled data: an
HDF5 reader sees the whole state, and loading it never executes code), and
``load_state`` of what ``read_checkpoint`` gives back continues bit for bit
(exact equality: the same arithmetic on the same bits).
"""
import ast
import os

import h5py
import numpy as np
import pytest
import skfem

from coupling.io import check_tree, read_checkpoint, write_checkpoint

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def assert_plain_hdf5(path):
    """Walk the file with h5py alone: every dataset and attribute is numeric, boolean or a
    string (no opaque ``V``, object ``O`` or reference data)."""
    seen = []

    def check_attrs(obj):
        for name in obj.attrs:
            value = obj.attrs[name]
            kind = np.asarray(value).dtype.kind
            assert kind in "biufcSU", (obj.name, name, np.asarray(value).dtype)

    with h5py.File(path, "r") as f:
        check_attrs(f)

        def visit(name, obj):
            check_attrs(obj)
            if isinstance(obj, h5py.Dataset):
                assert obj.dtype.kind in "biufcS", (name, obj.dtype)
                seen.append(name)
        f.visititems(visit)
    return seen


def round_trip(tree, tmp_path, kind):
    path = tmp_path / f"{kind}.h5"
    check_tree(tree)
    write_checkpoint(path, tree, kind=kind)
    assert assert_plain_hdf5(path)
    return read_checkpoint(path, kind=kind)


# ---------------------------------------------------------------------------------- flow
def _flow(bulk_modulus):
    from dem_core.packing import random_cloud
    from flow.engine import FlowParticipant
    lo, hi = np.zeros(3), np.full(3, 0.01)
    c, r = random_cloud(lo, hi, n=50, radius=1e-3, seed=5)
    flow = FlowParticipant(c, r, lo, hi, bulk_modulus=bulk_modulus, retriangulate_every=2)
    flow.set_face_pressure("z_lo", 10.0)
    flow.set_face_flux("x_hi", 1e-9)
    flow.exchange.write("velocity", np.random.default_rng(1).normal(size=(50, 3)) * 1e-3)
    return flow, c


def _flow_steps(flow, centres, n):
    out = []
    for k in range(n):
        flow.exchange.write("position", centres + 1e-5 * (flow.step_count + 1))
        flow.step(1e-3)
        out.append((flow.exchange.read("fluid_force"), flow.pressure.copy()))
    return out


@pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")
@pytest.mark.parametrize("bulk_modulus", [None, 2e9], ids=["quasi-static", "transient"])
def test_flow_state_is_a_tree_and_restores_bit_for_bit(tmp_path, bulk_modulus):
    """Saved mid-run (between two re-triangulations), restored from the file into the same
    participant and into a fresh one: the next 3 steps (one re-triangulates) are identical."""
    flow, c = _flow(bulk_modulus)
    _flow_steps(flow, c, 3)
    flow.exchange.write("fluid_volume_added", np.zeros(flow.network.n_pores))
    flow.exchange.write("fluid_volume_version", [flow.network_version])
    tree = round_trip(flow.save_state(), tmp_path, "flow.participant")
    assert isinstance(tree["triangulation"]["tetra"], np.ndarray)
    reference = _flow_steps(flow, c, 3)
    for target in (flow, _flow(bulk_modulus)[0]):
        target.load_state(tree)
        again = _flow_steps(target, c, 3)
        for (f0, p0), (f1, p1) in zip(reference, again):
            assert np.array_equal(f0, f1) and np.array_equal(p0, p1)
    assert flow.n_triangulations == 3


@pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")
def test_flow_state_before_the_first_step(tmp_path):
    flow, c = _flow(None)
    tree = round_trip(flow.save_state(), tmp_path, "flow.participant")
    assert tree["triangulation"] is None
    reference = _flow_steps(flow, c, 2)
    flow.load_state(tree)
    assert flow.network is None
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(reference, _flow_steps(flow, c, 2)))


# ---------------------------------------------------------------------------------- FEM
def _square_solver(point_or_factory):
    from fem import QuasiStaticSolver
    mesh = skfem.MeshQuad.init_tensor(np.linspace(0, 1, 3), np.linspace(0, 1, 3)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 1)})
    s = QuasiStaticSolver(mesh, point_or_factory)
    s.fix("bottom")
    s.fix("top", 1, -0.0005)
    return s


def _drucker_prager():
    from fem import DruckerPragerPoint
    return DruckerPragerPoint(1e7, 0.3, 2e3, np.radians(30), np.radians(5))


def _mixed(g, x):
    """Elastic and Drucker-Prager points side by side (states of two layouts)."""
    from fem import LinearElasticPoint
    return LinearElasticPoint(1e7, 0.3) if g % 2 else _drucker_prager()


def test_point_states_are_trees():
    from fem import LinearElasticPoint
    for point in (_drucker_prager(), LinearElasticPoint(1e7, 0.3)):
        point.update(np.array([-1e-3, 2e-4, 0, 0, 0, 3e-4]))
        point.commit()
        check_tree(point.save_state())


@pytest.mark.parametrize("material", ["drucker_prager", "mixed"])
def test_fem_checkpoint_is_plain_hdf5_and_restores_bit_for_bit(tmp_path, material):
    """Checkpoint after 2 of 4 steps (half of the points yield), restore into a fresh solver,
    finish: identical to the uninterrupted run."""
    from fem.output import state_tree
    make = (lambda: _square_solver(_drucker_prager())) if material == "drucker_prager" \
        else (lambda: _square_solver(_mixed))
    reference = make()
    reference.solve(1.0, n_steps=4)
    a = make()
    a.solve(0.5, n_steps=2)
    check_tree(state_tree(a))
    a.checkpoint(tmp_path / "state.h5")
    datasets = assert_plain_hdf5(tmp_path / "state.h5")
    layout = read_checkpoint(tmp_path / "state.h5", kind="fem.solver")["gauss"]["point_states"]["layout"]
    assert layout == ("stacked" if material == "drucker_prager" else "list")
    assert "gauss/stress" in datasets
    b = make()
    b.restore(tmp_path / "state.h5")
    b.solve(1.0, n_steps=2)
    np.testing.assert_array_equal(b.displacement_dofs, reference.displacement_dofs)
    np.testing.assert_array_equal(b.stress, reference.stress)
    assert b.reports[:2] == reference.reports[:2]


class NestedStateRVE:
    """A micro model with the RVE interface whose state is a nested tree with a history
    that grows per solve (as a DEM RVE's scene tree: groups, lists, counters)."""

    def __init__(self):
        self.point = _drucker_prager()
        self.history = []

    def solve(self, strain_increment, dt):
        stress, tangent = self.point.update(strain_increment)
        self.point.commit()
        self.history.append(np.array(strain_increment, dtype=np.float64))
        return stress, tangent

    def save_state(self):
        return {"point": self.point.save_state(),
                "history": {"n": len(self.history), "increments": [h.copy() for h in self.history]}}

    def load_state(self, state):
        self.point.load_state(state["point"])
        self.history = [np.array(h) for h in state["history"]["increments"]]


def test_fem_checkpoint_of_rve_points_with_nested_states(tmp_path):
    """RVE points (fem.rve.RVEPoint) whose states are nested trees: the checkpoint lists them
    (layout "list"), and the restored run finishes identically."""
    from fem.rve import RVEPoint

    def make():
        return _square_solver(lambda g, x: RVEPoint(NestedStateRVE(), dt=1.0))
    reference = make()
    reference.solve(1.0, n_steps=4)
    a = make()
    a.solve(0.5, n_steps=2)
    a.checkpoint(tmp_path / "state.h5")
    assert_plain_hdf5(tmp_path / "state.h5")
    states = read_checkpoint(tmp_path / "state.h5")["gauss"]["point_states"]
    assert states["layout"] == "list" and isinstance(states["items"][0]["history"]["increments"], list)
    b = make()
    b.restore(tmp_path / "state.h5")
    b.solve(1.0, n_steps=2)
    np.testing.assert_array_equal(b.displacement_dofs, reference.displacement_dofs)
    np.testing.assert_array_equal(b.stress, reference.stress)


def test_no_pickle_in_the_checkpoint_writers():
    """The checkpoint code of FEM, flow and OpenFOAM imports no pickle (Dask transport in
    fem/evaluator.py may: that is not a checkpoint)."""
    for path in ("fem/output.py", "fem/points.py", "fem/rve.py", "flow/engine.py",
                 "coupling/openfoam/participant.py", "coupling/io/checkpoint.py"):
        with open(os.path.join(ROOT, path), encoding="utf-8") as f:
            tree = ast.parse(f.read())
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) else []
            assert not [n for n in names if n and n.split(".")[0] in ("pickle", "dill", "cloudpickle")], path


# ---------------------------------------------------------------------------------- OpenFOAM
def test_openfoam_state_is_a_tree_and_restores_bit_for_bit(tmp_path):
    from coupling.openfoam import OpenFOAMParticipant, openfoam_available, openfoam_missing
    if not openfoam_available():
        pytest.skip(openfoam_missing())
    rng = np.random.default_rng(2)
    x = rng.uniform(0.004, 0.016, size=(6, 3))
    of = OpenFOAMParticipant(tmp_path / "case", len(x), box=((0, 0, 0), (0.02, 0.02, 0.02)),
                             cells=(2, 2, 2), inlet_velocity=(0, 0, 0.2), keep_times=1,
                             density=1.2, viscosity=1.8e-5)
    of.exchange.write("position", x)
    of.exchange.write("radius", np.full(len(x), 5e-4))
    of.step(0.002)
    tree = round_trip(of.save_state(), tmp_path, "openfoam.participant")
    assert all(isinstance(d, np.ndarray) and d.dtype == np.uint8 for d in tree["files"]["data"])
    names = tree["files"]["names"]
    assert names and all(not n.startswith("/") and ".." not in n.split("/") for n in names)
    of.step(0.002)
    first = of.exchange.read("fluid_force")
    of.load_state(tree)
    assert of.time == pytest.approx(0.002)
    of.step(0.002)
    assert np.array_equal(of.exchange.read("fluid_force"), first)


# ---------------------------------------------------------------------------------- the file
def test_bit_flips_near_a_chunk_address_are_refused(tmp_path):
    """Each bit of the 32 bytes around every place the file stores the address of an array's
    chunk (the chunk index) flipped in turn: the file is refused naming it, never read back
    with other values. (In the HDF5 1.8 format that index has no checksum: about half of
    these flips read an array back as zeros.)"""
    from coupling.io import CheckpointError
    rng = np.random.default_rng(0)
    tree = {"gauss": {"strain": rng.normal(size=(16, 6)), "stress": rng.normal(size=(16, 6))}}
    path, flipped = tmp_path / "state.h5", tmp_path / "flipped.h5"
    write_checkpoint(path, tree, kind="test")
    data = path.read_bytes()
    with h5py.File(path, "r") as f:
        addresses = [f[f"gauss/{name}"].id.get_chunk_info(0).byte_offset for name in tree["gauss"]]
    places = [i for a in addresses for i in range(len(data)) if data.startswith(a.to_bytes(8, "little"), i)]
    assert places
    for place in places:
        for position in range(max(0, place - 24), place + 8):
            for bit in range(8):
                damaged = bytearray(data)
                damaged[position] ^= 1 << bit
                flipped.write_bytes(bytes(damaged))
                try:
                    back = read_checkpoint(flipped)
                except CheckpointError as error:
                    assert "flipped.h5" in str(error)
                    continue
                for name, array in tree["gauss"].items():
                    assert np.array_equal(back["gauss"][name], array), (position, bit, name)
