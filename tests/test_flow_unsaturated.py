"""Forces of static two-phase fluids on a frozen packing (flow/unsaturated.py).

References
----------
* Momentum balance (Yuan & Chareyre 2017, CMAME 318:1066; the PFV cells of
  Chareyre et al. 2012 are closed polyhedra): the spheres and the six box faces
  (walls and reservoir boundaries) take forces summing to zero for any phase
  field and datum; tolerance 1e-9 of Pc x face area (round-off of sums over
  ~10^3 facets).
* Saturated sample at suction Pc (Terzaghi's effective stress): the menisci
  under the non-wetting inlet pull the grains inwards with exactly Pc x the
  inlet area (the wall areas tile the face; same round-off tolerance), and
  nothing acts elsewhere on the spheres.
"""
import numpy as np
import pytest

from dem_core.packing import random_cloud
from flow import PoreNetwork
from flow.unsaturated import capillary_forces, drained_spheres

LO = np.zeros(3)
HI = np.array([0.010, 0.012, 0.011])
PC = 1000.0                 # [Pa]


@pytest.fixture(scope="module")
def network():
    centers, radii = random_cloud(LO, HI, n=250, radius_range=(0.0005, 0.0008), seed=3)
    return PoreNetwork.from_packing(centers, radii, LO, HI)


def face_area(axis):
    return float(np.prod(np.delete(HI - LO, axis)))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("inlet, outlet", [("z_hi", "z_lo"), ("x_lo", "y_hi")])
def test_momentum_balance_yuan_chareyre_2017(network, seed, inlet, outlet):
    rng = np.random.default_rng(seed)
    phase = rng.integers(0, 2, network.n_pores)
    force, parts = capillary_forces(network, phase, PC, inlet=inlet, outlet=outlet,
                                    nonwetting_pressure=300.0 * seed, full_output=True)
    scale = PC * face_area(0)
    assert np.allclose(force.sum(axis=0) + parts["wall"].sum(axis=0), 0.0, rtol=0,
                       atol=1e-9 * scale)
    assert np.allclose(parts["pressure"] + parts["meniscus"], force)
    # interfaces exist, so the spheres do take forces
    assert np.abs(force).max() > 1e-3 * scale / network.triangulation.n_spheres
    assert np.all(force[network.triangulation.hidden] == 0.0)


def test_saturated_sample_pulled_by_inlet_menisci_terzaghi(network):
    phase = np.zeros(network.n_pores, dtype=np.int8)
    for datum in (0.0, 1e5):
        force, parts = capillary_forces(network, phase, PC, nonwetting_pressure=datum,
                                        full_output=True)
        total = force.sum(axis=0)
        assert total[2] == pytest.approx(-PC * face_area(2), rel=1e-9)
        assert np.allclose(total[:2], 0.0, atol=1e-9 * PC * face_area(2))
        assert np.all(parts["pressure"] == 0.0)           # no interface facet
        # only spheres of the top pores are pulled
        top = np.zeros(network.triangulation.n_spheres, dtype=bool)
        vert = network.triangulation.tetra[network.cells[network.wall_area[:, 5] > 0]]
        top[vert[vert < network.triangulation.n_spheres]] = True
        assert np.all(force[~top] == 0.0) and np.all(force[top, 2] <= 0.0)


def test_forces_linear_in_pc_and_independent_of_datum(network):
    phase = np.random.default_rng(5).integers(0, 2, network.n_pores)
    f1 = capillary_forces(network, phase, PC)
    f2 = capillary_forces(network, phase, 2.0 * PC, nonwetting_pressure=-4e4)
    assert np.allclose(f2, 2.0 * f1, rtol=1e-12, atol=1e-12 * np.abs(f1).max())
    assert np.all(capillary_forces(network, phase, 0.0) == 0.0)


def test_drained_spheres_are_those_of_nonwetting_pores_only(network):
    n = network.triangulation.n_spheres
    assert not drained_spheres(network, np.zeros(network.n_pores, dtype=int)).any()
    visible = np.ones(n, dtype=bool)
    visible[network.triangulation.hidden] = False
    assert np.array_equal(drained_spheres(network, np.ones(network.n_pores, dtype=int)), visible)
    phase = np.ones(network.n_pores, dtype=int)
    phase[0] = 0
    dry = drained_spheres(network, phase)
    vert = network.triangulation.tetra[network.cells[0]]
    assert not dry[vert[vert < n]].any() and dry.sum() == visible.sum() - (vert < n).sum()
