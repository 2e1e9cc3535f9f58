r"""Drucker–Prager elastoplastic point with linear isotropic hardening.

Implicit (backward-Euler) return mapping to the smooth cone or its apex and
the consistent (algorithmic) tangent, following de Souza Neto, Perić & Owen
(2008), Computational Methods for Plasticity, Wiley, Sect. 8.3 (Boxes 8.8,
8.9). The increment can be split into ``substeps`` equal sub-increments, each
one return mapping; the tangent is then the exact derivative of the whole
sub-stepped map (chain rule through the sub-steps), so Newton keeps its
quadratic convergence.

Yield function and flow potential (stress tension positive,
:math:`p = \operatorname{tr}\sigma/3`, :math:`J_2 = \tfrac12 s:s`):

.. math::
    f = \sqrt{J_2} + \eta\,p - \xi\,c(\bar\varepsilon^p),\qquad
    g = \sqrt{J_2} + \bar\eta\,p,\qquad c = c_0 + H\,\bar\varepsilon^p

with the plane-strain Mohr–Coulomb match
:math:`\eta = 3\tan\phi/\sqrt{9 + 12\tan^2\phi}`,
:math:`\xi = 3/\sqrt{9 + 12\tan^2\phi}` and :math:`\bar\eta` from the
dilatancy angle :math:`\psi` in the same way.
"""
from __future__ import annotations

import numbers

import numpy as np

from .points import (I_DEV, ONE, MaterialPoint, PointFailure, _check_increment, _real, _stress_vector,
                     isotropic_elasticity, voigt_norm)

_SQRT2 = np.sqrt(2.0)


def plane_strain_match(angle: float) -> tuple[float, float]:
    r"""Drucker–Prager constants matching Mohr–Coulomb in plane strain.

    Returns
    -------
    (eta, xi) : tuple of float
        Dimensionless [-]: :math:`\eta = 3\tan\phi/\sqrt{9+12\tan^2\phi}`, :math:`\xi = 3/\sqrt{9+12\tan^2\phi}`
        (de Souza Neto et al. 2008, eq. 6.122).
    """
    t = np.tan(angle)
    d = np.sqrt(9.0 + 12.0 * t * t)
    return 3.0 * t / d, 3.0 / d


class DruckerPragerPoint(MaterialPoint):
    r"""Drucker–Prager point (see the module docstring for the model).

    Parameters
    ----------
    young, poisson : float
        Elastic constants [Pa], [-].
    cohesion : float
        Initial cohesion :math:`c_0` [Pa], >= 0.
    friction_angle : float
        Friction angle :math:`\phi` [rad], in [0, pi/2).
    dilatancy_angle : float, optional
        Dilatancy angle :math:`\psi` [rad], in [0, phi]; default phi (associative).
    hardening : float, optional
        Linear isotropic hardening modulus H [Pa] of the cohesion, >= 0.
    substeps : int, optional
        Number of equal sub-increments per update (>= 1). Exact tangent either way.
    initial_stress : array_like, shape (6,), optional
        Committed stress at the start [Pa], tension positive; must be admissible (f <= 0).
    """

    def __init__(self, young, poisson, cohesion, friction_angle, dilatancy_angle=None,
                 hardening=0.0, substeps=1, initial_stress=None):
        super().__init__()
        self.elastic = isotropic_elasticity(young, poisson)
        young, poisson = float(young), float(poisson)
        friction_angle = _real("friction_angle", friction_angle)
        cohesion, hardening = _real("cohesion", cohesion), _real("hardening", hardening)
        if dilatancy_angle is not None:
            dilatancy_angle = _real("dilatancy_angle", dilatancy_angle)
        self.compliance = np.linalg.inv(self.elastic)
        self.bulk = young / (3.0 * (1.0 - 2.0 * poisson))
        self.shear = young / (2.0 * (1.0 + poisson))
        if not (0.0 <= float(friction_angle) < np.pi / 2):
            hint = f" (degrees? np.radians({friction_angle:g}))" if np.pi / 2 <= friction_angle < 90 else ""
            raise ValueError(f"friction_angle must be in [0, pi/2) rad, got {friction_angle!r}{hint}")
        psi = friction_angle if dilatancy_angle is None else float(dilatancy_angle)
        if not (0.0 <= psi <= friction_angle):
            raise ValueError(f"dilatancy_angle must be in [0, friction_angle], got {psi!r}")
        if not (np.isfinite(cohesion) and cohesion >= 0):
            raise ValueError(f"cohesion must be >= 0 Pa, got {cohesion!r}")
        if not (np.isfinite(hardening) and hardening >= 0):
            raise ValueError(f"hardening must be >= 0 Pa, got {hardening!r}")
        if isinstance(substeps, bool) or not isinstance(substeps, numbers.Real) \
                or not np.isfinite(substeps) or int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if friction_angle == 0.0 and cohesion == 0.0:
            raise ValueError("cohesion and friction_angle cannot both be 0 (no strength)")
        self.cohesion, self.hardening, self.substeps = float(cohesion), float(hardening), int(substeps)
        self.eta, self.xi = plane_strain_match(float(friction_angle))
        self.eta_bar, _ = plane_strain_match(psi)
        s0 = _stress_vector("initial_stress", initial_stress)
        if self.yield_function(s0, 0.0) > 1e-9 * max(1.0, abs(s0).max()):
            raise ValueError(f"initial_stress {s0} is outside the yield surface")
        self._committed = {"stress": s0.copy(), "eqps": 0.0, "plastic": False}

    def yield_function(self, stress, eqps) -> float:
        """f(sigma, eps_p_bar) [Pa]; <= 0 inside the elastic domain."""
        p = stress[:3].mean()
        s = stress - p * ONE
        return voigt_norm(s) / _SQRT2 + self.eta * p - self.xi * (self.cohesion + self.hardening * eqps)

    def _return(self, stress_trial, eqps):
        """One return mapping. Returns stress, eqps, dsig/deps_tr, dsig/deqps_n, deqps/deps_tr, deqps/deqps_n, plastic."""
        K, G, H = self.bulk, self.shear, self.hardening
        eta, etab, xi = self.eta, self.eta_bar, self.xi
        p_tr = stress_trial[:3].mean()
        s_tr = stress_trial - p_tr * ONE
        norm_s = voigt_norm(s_tr)
        c_n = self.cohesion + H * eqps
        f_tr = norm_s / _SQRT2 + eta * p_tr - xi * c_n
        if f_tr <= 1e-12 * max(abs(p_tr), norm_s, xi * c_n, 1.0):
            return stress_trial, eqps, self.elastic, np.zeros(6), np.zeros(6), 1.0, False
        A = G + K * eta * etab + xi * xi * H
        dgamma = f_tr / A
        if norm_s / _SQRT2 - G * dgamma >= 0.0:            # smooth cone (Box 8.8)
            n = s_tr / norm_s
            stress = (1.0 - _SQRT2 * G * dgamma / norm_s) * s_tr + (p_tr - K * etab * dgamma) * ONE
            u = _SQRT2 * G * n + K * etab * ONE           # -dsigma/ddgamma
            a = (_SQRT2 * G * n + K * eta * ONE) / A      # ddgamma/deps_tr (dot with eng strain)
            fac = _SQRT2 * G * dgamma / norm_s
            D = (2.0 * G * (1.0 - fac) * I_DEV + 2.0 * G * fac * np.outer(n, n)
                 + K * np.outer(ONE, ONE) - np.outer(u, a))
            dsig_deq = u * (xi * H / A)
            return stress, eqps + xi * dgamma, D, dsig_deq, xi * a, 1.0 - xi * xi * H / A, True
        # apex (Box 8.9): s = 0
        if eta == 0.0 or etab == 0.0:
            raise PointFailure(f"apex return needs friction and dilatancy > 0 (p_trial = {p_tr:.3g} Pa)")
        alpha, beta = xi / eta, xi / etab
        denom = alpha * beta * H + K
        dev = (p_tr - beta * c_n) / denom
        p = p_tr - K * dev
        stress = p * ONE
        D = K * (1.0 - K / denom) * np.outer(ONE, ONE)
        dsig_deq = ONE * (K * beta * H / denom)
        deq_deps = alpha * K * ONE / denom
        return stress, eqps + alpha * dev, D, dsig_deq, deq_deps, 1.0 - alpha * beta * H / denom, True

    def update(self, strain_increment):
        de = _check_increment(strain_increment)
        n = self.substeps
        step = de / n
        stress = self._committed["stress"].copy()
        eqps = self._committed["eqps"]
        J = np.zeros((6, 6))       # dsigma_k / d(strain_increment)
        g = np.zeros(6)            # deqps_k / d(strain_increment)
        plastic = False
        for _ in range(n):
            trial = stress + self.elastic @ step
            # d trial / dDe = D_e (C_e J + I/n) = J + D_e/n
            dtrial = J + self.elastic / n
            stress, eqps_new, D, dsig_deq, deq_deps, deq_deq, plastic = self._return(trial, eqps)
            # D acts on elastic trial strain: d sigma = D C_e d trial + dsig_deq d eqps_n
            DC = D @ self.compliance
            J = DC @ dtrial + np.outer(dsig_deq, g)
            g = deq_deps @ (self.compliance @ dtrial) + deq_deq * g
            eqps = eqps_new
        self._trial = {"stress": stress, "eqps": float(eqps), "plastic": bool(plastic)}
        return stress.copy(), J

    def measures(self) -> dict[str, float]:
        s = self._committed["stress"]
        p = s[:3].mean()
        return {"equivalent_plastic_strain": float(self._committed["eqps"]),
                "mean_stress": float(p),
                "sqrt_j2": float(voigt_norm(s - p * ONE) / _SQRT2),
                "yielding": float(self._committed["plastic"])}
