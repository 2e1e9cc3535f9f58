r"""Axisymmetric Laplace-Young solution of a pendular bridge between two spheres.

Problem
-------
A liquid bridge wets sphere 1 (radius :math:`R_1`, the smaller) on a cap of
half-angle (filling angle) :math:`\beta_1` and sphere 2 (radius :math:`R_2 = R_1/\kappa`,
:math:`\kappa \in [0, 1]`; :math:`\kappa = 0` is a plane) on a cap of half-angle
:math:`\beta_2`, with contact angle :math:`\theta \in [0, \pi/2)` on both; gravity is
neglected, so the meridian of the free surface has constant mean curvature
(Laplace-Young). Lengths are scaled by :math:`R_1`, pressures by :math:`\gamma/R_1`,
forces by :math:`\gamma R_1` (:mod:`dem_core.capillary`).

Formulation
-----------
Sphere 1 has its centre at :math:`z = 0` and its pole facing sphere 2 at :math:`z = 1`.
The meridian :math:`(z(\sigma), r(\sigma))` is parametrised by its arc length :math:`\sigma`
from the contact line on sphere 1, :math:`(z, r) = (\cos\beta_1, \sin\beta_1)`, with the
tangent angle :math:`\psi` (:math:`dz/d\sigma = \cos\psi`, :math:`dr/d\sigma = \sin\psi`); the
Laplace-Young equation with the suction :math:`\Delta p^* = (p_\text{gas} - p_\text{liquid}) R_1/\gamma` reads

.. math:: \frac{d\psi}{d\sigma} = \Delta p^* + \frac{\cos\psi}{r},\qquad
          \psi(0) = \beta_1 + \theta - \frac{\pi}{2}

(meridian curvature minus the azimuthal one; the initial angle is the contact angle
on sphere 1), and the liquid volume of revolution grows as :math:`dV/d\sigma = \pi r^2\cos\psi`
(Lian et al. 1993; Scholtès et al. 2009; Lambert et al. 2008, in arc length).

Shooting on the second contact line: a sphere of radius :math:`1/\kappa` centred on the axis
through the profile point :math:`(z, r)` meets the profile there at the filling angle
:math:`\beta_2 = \arcsin(\kappa r)` with contact angle :math:`\theta` when

.. math:: g(\sigma) = \psi + \theta + \arcsin(\kappa r) - \frac{\pi}{2} = 0 ,

so :func:`bridge_profile` integrates the profile from sphere 1 until `g` changes sign (the
first root that leaves liquid between the bodies, :math:`V > 0`) and refines the root there;
:func:`profile_to` instead integrates to a prescribed arc length, for the continuation, which
solves :math:`g = 0` itself (the contact line is then not always the first root). The root
fixes sphere 2, hence the
separation :math:`s^* = z - 1 - (1 - \cos\beta_2)/\kappa` (a plane at :math:`z - 1`), and the
volume :math:`V^*` (the volume of revolution minus the two spherical caps inside the spheres).

The axial force is a first integral of the profile,

.. math:: F^* = 2\pi r\cos\psi + \pi r^2\Delta p^*,

the same at the contact line on sphere 1 (:math:`2\pi\sin\beta_1\sin(\beta_1 + \theta) + \pi\sin^2\beta_1\,\Delta p^*`,
surface tension plus pressure on the wetted cap), at the neck (:math:`\psi = 0`, the gorge
method) and at sphere 2: :func:`bridge_profile` returns it at both contact lines, so their
difference is the integration error.

Integration is classical fourth-order Runge-Kutta on :math:`(z, r, \cos\psi, \sin\psi, V)`
(no trigonometry in the steps). :func:`bridge_profile` limits the step by the curvature,
:math:`h = 0.02/(|\Delta p^*| + 1/r)` (a turn of at most 0.02 rad per step), so tiny and large
bridges take about the same number of steps; the force, volume and separation agree with
those at a 40 times smaller turn to about 2e-9 relative. :func:`profile_to`, which the
continuation uses, takes :data:`N_STEPS` uniform steps (1e-7 relative on the rupture
separation against 600 steps).

The functions here are compiled with ``JIT_VECTOR`` (no division traps): a Runge-Kutta
stage that reaches the axis gives inf or nan, which the radius check after each step
turns into a failed profile.

Rupture
-------
For a given :math:`\Delta p^*` (constant suction) or :math:`V^*` (constant volume) the solutions
form a one-parameter family; the separation has a maximum along it, the rupture separation
:math:`s^*_c` beyond which no bridge exists (Lian et al. 1993; Scholtès et al. 2009). Of the
two bridges at a smaller separation the one on the side of touching bodies is the stable
one. :func:`follow_branch` follows the family from touching bodies (:func:`suction_touching`,
:func:`volume_touching`) past the maximum by pseudo-arclength continuation.

References
----------
.. [1] Lian, G., Thornton, C., Adams, M. J. (1993). A theoretical study of the liquid
   bridge forces between two rigid spherical bodies. J. Colloid Interface Sci. 161, 138-147.
.. [2] Willett, C. D., Adams, M. J., Johnson, S. A., Seville, J. P. K. (2000). Capillary
   bridges between two spherical bodies. Langmuir 16, 9396-9405.
.. [3] Scholtès, L., Chareyre, B., Nicot, F., Darve, F. (2009). Micromechanics of granular
   materials with capillary effects. Int. J. Eng. Sci. 47, 64-75.
.. [4] Lambert, P., Chau, A., Delchambre, A., Régnier, S. (2008). Comparison between two
   capillary forces models. Langmuir 24, 3157-3163.
.. [5] Megias-Alguacil, D., Gauckler, L. J. (2009). Capillary forces between two solid
   spheres linked by a concave liquid bridge: regions of existence and forces mapping.
   AIChE J. 55, 1103-1109.
"""
from __future__ import annotations

import math

import numpy as np

from coupling._jit import JIT_VECTOR as JIT, njit

#: largest turn of the tangent per Runge-Kutta step [rad]
TURN_PER_STEP = 0.02
#: profile failure codes of :func:`bridge_profile`
OK, NO_CONTACT, HIT_AXIS = 0, 1, 2


@njit(**JIT)
def _rhs(r, c, sn, dp):
    k = dp + c / r
    return c, sn, -sn * k, c * k, math.pi * r * r * c


@njit(**JIT)
def _rk4(z, r, c, sn, v, h, dp):
    """One classical Runge-Kutta step of (z, r, cos psi, sin psi, V) (no trigonometry:
    d(cos psi) = -sin psi dpsi, d(sin psi) = cos psi dpsi)."""
    k1z, k1r, k1c, k1s, k1v = _rhs(r, c, sn, dp)
    k2z, k2r, k2c, k2s, k2v = _rhs(r + 0.5 * h * k1r, c + 0.5 * h * k1c, sn + 0.5 * h * k1s, dp)
    k3z, k3r, k3c, k3s, k3v = _rhs(r + 0.5 * h * k2r, c + 0.5 * h * k2c, sn + 0.5 * h * k2s, dp)
    k4z, k4r, k4c, k4s, k4v = _rhs(r + h * k3r, c + h * k3c, sn + h * k3s, dp)
    w = h / 6.0
    return (z + w * (k1z + 2.0 * k2z + 2.0 * k3z + k4z),
            r + w * (k1r + 2.0 * k2r + 2.0 * k3r + k4r),
            c + w * (k1c + 2.0 * k2c + 2.0 * k3c + k4c),
            sn + w * (k1s + 2.0 * k2s + 2.0 * k3s + k4s),
            v + w * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))


@njit(**JIT)
def _contact_gap(r, c, sn, theta, kappa):
    """g of the module docstring: zero where sphere 2 meets the profile at angle theta."""
    q = kappa * r
    if q >= 1.0:
        return math.inf
    return math.atan2(sn, c) + theta + math.asin(q) - 0.5 * math.pi


@njit(**JIT)
def bridge_profile(dp, beta1, theta, kappa, s_max):
    r"""Integrate one bridge meridian from sphere 1 to the contact line on sphere 2.

    Parameters
    ----------
    dp : float
        Suction :math:`\Delta p^*` [-] (any sign).
    beta1 : float
        Filling angle on sphere 1 [rad], in (0, pi/2).
    theta : float
        Contact angle [rad], in [0, pi/2).
    kappa : float
        :math:`R_1/R_2` [-] in [0, 1].
    s_max : float
        Give up once the profile is further than this separation [-] from sphere 1.

    Returns
    -------
    code : int
        :data:`OK`, :data:`NO_CONTACT` (no contact line before ``s_max``) or
        :data:`HIT_AXIS` (the profile pinches off).
    s, volume, force, force_end, beta2, neck, length : float
        Separation :math:`s^*`, volume :math:`V^*`, force :math:`F^*` at the contact line on
        sphere 1 and on sphere 2 (equal to integration error), filling angle on sphere 2
        [rad], smallest profile radius (the neck radius, or the contact-line radius of a
        bridge without a neck), arc length of the meridian.
    """
    r = math.sin(beta1)
    z = math.cos(beta1)
    c = math.sin(beta1 + theta)           # cos(psi(0)), psi(0) = beta1 + theta - pi/2
    sn = -math.cos(beta1 + theta)         # sin(psi(0))
    v = 0.0
    force = 2.0 * math.pi * r * c + math.pi * r * r * dp
    neck = r
    g = _contact_gap(r, c, sn, theta, kappa)
    nan = math.nan
    r_floor = 1e-6 * r
    sigma = 0.0
    for _ in range(2000000):
        h = TURN_PER_STEP / (abs(dp) + 1.0 / r)
        z1, r1, c1, s1, v1 = _rk4(z, r, c, sn, v, h, dp)
        if not (r1 > r_floor):
            return HIT_AXIS, nan, nan, nan, nan, nan, nan, nan
        g1 = _contact_gap(r1, c1, s1, theta, kappa)
        if g1 * g <= 0.0 and g1 != g:
            # refine the root in [0, h] by the Illinois (regula falsi) method,
            # re-stepping from the start of the step
            a, ga, b, gb = 0.0, g, h, g1
            side = 0
            for _ in range(100):
                t = b - gb * (b - a) / (gb - ga)
                zt, rt, ct, st, vt = _rk4(z, r, c, sn, v, t, dp)
                gt = _contact_gap(rt, ct, st, theta, kappa)
                if gt * gb < 0.0:
                    a, ga = b, gb
                    side = 0
                else:
                    ga = 0.5 * ga if side == 1 else ga
                    side = 1
                b, gb = t, gt
                if abs(gt) < 1e-14 or abs(b - a) < 1e-15 * h:
                    break
            ze, re, ce, se, ve = _rk4(z, r, c, sn, v, b, dp)
            q = kappa * re
            beta2 = math.asin(q)
            c2 = math.sqrt(1.0 - q * q)
            # (1 - cos b2)/kappa and the cap height on sphere 2, without cancellation
            depth = kappa * re * re / (1.0 + c2)
            s = ze - 1.0 - depth
            h1 = 1.0 - math.cos(beta1)
            cap1 = math.pi * h1 * h1 * (3.0 - h1) / 3.0
            cap2 = math.pi * depth * re * re / (1.0 + c2) - math.pi * depth ** 3 / 3.0
            volume = ve - cap1 - cap2
            # a root where sphere 2 would cut sphere 1's cap (no liquid left) is no bridge:
            # look for the next one
            if volume > 0.0:
                force_end = 2.0 * math.pi * re * ce / math.hypot(ce, se) + math.pi * re * re * dp
                neck = min(neck, re)
                return OK, s, volume, force, force_end, beta2, neck, sigma + b
        z, r, c, sn, v, g = z1, r1, c1, s1, v1, g1
        sigma += h
        neck = min(neck, r)
        if z - 1.0 > s_max or c < -0.5:
            break
    return NO_CONTACT, nan, nan, nan, nan, nan, nan, nan


#: separation beyond which :func:`bridge_profile` gives up in the branch solvers
S_GIVE_UP = 4.0


@njit(**JIT)
def _state(dp, beta, theta, kappa):
    """(ok, s, V, F) of one bridge (:func:`bridge_profile`)."""
    code, s, v, f, f_end, beta2, neck, length = bridge_profile(dp, beta, theta, kappa, S_GIVE_UP)
    return code == OK, s, v, f


@njit(**JIT)
def toroidal_suction(beta, theta, kappa):
    r"""Suction of the toroidal (circular-meridian) bridge between touching spheres at
    filling angle :math:`\beta` (Fisher 1926; Lian et al. 1993): a first guess for the
    shooting. The meridian radius spans the gap at the contact line,
    :math:`r_1 = h/(\cos(\beta+\theta) + \cos(\beta_2+\theta))`, the neck is
    :math:`r_2 = \sin\beta - r_1(1 - \sin(\beta+\theta))`, :math:`\Delta p^* = 1/r_1 - 1/r_2`."""
    sb = math.sin(beta)
    q = kappa * sb
    beta2 = math.asin(min(q, 1.0))
    h = (1.0 - math.cos(beta)) + kappa * sb * sb / (1.0 + math.sqrt(max(1.0 - q * q, 0.0)))
    den = math.cos(beta + theta) + math.cos(beta2 + theta)
    r1 = h / max(den, 1e-3)
    r2 = sb - r1 * (1.0 - math.sin(beta + theta))
    if r2 <= 0.0:
        return 1.0 / r1
    return 1.0 / r1 - 1.0 / r2


@njit(**JIT)
def suction_touching(dp, theta, kappa):
    r"""Filling angle :math:`\beta_1` of the stable bridge between touching bodies
    (:math:`s^* = 0`) at suction :math:`\Delta p^* > 0`; nan if there is none.

    The separation along the family :math:`\beta_1 \mapsto s^*` rises from 0 (a vanishing
    bridge), passes its maximum (the rupture) and falls through 0 on the stable side:
    a scan over :math:`\beta_1` brackets that crossing, bisection refines it (a profile that
    meets no second contact line counts as :math:`s^* < 0`).
    """
    n = 48
    b_hi = 1.5
    b_lo = 1e-4
    best = -math.inf
    i_best = -1
    prev = b_lo
    for i in range(n):
        b = b_lo * (b_hi / b_lo) ** (i / (n - 1.0))
        ok, s, v, f = _state(dp, b, theta, kappa)
        if ok and s > best:
            best = s
            i_best = i
        if i_best >= 0 and i > i_best and not (ok and s > 0.0):
            lo, hi = prev, b
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                ok, s, v, f = _state(dp, mid, theta, kappa)
                if ok and s > 0.0:
                    lo = mid
                else:
                    hi = mid
                if hi - lo < 1e-13 * hi:
                    break
            # the bridge at the last s > 0 end (s within round-off of 0)
            return lo
        prev = b
    return math.nan


@njit(**JIT)
def _touching_suction_at(beta, theta, kappa, dp_guess):
    """Suction at which the bridge of filling angle beta spans touching bodies, s* = 0
    (secant on s from dp_guess; nan when it does not converge)."""
    scale = abs(dp_guess) + 1.0 / (beta * beta)
    d0 = dp_guess
    ok, s0, v, f = _state(d0, beta, theta, kappa)
    tries = 0
    while not ok and tries < 40:
        d0 = d0 - 0.1 * scale
        ok, s0, v, f = _state(d0, beta, theta, kappa)
        tries += 1
    if not ok:
        return math.nan
    d1 = d0 + 1e-3 * scale * (1.0 if s0 > 0.0 else -1.0)
    for _ in range(60):
        ok, s1, v, f = _state(d1, beta, theta, kappa)
        if not ok:
            d1 = 0.5 * (d0 + d1)
            continue
        if abs(s1) < 1e-11 * beta * beta + 4e-16:     # s carries round-off of z ~ 1
            return d1
        if s1 == s0:
            return math.nan
        step = -s1 * (d1 - d0) / (s1 - s0)
        lim = 0.5 * scale
        step = min(max(step, -lim), lim)
        d0, s0 = d1, s1
        d1 = d1 + step
        if abs(step) < 1e-14 * scale:
            return d1
    return math.nan


@njit(**JIT)
def _touching_suction(beta, theta, kappa, guess):
    """:func:`_touching_suction_at` from `guess`, else from the toroidal guess and a few
    others of both signs."""
    dp = _touching_suction_at(beta, theta, kappa, guess)
    sb = math.sin(beta)
    for other in (toroidal_suction(beta, theta, kappa), 0.0, -1.0 / sb, 1.0 / (sb * sb),
                  -2.0 / sb, 0.5 / sb):
        if math.isfinite(dp):
            break
        dp = _touching_suction_at(beta, theta, kappa, other)
    return dp


@njit(**JIT)
def _touching_log_volume(beta, theta, kappa, v_target, guess):
    """(ln(V/v_target), suction) of the bridge of filling angle beta between touching
    bodies; (nan, nan) if not found."""
    dp = _touching_suction(beta, theta, kappa, guess)
    if not math.isfinite(dp):
        return math.nan, math.nan
    ok, s, v, f = _state(dp, beta, theta, kappa)
    if not (ok and v > 0.0):
        return math.nan, math.nan
    return math.log(v / v_target), dp


@njit(**JIT)
def volume_touching(v_target, theta, kappa):
    r"""(:math:`\beta_1`, :math:`\Delta p^*`) of the bridge of volume :math:`V^*` between
    touching bodies; (nan, nan) if not found.

    Along the touching bridges (at each :math:`\beta_1` the suction that makes
    :math:`s^* = 0`, by a secant from the toroidal guess) the volume grows with
    :math:`\beta_1`: from the thin-gap guess :math:`\sin^4\beta_1 = 2 r_D V^*/\pi` the
    filling angle is bracketed (steps of 20 % in :math:`\beta_1`) and refined by the Illinois
    method on :math:`\ln V`.
    """
    rd = 2.0 / (1.0 + kappa)
    b0 = math.asin(min((2.0 * rd * v_target / math.pi) ** 0.25, 0.95))
    r0, dp0 = _touching_log_volume(b0, theta, kappa, v_target, toroidal_suction(b0, theta, kappa))
    if not math.isfinite(r0):
        return math.nan, math.nan
    if r0 == 0.0:
        return b0, dp0
    factor = 1.2 if r0 < 0.0 else 1.0 / 1.2
    b1, r1, dp1 = b0, r0, dp0
    for _ in range(40):
        b1 = b0 * factor
        if b1 >= 1.5:
            return math.nan, math.nan
        r1, dp1 = _touching_log_volume(b1, theta, kappa, v_target, dp0)
        if not math.isfinite(r1):
            return math.nan, math.nan
        if r1 * r0 <= 0.0:
            break
        b0, r0, dp0 = b1, r1, dp1
    if r1 * r0 > 0.0:
        return math.nan, math.nan
    la, ra, lb, rb = math.log(b0), r0, math.log(b1), r1
    dp = dp1
    side = 0
    for _ in range(80):
        lc = lb - rb * (lb - la) / (rb - ra)
        rc, dpc = _touching_log_volume(math.exp(lc), theta, kappa, v_target, dp)
        if not math.isfinite(rc):
            return math.nan, math.nan
        dp = dpc
        if abs(rc) < 1e-11:
            return math.exp(lc), dpc
        if rc * rb < 0.0:
            la, ra = lb, rb
            side = 0
        else:
            if side == 1:
                ra *= 0.5
            side = 1
        lb, rb = lc, rc
        if abs(lb - la) < 1e-13:
            return math.exp(lb), dp
    return math.nan, math.nan


#: Runge-Kutta steps of :func:`profile_to` (uniform in arc length)
N_STEPS = 200


@njit(**JIT)
def profile_to(dp, beta1, length, theta, kappa):
    r"""The meridian from sphere 1 integrated over a given arc length, sphere 2 put there.

    Unlike :func:`bridge_profile` the end is prescribed (:data:`N_STEPS` uniform steps),
    so every result is a smooth function of (`dp`, `beta1`, `length`): the branch
    continuation solves :math:`g = 0` for the end itself, and so follows a bridge whose
    contact line on sphere 2 is not the first root of `g` along the profile.

    Returns
    -------
    ok : bool
        The profile stays off the axis and does not enter sphere 2 before its end.
    g : float
        Contact-angle mismatch [-] at the end (module docstring; 0 for a bridge).
    s, volume, force, force_end, beta2 : float
        As :func:`bridge_profile` [-], for sphere 2 through the end point.
    """
    nan = math.nan
    r = math.sin(beta1)
    z = math.cos(beta1)
    c = math.sin(beta1 + theta)
    sn = -math.cos(beta1 + theta)
    v = 0.0
    force = 2.0 * math.pi * r * c + math.pi * r * r * dp
    h = length / N_STEPS
    zs = np.empty(N_STEPS)
    rs = np.empty(N_STEPS)
    r_floor = 1e-6 * r
    for k in range(N_STEPS):
        zs[k] = z
        rs[k] = r
        z, r, c, sn, v = _rk4(z, r, c, sn, v, h, dp)
        if not (r > r_floor):
            return False, nan, nan, nan, nan, nan, nan
    q = kappa * r
    if q >= 1.0:
        return False, nan, nan, nan, nan, nan, nan
    g = math.atan2(sn, c) + theta + math.asin(q) - 0.5 * math.pi
    c2 = math.sqrt(1.0 - q * q)
    depth = kappa * r * r / (1.0 + c2)
    s = z - 1.0 - depth
    h1 = 1.0 - math.cos(beta1)
    cap1 = math.pi * h1 * h1 * (3.0 - h1) / 3.0
    cap2 = math.pi * depth * r * r / (1.0 + c2) - math.pi * depth ** 3 / 3.0
    force_end = 2.0 * math.pi * r * c / math.hypot(c, sn) + math.pi * r * r * dp
    # inside sphere 2 (centre z + cos(beta2)/kappa on the axis, through the end point):
    # kappa (dz^2 + r_k^2 - r^2) - 2 cos(beta2) dz < 0 with dz = z_k - z (a plane: z_k > z)
    ok = True
    tol = 1e-9 * r * r
    for k in range(1, N_STEPS):
        dz = zs[k] - z
        if kappa * (dz * dz + rs[k] * rs[k] - r * r) - 2.0 * c2 * dz < -tol:
            ok = False
            break
    return ok, g, s, v - cap1 - cap2, force, force_end, math.asin(q)


@njit(**JIT)
def _residuals(u, volume_mode, x, scale, length0, theta, kappa):
    """(ok, e1, e2, s, V, F) at u = (ln beta1, dp scale, ln(length/length0)): e1 the
    contact mismatch, e2 the volume (ln V/x) or suction ((dp - x) scale) condition."""
    beta = math.exp(u[0])
    dp = u[1] / scale
    ok, g, s, v, f, f_end, beta2 = profile_to(dp, beta, math.exp(u[2]) * length0, theta, kappa)
    if not (ok and v > 0.0):
        return False, math.nan, math.nan, math.nan, math.nan, math.nan
    if volume_mode == TOUCHING:
        e2 = s / scale
    elif volume_mode:
        e2 = math.log(v / x)
    else:
        e2 = (dp - x) * scale
    return True, g, e2, s, v, f


@njit(**JIT)
def _det3(m):
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
            - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@njit(**JIT)
def _solve3(a, b):
    """Solution of the 3x3 system a y = b (Cramer's rule); nan when singular."""
    det = _det3(a)
    y = np.empty(3)
    if det == 0.0 or not math.isfinite(det):
        y[:] = math.nan
        return y
    for c in range(3):
        m = a.copy()
        m[:, c] = b
        y[c] = _det3(m) / det
    return y


#: third family of :func:`follow_branch` (besides suction, 0, and volume, 1): bridges
#: between touching bodies, followed towards larger volumes up to `x`
TOUCHING = 2

#: columns of a branch row: filling angle, suction, separation, volume, force, the
#: continuation unknowns u (3) and the tangent (3)
BETA, SUCTION, SEPARATION, VOLUME, FORCE, U0, T0 = 0, 1, 2, 3, 4, 5, 8
N_COLUMNS = 11


@njit(**JIT)
def _record(out, j, u, tangent, scale, s, v, f):
    out[j, BETA] = math.exp(u[0])
    out[j, SUCTION] = u[1] / scale
    out[j, SEPARATION] = s
    out[j, VOLUME] = v
    out[j, FORCE] = f
    out[j, U0:U0 + 3] = u
    out[j, T0:T0 + 3] = tangent


@njit(**JIT)
def follow_branch(volume_mode, x, theta, kappa, beta0, dp0, length0, u_start, t_start, h, out):
    r"""Follow a family of bridges from touching bodies past the rupture.

    The family holds the suction `x` (``volume_mode`` False) or the volume `x`. Its
    bridges solve two equations, the contact angle on sphere 2 and the held variable, in
    the three unknowns :math:`u = (\ln\beta_1, \Delta p^*\beta_{1,0}^2, \ln(\sigma_\text{end}/\sigma_0))`
    (:func:`profile_to`; :math:`\beta_{1,0}`, :math:`\sigma_0` of the touching bridge `beta0`,
    `length0`): a curve, followed by pseudo-arclength continuation from `u_start` in the
    direction `t_start`: a predictor step `h` along the tangent (the cross product of the
    finite-difference gradients), Newton-Broyden corrections on the two equations and the
    plane normal to the tangent, the step halved when they fail and doubled back to `h`
    when they succeed. Neither :math:`\beta_1` nor the suction nor the first contact along
    the profile parametrises the family to its rupture (:math:`\beta_1` turns, and at large
    contact angles the contact line becomes the second root of `g`); this curve does.
    It is followed while the separation rises and three steps beyond its maximum.

    With ``volume_mode`` :data:`TOUCHING` the curve is that of the bridges between
    touching bodies (:math:`s^* = 0` instead of the held variable), followed until the
    volume reaches `x`: the way to the touching bridges of large volumes at large contact
    angles, where :func:`volume_touching` (first contact along the profile) fails.

    Parameters
    ----------
    u_start, t_start : ndarray, shape (3,)
        Start point [-] (the touching bridge: ``(ln beta0, dp0 beta0**2, 0)``) and direction
        (from touching bodies: ``(-1, 0, 0)``, towards smaller filling angles; along the
        touching bridges: ``(1, 0, 0)``).
    out : ndarray, shape (m, N_COLUMNS)
        Filled with rows [-] (:data:`BETA`, :data:`SUCTION`, ... :data:`T0`).

    Returns
    -------
    int
        Rows filled; the maximum of the separation is interior (a rupture found) when
        the last three rows fall.
    """
    scale = beta0 * beta0
    u = u_start.copy()
    ok, e1, e2, s, v, f = _residuals(u, volume_mode, x, scale, length0, theta, kappa)
    if not ok:
        return 0
    tangent_prev = t_start.copy()
    _record(out, 0, u, tangent_prev, scale, s, v, f)
    i_max = 0
    s_max = s
    j = 1
    step = h
    delta = 1e-7
    jac = np.empty((3, 3))
    rhs = np.empty(3)
    for _ in range(30 * out.shape[0]):
        if j >= out.shape[0]:
            break
        # gradients of e1, e2 by forward differences
        good = True
        for c in range(3):
            w = u.copy()
            w[c] += delta
            okc, a1, a2, _s, _v, _f = _residuals(w, volume_mode, x, scale, length0, theta, kappa)
            if not okc:
                good = False
                break
            jac[0, c] = (a1 - e1) / delta
            jac[1, c] = (a2 - e2) / delta
        if not good:
            break
        tx = jac[0, 1] * jac[1, 2] - jac[0, 2] * jac[1, 1]
        ty = jac[0, 2] * jac[1, 0] - jac[0, 0] * jac[1, 2]
        tz = jac[0, 0] * jac[1, 1] - jac[0, 1] * jac[1, 0]
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if not (norm > 0.0):
            break
        tangent = np.array([tx, ty, tz]) / norm
        if np.dot(tangent, tangent_prev) < 0.0:
            tangent = -tangent
        jac[2, :] = tangent
        accepted = False
        while step > 1e-7 * h:
            p = u + step * tangent
            work = jac.copy()
            conv = False
            okp, q1, q2, sp, vp, fp = _residuals(p, volume_mode, x, scale, length0, theta, kappa)
            for _ in range(12):
                if not okp:
                    break
                if abs(q1) < 1e-11 and abs(q2) < 1e-11:
                    conv = True
                    break
                rhs[0] = -q1
                rhs[1] = -q2
                rhs[2] = -np.dot(tangent, p - u) + step
                dy = _solve3(work, rhs)
                if not np.all(np.isfinite(dy)):
                    break
                p = p + dy
                o1, o2 = q1, q2
                okp, q1, q2, sp, vp, fp = _residuals(p, volume_mode, x, scale, length0,
                                                      theta, kappa)
                # Broyden's update of the two equation rows
                dd = np.dot(dy, dy)
                if okp and dd > 0.0:
                    m1 = (q1 - o1) - np.dot(work[0], dy)
                    m2 = (q2 - o2) - np.dot(work[1], dy)
                    work[0] += m1 * dy / dd
                    work[1] += m2 * dy / dd
            if conv:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        u = p
        e1, e2 = q1, q2
        tangent_prev = tangent
        _record(out, j, u, tangent, scale, sp, vp, fp)
        if volume_mode == TOUCHING:
            if vp >= x:
                return j + 1
        elif sp > s_max:
            s_max = sp
            i_max = j
        elif j >= i_max + 3:
            return j + 1
        j += 1
        step = min(2.0 * step, h)
    return j


@njit(**JIT)
def touching_at_volume(v_target, theta, kappa, beta0, dp0, length0, u_guess):
    r"""The touching bridge of volume `v_target` near `u_guess` (unknowns of
    :func:`follow_branch` with the scales of `beta0`, `length0`): Newton on the contact angle,
    :math:`s^* = 0` and :math:`\ln(V/V^*) = 0` with a finite-difference Jacobian.

    Returns
    -------
    beta, dp, length : float
        The bridge [-] (nan when Newton fails).
    """
    scale = beta0 * beta0
    u = u_guess.copy()
    jac = np.empty((3, 3))
    res = np.empty(3)
    delta = 1e-7
    for _ in range(30):
        ok, e1, e2, s, v, f = _residuals(u, TOUCHING, 0.0, scale, length0, theta, kappa)
        if not ok:
            break
        res[0] = e1
        res[1] = e2
        res[2] = math.log(v / v_target)
        if abs(res[0]) < 1e-11 and abs(res[1]) < 1e-11 and abs(res[2]) < 1e-11:
            return math.exp(u[0]), u[1] / scale, math.exp(u[2]) * length0
        for c in range(3):
            w = u.copy()
            w[c] += delta
            okc, a1, a2, _s, vc, _f = _residuals(w, TOUCHING, 0.0, scale, length0, theta, kappa)
            if not okc:
                return math.nan, math.nan, math.nan
            jac[0, c] = (a1 - res[0]) / delta
            jac[1, c] = (a2 - res[1]) / delta
            jac[2, c] = (math.log(vc / v_target) - res[2]) / delta
        dy = _solve3(jac, -res)
        if not np.all(np.isfinite(dy)):
            break
        u = u + dy
    return math.nan, math.nan, math.nan
