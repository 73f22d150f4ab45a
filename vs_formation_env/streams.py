"""NumPy's random streams, drawn by compiled code: ``default_rng(seed)`` without a ``Generator``.

Every random draw of the package comes from ``numpy.random.default_rng``: a ``SeedSequence`` of
the seed feeds a ``PCG64`` bit generator. Creating one costs some 10 us of Python, and a reset of
a batch of B random fields needs three per env (the env's generator, its noise generator, the
field's generator), which at B = 1e6 is half a minute before any field is drawn. This module
holds a generator as six ``uint64`` words (:data:`N_WORDS`), seeds B of them in one compiled
loop, and draws from them in compiled code the same bits NumPy's ``Generator`` draws:

* :func:`seed_states` / :func:`seed_state`: ``SeedSequence(entropy)`` (its hash of the entropy
  words into a pool of four, and ``generate_state(4, uint64)``) and PCG64's seeding from it;
* :func:`next_uint64`, :func:`next_uint32` (the upper half of a 64-bit draw is kept for the
  next 32-bit one, as PCG64 keeps it), :func:`next_double` (``Generator.random``),
  :func:`uniform` (``Generator.uniform``), :func:`integers` (``Generator.integers`` for int64,
  Lemire's bounded draw on 32 bits as NumPy makes it, or a plain 64-bit draw for the full
  range), :func:`standard_normal` (NumPy's 256-layer ziggurat);
* :func:`to_generator` / :func:`from_generator`: a state as a ``Generator`` and back, where
  Python code needs one (a user's scenario callable).

The tests compare every function here with the installed NumPy's own draws bit for bit. NumPy
promises a seed's stream only on the same build and machine (``numpy.random``'s "Compatibility
policy"); the draws here are the package's own code, so they do not change with NumPy, and a
NumPy that drew differently would fail those tests. The ziggurat's tables are NumPy's, as numba (a
dependency of the package) ships them.

State words: ``(state_hi, state_lo, inc_hi, inc_lo, has_uint32, uinteger)``, the 128-bit LCG
state and increment of PCG64 and its buffered 32-bit half.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

try:  # NumPy's ziggurat tables, as numba ships them for its own Generator support (numba >= 0.56)
    from numba.np.random._constants import fi_double, ki_double, wi_double, ziggurat_nor_inv_r, ziggurat_nor_r
except ImportError as exc:  # pragma: no cover - a numba that moved them
    raise ImportError(
        "vs_formation_env needs NumPy's ziggurat tables from numba.np.random._constants, which this numba "
        f"({numba.__version__}) does not have; install a numba that has them (0.68 does)"
    ) from exc

from ._jit import jit, jit_parallel, pick

N_WORDS = 6
ST_HI, ST_LO, INC_HI, INC_LO, HAS32, U32 = range(N_WORDS)

_U64 = np.uint64
_M32 = _U64(0xFFFFFFFF)
_S32 = _U64(32)
# PCG64's 128-bit multiplier (PCG's default), high and low words
_MUL_HI = _U64(2549297995355413924)
_MUL_LO = _U64(4865540595714422341)
# SeedSequence's hash constants (Melissa O'Neill's seed_seq_fe, as NumPy uses them), 32-bit words
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_POOL = 4
#: The most 32-bit entropy words a seed here may have (two 64-bit integers).
MAX_WORDS = 4

_KI = np.asarray(ki_double, dtype=np.uint64)
_WI = np.asarray(wi_double, dtype=np.float64)
_FI = np.asarray(fi_double, dtype=np.float64)
_NOR_R, _NOR_INV_R = float(ziggurat_nor_r), float(ziggurat_nor_inv_r)


@jit
def _mul_hi64(a, b):
    """The upper 64 bits of the 128-bit product of two uint64."""
    a_lo, a_hi = a & _M32, a >> _S32
    b_lo, b_hi = b & _M32, b >> _S32
    lo_lo = a_lo * b_lo
    hi_lo = a_hi * b_lo
    lo_hi = a_lo * b_hi
    cross = (lo_lo >> _S32) + (hi_lo & _M32) + lo_hi
    return a_hi * b_hi + (hi_lo >> _S32) + (cross >> _S32)


@jit
def _step(st):
    """One step of PCG64's LCG: ``state = state * MUL + inc`` modulo 2^128."""
    hi, lo = st[ST_HI], st[ST_LO]
    new_lo = lo * _MUL_LO
    new_hi = _mul_hi64(lo, _MUL_LO) + lo * _MUL_HI + hi * _MUL_LO
    sum_lo = new_lo + st[INC_LO]
    carry = _U64(1) if sum_lo < new_lo else _U64(0)
    st[ST_LO] = sum_lo
    st[ST_HI] = new_hi + st[INC_HI] + carry


@jit
def next_uint64(st):
    """PCG64's next 64-bit output (XSL-RR of the stepped state)."""
    _step(st)
    hi, lo = st[ST_HI], st[ST_LO]
    x = hi ^ lo
    rot = hi >> _U64(58)
    return (x >> rot) | (x << ((_U64(64) - rot) & _U64(63)))


@jit
def next_uint32(st):
    """A 32-bit draw: the buffered upper half of the last 64-bit one, else the lower half of a new one."""
    if st[HAS32] != 0:
        st[HAS32] = _U64(0)
        return st[U32]
    x = next_uint64(st)
    st[HAS32] = _U64(1)
    st[U32] = x >> _S32
    return x & _M32


@jit
def next_double(st):
    """``Generator.random()``: the upper 53 bits of a 64-bit draw, in [0, 1)."""
    return float(next_uint64(st) >> _U64(11)) * (1.0 / 9007199254740992.0)


@jit
def uniform(st, low, high):
    """``Generator.uniform(low, high)``: ``low + (high - low) * random()``."""
    return low + (high - low) * next_double(st)


@jit
def _bounded_u32(st, rng):
    """A draw in ``[0, rng]`` for ``rng < 2^32 - 1``: Lemire's multiply-and-reject on 32 bits."""
    excl = rng + _U64(1)
    m = next_uint32(st) * excl
    leftover = m & _M32
    if leftover < excl:
        threshold = (_M32 - rng) % excl
        while leftover < threshold:
            m = next_uint32(st) * excl
            leftover = m & _M32
    return m >> _S32


@jit
def integers(st, low, high):
    """``Generator.integers(low, high)`` (int64, ``high`` excluded) for a range ``high - low`` of
    at most ``2^32`` (NumPy's 32-bit path). Returns an int64."""
    rng = _U64(high - low - 1)
    if rng == _U64(0):
        return low
    if rng == _M32:
        return low + np.int64(next_uint32(st))
    return low + np.int64(_bounded_u32(st, rng))


@jit
def full_uint64(st):
    """``Generator.integers(0, 2**64, dtype=np.uint64)``: one 64-bit draw."""
    return next_uint64(st)


@jit
def standard_normal(st):
    """``Generator.standard_normal()``: NumPy's ziggurat (256 layers) on 64-bit draws."""
    while True:
        r = next_uint64(st)
        idx = np.int64(r & _U64(0xFF))
        r = r >> _U64(8)
        sign = r & _U64(1)
        rabs = (r >> _U64(1)) & _U64(0x000FFFFFFFFFFFFF)
        x = float(rabs) * _WI[idx]
        if sign != _U64(0):
            x = -x
        if rabs < _KI[idx]:
            return x
        if idx == 0:
            while True:
                xx = -_NOR_INV_R * np.log1p(-next_double(st))
                yy = -np.log1p(-next_double(st))
                if yy + yy > xx * xx:
                    if ((rabs >> _U64(8)) & _U64(1)) != _U64(0):
                        return -(_NOR_R + xx)
                    return _NOR_R + xx
        elif (_FI[idx - 1] - _FI[idx]) * next_double(st) + _FI[idx] < np.exp(-0.5 * x * x):
            return x


# ---- seeding ---------------------------------------------------------------------------------
@jit
def _u32(x):
    return x & 0xFFFFFFFF


@jit
def _hashmix(value, hash_const):
    """SeedSequence's ``hashmix``; ``hash_const`` is a one-element array it advances."""
    value = _u32(value ^ hash_const[0])
    hash_const[0] = _u32(hash_const[0] * _MULT_A)
    value = _u32(value * hash_const[0])
    return value ^ (value >> 16)


@jit
def _mix(x, y):
    result = _u32(_u32(_MIX_L * x) - _u32(_MIX_R * y))
    return result ^ (result >> 16)


@jit
def seed_state(words, n_words, st):
    """PCG64 seeded from ``SeedSequence`` of the 32-bit entropy words ``words[:n_words]`` (int64,
    each in ``[0, 2^32)``), into the six words ``st``."""
    hash_const = np.empty(1, dtype=np.int64)
    hash_const[0] = _INIT_A
    pool = np.empty(_POOL, dtype=np.int64)
    for i in range(_POOL):
        pool[i] = _hashmix(words[i] if i < n_words else 0, hash_const)
    for i_src in range(_POOL):
        for i_dst in range(_POOL):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hash_const))
    for i_src in range(_POOL, n_words):
        for i_dst in range(_POOL):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(words[i_src], hash_const))
    # generate_state(4, uint64): eight 32-bit words, read in pairs (low word first)
    out = np.empty(8, dtype=np.uint64)
    h = _INIT_B
    for i in range(8):
        v = _u32(pool[i % _POOL] ^ h)
        h = _u32(h * _MULT_B)
        v = _u32(v * h)
        out[i] = _U64(v ^ (v >> 16))
    seed_hi, seed_lo = out[0] | (out[1] << _S32), out[2] | (out[3] << _S32)
    inc_hi, inc_lo = out[4] | (out[5] << _S32), out[6] | (out[7] << _S32)
    # pcg_setseq_128_srandom_r: state 0, inc = (initseq << 1) | 1, step, state += initstate, step
    st[INC_HI] = (inc_hi << _U64(1)) | (inc_lo >> _U64(63))
    st[INC_LO] = (inc_lo << _U64(1)) | _U64(1)
    st[ST_HI], st[ST_LO] = _U64(0), _U64(0)
    _step(st)
    lo = st[ST_LO] + seed_lo
    carry = _U64(1) if lo < seed_lo else _U64(0)
    st[ST_LO] = lo
    st[ST_HI] = st[ST_HI] + seed_hi + carry
    _step(st)
    st[HAS32], st[U32] = _U64(0), _U64(0)


@jit
def _words_of(value, words, at):
    """Append the 32-bit words of the non-negative int64 ``value`` (low first; 0 is one word) at
    ``words[at]``; returns the new length."""
    words[at] = value & 0xFFFFFFFF
    at += 1
    value = value >> 32
    while value > 0:
        words[at] = value & 0xFFFFFFFF
        at += 1
        value = value >> 32
    return at


@jit
def seed_pair(first, second, st):
    """``default_rng(first)`` (``second < 0``) or ``default_rng([first, second])`` into ``st``."""
    words = np.empty(MAX_WORDS, dtype=np.int64)
    n = _words_of(first, words, 0)
    if second >= 0:
        n = _words_of(second, words, n)
    seed_state(words, n, st)


@jit_parallel
def _seed_many(seeds, second, out):
    for q in prange(seeds.shape[0]):
        seed_pair(seeds[q], second, out[q])


def seed_states(seeds, second: int = -1) -> np.ndarray:
    """States ``(len(seeds), N_WORDS)`` of ``default_rng(seed)`` for each seed (``second < 0``) or
    of ``default_rng([seed, second])``. Seeds are non-negative and below 2^63."""
    seeds = np.ascontiguousarray(seeds, dtype=np.int64).reshape(-1)
    if seeds.size and int(seeds.min()) < 0:
        raise ValueError(f"seeds must be integers >= 0, got {int(seeds.min())}")
    out = np.empty((seeds.size, N_WORDS), dtype=np.uint64)
    pick(_seed_many, seeds.size)(seeds, np.int64(second), out)
    return out


def to_generator(st) -> np.random.Generator:
    """A NumPy ``Generator`` in the state ``st`` (it draws what the compiled functions would)."""
    bit = np.random.PCG64()
    bit.state = {
        "bit_generator": "PCG64",
        "state": {"state": (int(st[ST_HI]) << 64) | int(st[ST_LO]), "inc": (int(st[INC_HI]) << 64) | int(st[INC_LO])},
        "has_uint32": int(st[HAS32]),
        "uinteger": int(st[U32]),
    }
    return np.random.Generator(bit)


def from_generator(rng: np.random.Generator, out=None) -> np.ndarray:
    """The six words of a PCG64 ``Generator``'s state (into ``out`` when given)."""
    state = rng.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise TypeError(f"a PCG64 generator (numpy.random.default_rng) is needed, got {state.get('bit_generator')}")
    st = np.empty(N_WORDS, dtype=np.uint64) if out is None else out
    mask = (1 << 64) - 1
    s, inc = state["state"]["state"], state["state"]["inc"]
    st[ST_HI], st[ST_LO], st[INC_HI], st[INC_LO] = s >> 64, s & mask, inc >> 64, inc & mask
    st[HAS32], st[U32] = state["has_uint32"], state["uinteger"]
    return st
