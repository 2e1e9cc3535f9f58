"""Bad input to the thermal participant, the coupling manager and the command line.

Reference: the error contract of the project style guide (section *Errors*):
constructors, setters, ``exchange.write`` and ``run`` validate their arguments
and raise ``ValueError`` (bad value) or ``TypeError`` (bad type) whose message
names the parameter and the offending value; numbers are never coerced from
strings, booleans or complex numbers (NumPy would read ``"3"`` as 3.0, ``True``
as 1.0 and drop an imaginary part). The command line exits with status 2 and
says what is wrong with a file (a folder, a binary file, text in another
encoding, a malformed row). Where an input is legitimate (a sphere crossing a
face, a zero conductivity, NumPy scalars, a coding declaration), the test
checks the answer.
"""
import math
import re
import warnings

import numpy as np
import pytest

pytestmark = pytest.mark.bad_input

from coupling import ArrayExchange, CouplingManager, CouplingWindowWarning, Field
from multigrain.cli import main
from thermal import Fluid, ThermalParticipant

R = 1e-3                                        # sphere radius [m]
LO, HI = np.zeros(3), np.full(3, 0.01)          # thermal box [m]
SOLID = dict(density=2500.0, heat_capacity=800.0, conductivity=1.0)
FACES = r"'x_lo', 'x_hi', 'y_lo', 'y_hi', 'z_lo', 'z_hi'"


def chain(n=3, spacing=1.98e-3):
    """``n`` touching spheres along x in the middle of the box."""
    x = np.zeros((n, 3))
    x[:, 0] = 2e-3 + spacing * np.arange(n)
    x[:, 1:] = 5e-3
    return x


def participant(**kw):
    args = dict(SOLID)
    args.update(kw)
    return ThermalParticipant(chain(), R, LO, HI, **args)


def shown(value):
    """Regex for ``value`` as a message shows it (repr, NumPy 2's ``np.float64(...)`` or not)."""
    return re.escape(repr(value))


# =========================================================================== thermal
# --------------------------------------------------------------- spheres outside the box
@pytest.mark.parametrize("index, centre", [
    (1, [0.02, 5e-3, 5e-3]),          # beyond x_hi
    (0, [5e-3, 5e-3, -1e-3]),         # below z_lo
    (2, [5e-3, 0.011, 5e-3]),         # beyond y_hi
])
def test_thermal_sphere_outside_the_box_is_refused(index, centre):
    x = chain()
    x[index] = centre
    box = r"lo=\[0\.0, 0\.0, 0\.0\], hi=\[0\.01, 0\.01, 0\.01\] m"
    with pytest.raises(ValueError, match=rf"sphere {index} with centre {re.escape(str(centre))} m "
                                         rf"is outside the box {box}"):
        ThermalParticipant(x, R, LO, HI, **SOLID)


def test_thermal_position_written_outside_the_box_is_refused():
    th = participant()
    x = chain()
    x[2, 0] = 0.0105
    with pytest.raises(ValueError, match=r"sphere 2 with centre \[0\.0105, 0\.005, 0\.005\] m is "
                                         r"outside the box"):
        th.exchange.write("position", x)
    assert th.position[2, 0] == chain()[2, 0]              # the refused write changed nothing


def test_thermal_sphere_crossing_a_face_takes_its_temperature():
    """Legitimate: a centre inside the box whose sphere crosses x_lo touches that face and,
    with an imposed face temperature, is held at it (Dirichlet node); the others are not."""
    x = chain()
    x[:, 0] -= 2e-3 - 0.5 * R                              # sphere 0 crosses x_lo
    th = ThermalParticipant(x, R, LO, HI, temperature=300.0, scheme="implicit", **SOLID)
    th.set_face_temperature("x_lo", 350.0)
    th.step(1.0)
    assert th.temperature[0] == 350.0                      # exactly the imposed value
    assert 300.0 < th.temperature[2] < 350.0               # heated by conduction, not fixed


def test_thermal_empty_packing_is_refused():
    with pytest.raises(ValueError, match=r"centers must have shape \(n, 3\) with n >= 1, got \(0, 3\)"):
        ThermalParticipant(np.zeros((0, 3)), np.zeros(0), LO, HI, **SOLID)


# --------------------------------------------------------------- material values
NOT_REAL = [("3", "str"), (2 + 1j, "complex"), (np.complex128(3 + 0j), "complex"), (True, "bool"),
            (None, "NoneType")]


MATERIAL_CASES = [(name, bad, kind) for name in ("density", "heat_capacity", "conductivity",
                                                 "temperature", "expansion", "radii",
                                                 "reference_temperature")
                  for bad, kind in NOT_REAL
                  if not (name == "reference_temperature" and bad is None)]   # None: the default


@pytest.mark.parametrize("name, bad, kind", MATERIAL_CASES,
                         ids=[f"{n}-{k}" for n, _, k in MATERIAL_CASES])
def test_thermal_material_value_not_a_real_number_is_refused(name, bad, kind):
    args = dict(SOLID, temperature=300.0)
    args[name] = bad
    radii = args.pop("radii", R)
    shown_bad = repr(bad.item() if isinstance(bad, np.generic) else bad)
    with pytest.raises(TypeError, match=rf"{name} must be a real number.*got "
                                        rf"{re.escape(shown_bad)} \({kind}"):
        ThermalParticipant(chain(), radii, LO, HI, **args)


@pytest.mark.parametrize("name, bad, rule", [
    ("density", -1.0, "> 0 kg/m\\^3"), ("density", 0.0, "> 0 kg/m\\^3"),
    ("density", math.nan, "finite"), ("heat_capacity", 0.0, "> 0 J/\\(kg K\\)"),
    ("heat_capacity", math.inf, "finite"), ("conductivity", -0.5, ">= 0 W/\\(m K\\)"),
    ("conductivity", math.nan, "finite"), ("temperature", 0.0, "> 0 K"),
    ("temperature", -5.0, "> 0 K"), ("expansion", math.inf, "finite"),
    ("reference_temperature", -1.0, "> 0 K"), ("pore_temperature", 0.0, "> 0 K"),
])
def test_thermal_material_value_out_of_range_is_refused(name, bad, rule):
    args = dict(SOLID, temperature=300.0)
    args[name] = bad
    with pytest.raises(ValueError, match=rf"{name} must be {rule}, got {shown(bad)}"):
        ThermalParticipant(chain(), R, LO, HI, **args)


def test_thermal_material_array_of_wrong_length_is_refused():
    with pytest.raises(ValueError, match=r"expansion must be a scalar or have shape \(3,\), got \(2,\)"):
        participant(expansion=[1e-5, 1e-5])


def test_thermal_zero_conductivity_conducts_nothing():
    """Legitimate: k = 0 (an insulating solid) gives zero contact conductance, so a sphere
    not touching the hot face keeps its temperature exactly (implicit: any step)."""
    th = participant(conductivity=0.0, temperature=300.0, scheme="implicit")
    th.set_face_temperature("x_lo", 350.0)
    x = chain()
    x[:, 0] -= 2e-3 - 0.5 * R
    th.exchange.write("position", x)
    th.step(10.0)
    # the solve divides and multiplies by C/dt: equal to round-off
    assert th.temperature[0] == 350.0
    assert th.temperature[1:] == pytest.approx([300.0, 300.0], rel=1e-13)


@pytest.mark.parametrize("value", [np.float32(0.5), np.float64(0.5), 0.5])
def test_thermal_safety_as_numpy_scalar_scales_the_stable_step(value):
    """Legitimate: a NumPy float is a number; max_dt is safety x stable_dt by definition."""
    th = participant(safety=value)
    assert th.max_dt() == pytest.approx(0.5 * th.stable_dt(), rel=1e-12)


@pytest.mark.parametrize("name, bad, error, message", [
    ("safety", "0.5", TypeError, r"safety must be a real number, got '0\.5' \(str\)"),
    ("safety", True, TypeError, r"safety must be a real number, got True \(bool\)"),
    ("safety", 1.5, ValueError, r"safety must be in \(0, 1\], got 1\.5"),
    ("safety", 0.0, ValueError, r"safety must be in \(0, 1\], got 0\.0"),
    ("stiff_pores", 1.0, ValueError, r"stiff_pores must be in \[0, 1\), got 1\.0"),
    ("stiff_pores", math.nan, ValueError, r"stiff_pores must be finite, got nan"),
    ("contacts", "dem", ValueError, r"contacts must be one of 'detect', 'exchange', got 'dem'"),
    ("contacts", ["detect"], ValueError, r"contacts must be one of 'detect', 'exchange', got \['detect'\]"),
    ("contacts", 1, ValueError, r"contacts must be one of 'detect', 'exchange', got 1"),
    ("scheme", "Explicit", ValueError, r"scheme must be one of 'explicit', 'implicit', got 'Explicit'"),
    ("contact_model", "hertz", ValueError, r"contact_model must be one of 'sphere_prism', 'contact_prism', "
     r"'contact_cylinder_undeformed', 'contact_cylinder', 'disc_spreading', got 'hertz'"),
    ("contact_radius", "exact", ValueError, r"contact_radius must be one of 'intersection', 'hertz', 'yade_hertz_force', got 'exact'"),
    ("pore_conduction", "no", TypeError, r"pore_conduction must be True or False, got 'no'"),
    ("name", 3, TypeError, r"name must be a non-empty str, got 3"),
    ("name", "", TypeError, r"name must be a non-empty str, got ''"),
    ("fluid", {"density": 998.0}, TypeError, r"fluid must be a thermal.Fluid, got dict"),
    ("gap_conduction", "0.1", TypeError, r"gap_conduction must be a real number, got '0\.1' \(str\)"),
    ("uniform_reynolds", -1.0, ValueError, r"uniform_reynolds must be >= 0, got -1\.0"),
])
def test_thermal_option_is_refused(name, bad, error, message):
    kw = {name: bad}
    if name in ("gap_conduction", "uniform_reynolds"):
        kw["fluid"] = Fluid()
    with pytest.raises(error, match=message):
        participant(**kw)


def test_thermal_network_without_fluid_is_refused():
    with pytest.raises(ValueError, match=r"network_version 1: a flow network needs a fluid"):
        participant().exchange.write("network_version", 1)


@pytest.mark.parametrize("name, bad, error, message", [
    ("density", "998", TypeError, r"fluid density must be a real number \[kg/m\^3\], got '998'"),
    ("viscosity", 0.0, ValueError, r"fluid viscosity must be > 0 Pa s, got 0\.0"),
    ("conductivity", -0.1, ValueError, r"fluid conductivity must be >= 0 W/\(m K\), got -0\.1"),
    ("expansion", 1 + 1j, TypeError, r"fluid expansion must be a real number \[1/K\], got \(1\+1j\)"),
])
def test_thermal_fluid_property_is_refused(name, bad, error, message):
    with pytest.raises(error, match=message):
        Fluid(**{name: bad})


# --------------------------------------------------------------- boundary conditions
SETTERS = [("set_face_temperature", (300.0,)), ("set_face_flux", (1.0,)), ("set_adiabatic", ()),
           ("set_inlet_temperature", (300.0,))]


@pytest.mark.parametrize("setter, args", SETTERS, ids=[s for s, _ in SETTERS])
@pytest.mark.parametrize("face, error", [("xlo", ValueError), ("X_LO", ValueError),
                                         ("top", ValueError), (6, ValueError), (-1, ValueError),
                                         (True, TypeError), (1.0, TypeError), (None, TypeError)])
def test_thermal_unknown_face_is_refused_and_the_faces_listed(setter, args, face, error):
    th = participant()
    with pytest.raises(error, match=rf"face must be one of \({FACES}\) or an integer 0\.\.5, "
                                    rf"got {shown(face)}"):
        getattr(th, setter)(face, *args)


@pytest.mark.parametrize("face", ["z_hi", 5, np.int64(5)])
def test_thermal_face_by_name_or_index_is_the_same_face(face):
    th = participant()
    th.set_face_temperature(face, 310.0)
    assert th.face_temperature == [None] * 5 + [310.0]


@pytest.mark.parametrize("setter, label", [("set_face_temperature", "temperature on x_lo"),
                                           ("set_inlet_temperature", "inlet temperature on x_lo")])
@pytest.mark.parametrize("bad, error, rule", [
    (0.0, ValueError, r"must be > 0 K, got 0\.0"), (-5.0, ValueError, r"must be > 0 K, got -5\.0"),
    (math.inf, ValueError, r"must be finite, got inf"),
    ("300", TypeError, r"must be a real number \[K\], got '300' \(str\)"),
    (300 + 1j, TypeError, r"must be a real number \[K\], got \(300\+1j\) \(complex"),
    (None, TypeError, r"must be a real number \[K\], got None"),
    ([300.0, 310.0], ValueError, r"must be a single number, got shape \(2,\)"),
])
def test_thermal_face_temperature_is_refused(setter, label, bad, error, rule):
    th = participant()
    with pytest.raises(error, match=rf"{label} {rule}"):
        getattr(th, setter)("x_lo", bad)


@pytest.mark.parametrize("bad, error, rule", [
    (math.nan, ValueError, r"must be finite, got nan"),
    ("1e3", TypeError, r"must be a real number \[W/m\^2\], got '1e3' \(str\)"),
    (1e3 + 1j, TypeError, r"must be a real number \[W/m\^2\], got \(1000\+1j\) \(complex"),
    (True, TypeError, r"must be a real number \[W/m\^2\], got True \(bool\)"),
])
def test_thermal_face_flux_is_refused(bad, error, rule):
    with pytest.raises(error, match=rf"heat flux on y_hi {rule}"):
        participant().set_face_flux("y_hi", bad)


@pytest.mark.parametrize("ids, temperature, error, message", [
    ([0.5], 300.0, TypeError, r"particle ids must be integers, got (np\.float64\()?0\.5"),
    ([True], 300.0, TypeError, r"particle ids must be integers, got (np\.)?True_?"),
    (["0"], 300.0, TypeError, r"particle ids must be integers, got (np\.str_\()?'0'"),
    ([3], 300.0, ValueError, r"particle ids must be in 0\.\.2, got 3"),
    ([-1], 300.0, ValueError, r"particle ids must be in 0\.\.2, got -1"),
    ([0], -1.0, ValueError, r"fixed temperature must be > 0 K, got -1\.0"),
    ([0], "300", TypeError, r"fixed temperature must be a real number \[K\], got '300'"),
    ([0, 1], [300.0, 310.0, 320.0], ValueError,
     r"fixed temperature must be one value or one per id \(2\), got shape \(3,\)"),
])
def test_thermal_fix_particles_is_refused(ids, temperature, error, message):
    with pytest.raises(error, match=message):
        participant().fix_particles(ids, temperature)


# --------------------------------------------------------------- exchange and contacts
@pytest.mark.parametrize("values, kind, value", [
    ([1 + 1j, 0.0, 0.0], "complex numbers", r"\(1\+1j\)"), (["1", "2", "3"], "strings", "'1'"),
    ([True, False, True], "bools", "True"),
])
def test_thermal_exchange_value_not_a_real_number_is_refused(values, kind, value):
    with pytest.raises(TypeError, match=rf"values for field 'heat_source' must hold real numbers, "
                                        rf"got {kind} \(first value {value}\)"):
        participant().exchange.write("heat_source", values)


def test_thermal_writing_a_read_only_field_lists_the_writable_ones():
    from thermal.participant import FLOW_FIELDS
    own = ["contact_normal_force", "contact_overlap", "contact_pairs", "heat_source",
           "pore_heat_source", "position"]
    writable = re.escape(repr(sorted(own + list(FLOW_FIELDS))))
    with pytest.raises(ValueError, match=rf"field 'temperature' is read-only; writable fields: {writable}"):
        participant().exchange.write("temperature", [300.0] * 3)


def test_thermal_contacts_written_to_a_detecting_participant_are_refused():
    with pytest.raises(ValueError, match=r"field 'contact_pairs' is used only with contacts='exchange'"):
        participant().exchange.write("contact_pairs", [[0, 1]])


@pytest.mark.parametrize("written, missing", [
    ((), "contact_overlap and contact_pairs"), (("contact_pairs",), "contact_overlap"),
])
def test_thermal_exchange_contacts_never_written_are_refused_at_the_step(written, missing):
    th = participant(contacts="exchange", scheme="implicit")
    if "contact_pairs" in written:
        th.exchange.write("contact_pairs", [[0, 1]])
    with pytest.raises(ValueError, match=rf"contacts='exchange' but {missing} not written"):
        th.step(1.0)


def test_thermal_exchange_contact_index_out_of_range_is_refused():
    th = participant(contacts="exchange")
    with pytest.raises(ValueError, match=r"contact_pairs must be integer particle indices in 0\.\.2"):
        th.exchange.write("contact_pairs", [[0, 99]])


def test_thermal_empty_exchange_contacts_mean_no_conduction():
    """Legitimate: no touching pairs (an empty array) is a state: without contacts a
    sphere not touching a face keeps its temperature exactly."""
    th = participant(contacts="exchange", temperature=300.0, scheme="implicit")
    x = chain()
    x[:, 0] -= 2e-3 - 0.5 * R
    th.exchange.write("position", x)
    th.set_face_temperature("x_lo", 350.0)
    th.exchange.write("contact_pairs", np.zeros((0, 2)))
    th.exchange.write("contact_overlap", np.zeros(0))
    th.step(10.0)
    # the solve divides and multiplies by C/dt: equal to round-off
    assert th.temperature[0] == 350.0
    assert th.temperature[1:] == pytest.approx([300.0, 300.0], rel=1e-13)


def test_thermal_pressure_of_wrong_length_is_refused():
    from flow import PoreNetwork
    g = np.array([2e-3, 5e-3, 8e-3])
    c = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)
    c += np.random.default_rng(0).uniform(-2e-4, 2e-4, c.shape)    # no co-spherical sets
    net = PoreNetwork.from_packing(c, np.full(len(c), R), LO, HI)
    th = ThermalParticipant(c, R, LO, HI, fluid=Fluid(), **SOLID)
    with pytest.raises(ValueError, match=rf"pressure must be finite with shape \({net.n_pores},\) "
                                         rf"\(one per pore\), got shape \(3,\)"):
        th.set_flow(net, np.zeros(3))


# =========================================================================== coupling manager
class Decay:
    """Dummy participant: u' = -u + w, integrated exactly with w held over a step."""

    def __init__(self, name, own, other, max_dt=math.inf, location="points"):
        self.name, self.own, self.other, self._max_dt = name, own, other, max_dt
        self.exchange = ArrayExchange([Field(own, location, (), "K", False, "r"),
                                       Field(other, location, (), "K", False, "rw")],
                                      {location: 1}, {own: 1.0})
        self.dts = []

    def max_dt(self):
        return self._max_dt

    def step(self, dt):
        u, w = self.exchange.array(self.own)[0], self.exchange.array(self.other)[0]
        self.exchange.set(self.own, [w + (u - w) * math.exp(-dt)])
        self.dts.append(dt)

    def save_state(self):
        return self.exchange.snapshot()

    def load_state(self, s):
        self.exchange.restore(s)


def two(**kw):
    a, b = Decay("A", "a", "b", **kw), Decay("B", "b", "a")
    return a, b, [("A", "a", "B", "a"), ("B", "b", "A", "b")]


def manager(**kw):
    a, b, couplings = two()
    args = dict(participants=[a, b], couplings=couplings, window=0.1)
    args.update(kw)
    return CouplingManager(**args)


# --------------------------------------------------------------- numbers
@pytest.mark.parametrize("name, bad, error, message", [
    ("window", "0.1", TypeError, r"window must be a real number of seconds, got '0\.1' \(str\)"),
    ("window", 0.1 + 0j, TypeError, r"window must be a real number of seconds, got \(0\.1\+0j\) \(complex"),
    ("window", True, TypeError, r"window must be a real number of seconds, got True \(bool\)"),
    ("window", None, TypeError, r"window must be a real number of seconds, got None"),
    ("window", [0.1], TypeError, r"window must be a real number of seconds, got \[0\.1\] \(list\)"),
    ("window", math.nan, ValueError, r"window must be finite, got nan"),
    ("window", math.inf, ValueError, r"window must be finite, got inf"),
    ("window", -0.1, ValueError, r"window must be finite and > 0 s, got -0\.1"),
    ("window", 0, ValueError, r"window must be finite and > 0 s, got 0\.0"),
    ("tol", "1e-8", TypeError, r"tol must be a real number, got '1e-8' \(str\)"),
    ("tol", 1e-8 + 1j, TypeError, r"tol must be a real number, got \(1e-08\+1j\) \(complex"),
    ("tol", math.nan, ValueError, r"tol must be finite, got nan"),
    ("tol", -1.0, ValueError, r"tol must be finite and > 0, got -1\.0"),
    ("start_time", "0", TypeError, r"start_time must be a real number of seconds, got '0' \(str\)"),
    ("start_time", math.inf, ValueError, r"start_time must be finite, got inf"),
    ("max_iterations", 2.0, TypeError, r"max_iterations must be an int >= 1, got 2\.0 \(float\)"),
    ("max_iterations", "5", TypeError, r"max_iterations must be an int >= 1, got '5' \(str\)"),
    ("max_iterations", True, TypeError, r"max_iterations must be an int >= 1, got True \(bool\)"),
    ("max_iterations", 0, ValueError, r"max_iterations must be an int >= 1, got 0"),
    ("relaxation", ("aitken", "0.5"), TypeError, r"relaxation factor must be a real number, got '0\.5'"),
    ("relaxation", ("constant", 0.5 + 0j), TypeError, r"relaxation factor must be a real number, got \(0\.5\+0j\)"),
    ("relaxation", ("aitken", 1.5), ValueError, r"relaxation factor must lie in \(0, 1\], got 1\.5"),
    ("substeps", {"A": 2.0}, TypeError, r"substeps\['A'\] must be an int >= 1, got 2\.0 \(float\)"),
    ("substeps", {"A": True}, TypeError, r"substeps\['A'\] must be an int >= 1, got True \(bool\)"),
    ("substeps", {"A": 0}, ValueError, r"substeps\['A'\] must be an int >= 1, got 0"),
    ("substeps", [("A", 2)], TypeError, r"substeps must be a mapping participant name -> int, got \[\('A', 2\)\]"),
    ("substeps", {"Z": 2}, ValueError, r"substeps: unknown participant 'Z'; known: \['A', 'B'\]"),
    ("scheme", ["serial"], ValueError, r"unknown scheme \['serial'\]; use one of \('serial', 'parallel', 'implicit'\)"),
    ("implicit_order", "gauss", ValueError, r"implicit_order must be 'serial' or 'parallel', got 'gauss'"),
    ("on_nonconvergence", "ignore", ValueError, r"on_nonconvergence must be 'warn' or 'raise', got 'ignore'"),
])
def test_manager_argument_is_refused(name, bad, error, message):
    with pytest.raises(error, match=message):
        manager(**{name: bad})


@pytest.mark.parametrize("window", [np.float32(0.25), np.float64(0.25), np.int64(1), np.array(0.25)])
def test_manager_numpy_scalar_window_is_a_window(window):
    """Legitimate: a NumPy scalar is a number; the time after n windows is n W exactly
    (0.25 and 1 are exact binary fractions)."""
    m = manager(window=window)
    m.run(n_windows=4, progress=False)
    assert m.window == float(window) and m.time == 4 * float(window)


@pytest.mark.parametrize("kw, error, message", [
    (dict(n_windows=2.0), TypeError, r"n_windows must be an int >= 0, got 2\.0 \(float\)"),
    (dict(n_windows="2"), TypeError, r"n_windows must be an int >= 0, got '2' \(str\)"),
    (dict(n_windows=True), TypeError, r"n_windows must be an int >= 0, got True \(bool\)"),
    (dict(n_windows=-1), ValueError, r"n_windows must be an int >= 0, got -1"),
    (dict(t_end="1"), TypeError, r"t_end must be a real number of seconds, got '1' \(str\)"),
    (dict(t_end=1 + 0j), TypeError, r"t_end must be a real number of seconds, got \(1\+0j\) \(complex"),
    (dict(t_end=math.inf), ValueError, r"t_end must be finite, got inf"),
    (dict(t_end=math.nan), ValueError, r"t_end must be finite, got nan"),
    (dict(t_end=1.0, n_windows=3), ValueError, r"give exactly one of t_end and n_windows"),
])
def test_manager_run_argument_is_refused(kw, error, message):
    m = manager()
    with pytest.raises(error, match=message):
        m.run(progress=False, **kw)
    assert m.window_index == 0


@pytest.mark.parametrize("kw, error, message", [
    (dict(every=1.0), TypeError, r"every \(windows\) must be an int >= 1, got 1\.0 \(float\)"),
    (dict(every=0), ValueError, r"every \(windows\) must be an int >= 1, got 0"),
    (dict(interval="1"), TypeError, r"interval must be a real number of seconds, got '1' \(str\)"),
    (dict(interval=-1.0), ValueError, r"interval must be finite and > 0 s, got -1\.0"),
    (dict(every=1, interval=1.0), ValueError, r"give exactly one of every \(windows\) and interval"),
])
def test_manager_writer_schedule_is_refused(kw, error, message, tmp_path):
    with pytest.raises(error, match=message):
        manager().record(tmp_path / "s.h5", fields=["A.a"], **kw)


# --------------------------------------------------------------- routes
@pytest.mark.parametrize("coupling, error, message", [
    (("Z", "a", "B", "a"), ValueError, r"unknown participant 'Z'; known: \['A', 'B'\]"),
    (("A", "a", "C", "a"), ValueError, r"unknown participant 'C'; known: \['A', 'B'\]"),
    (("A", "q", "B", "a"), ValueError, r"participant 'A' has no field 'q'; available: \['a', 'b'\]"),
    (("A", "a", "B", "q"), ValueError, r"participant 'B' has no field 'q'; available: \['a', 'b'\]"),
    (("A", "a", "B", "b"), ValueError,
     r"field B\.b is not writable \(access 'r'\); writable fields of 'B': \['a'\]"),
    ((1, "a", "B", "a"), TypeError, r"source must be a str \(a participant or field name\), got 1"),
    (("A", "a", "B", None), TypeError, r"target_field must be a str .*got None"),
    ({"src": "A"}, TypeError, r"a coupling dict needs the keys 'source', 'source_field', 'target', "
                             r"'target_field'.*got \['src'\]"),
    (("A", "a"), TypeError, r"a coupling must be a Coupling.*got \('A', 'a'\)"),
])
def test_manager_bad_route_is_refused_and_the_valid_names_listed(coupling, error, message):
    with pytest.raises(error, match=message):
        manager(couplings=[coupling])


def test_manager_reading_a_write_only_field_lists_the_readable_ones():
    a, b, _ = two()
    a.exchange.fields["w"] = Field("w", "points", (), "K", False, "w")
    a.exchange._data["w"] = np.zeros(1)
    with pytest.raises(ValueError, match=r"field A\.w is not readable \(access 'w'\); readable "
                                         r"fields of 'A': \['a', 'b'\]"):
        CouplingManager([a, b], [("A", "w", "B", "a")], window=0.1)


def test_manager_location_mismatch_without_mapping_is_refused():
    a, b = Decay("A", "a", "b"), Decay("B", "b", "a", location="pores")
    with pytest.raises(ValueError, match=r"coupling A\.a -> B\.a: the source lives on 'points', the "
                                         r"target on 'pores'; give a mapping"):
        CouplingManager([a, b], [("A", "a", "B", "a")], window=0.1)


def test_manager_location_mismatch_with_a_mapping_is_a_route():
    """Legitimate: a mapping may carry a field between locations (here the identity on one
    item each); the target then decays towards the source value as exp(-t)."""
    a, b = Decay("A", "a", "b"), Decay("B", "b", "a", location="pores")
    a.exchange.set("a", 2.0)
    a.exchange.set("b", 2.0)             # A holds u = w = 2: it stays at 2
    m = CouplingManager([a, b], [("A", "a", "B", "a", lambda v: v)], window=0.5)
    m.run(n_windows=2, progress=False)
    # B: u' = -u + 2 from u = 1
    assert b.exchange.read("b")[0] == pytest.approx(2.0 - math.exp(-1.0), rel=1e-12)


@pytest.mark.parametrize("fields, message", [
    (["A"], r"field 'A' must be written 'participant\.field'"),
    ([("A",)], r"a recorded field must be 'participant\.field' or a pair \(participant, field\), got \('A',\)"),
    (["A.q"], r"participant 'A' has no field 'q'; available: \['a', 'b'\]"),
    (["Z.a"], r"unknown participant 'Z'; known: \['A', 'B'\]"),
])
def test_manager_bad_recorded_field_is_refused(fields, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        manager().record(tmp_path / "s.h5", fields=fields, every=1)


def test_manager_one_recorded_field_as_a_string_is_recorded(tmp_path):
    """Legitimate: ``fields="A.a"`` is one field (not the characters 'A', '.', 'a')."""
    import h5py
    m = manager()
    m.record(tmp_path / "s.h5", fields="A.a", every=1)
    m.run(n_windows=2, progress=False)
    with h5py.File(tmp_path / "s.h5") as f:
        assert f["fields/A/a"].shape == (2, 1)


# --------------------------------------------------------------- windows and time steps
def test_manager_window_shorter_than_a_fixed_time_step_warns():
    a, b, couplings = two()
    a.dt = 0.05                          # a fixed step, as Scene.dt
    m = CouplingManager([a, b], couplings, window=0.01)
    with pytest.warns(CouplingWindowWarning, match=r"participant 'A' was given the fixed time step "
                                                   r"dt = 0\.05 s, but the window 0\.01 s is shorter"
                                                   r".*use a window >= 0\.05 s"):
        m.run(n_windows=1, progress=False)
    assert a.dts == [0.01]               # it still steps with the window (the protocol allows it)


def test_manager_substeps_shorter_than_a_fixed_time_step_warn():
    a, b, couplings = two()
    a.dt = 0.05
    m = CouplingManager([a, b], couplings, window=0.1, substeps={"A": 4})
    with pytest.warns(CouplingWindowWarning, match=r"participant 'A' was given the fixed time step "
                                                   r"dt = 0\.05 s, but the window/substeps 0\.1/4 = "
                                                   r"0\.025 s is shorter.*use at most 2 substeps"):
        m.run(n_windows=1, progress=False)


@pytest.mark.parametrize("window, substeps", [(0.05, None), (0.1, None), (0.1, 2)])
def test_manager_window_at_least_the_fixed_time_step_does_not_warn(window, substeps):
    """Legitimate: W >= dt (or W/n == dt) keeps the participant at or below its own step; the
    sub-steps sum to the window."""
    a, b, couplings = two()
    a.dt = 0.05
    a._max_dt = 0.05
    m = CouplingManager([a, b], couplings, window=window,
                        substeps=None if substeps is None else {"A": substeps})
    with warnings.catch_warnings():
        warnings.simplefilter("error", CouplingWindowWarning)
        m.run(n_windows=2, progress=False)
    assert max(a.dts) <= 0.05 * (1 + 1e-12)
    assert sum(a.dts) == pytest.approx(2 * window, rel=1e-12)


def test_manager_window_below_the_time_resolution_is_refused():
    m = manager(window=1e-15, start_time=10.0)
    with pytest.raises(ValueError, match=r"window 1e-15 s is too short for the time 10 s: in double "
                                         r"precision \(t \+ window\) - t = 1\.7763568394002505e-15 s"):
        m.run(n_windows=1, progress=False)


def test_manager_window_count_beyond_exact_time_is_refused():
    m = manager(window=1e-300)
    with pytest.raises(ValueError, match=r"1e\+300 windows of 1e-300 s: a window count above 2\*\*53"):
        m.run(t_end=1.0, progress=False)


def test_manager_window_shorter_than_max_dt_takes_one_step():
    """Legitimate: max_dt is a limit, not a requirement: with W < max_dt a participant
    steps once per window, dt = W, and no warning is due (it has no fixed dt)."""
    a, b, couplings = two(max_dt=1.0)
    m = CouplingManager([a, b], couplings, window=0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CouplingWindowWarning)
        m.run(n_windows=4, progress=False)
    assert a.dts == [0.25] * 4


# =========================================================================== command line
def _cli_error(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


BOX = ["0", "0", "0", "0.01", "0.01", "0.01"]


def _bad_files(tmp_path):
    (tmp_path / "folder").mkdir()
    (tmp_path / "image.png").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    (tmp_path / "latin1.txt").write_bytes("0.001 0.001 0.001 0.0005 # \xe9t\xe9\n".encode("latin-1"))
    return tmp_path


@pytest.mark.parametrize("name, message", [
    ("folder", r"script '.*folder' is a folder, not a text Python script"),
    ("image.png", r"script '.*image\.png' is a binary file, not a text Python script \(NUL byte at offset 8\)"),
    ("latin1.txt", r"script '.*latin1\.txt' is not a text Python script: it cannot be decoded as UTF-8 "
                   r"\(byte 0xe9 at offset 27\)"),
    ("missing.py", r"script not found: '.*missing\.py'"),
])
def test_cli_run_of_a_non_script_says_what_it_is(name, message, tmp_path, capsys):
    path = _bad_files(tmp_path) / name
    assert re.search(message, _cli_error(["run", str(path)], capsys))


@pytest.mark.parametrize("name, message", [
    ("folder", r"packing file '.*folder' is a folder, not a text file of 'x y z r' rows"),
    ("image.png", r"packing file '.*image\.png' is a binary file, not a text file of 'x y z r' rows "
                  r"\(NUL byte at offset 8\)"),
    ("latin1.txt", r"packing file '.*latin1\.txt' is not a text file of 'x y z r' rows: it cannot be "
                   r"decoded as UTF-8 \(byte 0xe9 at offset 27\)"),
    ("missing.txt", r"packing file not found: '.*missing\.txt'"),
])
def test_cli_permeability_of_a_non_packing_says_what_it_is(name, message, tmp_path, capsys):
    path = _bad_files(tmp_path) / name
    assert re.search(message, _cli_error(["permeability", str(path), "--box", *BOX], capsys))


@pytest.mark.parametrize("row, message", [
    ("1e-3 2e-3 3e-3", r"rows\.txt:2: expected four numbers 'x y z r', got 3: '1e-3 2e-3 3e-3'"),
    ("1e-3 2e-3 3e-3 4e-4 5e-4", r"rows\.txt:2: expected four numbers 'x y z r', got 5"),
    ("1e-3 2e-3 3e-3 r", r"rows\.txt:2: expected four numbers 'x y z r', got 'r', not a number"),
    ("1,0 2,0 3,0 0,5", r"rows\.txt:2: expected four numbers 'x y z r', got '1,0', not a number"),
])
def test_cli_malformed_packing_row_names_the_line_and_the_value(row, message, tmp_path, capsys):
    path = tmp_path / "rows.txt"
    path.write_text(f"# x y z r\n{row}\n")
    assert re.search(message, _cli_error(["permeability", str(path), "--box", *BOX], capsys))


def test_cli_script_with_a_coding_declaration_runs(tmp_path):
    """Legitimate: a Latin-1 script that declares its encoding (PEP 263) runs as Python would."""
    path = tmp_path / "latin.py"
    out = tmp_path / "out.txt"
    source = ("# -*- coding: latin-1 -*-\nimport sys\n"
              "open(sys.argv[1], 'w', encoding='utf-8').write('\u00e9t\u00e9')\n")
    path.write_bytes(source.encode("latin-1"))
    assert main(["run", str(path), str(out)]) == 0
    assert out.read_text(encoding="utf-8") == "\u00e9t\u00e9"


def test_cli_packing_with_a_byte_order_mark_is_read(tmp_path):
    """Legitimate: a UTF-8 file that starts with a byte-order mark (as some editors write)."""
    from multigrain.cli import read_packing
    path = tmp_path / "bom.txt"
    path.write_bytes(b"\xef\xbb\xbf1e-3 2e-3 3e-3 5e-4\n")
    centers, radii = read_packing(str(path))
    assert centers.tolist() == [[1e-3, 2e-3, 3e-3]] and radii.tolist() == [5e-4]
