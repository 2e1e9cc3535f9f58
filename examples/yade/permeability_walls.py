"""YADE's permeability of a wall-bounded packing (FlowEngine), in our words.

Shows: the Darcy permeability of the packings YADE 2023.02a measured
(``tests/data/yade/permeability_walls``: 100, 300 and 1 000 spheres densified
between six walls, and the 300-sphere one with 0.5 mm gaps to its walls), flow
along y, computed with each named treatment of the walls:

* ``wall_throats="symmetry"`` (our default): a wall is a mirror plane;
* YADE's runs with the options that name its settings: ``wall_throats="yade_slip"``
  (``slipBoundary=True``) or ``"no_slip"`` (``False``), ``box_at_spheres``
  (``boundaryUseMaxMin``), ``min_ratio=1e-4, max_ratio=100,
  clamp_reference="yade_global"`` (``clampKValues`` around YADE's ``globalK``),
  ``cap_at_mean`` (``meanKStat``), all with YADE's throat region
  (``hydraulic_radius="voronoi_edge"``);

and prints ours against YADE's numbers with the relative error. Then the physics
check that decides the default: the permeability of a packing with walls against
that of the same packing far from walls, its 3 x 3 x 3 mirror images across the
walls (a wall that is a symmetry plane is invisible there). ``symmetry`` agrees
within 2 %, ``yade_slip`` is 15-20 % low.

Writes ``results/yade_permeability_walls/permeability.csv`` (one row per packing
and treatment: ours, YADE's, relative error).
"""
import json
import os
import pathlib
import warnings

import numpy as np

from flow import FACES, PackingWarning, PoreNetwork, StokesSolver, permeability
from flow.geometry import pore_geometry
from flow.triangulation import regular_triangulation

SMOKE = os.environ.get("MULTIGRAIN_SMOKE") == "1"

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "yade" / "permeability_walls"
PACKINGS = ["N100"] if SMOKE else ["N100", "N300", "N1000", "N300_gap0.5mm"]
MIRRORED = ["N100"] if SMOKE else ["N100", "N300"]
VISCOSITY = 1e-3                 # the YADE runs [Pa s]
GAP = 0.5e-3                     # wall gap of the N300_gap0.5mm case [m]
OUT = os.path.join("results", "yade_permeability_walls")

YADE_CLAMP = dict(min_ratio=1e-4, max_ratio=100.0, clamp_reference="yade_global")
RUNS = {   # YADE run name: our options (the run names of results.json)
    "slip_wallbox": dict(wall_throats="yade_slip", **YADE_CLAMP),
    "noslip_wallbox": dict(wall_throats="no_slip", **YADE_CLAMP),
    "slip_maxmin": dict(wall_throats="yade_slip", box_at_spheres=True, **YADE_CLAMP),
    "noslip_maxmin": dict(wall_throats="no_slip", box_at_spheres=True, **YADE_CLAMP),
    "slip_wallbox_noclamp": dict(wall_throats="yade_slip"),
    "slip_wallbox_meanKStat": dict(wall_throats="yade_slip", cap_at_mean=True, **YADE_CLAMP),
}


def load(tag):
    """Centres, radii [m] and wall box [m] of a stored packing."""
    path = DATA / f"packing_{tag.split('_')[0]}.txt"
    box = next(line for line in path.read_text().splitlines() if line.startswith("# box"))
    box = np.array(box.split("=")[1].split(), dtype=float)
    data = np.loadtxt(path)
    lo, hi = box[:3], box[3:]
    if tag.endswith("gap0.5mm"):
        lo, hi = lo - GAP, hi + GAP
    return data[:, :3], data[:, 3], lo, hi


def mirrored(centers, radii, lo, hi, copies=3):
    """``copies`` mirror images of the packing along each axis."""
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


def darcy(network):
    """k [m²] along y of a network (1 Pa across, the other faces no-flow)."""
    solver = StokesSolver(network)
    solver.set_face_pressure("y_lo", 1.0)
    solver.set_face_pressure("y_hi", 0.0)
    solver.solve()
    tri = network.triangulation
    span = tri.hi - tri.lo
    return solver.face_fluxes()[FACES[2]] * network.viscosity * span[1] / (span[0] * span[2])


def main():
    if SMOKE:
        print("smoke run (MULTIGRAIN_SMOKE=1): the 100-sphere packing only")
    yade = json.loads((DATA / "results.json").read_text())["packings"]
    rows = []
    for tag in PACKINGS:
        centers, radii, lo, hi = load(tag)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PackingWarning)   # the gapped box warns, on purpose
            k_ours = permeability(centers, radii, lo, hi, viscosity=VISCOSITY)
        print(f"\n{tag}: {len(radii)} spheres, k along y with wall_throats='symmetry' "
              f"(default) = {k_ours:.5e} m^2")
        print(f"  {'YADE run':24s} {'ours [m^2]':>12s} {'YADE [m^2]':>12s} {'rel. error':>10s}")
        rows.append((tag, "symmetry", k_ours, float("nan"), float("nan")))
        for run, options in RUNS.items():
            if run not in yade[tag]["runs"]:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PackingWarning)
                k = permeability(centers, radii, lo, hi, viscosity=VISCOSITY,
                                 hydraulic_radius="voronoi_edge", **options)
            reference = yade[tag]["runs"][run]
            k_yade = reference["K_sphere_extent_box_m2" if "maxmin" in run else "K_wallbox_m2"]
            error = k / k_yade - 1.0
            rows.append((tag, run, k, k_yade, error))
            print(f"  {run:24s} {k:12.5e} {k_yade:12.5e} {error:+10.1e}")

    print("\nwall independence: k with walls / k of the 3 x 3 x 3 mirror images "
          "(the walls become interior symmetry planes)")
    for tag in MIRRORED:
        centers, radii, lo, hi = load(tag)
        small = regular_triangulation(centers, radii, lo, hi)
        large = regular_triangulation(*mirrored(centers, radii, lo, hi))
        gs, gl = pore_geometry(small), pore_geometry(large)
        for treatment in ("symmetry", "yade_slip"):
            ratio = (darcy(PoreNetwork(small, VISCOSITY, geometry=gs, wall_throats=treatment))
                     / darcy(PoreNetwork(large, VISCOSITY, geometry=gl, wall_throats=treatment)))
            print(f"  {tag} ({len(radii)} and {27 * len(radii)} spheres), "
                  f"wall_throats={treatment!r:12s}: {ratio:.4f} ({ratio - 1:+.1%})")

    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, "permeability.csv")
    with open(path + ".tmp", "w") as f:
        f.write("packing,treatment,k_ours_m2,k_yade_m2,relative_error\n")
        for tag, run, k, k_yade, error in rows:
            f.write(f"{tag},{run},{k:.8e},{k_yade:.8e},{error:.3e}\n")
    os.replace(path + ".tmp", path)           # complete or absent, never half written
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
