"""One and two threads give the same trajectory up to round-off.

Reference: the sequential (1-thread) run of the same initial state.
Tolerance: ``|a - b| <= 1e-10 max|a|`` per array (positions, velocities,
angular velocities, contact forces) after 60 steps. The contact kernels add
each thread's forces into its own buffer row and the integrator sums the rows,
so with two threads a sphere whose contacts fall in both threads' chunks gets
its force summed in a different order than with one thread: the results differ
by round-off (1e-16 relative) in the first step, and the chaotic dynamics of a
frictional packing (a Lyapunov time of a few tens of steps here) amplify that to
the difference exponentially (measured: about 1e-10 of the velocity scale after
200 steps, so the comparison is made after 60 steps, well before the
amplification reaches the tolerance, yet after the lid has rearranged contacts). Exact equality is required between two runs with the *same* thread
count (static chunking, no atomics: the kernels are deterministic).
"""
import copy

import numba
import numpy as np
import pytest

from dem_core import Material, Scene
from dem_core.packing import random_cloud

pytestmark = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                reason="needs at least 2 Numba threads")

RTOL = 1e-10
N_STEPS = 60


@pytest.fixture(scope="module")
def packing():
    """~1100 frictional spheres settled for 6000 steps under gravity (Z ~ 3.4), then a lid
    is put just above the top and moved down at 5 cm/s (the packing is compressed and
    rearranges during the compared run)."""
    before = numba.get_num_threads()
    lo, hi = np.zeros(3), np.array([0.02, 0.02, 0.04])
    centers, radii = random_cloud(lo, hi, porosity=0.7, radius_range=(0.9e-3, 1.1e-3), seed=3)
    material = Material(young=1e6, poisson=0.3, density=2500.0, friction=0.5)
    s = Scene(gravity=(0.0, 0.0, -9.81), damping=0.3, track_energy=True)
    s.add_spheres(centers, radii, material)
    ids = s.add_box(lo, hi, material)
    if hasattr(s, "parallel_threshold"):
        s.parallel_threshold = 0          # small scenes would otherwise run on one thread
    dt = 0.5 * s.critical_dt()
    s.run(6000, dt, progress=False)
    assert s.coordination_number() > 3.0  # dense-ish: the test is about many shared spheres
    s.damping = 0.0
    top = float(np.max(s.particles.position[:, 2] + s.particles.radius))
    s.walls.point[ids[5], 2] = top + 2e-4
    s.set_wall_velocity(ids[5], [0.0, 0.0, -0.05])
    s.rebuild()                           # the lid moved: refresh the sphere-wall candidates
    numba.set_num_threads(before)
    return s, dt


def run_with_threads(packing, n_threads):
    scene, dt = packing
    s = copy.deepcopy(scene)
    numba.set_num_threads(n_threads)
    s.run(N_STEPS, dt, progress=False)
    if hasattr(s, "threads"):
        assert s.threads() == n_threads
    return s


def state_arrays(s):
    ps, cs = s.particles, s.contacts
    return {"position": ps.position, "velocity": ps.velocity, "angular_velocity": ps.angular_velocity,
            "force": ps.force, "pair_force": cs.pair_force, "shear": cs.shear, "wall_force": s.walls.force}


def test_two_threads_match_one_thread_to_round_off(packing, restore_threads):
    one = run_with_threads(packing, 1)
    two = run_with_threads(packing, 2)
    assert one.step_count == two.step_count and one.time == two.time
    assert np.array_equal(one.contacts.pair_i, two.contacts.pair_i)
    assert np.array_equal(one.contacts.pair_j, two.contacts.pair_j)
    a, b = state_arrays(one), state_arrays(two)
    for name in ("position", "velocity", "angular_velocity", "force", "pair_force"):
        scale = float(np.max(np.abs(a[name])))
        assert scale > 0.0, name
        err = float(np.max(np.abs(a[name] - b[name]))) / scale
        assert err <= RTOL, f"{name}: max |1 thread - 2 threads| / max|1 thread| = {err:.3g}"


@pytest.mark.parametrize("n_threads", [1, 2])
def test_same_thread_count_is_bit_for_bit_reproducible(packing, restore_threads, n_threads):
    a = state_arrays(run_with_threads(packing, n_threads))
    b = state_arrays(run_with_threads(packing, n_threads))
    for name in a:
        assert np.array_equal(a[name], b[name]), name


def test_thread_count_is_restored_by_the_scene(packing, restore_threads):
    """Running a scene must not leave Numba's global thread count changed."""
    numba.set_num_threads(2)
    scene, dt = packing
    s = copy.deepcopy(scene)
    if hasattr(s, "parallel_threshold"):
        s.parallel_threshold = 10 ** 9    # force the one-thread path for this small scene
    s.run(5, dt, progress=False)
    assert numba.get_num_threads() == 2
