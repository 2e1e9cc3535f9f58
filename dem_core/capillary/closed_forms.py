r"""Closed-form capillary bridge forces between two spheres (or a sphere and a plane).

Both forms are written for equal spheres of radius :math:`R` and applied to
unequal ones through the Derjaguin radius

.. math:: R_D = \frac{2 R_1 R_2}{R_1 + R_2}, \qquad
          r_D = R_D / R_1 = \frac{2}{1 + \kappa},\quad \kappa = R_1/R_2 \in [0, 1],

so that a sphere and a plane (:math:`\kappa = 0`) have :math:`R_D = 2 R_1` and the
touching force :math:`4\pi R_1\gamma\cos\theta` of Fisher and Israelachvili, and two
equal spheres :math:`2\pi R_1\gamma\cos\theta`.

Variables are scaled by the smaller radius :math:`R_1` and the surface tension
:math:`\gamma`: separation :math:`s^* = s/R_1` (gap between the surfaces),
volume :math:`V^* = V/R_1^3`, suction :math:`\Delta p^* = P_c R_1/\gamma`,
force :math:`F^* = F/(\gamma R_1)` (attractive, >= 0).

Constant suction
----------------
Both forms are forms of the force at a given liquid *volume*. At a given
suction they are evaluated at the volume of the thin-gap (Derjaguin) bridge of
that suction: the meniscus of meridian radius :math:`r = \gamma/P_c` (the
azimuthal curvature neglected) spans the gap :math:`h(\rho) = s + \rho^2/R_D` where
:math:`h = 2 r\cos\theta`, which holds

.. math:: V = \frac{\pi R_D}{2}\left(4 r^2\cos^2\theta - s^2\right),
          \qquad V^* = \frac{\pi r_D}{2}\left(\frac{4\cos^2\theta}{\Delta p^{*2}} - s^{*2}\right);

the bridge breaks where Lian's criterion holds for that volume,
:math:`s_c = (1 + \theta/2) V(s_c)^{1/3}` (one root: the left side grows and the right
side falls with :math:`s`). In volume mode the other variable reported is the
suction of that relation, :math:`\Delta p^* = 2\cos\theta/\sqrt{2V^*/(\pi r_D) + s^{*2}}`.
With this volume the Rabinovich force (without its surface-tension term) is the
classical :math:`2\pi R_D\gamma\cos\theta\,(1 - s/(2r\cos\theta))`.

References
----------
.. [1] Willett, C. D., Adams, M. J., Johnson, S. A., Seville, J. P. K. (2000).
   Capillary bridges between two spherical bodies. Langmuir 16, 9396-9405.
.. [2] Rabinovich, Y. I., Esayanur, M. S., Moudgil, B. M. (2005). Capillary forces
   between two spheres with a fixed volume liquid bridge: theory and experiment.
   Langmuir 21, 10992-10997.
.. [3] Lian, G., Thornton, C., Adams, M. J. (1993). A theoretical study of the liquid
   bridge forces between two rigid spherical bodies. J. Colloid Interface Sci. 161,
   138-147.
.. [4] Israelachvili, J. N. (2011). Intermolecular and Surface Forces, 3rd ed.,
   Academic Press, section 17.7 (the Derjaguin approximation of a meniscus).
"""
from __future__ import annotations

import math

from coupling._jit import JIT_VECTOR as JIT, njit


@njit(**JIT)
def derjaguin_radius(ratio):
    """Derjaguin radius over the smaller radius, :math:`2/(1+\\kappa)` (2 for a plane)."""
    return 2.0 / (1.0 + ratio)


@njit(**JIT)
def rupture_lian(volume_star, theta):
    r"""Rupture separation :math:`s_c^* = (1 + \theta/2) V^{*1/3}` (Lian et al. 1993)."""
    return (1.0 + 0.5 * theta) * volume_star ** (1.0 / 3.0)


@njit(**JIT)
def willett_force(s, volume_star, rd, theta):
    r"""Willett et al. (2000), eq. 12 with the Derjaguin radius (their unequal-sphere rule):

    .. math:: F^* = \frac{2\pi r_D\cos\theta}{1 + 2.1 S^+ + 10 S^{+2}},\qquad
              S^+ = \frac{s^*}{2}\sqrt{r_D / V^*}

    (:math:`S^+` is their half-separation scaled by :math:`\sqrt{V/R}`); stated
    for contact angles below 50 degrees.
    """
    sp = 0.5 * s * math.sqrt(rd / volume_star)
    return 2.0 * math.pi * rd * math.cos(theta) / (1.0 + 2.1 * sp + 10.0 * sp * sp)


@njit(**JIT)
def rabinovich_force(s, volume_star, rd, theta):
    r"""Rabinovich et al. (2005), eqs. 19, 20 and A3 with the Derjaguin radius:

    .. math:: d = \frac{s}{2}\left(\sqrt{1 + \frac{2V}{\pi R_D s^2}} - 1\right),\qquad
              \alpha = \sqrt{2d/R_D},

    .. math:: F = \frac{2\pi R_D\gamma\cos\theta}{1 + s/(2d)}
              + 2\pi R_D\gamma\sin\alpha\,\sin(\theta + \alpha)

    (:math:`d` the immersion depth, :math:`\alpha` the filling angle); at
    :math:`s = 0`, :math:`d = \sqrt{V/(2\pi R_D)}` (the limit).
    """
    if s > 0.0:
        q = 2.0 * volume_star / (math.pi * rd * s * s)
        # s/2 (sqrt(1+q) - 1) written without cancellation at large s
        d = 0.5 * s * q / (math.sqrt(1.0 + q) + 1.0)
        f_p = 2.0 * math.pi * rd * math.cos(theta) / (1.0 + 0.5 * s / d)
    else:
        d = math.sqrt(volume_star / (2.0 * math.pi * rd))
        f_p = 2.0 * math.pi * rd * math.cos(theta)
    alpha = math.sqrt(2.0 * d / rd)
    return f_p + 2.0 * math.pi * rd * math.sin(alpha) * math.sin(theta + alpha)


@njit(**JIT)
def thin_gap_volume(s, suction_star, rd, cos_theta):
    """Volume :math:`V^*` of the thin-gap bridge at suction :math:`\\Delta p^*` (module
    docstring); <= 0 when no bridge spans the gap."""
    h = 2.0 * cos_theta / suction_star
    return 0.5 * math.pi * rd * (h * h - s * s)


@njit(**JIT)
def thin_gap_suction(s, volume_star, rd, cos_theta):
    """Suction :math:`\\Delta p^*` of the thin-gap bridge of volume :math:`V^*`."""
    return 2.0 * cos_theta / math.sqrt(2.0 * volume_star / (math.pi * rd) + s * s)


@njit(**JIT)
def thin_gap_rupture(suction_star, rd, theta, cos_theta):
    r"""Separation where Lian's criterion meets the thin-gap volume at this suction: the
    root of :math:`s^3 + A s^2 - A h^2 = 0`, :math:`A = (1 + \theta/2)^3 \pi r_D/2`,
    :math:`h = 2\cos\theta/\Delta p^*` (increasing and convex for :math:`s > 0`: Newton from
    :math:`s = h` converges from above, to round-off in a few steps)."""
    h = 2.0 * cos_theta / suction_star
    c = 1.0 + 0.5 * theta
    a = c * c * c * 0.5 * math.pi * rd
    s = h
    for _ in range(60):
        f = s * s * s + a * s * s - a * h * h
        step = f / (3.0 * s * s + 2.0 * a * s)
        s -= step
        if step <= 1e-15 * s:
            break
    return s
