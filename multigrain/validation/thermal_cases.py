r"""Validation cases of heat transport (``thermal``).

* ``heat_chain``: a chain of ``n`` touching spheres (:class:`thermal.ThermalParticipant`,
  explicit), one end raised from :math:`T_0` to :math:`T_1`, the other held at
  :math:`T_0`, against the Fourier series of the 1-D heat equation with the
  chain's own diffusivity :math:`D = g\,s^2/(m c_p)` (contact conductance
  ``g``, centre spacing ``s``); longer chains (finer discretisations of the
  same rod) converge to it.
* ``heat_rod_yade``: YADE's conduction rod (166 spheres, ends held at 300 K from
  400 K) against the temperatures YADE 2023.02a's ThermalEngine printed (stored).

References
----------
.. [1] Carslaw, H. S., Jaeger, J. C. (1959). Conduction of Heat in Solids. OUP, §3.3.
.. [2] Caulk, R., Sholtès, L., Krzaczek, M., Chareyre, B. (2020). A pore-scale
       thermo-hydro-mechanical model for particulate systems. Comput. Methods Appl.
       Mech. Eng. 372:113292 (YADE's ThermalEngine).
"""
from __future__ import annotations

import json
import math

import numpy as np

from . import Case, Curve, NotRun, Result, register
from .flow_cases import DATA

RADIUS = 1e-3                         # [m]
SOLID = dict(density=2500.0, heat_capacity=800.0, conductivity=1.0)
SPACING = 1.98e-3                     # centre spacing of the chain [m] (overlap 0.02 mm)


def fixed_end_series(x, t, length, diffusivity, t0, t1, terms=400):
    r"""Rod :math:`0 \le x \le L` at :math:`T_0`, the end ``x = 0`` raised to :math:`T_1`
    at ``t = 0``, ``x = L`` held at :math:`T_0` (Carslaw & Jaeger 1959, §3.3):

    .. math:: T = T_0 + (T_1 - T_0)\Big[1 - \frac xL - \sum_k \frac{2}{k\pi}
        \sin\frac{k\pi x}{L}\, e^{-k^2\pi^2 D t/L^2}\Big]
    """
    k = np.arange(1, terms + 1)[:, None]
    series = (2.0 / (k * np.pi) * np.sin(k * np.pi * np.asarray(x) / length)
              * np.exp(-(k * np.pi) ** 2 * diffusivity * t / length ** 2)).sum(axis=0)
    return t0 + (t1 - t0) * (1.0 - np.asarray(x) / length - series)


def _chain(n):
    from thermal import ThermalParticipant, contact_conductance, contact_radius

    x = np.column_stack([SPACING * np.arange(n) + RADIUS, np.full(n, RADIUS), np.full(n, RADIUS)])
    hi = [SPACING * (n - 1) + 2 * RADIUS, 2 * RADIUS, 2 * RADIUS]
    th = ThermalParticipant(x, RADIUS, [0.0, 0.0, 0.0], hi, temperature=300.0, **SOLID)
    a = contact_radius(np.array([2 * RADIUS - SPACING]), np.array([RADIUS]), np.array([RADIUS]))
    g = float(contact_conductance(a, np.array([SPACING]), np.array([SOLID["conductivity"]]),
                                  np.array([SOLID["conductivity"]]), radius_i=RADIUS, radius_j=RADIUS)[0])
    capacity = SOLID["density"] * SOLID["heat_capacity"] * 4.0 / 3.0 * math.pi * RADIUS ** 3
    return th, g * SPACING ** 2 / capacity


def _heat_chain(quick: bool) -> Result:
    t0, t1, fraction = 300.0, 400.0, 0.08
    sizes = [10, 20, 40] + ([] if quick else [80, 160])
    errors, last = [], None
    for n in sizes:
        th, diffusivity = _chain(n)
        th.set_face_temperature("x_lo", t1)
        th.set_face_temperature("x_hi", t0)
        length = (n - 1) * SPACING
        t_end = fraction * length ** 2 / diffusivity
        dt = th.max_dt()
        while th.time < t_end * (1.0 - 1e-12):
            th.step(min(dt, t_end - th.time))
        xs = np.arange(n) * SPACING
        exact = fixed_end_series(xs, th.time, length, diffusivity, t0, t1)
        errors.append(float(np.abs(th.temperature - exact).max() / (t1 - t0)))
        last = (xs / length, th.temperature.copy(), th.time, length, diffusivity)
    xi, temperature, time, length, diffusivity = last
    grid = np.linspace(0.0, 1.0, 200)
    return Result(errors[-1], sizes, errors, "spheres in the chain", [
        Curve(grid, fixed_end_series(grid * length, time, length, diffusivity, t0, t1),
              "Fourier series (Carslaw & Jaeger 1959)", reference=True),
        Curve(xi, temperature, f"multigrain, {sizes[-1]} spheres")],
        "x / L", "temperature [K]",
        f"chain of touching spheres r = 1 mm, end raised by 100 K, at D t / L^2 = {fraction}; "
        "error = max |T - T_series| / 100 K")


register(Case(
    name="heat_chain", package="thermal",
    model="ThermalParticipant (explicit) on a chain of touching spheres",
    reference="Fourier series of the 1-D heat equation, fixed end temperatures",
    citation="Carslaw, H. S., Jaeger, J. C. (1959). Conduction of Heat in Solids. OUP, §3.3.",
    compared="max |T - T_series| / (T1 - T0)",
    tolerance=1e-2, run=_heat_chain))


# -------------------------------------------------------------------- YADE
def yade_rod(**options):
    """YADE's conduction rod (``tests/data/yade/conduction_rod``): 166 spheres in the
    1 x 0.008 x 0.008 m box at 400 K, the first and last sphere held at 300 K (its x faces
    touch no sphere: ``nearest=True``, as YADE's ``fixed_spheres``). ``options`` go to
    :class:`thermal.ThermalParticipant`. Returns ``(participant, results.json as a dict)``."""
    from thermal import ThermalParticipant

    folder = DATA / "conduction_rod"
    if not (folder / "results.json").is_file():
        raise NotRun(f"not run: stored YADE results {folder / 'results.json'} not found "
                     "(a source checkout has them)")
    rod = json.loads((folder / "results.json").read_text())
    setup = rod["setup"]
    xyz = np.loadtxt(folder / "rod_spheres.txt")
    th = ThermalParticipant(xyz[:, :3], xyz[:, 3], [0, 0, 0], setup["box"][3:], density=setup["rho"],
                            heat_capacity=setup["cp"], conductivity=setup["k"],
                            temperature=setup["T_initial"], **options)
    th.set_face_temperature("x_lo", setup["T_boundary_xfaces"], nearest=True)
    th.set_face_temperature("x_hi", setup["T_boundary_xfaces"], nearest=True)
    return th, rod


def _heat_rod_yade(quick: bool) -> Result:
    th, rod = yade_rod()
    snapshots = rod["models"]["default"]["snapshots"]
    times = sorted(float(t) for t in snapshots)
    if quick:
        times = times[:2]
    errors, curves = [], []
    x = np.loadtxt(DATA / "conduction_rod" / "rod_spheres.txt")[:, 0]
    for t in times:
        while th.time < t - 0.5:
            th.step(1.0)                        # YADE's explicit step [s]
        yade = np.array(snapshots[str(int(t))]["T_K"])
        errors.append(float(np.abs(th.temperature - yade).max()))
        curves += [Curve(x, yade, f"YADE, t = {t:g} s", reference=True),
                   Curve(x[::4], th.temperature[::4], f"multigrain, t = {t:g} s")]
    return Result(max(errors), times, errors, "time [s]", curves, "x [m]", "temperature [K]",
                  "default contact conductance, dt = 1 s as YADE; both codes make the same forward "
                  "Euler updates, so the error is round-off accumulated over the steps")


register(Case(
    name="heat_rod_yade", package="thermal",
    model="ThermalParticipant on YADE's conduction rod (166 spheres, dt = 1 s)",
    reference="YADE 2023.02a ThermalEngine temperatures (stored)",
    citation=("Caulk et al. (2020), Comput. Methods Appl. Mech. Eng. 372:113292; YADE 2023.02a, "
              "numbers in tests/data/yade/conduction_rod/results.json."),
    compared="max |T - T_YADE| [K]",
    tolerance=1e-6, run=_heat_rod_yade))
