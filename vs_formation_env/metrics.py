"""Run metrics, accumulated step by step from the simulator's records (one definition each).

For env ``b`` of a batch, after each control step of length ``dt`` (right
Riemann sums over the post-step records). ``dist_i`` is robot i's distance to
its place-holder, ``|p_i - p_di|``; "far" means ``dist_i > formation_tol``;
"held" means robot i is inside some obstacle's detection region (its Gamma
from the obstacles is positive; other robots do not hold).

========================== =================================================================
``f_obj_integral``         ``sum_k F_obj(t_k) dt``, F_obj of eq. (39), unclipped
``f_obj_max``              ``max_k F_obj(t_k)``
``f_obj_mean``             ``f_obj_integral / duration``
``f_obj_per_progress``     ``f_obj_integral / s_final``: per second of nominal path covered
``rms_formation_error``    RMS over steps and robots of ``dist_i``, m
``formation_error_max``    max over steps and robots of ``dist_i``, m
``time_off_formation``     seconds during which some robot is far
``rms_tracking_error``     RMS over steps and robots of ``sqrt(e_i)``, e_i the robot's F_obj term
``min_clearance``          min over steps and robots of ``d - r`` to any obstacle (the paper's point
                           robot), m
``min_body_clearance``     the same minus the body radius (a real robot's body), m
``min_robot_clearance``    min over steps of robot-to-robot ``d - 2 body_radius``, m
``collisions``             number of collision events (a robot entering collision)
``reached_end``            ``s`` reached the path's end (whatever happened on the way)
``completed``              ``reached_end`` and no collision during the run
``completion_time``        first time ``s`` reached the end, s (``None`` if never)
``trapped_robots``         robots trapped at the end of the run (below)
``trapped_time``           robot-seconds spent trapped during the run
``unconverged_robots``     robots far for the last ``settle_window`` s of the run and not trapped
``control_effort``         ``sum_k sum_i (v_i^2 + w_i^2) dt`` of the applied (saturated) actions
``duration``               simulated time, s
``return``                 the team's episode return: the env's reward summed over steps and robots
``return_<term>``          its terms by name (``tracking``, ``gamma``, ``progress``, ``collision``)
``episode_cost``           the safety cost summed over steps and robots (robot-steps in collision or
                           within the shield clearance)
``trajectory_hash``        a hash of the run's trajectory (:class:`TrajectoryHash`), 32 hex digits:
                           two runs with the same hash went the same way bit for bit
========================== =================================================================

The reward metrics are those of the reward the run was scored with: the env options of a face or a
learned policy, or the default ``EnvOptions`` for the scripted policies (``rollout``); ``None``
when the run was folded in without its reward.

**Trapped.** Robot i is trapped at step k when, over the window of the last
``trap_window`` seconds, it was far at every step, it was held for at least
half of the window, and it made no progress towards its place-holder:
``dist_i(t_k) > dist_i(t_k - trap_window) - trap_progress``. This is the
potential-field deadlock the paper names as its own limit: a robot pinned at an
obstacle while its place-holder moves on or waits. A robot that rests beside a
stopped place-holder outside every detection region is not trapped; when it is
still far at the end it is *unconverged* (for example a pure sideways offset,
which a unicycle cannot close at zero reference speed).

The metrics are numbers (:data:`METRIC_NAMES`); ``trajectory_hash`` (:data:`TRAJECTORY_HASH`) is a
string beside them.

Clearances are ``None`` when there is nothing to be clear of, and any value that is
not finite (an overflow) is ``None`` too, so results files never hold NaN or inf. With the paper's
point-robot model, ``min_clearance`` > 0 can still mean that a 0.175 m body
overlaps an obstacle: ``min_body_clearance`` says so.
"""

from __future__ import annotations

import hashlib
import math
from typing import NamedTuple

import numpy as np
from numba import prange

from ._jit import Bound, bound_pair, jit, jit_parallel, pick_bound
from .record import (
    R_CLEAR_OBS,
    R_CLEAR_OBS_BODY,
    R_CLEAR_ROB_BODY,
    R_E,
    R_FAILED,
    R_GAMMA_OBS,
    R_XD,
    R_YD,
    REWARD_TERMS,
    T_AT_END,
    T_FOBJ,
    T_S,
    StepRecord,
)

METRIC_NAMES = (
    "f_obj_integral",
    "f_obj_max",
    "f_obj_mean",
    "f_obj_per_progress",
    "rms_formation_error",
    "formation_error_max",
    "time_off_formation",
    "rms_tracking_error",
    "min_clearance",
    "min_body_clearance",
    "min_robot_clearance",
    "collisions",
    "reached_end",
    "completed",
    "completion_time",
    "trapped_robots",
    "trapped_time",
    "unconverged_robots",
    "control_effort",
    "duration",
    "return",
    *(f"return_{name}" for name in REWARD_TERMS),
    "episode_cost",
)
#: The key of a run's trajectory hash (:class:`TrajectoryHash`) in :meth:`EpisodeMetrics.summary`.
TRAJECTORY_HASH = "trajectory_hash"

# The fold of TrajectoryHash: two 64-bit lanes, each with its own odd multiplier and rotation, from
# their own starts (the fractional digits of pi).
_LANE_START = (np.uint64(0x243F6A8885A308D3), np.uint64(0x13198A2E03707344))
_MUL_1, _MUL_2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F)
_ROT_1, _ROT_2 = np.uint64(31), np.uint64(27)
_BITS = np.uint64(64)


@jit
def _fold(h, word, mul, rot):
    """One word into one lane: ``rotl((h ^ word) * mul, rot)`` (mod 2^64), a bijection of ``h``."""
    x = (h ^ word) * mul
    return (x << rot) | (x >> (_BITS - rot))


@jit
def _hash_kernel(ids, pose, action, team, lanes, counts):
    """Fold the states of the envs ``ids`` into their ``lanes`` (``(B, 2)`` uint64): ``pose``,
    ``action``, ``team`` are a record's arrays viewed as uint64 (the bits of their float64s)."""
    for q in range(ids.shape[0]):
        b = ids[q]
        h1, h2 = lanes[b, 0], lanes[b, 1]
        for i in range(pose.shape[1]):
            for c in range(5):
                word = pose[b, i, c] if c < 3 else action[b, i, c - 3]
                h1, h2 = _fold(h1, word, _MUL_1, _ROT_1), _fold(h2, word, _MUL_2, _ROT_2)
        word = team[b, T_S]
        lanes[b, 0], lanes[b, 1] = _fold(h1, word, _MUL_1, _ROT_1), _fold(h2, word, _MUL_2, _ROT_2)
        counts[b] += 1


class TrajectoryHash:
    """A hash of each env's trajectory since its reset, to compare two runs without their files.

    The trajectory is the sequence of states (the reset state, then the state after each step),
    each as the bits of its float64 numbers in this order: for each robot ``x, y, theta`` of its pose
    and ``v, w`` of the applied action, then the path parameter ``s``. Each number is folded into
    two 64-bit lanes in compiled code at every step (one call for the batch); each fold is a
    bijection of the lane, so a trajectory that differs from another in one bit of one number
    hashes differently. :meth:`hexdigest` is BLAKE2b (16 bytes) of the two lanes and the number of
    states, as 32 hex digits. The same on every machine where the trajectory is.
    """

    def __init__(self, n_envs: int):
        self.lanes = np.empty((n_envs, 2), dtype=np.uint64)
        self.counts = np.zeros(n_envs, dtype=np.int64)
        self._call = Bound(_hash_kernel)
        self.reset()

    def reset(self, env_ids=None) -> None:
        """Start the given envs (default: all) afresh, with nothing folded in."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        self.lanes[ids] = _LANE_START
        self.counts[ids] = 0

    def update(self, record: StepRecord, env_ids=None) -> None:
        """Fold in the state of ``record`` for the given envs (default: all)."""
        ids = np.arange(self.counts.size) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        u64 = np.uint64
        self._call(ids, record.pose.view(u64), record.action.view(u64), record.team.view(u64), self.lanes, self.counts)

    def hexdigest(self, b: int) -> str:
        """Env ``b``'s hash: 32 hex digits."""
        data = self.lanes[b].astype("<u8").tobytes() + self.counts[b : b + 1].astype("<i8").tobytes()
        return hashlib.blake2b(data, digest_size=16).hexdigest()


# ---- the per-step fold, compiled --------------------------------------------------------------
@jit
def _numpy_sum(a):
    """``a.sum()`` of a 1-D float64 array, bit for bit as NumPy adds one (its pairwise summation: in
    order below 8 numbers, else 8 interleaved partial sums per block of at most 128, halves above),
    so that a mean over robots is the number NumPy gave for it."""
    n = a.shape[0]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    if n > 128:
        half = n // 2
        half -= half % 8
        return _numpy_sum(a[:half]) + _numpy_sum(a[half:])
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@jit
def _max(a, b):
    """``np.maximum(a, b)``: NaN if either is."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@jit
def _min(a, b):
    """``np.minimum(a, b)``: NaN if either is."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


class MetricArrays(NamedTuple):
    """What :class:`EpisodeMetrics` accumulates per env (``(B,)``, or ``(B, N)`` per robot), one
    bundle for :func:`_update_kernel`: sums over the steps (``f_int`` the integral of F_obj, eq. 39;
    ``form2`` / ``track2`` the robot-mean squared formation and tracking errors; ``effort``; ``time``,
    ``count``, ``off``), running extremes (``f_max``, ``form_max``, the three clearances), the path
    parameter now (``s_now``), the collision counts and flags, the far-from-place-holder clocks,
    the completion time, the reward's term sums and cost, and the trapped test's rings and state."""

    f_int: np.ndarray
    form2: np.ndarray
    track2: np.ndarray
    effort: np.ndarray
    time: np.ndarray
    count: np.ndarray
    off: np.ndarray
    f_max: np.ndarray
    form_max: np.ndarray
    clear: np.ndarray
    clear_body: np.ndarray
    clear_rob: np.ndarray
    s_now: np.ndarray
    collisions: np.ndarray
    in_collision: np.ndarray
    far_for: np.ndarray
    completion: np.ndarray
    returns: np.ndarray
    cost_sum: np.ndarray
    scored_now: np.ndarray
    steps: np.ndarray
    held_cum: np.ndarray
    ring_dist: np.ndarray
    ring_held: np.ndarray
    trapped: np.ndarray
    trapped_time: np.ndarray


@jit_parallel
def _update_kernel(ids, robot, team, collided, pose, action, t, dt, terms, cost, scored, tol2, trap_window,
                   trap_progress, acc):  # fmt: skip
    """Fold one step's record into the metrics of the envs ``ids``: the arrays of
    :meth:`EpisodeMetrics.update`, the definitions of the module docstring, into ``acc``
    (:class:`MetricArrays`). Every env is independent, and each sum over robots is added in NumPy's
    order (:func:`_numpy_sum`)."""
    # local names for the bundle's arrays (its field order): a write through an attribute inside a prange is lost
    (f_int, form2, track2, effort, time, count, off, f_max, form_max, clear, clear_body, clear_rob, s_now,
     collisions, in_collision, far_for, completion, returns, cost_sum, scored_now, steps, held_cum, ring_dist,
     ring_held, trapped, trapped_time) = acc  # fmt: skip
    n_robots, n_terms = robot.shape[1], returns.shape[1]
    size = ring_dist.shape[0]
    for q in prange(ids.shape[0]):
        b = ids[q]
        h = dt[b]
        if scored:
            for j in range(n_terms):
                total = 0.0
                for i in range(n_robots):
                    total += terms[b, i, j]
                returns[b, j] += total
            cost_sum[b] += _numpy_sum(cost[b])
            scored_now[b] = True
        f = team[b, T_FOBJ]
        f_int[b] += f * h
        f_max[b] = _max(f_max[b], f)
        dist2 = np.empty(n_robots)
        track = np.empty(n_robots)
        squares = np.empty(2 * n_robots)
        d2_max = -np.inf
        c_obs, c_body, c_rob = np.inf, np.inf, np.inf
        entered = 0
        far_any = False
        for i in range(n_robots):
            ex = robot[b, i, R_XD] - pose[b, i, 0]
            ey = robot[b, i, R_YD] - pose[b, i, 1]
            d2 = ex * ex + ey * ey
            e = robot[b, i, R_E]
            if robot[b, i, R_FAILED] != 0.0:  # a failed robot leaves the formation metrics (not its collisions)
                d2, e = 0.0, 0.0
            dist2[i], track[i] = d2, e
            d2_max = _max(d2_max, d2)
            squares[2 * i] = action[b, i, 0] * action[b, i, 0]
            squares[2 * i + 1] = action[b, i, 1] * action[b, i, 1]
            c_obs = _min(c_obs, robot[b, i, R_CLEAR_OBS])
            c_body = _min(c_body, robot[b, i, R_CLEAR_OBS_BODY])
            c_rob = _min(c_rob, robot[b, i, R_CLEAR_ROB_BODY])
            hit = collided[b, i]
            if hit and not in_collision[b, i]:
                entered += 1
            in_collision[b, i] = hit
            far = d2 > tol2
            far_any = far_any or far
            far_for[b, i] = far_for[b, i] + h if far else 0.0
        form2[b] += _numpy_sum(dist2) / n_robots
        form_max[b] = _max(form_max[b], np.sqrt(d2_max))
        track2[b] += _numpy_sum(track) / n_robots
        effort[b] += _numpy_sum(squares) * h
        time[b] += h
        count[b] += 1.0
        s_now[b] = team[b, T_S]
        clear[b] = _min(clear[b], c_obs)
        clear_body[b] = _min(clear_body[b], c_body)
        clear_rob[b] = _min(clear_rob[b], c_rob)
        collisions[b] += entered
        off[b] += h if far_any else 0.0
        # trapped (the module docstring): over the last k steps far throughout, held half the time, no progress
        k = max(np.int64(np.rint(trap_window / h)), 1)  # the window's steps (EpisodeMetrics._fit_rings)
        steps[b] += 1
        slot = steps[b] % size
        back = (steps[b] - k) % size
        full = steps[b] > k  # the step k steps back was written after the reset
        n_trapped = 0
        for i in range(n_robots):
            dist = np.sqrt(dist2[i])
            if robot[b, i, R_GAMMA_OBS] > 0.0 and robot[b, i, R_FAILED] == 0.0:
                held_cum[b, i] += 1
            ring_dist[slot, b, i] = dist
            ring_held[slot, b, i] = held_cum[b, i]
            held_steps = held_cum[b, i] - ring_held[back, b, i]
            now = (
                full
                and far_for[b, i] >= k * h - 1e-9
                and 2 * held_steps >= k
                and dist > ring_dist[back, b, i] - trap_progress
            )
            trapped[b, i] = now
            n_trapped += now
        trapped_time[b] += n_trapped * h
        if team[b, T_AT_END] != 0.0 and completion[b] != completion[b]:
            completion[b] = t[b]


class EpisodeMetrics:
    """Streaming metrics for a batch of B envs of N robots (see the module docstring).

    :param formation_tol: distance to the place-holder beyond which a robot is "far", m.
    :param trap_window: length of the window of the trapped test, s.
    :param trap_progress: how much closer a robot must get over the window not to be trapped, m.
    :param settle_window: how long a robot must be far at the end of a run to be unconverged, s.
    """

    def __init__(
        self,
        n_envs: int,
        n_robots: int,
        formation_tol: float = 0.5,
        trap_window: float = 5.0,
        trap_progress: float = 0.05,
        settle_window: float = 2.0,
    ):
        self.n_envs, self.n_robots = n_envs, n_robots
        self.formation_tol, self.trap_window = formation_tol, trap_window
        self.trap_progress, self.settle_window = trap_progress, settle_window
        B, N = n_envs, n_robots
        self._sum = {k: np.zeros(B) for k in ("f_int", "form2", "track2", "effort", "time", "count", "off")}
        self._f_max = np.zeros(B)
        self._form_max = np.zeros(B)
        self._clear = np.zeros(B)
        self._clear_body = np.zeros(B)
        self._clear_rob = np.zeros(B)
        self._s = np.zeros(B)
        self._collisions = np.zeros(B, dtype=np.int64)
        self._in_collision = np.zeros((B, N), dtype=bool)
        self._far_for = np.zeros((B, N))
        self._completion = np.zeros(B)
        self._return = np.zeros((B, len(REWARD_TERMS)))  # the reward's terms, summed over steps and robots
        self._cost = np.zeros(B)
        self._scored = np.zeros(B, dtype=bool)  # the reward was folded in
        # the trapped test: per-robot distance and cumulative held steps, in a ring over the window
        self._steps = np.zeros(B, dtype=np.int64)
        self._held_cum = np.zeros((B, N), dtype=np.int64)
        self._ring_dist = np.zeros((0, B, N))
        self._ring_held = np.zeros((0, B, N), dtype=np.int64)
        self._trapped = np.zeros((B, N), dtype=bool)
        self._trapped_time = np.zeros(B)
        self.hashes = TrajectoryHash(B)
        self._all = np.arange(B)
        self._tol2 = float(formation_tol) ** 2
        self._no_terms, self._no_cost = np.zeros((B, N, len(REWARD_TERMS))), np.zeros((B, N))
        self._kernels = bound_pair(_update_kernel)
        self.reset()

    def reset(self, env_ids=None, record: StepRecord | None = None) -> None:
        """Start the given envs (default: all) afresh; ``record`` is the reset state."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        for arr in self._sum.values():
            arr[ids] = 0.0
        self._f_max[ids] = -np.inf
        self._form_max[ids] = 0.0
        self._clear[ids] = np.inf
        self._clear_body[ids] = np.inf
        self._clear_rob[ids] = np.inf
        self._s[ids] = 0.0
        self._collisions[ids] = 0
        self._return[ids] = 0.0
        self._cost[ids] = 0.0
        self._scored[ids] = False
        self._far_for[ids] = 0.0
        self._completion[ids] = np.nan
        self._in_collision[ids] = False
        self._steps[ids] = 0
        self._held_cum[ids] = 0
        self._trapped[ids] = False
        self._trapped_time[ids] = 0.0
        self.hashes.reset(env_ids)
        if record is not None:
            self._in_collision[ids] = record.in_collision[ids]
            self._collisions[ids] = self._in_collision[ids].sum(axis=-1)
            self.hashes.update(record, env_ids)

    def _fit_rings(self, dt: np.ndarray) -> None:
        """Grow the rings of the trapped test to the longest window of ``dt`` (``(B,)``): the window of
        env b is ``k_b = max(rint(trap_window / dt_b), 1)`` steps, longest where dt is smallest. On
        first use, or when a finer dt needs more, every env's ring starts afresh."""
        k = max(int(np.rint(self.trap_window / dt.min())), 1)
        if k + 1 > self._ring_dist.shape[0]:
            size = k + 1
            self._ring_dist = np.zeros((size, self.n_envs, self.n_robots))
            self._ring_held = np.zeros((size, self.n_envs, self.n_robots), dtype=np.int64)
            self._steps[:] = 0
            self._held_cum[:] = 0

    @property
    def trapped(self) -> np.ndarray:
        """``(B, N)`` whether each robot is trapped now (the definition above), a copy."""
        return self._trapped.copy()

    def update(self, record: StepRecord, dt, env_ids=None, terms=None, cost=None) -> None:
        """Fold in the record after a step of ``dt`` seconds (scalar or ``(B,)``), and with ``terms``
        ``(B, N, len(REWARD_TERMS))`` and ``cost`` ``(B, N)`` the step's reward terms and safety cost.

        One call of the compiled :func:`_update_kernel` for the batch."""
        ids = self._all if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        self.hashes.update(record, ids)
        dt = np.asarray(dt, dtype=np.float64)
        dt = np.ascontiguousarray(dt) if dt.shape == self._all.shape else np.full(self.n_envs, dt)
        self._fit_rings(dt)
        scored = terms is not None
        if not scored:
            terms, cost = self._no_terms, self._no_cost
        s, c = self._sum, np.ascontiguousarray
        call = pick_bound(self._kernels, ids.size)  # every argument's type fixed here (Bound's promise)
        f64 = np.float64
        call(
            ids, c(record.robot, dtype=f64), c(record.team, dtype=f64), c(record.collided, dtype=bool),
            c(record.pose, dtype=f64), c(record.action, dtype=f64), c(record.t, dtype=f64), dt, c(terms, dtype=f64),
            c(cost, dtype=f64), scored, self._tol2, self.trap_window, self.trap_progress,
            MetricArrays(
                s["f_int"], s["form2"], s["track2"], s["effort"], s["time"], s["count"], s["off"], self._f_max,
                self._form_max, self._clear, self._clear_body, self._clear_rob, self._s, self._collisions,
                self._in_collision, self._far_for, self._completion, self._return, self._cost, self._scored,
                self._steps, self._held_cum, self._ring_dist, self._ring_held, self._trapped, self._trapped_time,
            ),
        )  # fmt: skip

    def summary(self, b: int) -> dict:
        """The metrics of env ``b`` so far, as plain Python values (see the module table)."""
        n = max(self._sum["count"][b], 1.0)
        duration = float(self._sum["time"][b])

        def finite(x):
            x = float(x)
            return x if math.isfinite(x) else None

        comp = self._completion[b]
        reached = bool(not np.isnan(comp))
        trapped = self._trapped[b]
        far_at_end = self._far_for[b] >= self.settle_window - 1e-9
        out = {
            "f_obj_integral": float(self._sum["f_int"][b]),
            "f_obj_max": finite(self._f_max[b]),
            "f_obj_mean": float(self._sum["f_int"][b] / duration) if duration > 0 else None,
            "f_obj_per_progress": float(self._sum["f_int"][b] / self._s[b]) if self._s[b] > 0 else None,
            "rms_formation_error": math.sqrt(self._sum["form2"][b] / n),
            "formation_error_max": float(self._form_max[b]),
            "time_off_formation": float(self._sum["off"][b]),
            "rms_tracking_error": math.sqrt(self._sum["track2"][b] / n),
            "min_clearance": finite(self._clear[b]),
            "min_body_clearance": finite(self._clear_body[b]),
            "min_robot_clearance": finite(self._clear_rob[b]),
            "collisions": int(self._collisions[b]),
            "reached_end": reached,
            "completed": reached and int(self._collisions[b]) == 0,
            "completion_time": None if np.isnan(comp) else float(comp),
            "trapped_robots": int(trapped.sum()),
            "trapped_time": float(self._trapped_time[b]),
            "unconverged_robots": int((far_at_end & ~trapped).sum()),
            "control_effort": float(self._sum["effort"][b]),
            "duration": duration,
        }
        scored = bool(self._scored[b])
        out["return"] = float(self._return[b].sum()) if scored else None
        for k, name in enumerate(REWARD_TERMS):
            out[f"return_{name}"] = float(self._return[b, k]) if scored else None
        out["episode_cost"] = float(self._cost[b]) if scored else None
        # a value that overflowed is reported as None (null in JSON), like an undefined one
        out = {k: finite(v) if isinstance(v, float) else v for k, v in out.items()}
        out[TRAJECTORY_HASH] = self.hashes.hexdigest(b)
        return out
