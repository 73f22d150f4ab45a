"""The closed forms of the world beyond the paper: obstacle motion and counter-based noise.

The paper's world is static, perfectly sensed and ideally actuated. The scenario
options that depart from it (``docs/beyond_the_paper.md``) use two pieces of
maths, written once here and called from the kernels and from Python alike.

**Obstacle motion.** An obstacle with start centre ``(x, y)``, drift
``(v_x, v_y)``, oscillation amplitude ``(a_x, a_y)``, angular frequency
``omega = 2 pi / T`` and phase ``phi`` is at

    p(t) = (x, y) + (v_x, v_y) t + (a_x, a_y) (sin(omega t + phi) - sin(phi))

with velocity ``p'(t) = (v_x, v_y) + (a_x, a_y) omega cos(omega t + phi)``, so
``p(0) = (x, y)``. It is evaluated from the time of the state, never
integrated, so a moving obstacle has no drift error and a held env's
obstacles stay where they are.

**Noise.** A Gaussian draw is a pure function of a 64-bit key and three
counters (``gauss_pair(key, a, b, c)``: two independent standard normals by
Marsaglia's polar method from the SplitMix64 hash of the counters; the sensing noise is truncated at 6
standard deviations). Each env has a key of
its own, drawn at reset from a generator separate from the one that draws
the scenario and the start poses, so switching noise on never shifts a
seeded field; and a quantity asked for twice (the observation built again,
the sensed potential C1 reads) sees the same draw.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S32 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(32)
_LOW32 = np.uint64(0xFFFFFFFF)
_TO_UNIT = 1.0 / 4294967296.0  # 2**-32

#: Counter ``c`` of :func:`gauss_pair` for each use, so no two uses share a draw.
STREAM_SENSE_OBSTACLE, STREAM_SENSE_ROBOT, STREAM_ACT_MUL, STREAM_ACT_ADD = 0, 1, 2, 3
#: Items (obstacles, robots) per stream in the counter ``c = stream * STREAM_ITEMS + item``.
STREAM_ITEMS = 1 << 20


@jit
def _mix(z):
    """SplitMix64's finaliser: a bijection of uint64 with good avalanche."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def gauss_pair(key, a, b, c):
    """Two independent standard normals, a pure function of ``key`` (uint64) and the non-negative
    integer counters ``a, b, c`` (step, robot, stream * STREAM_ITEMS + item): Marsaglia's polar
    method on pairs of 32-bit uniforms from successive hashes (accepted with probability pi/4)."""
    h = _mix(key + _GOLDEN * np.uint64(a + 1))
    h = _mix(h + _GOLDEN * np.uint64(b * STREAM_ITEMS * 8 + c + 1))
    for _ in range(64):  # 64 rejections in a row have probability 1e-43
        u = float(np.int64(h >> _S32)) * _TO_UNIT * 2.0 - 1.0
        v = float(np.int64(h & _LOW32)) * _TO_UNIT * 2.0 - 1.0
        q = u * u + v * v
        if 0.0 < q < 1.0:
            f = math.sqrt(-2.0 * math.log(q) / q)
            return u * f, v * f
        h = _mix(h + _GOLDEN)
    return 0.0, 0.0


@jit
def swing_omega(ax, ay, period):
    """The angular frequency ``omega = 2 pi / T`` of an obstacle's swing of amplitude ``(ax, ay)``
    and period ``period`` (0 without a swing): :attr:`.config.Obstacle.omega` and the compiled
    random fields."""
    if period > 0.0 and (ax != 0.0 or ay != 0.0):
        return 2.0 * math.pi / period
    return 0.0


@jit
def obstacle_state(x, y, vx, vy, ax, ay, omega, phase, t):
    """``(x(t), y(t), x'(t), y'(t))`` of a moving obstacle (the closed form above)."""
    sp = math.sin(phase)
    arg = omega * t + phase
    s, c = math.sin(arg), math.cos(arg)
    return x + vx * t + ax * (s - sp), y + vy * t + ay * (s - sp), vx + ax * omega * c, vy + ay * omega * c


@jit
def stream_pair(key, step, i, stream, item):
    """Two standard normals of ``stream`` for robot ``i``, ``item`` at control step ``step``."""
    return gauss_pair(key, step, i, stream * STREAM_ITEMS + item)


#: Sensing noise is truncated at this many standard deviations per axis (a draw beyond it has a
#: probability of 2e-9), so a thing farther than its detection radius plus ``SENSE_TRUNCATION *
#: sqrt(2) * sigma`` is certainly out of it and needs no draw.
SENSE_TRUNCATION = 6.0


@jit
def sensed_offset(key, step, i, item, stream, sigma):
    """The noise robot ``i`` sees on the position of ``item`` at control step ``step``, m:
    ``sigma`` times two standard normals of the env's stream, each truncated at
    ``SENSE_TRUNCATION`` (``(0, 0)`` when ``sigma = 0``)."""
    if sigma == 0.0:
        return 0.0, 0.0
    ex, ey = stream_pair(key, step, i, stream, item)
    cut = SENSE_TRUNCATION
    return sigma * min(max(ex, -cut), cut), sigma * min(max(ey, -cut), cut)


@jit
def sense(key, step, i, item, stream, sigma, sensing_range, rx, ry, r, beyond):
    """What robot ``i`` senses at control step ``step`` of ``item``, whose centre lies at ``(rx, ry)``
    from the robot (item minus robot, m) and whose singular radius is ``r``: ``(seen, sx, sy)``.

    Not seen when its edge (distance minus ``r``) lies beyond ``sensing_range``, or, to save the draw,
    when its centre is farther than ``beyond`` (a caller that needs nothing past some distance plus
    the noise's reach); else seen at ``(rx, ry)`` plus :func:`sensed_offset`'s noise."""
    d = math.sqrt(rx * rx + ry * ry)
    if d - r > sensing_range or d > beyond:
        return False, 0.0, 0.0
    ex, ey = sensed_offset(key, step, i, item, stream, sigma)
    return True, rx + ex, ry + ey
