r"""Cohesive bonds between spheres: parameters, state and breakage events.

Contract
--------
A bond joins two spheres ``i < j``; it is created by
:meth:`~dem_core.scene.Scene.add_bonds` between spheres that touch or are
closer than a chosen gap, at the moment of the call, with the current centre
distance as its rest length. While intact it replaces the ordinary contact of
the pair (the pair is removed from the contact candidates); when a limit is
exceeded it breaks once and for all (law:
:mod:`dem_core.kernels.cohesion`), and the pair becomes an ordinary
frictional contact again.

Stiffness and strength of a bond: an elastic cylinder (beam) of radius
:math:`r_b = \lambda \min(r_i, r_j)` and length :math:`L = d_0` (the
parallel bond of Potyondy & Cundall 2004, Euler–Bernoulli beam terms):

.. math::
    k_n = \frac{E A}{L},\ k_s = \frac{G A}{L},\ k_r = \frac{E I}{L},\
    k_t = \frac{G J}{L},\qquad A = \pi r_b^2,\ I = \tfrac{\pi}{4} r_b^4,\
    J = 2I,\ G = \frac{E}{2(1+\nu)},

    F_{n,max} = \sigma_t A,\quad F_{s,max} = \tau_c A,\quad
    M_{b,max} = \frac{\sigma_t I}{r_b},\quad M_{t,max} = \frac{\tau_c J}{r_b},

i.e. a bond breaks in bending when its outer fibre reaches the tensile
strength and in twisting when it reaches the shear strength. A chain of
bonded spheres thus bends as an Euler–Bernoulli beam of bending stiffness
``E I``. ``rolling_factor`` and ``twisting_factor`` scale ``k_r, k_t`` (YADE's
``alphaKr``, ``alphaKtw``) and ``bending_strength`` / ``twisting_strength`` may
be given as moments [N m] directly (``inf``: no limit).

Energy
------
With ``track_energy`` the elastic energy of intact bonds is part of the
elastic energy, and the plastic work of ductile limits and the energy of a
bond that breaks count as dissipated. A bond that breaks while compressed
(overlapping spheres) hands the pair to the contact law, whose spring starts
at the current overlap: the total mechanical energy then jumps by that
contact's elastic energy (the interaction law changes, so does the potential);
bonds that break in tension, or while their spheres do not overlap, close the
balance (tests/test_bonds.py).

Events
------
Every broken bond keeps its time [s], contact point [m] and failure mode
(``1`` tension, ``2`` shear, ``3`` bending, ``4`` twisting); see
:meth:`~dem_core.scene.Scene.bond_events`.

References
----------
.. [1] Potyondy, D. O., Cundall, P. A. (2004). Int. J. Rock Mech. Min. Sci. 41:1329.
.. [2] Šmilauer, V. et al. (2015). Yade Documentation, ``CohFrictMat``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

FAILURE_MODES = {1: "tension", 2: "shear", 3: "bending", 4: "twisting"}


def _empty(shape, dtype=np.float64):
    return np.zeros(shape, dtype=dtype)


def _real(name, value, lo=0.0, strict=True, allow_inf=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not (allow_inf and value > 0)):
        raise ValueError(f"{name} must be finite{' or inf' if allow_inf else ''}, got {value!r}")
    if (strict and value <= lo) or (not strict and value < lo):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {lo:g}, got {value!r}")
    return value


@dataclass(frozen=True)
class BondParameters:
    """Material of a cohesive bond.

    Parameters
    ----------
    young : float
        Young's modulus E of the bond [Pa], > 0.
    poisson : float
        Poisson's ratio of the bond, in (-1, 0.5] (sets ``G``).
    tensile_strength : float
        Normal (tensile) cohesion sigma_t [Pa], > 0 (``inf``: unbreakable in tension).
    shear_strength : float
        Shear cohesion tau_c [Pa], > 0 (``inf``: unbreakable in shear).
    radius_factor : float
        lambda [-]: bond radius ``r_b = lambda min(r_i, r_j)``, > 0.
    friction : float or None
        Coulomb coefficient added to the shear strength under compression;
        default: that of the pair's materials.
    fragile : bool
        True: exceeding the shear, bending or twisting limit breaks the bond;
        False: those limits are plastic (the bond slides, hinges or twists at
        the limit and only breaks in tension).
    rolling_factor, twisting_factor : float
        Multipliers of ``k_r = EI/L`` and ``k_t = GJ/L``, >= 0.
    bending_strength, twisting_strength : float or None
        Moment limits [N m]; default ``sigma_t I / r_b`` and ``tau_c J / r_b``.
    """

    young: float
    poisson: float = 0.25
    tensile_strength: float = math.inf
    shear_strength: float = math.inf
    radius_factor: float = 1.0
    friction: float | None = None
    fragile: bool = True
    rolling_factor: float = 1.0
    twisting_factor: float = 1.0
    bending_strength: float | None = None
    twisting_strength: float | None = None

    def __post_init__(self):
        _real("young", self.young)
        if isinstance(self.poisson, bool) or not isinstance(self.poisson, (int, float)) \
                or not -1.0 < float(self.poisson) <= 0.5:
            raise ValueError(f"poisson must lie in (-1, 0.5], got {self.poisson!r}")
        _real("tensile_strength", self.tensile_strength, allow_inf=True)
        _real("shear_strength", self.shear_strength, allow_inf=True)
        _real("radius_factor", self.radius_factor)
        if self.friction is not None:
            _real("friction", self.friction, strict=False)
        _real("rolling_factor", self.rolling_factor, strict=False)
        _real("twisting_factor", self.twisting_factor, strict=False)
        if self.bending_strength is not None:
            _real("bending_strength", self.bending_strength, allow_inf=True)
        if self.twisting_strength is not None:
            _real("twisting_strength", self.twisting_strength, allow_inf=True)
        if not isinstance(self.fragile, (bool, np.bool_)):
            raise TypeError(f"fragile must be a bool, got {self.fragile!r}")

    def bond_arrays(self, r_min: np.ndarray, rest: np.ndarray) -> dict[str, np.ndarray]:
        """Stiffnesses and limits for bonds of smaller radius ``r_min`` and rest length ``rest``."""
        rb = self.radius_factor * r_min
        area = math.pi * rb ** 2
        inertia = 0.25 * math.pi * rb ** 4
        polar = 2.0 * inertia
        shear_modulus = self.young / (2.0 * (1.0 + self.poisson))
        mb = (self.tensile_strength * inertia / rb if self.bending_strength is None
              else np.full_like(rb, self.bending_strength))
        mt = (self.shear_strength * polar / rb if self.twisting_strength is None
              else np.full_like(rb, self.twisting_strength))
        return dict(
            radius=rb, kn=self.young * area / rest, ks=shear_modulus * area / rest,
            kr=self.rolling_factor * self.young * inertia / rest,
            kt=self.twisting_factor * shear_modulus * polar / rest,
            fn_max=self.tensile_strength * area, fs_max=self.shear_strength * area,
            mb_max=np.asarray(mb, dtype=np.float64), mt_max=np.asarray(mt, dtype=np.float64))


@dataclass
class BondState:
    """Per-bond arrays (row ``b`` is bond id ``b``, in creation order).

    Attributes
    ----------
    bond_i, bond_j : (b,) int32
        The two spheres, ``i < j``.
    rest : (b,) float64
        Centre distance at creation [m].
    radius : (b,) float64
        Bond radius r_b [m].
    kn, ks : (b,) float64
        Normal and shear stiffness [N/m].
    kr, kt : (b,) float64
        Bending and twisting stiffness [N m/rad].
    fn_max, fs_max : (b,) float64
        Tensile and shear cohesion [N].
    mb_max, mt_max : (b,) float64
        Bending and twisting limits [N m].
    friction : (b,) float64
        Coulomb coefficient of the shear limit.
    fragile : (b,) uint8
    shear, bending : (b, 3) float64
        Shear force [N] and bending moment [N m] on ``i``.
    twisting, normal_force : (b,) float64
        Twisting moment on ``i`` along ``n`` [N m] and normal force (> 0
        compressive) [N].
    state : (b,) uint8
        0 intact, else the failure mode.
    created, break_time : (b,) float64
        Time of creation and of breakage [s] (nan while intact).
    break_position : (b, 3) float64
        Contact point at breakage [m].
    """

    bond_i: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    bond_j: np.ndarray = field(default_factory=lambda: _empty((0,), np.int32))
    rest: np.ndarray = field(default_factory=lambda: _empty((0,)))
    radius: np.ndarray = field(default_factory=lambda: _empty((0,)))
    kn: np.ndarray = field(default_factory=lambda: _empty((0,)))
    ks: np.ndarray = field(default_factory=lambda: _empty((0,)))
    kr: np.ndarray = field(default_factory=lambda: _empty((0,)))
    kt: np.ndarray = field(default_factory=lambda: _empty((0,)))
    fn_max: np.ndarray = field(default_factory=lambda: _empty((0,)))
    fs_max: np.ndarray = field(default_factory=lambda: _empty((0,)))
    mb_max: np.ndarray = field(default_factory=lambda: _empty((0,)))
    mt_max: np.ndarray = field(default_factory=lambda: _empty((0,)))
    friction: np.ndarray = field(default_factory=lambda: _empty((0,)))
    fragile: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    shear: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    bending: np.ndarray = field(default_factory=lambda: _empty((0, 3)))
    twisting: np.ndarray = field(default_factory=lambda: _empty((0,)))
    normal_force: np.ndarray = field(default_factory=lambda: _empty((0,)))
    state: np.ndarray = field(default_factory=lambda: _empty((0,), np.uint8))
    created: np.ndarray = field(default_factory=lambda: _empty((0,)))
    break_time: np.ndarray = field(default_factory=lambda: _empty((0,)))
    break_position: np.ndarray = field(default_factory=lambda: _empty((0, 3)))

    @property
    def n(self) -> int:
        """Number of bonds, intact and broken."""
        return self.bond_i.shape[0]

    @property
    def n_intact(self) -> int:
        """Number of intact bonds."""
        return int(np.count_nonzero(self.state == 0))

    def arrays(self) -> dict[str, np.ndarray]:
        """Every attribute array by name (the arrays themselves, not copies)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def append(self, **values: np.ndarray) -> None:
        """Append rows; ``values`` must hold every attribute with matching length."""
        for f in fields(self):
            old = getattr(self, f.name)
            new = np.ascontiguousarray(values[f.name], dtype=old.dtype).reshape((-1,) + old.shape[1:])
            setattr(self, f.name, np.ascontiguousarray(np.concatenate([old, new])))
