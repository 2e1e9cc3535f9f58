"""Broad phase (Verlet candidate lists) against brute force.

Reference: the exhaustive O(n^2) set of sphere pairs, which is exact.
A pair ``(i, j)``, ``i < j``, is a candidate iff its gap
``|x_j - x_i| - r_i - r_j`` is below the Verlet distance (contract of
``dem_core/kernels/neighbors.py``); it touches iff the gap is negative.
The comparisons are exact set equalities (random real positions never put a
gap exactly on the threshold). Tangential history must be carried by a
rebuild to the same ``(i, j)`` pair bit for bit (it is copied, not recomputed).
"""
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud

R_MIN = 1e-3
MATERIAL = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.5)
ROLLING = Material(young=1e7, poisson=0.3, density=2500.0, friction=0.5,
                   rolling_stiffness=0.5, rolling_friction=0.1)


def brute_force_pairs(position, radius, threshold, mask=None):
    """Set of (i, j), i < j, with gap < threshold, over all n(n-1)/2 pairs."""
    d = np.linalg.norm(position[:, None, :] - position[None, :, :], axis=2)
    gap = d - radius[:, None] - radius[None, :]
    ok = gap < threshold
    if mask is not None:
        ok &= (mask[:, None] & mask[None, :]) != 0
    i, j = np.nonzero(np.triu(ok, k=1))
    return set(zip(i.tolist(), j.tolist()))


def candidate_pairs(scene):
    cs = scene.contacts
    return list(zip(cs.pair_i.tolist(), cs.pair_j.tolist()))


def random_spheres(n, ratio, seed, box=0.03):
    """Uniform random centres (overlaps allowed) and log-uniform radii in [R_MIN, ratio R_MIN]."""
    rng = np.random.default_rng(seed)
    radius = R_MIN * ratio ** rng.random(n)
    position = rng.random((n, 3)) * box
    return position, radius


def scene_of(position, radius, material=MATERIAL, **kw):
    s = Scene(gravity=(0.0, 0.0, 0.0), **kw)
    s.add_spheres(position, radius, material)
    s.rebuild()
    return s


def assert_candidates_are_brute_force(scene):
    ps = scene.particles
    got = candidate_pairs(scene)
    assert len(got) == len(set(got)), "duplicate candidates"
    assert all(i < j for i, j in got)
    assert got == sorted(got), "candidates must be sorted by (i, j)"
    expected = brute_force_pairs(ps.position, ps.radius, scene.verlet_distance, ps.group_mask)
    assert set(got) == expected
    return expected


@pytest.mark.parametrize("ratio, n", [(1.0, 1500), (3.0, 1200), (10.0, 800)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_candidates_equal_brute_force_polydisperse(ratio, n, seed):
    position, radius = random_spheres(n, ratio, seed)
    s = scene_of(position, radius)
    assert s.verlet_distance == pytest.approx(0.3 * radius.min())    # documented default
    expected = assert_candidates_are_brute_force(s)
    assert len(expected) > n // 2                                      # the test is not vacuous

    # move every sphere by up to 3 radii (many pairs appear and disappear), rebuild, compare again
    rng = np.random.default_rng(seed + 100)
    s.exchange.write("position", position + rng.normal(0.0, 1.5 * R_MIN, position.shape))
    s.rebuild()
    moved = assert_candidates_are_brute_force(s)
    assert moved != expected


@pytest.mark.parametrize("margin", [1e-5, 5e-4, 3e-3])
def test_candidates_equal_brute_force_for_any_verlet_distance(margin):
    position, radius = random_spheres(600, 3.0, seed=7)
    s = scene_of(position, radius, verlet_distance=margin)
    assert s.verlet_distance == margin
    assert_candidates_are_brute_force(s)


def test_far_away_sphere_does_not_break_the_grid():
    """One sphere 1 km away: the grid enlarges its cells (memory bound) and stays exact."""
    position, radius = random_spheres(500, 3.0, seed=3)
    position[17] = [1e3, -2e3, 5e2]
    s = scene_of(position, radius)
    assert_candidates_are_brute_force(s)


def test_group_masks_exclude_pairs():
    position, radius = random_spheres(600, 1.0, seed=4)
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(position[:200], radius[:200], MATERIAL, group_mask=0b01)
    s.add_spheres(position[200:400], radius[200:400], MATERIAL, group_mask=0b10)
    s.add_spheres(position[400:], radius[400:], MATERIAL, group_mask=0b11)
    s.rebuild()
    assert_candidates_are_brute_force(s)
    assert not any(i < 200 <= j < 400 for i, j in candidate_pairs(s))


@pytest.mark.parametrize("ratio", [1.0, 3.0, 10.0])
def test_contact_mask_equals_brute_force_overlap(ratio):
    position, radius = random_spheres(800, ratio, seed=5)
    s = scene_of(position, radius)
    pairs = candidate_pairs(s)
    touching = {p for p, t in zip(pairs, s.contact_mask()) if t}
    assert touching == brute_force_pairs(position, radius, 0.0)
    assert len(touching) > 50


def test_contacts_never_missed_between_automatic_rebuilds():
    """A dense gas run for 400 steps: after every step the touching pairs found
    through the candidate list equal the brute-force overlaps, i.e. the Verlet
    rebuild criterion (a sphere moved > margin/2) never lets a contact slip."""
    lo, hi = np.zeros(3), np.full(3, 0.02)
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(R_MIN, 2 * R_MIN), seed=6)
    s = Scene(gravity=(0.0, 0.0, -9.81))
    rng = np.random.default_rng(6)
    s.add_spheres(centers, radii, MATERIAL, velocity=rng.normal(0.0, 1.0, (radii.size, 3)))
    s.add_box(lo, hi, MATERIAL)
    dt = 0.5 * s.critical_dt()
    for _ in range(400):
        s.step(dt)
        ps = s.particles
        mask = s.contact_mask()         # (rebuilds first when the next step would)
        pairs = candidate_pairs(s)
        touching = {p for p, t in zip(pairs, mask) if t}
        assert touching == brute_force_pairs(ps.position, ps.radius, 0.0)
    assert s.rebuild_count > 5          # the lists were rebuilt on the way


@pytest.mark.parametrize("material", [MATERIAL, ROLLING], ids=["sliding", "rolling"])
def test_tangential_history_survives_rebuild(material):
    """Known shear (and rolling) vectors are copied to the same (i, j) after a
    rebuild that changes the list (other spheres moved, indices shift)."""
    position, radius = random_spheres(400, 2.0, seed=8, box=0.02)
    s = scene_of(position, radius, material=material)
    pairs = candidate_pairs(s)
    touching = np.flatnonzero(s.contact_mask())
    assert touching.size >= 3
    rng = np.random.default_rng(9)
    chosen = {pairs[k]: rng.normal(size=(3, 3)) for k in touching[:3]}
    for k in touching[:3]:
        vec = chosen[pairs[k]]
        s.contacts.shear[k] = vec[0]
        s.contacts.pair_force[k] = vec[1]
        if material is ROLLING:
            s.contacts.rolling[k] = vec[2]
    keep = {i for p in chosen for i in p}
    # move every other sphere so that the candidate list changes around the chosen pairs
    new_position = position.copy()
    others = np.array([i for i in range(len(radius)) if i not in keep])
    new_position[others] += rng.normal(0.0, 2 * R_MIN, (others.size, 3))
    s.exchange.write("position", new_position)
    s.rebuild()
    new_pairs = candidate_pairs(s)
    assert new_pairs != pairs
    index = {p: k for k, p in enumerate(new_pairs)}
    for p, vec in chosen.items():
        k = index[p]
        assert np.array_equal(s.contacts.shear[k], vec[0])
        assert np.array_equal(s.contacts.pair_force[k], vec[1])
        if material is ROLLING:
            assert np.array_equal(s.contacts.rolling[k], vec[2])
    # every other pair starts with zero history (none was set)
    others_k = [k for p, k in index.items() if p not in chosen]
    assert np.all(s.contacts.shear[others_k] == 0.0)


def test_wall_history_survives_rebuild():
    s = Scene(gravity=(0.0, 0.0, 0.0))
    z = [0.9 * R_MIN, 0.95 * R_MIN, 1.2 * R_MIN, 5 * R_MIN]            # two touch the floor
    s.add_spheres([[4 * R_MIN * k, 0.0, zk] for k, zk in enumerate(z)], R_MIN, MATERIAL)
    s.add_wall([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], MATERIAL)
    s.rebuild()
    cs = s.contacts
    assert list(zip(cs.wall_particle.tolist(), cs.wall_index.tolist())) == [(0, 0), (1, 0), (2, 0)]
    cs.wall_shear[1] = [1.0, -2.0, 0.0]
    # sphere 0 leaves the wall's margin, so the row of sphere 1 moves in the list
    s.exchange.write("position", np.array([[0.0, 0.0, 9 * R_MIN]] + [list(s.particles.position[k]) for k in (1, 2, 3)]))
    s.rebuild()
    cs = s.contacts
    assert list(zip(cs.wall_particle.tolist(), cs.wall_index.tolist())) == [(1, 0), (2, 0)]
    assert np.array_equal(cs.wall_shear[0], [1.0, -2.0, 0.0])
    assert np.all(cs.wall_shear[1] == 0.0)
