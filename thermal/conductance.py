r"""Thermal conductances of a granular packing [W/K] (pure functions, arrays in and out).

Contract
--------
Every function takes arrays of geometry [m] and material constants (SI) and
returns one conductance :math:`G` [W/K] per link, so that the heat rate from
node ``j`` to node ``i`` is :math:`G\,(T_j - T_i)` [W]. Nothing here knows
about the DEM, the coupling manager or time stepping (:mod:`thermal.participant`).

Models
------
* :func:`contact_radius` -- radius of the contact disc of two overlapping
  spheres, from the overlap of the contact law, by a radius model of
  :mod:`thermal.models` (exact sphere--sphere intersection, or the Hertzian
  :math:`a = \sqrt{R^* \delta}`).
* :func:`contact_conductance` -- conduction through the solid contact, by a
  model of :mod:`thermal.models`: the "thermal pipe" of Caulk et al.
  (2020) [1]_ (cross-section :math:`\pi a^2` over the centre distance),
  Batchelor & O'Brien's (1977) [2]_ :math:`2 k_s a` for a conductive contact
  disc between half-spaces, or a registered one.
* :func:`gap_conductance` -- optional near-contact conduction through the
  fluid gap between two close spheres (local parallel-flux integral; its
  :math:`h \to 0` limit is Batchelor & O'Brien's :math:`\pi k_f R \ln(R/h)`).
* :func:`wakao_kaguei_nusselt` and :func:`particle_fluid_conductance` --
  convection between a particle and the fluid of a pore (Wakao & Kaguei
  1982 [3]_).
* :func:`pore_conductance` -- conduction through the fluid of a throat
  between two pores, :math:`k_f A_t / L_t` (as in [1]_).

References
----------
.. [1] Caulk, R., Scholtès, L., Krzaczek, M. & Chareyre, B. (2020). A pore-scale
   thermo-hydro-mechanical model for particulate systems. Computers and
   Geotechnics 123:103541 (YADE's ThermalEngine).
.. [2] Batchelor, G. K. & O'Brien, R. W. (1977). Thermal or electrical
   conduction through a granular material. Proc. R. Soc. Lond. A 355:313-333.
.. [3] Wakao, N. & Kaguei, S. (1982). Heat and Mass Transfer in Packed Beds.
   Gordon and Breach, New York (Nu = 2 + 1.1 Re^0.6 Pr^(1/3)).
"""

from __future__ import annotations

import numpy as np

from . import kernels, models
from ._checks import as_real, check_positive, real_scalar  # noqa: F401  (thermal's number checks)


def _columns(*arrays):
    """The float64 arrays broadcast together, as contiguous 1-d columns, and their shape."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in arrays))
    shape = arrays[0].shape
    return [np.ascontiguousarray(x).reshape(-1) for x in arrays], shape


def contact_radius(overlap, radius_i, radius_j, model="intersection"):
    r"""Radius :math:`a` [m] of the contact disc of two overlapping spheres.

    Parameters
    ----------
    overlap : ndarray, shape (n,)
        :math:`\delta = r_i + r_j - d` [m] (values <= 0 give 0).
    radius_i, radius_j : ndarray, shape (n,)
        Sphere radii [m].
    model : str
        A contact radius model of :mod:`thermal.models` (:func:`thermal.models.radius_names`):
        ``"intersection"`` (default): the circle where the two sphere surfaces meet
        (Kern & Bland 1948, used by Caulk et al. [1]_,
        :mod:`thermal.models.sphere_intersection`),

        .. math:: a = \frac{1}{2d}\sqrt{(-d + r_i - r_j)(-d - r_i + r_j)
                  (-d + r_i + r_j)(d + r_i + r_j)},

        :math:`a^2 \approx 2 R^* \delta` for small :math:`\delta` (a sphere inside the
        other: :math:`a = \min(r_i, r_j)`); ``"hertz"``: :math:`a = \sqrt{R^*\delta}`,
        :math:`R^* = r_i r_j/(r_i + r_j)` (Johnson 1985, elastic spheres,
        :mod:`thermal.models.hertz_1882`).

    Returns
    -------
    ndarray, shape (n,)
        :math:`a` [m], 0 where :math:`\delta \le 0`.

    Raises
    ------
    ValueError
        Unknown ``model`` (the message lists the registered ones).
    """
    radius_model = models.get_radius(model)
    (delta, ri, rj), shape = _columns(overlap, radius_i, radius_j)
    a2 = np.empty(delta.shape[0])
    kernels.call(kernels.contact_radii_squared, radius_model.radius_squared, delta, ri, rj, a2)
    return np.sqrt(a2).reshape(shape)


def contact_conductance(contact_radius_, distance, conductivity_i, conductivity_j, model="pipe",
                        radius_i=None, radius_j=None):
    r"""Conductance of solid contacts [W/K].

    Parameters
    ----------
    contact_radius_ : ndarray, shape (n,)
        :math:`a` [m] (:func:`contact_radius`).
    distance : ndarray, shape (n,)
        Centre distance :math:`d` [m], > 0.
    conductivity_i, conductivity_j : ndarray, shape (n,)
        Solid conductivities :math:`k_i, k_j` [W/(m K)]; in series,
        :math:`k_s = 2 k_i k_j / (k_i + k_j)`.
    model : str
        A contact conductance model of :mod:`thermal.models` (:func:`thermal.models.names`):
        ``"pipe"`` (Caulk et al. 2020 [1]_, the default,
        :mod:`thermal.models.caulk_2020`): a cylinder of the contact cross-section
        between the two centres,

        .. math:: G = \frac{k_s\, \pi a^2}{d};

        ``"batchelor_obrien"``: two half-spaces touching on a disc of radius
        :math:`a` ([2]_, valid for :math:`a \ll r`, :mod:`thermal.models.batchelor_obrien_1977`),
        :math:`G = 2 k_s a`.
    radius_i, radius_j : ndarray, shape (n,), optional
        Sphere radii [m], for models that use them (the two above do not); default
        :math:`d/2` each.

    Returns
    -------
    ndarray, shape (n,)
        :math:`G` [W/K].

    Raises
    ------
    ValueError
        Unknown ``model`` (the message lists the registered ones).
    """
    conductance = models.get(model).conductance
    a = np.asarray(contact_radius_, dtype=np.float64)
    d = np.asarray(distance, dtype=np.float64)
    ri = 0.5 * d if radius_i is None else radius_i
    rj = 0.5 * d if radius_j is None else radius_j
    (a, d, ki, kj, ri, rj), shape = _columns(a, d, conductivity_i, conductivity_j, ri, rj)
    out = np.empty(a.shape[0])
    kernels.call(kernels.model_conductances, conductance, a * a, d, ki, kj, ri, rj, out)
    return out.reshape(shape)


def gap_conductance(gap, radius_i, radius_j, fluid_conductivity, *, min_gap_ratio=1e-3):
    r"""Conduction through the fluid gap between two close, non-touching spheres [W/K].

    Parameters
    ----------
    gap : ndarray, shape (n,)
        Surface separation :math:`h = d - r_i - r_j` [m], >= 0.
    radius_i, radius_j : ndarray, shape (n,)
        Radii [m].
    fluid_conductivity : float
        :math:`k_f` [W/(m K)].
    min_gap_ratio : float
        The gap is clamped to ``min_gap_ratio * R*`` (the integral diverges
        logarithmically at contact, where :func:`contact_conductance` takes over).

    Returns
    -------
    ndarray, shape (n,)
        :math:`G` [W/K].

    Notes
    -----
    Heat crosses the gap along the line of centres (solids much more
    conductive than the fluid). With the paraboloidal gap
    :math:`h(\rho) = h + \rho^2/(2R^*)`, :math:`R^* = r_i r_j/(r_i + r_j)`,
    integrated over the disc :math:`\rho \le \rho_c = \min(r_i, r_j)`:

    .. math:: G = \int_0^{\rho_c} \frac{2\pi\rho\, k_f}{h(\rho)}\,d\rho
              = 2\pi k_f R^* \ln\Big(1 + \frac{\rho_c^2}{2 R^* h}\Big),

    whose limit for equal spheres as :math:`h \to 0` is
    :math:`\pi k_f r \ln(r/h)`, the leading term of Batchelor & O'Brien
    (1977) [2]_ for :math:`k_s/k_f \to \infty`.
    """
    ri = np.asarray(radius_i, dtype=np.float64)
    rj = np.asarray(radius_j, dtype=np.float64)
    r_eff = ri * rj / (ri + rj)
    h = np.maximum(np.asarray(gap, dtype=np.float64), min_gap_ratio * r_eff)
    rho = np.minimum(ri, rj)
    return 2.0 * np.pi * float(fluid_conductivity) * r_eff * np.log1p(rho * rho / (2.0 * r_eff * h))


def wakao_kaguei_nusselt(reynolds, prandtl):
    r"""Particle Nusselt number of a packed bed, Wakao & Kaguei (1982) [3]_.

    .. math:: \mathrm{Nu} = \frac{h\, d_p}{k_f} = 2 + 1.1\, \mathrm{Re}^{0.6}\, \mathrm{Pr}^{1/3},
       \qquad \mathrm{Re} = \frac{\rho_f\, u_s\, d_p}{\mu}, \quad \mathrm{Pr} = \frac{c_f \mu}{k_f}

    (:math:`u_s` superficial velocity, :math:`d_p` particle diameter). The
    constant 2 is the conduction limit of a sphere in a still fluid.
    """
    re = np.maximum(np.asarray(reynolds, dtype=np.float64), 0.0)
    return 2.0 + 1.1 * re ** 0.6 * float(prandtl) ** (1.0 / 3.0)


def particle_fluid_conductance(area, diameter, fluid_conductivity, nusselt):
    r"""Convective particle--pore conductance :math:`G = h A = \mathrm{Nu}\, k_f A / d_p` [W/K].

    ``area`` [m²] is the part of the sphere surface inside the pore
    (:math:`\Omega r^2`, :math:`\Omega` the solid angle of the pore at the
    sphere centre), ``diameter`` [m] the particle diameter.
    """
    return np.asarray(nusselt) * float(fluid_conductivity) * np.asarray(area) / np.asarray(diameter)


def pore_conductance(fluid_area, length, fluid_conductivity):
    r"""Fluid conduction between neighbouring pores, :math:`G = k_f A_t / L_t` [W/K].

    ``fluid_area`` [m²]: fluid part of the throat facet; ``length`` [m]:
    distance between the pore centres (clamped below at 1e-3 of the mean, to
    keep degenerate, nearly co-centred pores finite).
    """
    length = np.asarray(length, dtype=np.float64)
    floor = 1e-3 * float(length.mean()) if length.size else 0.0
    return float(fluid_conductivity) * np.asarray(fluid_area) / np.maximum(length, floor)
