"""Walls of the flow domain: wall-throat treatments, the flow box, clamping, the
homogeneous model (flow.conductance, flow.network, flow.permeability), checked
against the physics of a mirror plane and against YADE 2023.02a's FlowEngine
(tests/data/yade/permeability_walls, tests/data/yade/permeability_homogeneous)."""
import json
import pathlib
import warnings

import numpy as np
import pytest

from flow import FlowParticipant, PackingWarning, PoreNetwork, permeability
from flow.conductance import YADE_SLIP_FACTORS, yade_global_conductance
from flow.geometry import pore_geometry
from flow.permeability import YADE_FLOWENGINE
from flow.solver import StokesSolver
from flow.triangulation import FACES, box_gaps, regular_triangulation, sphere_extent_box

DATA = pathlib.Path(__file__).parent / "data" / "yade"
WALLS = DATA / "permeability_walls"
HOMOGENEOUS = DATA / "permeability_homogeneous"
MU = 1e-3                   # viscosity of the YADE runs [Pa s]
GAP = 0.5e-3                # wall gap of the N300_gap0.5mm case [m]

#: network options of each YADE run (README of tests/data/yade/permeability_walls)
YADE_CLAMP = dict(min_ratio=1e-4, max_ratio=100.0, clamp_reference="yade_global")
YADE_RUNS = {
    "slip_wallbox": dict(wall_throats="yade_slip", **YADE_CLAMP),
    "noslip_wallbox": dict(wall_throats="no_slip", **YADE_CLAMP),
    "slip_maxmin": dict(wall_throats="yade_slip", box_at_spheres=True, **YADE_CLAMP),
    "noslip_maxmin": dict(wall_throats="no_slip", box_at_spheres=True, **YADE_CLAMP),
    "slip_wallbox_noclamp": dict(wall_throats="yade_slip"),
    "slip_wallbox_meanKStat": dict(wall_throats="yade_slip", cap_at_mean=True, **YADE_CLAMP),
}


def load(tag):
    """Centres, radii, wall box of a stored packing (``N100``, ``N300``, ``N1000``)."""
    path = WALLS / f"packing_{tag}.txt"
    box = next(line for line in path.read_text().splitlines() if line.startswith("# box"))
    box = np.array(box.split("=")[1].split(), dtype=float)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


def results():
    return json.loads((WALLS / "results.json").read_text())["packings"]


def throats(folder, tri):
    """The rows of ``folder/throats_N100.csv`` and our facet index of each row."""
    rows = np.genfromtxt(folder / "throats_N100.csv", delimiter=",", names=True, skip_header=2)
    n = tri.n_spheres
    ours = {tuple(sorted(int(v) - n if v >= n else int(v) + 6 for v in f)): i
            for i, f in enumerate(tri.facets)}           # YADE ids: 0..5 walls, 6.. spheres
    index = np.array([ours[tuple(sorted((int(a), int(b), int(c))))]
                      for a, b, c in zip(rows["v0"], rows["v1"], rows["v2"])])
    return rows, index


def mirrored(centers, radii, lo, hi, copies=3):
    """``copies`` mirror images of the packing along each axis (the walls become
    mirror planes inside the larger packing)."""
    c, r, hi = centers.copy(), radii.copy(), np.array(hi, dtype=float)
    for a in range(3):
        width = hi[a] - lo[a]
        parts = []
        for k in range(copies):
            x = c.copy()
            x[:, a] = (lo[a] + (k + 1) * width - (x[:, a] - lo[a]) if k % 2
                       else x[:, a] + k * width)
            parts.append(x)
        c, r = np.concatenate(parts), np.tile(r, copies)
        hi[a] = lo[a] + copies * width
    return c, r, lo, hi


def darcy(network, axis=1):
    """Permeability [m²] of a network along ``axis`` (1 Pa across the box)."""
    solver = StokesSolver(network)
    solver.set_face_pressure(2 * axis, 1.0)
    solver.set_face_pressure(2 * axis + 1, 0.0)
    solver.solve()
    tri = network.triangulation
    span = tri.hi - tri.lo
    q = solver.face_fluxes()[FACES[2 * axis]]
    return q * network.viscosity * span[axis] / np.prod(np.delete(span, axis))


@pytest.fixture(scope="module")
def mirror_pair():
    """The 100-sphere packing in its walls and its 3 x 3 x 3 mirror images (2 700 spheres)."""
    c, r, lo, hi = load("N100")
    small = regular_triangulation(c, r, lo, hi)
    large = regular_triangulation(*mirrored(c, r, lo, hi))
    return (small, pore_geometry(small)), (large, pore_geometry(large))


def test_default_wall_treatment_gives_the_permeability_far_from_walls(mirror_pair):
    """A wall that is a symmetry plane is invisible: the packing and its mirror
    images across all six walls (3 x 3 x 3 copies, 2 700 spheres) have the same
    permeability in the continuum. In the large packing two thirds of the wall
    planes are interior (throats between a sphere and its image), so a wall
    treatment biased by e changes K of the small packing by e and of the large one
    by e/3. The default ("symmetry") agrees within 2 %, i.e. |e| < 3 % ("a few per
    cent"; the remaining difference is the discretisation: the cells across a
    mirror plane are tetrahedra between a sphere and its image, the cells at a
    wall are prisms onto it). Chareyre et al. (2012), Transp. Porous Media 94,
    595-615 (walls as symmetry planes)."""
    (small, gs), (large, gl) = mirror_pair
    k_walls = darcy(PoreNetwork(small, MU, geometry=gs))
    k_far = darcy(PoreNetwork(large, MU, geometry=gl))
    assert abs(k_walls / k_far - 1.0) < 0.02


def test_yade_slip_treatment_depends_on_the_walls(mirror_pair):
    """YADE's slipBoundary=True divides the hydraulic radius of wall throats by
    2^(1/4) and 4^(1/4) on top of their half/quarter area: on the same mirror test
    the walled packing comes out 15-20 % below its mirror images (e of about -25 %),
    so it is not the wall-independent treatment."""
    (small, gs), (large, gl) = mirror_pair
    ratio = (darcy(PoreNetwork(small, MU, geometry=gs, wall_throats="yade_slip"))
             / darcy(PoreNetwork(large, MU, geometry=gl, wall_throats="yade_slip")))
    assert 0.75 < ratio < 0.9


def test_yade_slip_is_the_symmetry_conductance_over_root_two_and_two():
    """Same geometry, only the wall throats change: 1/sqrt(2) with one wall vertex,
    1/2 with two (the square of YADE_SLIP_FACTORS), interior throats identical."""
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    g = pore_geometry(tri)
    ratio = (PoreNetwork(tri, MU, geometry=g, wall_throats="yade_slip").conductance
             / PoreNetwork(tri, MU, geometry=g).conductance)
    m = g["n_wall_vertices"]
    for walls, factor in ((0, 1.0), (1, YADE_SLIP_FACTORS[0] ** 2), (2, YADE_SLIP_FACTORS[1] ** 2)):
        np.testing.assert_allclose(ratio[m == walls], factor, rtol=1e-12)
    assert YADE_SLIP_FACTORS[0] ** 2 == pytest.approx(2 ** -0.5)


def test_throat_wall_footprints_tile_each_face():
    """The throat regions tile the box and the power centres of wall cells lie on
    the walls, so the footprints of all throat regions on a wall add up to its area
    (to rounding)."""
    c, r, lo, hi = load("N100")
    g = pore_geometry(regular_triangulation(c, r, lo, hi))
    span = hi - lo
    area = np.repeat([span[1] * span[2], span[0] * span[2], span[0] * span[1]], 2)
    np.testing.assert_allclose(g["throat_wall_surface"].sum(axis=0), area, rtol=1e-10)


@pytest.mark.parametrize("tag", ["N100", "N300", "N300_gap0.5mm",
                                 pytest.param("N1000", marks=pytest.mark.slow)])
def test_yade_named_options_reproduce_yade_permeability(tag):
    """Every YADE run of results.json (slip / no slip, wall box / sphere extents,
    default clamp / none / meanKStat) within 2e-4. YADE's wall spheres are finite
    (our geometry is their infinite limit) and per-throat conductances differ by up
    to 5e-4 on wall throats (the next test); in K this averages to <= 3e-5 here."""
    packing = results()[tag]
    c, r, lo, hi = load(tag.split("_")[0])
    if tag.endswith("gap0.5mm"):
        lo, hi = lo - GAP, hi + GAP
    for run, options in YADE_RUNS.items():
        if run not in packing["runs"]:
            continue
        yade = packing["runs"][run]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PackingWarning)     # the gaps of N300_gap0.5mm
            k = permeability(c, r, lo, hi, viscosity=MU, hydraulic_radius="voronoi_edge", **options)
        expected = yade["K_sphere_extent_box_m2" if "maxmin" in run else "K_wallbox_m2"]
        assert k == pytest.approx(expected, rel=2e-4), run


def test_yade_flowengine_preset_is_yade_default_run():
    """YADE_FLOWENGINE = FlowEngine's defaults (slip_maxmin run of results.json)."""
    c, r, lo, hi = load("N100")
    k = permeability(c, r, lo, hi, viscosity=MU, **YADE_FLOWENGINE)
    assert k == pytest.approx(results()["N100"]["runs"]["slip_maxmin"]["K_sphere_extent_box_m2"],
                              rel=2e-4)


@pytest.mark.parametrize("run, column, options", [
    ("slip_wallbox", "k_slip", dict(wall_throats="yade_slip")),
    ("noslip_wallbox", "k_noslip", dict(wall_throats="no_slip", open_faces=("y_lo", "y_hi"))),
])
def test_yade_named_options_reproduce_yade_throat_conductances(run, column, options):
    """Per throat of the 100-sphere packing (throats_N100.csv: all 1 036 throats,
    the clamped ones included) within 1e-3: interior throats agree within 1.3e-4
    and throats with wall vertices within 5e-4, the wall geometry of YADE being that
    of finite wall spheres. Exception: where a sphere crosses the opposite edge of
    the facet, YADE adds back the circular segment beyond that edge to the fluid
    area (its checkSphereFacetOverlap) and we do not (flow.geometry's sectors);
    those throats (one here, unclamped only without slip) agree within 3 %."""
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    network = PoreNetwork(tri, MU, hydraulic_radius="voronoi_edge", **YADE_CLAMP, **options)
    rows, index = throats(WALLS, tri)
    ours, yade = network.conductance[index], rows[column]
    crossing = np.zeros(index.size, dtype=bool)
    real = np.all(tri.facets[index] < tri.n_spheres, axis=1)
    p, rad = tri.centers[tri.facets[index[real]]], tri.radii[tri.facets[index[real]]]
    for k in range(3):                                   # sphere k beyond the edge opposite it
        a, b = p[:, (k + 1) % 3], p[:, (k + 2) % 3]
        edge = b - a
        t = ((p[:, k] - a) * edge).sum(1) / (edge * edge).sum(1)
        dist = np.linalg.norm(p[:, k] - a - t[:, None] * edge, axis=1)
        crossing[np.flatnonzero(real)] |= (dist < rad[:, k]) & (t > 0) & (t < 1)
    assert crossing.sum() < 0.02 * index.size
    np.testing.assert_allclose(ours[~crossing], yade[~crossing], rtol=1e-3)
    np.testing.assert_allclose(ours[crossing], yade[crossing], rtol=3e-2)
    floor = results()["N100"]["runs"][run]["clamping_observed"]["k_min"]
    assert network.clamp_value[0] == pytest.approx(floor, rel=1e-4)


def test_default_throat_region_differs_from_yade_only_where_the_power_segment_misses_the_facet():
    """hydraulic_radius="volume" (two pyramids facet -> power centres) and
    "voronoi_edge" (YADE's tetrahedra facet edge -> power centres) cover the same
    region when the segment between the two power centres crosses the facet; the
    interior throats where it does agree to 1e-9."""
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    g = pore_geometry(tri, edge_region=True)
    interior = np.flatnonzero(g["n_wall_vertices"] == 0)
    p = tri.centers[tri.facets[interior]]
    a, b = g["centre"][tri.facet_cells[interior, 0]], g["centre"][tri.facet_cells[interior, 1]]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ha, hb = ((a - p[:, 0]) * normal).sum(1), ((b - p[:, 0]) * normal).sum(1)
    x = a + (b - a) * (ha / (ha - hb))[:, None]                 # where the segment meets the plane
    inside = ha * hb < 0
    for i, j in ((0, 1), (1, 2), (2, 0)):                        # same side of every edge
        side = (np.cross(p[:, j] - p[:, i], x - p[:, i]) * normal).sum(1)
        inside &= side > 0
    rh_volume = g["hydraulic_radius_volume"][interior]
    rh_edge = (g["throat_fluid_volume_edge"] / g["throat_solid_surface_edge"])[interior]
    np.testing.assert_allclose(rh_volume[inside], rh_edge[inside], rtol=1e-9)
    assert inside.mean() > 0.5 and not np.allclose(rh_volume[~inside], rh_edge[~inside])


def test_yade_global_conductance_is_the_clamp_reference_yade_used():
    """The floor of YADE's clamp, k_min = minKdivKmean * globalK, gives globalK; ours
    from the same geometry within 1e-4, with slip (sphere surfaces) and without (the
    lateral wall surfaces added)."""
    c, r, lo, hi = load("N100")
    g = pore_geometry(regular_triangulation(c, r, lo, hi), edge_region=True)
    observed = results()["N100"]["runs"]
    phi, chi = g["throat_fluid_volume_edge"], g["throat_solid_surface_edge"]
    walls = g["throat_wall_surface"][:, [0, 1, 4, 5]].sum(axis=1)
    for run, surface in (("slip_wallbox", chi), ("noslip_wallbox", chi + walls)):
        implied = observed[run]["clamping_observed"][
            "globalK_implied_if_k_min_is_minKdivKmean_x_globalK"]
        assert yade_global_conductance(g["length"], phi, surface, MU) == pytest.approx(implied,
                                                                                      rel=1e-4)


def test_clamp_references_mean_and_yade_global():
    """The same ratios give a band around the mean conductance ("mean", ours) or
    around YADE's globalK, which is about 170 times the mean interior conductance
    on this packing, so YADE's floor lifts many more throats."""
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    g = pore_geometry(tri)
    raw = PoreNetwork(tri, MU, geometry=g).conductance
    mean = PoreNetwork(tri, MU, geometry=g, min_ratio=1e-4, max_ratio=100.0)
    np.testing.assert_array_equal(mean.conductance, np.clip(raw, 1e-4 * raw.mean(),
                                                            100 * raw.mean()))
    yade = PoreNetwork(tri, MU, geometry=g, min_ratio=1e-4, clamp_reference="yade_global")
    lifted_mean = np.count_nonzero(mean.conductance > raw)
    lifted_yade = np.count_nonzero(yade.conductance > raw)
    assert lifted_yade > 0.1 * raw.size > 10 * max(lifted_mean, 1)
    assert yade.clamp_value[0] > 100 * raw[g["n_wall_vertices"] == 0].mean() * 1e-4


def test_cap_at_mean_caps_at_the_unclamped_mean():
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    raw = PoreNetwork(tri, MU).conductance
    capped = PoreNetwork(tri, MU, cap_at_mean=True).conductance
    np.testing.assert_array_equal(capped, np.minimum(raw, raw.mean()))


@pytest.mark.parametrize("tag", ["N100", "N300"])
def test_homogeneous_model_is_the_continuum_and_yade(tag):
    """g = c A / L is the exact two-point flux on the power diagram (the line between
    two power centres is normal to their facet), so a box of the continuum has
    K = c mu to rounding (1e-12); YADE's negative permeabilityFactor gives the same
    within 1e-5 (its wall spheres are finite: its own K is 0.999996 c mu)."""
    c, r, lo, hi = load(tag)
    conductivity = 1e-6
    reference = json.loads((HOMOGENEOUS / "results.json").read_text())["packings"][tag]["runs"]
    k = permeability(c, r, lo, hi, viscosity=MU, conductance_model="homogeneous",
                     conductivity=conductivity)
    assert k == pytest.approx(conductivity * MU, rel=1e-12)
    assert k == pytest.approx(reference["noclamp"]["K_wallbox_m2"], rel=1e-5)
    clamped = permeability(c, r, lo, hi, viscosity=MU, conductance_model="homogeneous",
                           conductivity=conductivity, **YADE_CLAMP)
    assert clamped == pytest.approx(reference["clamp"]["K_wallbox_m2"], rel=1e-5)


def test_homogeneous_throat_conductances_are_yade():
    """Per throat (N100, 1 036 throats) within 1e-3 of YADE's -m A / L."""
    c, r, lo, hi = load("N100")
    tri = regular_triangulation(c, r, lo, hi)
    network = PoreNetwork(tri, MU, conductance_model="homogeneous", conductivity=1e-6)
    rows, index = throats(HOMOGENEOUS, tri)
    np.testing.assert_allclose(network.conductance[index], rows["k"], rtol=1e-3)


def test_flow_box_at_the_spheres_ignores_the_wall_gaps():
    """boundaryUseMaxMin: with the faces at the sphere extents the 0.5 mm gaps do
    not matter (the same triangulation as without gaps), as in YADE."""
    c, r, lo, hi = load("N300")
    gapped = permeability(c, r, lo - GAP, hi + GAP, viscosity=MU, box_at_spheres=True)
    assert gapped == permeability(c, r, lo, hi, viscosity=MU, box_at_spheres=True)
    _, out = permeability(c, r, lo, hi, viscosity=MU, box_at_spheres=("x_lo", 3), full_output=True)
    tri = out["network"].triangulation
    smin, smax = sphere_extent_box(c, r)
    assert (tri.lo[0], tri.hi[1]) == (smin[0], smax[1])
    assert (tri.hi[0], tri.lo[1], tri.lo[2], tri.hi[2]) == (hi[0], lo[1], lo[2], hi[2])


def test_wide_gaps_warn_naming_face_and_gap():
    """Gaps of 0.5 mm (0.4 mean radii) along the flow raise K many times; the warning
    names each face and its gap. The compacted packing itself (spheres pressing into
    the walls) does not warn, nor a gap on the outlet face (in series with the
    packing, it changes K by a few per cent)."""
    c, r, lo, hi = load("N300")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PackingWarning)
        k = permeability(c, r, lo, hi, viscosity=MU)
    hi2 = hi.copy()
    hi2[2] += GAP
    with pytest.warns(PackingWarning,
                      match=r"gaps wider than 0\.01 mean radii .* at z_hi 0\.000\d+ m"):
        k_gap = permeability(c, r, lo, hi2, viscosity=MU)
    assert k_gap > 2 * k
    outlet = hi.copy()
    outlet[1] += GAP                          # a reservoir layer in series: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", PackingWarning)
        assert permeability(c, r, lo, outlet, viscosity=MU) == pytest.approx(k, rel=0.1)
    assert box_gaps(c, r, lo, hi2)[5] == pytest.approx(GAP + box_gaps(c, r, lo, hi)[5])


def test_flow_participant_passes_the_wall_options():
    """FlowParticipant: box_at_spheres moves the flow box to the sphere extents and
    the network options reach PoreNetwork; a box with gaps warns once."""
    c, r, lo, hi = load("N100")
    flow = FlowParticipant(c, r, lo - GAP, hi + GAP, box_at_spheres=True, wall_throats="yade_slip",
                           hydraulic_radius="voronoi_edge", **YADE_CLAMP)
    flow.set_face_pressure("y_lo", 1.0)
    flow.set_face_pressure("y_hi", 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PackingWarning)
        flow.step(1e-3)
    tri = flow.network.triangulation
    np.testing.assert_array_equal(np.stack([tri.lo, tri.hi]), np.stack(sphere_extent_box(c, r)))
    q = flow.face_fluxes()["y_lo"]
    span = tri.hi - tri.lo
    k = q * MU * span[1] / (span[0] * span[2])
    assert k == pytest.approx(results()["N100"]["runs"]["slip_maxmin"]["K_sphere_extent_box_m2"],
                              rel=2e-4)
    gapped = FlowParticipant(c, r, lo - GAP, hi + GAP)
    gapped.set_face_pressure("y_lo", 1.0)
    gapped.set_face_pressure("y_hi", 0.0)
    with pytest.warns(PackingWarning, match=r"flow: at step 0, the flow box leaves gaps .* x_lo"):
        gapped.step(1e-3)
