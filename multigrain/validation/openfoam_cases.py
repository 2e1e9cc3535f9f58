r"""Validation case of the OpenFOAM participant (``coupling.openfoam``): Ergun's fixed bed.

Air is driven by an inlet pressure through a fixed bed of 1 mm spheres that
fills a column (2 x 2 x 6 cells of 1 cm, fluid fraction 0.45, the same number
of particles in every cell) with DPMFoam. The pressure drop that Ergun's
equation gives at the superficial velocity read back from OpenFOAM is compared
with the imposed one; the error falls as the flow reaches its steady state
(the sequence: the simulated time).

.. math:: \frac{\Delta p}{H} = 150\frac{\mu (1-\varepsilon)^2}{\varepsilon^3 d^2} U_s
    + 1.75\frac{\rho (1-\varepsilon)}{\varepsilon^3 d} U_s^2

Needs DPMFoam on ``PATH`` (``coupling.openfoam.openfoam_available``); else the
case is reported as not run.

References
----------
.. [1] Ergun, S. (1952). Fluid flow through packed columns. Chem. Eng. Prog. 48:89-94.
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
