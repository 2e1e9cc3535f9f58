r"""Validation cases of the OpenFOAM participant (``coupling.openfoam``).

``openfoam_ergun_bed``: air is driven by an inlet pressure through a fixed bed of 1 mm spheres that
fills a column (2 x 2 x 6 cells of 1 cm, fluid fraction 0.45, the same number
of particles in every cell) with DPMFoam. The pressure drop that Ergun's
equation gives at the superficial velocity read back from OpenFOAM is compared
with the imposed one; the error falls as the flow reaches its steady state
(the sequence: the simulated time).

.. math:: \frac{\Delta p}{H} = 150\frac{\mu (1-\varepsilon)^2}{\varepsilon^3 d^2} U_s
    + 1.75\frac{\rho (1-\varepsilon)}{\varepsilon^3 d} U_s^2

``openfoam_settling``: a 0.5 mm glass bead settling in water (Re ~ 35), DEM and
DPMFoam two-way coupled through :class:`coupling.CouplingManager` (the fluid force
on the bead from the drag law, the bead's momentum source in the fluid), reaches
the drag law's terminal velocity (:func:`coupling.openfoam.terminal_velocity`);
the error falls as the transient dies out (the sequence: coupling windows).

Both need DPMFoam on ``PATH`` (``coupling.openfoam.openfoam_available``); else
they are reported as not run.

References
----------
.. [1] Ergun, S. (1952). Fluid flow through packed columns. Chem. Eng. Prog. 48:89-94.
.. [2] Wen, C. Y., Yu, Y. H. (1966). Mechanics of fluidization. Chem. Eng. Prog. Symp.
       Ser. 62:100-111; Schiller, L., Naumann, A. (1933). Z. Ver. Dtsch. Ing. 77:318.
"""
from __future__ import annotations

import math
import tempfile

import numpy as np

from . import Case, Curve, NotRun, Result, register

AIR = dict(density=1.2, viscosity=1.8e-5)      # [kg/m^3], [Pa s]
DIAMETER, CELL, N_LAYERS = 1e-3, 0.01, 6        # [m], [m], cells along the flow
PRESSURE_DROP = 80.0                            # [Pa]


def fixed_bed(d, eps_target, h, n_layers, seed=0):
    """Particle centres (n, 3) [m] at random positions, the same number in each of the
    ``2 x 2 x n_layers`` cells of side ``h`` (a uniform fluid fraction), and that fraction."""
    vp = math.pi / 6 * d ** 3
    n_cell = int(round((1 - eps_target) * h ** 3 / vp))
    rng = np.random.default_rng(seed)
    x = np.concatenate([np.array([i, j, k]) * h + rng.uniform(0.02 * h, 0.98 * h, (n_cell, 3))
                        for k in range(n_layers) for j in range(2) for i in range(2)])
    return x, 1 - n_cell * vp / h ** 3


def _ergun_bed(quick: bool) -> Result:
    from coupling.openfoam import OpenFOAMParticipant, ergun_pressure_gradient, openfoam_available

    if not openfoam_available():
        raise NotRun("not run: DPMFoam not on PATH (OpenFOAM is not installed)")
    x, eps = fixed_bed(DIAMETER, 0.45, CELL, N_LAYERS)
    windows = 3 if quick else 6
    times, errors, dps = [], [], []
    with tempfile.TemporaryDirectory(prefix="multigrain-validate-") as folder:
        of = OpenFOAMParticipant(f"{folder}/bed", len(x), box=((0, 0, 0), (2 * CELL, 2 * CELL, N_LAYERS * CELL)),
                                 cells=(2, 2, N_LAYERS), inlet_pressure=PRESSURE_DROP, cfd_dt=1e-3,
                                 gravity=(0, 0, -9.81), **AIR)
        of.exchange.write("position", x)
        of.exchange.write("radius", np.full(len(x), DIAMETER / 2))
        for _ in range(windows):
            of.step(0.01)
            alpha = of.exchange.read("porosity")
            us = float(np.mean(of.exchange.read("fluid_velocity")[:, 2] * alpha))
            dp = ergun_pressure_gradient(us, eps, DIAMETER, **AIR) * N_LAYERS * CELL
            times.append(0.01 * (len(times) + 1))
            dps.append(dp)
            errors.append(abs(dp / PRESSURE_DROP - 1.0))
    return Result(errors[-1], times, errors, "simulated time [s]", [
        Curve([times[0], times[-1]], [PRESSURE_DROP] * 2, "imposed pressure drop", reference=True),
        Curve(times, dps, "Ergun at the DPMFoam superficial velocity")],
        "simulated time [s]", "pressure drop [Pa]",
        f"air through a fixed bed of {len(x)} spheres d = 1 mm, fluid fraction {eps:.3f}, "
        f"column 2 x 2 x {N_LAYERS} cells of 1 cm, inlet {PRESSURE_DROP:g} Pa")


register(Case(
    name="openfoam_ergun_bed", package="coupling.openfoam",
    model="OpenFOAMParticipant (DPMFoam), fixed bed driven by an inlet pressure",
    reference="Ergun's pressure drop at the measured superficial velocity",
    citation="Ergun, S. (1952). Fluid flow through packed columns. Chem. Eng. Prog. 48:89-94.",
    compared="|dp_Ergun / dp - 1|",
    tolerance=0.05, run=_ergun_bed))


# ---------------------------------------------------------------- settling
WINDOW = 4e-3                    # coupling window [s]


def settling(folder, law, windows, record=None, **options):
    """A 0.5 mm glass bead (2500 kg/m^3) released at rest in water in a 3 x 3 x 5 column
    of 2 cm cells, DEM (soft contact-free material, ~20 steps per window) and DPMFoam
    coupled for ``windows`` windows of :data:`WINDOW`; ``record`` (a list) receives
    ``(time [s], vertical velocity [m/s])`` after every DEM step. ``options`` go to
    :class:`~coupling.openfoam.OpenFOAMParticipant`. Returns ``(scene, participant,
    terminal velocity of the drag law [m/s])``."""
    from coupling import CouplingManager
    from coupling.openfoam import OpenFOAMParticipant, terminal_velocity
    from dem_core import Material, Scene

    d, rp, rho, mu, h = 0.5e-3, 2500.0, 1000.0, 1e-3, 0.02
    of = OpenFOAMParticipant(f"{folder}/settle", 1, box=((0, 0, 0), (3 * h, 3 * h, 5 * h)), cells=(3, 3, 5),
                             density=rho, viscosity=mu, phase="water", drag=law, cfd_dt=2e-3, **options)
    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres([[1.5 * h, 1.5 * h, 4.5 * h]], d / 2, Material(1e3, 0.3, rp, 0.3))
    if record is not None:
        scene.add_callback(lambda s: record.append((s.time, float(s.particles.velocity[0, 2]))))
    couplings = [("dem", "position", "openfoam", "position"), ("dem", "velocity", "openfoam", "velocity"),
                 ("dem", "radius", "openfoam", "radius"), ("openfoam", "fluid_force", "dem", "external_force")]
    m = CouplingManager([scene, of], couplings, window=WINDOW)
    m.run(n_windows=windows, progress=False)
    return scene, of, terminal_velocity(law, d, rp, rho, mu)


def _settling(quick: bool) -> Result:
    from coupling.openfoam import openfoam_available

    if not openfoam_available():
        raise NotRun("not run: DPMFoam not on PATH (OpenFOAM is not installed)")
    windows = 16 if quick else 24
    record = []
    with tempfile.TemporaryDirectory(prefix="multigrain-validate-") as folder:
        _, _, vt = settling(folder, "wen_yu", windows, record)
    data = np.array(record)
    time, speed = data[:, 0], -data[:, 1]
    sizes = list(range(4, windows + 1, 4))
    errors = [abs(speed[np.searchsorted(time, n * WINDOW * (1 - 1e-9))] / vt - 1.0) for n in sizes]
    return Result(errors[-1], sizes, errors, "coupling windows", [
        Curve([0.0, time[-1] * 1e3], [vt * 1e3] * 2, "terminal velocity of the Wen-Yu law", reference=True),
        Curve(time[::4] * 1e3, speed[::4] * 1e3, "multigrain DEM + DPMFoam")],
        "time [ms]", "settling speed [mm/s]",
        f"0.5 mm glass bead in water, Wen-Yu drag, {windows} windows of {WINDOW * 1e3:g} ms: "
        f"{speed[-1] * 1e3:.4g} mm/s against {vt * 1e3:.4g} mm/s")


register(Case(
    name="openfoam_settling", package="coupling.openfoam",
    model="DEM + OpenFOAMParticipant (DPMFoam) two-way coupled by the CouplingManager: one settling bead",
    reference="terminal velocity of the drag law (Wen-Yu / Schiller-Naumann)",
    citation=("Wen, Yu (1966), Chem. Eng. Prog. Symp. Ser. 62:100; Schiller, Naumann (1933), "
              "Z. Ver. Dtsch. Ing. 77:318."),
    compared="|v / v_terminal - 1|",
    tolerance=0.03, run=_settling))
