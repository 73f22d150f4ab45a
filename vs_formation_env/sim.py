"""``FormationSim``: B formation tasks of N unicycle robots, stepped together.

All state is batch-first: poses ``(B, N, 3)``, path parameters ``(B,)``. A
single environment is a batch of one. Each step computes the quantities of
the new state once, into a :class:`StepRecord` (desired poses, potentials,
errors, F_obj terms, clearances, collisions); reward, termination,
observations, metrics and the controllers read that record. The record's
columns are defined in :mod:`.record`.

The simulator owns the virtual structure and its path parameter ``s``
(decision 1 of ``docs/design.md``). One control period ``dt`` is ``substeps`` exact
unicycle arcs at the (saturated) commanded ``(v, w)``; at each substep the
law for ``s'`` is re-evaluated and collisions are checked.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import prange

from . import streams
from ._jit import bound_pair, jit, jit_parallel, pick, pick_bound
from .config import Scenario, all_finite, default_time_limit
from .disturbances import (
    SENSE_TRUNCATION,
    STREAM_ACT_ADD,
    STREAM_ACT_MUL,
    STREAM_SENSE_OBSTACLE,
    STREAM_SENSE_ROBOT,
    obstacle_state,
    sense,
    stream_pair,
    swing_omega,
)
from .dynamics import arc_step, saturate, to_body, wrap_angle
from .fields import F_AX, F_AY, F_BIG_R, F_PERIOD, F_PHASE, F_R, F_X, F_Y, N_FIELD_COLS, draw_field
from .formation import LAW_CODES, centre_frame, formation_error_term, path_rate, place_holder
from .paths import ROW, path_eval
from .potential import gamma_term, in_singular_region
from .record import (
    M_AX,
    M_AY,
    M_OMEGA,
    M_PHASE,
    M_VX,
    M_VY,
    M_X,
    M_Y,
    N_MOTION_COLS,
    N_OBSTACLE_COLS,
    N_PARAMS,
    N_ROBOT_COLS,
    N_TEAM_COLS,
    O_BIG_R,
    O_R,
    O_VX,
    O_VY,
    O_X,
    O_Y,
    P_ACT_ADD,
    P_ACT_MUL,
    P_ALPHA,
    P_BODY,
    P_C1_SENSED,
    P_DELAY,
    P_DT,
    P_FAILURES,
    P_INFLATE,
    P_K,
    P_LAW,
    P_MOVING,
    P_NORMALISED,
    P_ROBOT_BIG_R,
    P_ROBOT_R,
    P_S_END,
    P_SENSE_NOISE,
    P_SENSE_RANGE,
    P_SUBSTEPS,
    P_VMAX,
    P_WMAX,
    R_CLEAR_OBS,
    R_CLEAR_OBS_BODY,
    R_CLEAR_ROB,
    R_CLEAR_ROB_BODY,
    R_COLLIDED,
    R_E,
    R_ETA,
    R_FAILED,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_GX,
    R_GY,
    R_THD,
    R_VD,
    R_WD,
    R_XD,
    R_XI_TH,
    R_XI_X,
    R_XI_Y,
    R_YD,
    T_AT_END,
    T_F,
    T_FOBJ,
    T_S,
    T_SDOT,
    T_TH0,
    T_V,
    T_VX0,
    T_VY0,
    T_W0,
    T_X0,
    T_Y0,
    TH,
    RecordArrays,
    StepRecord,
    X,
    Y,
)
from .streams import N_WORDS, next_uint64, seed_pair, standard_normal

#: ``s`` within this fraction of ``s_end`` counts as the end of the path.
S_END_TOL = 1e-12
#: A robot fails at the first state whose time is within this much of its failure time or after it,
#: s (the clock sums dt, so 300 steps of 0.01 s end a hair before 3 s).
FAIL_TOL = 1e-9
#: The generators of the noise keys are seeded with ``[seed, NOISE_STREAM]``, apart from the one
#: that draws the scenario and the start poses.
NOISE_STREAM = 0x5E5E


@jit
def _has_failed(p, fail_t, b, i, t):
    """Whether robot ``i`` of env ``b`` has failed at time ``t`` (to within ``FAIL_TOL``)."""
    return p[P_FAILURES] != 0.0 and t >= fail_t[b, i] - FAIL_TOL


@jit
def _move_obstacles(b, t, motion, obst, nobst):
    """Env ``b``'s obstacle table at time ``t`` from its motion table (:mod:`.disturbances`)."""
    for m in range(nobst[b]):
        row = motion[b, m]
        x, y, vx, vy = obstacle_state(
            row[M_X], row[M_Y], row[M_VX], row[M_VY], row[M_AX], row[M_AY], row[M_OMEGA], row[M_PHASE], t
        )
        obst[b, m, O_X], obst[b, m, O_Y], obst[b, m, O_VX], obst[b, m, O_VY] = x, y, vx, vy


@jit
def _sensed_push(sx, sy, r, R):
    """The gradient of Gamma (eq. 7) at a robot that senses an obstacle at ``(sx, sy)`` from it, and
    whether it is inside the detection radius ``R`` (eta, eq. 11)."""
    _, gx, gy = gamma_term(-sx, -sy, r, R)
    return gx, gy, sx * sx + sy * sy <= R * R


@jit
def _sensed_gradient(b, step, pose, obst, nobst, keys, p, robot):
    """C1's view with ``c1_sensing = "sensed"``: ``R_GX, R_GY, R_ETA`` recomputed from the sensed
    positions (in range, plus the env's noise), the same ones the observation shows."""
    n = pose.shape[1]
    infl, rng, sigma = p[P_INFLATE], p[P_SENSE_RANGE], p[P_SENSE_NOISE]
    rr, rR = p[P_ROBOT_R] + infl, p[P_ROBOT_BIG_R] + infl
    reach = SENSE_TRUNCATION * math.sqrt(2.0) * sigma  # the farthest the noise moves a centre
    for i in range(n):
        xi, yi = pose[b, i, X], pose[b, i, Y]
        gx_sum, gy_sum, eta = 0.0, 0.0, 0.0
        for m in range(nobst[b]):  # nothing farther than R + reach can push, so it needs no draw
            R_eff = obst[b, m, O_BIG_R] + infl
            rx, ry = obst[b, m, O_X] - xi, obst[b, m, O_Y] - yi
            seen, sx, sy = sense(
                keys[b], step, i, m, STREAM_SENSE_OBSTACLE, sigma, rng, rx, ry, obst[b, m, O_R], R_eff + reach
            )
            if seen:
                gx, gy, inside = _sensed_push(sx, sy, obst[b, m, O_R] + infl, R_eff)
                gx_sum += gx
                gy_sum += gy
                eta = 1.0 if inside else eta
        for j in range(n):
            if j == i:
                continue
            rx, ry = pose[b, j, X] - xi, pose[b, j, Y] - yi
            seen, sx, sy = sense(keys[b], step, i, j, STREAM_SENSE_ROBOT, sigma, rng, rx, ry, p[P_ROBOT_R], rR + reach)
            if seen:
                gx, gy, inside = _sensed_push(sx, sy, rr, rR)
                gx_sum += gx
                gy_sum += gy
                eta = 1.0 if inside else eta
        robot[b, i, R_GX], robot[b, i, R_GY], robot[b, i, R_ETA] = gx_sum, gy_sum, eta


@jit
def _clear_robot_terms(b, n, robot):
    """Zero the per-robot accumulators of env ``b`` before the pair and obstacle sums."""
    for i in range(n):
        robot[b, i, R_GAMMA_ROB] = 0.0
        robot[b, i, R_GX] = 0.0
        robot[b, i, R_GY] = 0.0
        robot[b, i, R_CLEAR_ROB] = np.inf
        robot[b, i, R_CLEAR_ROB_BODY] = np.inf
        robot[b, i, R_COLLIDED] = 0.0
        robot[b, i, R_ETA] = 0.0


@jit
def _robot_pair_terms(b, pose, p, robot):
    """The robots as round obstacles for each other (radii ``robot_r``, ``robot_R``), each pair once:
    Gamma and its gradient (eqs. 5-7), eta (eq. 11), clearances and collisions."""
    n = pose.shape[1]
    infl, body = p[P_INFLATE], p[P_BODY]
    rr, rR = p[P_ROBOT_R] + infl, p[P_ROBOT_BIG_R] + infl
    for i in range(n):
        xi, yi = pose[b, i, X], pose[b, i, Y]
        for j in range(i + 1, n):
            dx, dy = xi - pose[b, j, X], yi - pose[b, j, Y]
            g, gx, gy = gamma_term(dx, dy, rr, rR)
            d = math.sqrt(dx * dx + dy * dy)
            robot[b, i, R_GAMMA_ROB] += g
            robot[b, j, R_GAMMA_ROB] += g
            robot[b, i, R_GX] += gx
            robot[b, i, R_GY] += gy
            robot[b, j, R_GX] -= gx
            robot[b, j, R_GY] -= gy
            for k in (i, j):
                robot[b, k, R_CLEAR_ROB] = min(robot[b, k, R_CLEAR_ROB], d - p[P_ROBOT_R])
                robot[b, k, R_CLEAR_ROB_BODY] = min(robot[b, k, R_CLEAR_ROB_BODY], d - 2.0 * body)
                if d <= rR:
                    robot[b, k, R_ETA] = 1.0
                if in_singular_region(dx * dx + dy * dy, rr):
                    robot[b, k, R_COLLIDED] = 1.0


@jit
def _obstacle_terms(b, i, pose, obst, nobst, p, robot):
    """Robot ``i`` against env ``b``'s obstacles: adds their gradient (eq. 7) to ``R_GX, R_GY``,
    sets eta (eq. 11), clearances and collisions; returns their summed Gamma (eq. 5)."""
    infl, body = p[P_INFLATE], p[P_BODY]
    xi, yi = pose[b, i, X], pose[b, i, Y]
    g_obs = 0.0
    c_obs = np.inf
    for m in range(nobst[b]):
        dx, dy = xi - obst[b, m, O_X], yi - obst[b, m, O_Y]
        r_eff, R_eff = obst[b, m, O_R] + infl, obst[b, m, O_BIG_R] + infl
        g, gx, gy = gamma_term(dx, dy, r_eff, R_eff)
        g_obs += g
        robot[b, i, R_GX] += gx
        robot[b, i, R_GY] += gy
        d = math.sqrt(dx * dx + dy * dy)
        c_obs = min(c_obs, d - obst[b, m, O_R])
        if d <= R_eff:
            robot[b, i, R_ETA] = 1.0
        if in_singular_region(dx * dx + dy * dy, r_eff):
            robot[b, i, R_COLLIDED] = 1.0
    robot[b, i, R_GAMMA_OBS] = g_obs
    robot[b, i, R_CLEAR_OBS] = c_obs
    robot[b, i, R_CLEAR_OBS_BODY] = c_obs - body
    return g_obs


@jit
def _formation_terms(b, i, pose, offsets, x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss, robot):
    """Robot ``i``'s place-holder at ``s' = 1`` (eqs. 3-4), its formation error (eq. 15) and its
    tracking term of F_obj (eq. 39); returns ``(V_i, e_i)``, its terms of ``V`` (eq. 14) and F_obj."""
    xi, yi, thi = pose[b, i, X], pose[b, i, Y], pose[b, i, TH]
    xd, yd, thd, vd1, wd1 = place_holder(
        x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss, offsets[b, i, 0], offsets[b, i, 1], 1.0
    )
    ex, ey = xd - xi, yd - yi
    xi_x, xi_y = to_body(math.cos(thi), math.sin(thi), ex, ey)
    xi_th = wrap_angle(thd - thi)
    half = math.sin(0.5 * xi_th)
    e_i = ex * ex + ey * ey + half * half
    robot[b, i, R_XD], robot[b, i, R_YD], robot[b, i, R_THD] = xd, yd, thd
    robot[b, i, R_VD], robot[b, i, R_WD] = vd1, wd1
    robot[b, i, R_XI_X], robot[b, i, R_XI_Y], robot[b, i, R_XI_TH] = xi_x, xi_y, xi_th
    robot[b, i, R_E] = e_i
    return formation_error_term(xi_x, xi_y, xi_th), e_i


@jit
def _evaluate_env(b, t, step, pose, s_arr, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, robot, team):
    """Fill ``robot[b]`` and ``team[b]`` (of a record) for the state of env ``b`` at time ``t``,
    control step ``step``; the other arguments are the :class:`SimArrays` fields of those names
    (``s_arr``: ``s``). Plain arrays, not the bundle: this runs at every substep of every env, and
    each array read out of a bundle in compiled code costs a reference count.

    A failed robot (``t >= fail_t[b, i]``) keeps its place-holder, and stays an obstacle for the
    others, but its own terms leave V (eq. 14), F and F_obj (eq. 39)."""
    p = params[b]
    s = s_arr[b]
    if p[P_MOVING] != 0.0:
        _move_obstacles(b, t, motion, obst, nobst)
    x0, y0, xs, ys, xss, yss, xsss, ysss = path_eval(tab[b], nseg[b], s)
    th0, th0_s, th0_ss = centre_frame(xs, ys, xss, yss, xsss, ysss)
    n = pose.shape[1]
    _clear_robot_terms(b, n, robot)
    _robot_pair_terms(b, pose, p, robot)
    V = 0.0
    F = 0.0
    sum_e = 0.0
    for i in range(n):
        g_obs = _obstacle_terms(b, i, pose, obst, nobst, p, robot)
        v_i, e_i = _formation_terms(b, i, pose, offsets, x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss, robot)
        failed = _has_failed(p, fail_t, b, i, t)
        robot[b, i, R_FAILED] = 1.0 if failed else 0.0
        if not failed:
            F += g_obs + robot[b, i, R_GAMMA_ROB]
            V += v_i
            sum_e += e_i
    if p[P_C1_SENSED] != 0.0:
        _sensed_gradient(b, step, pose, obst, nobst, keys, p, robot)
    at_end = s >= p[P_S_END]
    team[b, T_AT_END] = 1.0 if at_end else 0.0
    if at_end:
        sdot = 0.0
    else:
        sdot = path_rate(int(p[P_LAW]), V, F, p[P_ALPHA], p[P_K], p[P_NORMALISED] != 0.0)
    for i in range(n):  # the place-holders' velocities, now that s' is known (eq. 4)
        robot[b, i, R_VD] *= sdot
        robot[b, i, R_WD] *= sdot
    team[b, T_S], team[b, T_SDOT], team[b, T_V], team[b, T_F], team[b, T_FOBJ] = s, sdot, V, F, F + sum_e
    team[b, T_X0], team[b, T_Y0], team[b, T_TH0] = x0, y0, th0
    team[b, T_VX0], team[b, T_VY0], team[b, T_W0] = xs * sdot, ys * sdot, th0_s * sdot


@jit_parallel
def _evaluate_kernel(ids, state, record):
    """:func:`_evaluate_env` for the envs ``ids`` at their present time and step."""
    pose, s_arr, t, steps, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, _, _ = state
    robot, team = record.robot, record.team  # locals before the loop (see _step_kernel)
    for q in prange(ids.shape[0]):
        b = ids[q]
        _evaluate_env(
            b, t[b], steps[b], pose, s_arr, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, robot, team
        )


@jit
def _actuate(b, t, step, p, fail_t, keys, queue, applied):
    """What env ``b``'s robots apply of the commands in ``applied`` at control step ``step`` (from
    0), in place: the command of ``actuation_delay`` steps ago (none before the first: standing
    still), times ``1 + sigma_mul eps``, plus ``sigma_add`` times the limits times ``eps``, clipped
    to the limits; a failed robot applies nothing."""
    k = int(p[P_DELAY])
    vmax, wmax = p[P_VMAX], p[P_WMAX]
    for i in range(applied.shape[1]):
        v, w = applied[b, i, 0], applied[b, i, 1]
        if k > 0:  # a ring of k + 1 commands: write this one, read the one k steps back
            queue[b, step % (k + 1), i, 0], queue[b, step % (k + 1), i, 1] = v, w
            back = (step + 1) % (k + 1)
            v, w = queue[b, back, i, 0], queue[b, back, i, 1]
        if p[P_ACT_MUL] != 0.0:
            e1, e2 = stream_pair(keys[b], step, i, STREAM_ACT_MUL, 0)
            v, w = v * (1.0 + p[P_ACT_MUL] * e1), w * (1.0 + p[P_ACT_MUL] * e2)
        if p[P_ACT_ADD] != 0.0:
            e1, e2 = stream_pair(keys[b], step, i, STREAM_ACT_ADD, 0)
            v, w = v + p[P_ACT_ADD] * vmax * e1, w + p[P_ACT_ADD] * wmax * e2
        if _has_failed(p, fail_t, b, i, t):
            v, w = 0.0, 0.0
        applied[b, i, 0], applied[b, i, 1] = saturate(v, vmax), saturate(w, wmax)


@jit_parallel
def _step_kernel(state, active, action, old_team, record):
    """One control period ``dt`` of every env of ``active``: saturate and actuate the commands
    ``action`` (their applied values go to ``state.last_action``), ``substeps`` exact arcs with the
    law for ``s'`` re-evaluated and collisions checked at each, and the new state's record.

    :param state: the simulator's :class:`SimArrays`, updated in place.
    :param old_team: the team rows of the record before the step (its ``s'`` drives the first arc).
    :param record: the :class:`~vs_formation_env.record.RecordArrays` of the next record, filled
        for the envs of ``active`` (the caller copies the others' rows)."""
    # every field as a local before the loop: numba's parfor loses a write made through a named
    # tuple's attribute inside a prange body (record.t[b] = ...), one made through a local keeps it
    pose, s_arr, t_arr, steps, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, queue, applied = state
    robot, team, collided = record.robot, record.team, record.collided
    out_pose, out_action, out_t, out_steps = record.pose, record.action, record.t, record.steps
    B, n = pose.shape[0], pose.shape[1]
    for b in prange(B):
        if not active[b]:  # held still: its state is untouched and its record rows are copied by the caller
            continue
        p = params[b]
        nsub = int(p[P_SUBSTEPS])
        h = p[P_DT] / nsub
        t0, step = t_arr[b], steps[b] + 1
        for i in range(n):
            v = saturate(action[b, i, 0], p[P_VMAX])
            w = saturate(action[b, i, 1], p[P_WMAX])
            applied[b, i, 0] = v
            applied[b, i, 1] = w
            collided[b, i] = False
        if p[P_DELAY] != 0.0 or p[P_ACT_MUL] != 0.0 or p[P_ACT_ADD] != 0.0 or p[P_FAILURES] != 0.0:
            _actuate(b, t0, steps[b], p, fail_t, keys, queue, applied)
        sdot = old_team[b, T_SDOT]
        for sub in range(nsub):
            for i in range(n):
                x, y, th = arc_step(pose[b, i, X], pose[b, i, Y], pose[b, i, TH], applied[b, i, 0], applied[b, i, 1], h)
                pose[b, i, X], pose[b, i, Y], pose[b, i, TH] = x, y, th
            s_new = s_arr[b] + sdot * h
            if s_new >= p[P_S_END] - S_END_TOL * p[P_S_END]:  # absorb the round-off of summing h
                s_new = p[P_S_END]
            s_arr[b] = max(s_new, 0.0)
            # the state after each substep: s' drives the next arc, collisions are checked at every one
            t_sub = t0 + p[P_DT] if sub == nsub - 1 else t0 + (sub + 1) * h
            _evaluate_env(
                b, t_sub, step, pose, s_arr, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, robot, team
            )
            sdot = team[b, T_SDOT]
            for i in range(n):
                collided[b, i] = collided[b, i] or robot[b, i, R_COLLIDED] != 0.0
        t_arr[b] += p[P_DT]
        steps[b] += 1
        out_t[b], out_steps[b] = t_arr[b], steps[b]
        for i in range(n):
            for c in range(3):
                out_pose[b, i, c] = pose[b, i, c]
            out_action[b, i, 0], out_action[b, i, 1] = applied[b, i, 0], applied[b, i, 1]


@jit
def _desired_start(tab, nseg, offsets, out):
    """Place-holder poses at ``s = 0`` for one env (the robots' default start)."""
    x0, y0, xs, ys, xss, yss, xsss, ysss = path_eval(tab, nseg, 0.0)
    th0, th0_s, th0_ss = centre_frame(xs, ys, xss, yss, xsss, ysss)
    for i in range(offsets.shape[0]):
        xd, yd, thd, vd, wd = place_holder(
            x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss, offsets[i, 0], offsets[i, 1], 1.0
        )
        out[i, 0], out[i, 1], out[i, 2] = xd, yd, thd


@jit_parallel
def _start_kernel(ids, rng, noise, tab, nseg, offsets, init_noise, poses, pose, keys):
    """Start the envs ``ids``: each one's noise key, one 64-bit draw of its noise generator
    (``noise[q]``, :mod:`.streams`), and its robots on their place-holders at ``s = 0`` plus the
    scenario's initial noise ``init_noise[q] = (position, heading)`` (standard deviations), drawn
    from the env's generator ``rng[q]`` as ``rng.normal(0, 1, (N, 2))`` and then
    ``rng.normal(0, 1, N)``, or at ``poses[q]`` when ``poses`` has a row per env (the draws are
    made all the same); headings wrapped into ``[-pi, pi)``."""
    n_robots = offsets.shape[1]
    for q in prange(ids.shape[0]):
        b = ids[q]
        keys[b] = next_uint64(noise[q])
        start = pose[b]
        _desired_start(tab[b], nseg[b], offsets[b], start)
        for i in range(n_robots):
            for c in range(2):
                start[i, c] += (0.0 + 1.0 * standard_normal(rng[q])) * init_noise[q, 0]
        for i in range(n_robots):
            start[i, 2] += (0.0 + 1.0 * standard_normal(rng[q])) * init_noise[q, 1]
        if poses.shape[0] == ids.shape[0]:
            start[:, :] = poses[q]
        for i in range(n_robots):
            start[i, 2] = wrap_angle(start[i, 2])


@jit_parallel
def _field_kernel(ids, rng, level_index, level, lo, hi, tab, nseg, obst, motion, nobst, seeds, s_end, moving):
    """A random field for each env of ``ids`` (:mod:`.fields`), written into the simulator's arrays:
    its seed ``seeds[q]`` drawn in ``[lo, hi)`` from the env's generator ``rng[q]``
    (``rng.integers(lo, hi)``), the field from ``default_rng([seed, level_index])``; its path's
    end into ``s_end[q]`` and whether an obstacle moves into ``moving[q]``."""
    n_moves, n_obstacles = int(level[0]), int(level[1])
    for q in prange(ids.shape[0]):
        b = ids[q]
        seeds[q] = streams.integers(rng[q], lo, hi)
        field_rng = np.empty(N_WORDS, dtype=np.uint64)
        seed_pair(seeds[q], level_index, field_rng)
        kinds = np.empty(n_moves + 1, dtype=np.int64)
        sizes, angles = np.empty(n_moves + 1), np.empty(n_moves + 1)
        rows = np.zeros((n_obstacles, N_FIELD_COLS))
        s_end[q], kept = draw_field(field_rng, level, kinds, sizes, angles, tab[b], rows)
        nseg[b], nobst[b] = n_moves + 1, kept
        obst[b, :, :] = 0.0
        motion[b, :, :] = 0.0
        moves = False
        for k in range(kept):
            row = rows[k]
            ob = obst[b, k]
            ob[O_X], ob[O_Y], ob[O_R], ob[O_BIG_R] = row[F_X], row[F_Y], row[F_R], row[F_BIG_R]
            omega = swing_omega(row[F_AX], row[F_AY], row[F_PERIOD])
            m = motion[b, k]
            m[M_X], m[M_Y], m[M_AX], m[M_AY], m[M_OMEGA], m[M_PHASE] = (
                row[F_X],
                row[F_Y],
                row[F_AX],
                row[F_AY],
                omega,
                row[F_PHASE],
            )
            moves = moves or omega != 0.0
        moving[q] = moves


def scenario_params(sc: Scenario) -> np.ndarray:
    """The per-env parameter vector of the kernels for scenario ``sc``."""
    p = np.zeros(N_PARAMS)
    p[P_DT], p[P_SUBSTEPS] = sc.dt, sc.substeps
    p[P_VMAX], p[P_WMAX] = sc.v_max, sc.w_max
    p[P_LAW], p[P_ALPHA], p[P_K] = LAW_CODES[sc.path_law], sc.alpha, sc.k
    p[P_NORMALISED] = 1.0 if sc.law_form == "normalised" else 0.0
    p[P_INFLATE] = sc.body_radius if sc.collision_model == "body" else 0.0
    p[P_BODY], p[P_ROBOT_R], p[P_ROBOT_BIG_R] = sc.body_radius, sc.robot_r, sc.robot_R
    p[P_S_END] = sc.path.s_end
    p[P_MOVING] = 1.0 if any(o.moving for o in sc.obstacles) else 0.0
    p[P_DELAY] = sc.actuation_delay
    p[P_ACT_MUL], p[P_ACT_ADD] = sc.actuation_noise_mul, sc.actuation_noise_add
    p[P_SENSE_RANGE] = np.inf if sc.sensing_range is None else sc.sensing_range
    p[P_SENSE_NOISE] = sc.sensing_noise
    sensing = sc.sensing_range is not None or sc.sensing_noise > 0.0
    p[P_C1_SENSED] = 1.0 if sensing and sc.c1_sensing == "sensed" else 0.0
    p[P_FAILURES] = 1.0 if sc.failures else 0.0
    return p


#: From this batch size on, a step writes into the arrays of the record before last when nobody
#: holds them (below it, fresh arrays cost less than the check).
RECYCLE_MIN_BATCH = 64


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (which stays writable)."""
    view = a.view()
    view.setflags(write=False)
    return view


def _holders(rec: StepRecord) -> tuple:
    """Reference counts of a record and of its arrays (compared with a calibrated probe's)."""
    return (sys.getrefcount(rec),) + tuple(sys.getrefcount(a) for a in rec.arrays())


ScenarioSource = Scenario | Sequence[Scenario] | Callable[[np.random.Generator], Scenario]


class SimArrays(NamedTuple):
    """The simulator's batched arrays, as one bundle for the kernels: the state the step updates in
    place (``pose``, ``s``, ``t``, ``steps``, the delay ``queue``, the applied ``last_action``) and
    the per-env tables every kernel reads. :meth:`FormationSim.arrays` hands out one, the same
    object until a reset replaces an array (a scenario with more path segments, obstacles or delay
    than the tables hold)."""

    pose: np.ndarray  #: (B, N, 3) robot poses ``X, Y, TH``
    s: np.ndarray  #: (B,) the path parameter s
    t: np.ndarray  #: (B,) time, s
    steps: np.ndarray  #: (B,) int64 control steps since the reset
    tab: np.ndarray  #: (B, S_max, ROW) path segment table (``paths.py``)
    nseg: np.ndarray  #: (B,) int64 path segments in use
    offsets: np.ndarray  #: (B, N, 2) formation offsets (eq. 3)
    obst: np.ndarray  #: (B, M_max, N_OBSTACLE_COLS) obstacles at t, columns ``O_*``
    nobst: np.ndarray  #: (B,) int64 obstacles in use
    motion: np.ndarray  #: (B, M_max, N_MOTION_COLS) obstacle motion, columns ``M_*``
    fail_t: np.ndarray  #: (B, N) failure time of each robot, s (inf: never)
    keys: np.ndarray  #: (B,) uint64 noise keys
    params: np.ndarray  #: (B, N_PARAMS) per-env numbers, columns ``P_*``
    queue: np.ndarray  #: (B, delay + 1, N, 2) the delayed commands
    last_action: np.ndarray  #: (B, N, 2) the applied (saturated, actuated) commands of the last step


@dataclass(frozen=True, eq=False)
class EnvState:
    """Everything that decides how one env goes on from a step: its scenario, the robots' poses,
    the path parameter ``s``, the clock, the last and the queued (delayed) commands, the noise key,
    and the record of the step (which the next step reads). :meth:`FormationSim.state` takes one
    (copies); :meth:`FormationSim.restore` starts an env there, and it then goes on bit for bit as
    the env it was taken from (under the same actions)."""

    scenario: Scenario
    pose: np.ndarray  # (N, 3)
    s: float
    t: float
    steps: int
    last_action: np.ndarray  # (N, 2)
    queue: np.ndarray  # (actuation_delay + 1, N, 2)
    key: int
    robot: np.ndarray  # (N, N_ROBOT_COLS), the record's rows
    team: np.ndarray  # (N_TEAM_COLS,)
    collided: np.ndarray  # (N,)
    action: np.ndarray  # (N, 2), the applied action of the step
    obstacles: np.ndarray  # (M, N_OBSTACLE_COLS), the obstacle table at t (moving obstacles move)


#: ``EnvState`` arrays: name -> (shape from (N, M, delay), may hold inf (a record's "nothing to be
#: clear of", a huge Gamma), dtype kind). Nothing may hold NaN.
_STATE_ARRAYS = {
    "pose": (lambda n, m, d: (n, 3), False, "f"),
    "last_action": (lambda n, m, d: (n, 2), False, "f"),
    "queue": (lambda n, m, d: (d + 1, n, 2), False, "f"),
    "robot": (lambda n, m, d: (n, N_ROBOT_COLS), True, "f"),
    "team": (lambda n, m, d: (N_TEAM_COLS,), True, "f"),
    "collided": (lambda n, m, d: (n,), False, "b"),
    "action": (lambda n, m, d: (n, 2), False, "f"),
    "obstacles": (lambda n, m, d: (m, N_OBSTACLE_COLS), False, "f"),
}


def check_state(x, n_robots: int) -> None:
    """A ValueError naming the first field of ``x`` that is not an :class:`EnvState` of ``n_robots``
    robots as :meth:`FormationSim.state` makes one: types, shapes, finite numbers (a record's
    columns may be inf, never NaN), ``s, t >= 0``, ``steps >= 0``, a 64-bit key."""
    if not isinstance(x, EnvState):
        raise ValueError(f"a state must be an EnvState (FormationSim.state), got {type(x).__name__}")
    if not isinstance(x.scenario, Scenario):
        raise ValueError(f"state.scenario must be a Scenario, got {type(x.scenario).__name__}")
    if x.scenario.n_robots != n_robots:
        raise ValueError(f"a state of {x.scenario.n_robots} robots cannot start an env of {n_robots}")
    for name in ("s", "t"):
        v = getattr(x, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 0.0 <= v < math.inf:
            raise ValueError(f"state.{name} must be a finite number >= 0, got {v!r}")
    for name, high in (("steps", 2**62), ("key", 2**64 - 1)):
        v = getattr(x, name)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= high:
            raise ValueError(f"state.{name} must be an integer in [0, {high}], got {v!r}")
    n, m, d = n_robots, len(x.scenario.obstacles), x.scenario.actuation_delay
    for name, (shape_of, inf_ok, kind) in _STATE_ARRAYS.items():
        v, shape = getattr(x, name), shape_of(n, m, d)
        if not isinstance(v, np.ndarray) or v.shape != shape or v.dtype.kind != kind:
            got = f"{v.dtype} {v.shape}" if isinstance(v, np.ndarray) else type(v).__name__
            what = "bool" if kind == "b" else "float"
            raise ValueError(f"state.{name} must be a {what} array of shape {shape}, got {got}")
        if kind == "f" and (np.isnan(v).any() if inf_ok else not np.isfinite(v).all()):
            raise ValueError(f"state.{name} must hold {'no NaN' if inf_ok else 'finite numbers'}")


def check_actions(actions, n_envs: int, n_robots: int) -> np.ndarray:
    """``actions`` as a finite float64 ``(B, N, 2)`` array, or a ValueError that says what is wrong
    (the simulator's physical actions, and the env actions a core turns into them)."""
    B, N = n_envs, n_robots
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"actions must be a (B, N, 2) = {(B, N, 2)} array of numbers") from None
    if a.shape != (B, N, 2):
        raise ValueError(f"actions must have shape (B, N, 2) = {(B, N, 2)}, got {a.shape}")
    if not all_finite(a):
        raise ValueError("actions must be finite (found NaN or inf); nothing was stepped")
    return a


class ScenarioList(Sequence):
    """The Scenario of each env of a :class:`FormationSim` (``sim.scenarios[b]``).

    After a reset drawn in compiled code (a :class:`.RandomFieldSampler`), an env holds only its
    field's seed; its Scenario is built from the seed when first asked for, and is the one
    :meth:`.RandomFieldSampler.scenario` builds."""

    def __init__(self, first: Scenario, n_envs: int, source):
        self._items = [first] * n_envs
        self._seeds = np.full(n_envs, -1, dtype=np.int64)  # >= 0: not built yet
        self._source = source

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, b):
        if isinstance(b, slice):
            return [self[k] for k in range(*b.indices(len(self)))]
        b = range(len(self))[b]  # an index error as a list gives it
        if self._seeds[b] >= 0:
            self._items[b] = self._source.scenario(int(self._seeds[b]))
            self._seeds[b] = -1
        return self._items[b]

    def put(self, idx: np.ndarray, scs: Sequence[Scenario]) -> None:
        for b, sc in zip(idx.tolist(), scs, strict=True):
            self._items[b] = sc
        self._seeds[idx] = -1

    def pending(self, idx: np.ndarray, seeds: np.ndarray) -> None:
        """The envs ``idx`` now hold the fields of ``seeds`` (built when asked for)."""
        self._seeds[idx] = seeds


class FormationSim:
    """B formation tasks of N unicycle robots each, stepped together.

    :param scenarios: a :class:`Scenario` (every env), a sequence of B
        scenarios, or a callable ``rng -> Scenario`` drawn anew at each reset of
        an env from that env's generator (random obstacle fields). All must
        have the same number of robots.
    :param n_envs: B; required with a single scenario or a callable.

    After :meth:`reset`, :attr:`record` holds the current :class:`StepRecord`.
    The state arrays (:attr:`pose`, :attr:`s`, :attr:`t`, :attr:`steps`, :attr:`epochs`,
    :attr:`last_action`, :attr:`params`) are the simulator's own: read them, and change them only
    through its methods (the kernels keep references to them between steps, see
    :meth:`arrays`).
    Seeding: ``reset(seed=k)`` gives env ``b`` the generator
    ``np.random.default_rng(k + b)``, ``reset(seed=[k0, k1, ...])`` one seed per
    env; without a seed the generators go on.
    """

    def __init__(self, scenarios: ScenarioSource, n_envs: int | None = None):
        if isinstance(scenarios, Scenario) or callable(scenarios):
            if n_envs is None:
                n_envs = 1
            self._source = scenarios
        else:
            scenarios = list(scenarios)
            if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
                raise ValueError("scenarios must be a Scenario, a non-empty list of Scenarios, or a callable")
            if n_envs is not None and n_envs != len(scenarios):
                raise ValueError(f"n_envs = {n_envs} but {len(scenarios)} scenarios were given")
            n_envs = len(scenarios)
            counts = sorted({s.n_robots for s in scenarios})
            if len(counts) > 1:
                raise ValueError(f"all scenarios of a batch must have the same number of robots, got {counts}")
            self._source = scenarios
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        self.n_envs = int(n_envs)
        first = self._draw(0, np.random.default_rng(0)) if callable(self._source) else self._scenario_for(0)
        self.n_robots = first.n_robots
        B, N = self.n_envs, self.n_robots
        self.scenarios = ScenarioList(first, B, self._source)
        # each env's generator and noise generator, as PCG64 states (streams): default_rng(b) and
        # default_rng([b, NOISE_STREAM]) until a seeded reset
        self._rng = streams.seed_states(np.arange(B))
        self._noise = streams.seed_states(np.arange(B), NOISE_STREAM)
        self._tab = np.zeros((B, max(first.path.n_segments, 1), ROW))
        self._nseg = np.ones(B, dtype=np.int64)
        self._obst = np.zeros((B, max(len(first.obstacles), 1), N_OBSTACLE_COLS))
        self._nobst = np.zeros(B, dtype=np.int64)
        self._motion = np.zeros((B, self._obst.shape[1], N_MOTION_COLS))
        self._fail_t = np.full((B, N), np.inf)
        self._time_limit = np.zeros(B)  # each env's Scenario.episode_time_limit and settle_time, s
        self._settle = np.zeros(B)
        self._queue = np.zeros((B, first.actuation_delay + 1, N, 2))  # the delayed commands
        self._keys = np.zeros(B, dtype=np.uint64)  # each env's noise key (drawn at reset)
        self._obstacle_views = self._key_view = None  # read-only views, made on first use
        self._offsets = np.zeros((B, N, 2))
        self.params = np.zeros((B, N_PARAMS))
        self.pose = np.zeros((B, N, 3))
        self.s = np.zeros(B)
        self.t = np.zeros(B)
        self.steps = np.zeros(B, dtype=np.int64)
        self.epochs = np.zeros(B, dtype=np.int64)  # resets of each env so far
        self.last_action = np.zeros((B, N, 2))
        self.record: StepRecord | None = None
        self._spare: StepRecord | None = None
        # the step mask when no env is held; writable, so the kernel has one signature for every mask
        self._everyone = np.ones(B, dtype=np.bool_)
        # the kernels bound to their argument types, which this simulator's arrays fix (_jit.Bound)
        self._step_calls, self._evaluate_calls = bound_pair(_step_kernel), bound_pair(_evaluate_kernel)
        self._remember_arrays()
        probe = StepRecord(*self._fresh_buffers())  # held by one local name, as in _buffers
        self._unheld = _holders(probe)  # reference counts of a record nobody else holds

    # -- scenarios ------------------------------------------------------------------------
    def _scenario_for(self, b: int) -> Scenario:
        src = self._source
        return src if isinstance(src, Scenario) else src[b]

    def _draw(self, b: int, rng) -> Scenario:
        sc = self._source(rng)
        if not isinstance(sc, Scenario):
            raise TypeError(f"the scenario callable must return a Scenario, got {type(sc).__name__}")
        return sc

    def _load(self, b: int, sc: Scenario) -> None:
        self._load_many(np.array([b], dtype=np.int64), [sc])

    def _grow(self, nseg: int, nobs: int, delay: int) -> None:
        """Room in the per-env tables for ``nseg`` path segments, ``nobs`` obstacles and an
        actuation delay of ``delay`` steps."""
        if nseg > self._tab.shape[1]:
            self._tab = np.concatenate([self._tab, np.zeros((self.n_envs, nseg - self._tab.shape[1], ROW))], 1)
        if nobs > self._obst.shape[1]:
            grow = np.zeros((self.n_envs, nobs - self._obst.shape[1], N_OBSTACLE_COLS))
            self._obst = np.concatenate([self._obst, grow], 1)
            grow = np.zeros((self.n_envs, nobs - self._motion.shape[1], N_MOTION_COLS))
            self._motion = np.concatenate([self._motion, grow], 1)
        if delay + 1 > self._queue.shape[1]:
            grow = np.zeros((self.n_envs, delay + 1 - self._queue.shape[1], self.n_robots, 2))
            self._queue = np.concatenate([self._queue, grow], 1)
        self._remember_arrays()  # the arrays above may be new

    def _load_many(self, idx: np.ndarray, scs: Sequence[Scenario]) -> None:
        """Scenario ``scs[q]`` into env ``idx[q]``'s arrays; the envs of one Scenario object together."""
        groups: dict[int, list[int]] = {}
        for q, sc in enumerate(scs):
            if sc.n_robots != self.n_robots:
                raise ValueError(f"scenario {sc.name!r} has {sc.n_robots} robots; this simulator has {self.n_robots}")
            groups.setdefault(id(sc), []).append(q)
        for qs in groups.values():
            sc, envs = scs[qs[0]], idx[qs]
            nseg, nobs = sc.path.n_segments, len(sc.obstacles)
            self._grow(nseg, nobs, sc.actuation_delay)
            self._tab[envs, :nseg] = sc.path.table
            self._nseg[envs] = nseg
            self._obst[envs] = 0.0
            if nobs:
                self._obst[envs, :nobs, : O_BIG_R + 1] = [(o.x, o.y, o.r, o.R) for o in sc.obstacles]
            self._motion[envs] = 0.0
            if nobs:
                self._motion[envs, :nobs] = [o.motion_row() for o in sc.obstacles]
            self._nobst[envs] = nobs
            self._fail_t[envs] = np.inf
            for robot, time in sc.failures:
                self._fail_t[envs, robot] = time
            self._offsets[envs] = sc.offsets
            self.params[envs] = scenario_params(sc)
            self._time_limit[envs], self._settle[envs] = sc.episode_time_limit, sc.settle_time
        self.scenarios.put(idx, scs)

    def _load_fields(self, idx: np.ndarray, rng: np.ndarray, draws) -> None:
        """A new random field for each env ``idx[q]``, drawn in compiled code from its generator
        state ``rng[q]`` (advanced), straight into the arrays (:meth:`.RandomFieldSampler.compiled_fields`)."""
        tpl = draws.template
        n_moves, n_obstacles = int(draws.level[0]), int(draws.level[1])
        self._grow(n_moves + 1, n_obstacles, tpl.actuation_delay)
        seeds, s_end, moving = np.empty(len(idx), dtype=np.int64), np.empty(len(idx)), np.empty(len(idx), np.bool_)
        pick(_field_kernel, len(idx))(
            idx, rng, draws.level_index, draws.level, draws.lo, draws.hi,
            self._tab, self._nseg, self._obst, self._motion, self._nobst, seeds, s_end, moving,
        )  # fmt: skip
        self._fail_t[idx] = np.inf
        for robot, time in tpl.failures:
            self._fail_t[idx, robot] = time
        self._offsets[idx] = tpl.offsets
        self.params[idx] = scenario_params(tpl)
        self.params[idx, P_S_END] = s_end
        self.params[idx, P_MOVING] = moving
        self._time_limit[idx] = default_time_limit(s_end, tpl.settle_time) if tpl.time_limit is None else tpl.time_limit
        self._settle[idx] = tpl.settle_time
        self.scenarios.pending(idx, seeds)

    # -- the loop -------------------------------------------------------------------------
    def reset(self, seed: int | None = None, env_ids: Sequence[int] | None = None, poses=None) -> StepRecord:
        """Start the given envs (default: all) afresh at ``s = 0``.

        Robots start on their place-holders plus the scenario's initial noise,
        or at ``poses`` (``(len(env_ids), N, 3)`` of ``(x, y, theta)``) when given.
        With a callable scenario source a new scenario is drawn per env.
        Nothing changes when an argument is invalid or a draw fails.
        """
        ids = self._check_ids(env_ids)
        seeds = self._check_seeds(seed, ids)
        poses = self._check_poses(poses, len(ids))
        idx = np.asarray(ids, dtype=np.int64)
        rng, noise = self._streams(idx, seeds)  # copies: nothing changes before every draw is made
        draws = self._compiled_fields()
        if draws is None:  # each env's Scenario, drawn in Python by the source
            scs = self._draw_all(ids, rng)
            self._load_many(idx, scs)
            init_noise = np.array([(sc.init_pos_noise, sc.init_heading_noise) for sc in scs]).reshape(-1, 2)
        else:  # every env's field drawn at once, in compiled code
            self._load_fields(idx, rng, draws)
            init_noise = np.empty((len(idx), 2))
            init_noise[:] = draws.template.init_pos_noise, draws.template.init_heading_noise
        pick(_start_kernel, len(idx))(
            idx, rng, noise, self._tab, self._nseg, self._offsets, init_noise,
            np.zeros((0, self.n_robots, 3)) if poses is None else poses, self.pose, self._keys,
        )  # fmt: skip
        self._rng[idx], self._noise[idx] = rng, noise
        self.s[idx], self.t[idx], self.steps[idx] = 0.0, 0.0, 0
        self.epochs[idx] += 1
        self.last_action[idx] = 0.0
        self._queue[idx] = 0.0
        return self._evaluate(ids)

    def _compiled_fields(self):
        """The source's :class:`.FieldDraws` when it draws its fields in compiled code (a
        :class:`.RandomFieldSampler`: ``compiled_fields()``), else None."""
        compiled = getattr(self._source, "compiled_fields", None)
        return compiled() if callable(compiled) else None

    def _streams(self, idx: np.ndarray, seeds: list[int] | None) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the generator and noise-generator states of the envs ``idx``: their own, or
        those of ``default_rng(seed)`` and ``default_rng([seed, NOISE_STREAM])`` for ``seeds``."""
        if seeds is None:
            return self._rng[idx], self._noise[idx]
        small = np.array([s < 2**63 for s in seeds], dtype=bool)
        arr = np.array([s if ok else 0 for s, ok in zip(seeds, small, strict=True)], dtype=np.int64)
        rng, noise = streams.seed_states(arr), streams.seed_states(arr, NOISE_STREAM)
        for q in np.flatnonzero(~small):  # seeds of 2^63 and more: NumPy seeds them (rare)
            streams.from_generator(np.random.default_rng(seeds[q]), rng[q])
            streams.from_generator(np.random.default_rng([seeds[q], NOISE_STREAM]), noise[q])
        return rng, noise

    def state(self, b: int) -> EnvState:
        """Env ``b``'s :class:`EnvState` now (copies: stepping on never changes it)."""
        b = self._check_ids([b])[0]
        if self.record is None:
            raise RuntimeError("call reset() before state()")
        rec, delay, m = self.record, self.scenarios[b].actuation_delay, int(self._nobst[b])
        return EnvState(
            self.scenarios[b],
            self.pose[b].copy(),
            float(self.s[b]),
            float(self.t[b]),
            int(self.steps[b]),
            self.last_action[b].copy(),
            self._queue[b, : delay + 1].copy(),
            int(self._keys[b]),
            rec.robot[b].copy(),
            rec.team[b].copy(),
            rec.collided[b].copy(),
            rec.action[b].copy(),
            self._obst[b, :m].copy(),
        )

    def restore(self, states: Sequence[EnvState], env_ids: Sequence[int] | None = None) -> StepRecord:
        """Start the envs ``env_ids`` (default: all) at ``states`` (one each, from :meth:`state` of
        this or another simulator with as many robots). Like a reset, it starts a new episode
        (policies forget these envs); unlike one, the clock, ``s`` and the record are the state's.
        Nothing changes when an argument is invalid."""
        if self.record is None:
            raise RuntimeError("call reset() before restore()")
        ids = self._check_ids(env_ids)
        if not isinstance(states, (list, tuple)) or len(states) != len(ids):
            raise ValueError(f"states must be a list of {len(ids)} EnvState (FormationSim.state), one per env")
        for x in states:  # every state is checked before anything changes
            check_state(x, self.n_robots)
        rec = self.record
        robot, team, collided = rec.robot.copy(), rec.team.copy(), rec.collided.copy()
        action = rec.action.copy()
        for b, x in zip(ids, states, strict=True):
            self._load(b, x.scenario)
            self.pose[b], self.s[b], self.t[b], self.steps[b] = x.pose, x.s, x.t, x.steps
            self.last_action[b] = x.last_action
            self._queue[b] = 0.0
            self._queue[b, : x.queue.shape[0]] = x.queue
            self._keys[b] = np.uint64(x.key)
            self._obst[b, : x.obstacles.shape[0]] = x.obstacles
            self.epochs[b] += 1
            robot[b], team[b], collided[b], action[b] = x.robot, x.team, x.collided, x.action
        self.record = StepRecord(robot, team, collided, self.pose.copy(), action, self.t.copy(), self.steps.copy())
        return self.record

    def _check_poses(self, poses, count: int):
        if poses is None:
            return None
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (count, self.n_robots, 3) or not np.all(np.isfinite(poses)):
            raise ValueError(
                f"poses must be a finite array of shape {(count, self.n_robots, 3)}, got shape {poses.shape}"
            )
        return poses

    def _draw_all(self, ids: list[int], rng: np.ndarray) -> list[Scenario]:
        """The scenario of each env to reset, drawn (by a callable source) from the env's generator
        state ``rng[q]``, which the draw advances; before any of the simulator's state changes
        (:meth:`_load_many` checks every one's robots before it writes)."""
        drawn = []
        for q, b in enumerate(ids):
            if callable(self._source):
                gen = streams.to_generator(rng[q])
                sc = self._draw(b, gen)
                streams.from_generator(gen, rng[q])
            else:
                sc = self._scenario_for(b)
            drawn.append(sc)
        return drawn

    def _evaluate(self, ids: list[int]) -> StepRecord:
        """A new record in which the envs ``ids`` are evaluated afresh and the others kept."""
        if self.record is None:
            rec = np.zeros((self.n_envs, self.n_robots, N_ROBOT_COLS))
            team = np.zeros((self.n_envs, N_TEAM_COLS))
            collided = np.zeros((self.n_envs, self.n_robots), dtype=bool)
        else:
            rec, team, collided = self.record.robot.copy(), self.record.team.copy(), self.record.collided.copy()
        idx = np.asarray(ids, dtype=np.int64)
        out = RecordArrays(
            rec, team, collided, self.pose.copy(), self.last_action.copy(), self.t.copy(), self.steps.copy()
        )
        pick_bound(self._evaluate_calls, len(idx))(idx, self._arrays, out)
        collided[idx] = rec[idx, :, R_COLLIDED] != 0.0
        self.record = StepRecord(*out)
        return self.record

    def step(self, actions, active=None, *, checked: bool = False) -> StepRecord:
        """Advance every env by one control period ``dt`` under ``actions``.

        :param actions: ``(B, N, 2)`` array of ``(v, w)`` in m/s and rad/s; finite
            values beyond the limits are clipped to ``[-v_max, v_max]`` and
            ``[-w_max, w_max]``. A NaN/inf or a wrong shape raises ValueError and
            changes nothing.
        :param active: optional ``(B,)`` bool mask: envs where it is False are not
            stepped (their state, clock and record stay as they are, bit for bit; their
            actions are ignored). Default: every env.
        :param checked: as in :meth:`step_inputs`.
        """
        mask, a, old_team, out = self.step_inputs(actions, active, checked=checked)
        previous = self.record
        pick_bound(self._step_calls, self.n_envs)(self._arrays, mask, a, old_team, out)
        if mask is not self._everyone and not mask.all():
            still = ~mask
            for new, old in zip(out, previous.arrays(), strict=True):
                new[still] = old[still]
        return self.commit(out)

    def step_inputs(self, actions, active=None, *, checked: bool = False) -> tuple:
        """What the step kernel takes after :meth:`arrays`: ``(mask, actions, the record's team
        rows, the RecordArrays of the next record)``, for :meth:`step` under ``actions`` and
        ``active`` (validated as there), and for a caller that runs the kernel inside a compiled
        call of its own (``FormationCore.act_observe``) and then :meth:`commit` s the record.

        :param checked: the caller has made ``actions`` a finite float64 array of shape
            ``(B, N, 2)`` itself (a face that checks its own action format first), so it is not
            checked again."""
        if self.record is None:
            raise RuntimeError("call reset() before step()")
        a = actions if checked else check_actions(actions, self.n_envs, self.n_robots)
        mask = self._everyone
        if active is not None:
            mask = np.asarray(active)
            if mask.shape != (self.n_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"active must be a bool array of shape ({self.n_envs},), got {mask.dtype} {mask.shape}"
                )
            mask = np.ascontiguousarray(mask)  # the bound kernel's layout
        return mask, np.ascontiguousarray(a), self.record.team, self._buffers()

    def arrays(self) -> SimArrays:
        """The arrays the kernels read and the step updates in place, as one :class:`SimArrays`.
        The same object from one reset to the next (a reset may replace the tables, for a scenario
        with more path segments, obstacles or delay than they hold), so a caller may keep what it
        builds on it for as long as it gets the same object back."""
        return self._arrays

    def _remember_arrays(self) -> None:
        self._arrays = SimArrays(
            self.pose,
            self.s,
            self.t,
            self.steps,
            self._tab,
            self._nseg,
            self._offsets,
            self._obst,
            self._nobst,
            self._motion,
            self._fail_t,
            self._keys,
            self.params,
            self._queue,
            self.last_action,
        )

    def commit(self, out: RecordArrays) -> StepRecord:
        """Make the arrays ``out`` (from :meth:`step_inputs`, filled by the step kernel) the record."""
        self.record = StepRecord(*out)
        return self.record

    def _buffers(self):
        """Arrays for the next record: the spare record's, if nobody else holds it or its arrays.

        Fresh multi-megabyte arrays each step cost page faults at large B, so the
        record before the current one is recycled -- but only when no reference
        to it (or to any of its arrays) is left outside the simulator.
        """
        spare, self._spare = self._spare, self.record
        if self.n_envs < RECYCLE_MIN_BATCH:  # small arrays: allocating is cheaper than checking
            return self._fresh_buffers()
        if spare is not None and _holders(spare) == self._unheld:
            arrays = spare.arrays()
            for arr in arrays:
                arr.setflags(write=True)
            return arrays
        return self._fresh_buffers()

    def _fresh_buffers(self) -> tuple:
        return StepRecord.empty(self.n_envs, self.n_robots)

    @staticmethod
    def _check_seeds(seed, ids: list[int]) -> list[int] | None:
        """Per-env seeds: ``k`` gives ``k + b`` to env ``b``; a sequence gives one to each reset env."""

        def ok(s):
            return not isinstance(s, bool) and isinstance(s, (int, np.integer)) and s >= 0

        if seed is None:
            return None
        if ok(seed):
            return [int(seed) + b for b in ids]
        if isinstance(seed, (list, tuple, np.ndarray)) and len(seed) == len(ids) and all(ok(s) for s in seed):
            return [int(s) for s in seed]
        raise ValueError(
            f"seed must be None, a non-negative integer, or a list of {len(ids)} non-negative integers "
            f"(one per env reset); got {seed!r}"
        )

    def _check_ids(self, env_ids) -> list[int]:
        """``env_ids`` (None: every env) as a list of distinct env indices. Integers only: a float
        or a bool is refused, not rounded to an env."""
        if env_ids is None:
            return list(range(self.n_envs))
        if isinstance(env_ids, np.ndarray):  # an integer array, or a 0-d one
            ok = env_ids.ndim <= 1 and (env_ids.size == 0 or env_ids.dtype.kind in "iu")
            items, shown = env_ids.reshape(-1).tolist(), env_ids.tolist()
        else:  # a sequence of integers, or one integer
            items = list(env_ids) if isinstance(env_ids, (list, tuple, range)) else [env_ids]
            ok = all(isinstance(b, (int, np.integer)) and not isinstance(b, bool) for b in items)
            shown = env_ids
        ids = [int(b) for b in items] if ok else []
        if not ok or any(not 0 <= b < self.n_envs for b in ids) or len(set(ids)) != len(ids):
            raise ValueError(f"env_ids must be distinct integers in [0, {self.n_envs}), got {shown!r}")
        return ids

    # -- read-only views ------------------------------------------------------------------
    def generator(self, b: int) -> np.random.Generator:
        """A NumPy ``Generator`` in env ``b``'s generator state now: what its next reset without a
        seed draws from (a copy: drawing from it changes nothing here)."""
        b = self._check_ids([b])[0]
        return streams.to_generator(self._rng[b])

    @property
    def time_limits(self) -> np.ndarray:
        """``(B,)`` each env's episode time limit (its Scenario's ``episode_time_limit``), s."""
        return _read_only(self._time_limit)

    @property
    def settle_times(self) -> np.ndarray:
        """``(B,)`` each env's ``settle_time``, s."""
        return _read_only(self._settle)

    @property
    def dt(self) -> np.ndarray:
        """Control period of each env, s, ``(B,)``."""
        return self.params[:, P_DT]

    @property
    def s_end(self) -> np.ndarray:
        return self.params[:, P_S_END]

    @property
    def limits(self) -> np.ndarray:
        """``(v_max, w_max)`` of each env, ``(B, 2)``."""
        return self.params[:, P_VMAX : P_WMAX + 1]

    @property
    def offsets(self) -> np.ndarray:
        return self._offsets

    @property
    def obstacle_table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(obstacles, counts)``: ``(B, M_max, 6)`` rows ``O_X, O_Y, O_R, O_BIG_R, O_VX, O_VY`` at
        the current time (zero-padded) and ``(B,)`` how many rows of each env are real. Read-only
        views for kernels."""
        views = self._obstacle_views
        if views is None or views[0].base is not self._obst:  # made once, again if the table grew
            views = self._obstacle_views = (_read_only(self._obst), _read_only(self._nobst))
        return views

    def obstacles(self, b: int) -> np.ndarray:
        """Obstacles of env ``b`` now, as ``(M, 4)`` rows ``(x, y, r, R)``."""
        return self._obst[b, : self._nobst[b], : O_BIG_R + 1].copy()

    @property
    def noise_keys(self) -> np.ndarray:
        """``(B,)`` uint64: each env's key of the sensing and actuation noise, drawn at reset from a
        generator of its own (read-only view)."""
        if self._key_view is None:
            self._key_view = _read_only(self._keys)
        return self._key_view

    @property
    def failure_times(self) -> np.ndarray:
        """``(B, N)`` the time each robot fails, s (inf: never); read-only view."""
        out = self._fail_t.view()
        out.setflags(write=False)
        return out
