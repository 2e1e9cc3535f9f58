r"""One compiled entry point for every bridge model: :func:`bridge_lookup`.

A model is packed into one 1-D float64 array (:data:`HEADER` slots, then the
model's own data), so that a kernel takes any model as the same argument type:

=====  ===============================================================
slot   content
=====  ===============================================================
0      model code (:data:`LAPLACE_YOUNG`, :data:`WILLETT`, :data:`RABINOVICH`)
1      mode code (:data:`SUCTION`: x is :math:`\Delta p^*`; :data:`VOLUME`: x is :math:`V^*`)
2, 3   contact angle :math:`\theta` [rad], :math:`\cos\theta`
4, 5   lowest and highest x the model covers
6-8    table sizes :math:`n_\kappa, n_x, n_w` (Laplace-Young only; else 0)
9-15   reserved (0)
=====  ===============================================================

A Laplace-Young table (:mod:`dem_core.capillary.tables`) follows: the axes
:math:`\kappa` (:math:`n_\kappa`), :math:`\ln x` (:math:`n_x`, uniform) and
:math:`w = \sqrt{1 - \eta}` (:math:`n_w`, uniform from 0 at rupture to 1 at contact), where
:math:`\eta = s^*/s^*_c` at constant suction and :math:`\eta = \ln(1 + s^*/a)/\ln(1 + s^*_c/a)`,
:math:`a = 0.1\sqrt{V^*/r_D}`, at constant volume (:func:`separation_coordinate`: the force
of a small bridge of given volume falls over separations of order :math:`\sqrt{V/R}`
(Willett et al. 2000), much shorter than its rupture distance :math:`V^{1/3}`),
then the scaled rupture separation :math:`\hat s_c(\kappa, x)` and the scaled force
:math:`\hat F` and other variable :math:`\hat y` on :math:`(\kappa, x, w)`, each C-ordered;
the scalings (:func:`unscale`) make all three smooth and of order one:

* force :math:`F^* = 2\pi r_D \hat F` with :math:`r_D = 2/(1+\kappa)` (:math:`\hat F \to \cos\theta`
  for a small bridge at contact);
* suction mode: :math:`s_c^* = \hat s_c/\Delta p^*`, :math:`V^* = r_D\hat y/\Delta p^{*2}`;
* volume mode: :math:`s_c^* = \hat s_c V^{*1/3}`, :math:`\Delta p^* = \hat y\sqrt{r_D/V^*}`.

Interpolation is linear in :math:`\kappa` and cubic (Catmull-Rom) on the uniform axes of
:math:`\ln x` and :math:`w` (32 table values per variable and lookup): the force-separation
curve has a square-root end at rupture, which is smooth in :math:`w`.

The functions here are compiled with ``JIT_VECTOR`` (no division traps): every division
is by a quantity the code has checked to be positive.
"""
from __future__ import annotations

import math

import numpy as np

from coupling._jit import JIT_VECTOR as JIT, njit

from .closed_forms import (derjaguin_radius, rabinovich_force, rupture_lian, thin_gap_rupture,
                           thin_gap_suction, thin_gap_volume, willett_force)

LAPLACE_YOUNG, WILLETT, RABINOVICH = 0, 1, 2
SUCTION, VOLUME = 0, 1
HEADER = 16
MODEL_CODES = {"laplace_young": LAPLACE_YOUNG, "willett": WILLETT, "rabinovich": RABINOVICH}
MODE_CODES = {"suction": SUCTION, "volume": VOLUME}


def pack_header(model: int, mode: int, theta: float, x_lo: float, x_hi: float,
                sizes=(0, 0, 0)) -> np.ndarray:
    """The :data:`HEADER` slots of a packed model (module docstring)."""
    head = np.zeros(HEADER)
    head[:9] = (model, mode, theta, math.cos(theta), x_lo, x_hi, *sizes)
    return head


@njit(**JIT)
def _closed_form(packed, s, x, ratio):
    model = int(packed[0])
    mode = int(packed[1])
    theta = packed[2]
    cos_theta = packed[3]
    rd = derjaguin_radius(ratio)
    if mode == SUCTION:
        s_c = thin_gap_rupture(x, rd, theta, cos_theta)
        if s >= s_c:
            return 0.0, 0.0, s_c
        volume = thin_gap_volume(s, x, rd, cos_theta)
        y = volume
    else:
        volume = x
        s_c = rupture_lian(volume, theta)
        if s >= s_c:
            return 0.0, 0.0, s_c
        y = thin_gap_suction(s, volume, rd, cos_theta)
    if model == WILLETT:
        f = willett_force(s, volume, rd, theta)
    else:
        f = rabinovich_force(s, volume, rd, theta)
    return f, y, s_c


@njit(**JIT)
def _bracket(axis, start, n, v):
    """Index i of the cell [axis[start+i], axis[start+i+1]] holding v (clamped) and the
    fraction t in [0, 1]."""
    if v <= axis[start]:
        return 0, 0.0
    if v >= axis[start + n - 1]:
        return n - 2, 1.0
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if axis[start + mid] <= v:
            lo = mid
        else:
            hi = mid
    a = axis[start + lo]
    return lo, (v - a) / (axis[start + lo + 1] - a)


@njit(**JIT)
def _cubic(f, n):
    """Catmull-Rom weights at position ``f`` (in index units, clamped to [0, n-1]) on a
    uniform axis of ``n >= 4`` points: the first index ``i0`` of four consecutive points and
    their weights. At the ends the missing point is the quadratic extrapolation of the
    three nearest (so the weights fold onto three points)."""
    i = min(max(int(math.floor(f)), 0), n - 2)
    t = min(max(f - i, 0.0), 1.0)
    t2 = t * t
    t3 = t2 * t
    wm = 0.5 * (-t + 2.0 * t2 - t3)
    w0 = 0.5 * (2.0 - 5.0 * t2 + 3.0 * t3)
    w1 = 0.5 * (t + 4.0 * t2 - 3.0 * t3)
    w2 = 0.5 * (t3 - t2)
    if i == 0:
        return 0, w0 + 3.0 * wm, w1 - 3.0 * wm, w2 + wm, 0.0
    if i == n - 2:
        return n - 4, 0.0, wm + w2, w0 - 3.0 * w2, w1 + 3.0 * w2
    return i - 1, wm, w0, w1, w2


@njit(**JIT)
def _row4(packed, base, a0, a1, a2, a3):
    return a0 * packed[base] + a1 * packed[base + 1] + a2 * packed[base + 2] + a3 * packed[base + 3]


@njit(**JIT)
def _interp2(packed, start, nx, ik, tk, jx, ax0, ax1, ax2, ax3):
    """Linear in kappa, cubic in ln x, of a (n_kappa, n_x) table at `start`."""
    base = start + ik * nx + jx
    return ((1.0 - tk) * _row4(packed, base, ax0, ax1, ax2, ax3)
            + tk * _row4(packed, base + nx, ax0, ax1, ax2, ax3))


@njit(**JIT)
def _interp3(packed, start, nx, nw, ik, tk, jx, ax0, ax1, ax2, ax3, jw, aw0, aw1, aw2, aw3):
    """Linear in kappa, cubic in ln x and in w, of a (n_kappa, n_x, n_w) table at `start`."""
    total = 0.0
    for dk in range(2):
        base = start + ((ik + dk) * nx + jx) * nw + jw
        v = (ax0 * _row4(packed, base, aw0, aw1, aw2, aw3)
             + ax1 * _row4(packed, base + nw, aw0, aw1, aw2, aw3)
             + ax2 * _row4(packed, base + 2 * nw, aw0, aw1, aw2, aw3)
             + ax3 * _row4(packed, base + 3 * nw, aw0, aw1, aw2, aw3))
        total += (tk if dk == 1 else 1.0 - tk) * v
    return total


@njit(**JIT)
def separation_coordinate(mode, s, s_c, x, rd):
    r"""The table coordinate :math:`w \in [0, 1]` of separation `s` (module docstring):
    :math:`w = \sqrt{1 - \eta}` with :math:`\eta = s/s_c` (suction mode) or
    :math:`\eta = \ln(1 + s/a)/\ln(1 + s_c/a)`, :math:`a = 0.1\sqrt{V^*/r_D}` (volume mode)."""
    if s <= 0.0:
        return 1.0
    if mode == SUCTION:
        eta = s / s_c
    else:
        a = 0.1 * math.sqrt(x / rd)
        eta = math.log1p(s / a) / math.log1p(s_c / a)
    return math.sqrt(max(1.0 - eta, 0.0))


@njit(**JIT)
def _laplace_young(packed, s, x, ratio):
    mode = int(packed[1])
    nk = int(packed[6])
    nx = int(packed[7])
    nw = int(packed[8])
    k0 = HEADER
    x0 = k0 + nk
    w0 = x0 + nx
    sc0 = w0 + nw
    f0 = sc0 + nk * nx
    y0 = f0 + nk * nx * nw
    ik, tk = _bracket(packed, k0, nk, ratio)
    lx = math.log(x)
    fx = (lx - packed[x0]) * (nx - 1) / (packed[x0 + nx - 1] - packed[x0])
    jx, ax0, ax1, ax2, ax3 = _cubic(fx, nx)
    sc_hat = _interp2(packed, sc0, nx, ik, tk, jx, ax0, ax1, ax2, ax3)
    if mode == SUCTION:
        s_c = sc_hat / x
    else:
        s_c = sc_hat * math.exp(lx / 3.0)
    if s >= s_c:
        return 0.0, 0.0, s_c
    rd = derjaguin_radius(ratio)
    w = separation_coordinate(mode, s, s_c, x, rd)
    jw, aw0, aw1, aw2, aw3 = _cubic(w * (nw - 1), nw)
    f = 2.0 * math.pi * rd * _interp3(packed, f0, nx, nw, ik, tk, jx, ax0, ax1, ax2, ax3,
                                      jw, aw0, aw1, aw2, aw3)
    y_hat = _interp3(packed, y0, nx, nw, ik, tk, jx, ax0, ax1, ax2, ax3, jw, aw0, aw1, aw2, aw3)
    if mode == SUCTION:
        y = rd * y_hat / (x * x)
    else:
        y = y_hat * math.sqrt(rd / x)
    return max(f, 0.0), y, s_c


@njit(**JIT)
def bridge_lookup(packed, s, x, ratio):
    r"""Force of one capillary bridge from a packed model.

    Parameters
    ----------
    packed : ndarray of float64, 1-D
        A packed model [-] (:attr:`BridgeModel.packed`, layout in the module docstring).
    s : float
        Separation :math:`s^* = s/R_1` [-] (gap between the surfaces over the smaller
        radius); :math:`s^* \le 0` (touching) is evaluated at 0.
    x : float
        :math:`\Delta p^* = P_c R_1/\gamma` (suction mode) or :math:`V^* = V/R_1^3` [-]
        (volume mode).
    ratio : float
        :math:`\kappa = R_1/R_2` [-] in [0, 1] (0: a sphere and a plane); clamped to [0, 1].

    Returns
    -------
    f : float
        Attractive force :math:`F^* = F/(\gamma R_1) \ge 0` [-].
    y : float
        The other variable [-]: :math:`V^*` (suction mode) or :math:`\Delta p^*` (volume mode).
    s_rupture : float
        Rupture separation :math:`s^*_c` for this x and ratio: the bridge exists for
        :math:`s^* < s^*_c`; at :math:`s^* \ge s^*_c` the result is ``(0.0, 0.0, s_c)``.

    Notes
    -----
    x outside the model's range (or nan): ``(0.0, 0.0, -1.0)``; never nan.
    """
    if not (x >= packed[4] and x <= packed[5]):
        return 0.0, 0.0, -1.0
    if not (ratio > 0.0):      # also nan
        ratio = 0.0
    elif ratio > 1.0:
        ratio = 1.0
    if not (s > 0.0):
        s = 0.0
    if int(packed[0]) == LAPLACE_YOUNG:
        return _laplace_young(packed, s, x, ratio)
    return _closed_form(packed, s, x, ratio)


@njit(**JIT)
def lookup_many(packed, s, x, ratio, f, y, s_c):
    """:func:`bridge_lookup` over equal-length 1-D arrays, into `f`, `y`, `s_c`."""
    for k in range(s.size):
        f[k], y[k], s_c[k] = bridge_lookup(packed, s[k], x[k], ratio[k])
