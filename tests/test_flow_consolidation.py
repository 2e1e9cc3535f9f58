"""Terzaghi 1-D consolidation of a saturated DEM packing coupled to transient PFV flow.

Reference: Terzaghi, K. (1943). Theoretical Soil Mechanics, Wiley, ch. XIII
(single drainage, uniform initial excess pressure), with the storage of a
compressible pore fluid of Biot (1941), J. Appl. Phys. 12:155. The coefficient of
consolidation is *predicted* from the Darcy permeability of the same packing
(:func:`flow.permeability`) and its drained oedometric modulus measured by a dry
load step of the same size; nothing is fitted. The study itself (packing, servo
piston, couplings) is ``examples/oedometer_consolidation.py``; this test runs it
to T = 2 and checks

* the degree of consolidation U(T) from the settlement against Terzaghi's series
  within 10 % at T = 0.05 ... 1.5 (before T = 0.05 the load ramp and the
  skeleton's inertia are not negligible: the load is ramped over 0.01 T);
* the excess pressure of the bottom (undrained) pores against B Δσ times the
  series at z = H within 10 % for T = 0.1 ... 0.5 (later it is small);
* the final settlement at T = 2 (U = 0.995) against the drained one, H Δσ / M,
  within 5 %.
"""
import importlib.util
import pathlib

import numpy as np
import pytest

from flow import terzaghi

EXAMPLE = pathlib.Path(__file__).parents[1] / "examples" / "oedometer_consolidation.py"


def load_example():
    spec = importlib.util.spec_from_file_location("oedometer_consolidation", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_terzaghi_consolidation_of_coupled_dem_pfv_oedometer():
    ex = load_example()
    res = ex.run(t_end=2.0)
    for t in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5):
        i = ex.at(res, t)
        expected = terzaghi.degree(res["time_factor"][i])[0]
        assert abs(res["U"][i] - expected) <= 0.1 * expected, (t, res["U"][i], expected)
    for t in (0.1, 0.2, 0.3, 0.5):
        i = ex.at(res, t)
        expected = res["skempton"] * ex.DSIGMA * terzaghi.excess_pressure(res["time_factor"][i], 1.0)[0]
        assert abs(res["bottom_pressure"][i] - expected) <= 0.1 * expected, (t, expected)
    final = res["settlement"][-1]
    assert abs(final - res["drained"]) <= 0.05 * res["drained"], (final, res["drained"])
    assert 0.4 < res["skempton"] < 0.6
    assert np.all(np.isfinite(res["bottom_pressure"]))


def test_terzaghi_series_against_its_table():
    """The series of :mod:`flow.terzaghi` against the classical table (Verruijt 2012, ch. 15):
    U(0.197) = 0.50, U(0.848) = 0.90 to the table's 3 digits (tolerance 2e-3); the excess
    pressure is still 1 in the middle of the layer at T = 1e-3 (the drained face's
    influence reaches about 2 sqrt(T) = 0.06 H; 200 terms leave a remainder of e^(-400):
    within 1e-9), 0 at the drained face, and at the sealed face decays as the first mode, 4/pi exp(-pi^2 T / 4),
    for T >= 1 (relative 1e-8: the second mode is e^(-2 pi^2 T) / 3 = 9e-10 of it at T = 1)."""
    assert abs(terzaghi.degree(0.197)[0] - 0.50) < 2e-3
    assert abs(terzaghi.degree(0.848)[0] - 0.90) < 2e-3
    assert terzaghi.degree([0.0, 10.0]) == pytest.approx([0.0, 1.0], abs=5e-3)
    assert abs(terzaghi.excess_pressure(1e-3, 0.5)[0] - 1.0) < 1e-9
    assert abs(terzaghi.excess_pressure(0.3, 0.0)[0]) < 1e-12
    t = np.array([1.0, 1.5, 2.0])
    first = 4.0 / np.pi * np.exp(-np.pi ** 2 * t / 4.0)
    assert np.allclose(terzaghi.excess_pressure(t, 1.0), first, rtol=1e-8)
