r"""Capillary (pendular) liquid bridges between two spheres or a sphere and a plane.

Contract
--------
A bridge between spheres of radii :math:`R_1 \le R_2` (a plane: :math:`R_2 = \infty`)
is described by dimensionless variables scaled by the smaller radius and the
surface tension :math:`\gamma`: ratio :math:`\kappa = R_1/R_2 \in [0, 1]`,
separation :math:`s^* = s/R_1` (gap between the surfaces; touching, :math:`s \le 0`,
counts as 0), volume :math:`V^* = V/R_1^3`, suction :math:`\Delta p^* = P_c R_1/\gamma`
(:math:`P_c = p_\text{gas} - p_\text{liquid} > 0`), force :math:`F^* = F/(\gamma R_1)`
(attractive, >= 0).

:func:`bridge_model` gives a :class:`BridgeModel` by name (:data:`MODELS`) and mode
(:data:`MODES`: the bridge is held at a given suction, or holds a given volume).
Its :attr:`~BridgeModel.packed` array holds everything the compiled
:func:`bridge_lookup` needs, so a DEM kernel takes any model as one float64 array:
``f, y, s_rupture = bridge_lookup(packed, s, x, ratio)``.

Models
------
``"laplace_young"``
    Tables of our own solution of the axisymmetric Laplace-Young equation
    (:mod:`dem_core.capillary.young_laplace`, :mod:`dem_core.capillary.tables`),
    built once per contact angle and mode and cached on disk.
``"willett"``, ``"rabinovich"``
    Closed forms (:mod:`dem_core.capillary.closed_forms`), rupture at Lian's
    :math:`(1 + \theta/2) V^{1/3}`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coupling import checks

from .closed_forms import rupture_lian
from .lookup import (HEADER, MODE_CODES, MODEL_CODES, RABINOVICH, SUCTION, VOLUME, WILLETT,
                     bridge_lookup, lookup_many, pack_header)

MODELS = ("laplace_young", "willett", "rabinovich")
MODES = ("suction", "volume")

#: largest liquid volume :math:`V^* = V/R_1^3` of a pendular bridge the models cover
#: (filling angle at contact about 30 degrees between equal spheres, 37 on a plane)
VOLUME_MAX = 0.1
#: smallest volume of the closed forms (any positive volume; this bound keeps
#: :math:`s_c` above round-off)
VOLUME_MIN_CLOSED = 1e-12
#: largest suction of the closed forms
SUCTION_MAX_CLOSED = 1e6


@dataclass(frozen=True)
class BridgeModel:
    """A capillary bridge model ready for :func:`bridge_lookup`.

    Attributes
    ----------
    name : str
        One of :data:`MODELS`.
    mode : str
        One of :data:`MODES`: x is :math:`\\Delta p^*` (``"suction"``) or :math:`V^*` (``"volume"``).
    contact_angle : float
        Contact angle :math:`\\theta` [rad].
    packed : ndarray of float64, 1-D
        Everything :func:`bridge_lookup` needs, dimensionless [-] (layout in :mod:`dem_core.capillary.lookup`).
    x_range : tuple of float
        ``(lo, hi)``: the x the model covers (inclusive), checked by :meth:`force`,
        not by the kernel.
    """
    name: str
    mode: str
    contact_angle: float
    packed: np.ndarray
    x_range: tuple

    def force(self, s, x, ratio=1.0):
        """Vectorised :func:`bridge_lookup` (arrays broadcast together).

        Parameters
        ----------
        s : array_like
            Separation :math:`s^*` [-] (<= 0: touching).
        x : array_like
            :math:`\\Delta p^*` or :math:`V^*` [-] (see :attr:`mode`), within :attr:`x_range`.
        ratio : array_like
            :math:`\\kappa = R_1/R_2` [-] in [0, 1].

        Returns
        -------
        f, y, s_rupture : ndarray
            Force :math:`F^*` [-], the other variable (:math:`V^*` in suction mode,
            :math:`\\Delta p^*` in volume mode) and the rupture separation :math:`s^*_c`;
            f and y are 0 where :math:`s^* \\ge s^*_c`.

        Raises
        ------
        ValueError
            x outside :attr:`x_range`, a ratio outside [0, 1], a nan separation.
        """
        s_, x_, r_ = np.broadcast_arrays(checks.real_array("s", s), checks.real_array("x", x),
                                         checks.real_array("ratio", ratio))
        shape = s_.shape
        s_, x_, r_ = (np.ascontiguousarray(a, dtype=np.float64).ravel() for a in (s_, x_, r_))
        if np.isnan(s_).any():
            raise ValueError(f"s must not be nan, got {s_[np.isnan(s_)][0]}")
        lo, hi = self.x_range
        bad = ~((x_ >= lo) & (x_ <= hi))
        if bad.any():
            what = "suction Pc R1/gamma" if self.mode == "suction" else "volume V/R1^3"
            raise ValueError(
                f"x ({what}) must lie in [{lo:.6g}, {hi:.6g}] for the {self.name!r} model in "
                f"{self.mode!r} mode, got {checks.show(x_[bad][0])}: a liquid "
                f"{'suction' if self.mode == 'suction' else 'volume'} that cannot form a "
                "pendular bridge here")
        bad = ~((r_ >= 0.0) & (r_ <= 1.0))
        if bad.any():
            raise ValueError(f"ratio (R1/R2 of the smaller over the larger radius) must lie in "
                             f"[0, 1], got {checks.show(r_[bad][0])}")
        f = np.empty_like(s_)
        y = np.empty_like(s_)
        s_c = np.empty_like(s_)
        lookup_many(self.packed, s_, x_, r_, f, y, s_c)
        return f.reshape(shape), y.reshape(shape), s_c.reshape(shape)


def check_contact_angle(contact_angle) -> float:
    """`contact_angle` [rad] as a float in [0, pi/2), else ValueError/TypeError naming it."""
    theta = checks.real_scalar("contact_angle", contact_angle)
    if not (0.0 <= theta < 0.5 * math.pi):
        raise ValueError(f"contact_angle must lie in [0, pi/2) rad (wetting), got {theta!r} rad "
                         f"({math.degrees(theta):.4g} deg)")
    return theta


def check_surface_tension(surface_tension) -> float:
    """`surface_tension` [N/m] as a float > 0, else ValueError/TypeError naming it."""
    return checks.real_scalar("surface_tension", surface_tension, lo=0.0, lo_open=True, unit="N/m")


def rupture_distance_lian(volume_star, contact_angle) -> float:
    r"""Rupture separation of a bridge of volume :math:`V^*` (Lian et al. 1993).

    Parameters
    ----------
    volume_star : float
        :math:`V^* = V/R_1^3` [-], > 0.
    contact_angle : float
        :math:`\theta` [rad] in [0, pi/2).

    Returns
    -------
    float
        :math:`s_c^* = (1 + \theta/2)\, V^{*1/3}` [-] (in units of :math:`R_1`; the
        dimensional :math:`s_c = (1 + \theta/2) V^{1/3}` depends on no radius).

    References
    ----------
    .. [1] Lian, G., Thornton, C., Adams, M. J. (1993). J. Colloid Interface Sci. 161, 138-147.
    """
    theta = check_contact_angle(contact_angle)
    v = checks.real_scalar("volume_star", volume_star, lo=0.0, lo_open=True)
    return float(rupture_lian(v, theta))


def _closed_form_model(name, theta, mode):
    if mode == "volume":
        x_range = (VOLUME_MIN_CLOSED, VOLUME_MAX)
    else:
        # the thin-gap volume at contact between a sphere and a plane,
        # 4 pi cos^2(theta) / dp*^2, stays <= VOLUME_MAX
        x_range = (max(math.cos(theta) * math.sqrt(4.0 * math.pi / VOLUME_MAX), 1e-3),
                   SUCTION_MAX_CLOSED)
    head = pack_header(MODEL_CODES[name], MODE_CODES[mode], theta, *x_range)
    return BridgeModel(name, mode, theta, head, x_range)


def bridge_model(name="laplace_young", *, contact_angle=0.0, mode="suction", **options) -> BridgeModel:
    r"""A capillary bridge model by name.

    Parameters
    ----------
    name : str
        One of :data:`MODELS`.
    contact_angle : float
        Contact angle :math:`\\theta` [rad] in [0, pi/2) (the liquid wets the solid).
        The Willett form is stated for :math:`\\theta` below 50 degrees.
    mode : str
        One of :data:`MODES`: ``"suction"`` (x of :func:`bridge_lookup` is
        :math:`\\Delta p^*`) or ``"volume"`` (x is :math:`V^*`).
    **options
        ``"laplace_young"`` only: ``cache`` (bool, default True: read and write the
        table in the cache folder, :func:`dem_core.capillary.tables.cache_folder`).
        Its table covers :math:`\Delta p^*` in [1, 1e4] or :math:`V^*` in [1e-8, 0.1]
        (:attr:`BridgeModel.x_range`); a first build takes about a second per contact
        angle and mode (plus the first compilation of the solver).

    Returns
    -------
    BridgeModel

    Raises
    ------
    ValueError
        An unknown name or mode (the message lists the valid ones), a contact angle
        outside [0, pi/2), an unknown option; ``"laplace_young"`` at a contact angle
        where its table cannot be built (none known: built every 3 degrees from 0 to 89).
    """
    if name not in MODELS:
        raise ValueError(f"name must be one of {', '.join(map(repr, MODELS))}, got {checks.show(name)}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(map(repr, MODES))}, got {checks.show(mode)}")
    theta = check_contact_angle(contact_angle)
    if name == "laplace_young":
        from .tables import laplace_young_model
        unknown = sorted(set(options) - {"cache"})
        if unknown:
            raise ValueError(f"unknown option {unknown[0]!r} of the 'laplace_young' model; "
                             "valid: 'cache'")
        return laplace_young_model(theta, mode, **options)
    if options:
        raise ValueError(f"the {name!r} model takes no options, got {', '.join(map(repr, options))}")
    return _closed_form_model(name, theta, mode)


__all__ = ["MODELS", "MODES", "BridgeModel", "bridge_model", "bridge_lookup", "rupture_distance_lian",
           "check_contact_angle", "check_surface_tension", "VOLUME_MAX"]
