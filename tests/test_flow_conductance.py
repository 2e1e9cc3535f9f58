"""Throat conductance of Chareyre et al. (2012) (flow.conductance)."""
import math

import numpy as np
import pytest

from flow.conductance import clamp_conductance, throat_conductance
from flow.geometry import facet_geometry


def test_conductance_is_hagen_poiseuille_for_a_circular_pipe():
    """alpha = 1/2, A = pi a^2, R_h = a/2: g = pi a^4 / (8 mu L) (exact)."""
    a, length, mu = 1e-4, 3e-3, 1e-3
    g = throat_conductance(np.array([math.pi * a * a]), np.array([a / 2]), np.array([length]), mu)
    assert g[0] == pytest.approx(math.pi * a ** 4 / (8 * mu * length), rel=1e-14)


def test_single_equilateral_throat_conductance_by_hand():
    """Three spheres r on an equilateral triangle of side s, pores L apart:
    A_f = sqrt(3)/4 s^2 - pi r^2/2, chi = pi r, g = kappa A_f (A_f/chi)^2 / (2 mu L)."""
    s, r, length, mu, kappa = 2e-3, 0.9e-3, 1.1e-3, 2e-3, 3.0
    p = np.array([[[0, 0, 0], [s, 0, 0], [s / 2, s * math.sqrt(3) / 2, 0]]], float)
    _, fluid, _, rh = facet_geometry(p, np.full((1, 3), r), np.full((1, 3), -1), np.zeros(3),
                                     np.ones(3))
    a_f = math.sqrt(3) / 4 * s ** 2 - math.pi * r ** 2 / 2
    expected = kappa * a_f * (a_f / (math.pi * r)) ** 2 / (2 * mu * length)
    g = throat_conductance(fluid, rh, np.array([length]), mu, permeability_factor=kappa)
    assert g[0] == pytest.approx(expected, rel=1e-12)


def test_clamp_to_band_around_mean():
    g = np.array([1e-20, 1.0, 2.0, 3.0, 1e3])
    mean = g.mean()
    out = clamp_conductance(g, min_ratio=1e-3, max_ratio=2.0)
    np.testing.assert_allclose(out, [1e-3 * mean, 1.0, 2.0, 3.0, 2.0 * mean])
    np.testing.assert_array_equal(clamp_conductance(g), g)


@pytest.mark.parametrize("mu", [-1e-3, 0.0, np.nan])
def test_bad_viscosity_raises(mu):
    with pytest.raises(ValueError, match="viscosity"):
        throat_conductance(np.ones(2), np.ones(2), np.ones(2), mu)
