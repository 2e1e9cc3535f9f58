r"""Validation cases of the unsaturated models (``flow.two_phase``, ``dem_core.capillary``).

* ``drainage_cubic_lattice``: a simple cubic lattice of equal touching spheres, whose
  every throat is the square section of four spheres, drains at that square's
  Mayer-Stowe-Princen entry pressure. Reference: the MSP force balance of the square
  throat, :math:`\gamma A_{nw}(r)/r = \gamma (L_{nw}(r) + L_{ns}(r)\cos\theta)` with
  :math:`P_e = \gamma/r` (Mason & Morrow 1991), written out and solved here
  (:func:`square_throat_entry_radius`), independently of :mod:`flow.two_phase`. The
  compared value is the largest relative error of the throats' entry pressures, or
  infinity if the lattice does not drain between 0.99 and 1.01 :math:`P_e`; lattices of
  3, 4 and 6 spheres a side, at :math:`\theta = 0` and :math:`\pi/3`.
* ``capillary_bridge_touching``: the Laplace-Young bridge between two equal touching
  spheres and between a sphere and a plane, against the exact limits of a vanishing
  liquid volume, :math:`F = 2\pi R\gamma\cos\theta` and :math:`4\pi R\gamma\cos\theta`
  (Fisher 1926; Israelachvili 2011, ch. 17), at liquid volumes falling to
  :math:`10^{-8} R^3`, the smallest the table holds: the error shrinks as the filling
  angle, about :math:`V^{1/4}`.

References
----------
.. [1] Mason, G., Morrow, N. R. (1991). Capillary behavior of a perfectly wetting liquid
       in irregular triangular tubes. J. Colloid Interface Sci. 141:262-274.
.. [2] Fisher, R. A. (1926). On the capillary forces in an ideal soil. J. Agric. Sci.
       16:492-505.
"""
from __future__ import annotations

import math

import numpy as np

from . import Case, Curve, Result, register


def square_throat_entry_radius(contact_angle, radius):
    r"""MSP meniscus radius [m] of the square throat of four touching spheres of ``radius`` [m].

    The non-wetting region of the square section (side :math:`2R`) is bounded by four
    corner menisci of radius :math:`r` centred at :math:`d = \sqrt{R^2 + r^2 + 2Rr\cos\theta}`
    from both spheres of their corner; the throat is entered at the root of
    :math:`A_{nw}(r) - r\,(L_{nw}(r) + L_{ns}(r)\cos\theta)` between the half gap and the
    inscribed circle :math:`(\sqrt2 - 1)R`; the entry pressure is :math:`\gamma/r`.
    ``contact_angle`` [rad].
    """
    from scipy.optimize import brentq

    theta, big_r = float(contact_angle), float(radius)

    def acos(x):
        return math.acos(max(-1.0, min(1.0, x)))

    def balance(r):
        d = math.sqrt(big_r ** 2 + r * r + 2 * big_r * r * math.cos(theta))
        h = math.sqrt(d * d - big_r ** 2)
        eps = acos(big_r / d)
        delta = acos((big_r ** 2 + d * d - r * r) / (2 * big_r * d))
        eta = acos((r * r + d * d - big_r ** 2) / (2 * r * d))
        beta, psi = eps - delta, math.pi - 2 * eps - 2 * eta
        corner = big_r * h - big_r * d * math.sin(delta) - big_r ** 2 * beta - 0.5 * psi * r * r
        area = (4 - math.pi) * big_r ** 2 - 4 * corner
        return area - r * (4 * r * psi + 4 * big_r * (math.pi / 2 - 2 * beta) * math.cos(theta))

    return brentq(balance, 1e-6 * big_r, (math.sqrt(2) - 1) * big_r, xtol=1e-15)


def _lattice_network(n, radius):
    from flow import PoreNetwork

    g = (np.arange(n) + 0.5) * 2 * radius
    centers = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    return PoreNetwork.from_packing(centers, np.full(len(centers), radius), (0, 0, 0),
                                    (2 * radius * n,) * 3)


def _lattice(quick: bool) -> Result:
    from flow import TwoPhaseState

    gamma, radius = 0.072, 1e-3
    sizes = [3, 4] if quick else [3, 4, 6]
    errors, curves = [], []
    for theta in (0.0, math.pi / 3):
        pe = gamma / square_throat_entry_radius(theta, radius)
        worst = []
        for n in sizes:
            state = TwoPhaseState(_lattice_network(n, radius), gamma, theta)
            entry = state.entry_pressure[state.entry_pressure > 0]
            error = float(np.abs(entry / pe - 1.0).max())
            state.drain(0.99 * pe)
            wet_before = state.saturation(boundary=False)
            state.drain(1.01 * pe)
            outlet = state.network.boundary[:, state.outlet]
            drained = bool(np.all(state.phase[~outlet] == 1))
            worst.append(error if wet_before == 1.0 and drained else math.inf)
        errors.append(worst)
        curves.append(Curve(sizes, [pe] * len(sizes), f"MSP of the square throat, θ = {theta:.3g}",
                            reference=True))
        curves.append(Curve(sizes, [pe * (1 + e) if math.isfinite(e) else math.nan for e in worst],
                            f"largest throat entry pressure, θ = {theta:.3g}"))
    per_size = [max(a, b) for a, b in zip(*errors)]
    return Result(per_size[-1], sizes, per_size, "spheres per side", curves,
                  "spheres per side", "entry pressure [Pa]",
                  f"R = 1 mm, γ = 0.072 N/m: every lattice throat at the square's MSP pressure "
                  f"(largest error {per_size[-1]:.1e}), the interior wet at 0.99 Pe and every pore "
                  f"but the outlet layer drained at 1.01 Pe")


register(Case(
    name="drainage_cubic_lattice", package="flow",
    model="flow.TwoPhaseState on simple cubic lattices of touching spheres",
    reference="Mayer-Stowe-Princen entry pressure of the square throat of four spheres",
    citation="Mason & Morrow (1991), J. Colloid Interface Sci. 141:262.",
    compared="max |P_e / P_e,MSP - 1| over the throats (inf if the lattice does not drain at "
             "1.01 P_e)",
    tolerance=0.01, run=_lattice))


def _touching(quick: bool) -> Result:
    from dem_core.capillary import bridge_model

    volumes = [1e-4, 1e-6, 1e-8] if quick else [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    errors, curves = [], []
    for theta in (0.0, 0.5):
        model = bridge_model("laplace_young", contact_angle=theta, mode="volume")
        for ratio, limit, label in ((1.0, 2 * math.pi, "two spheres"), (0.0, 4 * math.pi, "plane")):
            f = np.array([float(np.asarray(model.force(0.0, v, ratio)[0])) for v in volumes])
            exact = limit * math.cos(theta)
            errors.append(np.abs(f / exact - 1.0))
            curves.append(Curve(np.log10(volumes), f / exact, f"{label}, θ = {theta:g}"))
    curves.append(Curve(np.log10(volumes), [1.0] * len(volumes), "vanishing-volume limit",
                        reference=True))
    worst = np.max(np.array(errors), axis=0)
    return Result(float(worst[-1]), volumes, [float(e) for e in worst], "V / R^3", curves,
                  "log10(V / R^3)", "F / (k π R γ cos θ), k = 2 (spheres) or 4 (plane)",
                  f"touching bridges from our Laplace-Young tables: error {worst[0]:.2%} at "
                  f"V = {volumes[0]:g} R^3 down to {worst[-1]:.2%} at {volumes[-1]:g} R^3")


register(Case(
    name="capillary_bridge_touching", package="dem_core",
    model="dem_core.capillary.bridge_model('laplace_young'), touching spheres and sphere-plane",
    reference="F = 2πRγ cos θ (two spheres), 4πRγ cos θ (sphere-plane) as V -> 0",
    citation="Fisher (1926), J. Agric. Sci. 16:492; Israelachvili (2011), Intermolecular and "
             "Surface Forces, ch. 17.",
    compared="max |F / F_limit - 1| at the smallest volume",
    tolerance=0.01, run=_touching))
