r"""Adaptive time step from the contact stiffnesses (YADE's ``GlobalStiffnessTimeStepper``).

Contract
--------
:func:`body_stiffness` sums, for every sphere, the diagonal of the stiffness
its touching contacts (sphere–sphere and sphere–wall) give it, with the
contact laws' own ``stiffness`` functions (:mod:`dem_core.laws`: the tangent
normal and tangential stiffness at the current overlap).
:func:`stiffness_critical_dt` turns them into a stable step estimate.
:class:`StiffnessTimeStep`, set as ``scene.time_stepper``, makes that estimate the
scene's critical step (steps above it are refused, as above the P-wave
estimate otherwise) and its default step, re-evaluated every ``interval`` steps
of :meth:`Scene.run <dem_core.scene.Scene.run>` when no ``dt`` is passed. The
step it chooses is kept in ``scene.dt`` (saved in checkpoints), so a restart
continues with the same steps.

Coming from YADE: ``GlobalStiffnessTimeStepper(timestepSafetyCoefficient=s,
timeStepUpdateInterval=n)`` is ``scene.time_stepper = StiffnessTimeStep(safety=s,
interval=n)``; YADE's ``defaultDt`` (before any contact) is here the law's
default step (``dt_fraction`` of the P-wave / Rayleigh estimate), and its growth
limit of 5 % per update is ``max_growth=1.05``. ``PWaveTimeStep`` is the default
``scene.time_stepper = None``. ``maxDt`` and density scaling are not offered.

Units: SI (m, s, N, Pa).
"""
from __future__ import annotations

import math

import numpy as np

from . import _checks as chk
from . import materials as mat
from .kernels.stiffness import contact_stiffness

__all__ = ["StiffnessTimeStep", "body_stiffness", "stiffness_critical_dt"]


def _stiffness_of(scene, mat_a, mat_b, delta, r1, r2, r_eff, m_eff):
    kn = np.zeros(delta.size)
    ks = np.zeros(delta.size)
    if delta.size:
        _, laws = mat.scene_laws(scene.materials)
        scene._resolved(contact_stiffness, ("mat_a", "mat_b", "delta", "r1", "r2", "r_eff", "m_eff", "kn", "ks"))(
            laws, scene._table, mat_a, mat_b, delta, r1, r2, r_eff, m_eff, kn, ks)
    return kn, ks


def body_stiffness(scene) -> tuple[np.ndarray, np.ndarray]:
    r"""Diagonal translational and rotational stiffness of every sphere from its touching contacts.

    Returns
    -------
    translation : ndarray, shape (n, 3)
        :math:`K_a = \sum_c \big(k_s + (k_n - k_s)\, n_{c,a}^2\big)` [N/m].
    rotation : ndarray, shape (n, 3)
        :math:`K^r_a = \sum_c k_s\, r^2 (1 - n_{c,a}^2)` [N m/rad], ``r`` the sphere radius.

    Notes
    -----
    Sums over the touching sphere–sphere contacts (both spheres) and sphere–wall
    contacts (a wall counts with the sphere's radius and mass, as in the force loop),
    :math:`n_c` the contact normal, :math:`k_n, k_s` the tangent stiffnesses of the
    law at the current overlap (Hertz–Mindlin: they grow with the overlap). Sliding
    contacts keep :math:`k_s`, facets, bonds and rolling springs are not included
    (bonds and clumps have their own limit, taken with it by :class:`StiffnessTimeStep`).
    """
    ps, ws = scene.particles, scene.walls
    n = ps.n
    kt = np.zeros((n, 3))
    kr = np.zeros((n, 3))
    if n == 0:
        return kt, kr
    touch = scene.contact_mask()          # rebuilds the candidate lists if due
    cs = scene.contacts
    i, j = cs.pair_i[touch], cs.pair_j[touch]
    if hasattr(scene, "branch_vectors"):
        branch = scene.branch_vectors()[touch]
    else:
        branch = ps.position[j] - ps.position[i]
    dist = np.sqrt(np.einsum("ij,ij->i", branch, branch))
    ri, rj = ps.radius[i], ps.radius[j]
    mi, mj = ps.mass[i], ps.mass[j]
    kn, ks = _stiffness_of(scene, ps.material[i], ps.material[j], ri + rj - dist, ri, rj, ri * rj / (ri + rj),
                           mi * mj / (mi + mj))
    nrm2 = (branch / dist[:, None]) ** 2 if dist.size else np.zeros((0, 3))
    k_pair = ks[:, None] + (kn - ks)[:, None] * nrm2
    for a in range(3):
        kt[:, a] += np.bincount(i, k_pair[:, a], n) + np.bincount(j, k_pair[:, a], n)
        kr[:, a] += (np.bincount(i, ks * ri ** 2 * (1.0 - nrm2[:, a]), n)
                     + np.bincount(j, ks * rj ** 2 * (1.0 - nrm2[:, a]), n))
    p, w = cs.wall_particle, cs.wall_index
    if p.size:
        delta = ps.radius[p] - np.einsum("ij,ij->i", ps.position[p] - ws.point[w], ws.normal[w])
        on = delta > 0.0
        p, w, delta = p[on], w[on], delta[on]
        r = ps.radius[p]
        kn, ks = _stiffness_of(scene, ps.material[p], ws.material[w], delta, r, r, r, ps.mass[p])
        nrm2 = ws.normal[w] ** 2
        for a in range(3):
            kt[:, a] += np.bincount(p, ks + (kn - ks) * nrm2[:, a], n)
            kr[:, a] += np.bincount(p, ks * r ** 2 * (1.0 - nrm2[:, a]), n)
    return kt, kr


def stiffness_critical_dt(scene) -> float:
    r"""Stable step estimate [s] from the contact stiffnesses (``inf`` without contacts).

    .. math::
        \Delta t_{crit} = \min_p \sqrt{2}\,\sqrt{\min\Big(\frac{m_p}{\max_a K_{p,a}},\
        \min_a \frac{I_p}{K^r_{p,a}}\Big)}

    over the spheres with contacts (:func:`body_stiffness`). For a sphere whose
    neighbours move against it, the leapfrog limit :math:`2/\omega` of a mass
    :math:`m` on a stiffness :math:`K` is :math:`\sqrt{2 m / K}` (a two-sphere
    oscillator: exactly :math:`2/\omega`, :math:`\omega^2 = 2k/m`; a sphere of a
    simple cubic lattice: the zone-boundary mode, :math:`\omega^2 = 2K_a/m`); it is
    an estimate, as YADE's, not a bound for very different masses in contact.

    References
    ----------
    .. [1] Šmilauer, V. et al. (2021). Yade documentation, 3rd ed.,
       ``GlobalStiffnessTimeStepper``. doi:10.5281/zenodo.5705394
    """
    kt, kr = body_stiffness(scene)
    ps = scene.particles
    with np.errstate(divide="ignore"):
        t2 = np.where(kt.max(axis=1) > 0, ps.mass / kt.max(axis=1), np.inf)
        r2 = np.where(kr > 0, ps.inertia[:, None] / kr, np.inf).min(axis=1) if ps.n else t2
    sq = np.minimum(t2, r2)
    return float(math.sqrt(2.0 * sq.min())) if sq.size and math.isfinite(sq.min()) else math.inf


class StiffnessTimeStep:
    r"""The scene's time step from its contact stiffnesses, re-evaluated as it runs.

    Set it as ``scene.time_stepper = StiffnessTimeStep(...)``; ``None`` is the
    law's estimate (P-wave for the linear law, Rayleigh for Hertz–Mindlin).

    Parameters
    ----------
    safety : float
        Fraction of :func:`stiffness_critical_dt` taken as the step, in (0, 1]
        (YADE's ``timestepSafetyCoefficient``, 0.8).
    interval : int
        Steps between two evaluations (YADE's ``timeStepUpdateInterval``).
    max_growth : float
        Largest factor between two successive steps, >= 1 (YADE: 1.05): a step
        that shrinks follows at once, one that grows does so gradually.

    Notes
    -----
    Critical step (what :meth:`Scene.critical_dt` returns, and above which a step
    is refused): :func:`stiffness_critical_dt` of the current contacts, at most the
    limit of bonds and clumps; without contacts, the law's estimate. Default step
    (what :meth:`Scene.run` takes without ``dt``): ``safety`` times the critical
    step, at most ``max_growth`` times the previous one (``scene.dt``), evaluated
    at steps that are multiples of ``interval`` (the previous one in between);
    without contacts the law's default step.
    """

    def __init__(self, safety: float = 0.8, interval: int = 10, max_growth: float = 1.05):
        self.safety = chk.real_scalar("safety", safety, lo=0.0, lo_open=True, hi=1.0)
        self.interval = chk.integer("interval", interval, lo=1)
        self.max_growth = chk.real_scalar("max_growth", max_growth, lo=1.0)
        self._cache = None

    def __repr__(self) -> str:
        return f"StiffnessTimeStep(safety={self.safety}, interval={self.interval}, max_growth={self.max_growth})"

    def _key(self, scene):
        return (id(scene), scene.step_count, scene.time, scene._writes, scene.rebuild_count, len(scene.materials))

    def _evaluate(self, scene) -> tuple[float, float]:
        """``(critical, from_contacts)`` of the current state, cached per state."""
        key = self._key(scene)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        crit = stiffness_critical_dt(scene)
        contacts = math.isfinite(crit)
        if contacts:
            crit = min(crit, scene._extensions_critical_dt())
        else:
            crit = scene._law_critical_dt()
        value = (crit, contacts)
        self._cache = (key, value)
        return value

    def critical_dt(self, scene) -> float:
        """Critical step [s] of the scene's current state (Notes)."""
        return self._evaluate(scene)[0]

    def time_step(self, scene) -> float:
        """The step [s] to take now; sets ``scene.dt`` when it is evaluated (Notes)."""
        if (scene.dt is not None and scene.step_count % self.interval != 0
                and scene.dt <= self._evaluate(scene)[0]):
            return scene.dt
        key = self._key(scene)
        if scene.dt is not None and getattr(self, "_chosen", None) is not None and self._chosen[0] == key:
            return scene.dt
        crit, contacts = self._evaluate(scene)
        if contacts:
            dt = self.safety * crit
            if scene.dt is not None:
                dt = min(dt, self.max_growth * scene.dt)
        else:
            used, _ = mat.scene_laws(scene.materials)
            dt = min((law.dt_fraction for law in used), default=0.5) * crit
        scene.dt = dt
        self._chosen = (key, dt)
        return dt
