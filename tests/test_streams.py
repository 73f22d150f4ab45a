"""vs_formation_env.streams draws NumPy's streams bit for bit: every function against NumPy's own
``default_rng`` (the oracle), seeds of one and of several 32-bit words, and the state round trip."""

import numba
import numpy as np
import pytest

from vs_formation_env import streams
from vs_formation_env.sim import NOISE_STREAM

SEEDS = [0, 1, 7, 999_999, 1_000_000, 2**31, 2**32 - 1, 2**32, 2**40 + 3, 2**62 + 11]


def state_of(entropy) -> np.ndarray:
    return streams.from_generator(np.random.default_rng(entropy))


@pytest.mark.parametrize("second", [-1, 0, 2, NOISE_STREAM, 2**33])
def test_seeding_is_numpys_seed_sequence_and_pcg64(second):
    got = streams.seed_states(SEEDS, second)
    for seed, row in zip(SEEDS, got, strict=True):
        want = state_of(seed if second < 0 else [seed, second])
        assert np.array_equal(row, want), (seed, second)


def test_a_negative_seed_is_refused():
    with pytest.raises(ValueError, match="seeds must be integers >= 0"):
        streams.seed_states([3, -1])


@numba.njit
def _mixed_draws(st, kinds, out):
    for i in range(kinds.shape[0]):
        k = kinds[i]
        if k == 0:
            out[i] = streams.next_double(st)
        elif k == 1:
            out[i] = streams.uniform(st, 45.0, 120.0)
        elif k == 2:
            out[i] = streams.integers(st, 0, 2)
        elif k == 3:
            out[i] = streams.integers(st, 1_000_000, 2_000_000)
        elif k == 4:
            out[i] = streams.integers(st, 5, 5 + 2**32)  # the full 32-bit range: one 32-bit draw
        elif k == 5:
            out[i] = streams.integers(st, 3, 4)  # a range of one: no draw
        elif k == 6:
            out[i] = float(streams.full_uint64(st))
        else:
            out[i] = streams.standard_normal(st)


def _numpy_draws(rng, kinds):
    out = []
    for k in kinds:
        out.append(
            [
                lambda: rng.random(),
                lambda: rng.uniform(45, 120),
                lambda: rng.choice([0, 1]),
                lambda: rng.integers(1_000_000, 2_000_000),
                lambda: rng.integers(5, 5 + 2**32),
                lambda: rng.integers(3, 4),
                lambda: float(rng.integers(0, 2**64, dtype=np.uint64)),
                lambda: rng.normal(0.0, 1.0),
            ][k]()
        )
    return np.array(out, dtype=np.float64)


def test_every_draw_interleaved_is_numpys():
    """32-bit draws share a 64-bit draw (the upper half is kept for the next one), so the kinds are
    interleaved at random: a mistake in that buffer shows as a shifted stream."""
    kinds = np.random.default_rng(5).integers(0, 8, 20_000)
    rng = np.random.default_rng(123)
    st = streams.from_generator(rng)
    got = np.empty(kinds.size)
    _mixed_draws(st, kinds, got)
    assert np.array_equal(got, _numpy_draws(rng, kinds))
    assert np.array_equal(st, streams.from_generator(rng))  # and the states end equal


@numba.njit
def _normals(st, out):
    extra = 0  # draws that took more than one 64-bit word (the ziggurat's slow paths)
    for i in range(out.shape[0]):
        before = st.copy()
        out[i] = streams.standard_normal(st)
        streams.next_uint64(before)
        if before[0] != st[0] or before[1] != st[1]:
            extra += 1
    return extra


def test_standard_normal_is_numpys_ziggurat_tails_included():
    rng = np.random.default_rng(2024)
    st = streams.from_generator(rng)
    got = np.empty(500_000)
    slow = _normals(st, got)
    assert slow > 1000  # the rejection paths (the wedges and the tail beyond r) were taken
    assert np.max(np.abs(got)) > streams._NOR_R  # ... and the tail itself
    assert np.array_equal(got, rng.standard_normal(got.size))
    assert np.array_equal(st, streams.from_generator(rng))


def test_a_state_round_trips_through_a_generator():
    rng = np.random.default_rng([4, 2])
    rng.integers(0, 10)  # leaves an upper 32-bit half buffered
    st = streams.from_generator(rng)
    assert st[streams.HAS32] == 1
    again = streams.to_generator(st)
    assert again.bit_generator.state == rng.bit_generator.state
    assert again.integers(0, 2**32, size=5).tolist() == rng.integers(0, 2**32, size=5).tolist()


def test_only_a_pcg64_generator_converts():
    with pytest.raises(TypeError, match="PCG64 generator"):
        streams.from_generator(np.random.Generator(np.random.MT19937(0)))
