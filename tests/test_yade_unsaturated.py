"""Quasi-static two-phase drainage on the pore network (flow.two_phase) against YADE
2023.02a's UnsaturatedEngine on the same frozen 1 000-sphere packing
(tests/data/yade/unsaturated_drainage, README there: YADE's rules and conventions).

YADE's non-wetting reservoir is the ymax wall and its wetting reservoir the ymin wall, so
ours runs with ``inlet="y_hi", outlet="y_lo"``; θ = 0 (UnsaturatedEngine has no contact
angle). Saturations are compared over the cells YADE counts (no wall vertex), with the
void volume of each.

References: Yuan & Chareyre (2017) CMAME 318, 1066 (the engine); Mayer & Stowe (1965)
J. Colloid Sci. 20, 893 and Princen (1969) J. Colloid Interface Sci. 30, 60 (MS-P entry
radius).
"""
import json
import pathlib

import numpy as np
import pytest

from flow import PoreNetwork

two_phase = pytest.importorskip("flow.two_phase")
NON_WETTING, TwoPhaseState, entry_pressures = (two_phase.NON_WETTING, two_phase.TwoPhaseState,
                                               two_phase.entry_pressures)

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


@pytest.fixture(scope="module")
def case():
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
    5e-6 allowed."""
    throats = case["throats"]
    pe = entry_pressures(case["network"], GAMMA, 0.0)[case["throat"]]
    interior = throats["n_wall_vertices"] == 0
    np.testing.assert_allclose(pe[interior], GAMMA / throats["throat_radius"][interior], rtol=5e-6)


def drained(case, levels, trapping):
    state = TwoPhaseState(case["network"], GAMMA, 0.0, inlet=INLET, outlet=OUTLET, trapping=trapping)
    out = []
    for pc in levels:
        state.drain(pc)
        out.append(yade_saturation(case, state.phase))
    return np.array(out), state


@pytest.mark.parametrize("run, trapping", [("trapping", True), ("no_trapping", False)])
def test_drainage_curve_close_to_yade(case, run, trapping):
    """Primary drainage at YADE's 40 levels: the saturation over YADE's counted cells stays
    within 0.05 of YADE's at every level. The models differ only at the walls (YADE takes the
    inscribed circle of a wall facet as its throat radius, its reservoirs are the cells that
    touch the y walls, and it also asks pc > γ/R of the invaded pore's inscribed sphere), so
    the interior front differs where a path along a wall opens earlier or later."""
    ref = case["results"]["runs"][run]
    levels = np.array(ref["levels"])
    s_yade = np.array(ref["drainage_pc_saturation"])[:, 1]
    s_ours, _ = drained(case, levels, trapping)
    assert np.all(np.diff(s_ours) <= 1e-12)                 # monotonic
    assert np.abs(s_ours - s_yade).max() < 0.05


def test_air_entry_close_to_yade(case):
    """The capillary pressure at which half the counted void volume is drained (the
    drainage curve's steep part, the air-entry value of the sample) agrees with YADE's
    within 5 %: YADE's jump lies between two of its levels 18 Pa apart (6 % of 300 Pa), so
    both are interpolated linearly between the levels around S = 0.5."""
    ref = case["results"]["runs"]["trapping"]
    levels = np.array(ref["levels"])
    s_yade = np.array(ref["drainage_pc_saturation"])[:, 1]
    s_ours, _ = drained(case, levels, True)
    half = [np.interp(0.5, s[::-1], levels[::-1]) for s in (s_ours, s_yade)]
    assert half[0] == pytest.approx(half[1], rel=0.05)


def test_pore_phases_match_yade(case):
    """Pore by pore: at every level, at least 95 % of the counted void volume has the phase
    YADE gives it (``first_nw_level`` of cells.csv)."""
    ref = case["results"]["runs"]["trapping"]
    cells, pore = case["cells"], case["pore"]
    counted = (cells["fictious"] == 0) & (cells["imposed"] == 0)
    v = case["network"].void_volume[pore[counted]]
    first = cells["first_nw_level"][counted]
    state = TwoPhaseState(case["network"], GAMMA, 0.0, inlet=INLET, outlet=OUTLET, trapping=True)
    for k, pc in enumerate(ref["levels"]):
        state.drain(pc)
        yade_nw = (first >= 0) & (first <= k)
        ours_nw = state.phase[pore[counted]] == NON_WETTING
        agree = v[yade_nw == ours_nw].sum() / v.sum()
        assert agree > 0.95, (k, pc, agree)
