"""Quasi-static two-phase drainage on the pore network (flow.two_phase) against YADE
2023.02a's UnsaturatedEngine on the same frozen 1 000-sphere packing
(tests/data/yade/unsaturated_drainage, README there: YADE's rules and conventions).

YADE's non-wetting reservoir is the ymax wall and its wetting reservoir the ymin wall, so
ours runs with ``inlet="y_hi", outlet="y_lo"``; θ = 0 (UnsaturatedEngine has no contact
angle). Saturations are compared over the cells YADE counts (no wall vertex), with the
void volume of each.

The comparison goes in two steps: YADE's rules, re-applied here to YADE's stored cells and
throat radii, reproduce YADE's curves to round-off; the same rules on our geometry with our
pore-body condition reproduce ours. The differences between the two models are so pinned
down one by one: the same MS-P throats inside, our exact pore-body radii (YADE's 2 % low),
our pore-body condition 2γ/R (YADE's γ/R never binds), our wall throats, our outlet.

References: Yuan & Chareyre (2017) CMAME 318, 1066 (the engine); Mayer & Stowe (1965)
J. Colloid Sci. 20, 893 and Princen (1969) J. Colloid Interface Sci. 30, 60 (MS-P entry
radius); Wilkinson & Willemsen (1983) J. Phys. A 16, 3365 (invasion percolation).
"""
import heapq
import json
import pathlib

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from coupling.box import face_index
from flow import PoreNetwork, two_phase
from flow.two_phase import NON_WETTING, TwoPhaseState, entry_pressures

DATA = pathlib.Path(__file__).parent / "data" / "yade" / "unsaturated_drainage"
GAMMA = 0.0728          # surface tension of the YADE run [N/m]
INLET, OUTLET = "y_hi", "y_lo"


def load_packing():
    path = DATA / "packing_N1000.txt"
    box = next(line for line in path.read_text().splitlines() if line.startswith("# box"))
    box = np.array(box.split("=")[1].split(), dtype=float)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


def yade_ids(tri, vertices):
    """YADE vertex ids (0..5 walls, 6.. spheres) of our triangulation vertices."""
    n = tri.n_spheres
    v = np.asarray(vertices)
    return np.where(v >= n, v - n, v + 6)


def load_case():
    """Our network of the packing, YADE's cells/throats/results and the maps between them."""
    centers, radii, lo, hi = load_packing()
    network = PoreNetwork.from_packing(centers, radii, lo, hi)
    tri = network.triangulation
    cells = np.genfromtxt(DATA / "cells.csv", delimiter=",", names=True)
    throats = np.genfromtxt(DATA / "throats.csv", delimiter=",", names=True)
    ours = {tuple(sorted(q)): p for p, q in enumerate(yade_ids(tri, tri.tetra[network.cells]))}
    pore = np.array([ours.get(tuple(sorted(int(row[f"v{k}"]) for k in range(4))), -1) for row in cells])
    facet = {tuple(sorted(f)): t for t, f in enumerate(yade_ids(tri, tri.facets))}
    throat = np.array([facet.get((int(a), int(b), int(c)), -1)
                       for a, b, c in zip(throats["v0"], throats["v1"], throats["v2"])])
    results = json.loads((DATA / "results.json").read_text())
    return dict(network=network, cells=cells, throats=throats, pore=pore, throat=throat,
                results=results)


@pytest.fixture(scope="module")
def case():
    return load_case()


def yade_saturation(case, phase):
    """Saturation over the cells YADE's getSaturation(False) counts, from our pore phases."""
    cells, pore = case["cells"], case["pore"]
    counted = (cells["fictious"] == 0) & (cells["imposed"] == 0)
    v = case["network"].void_volume[pore[counted]]
    wet = phase[pore[counted]] != NON_WETTING
    return float(v[wet].sum() / v.sum())


def test_same_pores_and_throats_as_yade(case):
    """Our regular triangulation of the packing is YADE's: every cell and facet matched by
    its vertex ids; void volumes agree to 1e-8 (interior cells; 4e-10 measured) and 1e-4
    (cells with wall vertices, YADE's wall-sphere approximation; 4e-5 measured)."""
    network, cells = case["network"], case["cells"]
    assert network.n_pores == len(cells) and (case["pore"] >= 0).all()
    assert network.n_throats == len(case["throats"]) and (case["throat"] >= 0).all()
    interior = cells["fictious"] == 0
    rel = network.void_volume[case["pore"]] / cells["void_volume"] - 1.0
    assert np.abs(rel[interior]).max() < 1e-8
    assert np.abs(rel).max() < 1e-4


def test_interior_entry_pressures_are_yade_msp(case):
    """The drainage entry pressure of every throat between three spheres is YADE's
    γ / r_MSP (Mayer–Stowe–Princen radius of the three spheres, θ = 0). YADE bisects r to
    1e-6 of the facet's inscribed radius, at most 1.8e-6 relative here (r_MSP ≥ 0.57 r_in):
    5e-6 allowed. Left out: the facets where YADE's bisection bracket fails and it falls back
    to the inscribed circle (r_YADE equal to the facet's inscribed radius; 1 of 9 541 here,
    where ours finds the MS-P root, 36 % smaller)."""
    throats = case["throats"]
    pe = entry_pressures(case["network"], GAMMA, 0.0)[case["throat"]]
    interior = throats["n_wall_vertices"] == 0
    fallback = interior & np.isclose(throats["throat_radius"], throats["inscribed_radius"],
                                     rtol=1e-8, atol=0.0)
    assert fallback.sum() <= 1e-3 * interior.sum()
    ok = interior & ~fallback
    np.testing.assert_allclose(pe[ok], GAMMA / throats["throat_radius"][ok], rtol=5e-6)
    # there YADE's radius is the upper end of the MS-P bracket: ours is never below it
    assert np.all(pe[fallback] >= GAMMA / throats["throat_radius"][fallback] * (1 - 5e-6))


def yade_rules(case, levels, body_factor=1.0, trapping=False, body_radius=None):
    """YADE's quasi-static invasion rules (README of the data folder) on YADE's own cells
    and throat radii: the ymax reservoir cells start non-wetting; at each level the
    non-wetting phase enters cell j through throat t while pc > γ/r_t and
    pc > body_factor γ/R_j (R_j: YADE's inscribed radius, or `body_radius`); with
    `trapping`, wetting cells cut off from the ymin reservoir cells are then frozen.
    Returns the non-wetting mask of YADE's cells at each level."""
    cells, throats = case["cells"], case["throats"]
    n = len(cells)
    a, b = throats["cell1"].astype(int), throats["cell2"].astype(int)
    imposed = cells["imposed"] == 1
    nw = cells["nw_reservoir"] == 1
    w_reservoir = imposed & ~nw
    body = body_factor * GAMMA / (cells["inscribed_radius"] if body_radius is None else body_radius)
    ends = np.concatenate([a, b])
    order = np.argsort(ends, kind="stable")
    other = np.concatenate([b, a])[order]
    entry = np.tile(GAMMA / throats["throat_radius"], 2)[order]
    start = np.searchsorted(ends[order], np.arange(n + 1))
    frozen = np.zeros(n, bool)
    out = []
    for pc in levels:
        stack = list(np.flatnonzero(nw))
        while stack:
            i = stack.pop()
            for m in range(start[i], start[i + 1]):
                j = other[m]
                if not (nw[j] or imposed[j] or frozen[j]) and pc > entry[m] and pc > body[j]:
                    nw[j] = True
                    stack.append(j)
        if trapping:
            wet = ~nw
            link = wet[a] & wet[b]
            graph = coo_matrix((np.ones(link.sum()), (a[link], b[link])), shape=(n, n))
            _, label = connected_components(graph, directed=False)
            frozen |= wet & ~np.isin(label, np.unique(label[w_reservoir]))
        out.append(nw.copy())
    return np.array(out)


def yade_rules_entry(case, body_factor=1.0, body_radius=None):
    """Without trapping, YADE's rules invade cell j at the lowest pc of a path from the ymax
    reservoir cells whose every step t -> j asks max(γ/r_t, body_factor γ/R_j): the minimax
    path value (a Dijkstra search with max in place of +), per YADE cell (0: reservoir)."""
    cells, throats = case["cells"], case["throats"]
    n = len(cells)
    imposed = cells["imposed"] == 1
    body = body_factor * GAMMA / (cells["inscribed_radius"] if body_radius is None else body_radius)
    neighbours = [[] for _ in range(n)]
    for i, j, pe in zip(throats["cell1"].astype(int), throats["cell2"].astype(int),
                        GAMMA / throats["throat_radius"]):
        neighbours[i].append((j, pe))
        neighbours[j].append((i, pe))
    best = np.full(n, np.inf)
    heap = [(0.0, int(i)) for i in np.flatnonzero(cells["nw_reservoir"] == 1)]
    best[cells["nw_reservoir"] == 1] = 0.0
    while heap:
        p, i = heapq.heappop(heap)
        if p > best[i]:
            continue
        for j, pe in neighbours[i]:
            q = max(p, pe, body[j])
            if not imposed[j] and q < best[j]:
                best[j] = q
                heapq.heappush(heap, (q, j))
    return best


def counted_saturation(case, nw_cells):
    """Saturation over the cells YADE counts, from non-wetting masks of YADE's cells."""
    cells = case["cells"]
    counted = (cells["fictious"] == 0) & (cells["imposed"] == 0)
    v = cells["void_volume"][counted]
    return np.array([v[~m[counted]].sum() / v.sum() for m in np.atleast_2d(nw_cells)])


def drained(case, levels, trapping):
    """Our drainage at `levels`: saturations over YADE's counted cells and the non-wetting
    mask of YADE's cells at each level."""
    state = TwoPhaseState(case["network"], GAMMA, 0.0, inlet=INLET, outlet=OUTLET, trapping=trapping)
    s, masks = [], []
    for pc in levels:
        state.drain(pc)
        s.append(yade_saturation(case, state.phase))
        masks.append(state.phase[case["pore"]] == NON_WETTING)
    return np.array(s), np.array(masks)


def pc_at(saturation, pressures, targets):
    """Lowest of the (ascending) pressures at which the saturation is below each target."""
    saturation = np.asarray(saturation)
    return np.array([pressures[np.argmax(saturation < t)] for t in targets])


def our_inscribed_radii(case):
    """Our pore-body radius of each YADE cell [m] (0 for flat cells: no body condition)."""
    r = two_phase.inscribed_radii(case["network"])[case["pore"]]
    return np.where(r > 0, r, np.inf)


def with_our_throats(case):
    """`case` with YADE's throat radii replaced by γ / our entry pressure (same facets)."""
    throats = case["throats"].copy()
    throats["throat_radius"] = GAMMA / entry_pressures(case["network"], GAMMA, 0.0)[case["throat"]]
    return dict(case, throats=throats)


@pytest.mark.parametrize("run, trapping", [("trapping", True), ("no_trapping", False)])
def test_yade_rules_reproduce_yade(case, run, trapping):
    """The rules of the README, applied to YADE's stored cells and throat radii, give YADE's
    40-level drainage curves to round-off (1.2e-12 measured), and so does the minimax path
    value without trapping: the references of the tests below are YADE's."""
    ref = case["results"]["runs"][run]
    s_yade = np.array(ref["drainage_pc_saturation"])[:, 1]
    nw = yade_rules(case, ref["levels"], trapping=trapping)
    np.testing.assert_allclose(counted_saturation(case, nw), s_yade, atol=1e-9)
    if not trapping:
        best = yade_rules_entry(case)
        nw = np.array([best < pc for pc in ref["levels"]])
        np.testing.assert_allclose(counted_saturation(case, nw), s_yade, atol=1e-9)


def test_inscribed_radii_exceed_yade(case):
    """Pore-body radius R_j (the sphere tangent to the cell's four spheres): ours is the
    exact 3-D Apollonius radius; YADE's getCellInSphereRadius (Mackay's determinant,
    stepped up from below and stopped at a 1e-3 relative step) is below it, by 2 % (median)
    and at most 8 % here in the cells without wall vertices."""
    cells = case["cells"]
    ours = our_inscribed_radii(case)
    interior = (cells["fictious"] == 0) & np.isfinite(ours)
    ratio = ours[interior] / cells["inscribed_radius"][interior]
    assert ratio.min() >= 1.0 - 1e-9 and ratio.max() < 1.1
    assert 1.005 < np.median(ratio) < 1.05


def test_air_entry_explained_by_the_pore_body_condition(case):
    """Air-entry value (pc at S = 0.5 over YADE's counted cells, no trapping; 600 levels,
    1.4 Pa apart). Ours asks pc >= 2γ/R_j of the invaded pore's inscribed sphere besides
    the throat entry; YADE asks pc > γ/R_j, which never binds. So ours lies above YADE's
    (372 against 306 Pa, +21 %). YADE's own rules run on our geometry (our throat entry
    pressures: the same MS-P values inside, mirror-plane MS-P throats at the walls where
    YADE takes the inscribed circle; our exact R_j) with our pore-body condition 2γ/R_j give
    ours within 2 % at S = 0.95 ... 0.1 (1 % measured: the rest is our inlet pores, entered
    from the reservoir at 2γ/R_j where YADE's inlet layer is the reservoir, and ">=" against
    YADE's ">")."""
    levels = np.linspace(80.0, 900.0, 600)
    targets = [0.95, 0.9, 0.7, 0.5, 0.3, 0.1]
    s_ours, _ = drained(case, levels, False)
    ours = pc_at(s_ours, levels, targets)
    best = yade_rules_entry(case)
    yade = pc_at(counted_saturation(case, [best < pc for pc in levels]), levels, targets)
    best = yade_rules_entry(with_our_throats(case), 2.0, our_inscribed_radii(case))
    rules = pc_at(counted_saturation(case, [best < pc for pc in levels]), levels, targets)
    assert np.all(ours > yade)
    assert 1.1 < ours[3] / yade[3] < 1.35
    np.testing.assert_allclose(ours, rules, rtol=0.02)


def test_pore_phases_match_yade_rules(case):
    """Pore by pore, without trapping, at YADE's 40 levels: at least 97 % of the counted
    void volume has the phase YADE's rules give it on our geometry with our pore-body
    condition (as in test_air_entry_explained_by_the_pore_body_condition)."""
    ref = case["results"]["runs"]["no_trapping"]
    _, nw_ours = drained(case, ref["levels"], False)
    nw_rules = yade_rules(with_our_throats(case), ref["levels"], body_factor=2.0,
                          body_radius=our_inscribed_radii(case))
    cells = case["cells"]
    counted = (cells["fictious"] == 0) & (cells["imposed"] == 0)
    v = cells["void_volume"][counted]
    agree = np.array([v[(a == b)[counted]].sum() / v.sum() for a, b in zip(nw_ours, nw_rules)])
    assert agree.min() > 0.97, agree.min()


def trapping_runs(case):
    ref = case["results"]["runs"]["trapping"]
    levels = ref["levels"]
    state = TwoPhaseState(case["network"], GAMMA, 0.0, inlet=INLET, outlet=OUTLET, trapping=True)
    network = case["network"]
    outlet = network.boundary[:, face_index(OUTLET)]
    # the pores next to the outlet layer (which never drains, reservoir_layer=True)
    t = network.throats
    near = np.zeros(network.n_pores, dtype=bool)
    near[t[outlet[t[:, 0]], 1]] = True
    near[t[outlet[t[:, 1]], 0]] = True
    near &= ~outlet
    s_ours, reached = [], []
    for pc in levels:
        state.drain(pc)
        s_ours.append(yade_saturation(case, state.phase))
        reached.append(bool((state.phase[near] == NON_WETTING).any()))
    rules = yade_rules(with_our_throats(case), levels, body_factor=2.0, trapping=True,
                       body_radius=our_inscribed_radii(case))
    return np.array(s_ours), counted_saturation(case, rules), np.array(reached)


def test_trapped_drainage_matches_yade_rules_before_breakthrough(case):
    """With trapping, up to the last level before the non-wetting phase reaches a pore next
    to the outlet layer (13 of YADE's 40 levels, S down to 0.93), our saturation is that of YADE's rules on
    our geometry (as in test_air_entry_explained_by_the_pore_body_condition, trapping
    checked after each level as YADE does) within 0.005 (6e-4 measured; ours traps event
    by event, finer than once per level)."""
    s_ours, s_rules, reached = trapping_runs(case)
    before = ~np.cumsum(reached).astype(bool)
    assert before.sum() >= 10
    assert s_ours[before].min() < 0.95
    np.testing.assert_allclose(s_ours[before], s_rules[before], atol=0.005)


def test_residual_saturation_close_to_yade_rules(case):
    """Residual wetting saturation after the 40 levels, with trapping: within 0.05 of YADE's
    rules on our geometry. Both keep the layer of pores on the outlet wall as the wetting
    reservoir (``reservoir_layer=True``); with ``reservoir_layer=False`` the drainage stops
    at S = 0.62 of the counted cells, once every outlet pore is non-wetting."""
    s_ours, s_rules, _ = trapping_runs(case)
    assert abs(s_ours[-1] - s_rules[-1]) < 0.05


def yade_imbibition_rules(case, levels):
    """YADE's imbibition without trapping (README): from the fully drained state of
    `yade_rules` at the top level, pc lowered through `levels` in reverse; the wetting
    phase refills non-wetting cell j next to a wetting cell through throat t while
    pc < γ/R_j and pc < γ/r_t. Returns the non-wetting mask of YADE's cells at each level."""
    cells, throats = case["cells"], case["throats"]
    n = len(cells)
    a, b = throats["cell1"].astype(int), throats["cell2"].astype(int)
    imposed = cells["imposed"] == 1
    nw = yade_rules(case, levels)[-1]
    body = GAMMA / cells["inscribed_radius"]
    ends = np.concatenate([a, b])
    order = np.argsort(ends, kind="stable")
    other = np.concatenate([b, a])[order]
    entry = np.tile(GAMMA / throats["throat_radius"], 2)[order]
    start = np.searchsorted(ends[order], np.arange(n + 1))
    out = []
    for pc in list(levels)[::-1]:
        stack = list(np.flatnonzero(~nw))
        while stack:
            i = stack.pop()
            for m in range(start[i], start[i + 1]):
                j = other[m]
                if nw[j] and not imposed[j] and pc < body[j] and pc < entry[m]:
                    nw[j] = False
                    stack.append(j)
        out.append(nw.copy())
    return np.array(out)


def test_yade_imbibition_rules_reproduce_yade(case):
    """YADE refills a pore when pc < γ/R_j (and < γ/r_t): these rules on YADE's data give
    its imbibition curve without trapping to round-off (1.2e-12 measured)."""
    ref = case["results"]["runs"]["no_trapping"]
    s_yade = np.array(ref["imbibition_pc_saturation"])[:, 1]
    nw = yade_imbibition_rules(case, ref["levels"])
    np.testing.assert_allclose(counted_saturation(case, nw), s_yade, atol=1e-9)


def test_imbibition_refills_earlier_than_yade(case):
    """Imbibition without trapping, back down YADE's 40 levels: ours refills pore j below
    2γ/R_j (the sphere inscribed in the pore, Haines), YADE below γ/R_j with its R_j up to
    8 % smaller, so ours is at least as wet as YADE at every level and passes S = 0.5 at a
    higher capillary pressure (YADE: S = 0.60 at the level where ours is 0.99)."""
    ref = case["results"]["runs"]["no_trapping"]
    levels = ref["levels"]
    s_yade = np.array(ref["imbibition_pc_saturation"])[:, 1]
    state = TwoPhaseState(case["network"], GAMMA, 0.0, inlet=INLET, outlet=OUTLET, trapping=False)
    for pc in levels:
        state.drain(pc)
    s_ours = []
    for pc in levels[::-1]:
        state.imbibe(pc)
        s_ours.append(yade_saturation(case, state.phase))
    s_ours = np.array(s_ours)
    assert np.all(s_ours >= s_yade - 1e-9)
    assert np.argmax(s_ours > 0.5) < np.argmax(s_yade > 0.5)
