"""A state that is not a participant's is refused by ``load_state``, naming what is wrong.

Reference: the error contract of the project style guide (section *Errors*): a
``ValueError`` whose message names the offending item, raised before the
participant changes (here: the flow participant, whose state trees come from
checkpoint files, :mod:`coupling.io.checkpoint`).
"""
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
