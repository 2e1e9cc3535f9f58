r"""Hydraulic conductance of throats (Chareyre et al. 2012).

Contract
--------
Pure functions over per-throat arrays [SI]; no triangulation objects.

Named choices (each list of names is a module constant; an unknown name raises
``ValueError`` listing the valid ones):

* :data:`WALL_THROATS`, the hydraulic radius of throats with wall vertices
  (:func:`wall_hydraulic_radius`): ``"symmetry"`` (default), ``"yade_slip"``,
  ``"no_slip"``;
* :data:`HYDRAULIC_RADII`: ``"volume"`` (default), ``"voronoi_edge"``
  (YADE's throat region), ``"area"``;
* :data:`CONDUCTANCE_MODELS`: ``"poiseuille"`` (default,
  :func:`throat_conductance`) or ``"homogeneous"``
  (:func:`homogeneous_conductance`, YADE's negative ``permeabilityFactor``);
* :data:`CLAMP_REFERENCES`, what :func:`clamp_conductance`'s ratios multiply:
  ``"mean"`` (default) or ``"yade_global"`` (:func:`yade_global_conductance`).
"""

from __future__ import annotations

import numpy as np

from ._checks import real_array, real_number

#: shape factor of the Poiseuille-like law; 1/2 is exact for a circular pipe
ALPHA = 0.5

#: treatments of throats whose facet has wall (fictitious) vertices
WALL_THROATS = ("symmetry", "yade_slip", "no_slip")

#: hydraulic radii of the Poiseuille law (:class:`flow.network.PoreNetwork`)
HYDRAULIC_RADII = ("volume", "voronoi_edge", "area")

#: throat conductance laws
CONDUCTANCE_MODELS = ("poiseuille", "homogeneous")

#: references of the clamping ratios
CLAMP_REFERENCES = ("mean", "yade_global")

#: YADE's hydraulic-radius multipliers of throats with 1 and 2 wall vertices
#: (``slipBoundary=True``): :math:`2^{-1/4}` and :math:`4^{-1/4}`
YADE_SLIP_FACTORS = (2.0 ** -0.25, 4.0 ** -0.25)


def check_name(value, name, valid) -> str:
    """``value`` if it is one of the strings ``valid``, else ``ValueError`` listing them."""
    if not isinstance(value, str) or value not in valid:
        raise ValueError(f"{name} must be one of {', '.join(repr(v) for v in valid)}; "
                         f"got {value!r}")
    return value


def _check_viscosity(viscosity) -> float:
    """Dynamic viscosity [Pa s] as a float: a real number, finite and > 0."""
    return real_number(viscosity, "viscosity", "Pa s", positive=True)


def _floored_length(length, min_length):
    """Throat lengths [m] raised to ``min_length`` [m] (None: 1e-3 of the median positive
    length), so that near-coincident power centres give no infinite conductance."""
    if min_length is None:
        positive = length[length > 0.0]
        min_length = 1e-3 * float(np.median(positive)) if positive.size else 1e-300
    else:
        min_length = real_number(min_length, "min_length", "m", positive=True)
    return np.maximum(length, min_length)


def throat_conductance(fluid_area, hydraulic_radius, length, viscosity, *, alpha=ALPHA,
                       permeability_factor=1.0, min_length=None):
    r"""Hydraulic conductance of throats [m³/(Pa s)].

    Parameters
    ----------
    fluid_area : ndarray, shape (n_throats,)
        Fluid cross-section :math:`A_f` [m²].
    hydraulic_radius : ndarray, shape (n_throats,)
        :math:`R_h = A_f / \chi` [m].
    length : ndarray, shape (n_throats,)
        Distance :math:`L` between the power centres of the two pores [m].
    viscosity : float
        Dynamic viscosity :math:`\mu` [Pa s], > 0.
    alpha : float
        Shape factor :math:`\alpha` (dimensionless), > 0.
    permeability_factor : float
        Multiplier of every conductance (YADE's ``permeabilityFactor``), > 0.
    min_length : float, optional
        Floor of :math:`L` [m]; power centres of neighbouring pores can nearly
        coincide in polydisperse packings. Default: 1e-3 times the median length.

    Returns
    -------
    ndarray, shape (n_throats,)
        :math:`g` such that the flux from pore i to pore j is
        :math:`q_{ij} = g_{ij}(p_i - p_j)` [m³/s].

    Notes
    -----
    .. math:: g = \kappa\,\frac{\alpha A_f R_h^2}{\mu L}

    with :math:`\kappa` the permeability factor. For a straight circular pipe of
    radius :math:`a` (:math:`A_f = \pi a^2`, :math:`R_h = a/2`) and
    :math:`\alpha = 1/2` this is Hagen–Poiseuille, :math:`\pi a^4 / (8 \mu L)`.

    References
    ----------
    .. [1] Chareyre, B., Cortis, A., Catalano, E. & Barthélemy, E. (2012).
       Pore-scale modeling of viscous flow and induced forces in dense sphere
       packings. Transp. Porous Media 94, 595-615, eq. (19).
    """
    viscosity = _check_viscosity(viscosity)
    alpha = real_number(alpha, "alpha", positive=True)
    permeability_factor = real_number(permeability_factor, "permeability_factor", positive=True)
    fluid_area = real_array(fluid_area, "fluid_area")
    hydraulic_radius = real_array(hydraulic_radius, "hydraulic_radius")
    length = _floored_length(real_array(length, "length"), min_length)
    return permeability_factor * alpha * fluid_area * hydraulic_radius ** 2 / (viscosity * length)


def clamp_conductance(conductance, *, min_ratio=None, max_ratio=None, reference=None):
    r"""Clamp conductances to a band ``[min_ratio, max_ratio] * reference``.

    Parameters
    ----------
    conductance : ndarray, shape (n_throats,)
        Conductances [m³/(Pa s)], >= 0.
    min_ratio, max_ratio : float, optional
        Bounds relative to the reference :math:`g_{ref}` (YADE's
        ``minKdivKmean``, ``maxKdivKmean``, defaults 1e-4 and 100 there);
        ``None`` leaves that side open.
    reference : float, optional
        :math:`g_{ref}` [m³/(Pa s)], > 0. Default: the mean :math:`\bar g` of
        `conductance` (before clamping). YADE 2023 uses its ``globalK``
        (:func:`yade_global_conductance`) instead.

    Returns
    -------
    ndarray
        :math:`\min(\max(g, r_{min} g_{ref}), r_{max} g_{ref})` [m³/(Pa s)], a new array.

    Notes
    -----
    Extreme values come from nearly flat pores (power centres almost
    coincident, tiny :math:`L`) and from throats closed by overlaps; clamping
    bounds the condition number of the pressure system. With the mean as
    reference (this function's default) the band follows the conductances
    themselves; YADE's ``globalK`` is a length-weighted estimate that is about
    170 times the mean interior conductance on the packings of
    ``tests/data/yade/permeability_walls``, so the same ratios clamp far more
    throats there (its floor lifts 15-20 % of them).
    """
    g = real_array(conductance, "conductance").copy()
    if reference is None:
        reference = float(g.mean()) if g.size else 0.0
    else:
        reference = real_number(reference, "reference", "m³/(Pa s)", positive=True)
    if min_ratio is not None:
        min_ratio = real_number(min_ratio, "min_ratio", nonnegative=True)
        g = np.maximum(g, min_ratio * reference)
    if max_ratio is not None:
        max_ratio = real_number(max_ratio, "max_ratio", positive=True, finite=False)
        g = np.minimum(g, max_ratio * reference)
    return g


def yade_global_conductance(length, fluid_volume, solid_surface, viscosity, *,
                            permeability_factor=1.0):
    r"""YADE's ``globalK``, the reference of its conductance clamping [m²/(Pa s)].

    Parameters
    ----------
    length : ndarray, shape (n_throats,)
        Distance between the power centres of the two pores [m].
    fluid_volume, solid_surface : ndarray, shape (n_throats,)
        :math:`\phi` [m³] and :math:`\chi` [m²] of each throat's hydraulic
        radius (the wall surfaces included in :math:`\chi` where the wall
        treatment counts them, as YADE does without ``slipBoundary``).
    viscosity : float
        :math:`\mu` [Pa s], > 0.
    permeability_factor : float
        :math:`\kappa` [-], > 0.

    Returns
    -------
    float
        .. math:: K_g = \kappa\,\frac{\bar L \sum \phi}{8 \mu \sum \chi}

        with :math:`\bar L` the mean throat length and the sums over all
        throats (YADE ``FlowBoundingSphere::computePermeability``: "an
        approximate value of macroscopic permeability").

    Notes
    -----
    :math:`K_g` is :math:`\bar L \bar R_h / (8\mu)` with the volume-weighted
    mean hydraulic radius: its unit is m²/(Pa s), not that of a conductance
    (m³/(Pa s)), so the band ``[r_min, r_max] * K_g`` YADE clamps the
    conductances to depends on the length unit of the model (these are SI
    numbers). On the packings of ``tests/data/yade/permeability_walls`` (mean
    radius 1 mm) it is 4.7e-5 to 6.5e-5, about 170 times the mean interior
    conductance, and the default floor 1e-4 K_g lifts 15-20 % of the throats.
    """
    viscosity = _check_viscosity(viscosity)
    permeability_factor = real_number(permeability_factor, "permeability_factor", positive=True)
    length = real_array(length, "length")
    fluid_volume = real_array(fluid_volume, "fluid_volume")
    solid_surface = real_array(solid_surface, "solid_surface")
    chi = float(solid_surface.sum())
    if length.size == 0 or chi <= 0.0:
        raise ValueError(f"yade_global_conductance needs throats with solid surface, got "
                         f"{length.size} throats and a total surface of {chi!r} m²")
    return (permeability_factor * float(length.mean()) * float(fluid_volume.sum())
            / (8.0 * viscosity * chi))


def wall_hydraulic_radius(fluid_volume, solid_surface, wall_surface, n_wall_vertices,
                          wall_throats="symmetry", *, open_faces=()):
    r"""Volumetric hydraulic radius with a named treatment of wall throats [m].

    Parameters
    ----------
    fluid_volume, solid_surface : ndarray, shape (n_throats,)
        :math:`\phi` [m³] and :math:`\chi` [m²] of each throat region, sphere
        surfaces only (:func:`flow.geometry.pore_geometry`).
    wall_surface : ndarray, shape (n_throats, 6)
        Footprint :math:`S_f` of each throat region on each wall [m²].
    n_wall_vertices : ndarray of int, shape (n_throats,)
        Number :math:`m` of wall (fictitious) vertices of each facet.
    wall_throats : {"symmetry", "yade_slip", "no_slip"}
        Treatment of the throats with :math:`m > 0` (interior throats are
        :math:`\phi/\chi` in every treatment).
    open_faces : iterable of face indices
        Faces that are open to a fluid reservoir (imposed pressure) rather than
        solid walls; ``"no_slip"`` counts no wall surface on them (as YADE,
        which adds it only on its flux boundaries).

    Returns
    -------
    ndarray, shape (n_throats,)
        :math:`R_h`.

    Notes
    -----
    * ``"symmetry"``: :math:`R_h = \phi/\chi`. The wall is a mirror plane
      (perfect slip, Chareyre et al. 2012): a throat with one wall vertex is
      the half of the throat formed with its mirror image, which has twice
      :math:`A_f`, :math:`\phi` and :math:`\chi`, hence the same
      :math:`R_h`, so half the conductance of the whole throat is
      :math:`\alpha A_f R_h^2/(\mu L)` with the half area, i.e. this formula
      unchanged (two wall vertices: a quarter). The permeability then does not
      depend on the walls: a packing and its mirror images across its walls
      give the same permeability within 1-2 % (``tests/test_flow_walls.py``).
    * ``"yade_slip"``: YADE's ``slipBoundary=True`` (its default):
      :math:`R_h = c_m\,\phi/\chi` with :math:`c_1 = 2^{-1/4}`,
      :math:`c_2 = 4^{-1/4}` (:data:`YADE_SLIP_FACTORS`), meant to give half
      and a quarter of the conductance of the mirrored throat; as
      :math:`A_f` is already the half (quarter) area, the conductance of these
      throats ends up :math:`1/\sqrt2` and :math:`1/2` of ``"symmetry"``, and
      the permeability of a wall-bounded packing 15-25 % below that of the
      same packing far from walls.
    * ``"no_slip"``: YADE's ``slipBoundary=False``: the wall is a solid
      surface, :math:`R_h = \phi / (\chi + \sum_f S_f)` over the walls that
      are not in `open_faces`.
    """
    check_name(wall_throats, "wall_throats", WALL_THROATS)
    phi = real_array(fluid_volume, "fluid_volume")
    chi = real_array(solid_surface, "solid_surface")
    m = np.asarray(n_wall_vertices)
    if wall_throats == "no_slip":
        walls = np.asarray(real_array(wall_surface, "wall_surface")).reshape(-1, 6).copy()
        for f in open_faces:
            walls[:, int(f)] = 0.0
        chi = chi + walls.sum(axis=1)
    rh = np.divide(phi, chi, out=np.zeros_like(phi), where=chi > 0.0)
    if wall_throats == "yade_slip":
        rh = rh * np.where(m == 1, YADE_SLIP_FACTORS[0], np.where(m >= 2, YADE_SLIP_FACTORS[1],
                                                                     1.0))
    return rh


def homogeneous_conductance(facet_area, length, conductivity, *, min_length=None):
    r"""Conductance of a homogeneous continuum on the pore network [m³/(Pa s)].

    Parameters
    ----------
    facet_area : ndarray, shape (n_throats,)
        Facet area :math:`A` (solid included) [m²].
    length : ndarray, shape (n_throats,)
        Distance :math:`L` between the power centres of the two pores [m].
    conductivity : float
        Darcy conductivity :math:`c = K/\mu` [m²/(Pa s)], > 0 (YADE's
        ``-permeabilityFactor`` when that is negative).
    min_length : float, optional
        Floor of :math:`L` [m], as in :func:`throat_conductance`.

    Returns
    -------
    ndarray, shape (n_throats,)
        :math:`g = c\,A/L`.

    Notes
    -----
    The line between the power centres of two cells is normal to their shared
    facet, so :math:`A/L` is the exact two-point flux of the finite-volume
    scheme on the power diagram: a linear pressure field is reproduced and a
    box of the continuum has the permeability :math:`K = c\,\mu` whatever the
    particles (YADE: "as if the material was a homogeneous continuum", size-
    and viscosity-independent).
    """
    conductivity = real_number(conductivity, "conductivity", "m²/(Pa s)", positive=True)
    facet_area = real_array(facet_area, "facet_area")
    return conductivity * facet_area / _floored_length(real_array(length, "length"), min_length)
