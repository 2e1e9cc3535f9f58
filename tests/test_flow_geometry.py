"""Pore geometry on hand-computed configurations (flow.geometry)."""
import math

import numpy as np
import pytest

from flow.geometry import (cell_volumes, facet_geometry, power_centres, solid_angle,
                           tetrahedron_volume, throat_hydraulic_radius, triangle_angles)

LO, HI = np.zeros(3), np.ones(3)          # box for the wall planes (unused without walls)


def regular_tetrahedron(edge=1.0):
    return edge / math.sqrt(8.0) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]],
                                            dtype=float)


def test_solid_angle_of_regular_tetrahedron_is_arccos_23_27():
    """Known vertex solid angle of a regular tetrahedron, arccos(23/27) sr (to round-off)."""
    p = regular_tetrahedron()
    omega = solid_angle(p[1] - p[0], p[2] - p[0], p[3] - p[0])
    assert omega == pytest.approx(math.acos(23.0 / 27.0), rel=1e-13)


def test_solid_angle_of_octant_and_obtuse_cone():
    """Octant = pi/2; a nearly flat cone tends to 2 pi (arctan2 branch)."""
    e = np.eye(3)
    assert solid_angle(e[0], e[1], e[2]) == pytest.approx(math.pi / 2, rel=1e-14)
    flat = solid_angle(np.array([1.0, 0, -1e-6]), np.array([-0.5, 0.866, -1e-6]),
                       np.array([-0.5, -0.866, -1e-6]))
    assert flat == pytest.approx(2 * math.pi, rel=1e-5)


def test_regular_tetrahedron_sector_volumes():
    """4 equal spheres on a regular tetrahedron: solid = 4 * arccos(23/27) r^3 / 3."""
    edge, r = 2.0e-3, 0.9e-3
    p = regular_tetrahedron(edge)[None]
    volume, solid, void = cell_volumes(p, np.full((1, 4), r), np.full((1, 4), -1), LO, HI)
    assert volume[0] == pytest.approx(edge ** 3 / (6 * math.sqrt(2)), rel=1e-13)
    assert solid[0] == pytest.approx(4 * math.acos(23 / 27) * r ** 3 / 3, rel=1e-13)
    assert void[0] == pytest.approx(volume[0] - solid[0], rel=1e-13)


def test_simple_cubic_cell_void_volume():
    """A cube of side a with 8 spheres on its corners, cut into 6 Kuhn tetrahedra.

    The sectors of each sphere over the 6 tetrahedra add up to its octant, so
    void = a^3 - 8 (1/8)(4/3) pi r^3 (to round-off).
    """
    a, r = 2e-3, 0.95e-3
    corners = a * np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    idx = lambda i, j, k: 4 * i + 2 * j + k
    tets = []
    for path in [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]:
        v, verts = [0, 0, 0], [idx(0, 0, 0)]
        for axis in path:
            v[axis] = 1
            verts.append(idx(*v))
        tets.append(verts)
    tets = np.array(tets)
    volume, solid, void = cell_volumes(corners[tets], np.full(tets.shape, r),
                                       np.full(tets.shape, -1), LO, HI)
    assert volume.sum() == pytest.approx(a ** 3, rel=1e-13)
    assert void.sum() == pytest.approx(a ** 3 - 8 * (4 / 3 * math.pi * r ** 3) / 8, rel=1e-12)


def test_prism_cell_next_to_a_wall():
    """One wall vertex: the prism between triangle abc and its projection on the wall.

    Triangle in the plane z = h above the wall z = 0 (face z_lo = 4): volume =
    area * h. At each sphere the cone spanned by the two edges (in the plane)
    and the wall normal is a lune of angle theta from the equator to the pole,
    Omega = theta; the angles sum to pi, so solid = pi r^3 / 3 (a quarter sphere).
    """
    h, s, r = 1e-3, 2e-3, 0.5e-3
    tri = np.array([[0.2, 0.2, h], [0.2 + s, 0.2, h], [0.2 + s / 2, 0.2 + s * math.sqrt(3) / 2, h]])
    pos = np.zeros((1, 4, 3))
    pos[0, :3] = tri
    wall = np.array([[-1, -1, -1, 4]])
    volume, solid, _ = cell_volumes(pos, np.full((1, 4), r), wall, LO, HI)
    assert volume[0] == pytest.approx(math.sqrt(3) / 4 * s ** 2 * h, rel=1e-13)
    assert solid[0] == pytest.approx(math.pi * r ** 3 / 3, rel=1e-13)


def test_power_centre_has_equal_power_to_all_vertices():
    rng = np.random.default_rng(3)
    p = rng.random((50, 4, 3))
    r = 0.1 + 0.2 * rng.random((50, 4))
    x = power_centres(p, r, np.full((50, 4), -1), LO, HI)
    power = ((x[:, None] - p) ** 2).sum(-1) - r ** 2
    np.testing.assert_allclose(power, power[:, :1] * np.ones(4), rtol=1e-9, atol=1e-12)
    # equal radii: circumcentre = centroid of a regular tetrahedron
    q = regular_tetrahedron()[None]
    np.testing.assert_allclose(power_centres(q, np.ones((1, 4)), np.full((1, 4), -1), LO, HI),
                               0.0, atol=1e-15)


def test_equilateral_throat_area_and_perimeter():
    """3 equal spheres on an equilateral triangle of side s:
    A_f = sqrt(3)/4 s^2 - 3 (pi/3) r^2 / 2, chi = 3 (pi/3) r = pi r."""
    s, r = 2e-3, 0.9e-3
    p = np.array([[[0, 0, 0], [s, 0, 0], [s / 2, s * math.sqrt(3) / 2, 0]]], float)
    area, fluid, perimeter, rh = facet_geometry(p, np.full((1, 3), r), np.full((1, 3), -1), LO, HI)
    a_f = math.sqrt(3) / 4 * s ** 2 - math.pi * r ** 2 / 2
    assert area[0] == pytest.approx(math.sqrt(3) / 4 * s ** 2, rel=1e-14)
    assert fluid[0] == pytest.approx(a_f, rel=1e-12)
    assert perimeter[0] == pytest.approx(math.pi * r, rel=1e-14)
    assert rh[0] == pytest.approx(a_f / (math.pi * r), rel=1e-12)
    np.testing.assert_allclose(triangle_angles(*p[0]), math.pi / 3, rtol=1e-14)


def test_volumetric_hydraulic_radius_of_symmetric_throat():
    """Apexes at height H above and below the centroid of an equilateral facet.

    Each pyramid holds volume A H / 3; at each sphere the cone (two facet edges,
    apex direction) has the solid angle from Van Oosterom-Strackee, so
    R_h = (2 A H / 3 - 2 sum Omega r^3/3) / (2 sum Omega r^2), computed by hand here.
    """
    s, r, height = 2e-3, 0.6e-3, 0.7e-3
    p = np.array([[0, 0, 0], [s, 0, 0], [s / 2, s * math.sqrt(3) / 2, 0]], float)
    g = p.mean(axis=0)
    up, down = g + [0, 0, height], g - [0, 0, height]
    area = math.sqrt(3) / 4 * s ** 2
    omega = sum(solid_angle(p[(i + 1) % 3] - p[i], p[(i + 2) % 3] - p[i], up - p[i])
                for i in range(3))
    expected = (2 * area * height / 3 - 2 * omega * r ** 3 / 3) / (2 * omega * r ** 2)
    rh = throat_hydraulic_radius(p[None], np.full((1, 3), r), np.full((1, 3), -1), up[None],
                                 down[None], np.array([area]))
    assert rh[0] == pytest.approx(expected, rel=1e-12)


def test_tetrahedron_volume_unit_corner():
    e = np.eye(3)
    assert tetrahedron_volume(np.zeros(3), e[0], e[1], e[2]) == pytest.approx(1 / 6)


def test_inactive_and_wall_cells_through_the_compiled_kernels():
    """A cell with four wall vertices gives zeros; the three-wall corner cell is the
    cuboid delta_1 delta_2 delta_3 with the sphere's octant as solid (exact)."""
    lo, hi = np.zeros(3), np.ones(3)
    pos = np.zeros((2, 4, 3))
    pos[1, 0] = (0.2, 0.3, 0.4)
    rad = np.array([[0.0] * 4, [0.1, 0, 0, 0]])
    wall = np.array([[0, 2, 4, 1], [-1, 0, 2, 4]])     # x_lo, y_lo, z_lo
    volume, solid, void = cell_volumes(pos, rad, wall, lo, hi)
    assert volume[0] == 0.0 and solid[0] == 0.0
    assert volume[1] == pytest.approx(0.2 * 0.3 * 0.4, rel=1e-14)
    assert solid[1] == pytest.approx(math.pi / 2 * 0.1 ** 3 / 3, rel=1e-12)
    assert void[1] == pytest.approx(volume[1] - solid[1], rel=1e-14)
