"""A state that is not a participant's is refused by ``load_state``, naming what is wrong.

Reference: the error contract of the project style guide (section *Errors*): a
``ValueError`` whose message names the offending item, raised before the
participant changes (the flow and OpenFOAM participants, whose state trees come
from checkpoint files, :mod:`coupling.io.checkpoint`): a state never writes a
file outside the OpenFOAM case's time folder.
"""
import pathlib

import numpy as np
import pytest

pytestmark = [pytest.mark.bad_input, pytest.mark.filterwarnings("ignore::flow.validity.PackingWarning")]


@pytest.fixture(scope="module")
def flow_and_state():
    from dem_core.packing import random_cloud
    from flow.engine import FlowParticipant
    lo, hi = np.zeros(3), np.full(3, 0.01)
    c, r = random_cloud(lo, hi, n=40, radius=1e-3, seed=5)
    flow = FlowParticipant(c, r, lo, hi)
    flow.set_face_pressure("z_lo", 10.0)
    flow.set_face_pressure("z_hi", 0.0)
    flow.step(1.0)
    return flow, flow.save_state()


def _without(tree, key):
    return {k: v for k, v in tree.items() if k != key}


BAD = {
    "not a dict": (lambda s: [s], r"state must be a dict from FlowParticipant\.save_state\(\), got list"),
    "no pressure": (lambda s: _without(s, "pressure"), r"lacks 'pressure'"),
    "no counters": (lambda s: _without(s, "counters"), r"lacks 'counters'"),
    "triangulation not a dict": (lambda s: dict(s, triangulation=np.zeros(3)),
                                 r"'triangulation' must be a dict of arrays or None, got ndarray"),
    "triangulation without tetra": (lambda s: dict(s, triangulation=_without(s["triangulation"], "tetra")),
                                    r"'triangulation' lacks 'tetra'"),
    "other spheres": (lambda s: dict(s, triangulation=dict(s["triangulation"],
                                                           centers=np.zeros((39, 3)))),
                      r"'triangulation/centers' has shape \(39, 3\), expected \(40, 3\)"),
    "short counters": (lambda s: dict(s, counters=(0.0, 1)), r"'counters' .* malformed: \(0\.0, 1\)"),
    "no factor": (lambda s: _without(s, "factor"), r"lacks 'factor'"),
    "factor without solves": (lambda s: dict(s, factor=_without(s["factor"], "solves")),
                              r"'factor' lacks 'solves'"),
    "negative solves": (lambda s: dict(s, factor=dict(s["factor"], solves=-3)),
                        r"'factor/solves' must be an int >= 0, got -3"),
    "factor key not a dict": (lambda s: dict(s, factor=dict(s["factor"], key=7)),
                              r"'factor/key' must be a dict, got int"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_flow_load_state_refuses_a_foreign_state(flow_and_state, case):
    flow, state = flow_and_state
    edit, match = BAD[case]
    before = (flow.pressure.copy(), flow.network, flow.step_count)
    with pytest.raises(ValueError, match=match):
        flow.load_state(edit(state))
    assert np.array_equal(flow.pressure, before[0]) and flow.network is before[1]
    assert flow.step_count == before[2]


@pytest.fixture(scope="module")
def openfoam_and_state(tmp_path_factory):
    from coupling.openfoam import OpenFOAMParticipant, openfoam_available, openfoam_missing
    if not openfoam_available():
        pytest.skip(openfoam_missing())
    case = tmp_path_factory.mktemp("of") / "case"
    of = OpenFOAMParticipant(case, 2, box=((0, 0, 0), (0.02, 0.02, 0.02)), cells=(2, 2, 2),
                             density=1.2, viscosity=1.8e-5)
    return of, of.save_state()


OPENFOAM_BAD = {
    "parent folder": (lambda s: dict(s, files={"names": ["../escape"], "data": [np.zeros(1, np.uint8)]}),
                      r"state file name '\.\./escape' must be a relative path inside the time folder"),
    "absolute name": (lambda s: dict(s, files={"names": ["/tmp/escape"], "data": [np.zeros(1, np.uint8)]}),
                      r"state file name '/tmp/escape' must be a relative path"),
    "empty part": (lambda s: dict(s, files={"names": ["a//b"], "data": [np.zeros(1, np.uint8)]}),
                   r"state file name 'a//b' must be a relative path"),
    "lengths differ": (lambda s: dict(s, files={"names": ["a", "b"], "data": [np.zeros(1, np.uint8)]}),
                       r"'files' .* must hold the lists 'names' and 'data' of one length"),
    "time folder outside": (lambda s: dict(s, time_name="../0"),
                            r"'time_name' must be an OpenFOAM time folder name, got '\.\./0'"),
    "no exchange": (lambda s: _without(s, "exchange"), r"it lacks 'exchange'"),
}


@pytest.mark.parametrize("case", sorted(OPENFOAM_BAD))
def test_openfoam_load_state_refuses_a_foreign_state(openfoam_and_state, case):
    of, state = openfoam_and_state
    edit, match = OPENFOAM_BAD[case]
    folder = pathlib.Path(of.case).parent
    before = sorted(str(p) for p in folder.rglob("*"))
    with pytest.raises(ValueError, match=match):
        of.load_state(edit(state))
    assert sorted(str(p) for p in folder.rglob("*")) == before     # nothing written or removed
