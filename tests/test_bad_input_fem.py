"""Bad input to fem/ is refused with an error naming the value, the file or the address.

Reference: the error contract of the project style guide (section *Errors*).
Cases: a Dask scheduler address that is silent, speaks HTTP, has nothing
listening or is malformed; truncated, bit-flipped and incomplete FEM
checkpoints; malformed gmsh files and unknown mesh extensions; a body that
the prescribed displacements do not hold; and smaller argument checks of the
public API. Where the input is legitimate (a bit flip in unused bytes of a
checkpoint, a statically determinate support), the test checks the right answer;
a pickle-based checkpoint of an older version is refused without being unpickled.
"""
import contextlib
import os
import re
import socket
import threading
import time

import h5py
import meshio
import numpy as np
import pytest
import skfem

from coupling.io import CheckpointError
from fem import DruckerPragerPoint, LinearElasticPoint, QuasiStaticSolver, SerialEvaluator
from fem.evaluator import CopyFactory
from fem.forms import load_mesh

pytestmark = pytest.mark.bad_input

YOUNG, NU = 1e7, 0.3          # [Pa], [-]
TAGS = r"\['bottom', 'left', 'right', 'top'\]"


# ------------------------------------------------------------------------------ Dask scheduler
@contextlib.contextmanager
def loopback_server(reply: bytes | None, lifetime=60.0, max_connections=20, hang_up=False):
    """A TCP listener on 127.0.0.1 that accepts and then sends `reply` (None: stays silent),
    and closes the connection at once if `hang_up`.

    Bounded: it stops after `lifetime` [s] or `max_connections` connections; every socket and
    the thread are closed and joined on exit. Yields the port.
    """
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.1)
    stop = threading.Event()
    conns = []

    def serve():
        deadline = time.monotonic() + lifetime
        while not stop.is_set() and time.monotonic() < deadline and len(conns) < max_connections:
            try:
                conn, _ = server.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            conns.append(conn)
            if reply is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(reply)
            if hang_up:
                conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield server.getsockname()[1]
    finally:
        stop.set()
        thread.join(5.0)
        for c in conns:
            c.close()
        server.close()


@contextlib.contextmanager
def closed_port():
    """A loopback port with nothing listening (bound, then released)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    yield port


HTTP = b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"


@pytest.mark.parametrize("server, reason", [
    (lambda: loopback_server(None), r"it accepts connections but gave no Dask handshake within 2 s"),
    (lambda: loopback_server(HTTP), r"it answers, but not in the Dask protocol .*HTTP"),
    (lambda: loopback_server(None, hang_up=True), r"it closed the connection during the Dask handshake"),
    (closed_port, r"nothing listens there \(connection refused\)"),
], ids=["silent-listener", "http-server", "hangs-up", "nothing-listening"])
def test_unreachable_scheduler_is_one_clear_error_within_the_timeout(server, reason):
    """Each failure to reach a scheduler is a ConnectionError naming the address and the
    time-out, raised within connect_timeout + a few seconds (a bound: before, the silent and
    HTTP peers blocked past 60 s or raised MemoryError)."""
    pytest.importorskip("distributed")
    from fem import DaskEvaluator

    timeout = 2.0
    with server() as port:
        address = f"tcp://127.0.0.1:{port}"
        start = time.monotonic()
        with pytest.raises(ConnectionError, match=rf"cannot reach the Dask scheduler at "
                                                  rf"'{re.escape(address)}' within connect_timeout=2 s: {reason}"):
            DaskEvaluator(address, connect_timeout=timeout)
        assert time.monotonic() - start < timeout + 15.0


@pytest.mark.parametrize("address, match", [
    ("127.0.0.1:8786", r"address must be 'scheme://host:port' .* got '127\.0\.0\.1:8786' \(no scheme\)"),
    ("tcp://127.0.0.1", r"address 'tcp://127\.0\.0\.1' has no port"),
    ("tcp://:8786", r"address 'tcp://:8786' has no host"),
    ("tcp://127.0.0.1:0", r"address 'tcp://127\.0\.0\.1:0': port must be an integer in \[1, 65535\], got '0'"),
    ("tcp://127.0.0.1:99999", r"address 'tcp://127\.0\.0\.1:99999': port must be .* got '99999'"),
    ("tcp://127.0.0.1:x", r"address 'tcp://127\.0\.0\.1:x': port must be .* got 'x'"),
    ("tcp://::1:8786", r"address 'tcp://::1:8786': write an IPv6 host in brackets"),
    ("http://127.0.0.1:8787", r"address scheme must be one of .* got 'http' in 'http://127\.0\.0\.1:8787'"),
], ids=["no-scheme", "no-port", "no-host", "port-0", "port-99999", "port-x", "ipv6-brackets", "http"])
def test_malformed_scheduler_address_is_refused(address, match):
    pytest.importorskip("distributed")
    from fem import DaskEvaluator

    with pytest.raises(ValueError, match=match):
        DaskEvaluator(address, connect_timeout=1.0)


@pytest.mark.parametrize("bad, error, match", [
    (0, ValueError, r"connect_timeout must be finite and > 0 s, got 0"),
    (-1.0, ValueError, r"connect_timeout must be finite and > 0 s, got -1\.0"),
    (float("nan"), ValueError, r"connect_timeout must be finite and > 0 s, got nan"),
    (float("inf"), ValueError, r"connect_timeout must be finite and > 0 s, got inf"),
    ("2", TypeError, r"connect_timeout must be a number of seconds, got '2'"),
], ids=["zero", "negative", "nan", "inf", "string"])
def test_bad_connect_timeout_is_refused(bad, error, match):
    pytest.importorskip("distributed")
    from fem import DaskEvaluator

    with pytest.raises(error, match=match):
        DaskEvaluator("tcp://127.0.0.1:8786", connect_timeout=bad)


def test_address_that_is_not_a_string_is_refused():
    pytest.importorskip("distributed")
    from fem import DaskEvaluator

    with pytest.raises(TypeError, match=r"address must be a string like 'tcp://host:8786', got int"):
        DaskEvaluator(8786)


# ------------------------------------------------------------------------------ checkpoints
def _tagged_square(n=3):
    return skfem.MeshQuad.init_tensor(np.linspace(0, 1, n), np.linspace(0, 1, n)).with_boundaries(
        {"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 1),
         "left": lambda x: np.isclose(x[0], 0), "right": lambda x: np.isclose(x[0], 1)})


def _plastic_solver():
    s = QuasiStaticSolver(_tagged_square(), DruckerPragerPoint(YOUNG, NU, 2e3, np.radians(30), np.radians(5)))
    s.fix("bottom")
    s.fix("top", 1, -0.0005)       # half of the Gauss points yield in the second step
    return s


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A solved solver and the bytes of its checkpoint."""
    s = _plastic_solver()
    s.solve(1.0, n_steps=2)
    path = tmp_path_factory.mktemp("ck") / "state.h5"
    s.checkpoint(path)
    return s, path.read_bytes()


def _assert_untouched(s):
    assert s.load_factor == 0.0 and not s.reports
    assert not s.displacement_dofs.any()


@pytest.mark.parametrize("cut", ["header", "tenth", "half", "last-byte"])
def test_truncated_checkpoint_names_the_file(checkpoint, tmp_path, cut):
    _, data = checkpoint
    n = {"header": 100, "tenth": len(data) // 10, "half": len(data) // 2, "last-byte": len(data) - 1}[cut]
    path = tmp_path / "cut.h5"
    path.write_bytes(data[:n])
    s = _plastic_solver()
    with pytest.raises(CheckpointError, match=rf"'{re.escape(str(path))}' is corrupted or not a "
                                              rf"multigrain checkpoint"):
        s.restore(path)
    _assert_untouched(s)


def _same_state(s, ref):
    return (np.array_equal(s.displacement_dofs, ref.displacement_dofs)
            and np.array_equal(s.stress, ref.stress) and np.array_equal(s.strain, ref.strain)
            and s.load_factor == ref.load_factor and s.reports == ref.reports
            and all(np.array_equal(a["stress"], b["stress"]) and a["eqps"] == b["eqps"]
                    and a["plastic"] == b["plastic"]
                    for a, b in zip(s.evaluator.save_state(), ref.evaluator.save_state())))


def test_bit_flipped_checkpoint_is_refused_or_harmless(checkpoint, tmp_path):
    """One bit flipped at each of 60 places spread over the file (metadata, attributes,
    arrays, point states): the restore either refuses the file naming it (checksummed
    metadata, Fletcher-32 checksums of the arrays) and leaves the solver untouched, or
    gives the very same state (a flip in unused bytes). Never a silently wrong state."""
    ref, data = checkpoint
    path = tmp_path / "flipped.h5"
    refused = 0
    for position in np.linspace(0, len(data) - 1, 60).astype(int):
        b = bytearray(data)
        b[position] ^= 1 << (int(position) % 8)
        path.write_bytes(bytes(b))
        s = _plastic_solver()
        try:
            s.restore(path)
        except CheckpointError as error:
            assert str(path) in str(error), position
            _assert_untouched(s)
            refused += 1
            continue
        assert _same_state(s, ref), position
    assert refused >= 10


@pytest.mark.parametrize("content, match", [
    (b"", r"is empty \(0 bytes\), not an HDF5 file"),
    (b"step,load\n1,0.5\n" * 50, r"is corrupted or not a multigrain checkpoint: not a valid HDF5 file"),
], ids=["empty", "csv"])
def test_checkpoint_that_is_not_hdf5_is_named(tmp_path, content, match):
    path = tmp_path / "state.h5"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match=rf"'{re.escape(str(path))}' {match}"):
        _plastic_solver().restore(path)


class _Marker:
    """Unpickling this creates the file `path`: a pickle that executes code."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_pickle_checkpoint_of_an_older_version_is_refused_without_unpickling(tmp_path):
    """A FEM checkpoint as older versions wrote it (HDF5 whose point states are a pickle,
    behind a 512-byte user block) is refused, naming the file and the old format, and its
    pickle is never loaded (loading it here would create a marker file)."""
    import pickle
    marker = tmp_path / "executed"
    path = tmp_path / "old.h5"
    with h5py.File(path, "w", userblock_size=512) as f:
        f.attrs["format"] = "multigrain-fem-checkpoint-1"
        f.attrs["load_factor"] = 1.0
        f["gauss/point_states"] = np.void(pickle.dumps([_Marker(marker)]))
    s = _plastic_solver()
    with pytest.raises(CheckpointError, match=rf"checkpoint '{re.escape(str(path))}' is a FEM checkpoint "
                                              rf"of an older multigrain \('multigrain-fem-checkpoint-1'\)"):
        s.restore(path)
    assert not marker.exists()
    _assert_untouched(s)


@pytest.mark.parametrize("drop", ["gauss/stress", "gauss/point_states", "mesh", "load_factor", "reports"])
def test_checkpoint_missing_an_item_names_it(checkpoint, tmp_path, drop):
    path = tmp_path / "partial.h5"
    path.write_bytes(checkpoint[1])
    with h5py.File(path, "r+") as f:
        if drop in f.attrs:
            del f.attrs[drop]
        else:
            del f[drop]
    s = _plastic_solver()
    with pytest.raises(CheckpointError, match=rf"checkpoint '{re.escape(str(path))}' is incomplete: "
                                              rf"it lacks '{drop}"):
        s.restore(path)
    _assert_untouched(s)


def test_checkpoint_of_another_kind_is_refused(tmp_path):
    from coupling.io import write_checkpoint
    path = tmp_path / "scene.h5"
    write_checkpoint(path, {"a": np.zeros(3)}, kind="dem.scene")
    s = _plastic_solver()
    with pytest.raises(CheckpointError, match=rf"'{re.escape(str(path))}' is a 'dem.scene' checkpoint, "
                                              rf"not a 'fem.solver' one"):
        s.restore(path)
    _assert_untouched(s)


def test_checkpoint_of_another_material_is_refused(tmp_path):
    a = QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU))
    a.fix("bottom")
    a.fix("top", 1, -0.005)
    a.solve(1.0)
    a.checkpoint(tmp_path / "elastic.h5")
    s = _plastic_solver()
    with pytest.raises(ValueError, match=r"Gauss point 0: state \['strain', 'stress'\] is not a "
                                         r"DruckerPragerPoint state"):
        s.restore(tmp_path / "elastic.h5")
    _assert_untouched(s)


def test_checkpoint_paths_that_are_folders(tmp_path):
    s = _plastic_solver()
    with pytest.raises(IsADirectoryError, match=rf"checkpoint '{re.escape(str(tmp_path))}' is a folder"):
        s.restore(tmp_path)
    with pytest.raises(IsADirectoryError, match=rf"checkpoint path '{re.escape(str(tmp_path))}' is a folder"):
        s.checkpoint(tmp_path)
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------------------ mesh files
def _gmsh_text(tmp_path, file_format="gmsh22", binary=False):
    m = skfem.MeshTri.init_tensor(np.linspace(0, 2, 5), np.linspace(0, 1, 4))
    path = tmp_path / f"strip-{file_format}-{int(binary)}.msh"
    meshio.write(path, meshio.Mesh(np.column_stack([m.p.T, np.zeros(m.p.shape[1])]), [("triangle", m.t.T)]),
                 file_format=file_format, binary=binary)
    return m, path.read_bytes()


@pytest.mark.parametrize("file_format, binary, cut", [
    ("gmsh22", False, 0.5), ("gmsh22", False, -20), ("gmsh22", False, -14),
    ("gmsh", False, 0.9), ("gmsh22", True, -40),
], ids=["ascii22-half", "ascii22-in-last-element", "ascii22-before-end-tag", "ascii41", "binary22"])
def test_truncated_gmsh_file_is_named_truncated(tmp_path, file_format, binary, cut):
    """A cut inside the last element line used to load a wrong element silently."""
    _, data = _gmsh_text(tmp_path, file_format, binary)
    n = int(cut * len(data)) if cut > 0 else len(data) + cut
    path = tmp_path / "cut.msh"
    path.write_bytes(data[:n])
    with pytest.raises(ValueError, match=rf"mesh file '{re.escape(str(path))}' is truncated: a gmsh file "
                                         rf"ends with a \$End<Section> line"):
        QuasiStaticSolver(path, LinearElasticPoint(YOUNG, NU))


def test_every_truncation_of_a_gmsh_file_is_refused_or_exact(tmp_path):
    """Never a silently wrong mesh: each cut (every 5th byte) raises ValueError or, when only
    trailing whitespace/sections after the mesh are lost, reads the identical mesh."""
    ref, data = _gmsh_text(tmp_path)
    path = tmp_path / "cut.msh"
    for n in range(1, len(data), 5):
        path.write_bytes(data[:n])
        try:
            m = load_mesh(path)
        except ValueError:
            continue
        assert np.array_equal(m.t, ref.t) and np.allclose(m.p, ref.p, rtol=0, atol=1e-15), n


@pytest.mark.parametrize("name, content, match", [
    ("garbage.msh", b"this is not a mesh\n1 2 3\n", r"cannot be read \(garbage or truncated\?\) as gmsh or ansys"),
    ("empty.msh", b"", r"is empty \(0 bytes\)"),
    ("mesh.xyz", b"0 0 0\n", r"has an unsupported extension '\.xyz'; supported: .*\.msh.*\.vtu"),
    ("mesh", b"0 0 0\n", r"has an unsupported extension '\(none\)'; supported: .*\.msh"),
    ("surface.stl", b"solid s\nendsolid s\n", r"has an unsupported extension '\.stl'"),
], ids=["garbage", "empty", "xyz", "no-extension", "stl-surface"])
def test_malformed_mesh_file_or_unknown_extension(tmp_path, name, content, match):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(ValueError, match=rf"mesh file '{re.escape(str(path))}' {match}"):
        QuasiStaticSolver(path, LinearElasticPoint(YOUNG, NU))


@pytest.mark.parametrize("cells, match", [
    ([("vertex", np.arange(4)[:, None])], r"has no cells a FEM mesh can use as vtu: .*\['vertex'\]"),
    ([("line", np.array([[0, 1], [1, 2], [2, 3]]))], r"holds a 1D mesh"),
], ids=["points-only", "lines-only"])
def test_mesh_file_without_2d_or_3d_cells(tmp_path, cells, match):
    path = tmp_path / "cloud.vtu"
    meshio.write(path, meshio.Mesh(np.random.default_rng(0).random((4, 3)), cells))
    with pytest.raises(ValueError, match=rf"mesh file '{re.escape(str(path))}' {match}"):
        QuasiStaticSolver(path, LinearElasticPoint(YOUNG, NU))


def test_mesh_path_that_is_a_folder(tmp_path):
    (tmp_path / "mesh.msh").mkdir()
    with pytest.raises(IsADirectoryError, match=r"mesh file '.*mesh\.msh' is a folder"):
        QuasiStaticSolver(tmp_path / "mesh.msh", LinearElasticPoint(YOUNG, NU))


# ------------------------------------------------------------------------------ supports
def _square_with(supports, dim=2):
    if dim == 2:
        s = QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU))
    else:
        mesh = skfem.MeshTet.init_tensor(*[np.linspace(0, 1, 3)] * 3).with_boundaries(
            {"bottom": lambda x: np.isclose(x[2], 0), "top": lambda x: np.isclose(x[2], 1)})
        s = QuasiStaticSolver(mesh, LinearElasticPoint(YOUNG, NU))
    supports(s)
    return s


@pytest.mark.parametrize("dim, supports, match", [
    (2, lambda s: None, rf"no displacement is prescribed: the body is not held .* tags {TAGS}"),
    (2, lambda s: s.fix("left", 0), rf"\(3 DOFs\) do not hold the body: it can still translate along y .*{TAGS}"),
    (2, lambda s: s.fix("bottom", 1), r"\(3 DOFs\) do not hold the body: it can still translate along x "),
    (2, lambda s: s.fix(np.array([0])), r"\(2 DOFs\) do not hold the body: it can still rotate about z "),
    (3, lambda s: s.fix("bottom", 2), r"\(9 DOFs\) do not hold the body: it can still translate along x, y "
                                       r"and rotate about z .*\['bottom', 'top'\]"),
    (3, lambda s: s.fix(np.array([0])), r"\(3 DOFs\) do not hold the body: it can still rotate about any axis"),
], ids=["nothing-fixed", "only-x-on-left", "only-y-on-bottom", "one-node", "3d-only-z", "3d-one-node"])
def test_body_not_held_is_named_before_solving(dim, supports, match):
    """Before: a ConvergenceError after ~1000 halvings without a hint, or (y on the bottom
    only) a 'converged' answer with an arbitrary rigid drift along x."""
    s = _square_with(supports, dim)
    if dim == 2:
        s.traction("top", [0.0, 1e4])
    else:
        s.traction("top", [0.0, 0.0, 1e4])
    with pytest.raises(ValueError, match=match):
        s.solve(1.0)
    assert s.load_factor == 0.0


def test_statically_determinate_support_gives_uniaxial_plane_strain_answer():
    """Legitimate minimal supports (y on the bottom, x at one corner) hold the body: a top
    traction t gives sigma_yy = t, sigma_xx = 0 and eps_yy = (1 - nu^2) t / E exactly (a
    linear field, so the FE solution is exact up to round-off: 1e-9 relative)."""
    t = 1e4
    s = _square_with(lambda s: (s.fix("bottom", 1), s.fix(np.array([0]), 0)))
    s.traction("top", [0.0, t])
    s.solve(1.0)
    np.testing.assert_allclose(s.stress[:, 1], t, rtol=1e-9)
    assert np.abs(s.stress[:, 0]).max() < 1e-9 * t
    np.testing.assert_allclose(s.strain[:, 1], (1 - NU ** 2) * t / YOUNG, rtol=1e-9)


# ------------------------------------------------------------------------------ other arguments
def _held():
    s = _square_with(lambda s: (s.fix("bottom", 1), s.fix(np.array([0]), 0)))
    s.traction("top", [0.0, 1e4])
    return s


@pytest.mark.parametrize("call, error, match", [
    (lambda: QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU), intorder=0),
     ValueError, r"intorder must be an integer >= 1, got 0"),
    (lambda: QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU), intorder=2.5),
     ValueError, r"intorder must be an integer >= 1, got 2\.5"),
    (lambda: QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU), order=True),
     ValueError, r"order must be 1 or 2 for a RefQuad mesh, got True"),
    (lambda: QuasiStaticSolver(_tagged_square(), LinearElasticPoint(YOUNG, NU), evaluator="dask"),
     TypeError, r"evaluator must be a SerialEvaluator or DaskEvaluator .* got str"),
    (lambda: QuasiStaticSolver(_tagged_square(), lambda g, x: None),
     TypeError, r"the point factory returned NoneType for Gauss point 0"),
    (lambda: LinearElasticPoint(YOUNG, NU, initial_stress=[np.nan] * 6),
     ValueError, r"initial_stress must be finite, got \[nan"),
    (lambda: DruckerPragerPoint(YOUNG, NU, 1e3, 0.5, initial_stress=[0, 0, 0, 0, 0, np.inf]),
     ValueError, r"initial_stress must be finite, got \[ *0\..* inf\]"),
    (lambda: LinearElasticPoint("1e7", NU), TypeError, r"young must be a real number, got '1e7'"),
    (lambda: LinearElasticPoint(1e7 + 1j, NU), TypeError, r"young must be a real number, got \(10000000\+1j\)"),
    (lambda: LinearElasticPoint(YOUNG, "0.3"), TypeError, r"poisson must be a real number, got '0\.3'"),
    (lambda: DruckerPragerPoint(YOUNG, NU, 1e3, 30), ValueError,
     r"friction_angle must be in \[0, pi/2\) rad, got 30\.0 \(degrees\? np\.radians\(30\)\)"),
    (lambda: DruckerPragerPoint(YOUNG, NU, "1e3", 0.5), TypeError, r"cohesion must be a real number, got '1e3'"),
    (lambda: _held().fix("top", components=1.7), ValueError, r"component must be in 0\.\.1 \(an integer\), got 1\.7"),
    (lambda: _held().fix("top", components=True), ValueError, r"component must be in 0\.\.1 \(an integer\), got True"),
    (lambda: _held().fix("top", components="x"), ValueError, r"component must be in 0\.\.1 \(an integer\), got 'x'"),
    (lambda: _held().fix("top", value="a"), ValueError, r"value must be a finite real number, got 'a'"),
    (lambda: _held().traction("top", [1 + 1j, 0.0]), ValueError,
     r"traction must be 2 finite real numbers, got \[\(1\+1j\), 0\.0\]"),
    (lambda: _held().traction("top", lambda x: np.full((len(x), 2), np.nan)), ValueError,
     r"traction callable must return finite real numbers of shape \(\d+, 2\)"),
    (lambda: _held().solve("1"), ValueError, r"load_factor must be a finite real number, got '1'"),
    (lambda: _held().solve(None), ValueError, r"load_factor must be a finite real number, got None"),
    (lambda: _held().solve(1.0, min_increment=0.0), ValueError, r"min_increment must be > 0 .* got 0\.0"),
    (lambda: _held().solve(1.0, min_increment=-1.0), ValueError, r"min_increment must be > 0 .* got -1\.0"),
    (lambda: _held().solve(1.0, min_increment=np.nan), ValueError,
     r"min_increment must be a finite real number, got nan"),
    (lambda: _held().solve(1.0, tol=np.inf), ValueError, r"tol must be a finite real number, got inf"),
    (lambda: _held().solve(1.0, tol=1.5), ValueError, r"tol must be in \(0, 1\) .* got 1\.5"),
    (lambda: _held().solve(1.0, n_steps=np.inf), ValueError, r"n_steps must be an integer >= 1, got inf"),
    (lambda: _held().solve(1.0, max_iter=True), ValueError, r"max_iter must be an integer >= 1, got True"),
    (lambda: _held().solve(1.0, callback=1), TypeError,
     r"callback must be callable\(solver, report\) or None, got int"),
    (lambda: SerialEvaluator().update(np.zeros((1, 6))), RuntimeError,
     r"SerialEvaluator has no points: call setup\(factory, points\) first"),
    (lambda: SerialEvaluator().setup(CopyFactory(LinearElasticPoint(YOUNG, NU)), np.zeros((0, 3))),
     ValueError, r"points must have shape \(n, 3\) with n >= 1, got \(0, 3\)"),
], ids=["intorder-0", "intorder-2.5", "order-bool", "evaluator-str", "factory-none", "elastic-initial-nan",
        "dp-initial-inf", "young-str", "young-complex", "poisson-str", "friction-degrees", "cohesion-str",
        "component-1.7", "component-bool", "component-str", "value-str", "traction-complex",
        "traction-callable-nan", "load-factor-str", "load-factor-none", "min-increment-0",
        "min-increment-negative", "min-increment-nan", "tol-inf", "tol-1.5", "n-steps-inf", "max-iter-bool",
        "callback-int", "update-before-setup", "no-points"])
def test_bad_fem_arguments_are_refused(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_serial_update_with_the_wrong_number_of_points():
    ev = SerialEvaluator()
    ev.setup(CopyFactory(LinearElasticPoint(YOUNG, NU)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"strain_increments must have shape \(2, 6\), got \(3, 6\)"):
        ev.update(np.zeros((3, 6)))


def test_vtk_folder_that_is_a_file(tmp_path):
    (tmp_path / "out").write_text("data")
    s = _held()
    with pytest.raises(NotADirectoryError, match=r"VTK output folder '.*out' is a file"):
        s.write_vtk(tmp_path / "out")
    assert (tmp_path / "out").read_text() == "data"
