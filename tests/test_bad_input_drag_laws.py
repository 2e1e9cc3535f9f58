"""Bad input to the drag law registry (``coupling.openfoam.drag``): refused with the
offending value named (no OpenFOAM needed)."""
import pytest

from coupling.openfoam import drag, drag_coefficient

pytestmark = pytest.mark.bad_input


def _law(epsilon, re, diameter, viscosity):
    return 3.0 * 3.141592653589793 * viscosity * diameter


@pytest.mark.parametrize("call, error, message", [
    (lambda: drag.get("stokes"), ValueError,
     r"unknown drag law 'stokes'; use one of \('ergun_wen_yu', 'wen_yu', 'di_felice'"),
    (lambda: drag.unregister("stokes"), ValueError, r"unknown drag law 'stokes'"),
    (lambda: drag.get(3), TypeError, r"drag must be a drag law name, one of .*got 3"),
    (lambda: drag_coefficient("Wen_Yu", 1.0, 1.0, 1e-3, 1.0, 1e-3), ValueError,
     r"unknown drag law 'Wen_Yu'; use one of \('ergun_wen_yu'"),
    (lambda: drag.register("wen_yu"), TypeError,
     r"must be a coupling.openfoam.drag.DragLaw, got str"),
    (lambda: drag.register(drag.DragLaw("wen_yu", _law, "WenYuDrag")), ValueError,
     r"a drag law named 'wen_yu' is already registered"),
    (lambda: drag.DragLaw("", _law, "WenYuDrag"), TypeError,
     r"drag law name must be a non-empty str, got ''"),
    (lambda: drag.DragLaw("mine", 3.0, "WenYuDrag"), TypeError,
     r"drag law 'mine': coefficient must be callable, got float"),
    (lambda: drag.DragLaw("mine", _law, "Wen Yu"), ValueError,
     r"drag law 'mine': openfoam_model must be the name of an OpenFOAM particle force model, "
     r"got 'Wen Yu'"),
], ids=["get", "unregister", "get_int", "coefficient", "register_str", "taken_name", "empty_name",
        "not_callable", "openfoam_model"])
def test_drag_registry_refuses(call, error, message):
    with pytest.raises(error, match=message):
        call()
