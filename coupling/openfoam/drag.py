r"""Fluid–particle drag laws of the OpenFOAM participant (pure NumPy), by name.

Contract
--------
A drag law is a :class:`DragLaw`: a name, a coefficient function
``coefficient(epsilon, re, diameter, viscosity)`` (NumPy arrays in, one value
per particle out) and the OpenFOAM cloud force model that makes the fluid feel
the same drag. :func:`register` adds one (:func:`unregister` removes it), :func:`get`
and :func:`names` find them; :class:`~coupling.openfoam.OpenFOAMParticipant` (``drag=``) and
:func:`drag_coefficient` take the name. Registered here: ``"ergun_wen_yu"``,
``"wen_yu"``, ``"di_felice"``.

Every law returns the drag coefficient :math:`K_i` [kg/s] of each particle,
so that the drag on particle :math:`i` is
:math:`\mathbf F_i = K_i\,(\mathbf u_f - \mathbf v_i)` with :math:`\mathbf u_f`
the *interstitial* fluid velocity of its cell and :math:`\mathbf v_i` its
velocity. The coefficients are those of DPMFoam's momentum equation
(Zhou et al.'s "set II" / model B [4]_: the full pressure gradient
:math:`\nabla p` balances the drag, so the drag closure carries the dynamic
pressure-gradient force and only the hydrostatic buoyancy
:math:`-\rho_f V_p \mathbf g` is added separately).

Symbols: :math:`\varepsilon` fluid fraction of the cell, :math:`d` diameter,
:math:`V_p = \pi d^3/6`, :math:`\mu, \rho` fluid viscosity and density,
:math:`Re = \rho\,|\mathbf u_f-\mathbf v|\,d/\mu`.

References
----------
.. [1] Ergun, S. (1952). Fluid flow through packed columns. Chem. Eng. Prog. 48:89–94.
.. [2] Wen, C. Y. & Yu, Y. H. (1966). Mechanics of fluidization. Chem. Eng. Prog. Symp. Ser. 62:100–111.
.. [3] Gidaspow, D. (1994). Multiphase Flow and Fluidization. Academic Press.
.. [4] Zhou, Z. Y., Kuang, S. B., Chu, K. W. & Yu, A. B. (2010). Discrete particle
   simulation of particle–fluid flow: model formulations and their applicability.
   J. Fluid Mech. 661:482–510.
.. [5] Di Felice, R. (1994). The voidage function for fluid–particle interaction
   systems. Int. J. Multiphase Flow 20:153–159.
.. [6] Schiller, L. & Naumann, A. (1933). Über die grundlegenden Berechnungen bei
   der Schwerkraftaufbereitung. Z. Ver. Dtsch. Ing. 77:318–320.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["DragLaw", "di_felice", "drag_coefficient", "ergun_minimum_fluidisation_velocity",
           "ergun_pressure_gradient", "ergun_wen_yu", "get", "names", "register",
           "schiller_naumann_cd_re", "terminal_velocity", "unregister", "wen_yu"]


@dataclass(frozen=True)
class DragLaw:
    r"""A drag law (see the module docstring).

    Attributes
    ----------
    name : str
        The name it is selected by.
    coefficient : callable
        ``coefficient(epsilon, re, diameter, viscosity) -> K`` [kg/s]: fluid
        fraction :math:`\varepsilon` of each particle's cell, particle Reynolds
        number :math:`Re = \rho |\mathbf u_f - \mathbf v| d/\mu` (interstitial
        slip), diameter :math:`d` [m] and fluid viscosity :math:`\mu` [Pa s].
    openfoam_model : str
        OpenFOAM's particle force model written into the template case
        (``ErgunWenYuDrag``, ``WenYuDrag``...): the drag the fluid feels.
    openfoam_same : bool
        Whether ``openfoam_model`` is this very law. Only then the participant
        corrects the particles' drag so that it sums to the momentum OpenFOAM
        took from each cell; otherwise the fluid feels ``openfoam_model`` and the
        particles feel this law.
    reference : str
        The source of the law.
    """
    name: str
    coefficient: Callable
    openfoam_model: str
    openfoam_same: bool = False
    reference: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"drag law name must be a non-empty str, got {self.name!r}")
        if not callable(self.coefficient):
            raise TypeError(f"drag law {self.name!r}: coefficient must be callable, got "
                            f"{type(self.coefficient).__name__}")
        if not isinstance(self.openfoam_model, str) or not self.openfoam_model.isidentifier():
            raise ValueError(f"drag law {self.name!r}: openfoam_model must be the name of an "
                             f"OpenFOAM particle force model, got {self.openfoam_model!r}")


_LAWS: dict[str, DragLaw] = {}


def register(law: DragLaw) -> DragLaw:
    """Register ``law`` under ``law.name`` (returns it); registering the same law
    again does nothing.

    Raises
    ------
    TypeError
        ``law`` is not a :class:`DragLaw`.
    ValueError
        Another law is registered under that name.
    """
    if not isinstance(law, DragLaw):
        raise TypeError(f"a drag law must be a coupling.openfoam.drag.DragLaw, got "
                        f"{type(law).__name__}")
    known = _LAWS.get(law.name)
    if known is not None and known is not law:
        raise ValueError(f"a drag law named {law.name!r} is already registered; choose another name")
    _LAWS[law.name] = law
    return law


def get(name: str) -> DragLaw:
    """The drag law registered under ``name``.

    Raises
    ------
    TypeError
        ``name`` is not a str.
    ValueError
        No law of that name; the message lists the registered names.
    """
    if not isinstance(name, str):
        raise TypeError(f"drag must be a drag law name, one of {names()}, got {name!r}")
    law = _LAWS.get(name)
    if law is None:
        raise ValueError(f"unknown drag law {name!r}; use one of {names()}")
    return law


def unregister(name: str) -> DragLaw:
    """Remove the drag law registered under ``name`` and return it; errors as :func:`get`."""
    law = get(name)
    del _LAWS[name]
    return law


def names() -> tuple:
    """Names of the registered drag laws, in the order registered."""
    return tuple(_LAWS)


def schiller_naumann_cd_re(re):
    r"""Schiller–Naumann :math:`C_D Re` (OpenFOAM's ``CdRe``) [6]_.

    .. math:: C_D Re = 24\,(1 + 0.15\,Re^{0.687})\ (Re < 1000), \quad 0.44\,Re\ \text{otherwise}
    """
    re = np.asarray(re, dtype=np.float64)
    return np.where(re < 1000.0, 24.0 * (1.0 + 0.15 * re ** 0.687), 0.44 * re)


def wen_yu(epsilon, re, diameter, viscosity):
    r"""Wen–Yu coefficient [2]_ as in OpenFOAM's ``WenYuDrag``.

    .. math:: K = \tfrac34 V_p\, C_D Re(\varepsilon Re)\, \mu\, \varepsilon^{-2.65}/(\varepsilon d^2)

    (for one particle in an unbounded fluid, :math:`\varepsilon \to 1`, this is
    Schiller–Naumann drag :math:`C_D \tfrac12\rho u^2 \pi d^2/4`).
    """
    eps = np.asarray(epsilon, dtype=np.float64)
    d = np.asarray(diameter, dtype=np.float64)
    vp = np.pi / 6.0 * d ** 3
    return 0.75 * vp * schiller_naumann_cd_re(eps * re) * viscosity * eps ** -2.65 / (eps * d * d)


def ergun_wen_yu(epsilon, re, diameter, viscosity):
    r"""Gidaspow's blend [3]_: Ergun [1]_ for :math:`\varepsilon < 0.8`, Wen–Yu above (``ErgunWenYuDrag``).

    .. math:: K = V_p \left(150\,\frac{1-\varepsilon}{\varepsilon} + 1.75\,Re\right)
              \frac{\mu}{\varepsilon d^2} \quad (\varepsilon < 0.8)

    Summed over the :math:`n = (1-\varepsilon)/V_p` particles of a unit volume
    with the interstitial velocity :math:`u = U_s/\varepsilon`, this is Ergun's
    pressure gradient
    :math:`150\mu(1-\varepsilon)^2 U_s/(\varepsilon^3 d^2) + 1.75\rho(1-\varepsilon)U_s^2/(\varepsilon^3 d)`.
    """
    eps = np.asarray(epsilon, dtype=np.float64)
    d = np.asarray(diameter, dtype=np.float64)
    re = np.asarray(re, dtype=np.float64)
    vp = np.pi / 6.0 * d ** 3
    ergun = vp * (150.0 * (1.0 - eps) / eps + 1.75 * re) * viscosity / (eps * d * d)
    return np.where(eps < 0.8, ergun, wen_yu(eps, re, d, viscosity))


def di_felice(epsilon, re, diameter, viscosity):
    r"""Di Felice's voidage function [5]_ with the Dallavalle drag coefficient.

    With :math:`Re_s = \varepsilon Re` (superficial slip),

    .. math::

        C_D = (0.63 + 4.8/\sqrt{Re_s})^2, \quad
        \chi = 3.7 - 0.65 \exp\!\left(-\tfrac12 (1.5 - \log_{10} Re_s)^2\right),

        K = \tfrac12 \rho\, C_D\, \tfrac{\pi d^2}{4}\, \varepsilon^{2-\chi}\, |\mathbf u_f - \mathbf v|
          = \tfrac{\pi}{8} C_D\, Re_s\, \mu\, d\, \varepsilon^{1-\chi}.
    """
    eps = np.asarray(epsilon, dtype=np.float64)
    d = np.asarray(diameter, dtype=np.float64)
    re_s = np.maximum(eps * np.asarray(re, dtype=np.float64), 1e-12)
    cd = (0.63 + 4.8 / np.sqrt(re_s)) ** 2
    chi = 3.7 - 0.65 * np.exp(-0.5 * (1.5 - np.log10(re_s)) ** 2)
    return np.pi / 8.0 * cd * re_s * viscosity * d * eps ** (1.0 - chi)


for _law in (DragLaw("ergun_wen_yu", ergun_wen_yu, "ErgunWenYuDrag", True,
                     "Gidaspow (1994); Ergun (1952); Wen & Yu (1966)"),
             DragLaw("wen_yu", wen_yu, "WenYuDrag", True, "Wen & Yu (1966)"),
             DragLaw("di_felice", di_felice, "WenYuDrag", False, "Di Felice (1994)")):
    register(_law)
del _law


def drag_coefficient(law: str, epsilon, slip_speed, diameter, density: float, viscosity: float):
    """Drag coefficient :math:`K_i` [kg/s] of the law named ``law`` (see the module docstring).

    Parameters
    ----------
    law : str
        A registered drag law (:func:`names`): ``"ergun_wen_yu"``, ``"wen_yu"``,
        ``"di_felice"`` or one added by :func:`register`.
    epsilon : (n,) array_like
        Fluid fraction of each particle's cell, in (0, 1].
    slip_speed : (n,) array_like
        :math:`|\\mathbf u_f - \\mathbf v|` [m/s].
    diameter : (n,) array_like
        [m]
    density, viscosity : float
        Fluid density [kg/m^3] and dynamic viscosity [Pa s].

    Raises
    ------
    ValueError
        Unknown ``law`` (the message lists the registered ones).
    """
    coefficient = get(law).coefficient
    re = density * np.asarray(slip_speed, dtype=np.float64) * np.asarray(diameter, dtype=np.float64) / viscosity
    return coefficient(epsilon, re, diameter, viscosity)


def ergun_pressure_gradient(superficial_velocity, epsilon, diameter, density, viscosity):
    r"""Ergun's pressure gradient [Pa/m] of a fixed bed [1]_.

    .. math:: \frac{\Delta p}{L} = 150\frac{\mu (1-\varepsilon)^2 U_s}{\varepsilon^3 d^2}
              + 1.75 \frac{\rho (1-\varepsilon) U_s^2}{\varepsilon^3 d}
    """
    u = superficial_velocity
    e = epsilon
    return (150.0 * viscosity * (1 - e) ** 2 * u / (e ** 3 * diameter ** 2)
            + 1.75 * density * (1 - e) * u * abs(u) / (e ** 3 * diameter))


def ergun_minimum_fluidisation_velocity(epsilon, diameter, particle_density, density, viscosity, g=9.81):
    r"""Minimum fluidisation velocity [m/s]: Ergun's gradient equals the buoyant weight [1]_, [3]_.

    Solves :math:`\Delta p/L\,(U_{mf}) = (1-\varepsilon)(\rho_p - \rho) g` for :math:`U_{mf} > 0`.
    """
    a = 1.75 * density * (1 - epsilon) / (epsilon ** 3 * diameter)
    b = 150.0 * viscosity * (1 - epsilon) ** 2 / (epsilon ** 3 * diameter ** 2)
    c = -(1 - epsilon) * (particle_density - density) * g
    return (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)


def terminal_velocity(law, diameter, particle_density, density, viscosity, g=9.81, epsilon=1.0):
    r"""Settling speed [m/s] where drag balances the buoyant weight, :math:`K v = V_p (\rho_p - \rho) g`.

    Solved by bisection on :math:`v` (the balance is monotonic in :math:`v`).
    """
    weight = np.pi / 6.0 * diameter ** 3 * (particle_density - density) * g
    lo, hi = 0.0, 1.0
    while drag_coefficient(law, epsilon, hi, diameter, density, viscosity) * hi < weight:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if drag_coefficient(law, epsilon, mid, diameter, density, viscosity) * mid < weight:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
