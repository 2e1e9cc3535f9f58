"""Shared fixtures."""
import numba
import pytest


@pytest.fixture
def restore_threads():
    """Restore Numba's thread count after the test, whatever it set."""
    before = numba.get_num_threads()
    yield
    numba.set_num_threads(before)
