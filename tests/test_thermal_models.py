"""Contact conductance models as plug-ins (``thermal.models``).

References: the prism of the spheres' square cross-section :math:`G = 4 k_s r_i r_j/d`
(YADE's ThermalEngine default, Caulk & Chareyre 2019), the prism and cylinders of the
contact disc :math:`4 k_s a^2/d`, :math:`k_s \\pi a^2/d`, :math:`k_s \\pi a^2/(r_i + r_j)`, the
contact-disc conductance :math:`G = 2 k_s a` (Batchelor & O'Brien 1977), the circle
of intersection of two spheres (Kern & Bland 1948) and the Hertzian contact radius
:math:`a^2 = R^*\\delta` (Johnson 1985); a chain of spheres conducts as its contacts
in series (steady state of the discrete heat balance).
"""
import math

import numpy as np
import pytest

from coupling._jit import JIT_VECTOR, njit
from thermal import ThermalParticipant, contact_conductance, contact_radius, kernels, models

R = 1e-3
SOLID = dict(density=2500.0, heat_capacity=800.0)


@njit(**JIT_VECTOR)
def bridge_conductance(ks, a2, d, inv_d, ri, rj):
    """A pipe of the contact cross-section as long as the two radii (not the centre
    distance): :math:`G = k_s \\pi a^2 / (r_i + r_j)`."""
    return ks * np.pi * a2 / (ri + rj)


BRIDGE = models.ConductanceModel("test_bridge", bridge_conductance,
                                 "defined in tests/test_thermal_models.py")


@pytest.fixture(autouse=True, scope="module")
def registered_bridge():
    """``BRIDGE`` registered for the tests of this file only (the registry is global)."""
    models.register(BRIDGE)
    yield BRIDGE
    models.unregister(BRIDGE.name)


def _pairs(seed=4, n=60):
    """Disjoint pairs (2c, 2c+1) of random radii and overlaps, with a few special
    cases: no overlap, a gap, one sphere inside the other, equal spheres."""
    rng = np.random.default_rng(seed)
    rad = rng.uniform(0.5e-3, 1e-3, 2 * n)
    ov = rng.uniform(0.0, 1e-4, n)
    ov[0], ov[1] = 0.0, -2e-5
    rad[4], rad[5], ov[2] = 1e-3, 0.2e-3, 1.1e-3          # centre distance 0.1 mm < r_i - r_j
    rad[6] = rad[7] = 0.8e-3
    k = rng.uniform(0.5, 3.0, 2 * n)
    return np.arange(0, 2 * n, 2), np.arange(1, 2 * n, 2), ov, rad, k


def test_builtin_models_are_registered():
    builtin = ("sphere_prism", "contact_prism", "contact_cylinder_undeformed",
               "contact_cylinder", "disc_spreading")
    assert models.names()[:5] == builtin and "test_bridge" in models.names()
    assert models.radius_names()[:2] == ("intersection", "hertz")
    assert models.register(BRIDGE) is BRIDGE                 # the same model again: a no-op


@pytest.mark.parametrize("model", [
    "sphere_prism", "disc_spreading", "test_bridge",
    pytest.param("contact_prism", marks=pytest.mark.slow),      # compiles the loops again:
    pytest.param("contact_cylinder", marks=pytest.mark.slow),   # about 8 s per model
    pytest.param("contact_cylinder_undeformed", marks=pytest.mark.slow)])
@pytest.mark.parametrize("radius_model", ["intersection", "hertz"])
@pytest.mark.parametrize("uniform", [False, True])
def test_kernel_loop_equals_numpy_function(model, radius_model, uniform):
    """The conductance the explicit contact loop uses (``contact_rates``, 1 and 2
    chunks) and the map kernel (``contact_conductances``) against the NumPy functions
    ``contact_conductance(contact_radius(...))``: equal within 1e-14 relative (the
    NumPy path squares :math:`a = \\sqrt{a^2}`: a few ulp)."""
    pi, pj, ov, rad, k = _pairs()
    if uniform:
        k = np.full_like(k, 1.7)
    n = rad.size
    temp = np.zeros(n)
    temp[pj] = 1.0                                           # T_j - T_i = 1 K: rate[i] = G
    fn, radius_fn = models.get(model).conductance, models.get_radius(radius_model).radius_squared
    a = contact_radius(ov, rad[pi], rad[pj], radius_model)
    ref = contact_conductance(a, rad[pi] + rad[pj] - ov, k[pi], k[pj], model,
                              radius_i=rad[pi], radius_j=rad[pj])
    assert ref[0] == ref[1] == 0.0 and np.all(ref[2:] > 0.0)
    for chunks in (1, 2):
        rate, diag = np.zeros(n), np.zeros(n)
        args = (temp, pi, pj, ov, None, rad, k, 1.7 if uniform else None, fn, radius_fn,
                rate, diag)
        if chunks == 1:
            kernels.call(kernels.contact_rates, *args)
        else:
            kernels.call(kernels.contact_rates_parallel, *args, np.empty((2, n)), np.empty((2, n)))
        np.testing.assert_allclose(rate[pi], ref, rtol=1e-14, atol=0.0)
        np.testing.assert_allclose(diag[pj], ref, rtol=1e-14, atol=0.0)
        np.testing.assert_array_equal(rate[pj], -rate[pi])
    g = np.empty(pi.size)
    kernels.call(kernels.contact_conductances, pi, pj, ov, rad, k, fn, radius_fn, g)
    np.testing.assert_allclose(g, ref, rtol=1e-14, atol=0.0)


def test_models_match_their_published_formulas():
    """The prisms, the cylinders and Batchelor & O'Brien (1977) with the intersection
    radius of equal spheres, :math:`a^2 = r\\delta - \\delta^2/4` (Kern & Bland 1948),
    and the Hertzian :math:`a^2 = R^*\\delta` (Johnson 1985), written out here;
    1e-12 relative: the intersection formula computes :math:`\\delta = -d + r_i + r_j`
    back from :math:`d`, a relative error of about :math:`\\epsilon\\, 2r/\\delta`
    (3e-13 at :math:`\\delta = 10^{-6}` m)."""
    r, ks = 0.7e-3, 2.0 * 1.0 * 3.0 / 4.0
    delta = np.array([1e-6, 2e-5, 1e-4, 3e-4])
    d = 2 * r - delta
    a2 = r * delta - delta ** 2 / 4
    np.testing.assert_allclose(contact_radius(delta, r, r) ** 2, a2, rtol=1e-12)
    a = np.sqrt(a2)
    for model, expected in (("contact_cylinder", ks * math.pi * a2 / d),
                            ("contact_prism", 4 * ks * a2 / d),
                            ("contact_cylinder_undeformed", ks * math.pi * a2 / (2 * r)),
                            ("sphere_prism", 4 * ks * r * r / d),
                            ("disc_spreading", 2 * ks * a)):
        np.testing.assert_allclose(contact_conductance(a, d, 1.0, 3.0, model, r, r), expected,
                                   rtol=1e-12, err_msg=model)
    # the default is the sphere prism, whatever the contact radius
    np.testing.assert_allclose(contact_conductance(a, d, 1.0, 3.0, radius_i=r, radius_j=r),
                               4 * ks * r * r / d, rtol=1e-12)
    assert contact_conductance(0.0, 2 * r, 1.0, 3.0, radius_i=r, radius_j=r) == 0.0
    ri, rj = 0.7e-3, 0.4e-3
    np.testing.assert_allclose(contact_radius(delta, ri, rj, "hertz") ** 2,
                               ri * rj / (ri + rj) * delta, rtol=1e-12)
    # a sphere inside the other touches on its whole cross-section
    assert contact_radius([0.9e-3], [1e-3], [0.2e-3])[0] == 0.2e-3


def _chain(n, spacing):
    x = np.column_stack([spacing * np.arange(n) + R, np.full(n, R), np.full(n, R)])
    return x, [0, 0, 0], [spacing * (n - 1) + 2 * R, 2 * R, 2 * R]


@pytest.mark.parametrize("scheme", ["explicit", "implicit"])
@pytest.mark.parametrize("conductivity", [1.0, (1.0, 3.0)])
def test_model_defined_in_this_file_conducts_a_chain_in_series(scheme, conductivity):
    """A heat source :math:`Q` on the first sphere of a chain of 5, the last held at
    :math:`T_0` by the ``x_hi`` face: at steady state the chain carries :math:`Q`
    through its 4 contacts in series, :math:`T_{first} - T_{last} = 4 Q / G` with
    :math:`G = k_s \\pi a^2 / (2r)` of the model registered above,
    :math:`a^2 = r\\delta - \\delta^2/4`, :math:`k_s = 2 k_i k_j/(k_i + k_j)`.
    Tolerance 1e-9 relative (the explicit run is converged to e^-40; round-off of
    :math:`T \\approx 300` K against :math:`\\Delta T \\approx 10` K). The pipe model
    would give a temperature difference 1 % lower (:math:`d = 0.99 \\cdot 2r`)."""
    n, spacing, q, t0 = 5, 1.98e-3, 1e-4, 300.0
    x, lo, hi = _chain(n, spacing)
    k = np.resize(np.asarray(conductivity, dtype=float), n)
    th = ThermalParticipant(x, R, lo, hi, temperature=t0, conductivity=k, scheme=scheme,
                            contact_model="test_bridge", **SOLID)
    th.set_face_temperature("x_hi", t0)
    th.exchange.write("heat_source", np.where(np.arange(n) == 0, q, 0.0))
    delta = 2 * R - spacing
    ks = 2 * k[0] * k[1] / (k[0] + k[1])
    g = ks * math.pi * (R * delta - delta ** 2 / 4) / (2 * R)
    expected = (n - 1) * q / g
    if scheme == "implicit":
        for _ in range(20):
            th.step(1e6)
    else:
        capacity = SOLID["density"] * SOLID["heat_capacity"] * 4 / 3 * math.pi * R ** 3
        slowest = capacity / g * (2 * n / math.pi) ** 2    # > the chain's slowest time constant
        while th.time < 40 * slowest:
            th.step(th.max_dt())
    assert th.temperature[0] - th.temperature[-1] == pytest.approx(expected, rel=1e-9)
    assert th.temperature[-1] == t0
