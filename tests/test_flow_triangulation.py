"""Regular triangulation of spheres in a box (flow.triangulation)."""
import numpy as np
import pytest

from flow.geometry import pore_geometry, power_centres, vertex_arrays
from flow.triangulation import regular_triangulation

LO, HI = np.zeros(3), np.full(3, 1e-2)


def random_spheres(n=120, seed=0):
    rng = np.random.default_rng(seed)
    centers = LO + 0.05e-2 + rng.random((n, 3)) * (HI - LO - 0.1e-2)
    radii = 2e-4 + 6e-4 * rng.random(n)          # strongly polydisperse, overlaps allowed
    return centers, radii


@pytest.fixture(scope="module")
def small():
    centers, radii = random_spheres()
    tri = regular_triangulation(centers, radii, LO, HI)
    return tri, pore_geometry(tri)


def test_cells_tile_the_box(small):
    """Cells (prisms/wedges/cuboids at the walls) tile the box: sum of volumes
    = box volume, and their wall areas tile each face (to round-off, 1e-12)."""
    tri, g = small
    assert g["volume"].sum() == pytest.approx(np.prod(HI - LO), rel=1e-12)
    assert np.all(g["volume"][tri.active] > 0)
    span = HI - LO
    faces = np.repeat([span[1] * span[2], span[0] * span[2], span[0] * span[1]], 2)
    np.testing.assert_allclose(g["wall_area"].sum(axis=0), faces, rtol=1e-12)
    assert set(np.unique(tri.n_fictitious[tri.active])) <= {0, 1, 2, 3}


def test_empty_power_sphere_property(small):
    """Regular triangulation: no sphere has negative power w.r.t. the orthosphere
    of an interior cell (Edelsbrunner & Shah 1996); tolerance 1e-9 of r^2 for round-off."""
    tri, _ = small
    inner = np.flatnonzero(tri.n_fictitious == 0)
    pos, rad, wall = vertex_arrays(tri, tri.tetra[inner])
    x = power_centres(pos, rad, wall, LO, HI)
    ortho = ((x - pos[:, 0]) ** 2).sum(-1) - rad[:, 0] ** 2
    power = ((x[:, None, :] - tri.centers[None]) ** 2).sum(-1) - tri.radii[None] ** 2
    assert np.all(power - ortho[:, None] >= -1e-9 * tri.radii.max() ** 2)


def test_neighbours_are_symmetric_and_tetrahedra_oriented(small):
    tri, _ = small
    for c in range(tri.n_cells):
        for k, nb in enumerate(tri.neighbours[c]):
            if nb >= 0:
                assert c in tri.neighbours[nb]
                shared = set(tri.tetra[c]) - {tri.tetra[c, k]}
                assert shared <= set(tri.tetra[nb])
    inner = tri.n_fictitious == 0
    p = tri.centers[tri.tetra[inner]]
    det = np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))
    assert np.all(det > 0)
    # every facet is shared by its two cells
    for f, (a, b) in zip(tri.facets, tri.facet_cells):
        assert set(f) <= set(tri.tetra[a]) and set(f) <= set(tri.tetra[b])


def test_void_volume_is_box_minus_spheres_without_overlaps():
    """Non-overlapping spheres away from the walls: sectors add up to whole spheres."""
    centers = np.array([[x, y, z] for x in (2.5e-3, 7.5e-3) for y in (2.5e-3, 7.5e-3)
                        for z in (2.5e-3, 7.5e-3)]) + 1e-5 * np.arange(24).reshape(8, 3)
    radii = np.full(8, 2e-3)
    tri = regular_triangulation(centers, radii, LO, HI)
    g = pore_geometry(tri)
    solid = (4 / 3 * np.pi * radii ** 3).sum()
    assert g["void_volume"].sum() == pytest.approx(np.prod(HI - LO) - solid, rel=1e-12)
    assert tri.boundary.any(axis=0).all()          # cells on all six walls


@pytest.mark.parametrize("kind, message", [
    ("few", "at least 4"), ("duplicate", "duplicate"), ("outside", "outside the box"),
    ("negative", "radius"), ("nan", "radius"), ("box", "lo < hi")])
def test_bad_input_raises_value_error(kind, message):
    centers, radii = random_spheres(10)
    lo, hi = LO, HI
    if kind == "few":
        centers, radii = centers[:3], radii[:3]
    elif kind == "duplicate":
        centers[5] = centers[2]
    elif kind == "outside":
        centers[4, 1] = 2e-2
    elif kind == "negative":
        radii[3] = -1e-4
    elif kind == "nan":
        radii[3] = np.nan
    elif kind == "box":
        hi = np.array([1e-2, -1.0, 1e-2])
    with pytest.raises(ValueError, match=message):
        regular_triangulation(centers, radii, lo, hi)


def test_cubic_lattice_degenerate_input_tiles_the_box():
    """A simple cubic lattice is maximally degenerate (8 co-spherical centres per
    cube); Qhull's triangulated output (Qt) still tiles the box, and the void is
    the box minus the spheres (to round-off)."""
    from dem_core.packing import regular_lattice
    centers, radii = regular_lattice(LO, HI, 1e-3)
    radii = np.broadcast_to(radii, (centers.shape[0],))
    tri = regular_triangulation(centers, radii, LO, HI)
    g = pore_geometry(tri)
    box = np.prod(HI - LO)
    assert g["volume"].sum() == pytest.approx(box, rel=1e-12)
    assert g["void_volume"].sum() == pytest.approx(box - (4 / 3 * np.pi * radii ** 3).sum(),
                                                   rel=1e-12)
