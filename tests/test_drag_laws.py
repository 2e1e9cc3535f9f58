"""Drag laws of the OpenFOAM participant as plug-ins (``coupling.openfoam.drag``), no
OpenFOAM needed.

References: Schiller & Naumann (1933) for one sphere, Wen & Yu (1966) in Gidaspow's
(1994) form of the momentum-exchange coefficient, Ergun (1952) below a fluid fraction
of 0.8, Di Felice (1994) with Dallavalle's drag coefficient; Stokes (1851) settling for
the law defined in this file. The formulas are written out here from the papers, in
their own variables, not taken from the module.
"""
import math
import os

import numpy as np
import pytest

from coupling.openfoam import OpenFOAMParticipant, drag, drag_coefficient, terminal_velocity
from coupling.openfoam.case import header

WATER = dict(density=1000.0, viscosity=1e-3)
D = 1e-3
CHI = 2.7


def stokes_voidage(epsilon, re, diameter, viscosity):
    """Stokes drag with a voidage factor, :math:`K = 3\\pi\\mu d\\,\\varepsilon^{-\\chi}`."""
    return 3.0 * np.pi * viscosity * np.asarray(diameter) * np.asarray(epsilon, float) ** -CHI


STOKES = drag.DragLaw("test_stokes_voidage", stokes_voidage, "WenYuDrag",
                      reference="defined in tests/test_drag_laws.py")


@pytest.fixture(autouse=True, scope="module")
def registered_stokes():
    """``STOKES`` registered for the tests of this file only (the registry is global)."""
    drag.register(STOKES)
    yield STOKES
    drag.unregister(STOKES.name)


def _slip_for(re, epsilon=1.0):
    """Interstitial slip speed [m/s] of particle Reynolds number ``re`` (D, water)."""
    return re * WATER["viscosity"] / (WATER["density"] * D)


def _schiller_naumann_cd(re):
    return 24.0 / re * (1.0 + 0.15 * re ** 0.687) if re < 1000.0 else 0.44


def test_builtin_laws_are_registered():
    assert drag.names()[:3] == ("ergun_wen_yu", "wen_yu", "di_felice")
    assert "test_stokes_voidage" in drag.names()
    assert drag.get("wen_yu").openfoam_model == "WenYuDrag"
    assert drag.get("ergun_wen_yu").openfoam_model == "ErgunWenYuDrag"
    assert drag.get("di_felice").openfoam_same is False      # the fluid feels Wen-Yu
    assert drag.register(STOKES) is STOKES


@pytest.mark.parametrize("re", [0.05, 1.0, 35.0, 800.0, 2000.0])
def test_wen_yu_alone_is_schiller_naumann(re):
    """:math:`\\varepsilon = 1`: :math:`F = C_D \\tfrac12\\rho u^2 \\pi d^2/4`,
    :math:`C_D = 24/Re\\,(1 + 0.15 Re^{0.687})` below Re = 1000, 0.44 above (Schiller &
    Naumann 1933); 1e-12 relative (algebraic identity)."""
    u = _slip_for(re)
    f = drag_coefficient("wen_yu", 1.0, u, D, **WATER) * u
    assert f == pytest.approx(_schiller_naumann_cd(re) * 0.5 * WATER["density"] * u * u
                              * math.pi * D * D / 4, rel=1e-12)


@pytest.mark.parametrize("eps", [0.45, 0.7, 0.85, 0.95])
@pytest.mark.parametrize("re", [0.5, 20.0, 300.0])
def test_wen_yu_is_gidaspow_beta_per_particle(eps, re):
    """Gidaspow (1994): :math:`\\beta = \\tfrac34 C_D \\varepsilon (1-\\varepsilon)\\rho
    |u - v| \\varepsilon^{-2.65}/d` with :math:`C_D` of :math:`\\varepsilon Re` (Wen & Yu
    1966), per particle :math:`\\beta V_p/(1-\\varepsilon)`, and divided by
    :math:`\\varepsilon` when the full pressure gradient is on the fluid (model B of Zhou
    et al. 2010, the participant's); 1e-12 relative."""
    u = _slip_for(re)
    rho, mu = WATER["density"], WATER["viscosity"]
    cd = _schiller_naumann_cd(eps * re)
    beta = 0.75 * cd * eps * (1 - eps) * rho * u * eps ** -2.65 / D
    k = beta * (math.pi / 6 * D ** 3) / (1 - eps) / eps
    assert drag_coefficient("wen_yu", eps, u, D, rho, mu) == pytest.approx(k, rel=1e-12)
    blend = drag_coefficient("ergun_wen_yu", eps, u, D, rho, mu)
    if eps >= 0.8:                                            # Gidaspow's switch
        assert blend == pytest.approx(k, rel=1e-12)
    else:
        ergun = 150 * (1 - eps) ** 2 * mu / (eps * D ** 2) + 1.75 * (1 - eps) * rho * u / D
        assert blend == pytest.approx(ergun * (math.pi / 6 * D ** 3) / (1 - eps) / eps, rel=1e-12)


@pytest.mark.parametrize("eps", [0.4, 0.6, 1.0])
@pytest.mark.parametrize("re", [0.1, 30.0, 1e3])
def test_di_felice_formula(eps, re):
    """Di Felice (1994): :math:`F = \\tfrac12\\rho C_D \\tfrac{\\pi d^2}{4}
    (\\varepsilon u)^2 \\varepsilon^{-\\chi}`, :math:`C_D = (0.63 + 4.8/\\sqrt{Re_s})^2`
    (Dallavalle), :math:`\\chi = 3.7 - 0.65\\exp(-(1.5 - \\log_{10} Re_s)^2/2)`,
    :math:`Re_s = \\varepsilon Re`; 1e-12 relative."""
    u = _slip_for(re)
    rho = WATER["density"]
    re_s = eps * re
    cd = (0.63 + 4.8 / math.sqrt(re_s)) ** 2
    chi = 3.7 - 0.65 * math.exp(-0.5 * (1.5 - math.log10(re_s)) ** 2)
    f = 0.5 * rho * cd * math.pi * D * D / 4 * (eps * u) ** 2 * eps ** -chi
    assert drag_coefficient("di_felice", eps, u, D, **WATER) * u == pytest.approx(f, rel=1e-12)


def test_law_defined_in_this_file_is_used_by_name():
    """``drag_coefficient`` and ``terminal_velocity`` by name: the Stokes settling speed
    :math:`v = (\\rho_p - \\rho) g d^2 \\varepsilon^{\\chi}/(18\\mu)` within 1e-9
    (bisection to round-off)."""
    k = drag_coefficient("test_stokes_voidage", [0.5, 1.0], [0.01, 0.02], D, **WATER)
    np.testing.assert_allclose(k, 3 * math.pi * 1e-3 * D * np.array([0.5 ** -CHI, 1.0]), rtol=1e-15)
    v = terminal_velocity("test_stokes_voidage", D, 2500.0, epsilon=0.8, **WATER)
    assert v == pytest.approx(1500.0 * 9.81 * D * D * 0.8 ** CHI / (18 * 1e-3), rel=1e-9)


class StandInOpenFOAM:
    """Plays blockMesh, postProcess and the solver for a template case of one cell:
    the mesh points, the cell centre and volume, and for the solver a time folder at
    the ``endTime`` of ``controlDict`` holding a given fluid fraction and velocity."""

    def __init__(self, lo, hi, epsilon, velocity):
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.epsilon, self.velocity = epsilon, velocity
        self.programs = []

    def _field(self, path, cls, value):
        with open(path, "w") as f:
            f.write(header(cls, os.path.basename(path), "0")
                    + f"dimensions [0 0 0 0 0 0 0];\ninternalField uniform {value};\n"
                    + "boundaryField\n{\n}\n")

    def __call__(self, case, program, args=(), timeout=600.0, project_dir=None, log_name=None):
        import foamlib
        self.programs.append(program)
        lo, hi = self.lo, self.hi
        if program == "blockMesh":
            corners = [(x, y, z) for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])]
            os.makedirs(os.path.join(case, "constant", "polyMesh"), exist_ok=True)
            with open(os.path.join(case, "constant", "polyMesh", "points"), "w") as f:
                f.write(header("vectorField", "points", "constant/polyMesh") + "\n8\n(\n"
                        + "".join(f"({x:.12g} {y:.12g} {z:.12g})\n" for x, y, z in corners) + ")\n")
        elif program == "postProcess" and "writeCellCentres" in args:
            c = 0.5 * (lo + hi)
            self._field(os.path.join(case, "0", "C"), "volVectorField", f"({c[0]} {c[1]} {c[2]})")
        elif program == "postProcess":
            self._field(os.path.join(case, "0", "V"), "volScalarField", float(np.prod(hi - lo)))
        else:
            end = float(foamlib.FoamFile(os.path.join(case, "system", "controlDict"))["endTime"])
            folder = os.path.join(case, f"{end:.12g}")
            os.makedirs(folder)
            u = self.velocity
            self._field(os.path.join(folder, "alpha.water"), "volScalarField", self.epsilon)
            self._field(os.path.join(folder, "U.water"), "volVectorField", f"({u[0]} {u[1]} {u[2]})")
            self._field(os.path.join(folder, "p"), "volScalarField", 0.0)
        return os.path.join(case, f"log.{program}")


def test_participant_uses_a_law_registered_here(tmp_path, monkeypatch):
    """The OpenFOAM participant with ``drag="test_stokes_voidage"``, its solver played
    by :class:`StandInOpenFOAM` (fluid fraction 0.6, upward fluid velocity 0.02 m/s
    around a bead moving down at 0.01 m/s): the template case names the law's OpenFOAM
    model and the drag on the bead is :math:`3\\pi\\mu d\\,\\varepsilon^{-\\chi}
    (\\mathbf u_f - \\mathbf v)` (1e-12 relative) plus nothing else: the law is not
    OpenFOAM's, so no momentum correction."""
    pytest.importorskip("foamlib")
    from coupling.openfoam import participant
    lo, hi = (0.0, 0.0, 0.0), (0.01, 0.01, 0.01)
    stand_in = StandInOpenFOAM(lo, hi, 0.6, (0.0, 0.0, 0.02))
    monkeypatch.setattr(participant, "run_openfoam", stand_in)
    (tmp_path / "foam" / "etc").mkdir(parents=True)
    (tmp_path / "foam" / "etc" / "controlDict").write_text("")
    of = OpenFOAMParticipant(tmp_path / "case", 1, box=(lo, hi), cells=(1, 1, 1), phase="water",
                             drag="test_stokes_voidage", project_dir=tmp_path / "foam",
                             gravity=(0.0, 0.0, 0.0), **WATER)
    cloud = (tmp_path / "case" / "constant" / "kinematicCloudProperties").read_text()
    assert "WenYuDrag" in cloud and "ErgunWenYuDrag" not in cloud
    d = 0.2e-3
    of.exchange.write("position", [[0.005, 0.005, 0.005]])
    of.exchange.write("velocity", [[0.0, 0.0, -0.01]])
    of.exchange.write("radius", [d / 2])
    of.step(1e-3)
    assert stand_in.programs[-1] == "DPMFoam"
    k = 3 * math.pi * WATER["viscosity"] * d * 0.6 ** -CHI
    np.testing.assert_allclose(of.exchange.read("drag_force")[0], [0.0, 0.0, k * 0.03], rtol=1e-12)
