"""``FormationSim``: B formation tasks of N unicycle robots, stepped together.

All state is batch-first: poses ``(B, N, 3)``, path parameters ``(B,)``. A
single environment is a batch of one. Each step computes the quantities of
the new state once, into a :class:`StepRecord` (desired poses, potentials,
errors, F_obj terms, clearances, collisions); reward, termination,
observations, metrics and the controllers read that record.

The simulator owns the virtual structure and its path parameter ``s``
(DESIGN.md decision 1). One control period ``dt`` is ``substeps`` exact
unicycle arcs at the (saturated) commanded ``(v, w)``; at each substep the
law for ``s'`` is re-evaluated and collisions are checked.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence

import numpy as np
from numba import prange

from ._jit import jit, jit_parallel, pick
from .config import Scenario
from .dynamics import arc_step, saturate
from .formation import LAW_CODES, centre_frame, formation_error_term, path_rate, place_holder
from .paths import ROW, path_eval
from .potential import gamma_term, in_singular_region

# ---- per-env parameter vector ------------------------------------------------------------
(P_DT, P_SUBSTEPS, P_VMAX, P_WMAX, P_LAW, P_ALPHA, P_K, P_NORMALISED, P_INFLATE, P_BODY,
 P_ROBOT_R, P_ROBOT_BIG_R, P_S_END) = range(13)
N_PARAMS = 13

#: ``s`` within this fraction of ``s_end`` counts as the end of the path.
S_END_TOL = 1e-12

# ---- per-robot record columns ------------------------------------------------------------
(R_XD, R_YD, R_THD, R_VD, R_WD,            # desired pose and velocities (eqs. 3-4)
 R_GAMMA_OBS, R_GAMMA_ROB, R_GX, R_GY,     # Gamma from obstacles / robots, grad of their sum (eqs. 5-7)
 R_ETA,                                    # 1 inside some detection region (eq. 13)
 R_XI_X, R_XI_Y, R_XI_TH,                  # formation error in the body frame (eq. 15)
 R_E,                                      # robot's tracking term of F_obj (eq. 39)
 R_CLEAR_OBS, R_CLEAR_OBS_BODY,            # min over obstacles of d - r, and d - r - body
 R_CLEAR_ROB, R_CLEAR_ROB_BODY,            # min over robots of d - robot_r, and d - 2 body
 R_COLLIDED) = range(19)                   # 1 when in collision under the collision model
N_ROBOT_COLS = 19

# ---- per-env record columns --------------------------------------------------------------
(E_S, E_SDOT, E_V, E_F, E_FOBJ, E_X0, E_Y0, E_TH0, E_VX0, E_VY0, E_W0, E_AT_END) = range(12)
N_ENV_COLS = 12


@jit
def _evaluate_env(b, pose, s_arr, tab, nseg, offsets, obst, nobst, params, rec, env):
    """Fill ``rec[b]`` and ``env[b]`` for the current state of env ``b``."""
    p = params[b]
    s = s_arr[b]
    x0, y0, xs, ys, xss, yss, xsss, ysss = path_eval(tab[b], nseg[b], s)
    th0, th0_s, th0_ss = centre_frame(xs, ys, xss, yss, xsss, ysss)
    n = pose.shape[1]
    infl, body = p[P_INFLATE], p[P_BODY]
    rr, rR = p[P_ROBOT_R] + infl, p[P_ROBOT_BIG_R] + infl
    V = 0.0
    F = 0.0
    sum_e = 0.0
    for i in range(n):
        rec[b, i, R_GAMMA_ROB] = 0.0
        rec[b, i, R_GX] = 0.0
        rec[b, i, R_GY] = 0.0
        rec[b, i, R_CLEAR_ROB] = np.inf
        rec[b, i, R_CLEAR_ROB_BODY] = np.inf
        rec[b, i, R_COLLIDED] = 0.0
        rec[b, i, R_ETA] = 0.0
    # robots as round obstacles for each other: each pair once
    for i in range(n):
        xi, yi = pose[b, i, 0], pose[b, i, 1]
        for j in range(i + 1, n):
            dx, dy = xi - pose[b, j, 0], yi - pose[b, j, 1]
            g, gx, gy = gamma_term(dx, dy, rr, rR)
            d = math.sqrt(dx * dx + dy * dy)
            rec[b, i, R_GAMMA_ROB] += g
            rec[b, j, R_GAMMA_ROB] += g
            rec[b, i, R_GX] += gx
            rec[b, i, R_GY] += gy
            rec[b, j, R_GX] -= gx
            rec[b, j, R_GY] -= gy
            for k in (i, j):
                rec[b, k, R_CLEAR_ROB] = min(rec[b, k, R_CLEAR_ROB], d - p[P_ROBOT_R])
                rec[b, k, R_CLEAR_ROB_BODY] = min(rec[b, k, R_CLEAR_ROB_BODY], d - 2.0 * body)
                if d <= rR:
                    rec[b, k, R_ETA] = 1.0
                if in_singular_region(dx * dx + dy * dy, rr):
                    rec[b, k, R_COLLIDED] = 1.0
    for i in range(n):
        xi, yi, thi = pose[b, i, 0], pose[b, i, 1], pose[b, i, 2]
        g_obs = 0.0
        c_obs = np.inf
        for m in range(nobst[b]):
            dx, dy = xi - obst[b, m, 0], yi - obst[b, m, 1]
            r_eff, R_eff = obst[b, m, 2] + infl, obst[b, m, 3] + infl
            g, gx, gy = gamma_term(dx, dy, r_eff, R_eff)
            g_obs += g
            rec[b, i, R_GX] += gx
            rec[b, i, R_GY] += gy
            d = math.sqrt(dx * dx + dy * dy)
            c_obs = min(c_obs, d - obst[b, m, 2])
            if d <= R_eff:
                rec[b, i, R_ETA] = 1.0
            if in_singular_region(dx * dx + dy * dy, r_eff):
                rec[b, i, R_COLLIDED] = 1.0
        rec[b, i, R_GAMMA_OBS] = g_obs
        rec[b, i, R_CLEAR_OBS] = c_obs
        rec[b, i, R_CLEAR_OBS_BODY] = c_obs - body
        F += g_obs + rec[b, i, R_GAMMA_ROB]
        # place-holder with s' = 1; velocities are scaled once s' is known
        xd, yd, thd, vd1, wd1 = place_holder(x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss,
                                             offsets[b, i, 0], offsets[b, i, 1], 1.0)
        ex, ey = xd - xi, yd - yi
        c, sn = math.cos(thi), math.sin(thi)
        xi_x, xi_y = c * ex + sn * ey, -sn * ex + c * ey
        xi_th = (thd - thi + math.pi) % (2.0 * math.pi) - math.pi
        half = math.sin(0.5 * xi_th)
        e_i = ex * ex + ey * ey + half * half
        rec[b, i, R_XD], rec[b, i, R_YD], rec[b, i, R_THD] = xd, yd, thd
        rec[b, i, R_VD], rec[b, i, R_WD] = vd1, wd1
        rec[b, i, R_XI_X], rec[b, i, R_XI_Y], rec[b, i, R_XI_TH] = xi_x, xi_y, xi_th
        rec[b, i, R_E] = e_i
        V += formation_error_term(xi_x, xi_y, xi_th)
        sum_e += e_i
    at_end = s >= p[P_S_END]
    env[b, E_AT_END] = 1.0 if at_end else 0.0
    if at_end:
        sdot = 0.0
    else:
        sdot = path_rate(int(p[P_LAW]), V, F, p[P_ALPHA], p[P_K], p[P_NORMALISED] != 0.0)
    for i in range(n):
        rec[b, i, R_VD] *= sdot
        rec[b, i, R_WD] *= sdot
    env[b, E_S], env[b, E_SDOT], env[b, E_V], env[b, E_F], env[b, E_FOBJ] = s, sdot, V, F, F + sum_e
    env[b, E_X0], env[b, E_Y0], env[b, E_TH0] = x0, y0, th0
    env[b, E_VX0], env[b, E_VY0], env[b, E_W0] = xs * sdot, ys * sdot, th0_s * sdot


@jit_parallel
def _evaluate_kernel(ids, pose, s_arr, tab, nseg, offsets, obst, nobst, params, rec, env):
    for q in prange(ids.shape[0]):
        _evaluate_env(ids[q], pose, s_arr, tab, nseg, offsets, obst, nobst, params, rec, env)


@jit_parallel
def _step_kernel(action, pose, s_arr, t_arr, steps, tab, nseg, offsets, obst, nobst, params, old_env,
                 applied, rec, env, collided, out_pose, out_action, out_t, out_steps):
    B, n = pose.shape[0], pose.shape[1]
    for b in prange(B):
        p = params[b]
        nsub = int(p[P_SUBSTEPS])
        h = p[P_DT] / nsub
        for i in range(n):
            v = saturate(action[b, i, 0], p[P_VMAX])
            w = saturate(action[b, i, 1], p[P_WMAX])
            applied[b, i, 0] = v
            applied[b, i, 1] = w
            collided[b, i] = False
        sdot = old_env[b, E_SDOT]
        for sub in range(nsub):
            if sub > 0:
                _evaluate_env(b, pose, s_arr, tab, nseg, offsets, obst, nobst, params, rec, env)
                sdot = env[b, E_SDOT]
                for i in range(n):
                    collided[b, i] = collided[b, i] or rec[b, i, R_COLLIDED] != 0.0
            for i in range(n):
                x, y, th = arc_step(pose[b, i, 0], pose[b, i, 1], pose[b, i, 2],
                                    applied[b, i, 0], applied[b, i, 1], h)
                pose[b, i, 0], pose[b, i, 1], pose[b, i, 2] = x, y, th
            s_new = s_arr[b] + sdot * h
            if s_new >= p[P_S_END] - S_END_TOL * p[P_S_END]:  # absorb the round-off of summing h
                s_new = p[P_S_END]
            s_arr[b] = max(s_new, 0.0)
        _evaluate_env(b, pose, s_arr, tab, nseg, offsets, obst, nobst, params, rec, env)
        t_arr[b] += p[P_DT]
        steps[b] += 1
        out_t[b], out_steps[b] = t_arr[b], steps[b]
        for i in range(n):
            collided[b, i] = collided[b, i] or rec[b, i, R_COLLIDED] != 0.0
            for c in range(3):
                out_pose[b, i, c] = pose[b, i, c]
            out_action[b, i, 0], out_action[b, i, 1] = applied[b, i, 0], applied[b, i, 1]


@jit
def _desired_start(tab, nseg, offsets, out):
    """Place-holder poses at ``s = 0`` for one env (the robots' default start)."""
    x0, y0, xs, ys, xss, yss, xsss, ysss = path_eval(tab, nseg, 0.0)
    th0, th0_s, th0_ss = centre_frame(xs, ys, xss, yss, xsss, ysss)
    for i in range(offsets.shape[0]):
        xd, yd, thd, vd, wd = place_holder(x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss,
                                           offsets[i, 0], offsets[i, 1], 1.0)
        out[i, 0], out[i, 1], out[i, 2] = xd, yd, thd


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
    return p


class StepRecord:
    """The quantities of one batched state, computed once (read-only arrays).

    Shapes: ``(B, N)`` per robot, ``(B,)`` per env, unless noted. Symbols are
    those of ``paper/EQUATIONS.md``.
    """

    __slots__ = ("robot", "env", "collided", "pose", "action", "t", "steps")

    def __init__(self, robot, env, collided, pose, action, t, steps):
        self.robot, self.env, self.collided = robot, env, collided
        self.pose, self.action, self.t, self.steps = pose, action, t, steps
        for arr in (robot, env, collided, pose, action, t, steps):
            arr.setflags(write=False)

    def arrays(self) -> tuple:
        """The record's arrays, in constructor order."""
        return self.robot, self.env, self.collided, self.pose, self.action, self.t, self.steps

    # per robot ------------------------------------------------------------------------
    @property
    def desired_pose(self):
        """``(x_di, y_di, th_di)`` (eqs. 3-4), ``(B, N, 3)``."""
        return self.robot[:, :, R_XD:R_THD + 1]

    @property
    def desired_velocity(self):
        """``(v_di, w_di)`` (eq. 4) at the current ``s'``, ``(B, N, 2)``."""
        return self.robot[:, :, R_VD:R_WD + 1]

    @property
    def gamma_obstacles(self):
        """``Gamma_i`` from the static obstacles (eq. 5)."""
        return self.robot[:, :, R_GAMMA_OBS]

    @property
    def gamma_robots(self):
        """``Gamma_i`` from the other robots, each a round obstacle."""
        return self.robot[:, :, R_GAMMA_ROB]

    @property
    def gamma(self):
        """``Gamma_i``: obstacles plus robots."""
        return self.robot[:, :, R_GAMMA_OBS] + self.robot[:, :, R_GAMMA_ROB]

    @property
    def grad_gamma(self):
        """``dGamma_i / d(x_i, y_i)`` (eq. 7), ``(B, N, 2)``."""
        return self.robot[:, :, R_GX:R_GY + 1]

    @property
    def eta(self):
        """``eta_i`` (eq. 13): True inside some detection region."""
        return self.robot[:, :, R_ETA] != 0.0

    @property
    def formation_error(self):
        """``(xi_x, xi_y, xi_th)`` (eq. 15): desired minus actual, in the robot frame, ``(B, N, 3)``."""
        return self.robot[:, :, R_XI_X:R_XI_TH + 1]

    @property
    def tracking_term(self):
        """Robot i's term of F_obj (eq. 39): ``dx^2 + dy^2 + sin^2(dth/2)``."""
        return self.robot[:, :, R_E]

    @property
    def obstacle_clearance(self):
        """``min_m (d_im - r_m)``: centre to singular radius, m (inf without obstacles)."""
        return self.robot[:, :, R_CLEAR_OBS]

    @property
    def obstacle_body_clearance(self):
        """``min_m (d_im - r_m - body_radius)``, m."""
        return self.robot[:, :, R_CLEAR_OBS_BODY]

    @property
    def robot_clearance(self):
        """``min_j (d_ij - robot_r)``, m (inf for a single robot)."""
        return self.robot[:, :, R_CLEAR_ROB]

    @property
    def robot_body_clearance(self):
        """``min_j (d_ij - 2 body_radius)``, m."""
        return self.robot[:, :, R_CLEAR_ROB_BODY]

    @property
    def in_collision(self):
        """True where robot i is in collision now, under the scenario's collision model."""
        return self.robot[:, :, R_COLLIDED] != 0.0

    # per env --------------------------------------------------------------------------
    @property
    def s(self):
        return self.env[:, E_S]

    @property
    def sdot(self):
        """``s'`` of the path law at this state (0 once ``s`` reached the path end)."""
        return self.env[:, E_SDOT]

    @property
    def V(self):
        """Formation error ``V`` (eq. 16)."""
        return self.env[:, E_V]

    @property
    def F(self):
        """``F = sum_i Gamma_i`` (eq. 20)."""
        return self.env[:, E_F]

    @property
    def f_obj(self):
        """``F_obj`` (eq. 39), unclipped."""
        return self.env[:, E_FOBJ]

    @property
    def at_end(self):
        """True where ``s`` has reached the path's end (the structure stops there)."""
        return self.env[:, E_AT_END] != 0.0

    @property
    def centre_pose(self):
        """``(x0, y0, th0)`` of the structure's centre, ``(B, 3)``."""
        return self.env[:, E_X0:E_TH0 + 1]

    @property
    def centre_velocity(self):
        """``(x0', y0', th0')``: time derivatives at the current ``s'``, ``(B, 3)``."""
        return self.env[:, E_VX0:E_W0 + 1]

    def copy(self) -> StepRecord:
        return StepRecord(*(a.copy() for a in self.arrays()))


def _holders(rec: StepRecord) -> tuple:
    """Reference counts of a record and of its arrays (compared with a calibrated probe's)."""
    return (sys.getrefcount(rec),) + tuple(sys.getrefcount(a) for a in rec.arrays())


ScenarioSource = Scenario | Sequence[Scenario] | Callable[[np.random.Generator], Scenario]


class FormationSim:
    """B formation tasks of N unicycle robots each, stepped together.

    :param scenarios: a :class:`Scenario` (every env), a sequence of B
        scenarios, or a callable ``rng -> Scenario`` drawn anew at each reset of
        an env from that env's generator (random obstacle fields). All must
        have the same number of robots.
    :param n_envs: B; required with a single scenario or a callable.

    After :meth:`reset`, :attr:`record` holds the current :class:`StepRecord`.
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
        self.scenarios: list[Scenario] = [first] * B
        self.rngs = [np.random.default_rng(b) for b in range(B)]
        self._tab = np.zeros((B, max(first.path.n_segments, 1), ROW))
        self._nseg = np.ones(B, dtype=np.int64)
        self._obst = np.zeros((B, max(len(first.obstacles), 1), 4))
        self._nobst = np.zeros(B, dtype=np.int64)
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
        if sc.n_robots != self.n_robots:
            raise ValueError(f"scenario {sc.name!r} has {sc.n_robots} robots; this simulator has {self.n_robots}")
        nseg, nobs = sc.path.n_segments, len(sc.obstacles)
        if nseg > self._tab.shape[1]:
            self._tab = np.concatenate([self._tab, np.zeros((self.n_envs, nseg - self._tab.shape[1], ROW))], 1)
        if nobs > self._obst.shape[1]:
            self._obst = np.concatenate([self._obst, np.zeros((self.n_envs, nobs - self._obst.shape[1], 4))], 1)
        self._tab[b, :nseg] = sc.path.table
        self._nseg[b] = nseg
        self._obst[b, :nobs] = [(o.x, o.y, o.r, o.R) for o in sc.obstacles] if nobs else np.zeros((0, 4))
        self._nobst[b] = nobs
        self._offsets[b] = sc.offsets
        self.params[b] = scenario_params(sc)
        self.scenarios[b] = sc

    # -- the loop -------------------------------------------------------------------------
    def reset(self, seed: int | None = None, env_ids: Sequence[int] | None = None,
              poses=None) -> StepRecord:
        """Start the given envs (default: all) afresh at ``s = 0``.

        Robots start on their place-holders plus the scenario's initial noise,
        or at ``poses`` (``(len(env_ids), N, 3)`` of ``(x, y, theta)``) when given.
        With a callable scenario source a new scenario is drawn per env.
        """
        ids = self._check_ids(env_ids)
        seeds = self._check_seeds(seed, ids)
        if poses is not None:
            poses = np.asarray(poses, dtype=np.float64)
            if poses.shape != (len(ids), self.n_robots, 3) or not np.all(np.isfinite(poses)):
                raise ValueError(f"poses must be a finite array of shape {(len(ids), self.n_robots, 3)}, "
                                 f"got shape {poses.shape}")
        drawn = []
        for q, b in enumerate(ids):  # draw everything first: a failing draw leaves the state untouched
            rng = np.random.default_rng(seeds[q]) if seeds is not None else self.rngs[b]
            sc = self._draw(b, rng) if callable(self._source) else self._scenario_for(b)
            if sc.n_robots != self.n_robots:
                raise ValueError(
                    f"scenario {sc.name!r} has {sc.n_robots} robots; this simulator has {self.n_robots}")
            drawn.append((b, rng, sc))
        for q, (b, rng, sc) in enumerate(drawn):
            self.rngs[b] = rng
            self._load(b, sc)
            start = np.empty((self.n_robots, 3))
            _desired_start(self._tab[b], self._nseg[b], self._offsets[b], start)
            start[:, :2] += rng.normal(0.0, 1.0, (self.n_robots, 2)) * sc.init_pos_noise
            start[:, 2] += rng.normal(0.0, 1.0, self.n_robots) * sc.init_heading_noise
            if poses is not None:
                start = poses[q].copy()
            start[:, 2] = (start[:, 2] + np.pi) % (2 * np.pi) - np.pi
            self.pose[b] = start
            self.s[b] = 0.0
            self.t[b] = 0.0
            self.steps[b] = 0
            self.epochs[b] += 1
            self.last_action[b] = 0.0
        if self.record is None:
            rec = np.zeros((self.n_envs, self.n_robots, N_ROBOT_COLS))
            env = np.zeros((self.n_envs, N_ENV_COLS))
            collided = np.zeros((self.n_envs, self.n_robots), dtype=bool)
        else:
            rec, env, collided = self.record.robot.copy(), self.record.env.copy(), self.record.collided.copy()
        idx = np.asarray(ids, dtype=np.int64)
        pick(_evaluate_kernel, len(idx))(idx, self.pose, self.s, self._tab, self._nseg, self._offsets,
                                          self._obst, self._nobst, self.params, rec, env)
        collided[idx] = rec[idx, :, R_COLLIDED] != 0.0
        self.record = StepRecord(rec, env, collided, self.pose.copy(), self.last_action.copy(),
                                 self.t.copy(), self.steps.copy())
        return self.record

    def step(self, actions) -> StepRecord:
        """Advance every env by one control period ``dt`` under ``actions``.

        :param actions: ``(B, N, 2)`` array of ``(v, w)`` in m/s and rad/s; finite
            values beyond the limits are clipped to ``[-v_max, v_max]`` and
            ``[-w_max, w_max]``. A NaN/inf or a wrong shape raises ValueError and
            changes nothing.
        """
        if self.record is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n_envs, self.n_robots, 2):
            raise ValueError(f"actions must have shape (B, N, 2) = {(self.n_envs, self.n_robots, 2)}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite (found NaN or inf); nothing was stepped")
        a = np.ascontiguousarray(a)
        out = self._buffers()
        pick(_step_kernel, self.n_envs)(a, self.pose, self.s, self.t, self.steps, self._tab, self._nseg,
                                        self._offsets, self._obst, self._nobst, self.params, self.record.env,
                                        self.last_action, *out)
        self.record = StepRecord(*out)
        return self.record

    def _buffers(self):
        """Arrays for the next record: the spare record's, if nobody else holds it or its arrays.

        Fresh multi-megabyte arrays each step cost page faults at large B, so the
        record before the current one is recycled -- but only when no reference
        to it (or to any of its arrays) is left outside the simulator.
        """
        spare, self._spare = self._spare, self.record
        if spare is not None and _holders(spare) == self._unheld:
            arrays = spare.arrays()
            for arr in arrays:
                arr.setflags(write=True)
            return arrays
        return self._fresh_buffers()

    def _fresh_buffers(self) -> tuple:
        B, N = self.n_envs, self.n_robots
        return (np.empty((B, N, N_ROBOT_COLS)), np.empty((B, N_ENV_COLS)), np.empty((B, N), dtype=np.bool_),
                np.empty((B, N, 3)), np.empty((B, N, 2)), np.empty(B), np.empty(B, dtype=np.int64))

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
        raise ValueError(f"seed must be None, a non-negative integer, or {len(ids)} non-negative integers; "
                         f"got {seed!r}")

    def _check_ids(self, env_ids) -> list[int]:
        if env_ids is None:
            return list(range(self.n_envs))
        ids = [int(b) for b in np.atleast_1d(np.asarray(env_ids, dtype=np.int64))]
        bad = [b for b in ids if not 0 <= b < self.n_envs]
        if bad or len(set(ids)) != len(ids):
            raise ValueError(f"env_ids must be distinct integers in [0, {self.n_envs}), got {list(env_ids)}")
        return ids

    # -- read-only views ------------------------------------------------------------------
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
        return self.params[:, P_VMAX:P_WMAX + 1]

    @property
    def offsets(self) -> np.ndarray:
        return self._offsets

    def obstacles(self, b: int) -> np.ndarray:
        """Obstacles of env ``b`` as ``(M, 4)`` rows ``(x, y, r, R)``."""
        return self._obst[b, :self._nobst[b]].copy()
