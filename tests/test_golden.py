"""Every face reproduces the recorded trajectories (see ``tests/golden.py``)."""

import numpy as np
import pytest

from . import golden

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def recorded():
    with np.load(golden.PATH) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def current():
    return golden.compute()


def test_same_arrays_recorded(recorded, current):
    assert set(current) == set(recorded) - {"__toolchain__"}


def test_trajectories_match_the_recording(recorded, current):
    exact = str(recorded["__toolchain__"]) == golden.toolchain()
    for key, now in current.items():
        then = recorded[key]
        assert now.shape == then.shape, key
        if exact:
            np.testing.assert_array_equal(now, then, err_msg=key)
        else:  # another toolchain: last bits may differ, and chaos amplifies them after ~10 s
            rows = golden.PREFIX // golden.EVERY
            np.testing.assert_allclose(now[:rows], then[:rows], rtol=1e-9, atol=1e-9, err_msg=key)


def test_the_guard_notices_a_change(recorded, current):
    """A tiny change of one start pose is visible (the comparison is not vacuous)."""
    key = "set1_c1/pose"
    moved = current[key].copy()
    moved[-1, 0, 1, 0] += 1e-12
    assert not np.array_equal(moved, recorded[key])


@pytest.mark.parametrize("threshold", [64, 2**62], ids=["parallel kernels", "serial kernels"])
def test_the_batch_of_70_matches_through_either_kernel_variant(recorded, threshold, monkeypatch):
    import vs_formation_env._jit as jit

    monkeypatch.setattr(jit, "PARALLEL_MIN_BATCH", threshold)
    out: dict = {}
    golden.hard70(out)
    exact = str(recorded["__toolchain__"]) == golden.toolchain()
    for key, now in out.items():
        if exact:
            np.testing.assert_array_equal(now, recorded[key], err_msg=key)
        else:
            rows = golden.PREFIX // golden.EVERY
            np.testing.assert_allclose(now[:rows], recorded[key][:rows], rtol=1e-9, atol=1e-9, err_msg=key)
