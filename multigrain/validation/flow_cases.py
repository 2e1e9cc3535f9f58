r"""Validation cases of the pore-scale flow (``flow``).

* ``terzaghi_consolidation``: the compressible pore pressure of a slender rigid
  column drained at one end (:class:`flow.TransientSolver`) is Terzaghi's
  consolidation problem with the storage :math:`\phi/K_f` of the fluid:
  :math:`c = k K_f/(\mu\phi)`, ``k`` from :func:`flow.permeability` of the same
  packing; the degree of consolidation :math:`U(T) = 1 - \bar p/p_0` against
  :func:`flow.terzaghi.degree`, at finer and finer packings (more pores along
  the column, smaller time steps).
* ``permeability_kozeny_carman``: the Darcy permeability of the dense packings
  stored in ``tests/data/yade/permeability_walls`` (100, 300, 1000 spheres)
  against Kozeny-Carman with the Sauter diameter, within a factor of 2
  (Chareyre et al. 2012 report agreement of this order).
* ``permeability_yade``: the same packings with YADE's named options against
  the permeabilities YADE 2023.02a's FlowEngine computed (stored numbers).

References
----------
.. [1] Terzaghi, K. (1943). Theoretical Soil Mechanics. Wiley, ch. XIII.
.. [2] Carman, P. C. (1937). Fluid flow through granular beds. Trans. Inst. Chem.
       Eng. 15:150-166.
.. [3] Chareyre, B., Cortis, A., Catalano, E., Barthélemy, E. (2012). Pore-scale
       modeling of viscous flow and induced forces in dense sphere packings.
       Transp. Porous Media 94:595-615.
"""
from __future__ import annotations

import json
import math
import pathlib
import warnings

import numpy as np

from . import Case, Curve, NotRun, Result, register

#: YADE reference data of the repository (an installed copy without tests/ has none)
DATA = pathlib.Path(__file__).resolve().parents[2] / "tests" / "data" / "yade"
WATER_K = 2.2e9                  # fluid bulk modulus [Pa]
VISCOSITY = 1e-3                 # [Pa s]


def load_yade_packing(tag):
    """Centres (n, 3), radii (n,) and wall box ``lo, hi`` [m] of ``packing_<tag>.txt`` in
    ``tests/data/yade/permeability_walls`` (``# box`` header line: the walls)."""
    path = DATA / "permeability_walls" / f"packing_{tag}.txt"
    if not path.is_file():
        raise NotRun(f"not run: stored YADE packing {path} not found (a source checkout has it)")
    box = next(line for line in path.read_text().splitlines() if line.startswith("# box"))
    box = np.array(box.split("=")[1].split(), dtype=float)
    data = np.loadtxt(path)
    return data[:, :3], data[:, 3], box[:3], box[3:]


# ---------------------------------------------------------------- Terzaghi
def _column(scale, seed=1):
    from dem_core.packing import random_cloud
    from flow import PackingWarning, permeability

    lo, hi = np.zeros(3), np.array([1.0e-2, 3.0e-3, 3.0e-3])
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(2e-4 * scale, 3e-4 * scale),
                                  seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)      # a loose cloud: intended
        k, out = permeability(centers, radii, lo, hi, axis="x", viscosity=VISCOSITY, full_output=True)
    return lo, hi, out["network"], k, len(radii)


def _terzaghi(quick: bool) -> Result:
    from flow import TransientSolver, terzaghi

    scales = [1.5, 1.0, 0.7] + ([] if quick else [0.5])
    errors, last = [], None
    for scale in scales:
        lo, hi, net, k, n = _column(scale)
        length = hi[0] - lo[0]
        c = k * WATER_K / (VISCOSITY * net.porosity())
        solver = TransientSolver(net, WATER_K, pressure=1.0)
        solver.set_face_pressure("x_lo", 0.0)
        dt_factor = 0.004 * scale
        dt = dt_factor * length ** 2 / c
        times, degree = [], []
        while len(times) * dt_factor < 1.0:
            solver.step(dt)
            times.append(c * solver.time / length ** 2)
            degree.append(1.0 - solver.mean_pressure())
        times, degree = np.array(times), np.array(degree)
        window = times >= 0.02
        reference = terzaghi.degree(times[window])
        errors.append(float(np.abs(degree[window] - reference).max()))
        last = (times, degree, n, net.n_pores)
    times, degree, n, n_pores = last
    t_ref = np.linspace(0.0, 1.0, 200)
    return Result(errors[-1], scales, errors, "sphere size / 0.25 mm", [
        Curve(t_ref, terzaghi.degree(t_ref), "Terzaghi (1943)", reference=True),
        Curve(times[::10], degree[::10], f"multigrain, {n} spheres, {n_pores} pores")],
        "time factor T = c t / H^2", "degree of consolidation U",
        "rigid column 10 x 3 x 3 mm, drained at x = 0, p0 = 1 Pa; c = k K_f / (mu phi) with the "
        "network's own k; error = max |U - U_Terzaghi| for T in [0.02, 1]")


register(Case(
    name="terzaghi_consolidation", package="flow",
    model="TransientSolver (compressible PFV) in a column drained at one end",
    reference="Terzaghi's degree of consolidation U(T) (flow.terzaghi)",
    citation="Terzaghi, K. (1943). Theoretical Soil Mechanics. Wiley, ch. XIII.",
    compared="max |U - U_Terzaghi| over T in [0.02, 1]",
    tolerance=0.03, run=_terzaghi))


# --------------------------------------------------------- Kozeny-Carman
def _kozeny_carman(quick: bool) -> Result:
    from flow import permeability

    tags = ["N100", "N300"] + ([] if quick else ["N1000"])
    sizes, errors, ours, kc = [], [], [], []
    for tag in tags:
        centers, radii, lo, hi = load_yade_packing(tag)
        k, out = permeability(centers, radii, lo, hi, axis="y", viscosity=VISCOSITY, full_output=True)
        phi = out["network"].porosity()
        d = 2.0 * (radii ** 3).sum() / (radii ** 2).sum()
        k_kc = d ** 2 * phi ** 3 / (180.0 * (1.0 - phi) ** 2)
        sizes.append(len(radii))
        errors.append(abs(math.log(k / k_kc)))
        ours.append(k)
        kc.append(k_kc)
    return Result(errors[-1], sizes, errors, "spheres", [
        Curve(sizes, kc, "Kozeny-Carman (Sauter diameter, box porosity)", reference=True),
        Curve(sizes, ours, "multigrain flow.permeability")],
        "spheres", "permeability [m^2]",
        f"dense packings between walls (YADE's inputs), flow along y: k / k_KC = "
        f"{', '.join(f'{a / b:.3f}' for a, b in zip(ours, kc))}; tolerance log(2): a factor of 2")


register(Case(
    name="permeability_kozeny_carman", package="flow",
    model="flow.permeability of dense random packings (100-1000 spheres)",
    reference="Kozeny-Carman k = d^2 phi^3 / (180 (1 - phi)^2)",
    citation=("Carman (1937), Trans. Inst. Chem. Eng. 15:150; Chareyre et al. (2012), "
              "Transp. Porous Media 94:595."),
    compared="|ln(k / k_KC)|",
    tolerance=math.log(2.0), run=_kozeny_carman))


# -------------------------------------------------------------------- YADE
#: YADE FlowEngine runs and our options that name its settings
YADE_RUNS = {
    "slip_wallbox": dict(wall_throats="yade_slip", min_ratio=1e-4, max_ratio=100.0,
                         clamp_reference="yade_global"),
    "noslip_wallbox": dict(wall_throats="no_slip", min_ratio=1e-4, max_ratio=100.0,
                           clamp_reference="yade_global"),
}


def _permeability_yade(quick: bool) -> Result:
    from flow import permeability

    path = DATA / "permeability_walls" / "results.json"
    if not path.is_file():
        raise NotRun(f"not run: stored YADE results {path} not found (a source checkout has them)")
    yade = json.loads(path.read_text())["packings"]
    tags = ["N100", "N300"] + ([] if quick else ["N1000"])
    sizes, errors, ours, theirs = [], [], [], []
    for tag in tags:
        centers, radii, lo, hi = load_yade_packing(tag)
        worst = 0.0
        for run, options in YADE_RUNS.items():
            k = permeability(centers, radii, lo, hi, axis="y", viscosity=VISCOSITY,
                             hydraulic_radius="voronoi_edge", **options)
            k_yade = yade[tag]["runs"][run]["K_wallbox_m2"]
            worst = max(worst, abs(k / k_yade - 1.0))
            ours.append(k)
            theirs.append(k_yade)
        sizes.append(len(radii))
        errors.append(worst)
    line = [min(theirs) * 0.9, max(theirs) * 1.1]
    return Result(max(errors), sizes, errors, "spheres", [
        Curve(line, line, "YADE 2023.02a FlowEngine (parity line)", reference=True),
        Curve(theirs, ours, "multigrain, YADE's options (slip and no slip)")],
        "YADE permeability [m^2]", "multigrain permeability [m^2]",
        "stored FlowEngine numbers (tests/data/yade/permeability_walls): slipBoundary True and "
        "False, flow box at the walls, YADE's clamping; value = the largest relative error")


register(Case(
    name="permeability_yade", package="flow",
    model="flow.permeability with YADE's named options (wall_throats, clamping, voronoi_edge)",
    reference="YADE 2023.02a FlowEngine permeabilities (stored)",
    citation=("Chareyre et al. (2012), Transp. Porous Media 94:595; YADE 2023.02a, numbers in "
              "tests/data/yade/permeability_walls/results.json."),
    compared="max rel. error of k",
    tolerance=2e-4, run=_permeability_yade))


# ------------------------------------------------- coupled DEM + PFV oedometer
#: the coupled study, an example of the repository (an installed copy without examples/ has none)
OEDOMETER = pathlib.Path(__file__).resolve().parents[2] / "examples" / "oedometer_consolidation.py"


def _oedometer(quick: bool) -> Result:
    import importlib.util

    from flow import terzaghi

    if not OEDOMETER.is_file():
        raise NotRun(f"not run: the study {OEDOMETER} not found (a source checkout has it)")
    spec = importlib.util.spec_from_file_location("oedometer_consolidation", OEDOMETER)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    res = study.run(t_end=2.0)
    checks = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5]
    errors = []
    for t in checks:
        i = study.at(res, t)
        expected = terzaghi.degree(res["time_factor"][i])[0]
        errors.append(abs(res["U"][i] - expected) / expected)
    t_ref = np.linspace(0.0, 2.0, 200)
    return Result(max(errors), checks, errors, "time factor T (one coupled run)", [
        Curve(t_ref, terzaghi.degree(t_ref), "Terzaghi (1943)", reference=True),
        Curve(res["time_factor"][::20], res["U"][::20], "multigrain DEM + PFV oedometer")],
        "time factor T = c_v t / H^2", "degree of consolidation U",
        f"examples/oedometer_consolidation.py: {study.N_SPHERES} spheres, c_v predicted from the "
        f"measured k and drained modulus (nothing fitted); Skempton B {res['skempton']:.3f}; "
        "value = the largest relative error of U at T = 0.05 ... 1.5")


register(Case(
    name="terzaghi_oedometer", package="flow",
    model="DEM skeleton + compressible PFV (FlowParticipant) coupled in an oedometer (the example study)",
    reference="Terzaghi's degree of consolidation with c_v from the measured k and M",
    citation=("Terzaghi, K. (1943). Theoretical Soil Mechanics. Wiley, ch. XIII; Biot, M. A. "
              "(1941), J. Appl. Phys. 12:155."),
    compared="max |U / U_Terzaghi - 1| for T in [0.05, 1.5]",
    tolerance=0.1, run=_oedometer, quick=False))
