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
  model of :mod:`thermal.models`: YADE's ThermalEngine default [1]_ (a prism of
  the spheres' square cross-section between the centres, whatever the contact
  size), prisms or cylinders of the contact disc over the centre distance,
  Batchelor & O'Brien's (1977) [2]_ :math:`2 k_s a` for a conductive contact
  disc between half-spaces, or a registered one; :func:`yade_hertz_contact_radius`
  is the contact radius of YADE's ``useHertzMethod``.
* :func:`gap_conductance` -- optional near-contact conduction through the
  fluid gap between two close spheres (local parallel-flux integral; its
  :math:`h \to 0` limit is Batchelor & O'Brien's :math:`\pi k_f R \ln(R/h)`).
* :func:`wakao_kaguei_nusselt`, :func:`ranz_marshall_nusselt`,
  :func:`tavassoli_nusselt` (by name: :func:`nusselt`) and
  :func:`particle_fluid_conductance` -- convection between a particle and the fluid
  of a pore (Wakao & Kaguei 1982 [3]_, Ranz & Marshall 1952 [4]_, Tavassoli et al.
  2015 [5]_).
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
.. [4] Ranz, W. E. & Marshall, W. R. (1952). Evaporation from drops. Chemical
   Engineering Progress 48:141-146, 173-180 (Nu = 2 + 0.6 Re^(1/2) Pr^(1/3)).
.. [5] Tavassoli, H., Peters, E. A. J. F. & Kuipers, J. A. M. (2015). Direct numerical
   simulation of fluid-particle heat transfer in fixed random arrays of non-spherical
   particles. Chemical Engineering Science 129:42-48.
"""

from __future__ import annotations

import numpy as np

from . import kernels, models
from ._checks import as_real, check_positive, real_scalar  # noqa: F401  (thermal's number checks)


def _columns(*arrays):
    """The float64 arrays broadcast together, as contiguous 1-d columns, and their shape."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in arrays))
    shape = arrays[0].shape
    return [np.array(x, order="C").reshape(-1) for x in arrays], shape    # writable copies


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
    if radius_model.normal_force is not None:
        raise ValueError(f"contact radius model {model!r} takes the radius from the contact "
                         "normal force, not the overlap: use "
                         "thermal.conductance.yade_hertz_contact_radius")
    (delta, ri, rj), shape = _columns(overlap, radius_i, radius_j)
    a2 = np.empty(delta.shape[0])
    kernels.call(kernels.contact_radii_squared, radius_model.radius_squared, delta, ri, rj, a2)
    return np.sqrt(a2).reshape(shape)


def contact_conductance(contact_radius_, distance, conductivity_i, conductivity_j,
                        model="sphere_prism",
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
        ``"sphere_prism"`` (the default, YADE's ThermalEngine default [1]_,
        :mod:`thermal.models.sphere_prism`): a prism of the square
        :math:`(2r_i)(2r_j)` around the spheres between the two centres, whatever
        the contact size,

        .. math:: G = \frac{4 k_s\, r_i r_j}{d};

        ``"contact_prism"`` (YADE's ``useKernMethod``): :math:`4 k_s a^2/d`;
        ``"contact_cylinder"``: :math:`k_s \pi a^2/d`;
        ``"contact_cylinder_undeformed"`` (the geometry of YADE's
        ``useHertzMethod``): :math:`k_s \pi a^2/(r_i + r_j)`;
        ``"disc_spreading"``: two half-spaces touching on a disc of radius
        :math:`a` ([2]_, valid for :math:`a \ll r`, :mod:`thermal.models.batchelor_obrien_1977`),
        :math:`G = 2 k_s a`.
    radius_i, radius_j : ndarray, shape (n,), optional
        Sphere radii [m], for the models that use them (``"sphere_prism"``,
        ``"contact_cylinder_undeformed"``); default :math:`d/2` each.

    Returns
    -------
    ndarray, shape (n,)
        :math:`G` [W/K]; 0 where :math:`a = 0` (no contact).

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
        The gap is clamped to ``min_gap_ratio * R*`` [-] (the integral diverges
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
    constant 2 is the conduction limit of a sphere in a still fluid. It multiplies the
    sphere surface inside each pore, :math:`\Omega r^2`
    (:func:`particle_fluid_conductance`).
    """
    re = np.maximum(np.asarray(reynolds, dtype=np.float64), 0.0)
    return 2.0 + 1.1 * re ** 0.6 * float(prandtl) ** (1.0 / 3.0)


def ranz_marshall_nusselt(reynolds, prandtl):
    r"""Nusselt number of a single sphere in a stream, Ranz & Marshall (1952) [4]_
    (the correlation of YADE's ThermalEngine).

    .. math:: \mathrm{Nu} = \frac{h\, d_p}{k_f} = 2 + 0.6\, \mathrm{Re}^{1/2}\, \mathrm{Pr}^{1/3},
       \qquad \mathrm{Re} = \frac{\rho_f\, u\, d_p}{\mu}, \quad \mathrm{Pr} = \frac{c_f \mu}{k_f}

    (:math:`u` the fluid velocity relative to the particle, :math:`d_p` the particle
    diameter). It is for an isolated sphere; in a packed bed it is below
    Wakao & Kaguei's (:func:`wakao_kaguei_nusselt`) at every Re > 0. Either
    multiplies the sphere surface inside each pore, :math:`\Omega r^2`
    (:func:`particle_fluid_conductance`): the whole sphere surface over its pores.
    YADE takes the same spherical-triangle area per cell, but with
    ``ignoreFictiousConduction=True`` not in the cells with a wall vertex (the
    spheres near a wall exchange on part of their surface only), and raises Pr to
    0.33333.
    """
    re = np.maximum(np.asarray(reynolds, dtype=np.float64), 0.0)
    return 2.0 + 0.6 * np.sqrt(re) * float(prandtl) ** (1.0 / 3.0)


def tavassoli_nusselt(reynolds, prandtl, porosity):
    r"""Particle Nusselt number of a fixed random bed, Tavassoli, Peters & Kuipers
    (2015) [5]_ (YADE ThermalEngine's default, ``uniformReynolds=-1``, for a porosity
    >= 0.35 and Re <= 1000).

    .. math:: \mathrm{Nu} = (7 - 10\phi + 5\phi^2)(1 + 0.1\,\mathrm{Re}^{0.2}\mathrm{Pr}^{1/3})
       + (1.33 - 2.19\phi + 1.15\phi^2)\,\mathrm{Re}^{0.7}\mathrm{Pr}^{1/3}

    with the bed porosity :math:`\phi` (Gunn's 1978 form refitted to simulations of
    random arrays; :math:`7 - 10\phi + 5\phi^2 = 3.4` at Re = 0 and
    :math:`\phi = 0.46`, where an isolated sphere has 2). It multiplies the sphere
    surface inside each pore, as the others. YADE takes :math:`\phi` from the
    bounding box of its scene (``utils.porosity()``) and switches to Ranz--Marshall
    outside that range; the participant uses the porosity of its pore network.
    """
    re = np.maximum(np.asarray(reynolds, dtype=np.float64), 0.0)
    phi = float(porosity)
    pr3 = float(prandtl) ** (1.0 / 3.0)
    return (7.0 - 10.0 * phi + 5.0 * phi * phi) * (1.0 + 0.1 * re ** 0.2 * pr3) \
        + (1.33 - 2.19 * phi + 1.15 * phi * phi) * re ** 0.7 * pr3


#: particle Nusselt correlations by name (``ThermalParticipant(nusselt=...)``)
NUSSELT_MODELS = {"wakao_kaguei": wakao_kaguei_nusselt, "ranz_marshall": ranz_marshall_nusselt,
                  "tavassoli": tavassoli_nusselt}


def nusselt(model, reynolds, prandtl, porosity=None):
    """The Nusselt numbers of the correlation named ``model`` (a key of
    :data:`NUSSELT_MODELS`: ``"wakao_kaguei"``, ``"ranz_marshall"``, ``"tavassoli"``,
    the last with the bed ``porosity``) at ``reynolds`` and ``prandtl``.

    Raises
    ------
    ValueError
        Unknown ``model`` (the message lists the valid names); ``"tavassoli"``
        without a porosity in [0, 1].
    """
    function = NUSSELT_MODELS.get(model) if isinstance(model, str) else None
    if function is None:
        raise ValueError(f"unknown Nusselt correlation {model!r}; valid: "
                         f"{', '.join(map(repr, NUSSELT_MODELS))}")
    if function is tavassoli_nusselt:
        if porosity is None:
            raise ValueError("the 'tavassoli' Nusselt correlation needs the bed porosity")
        phi = real_scalar("porosity", porosity)
        if not 0.0 <= phi <= 1.0:
            raise ValueError(f"porosity must be in [0, 1], got {phi!r}")
        return function(reynolds, prandtl, phi)
    return function(reynolds, prandtl)


def yade_hertz_contact_radius(normal_force, radius_i, radius_j, young_i, young_j, poisson_i,
                              poisson_j):
    r"""The contact radius YADE's ThermalEngine uses with ``useHertzMethod=True`` [m]
    (as YADE evaluates it, for a YADE-parity check).

    .. math:: a = \Big(\frac{3\, |F_n|^2\, (1/r_i + 1/r_j)}{4 E^*}\Big)^{1/3},
       \qquad E^* = \frac{(E_i + E_j)/2}{1 - ((\nu_i + \nu_j)/2)^2}

    with the normal force :math:`F_n` [N], the radii [m], Young's moduli [Pa] and
    Poisson ratios (in (-1, 1); the others > 0, the force >= 0: else ValueError naming
    it). YADE squares the force and inverts the radius where Hertz's
    contact radius is :math:`(3 F_n R^* / (4 E^*))^{1/3}`,
    :math:`R^* = r_i r_j/(r_i + r_j)`, so this :math:`a` is not a length
    (its value in metres holds only in SI units); the physical one is the radius
    model ``"hertz"`` (:math:`a^2 = R^*\delta`, the same for a Hertzian contact
    law). Its conductance is ``"contact_cylinder_undeformed"``,
    :math:`k_s \pi a^2/(r_i + r_j)`. In a coupled run it is the contact radius model
    ``"yade_hertz_force"`` (:mod:`thermal.models.yade_hertz_force`).
    """
    f = check_positive("normal_force", normal_force, "N", allow_zero=True)
    ri = check_positive("radius_i", radius_i, "m")
    rj = check_positive("radius_j", radius_j, "m")
    ei = check_positive("young_i", young_i, "Pa")
    ej = check_positive("young_j", young_j, "Pa")
    nu = []
    for name, value in (("poisson_i", poisson_i), ("poisson_j", poisson_j)):
        v = as_real(name, value)
        bad = ~((v > -1.0) & (v < 1.0))
        if np.any(bad):
            raise ValueError(f"{name} must be in (-1, 1), got {float(v[bad].ravel()[0])!r}")
        nu.append(v)
    return models.yade_hertz_force.contact_radius(f, ri, rj, ei, ej, nu[0], nu[1])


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
