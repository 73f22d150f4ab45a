"""The random obstacle fields' draws, as compiled code: one implementation for
:func:`.scenarios.random_field` (one field, as a :class:`.Scenario`) and for the simulator's
batched reset (a field per env, written straight into its arrays, no ``Scenario`` per env).

A field of a level (:data:`.scenarios.LEVELS`) is drawn from ``default_rng([seed, level_index])``
(:mod:`.streams`), in this order:

1. the path: a 1 m line, then ``n_moves`` moves, each a line (probability 1/2, length
   ``U(1, 2.5)`` m) or an arc (radius ``U(1.2, 2.5)`` m, turning left or right with equal odds
   through ``U(45, 120)`` degrees), driven at 0.2 m/s from the origin heading along +x
   (:func:`.paths.piecewise_table`);
2. the obstacles, up to ``n_obstacles`` of them in at most 1000 tries: large (``r, R = 0.4, 0.65``
   m) with probability ``large_fraction``, else small (0.2, 0.3); at a path point ``s ~ U(min(10,
   s_end / 2), s_end)``, off the path along its normal, to either side with equal odds, by
   ``U(gap)`` m; kept if its detection disc stays 1.5 m clear of the path's start and does not
   overlap a kept obstacle's;
3. where ``moving_fraction > 0`` (the dynamic level), each kept obstacle swings with that
   probability: amplitude ``U(0.3, 0.8)`` m, period ``U(6, 15)`` s, phase ``U(-pi, pi)`` rad,
   across the path at its point nearest to the obstacle (:func:`across_path`).

Obstacle rows (:data:`N_FIELD_COLS`): ``F_X, F_Y, F_R, F_BIG_R, F_AX, F_AY, F_PERIOD, F_PHASE``.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from .paths import ARC, LINE, path_eval, piecewise_table
from .streams import integers, next_double, uniform

F_X, F_Y, F_R, F_BIG_R, F_AX, F_AY, F_PERIOD, F_PHASE = range(8)
N_FIELD_COLS = 8
#: Obstacle sizes of the random fields, ``(r, R)`` in m.
SMALL_RADII, LARGE_RADII = (0.2, 0.3), (0.4, 0.65)
#: Path speed of the random fields, m/s; clearance of an obstacle's detection disc from the start, m.
FIELD_SPEED, START_CLEARANCE = 0.2, 1.5
MAX_TRIES = 1000
#: Points along the path searched for the one nearest to a swinging obstacle.
NEAREST_POINTS = 400


@jit
def across_path(table, nseg, s_end, ox, oy):
    """The unit vector from the path's point nearest to ``(ox, oy)`` towards it, the nearest of
    :data:`NEAREST_POINTS` points evenly spaced in ``s`` from 0 to ``s_end`` (``np.linspace``'s
    spacing; the first of equals); ``(0, 1)`` when the point lies on the path."""
    step = s_end / (NEAREST_POINTS - 1)
    best, nx, ny = np.inf, 0.0, 0.0
    for i in range(NEAREST_POINTS):
        s = s_end if i == NEAREST_POINTS - 1 else float(i) * step + 0.0
        x, y = path_eval(table, nseg, s)[:2]
        d = math.hypot(x - ox, y - oy)
        if d < best:
            best, nx, ny = d, x, y
    ax, ay = ox - nx, oy - ny
    norm = math.hypot(ax, ay)
    if norm > 1e-9:
        return ax / norm, ay / norm
    return 0.0, 1.0


@jit
def draw_field(st, level, kinds, sizes, angles, table, obst):
    """Draw one random field from the generator state ``st`` (:mod:`.streams`, seeded with
    ``[seed, level_index]``): its moves into ``kinds, sizes, angles`` (``n_moves + 1`` each, the
    first the 1 m line), its path into ``table`` (``(n_moves + 1, ROW)``) and its obstacles into
    the rows of ``obst`` (``(n_obstacles, N_FIELD_COLS)``). ``level`` is ``(n_moves, n_obstacles,
    large_fraction, gap_low, gap_high, moving_fraction, amp_low, amp_high, period_low,
    period_high)``. Returns ``(s_end, n_kept)``."""
    n_moves, n_obstacles = int(level[0]), int(level[1])
    large_fraction, gap_low, gap_high, moving_fraction = level[2], level[3], level[4], level[5]
    kinds[0], sizes[0], angles[0] = LINE, 1.0, 0.0
    for m in range(1, n_moves + 1):
        if next_double(st) < 0.5:
            kinds[m], sizes[m], angles[m] = LINE, uniform(st, 1.0, 2.5), 0.0
        else:
            kinds[m] = ARC
            sizes[m] = uniform(st, 1.2, 2.5)
            sign = -1.0 if integers(st, 0, 2) == 0 else 1.0
            angles[m] = sign * uniform(st, 45.0, 120.0)
    nseg = n_moves + 1
    s_end = piecewise_table(0.0, 0.0, 0.0, kinds[:nseg], sizes[:nseg], angles[:nseg], FIELD_SPEED, table)
    sx, sy = path_eval(table, nseg, 0.0)[:2]
    kept, tries = 0, 0
    while kept < n_obstacles and tries < MAX_TRIES:
        tries += 1
        big = next_double(st) < large_fraction
        r, R = LARGE_RADII if big else SMALL_RADII
        s = uniform(st, min(10.0, s_end / 2), s_end)
        x, y, xs, ys = path_eval(table, nseg, s)[:4]
        h = math.hypot(xs, ys)
        nx, ny = -ys / h, xs / h
        side = -1.0 if integers(st, 0, 2) == 0 else 1.0
        gap = uniform(st, gap_low, gap_high)
        cx, cy = x + nx * side * gap, y + ny * side * gap
        if math.hypot(cx - sx, cy - sy) < R + START_CLEARANCE:
            continue
        clear = True
        for k in range(kept):
            if math.hypot(cx - obst[k, F_X], cy - obst[k, F_Y]) < R + obst[k, F_BIG_R]:
                clear = False
                break
        if not clear:
            continue
        obst[kept, :] = 0.0
        obst[kept, F_X], obst[kept, F_Y], obst[kept, F_R], obst[kept, F_BIG_R] = cx, cy, r, R
        kept += 1
    if moving_fraction > 0.0:  # drawn after the static field, so the other levels draw as before
        for k in range(kept):
            if next_double(st) < moving_fraction:
                amplitude = uniform(st, level[6], level[7])
                period = uniform(st, level[8], level[9])
                phase = uniform(st, -math.pi, math.pi)
                ux, uy = across_path(table, nseg, s_end, obst[k, F_X], obst[k, F_Y])
                obst[k, F_AX], obst[k, F_AY] = ux * amplitude, uy * amplitude
                obst[k, F_PERIOD], obst[k, F_PHASE] = period, phase
    return s_end, kept
