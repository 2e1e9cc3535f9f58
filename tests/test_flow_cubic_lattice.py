r"""Permeability of a simple cubic lattice against the geometry the model uses.

Why not the plain simple cubic packing
--------------------------------------
Equal spheres on a cubic lattice are degenerate for a regular triangulation:
the 8 corners of every lattice cube are co-spherical (equal power distance to
the cube centre), so Qhull splits each cube into arbitrary tetrahedra, some
flat, all with the same power centre. Throats inside a cube then have length
0, their conductance is set by the floor ``min_length`` and the permeability
depends on Qhull's tie-breaking: it is not a well-defined reference.

The construction used here
--------------------------
The same cubic lattice of centres (spacing ``a``, centres at ``(i + 1/2) a``
in a box of ``m`` cells per side) with *checkerboard radii*: ``r1`` on sites
with ``i + j + k`` even, ``r2 < r1`` on odd sites, ``r1 + r2 < a`` (spheres
apart). No perturbation is needed: the weights break the degeneracy exactly.
The power (orthogonal) centre of the four ``r1`` corners of a cube is the cube
centre ``o`` and every ``r2`` corner has power :math:`r_1^2 - r_2^2 > 0` with
respect to it, so each cube is cut into the classical 5 tetrahedra: the
regular tetrahedron of its ``r1`` corners ("central") and one "corner"
tetrahedron at each ``r2`` corner ``v`` with its three ``r1`` neighbours. The
corner tetrahedron's power centre lies on the diagonal, :math:`v + t\,s`
(``s`` the unit-cube diagonal into the cube), with equal power to ``v`` and its
neighbours:

.. math:: 3t^2 - r_2^2 = (a - t)^2 + 2t^2 - r_1^2
   \;\Rightarrow\; t = \frac{a^2 + r_2^2 - r_1^2}{2a}.

Two kinds of throat join interior pores:

* **A** (central–corner, same cube): equilateral facet of side
  :math:`a\sqrt2` with three ``r1`` spheres; :math:`A = \tfrac{\sqrt3}{2}a^2`,
  angles :math:`\pi/3`; :math:`L = \sqrt3\,|a/2 - t|`.
* **B** (corner–corner at the same ``v``, adjacent cubes): right isosceles
  facet, legs ``a``, right angle at ``v`` (``r2``), :math:`\pi/4` at the two
  ``r1`` spheres; :math:`A = a^2/2`; :math:`L = 2t`.

Wall cells (infinite wall spheres, :mod:`flow.triangulation`) have closed-form
power centres too: a face-layer right triangle (right angle at its ``r2``
vertex ``v``) with one wall has the 2-D power centre :math:`v + t(s_1, s_2)`
projected onto the wall; two neighbours ``a, b`` along a box edge have the
point at :math:`(a^2 + r_a^2 - r_b^2)/(2a)` from ``a`` on segment ``ab``,
projected onto both walls; a corner sphere has the box corner. Facets with one
wall vertex are the rectangle ``a x a/2`` between edge ``ab`` and the wall
(angles :math:`\pi/2`); with two, the square ``a/2 x a/2`` between a centre and
a box edge (angle :math:`\pi/2` between the normals).

With :math:`A_f = A - \sum_i \theta_i r_i^2 / 2`, the volumetric hydraulic
radius :math:`R_h = \phi/\chi` of Chareyre et al. (2012) over the two pyramids
from the facet to the two power centres (solid angles by Van Oosterom and
Strackee, written out below; a wall vertex contributes its outward normal as
an edge and no solid) and :math:`g = \alpha A_f R_h^2 / (\mu L)`, every throat
conductance is computed here from the lattice alone; the permeability then
follows from a dense solve (``numpy.linalg.solve``) of that hand-built network
and is compared with ``flow.permeability`` (SuperLU with nested dissection,
face-flux bookkeeping, ``k = Q mu L / (A dp)``).
"""
import math

import numpy as np
import pytest

from flow import PoreNetwork, permeability, regular_triangulation

A_CELL, M = 1e-3, 3                        # lattice spacing [m], cells per side
R1, R2 = 0.48 * A_CELL, 0.36 * A_CELL      # checkerboard radii [m]
MU, ALPHA = 1e-3, 0.5                      # viscosity [Pa s], model shape factor


def lattice():
    idx = np.array([(i, j, k) for k in range(M) for j in range(M) for i in range(M)])
    centers = (idx + 0.5) * A_CELL
    radii = np.where(idx.sum(axis=1) % 2 == 0, R1, R2)
    return centers, radii, np.zeros(3), np.full(3, M * A_CELL)


def solid_angle(u, v, w):
    """Solid angle of the cone spanned by u, v, w (Van Oosterom & Strackee 1983)."""
    nu, nv, nw = (np.linalg.norm(x) for x in (u, v, w))
    num = abs(np.dot(u, np.cross(v, w)))
    den = nu * nv * nw + np.dot(u, v) * nw + np.dot(u, w) * nv + np.dot(v, w) * nu
    return 2.0 * math.atan2(num, den)


def hand_conductance(vertices, radii, apex_a, apex_b, area, angles):
    """g = alpha A_f R_h^2 / (mu L) for a facet with real vertices (module docstring)."""
    fluid = area - 0.5 * sum(th * r * r for th, r in zip(angles, radii))
    normal = np.cross(vertices[1] - vertices[0], vertices[2] - vertices[0])
    normal /= np.linalg.norm(normal)
    phi = chi = 0.0
    for apex in (apex_a, apex_b):
        phi += area * abs(np.dot(apex - vertices[0], normal)) / 3.0
        for i in range(3):
            om = solid_angle(vertices[(i + 1) % 3] - vertices[i],
                             vertices[(i + 2) % 3] - vertices[i], apex - vertices[i])
            phi -= om * radii[i] ** 3 / 3.0
            chi += om * radii[i] ** 2
    length = np.linalg.norm(apex_a - apex_b)
    return ALPHA * fluid * (phi / chi) ** 2 / (MU * length), length


def interior_throats():
    """Hand-computed (g, L) of throats A and B, at the r2 corner v = 0 of the cube [0, a]^3."""
    a = A_CELL
    t = (a * a + R2 * R2 - R1 * R1) / (2 * a)
    e = np.eye(3) * a
    corner = np.array([t, t, t])                       # power centre of the corner tetrahedron
    centre = np.full(3, a / 2)                         # of the central tetrahedron
    g_a, l_a = hand_conductance(e, (R1,) * 3, corner, centre, math.sqrt(3) / 2 * a * a,
                                (math.pi / 3,) * 3)
    assert l_a == pytest.approx(math.sqrt(3) * abs(a / 2 - t), rel=1e-14)
    other = np.array([t, t, -t])                       # corner tetrahedron of the cube below
    g_b, l_b = hand_conductance(np.array([np.zeros(3), e[0], e[1]]), (R2, R1, R1), corner,
                                other, a * a / 2, (math.pi / 2, math.pi / 4, math.pi / 4))
    assert l_b == pytest.approx(2 * t, rel=1e-14)
    return (g_a, l_a), (g_b, l_b)


def _interior(net):
    """Throats between two interior pores, and which have an r2 (odd) vertex (type B)."""
    tri = net.triangulation
    k = tri.n_fictitious[net.cells]
    inner = (k[net.throats[:, 0]] == 0) & (k[net.throats[:, 1]] == 0)
    real = tri.facets < tri.n_spheres
    odd = (real & (tri.radii[np.where(real, tri.facets, 0)] == R2)).any(axis=1)
    return inner, odd


def test_checkerboard_lattice_is_cut_into_five_tetrahedra_per_cube():
    centers, radii, lo, hi = lattice()
    tri = regular_triangulation(centers, radii, lo, hi)
    interior = tri.active & (tri.n_fictitious == 0)
    assert interior.sum() == 5 * (M - 1) ** 3
    corners = tri.centers[tri.tetra[interior]]
    span = corners.max(axis=1) - corners.min(axis=1)   # each tetrahedron inside one cube
    np.testing.assert_allclose(span, A_CELL, rtol=1e-12)
    n_r2 = (tri.radii[tri.tetra[interior]] == R2).sum(axis=1)
    assert np.bincount(n_r2).tolist() == [(M - 1) ** 3, 4 * (M - 1) ** 3]  # central, corners


def test_interior_conductances_equal_hand_computed_values():
    """Every interior throat is of type A or B; length and conductance agree with the
    hand computation to 1e-12 relative (round-off of the 3x3 power-centre solves)."""
    centers, radii, lo, hi = lattice()
    net = PoreNetwork.from_packing(centers, radii, lo, hi, MU, alpha=ALPHA)
    (g_a, l_a), (g_b, l_b) = interior_throats()
    inner, odd = _interior(net)
    n_cubes = (M - 1) ** 3
    assert (inner & ~odd).sum() == 4 * n_cubes                  # 4 faces of each central tet
    # B: each face shared by two cubes has two r2 corners, one B facet at each
    assert (inner & odd).sum() == 2 * 3 * (M - 2) * (M - 1) ** 2
    length = net.geometry["length"]
    np.testing.assert_allclose(length[inner & ~odd], l_a, rtol=1e-12)
    np.testing.assert_allclose(length[inner & odd], l_b, rtol=1e-12)
    np.testing.assert_allclose(net.conductance[inner & ~odd], g_a, rtol=1e-12)
    np.testing.assert_allclose(net.conductance[inner & odd], g_b, rtol=1e-12)


NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], float)


def _onto(x, f, lo, hi):
    """Project x onto the plane of wall f (outward normal NORMALS[f])."""
    h = (-lo[0], hi[0], -lo[1], hi[1], -lo[2], hi[2])[f]
    return x + (h - NORMALS[f] @ x) * NORMALS[f]


def hand_power_centre(tri, cell):
    """Power centre of a cell of the checkerboard lattice from its type (docstring)."""
    n, a = tri.n_spheres, A_CELL
    t = (a * a + R2 * R2 - R1 * R1) / (2 * a)
    verts = tri.tetra[cell]
    real, walls = verts[verts < n], verts[verts >= n] - n
    pos, rad = tri.centers[real], tri.radii[real]
    if len(walls) <= 1:                        # corner tetrahedron, or right triangle + wall
        if not np.any(rad == R2):
            assert len(walls) == 0
            return pos.mean(axis=0)            # central tetrahedron: the cube centre
        assert np.count_nonzero(rad == R2) == 1
        v = pos[rad == R2][0]
        x = v + t * np.sign(pos[rad == R1].mean(axis=0) - v)
        return x if len(walls) == 0 else _onto(x, walls[0], tri.lo, tri.hi)
    if len(walls) == 2:                        # two neighbours along a box edge, then both walls
        pa, pb = pos
        d = (a * a + rad[0] ** 2 - rad[1] ** 2) / (2 * a)
        x = pa + d * (pb - pa) / a
    else:                                      # a corner sphere: the box corner
        x = pos[0]
    for f in walls:
        x = _onto(x, f, tri.lo, tri.hi)
    return x


def hand_facet_conductance(tri, facet, apex_a, apex_b):
    """g of a facet with 0, 1 or 2 wall vertices (a wall vertex is its outward normal)."""
    n = tri.n_spheres
    real = [v for v in facet if v < n]
    walls = [v - n for v in facet if v >= n]
    pos, rad = tri.centers[real], tri.radii[real]
    offsets = (-tri.lo[0], tri.hi[0], -tri.lo[1], tri.hi[1], -tri.lo[2], tri.hi[2])
    depth = [[offsets[f] - NORMALS[f] @ x for f in walls] for x in pos]
    edges = []                                 # the two facet edges at each real vertex
    for i in range(len(real)):
        e = [pos[j] - pos[i] for j in range(len(real)) if j != i] + [NORMALS[f] for f in walls]
        edges.append(e)
    angles = [math.acos(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w))) for u, w in edges]
    if not walls:
        area = 0.5 * np.linalg.norm(np.cross(pos[1] - pos[0], pos[2] - pos[0]))
    elif len(walls) == 1:                      # edge ab and its projection onto the wall
        area = np.linalg.norm(pos[1] - pos[0]) * (depth[0][0] + depth[1][0]) / 2
    else:                                      # rectangle between a sphere centre and an edge
        area = depth[0][0] * depth[0][1]
    fluid = area - 0.5 * sum(th * r * r for th, r in zip(angles, rad))
    normal = np.cross(*edges[0])
    normal /= np.linalg.norm(normal)
    phi = chi = 0.0
    for apex in (apex_a, apex_b):
        phi += area * abs(np.dot(apex - pos[0], normal)) / 3.0
        for i in range(len(real)):
            om = solid_angle(edges[i][0], edges[i][1], apex - pos[i])
            phi -= om * rad[i] ** 3 / 3.0
            chi += om * rad[i] ** 2
    return ALPHA * fluid * (phi / chi) ** 2 / (MU * np.linalg.norm(apex_a - apex_b))


def hand_conductances(net):
    """Conductance of every throat of the network from the lattice geometry alone."""
    tri = net.triangulation
    centre = {c: hand_power_centre(tri, c) for c in net.cells}
    return np.array([hand_facet_conductance(tri, f, centre[c0], centre[c1])
                     for f, (c0, c1) in zip(tri.facets, tri.facet_cells)])


def test_power_centres_equal_hand_values():
    """All pores, wall cells included: power centres from the lattice to 1e-12 a."""
    centers, radii, lo, hi = lattice()
    net = PoreNetwork.from_packing(centers, radii, lo, hi, MU)
    hand = np.array([hand_power_centre(net.triangulation, c) for c in net.cells])
    np.testing.assert_allclose(net.geometry["centre"][net.cells], hand, rtol=0,
                               atol=1e-12 * A_CELL)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_permeability_equals_hand_computed_network(axis):
    """Every throat conductance (interior and wall cells) from the lattice geometry
    agrees with the model to 1e-10; k = Q mu L / (A dp) from a dense solve of that
    hand network (1 Pa on the lo face, 0 on the hi face, a pore on both gets 1/2)
    equals flow.permeability to 1e-8 relative (two different linear solvers).
    Facets with 0, 1 and 2 wall vertices all occur."""
    centers, radii, lo, hi = lattice()
    k, out = permeability(centers, radii, lo, hi, axis=axis, viscosity=MU, full_output=True,
                          alpha=ALPHA)
    net = out["network"]
    g = hand_conductances(net)
    n_walls = (net.triangulation.facets >= net.triangulation.n_spheres).sum(axis=1)
    assert set(n_walls.tolist()) == {0, 1, 2}
    np.testing.assert_allclose(net.conductance, g, rtol=1e-10)
    n = net.n_pores
    lap = np.zeros((n, n))
    i, j = net.throats.T
    np.add.at(lap, (i, j), -g)
    np.add.at(lap, (j, i), -g)
    np.add.at(lap, (i, i), g)
    np.add.at(lap, (j, j), g)
    low, high = net.boundary[:, 2 * axis], net.boundary[:, 2 * axis + 1]
    assert not np.any(low & high)                              # no pore spans the box
    fixed = low | high
    p = low.astype(float)                                      # 1 Pa on lo, 0 on hi
    free = ~fixed
    p[free] = np.linalg.solve(lap[np.ix_(free, free)], -lap[np.ix_(free, fixed)] @ p[fixed])
    q = (lap @ p)[low].sum()                                   # inflow through the lo face
    side = M * A_CELL
    k_hand = q * MU * side / (side * side * 1.0)              # dp = 1 Pa
    assert k == pytest.approx(k_hand, rel=1e-8)
