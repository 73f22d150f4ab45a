"""The paper's controllers as batched, stateful policies over a :class:`FormationSim`.

**C1** (the paper's design) is two parts:

* the *reference generator* (eqs. 8-13): inside a detection region the
  virtual force ``l_p = -k_p grad Gamma`` gives, in the robot frame,
  ``Psi_v = cos(th) l_px + sin(th) l_py`` and ``Psi_w = -sin(th) l_px + cos(th) l_py``
  (eq. 8); the adjusted velocities are ``v_a = c3 Psi_v``, ``w_a = c4 Psi_w``
  (eq. 9) and the reference velocities ``v_r = v_d + v_a``, ``w_r = w_d + w_a``
  (eq. 10). While ``eta_i = 1`` (eq. 11) the reference ``R_ai`` is the unicycle integral
  of ``(v_r, w_r)`` started from the reference state at the switch time
  (eqs. 12-13); while ``eta_i = 0`` the reference is the desired pose and
  ``v_a = w_a = 0``. ``R_a`` is the policy's state.
* the *tracking law* (eqs. 21-23, Yu et al.'s bounded controller), with the
  errors to the reference in the robot frame
  ``[e_x, e_y] = Rot(-th)[x_r - x, y_r - y]``, ``e_th = th_r - th`` (wrapped):
  ``v = v_r + c1 e_x``,
  ``w = w_r + 4 v_r (e_y cos(e_th/2) - e_x sin(e_th/2)) + 4 c2 sin(e_th/2)``.

**C2** (the paper's comparison, its ref. [18]) is a consensus tracker that
ignores obstacles (``docs/model.md``, "The comparison controller C2").

Both saturate their output to the robot's limits, so their actions lie in the
action space.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import prange

from ._jit import bound_pair, jit, jit_parallel, pick, pick_bound
from .config import check_number
from .dynamics import arc_step, saturate, to_body, wrap_angle
from .record import (
    O_BIG_R,
    O_R,
    O_X,
    O_Y,
    P_DT,
    P_INFLATE,
    P_VMAX,
    P_WMAX,
    R_ETA,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_GX,
    R_GY,
    R_THD,
    R_VD,
    R_WD,
    R_XD,
    R_YD,
    REF_TH,
    REF_V,
    REF_W,
    REF_X,
    REF_Y,
    T_TH0,
    T_VX0,
    T_VY0,
    T_W0,
    T_X0,
    T_Y0,
    TH,
    X,
    Y,
)

if TYPE_CHECKING:
    from .sim import FormationSim


@dataclass(frozen=True)
class C1Gains:
    """Gains of the paper's controller C1; defaults are the paper's values.

    :param c1: ``c1`` of the tracking law (eq. 23), > 0.
    :param c2: ``c2`` of the tracking law (eq. 23), > 0.
    :param c3: ``c3``, gain from ``Psi_v`` to ``v_a`` (eq. 9), >= 0.
    :param c4: ``c4``, gain from ``Psi_w`` to ``w_a`` (eq. 9), >= 0.
    :param k_p: ``k_p`` of the virtual force ``l_p = -k_p grad Gamma`` (Sec. 3.2) [choice: 1].
    """

    c1: float = 10.0
    c2: float = 5.0
    c3: float = 1.0
    c4: float = 1.0
    k_p: float = 1.0

    def __post_init__(self):
        for name in ("c1", "c2"):
            object.__setattr__(self, name, check_number(f"C1Gains.{name}", getattr(self, name), low=0.0, low_open=True))
        for name in ("c3", "c4", "k_p"):
            object.__setattr__(self, name, check_number(f"C1Gains.{name}", getattr(self, name), low=0.0))

    def array(self) -> np.ndarray:
        return np.array([self.c1, self.c2, self.c3, self.c4, self.k_p])


@dataclass(frozen=True)
class C2Gains:
    """Gains of the comparison controller C2 (paper ref. [18], ``docs/model.md``).

    :param k: consensus gain ``k`` (paper: 1).
    :param lookahead: ``dx_i`` used for robots with ``lx_i = 0``, m [choice: 0.1];
        with ``dx_i = 0`` the input matrix ``B_i`` is singular.
    """

    k: float = 1.0
    lookahead: float = 0.1

    def __post_init__(self):
        object.__setattr__(self, "k", check_number("C2Gains.k", self.k, low=0.0))
        object.__setattr__(self, "lookahead", check_number("C2Gains.lookahead", self.lookahead, low=0.0, low_open=True))


@jit
def tracking_law(ex, ey, eth, vr, wr, c1, c2):
    """The tracking law of eq. (23): ``(v, w)`` from body-frame errors and reference velocities."""
    sh, ch = math.sin(0.5 * eth), math.cos(0.5 * eth)
    v = vr + c1 * ex
    w = wr + 4.0 * vr * (ey * ch - ex * sh) + 4.0 * c2 * sh
    return v, w


@jit
def body_error(x, y, th, xr, yr, thr):
    """``(e_x, e_y, e_th)``: the reference minus the pose, in the robot frame (eq. 21)."""
    ex, ey = to_body(math.cos(th), math.sin(th), xr - x, yr - y)
    return ex, ey, wrap_angle(thr - th)


class C1Arrays(NamedTuple):
    """C1's batched arrays, as one bundle for the kernels (:meth:`C1Policy.arrays`)."""

    stamp: np.ndarray  #: (B, 2) int64 the ``(epoch, step)`` each env's action was computed for
    ids: np.ndarray  #: (B,) int64 scratch: the envs whose action is stale
    gains: np.ndarray  #: (5,) ``c1, c2, c3, c4, k_p`` (eqs. 8-9, 23)
    ra: np.ndarray  #: (B, N, 3) the replanned reference R_a (eqs. 12-13)
    active: np.ndarray  #: (B, N) bool: eta was 1 at the last step (R_a is being integrated)
    action: np.ndarray  #: (B, N, 2) the latest actions (v, w)
    reference: np.ndarray  #: (B, N, 5) the reference of those actions, columns ``REF_*``


@jit_parallel
def _c1_kernel(ids, pose, robot, params, c1_arrays):
    """C1 for the envs ``ids`` at the poses ``pose`` with the record's ``robot`` columns: the
    reference (eqs. 8-13), then the tracking law (eq. 23), into ``c1_arrays`` (:class:`C1Arrays`)."""
    ra, active, action, ref = c1_arrays.ra, c1_arrays.active, c1_arrays.action, c1_arrays.reference
    gains = c1_arrays.gains
    n = pose.shape[1]
    c1, c2, c3, c4, kp = gains[0], gains[1], gains[2], gains[3], gains[4]
    for q in prange(ids.shape[0]):
        b = ids[q]
        dt, vmax, wmax = params[b, P_DT], params[b, P_VMAX], params[b, P_WMAX]
        for i in range(n):
            x, y, th = pose[b, i, X], pose[b, i, Y], pose[b, i, TH]
            vr, wr = robot[b, i, R_VD], robot[b, i, R_WD]
            if robot[b, i, R_ETA] != 0.0:
                if not active[b, i]:  # eta switched 0 -> 1: R_a starts at the reference, here the desired pose
                    ra[b, i, 0], ra[b, i, 1], ra[b, i, 2] = robot[b, i, R_XD], robot[b, i, R_YD], robot[b, i, R_THD]
                    active[b, i] = True
                lpx, lpy = -kp * robot[b, i, R_GX], -kp * robot[b, i, R_GY]  # l_p
                psi_v, psi_w = to_body(math.cos(th), math.sin(th), lpx, lpy)  # eq. 8
                vr += c3 * psi_v  # eqs. 9-10
                wr += c4 * psi_w
                xr, yr, thr = ra[b, i, 0], ra[b, i, 1], ra[b, i, 2]
                ra[b, i, 0], ra[b, i, 1], ra[b, i, 2] = arc_step(xr, yr, thr, vr, wr, dt)
            else:
                active[b, i] = False
                xr, yr, thr = robot[b, i, R_XD], robot[b, i, R_YD], robot[b, i, R_THD]
            ex, ey, eth = body_error(x, y, th, xr, yr, thr)
            v, w = tracking_law(ex, ey, eth, vr, wr, c1, c2)
            action[b, i, 0] = saturate(v, vmax)
            action[b, i, 1] = saturate(w, wmax)
            ref[b, i, REF_X], ref[b, i, REF_Y], ref[b, i, REF_TH] = xr, yr, thr
            ref[b, i, REF_V], ref[b, i, REF_W] = vr, wr


@jit_parallel
def _c2_kernel(ids, pose, team, offsets, params, k, lookahead, action):
    """C2 (consensus tracking of the structure centre) for the envs ``ids``."""
    n = pose.shape[1]
    for q in prange(ids.shape[0]):
        b = ids[q]
        vmax, wmax = params[b, P_VMAX], params[b, P_WMAX]
        x0, y0, th0 = team[b, T_X0], team[b, T_Y0], team[b, T_TH0]
        vx0, vy0, w0 = team[b, T_VX0], team[b, T_VY0], team[b, T_W0]
        c0, s0 = math.cos(th0), math.sin(th0)
        # each robot's centre estimate, corrected by its look-ahead (zero for lx != 0)
        est = np.empty((n, 2))
        ctl = np.empty((n, 4))  # controlled point x, y and d = (dx, dy)
        for i in range(n):
            lx, ly = offsets[b, i, 0], offsets[b, i, 1]
            dx, dy = -lx, -ly
            if abs(lx) < 1e-9:
                dx = lookahead
            c, s = math.cos(pose[b, i, 2]), math.sin(pose[b, i, 2])
            rx = pose[b, i, 0] + c * dx - s * dy
            ry = pose[b, i, 1] + s * dx + c * dy
            ox, oy = lx + dx, ly + dy  # where the controlled point sits in the structure frame
            est[i, 0] = rx - (c0 * ox - s0 * oy)
            est[i, 1] = ry - (s0 * ox + c0 * oy)
            ctl[i, 0], ctl[i, 1], ctl[i, 2], ctl[i, 3] = rx, ry, dx, dy
        for i in range(n):
            lx, ly = offsets[b, i, 0], offsets[b, i, 1]
            dx, dy = ctl[i, 2], ctl[i, 3]
            ox, oy = lx + dx, ly + dy
            tx = x0 + c0 * ox - s0 * oy
            ty = y0 + s0 * ox + c0 * oy
            tvx = vx0 - w0 * (s0 * ox + c0 * oy)
            tvy = vy0 + w0 * (c0 * ox - s0 * oy)
            ux = tvx - (ctl[i, 0] - tx)
            uy = tvy - (ctl[i, 1] - ty)
            for j in range(n):
                ux -= k * (est[i, 0] - est[j, 0])
                uy -= k * (est[i, 1] - est[j, 1])
            c, s = math.cos(pose[b, i, 2]), math.sin(pose[b, i, 2])
            b01 = -dx * s - dy * c
            b11 = dx * c - dy * s
            v = (b11 * ux - b01 * uy) / dx
            w = (-s * ux + c * uy) / dx
            action[b, i, 0] = saturate(v, vmax)
            action[b, i, 1] = saturate(w, wmax)


@jit
def _blocking_obstacle(b, x, y, gx, gy, obst, nobst, infl, margin, skip_goal_region):
    """The nearest obstacle of env ``b`` within ``margin`` of its detection region whose singular
    disc, grown by ``margin``, cuts the straight segment to the goal ``(x + gx, y + gy)``, and whose
    detection region does not hold the goal (with ``skip_goal_region``); -1 if none."""
    best, best_d = -1, np.inf
    g2 = gx * gx + gy * gy
    for m in range(nobst[b]):
        ox, oy = obst[b, m, O_X] - x, obst[b, m, O_Y] - y
        d = math.sqrt(ox * ox + oy * oy)
        if d > obst[b, m, O_BIG_R] + infl + margin or d >= best_d:
            continue
        if skip_goal_region and (ox - gx) ** 2 + (oy - gy) ** 2 <= (obst[b, m, O_BIG_R] + infl) ** 2:
            continue  # the goal itself lies in this obstacle's region: going round it cannot reach it
        along = min(max((ox * gx + oy * gy) / g2, 0.0), 1.0) if g2 > 0.0 else 0.0
        cx, cy = ox - along * gx, oy - along * gy  # centre minus its nearest point of the segment
        if cx * cx + cy * cy < (obst[b, m, O_R] + infl + margin) ** 2 and along > 0.0:
            best, best_d = m, d
    return best


@jit
def _held_by_another(b, m, x, y, obst, nobst, infl):
    """True when an obstacle other than ``m`` holds ``(x, y)`` in its detection region."""
    for k in range(nobst[b]):
        if k != m:
            ox, oy = obst[b, k, O_X] - x, obst[b, k, O_Y] - y
            reach = obst[b, k, O_BIG_R] + infl
            if ox * ox + oy * oy <= reach * reach:
                return True
    return False


@jit
def _steer(action, b, i, heading_error, v, turn_gain, wmax):
    """Steer to a direction ``heading_error`` away: ``v cos(err)`` ahead (0 facing away), ``w`` proportional."""
    err = wrap_angle(heading_error)
    action[b, i, 0] = v * max(math.cos(err), 0.0)
    action[b, i, 1] = saturate(turn_gain * err, wmax)


@jit_parallel
def _escape_kernel(ids, pose, rec, params, obst, nobst, far, turn_gain, speed, margin, action, side):
    """Replace C1's action by a detour round the blocking obstacle where a robot is far from its
    place-holder and an obstacle blocks the way to it (see :class:`C1EscapePolicy`). ``side`` is each
    robot's detour direction (+1 anticlockwise, -1 clockwise, 0 not detouring), kept while it detours."""
    n = pose.shape[1]
    for q in prange(ids.shape[0]):
        b = ids[q]
        vmax, wmax, infl = params[b, P_VMAX], params[b, P_WMAX], params[b, P_INFLATE]
        for i in range(n):
            x, y, th = pose[b, i, X], pose[b, i, Y], pose[b, i, TH]
            gx, gy = rec[b, i, R_XD] - x, rec[b, i, R_YD] - y
            if gx * gx + gy * gy <= far * far or rec[b, i, R_GAMMA_ROB] > 0.0:
                side[b, i] = 0  # near the place-holder, or another robot close: C1 (its potential) acts
                continue
            # hysteresis: a detour ends only once the way is clear by twice the margin
            m = _blocking_obstacle(b, x, y, gx, gy, obst, nobst, infl, margin * (2.0 if side[b, i] else 1.0), True)
            if m < 0:
                side[b, i] = 0
                clear = _blocking_obstacle(b, x, y, gx, gy, obst, nobst, infl, margin, False) < 0
                if clear and rec[b, i, R_GAMMA_OBS] > 0.0:  # held, with a clear way: straight to the place-holder
                    _steer(action, b, i, math.atan2(gy, gx) - th, speed * vmax, turn_gain, wmax)
                continue
            if _held_by_another(b, m, x, y, obst, nobst, infl):
                continue  # between two obstacles: C1's potential field keeps the clearance
            ox, oy = x - obst[b, m, O_X], y - obst[b, m, O_Y]
            d = math.sqrt(ox * ox + oy * oy)
            if d == 0.0:
                continue
            ux, uy = ox / d, oy / d  # outward unit vector
            if side[b, i] == 0:  # choose the side towards the goal once, then keep it
                side[b, i] = 1 if -uy * gx + ux * gy >= 0.0 else -1
            tx, ty = -uy * side[b, i], ux * side[b, i]
            r_eff, big_r = obst[b, m, O_R] + infl, obst[b, m, O_BIG_R] + infl
            radial = (0.5 * (r_eff + big_r) - d) / (big_r - r_eff)  # > 0 inside the middle of the annulus
            _steer(action, b, i, math.atan2(ty + radial * uy, tx + radial * ux) - th, speed * vmax, turn_gain, wmax)


class _BatchedPolicy:
    """Shared bookkeeping of the batched policies.

    A policy computes an env's action once per simulator state: the state is
    stamped by ``(sim.epochs[b], sim.steps[b])``, so asking twice (or after a
    partial reset of *other* envs) returns the same action and advances no
    internal state twice.
    """

    name = "policy"

    def __init__(self):
        self._stamp = np.zeros((0, 2), dtype=np.int64)
        self._ids = np.zeros(0, dtype=np.int64)  # scratch: the envs whose action is stale
        self._action = np.zeros((0, 0, 2))

    def reset(self, sim: FormationSim, env_ids=None) -> None:
        """Forget the state of the given envs (default: all); call after ``sim.reset``."""
        shape = (sim.n_envs, sim.n_robots)
        if env_ids is None or self._action.shape[:2] != shape:
            self._stamp = np.full((sim.n_envs, 2), -1, dtype=np.int64)
            self._ids = np.empty(sim.n_envs, dtype=np.int64)
            self._action = np.zeros(shape + (2,))
            self._allocate(shape)
        else:
            ids = np.asarray(env_ids, dtype=np.int64)
            self._stamp[ids] = -1
            self._forget(ids)

    def act(self, sim: FormationSim) -> np.ndarray:
        """Actions ``(B, N, 2)`` in physical units for the simulator's current state."""
        if sim.record is None:
            raise RuntimeError("reset the simulator before asking for actions")
        self._check_reset_for(sim)
        count = _restamp(sim.epochs, sim.steps, self._stamp, self._ids)
        if count:
            self._compute(sim, self._ids[:count])
        return self._action.copy()

    def _check_reset_for(self, sim: FormationSim) -> None:
        if self._action.shape[:2] != (sim.n_envs, sim.n_robots):
            raise RuntimeError(f"{type(self).__name__}.reset(sim) must be called for this simulator first")

    def _allocate(self, shape) -> None:
        pass

    def _forget(self, ids) -> None:
        pass

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


@jit
def _restamp(epochs, steps, stamp, ids) -> int:
    """Write the envs whose ``(epoch, step)`` differs from their stamp into ``ids``, stamp them
    with it (their actions are computed next), and return their count."""
    count = 0
    for b in range(epochs.shape[0]):
        if epochs[b] != stamp[b, 0] or steps[b] != stamp[b, 1]:
            stamp[b, 0], stamp[b, 1] = epochs[b], steps[b]
            ids[count] = b
            count += 1
    return count


class C1Policy(_BatchedPolicy):
    """The paper's controller C1: replanned reference (eqs. 8-13) + tracking law (eq. 23).

    State: the replanned reference ``R_a`` per robot and whether it is active.
    :attr:`reference` holds the reference ``(x_r, y_r, th_r, v_r, w_r)`` used
    for the last actions, per robot (columns ``REF_*``).
    """

    name = "c1"

    def __init__(self, gains: C1Gains | None = None):
        super().__init__()
        self.gains = gains if gains is not None else C1Gains()
        if not isinstance(self.gains, C1Gains):
            raise ValueError(f"gains must be a C1Gains, got {type(self.gains).__name__}")
        self._garr = self.gains.array()
        self._c1_calls = bound_pair(_c1_kernel)  # bound to the argument types this policy fixes (_jit.Bound)
        self._allocate((0, 0))

    def _allocate(self, shape) -> None:
        self._ra = np.zeros(shape + (3,))
        self._active = np.zeros(shape, dtype=np.bool_)
        self.reference = np.zeros(shape + (5,))
        # arrays(): one bundle until the next allocation (with the base class's new arrays)
        self._arrays = C1Arrays(
            self._stamp, self._ids, self._garr, self._ra, self._active, self._action, self.reference
        )

    def _forget(self, ids) -> None:
        self._active[ids] = False

    def arrays(self, sim: FormationSim) -> C1Arrays:
        """What :func:`_restamp` and :func:`_c1_kernel` take beside the simulator's arrays, for a
        caller that runs C1 inside a compiled call of its own (``FormationCore.act_observe``), as
        one :class:`C1Arrays`; :meth:`latest` then gives the actions. The same object until a reset
        for another shape of batch replaces the arrays."""
        self._check_reset_for(sim)
        return self._arrays

    def latest(self) -> np.ndarray:
        """The actions computed last (a copy), without looking at the simulator's state."""
        return self._action.copy()

    def state(self, b: int) -> tuple:
        """Env ``b``'s replanning memory and its latest action and reference (copies), for
        :meth:`restore`."""
        return self._ra[b].copy(), self._active[b].copy(), self._action[b].copy(), self.reference[b].copy()

    def restore(self, sim: FormationSim, ids, states) -> None:
        """Give the envs ``ids`` the :meth:`state` s taken with their simulator states, which
        ``sim`` has just restored: the actions stand for the restored step, as they did when taken.
        A state of :class:`C1EscapePolicy` restores its C1 part (C1 keeps no detour)."""
        for b, (ra, active, action, reference) in zip(ids, [st[:4] for st in states], strict=True):
            self._ra[b], self._active[b], self._action[b], self.reference[b] = ra, active, action, reference
            self._stamp[b] = sim.epochs[b], sim.steps[b]

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:
        pick_bound(self._c1_calls, ids.size)(ids, sim.record.pose, sim.record.robot, sim.params, self._arrays)


class C1EscapePolicy(C1Policy):
    """C1 with a scripted way out of the potential-field deadlock (the paper's own open problem).

    Each robot runs C1 (its reference state is kept up to date every step). Where
    a robot is more than ``far`` from its place-holder and an obstacle near it (within
    ``margin`` of its detection region) blocks the way, the robot instead
    follows that obstacle's circle at the middle of the annulus between ``r`` and
    ``R``, on the side of the place-holder chosen when the detour starts (kept until
    it ends): heading error ``err`` to that direction gives
    ``v = speed v_max max(cos err, 0)`` and ``w = turn_gain err`` (saturated). An
    obstacle blocks when its singular disc grown by ``margin`` cuts the straight
    segment to the place-holder. A robot that is far, held by an obstacle and has a
    clear way heads straight for its place-holder instead (C1's replanned reference
    can have drifted behind the obstacle). Once no obstacle blocks by twice that
    margin (hysteresis) and none holds the robot, or it is near its place-holder
    again, C1 takes over. While
    another robot or another obstacle's detection region is close, C1 acts (its
    potential field keeps the clearance); the evaluation counts any collision.

    :param far: distance to the place-holder beyond which a held robot detours, m.
    :param turn_gain: proportional gain from heading error to ``w``, 1/s.
    :param speed: fraction of ``v_max`` used on the detour.
    :param margin: growth of the singular disc in the blocking test, m.
    :ivar side: ``(B, N)`` int, each robot's detour direction at the last step (0: none).
    """

    name = "c1_escape"

    def __init__(
        self,
        gains: C1Gains | None = None,
        far: float = 0.5,
        turn_gain: float = 4.0,
        speed: float = 0.5,
        margin: float = 0.05,
    ):
        super().__init__(gains)
        self.far = check_number("far", far, low=0.0, low_open=True)
        self.turn_gain = check_number("turn_gain", turn_gain, low=0.0, low_open=True)
        self.speed = check_number("speed", speed, low=0.0, high=1.0, low_open=True)
        self.margin = check_number("margin", margin, low=0.0)

    def _allocate(self, shape) -> None:
        super()._allocate(shape)
        self.side = np.zeros(shape, dtype=np.int64)

    def _forget(self, ids) -> None:
        super()._forget(ids)
        self.side[ids] = 0

    def state(self, b: int) -> tuple:
        """C1's :meth:`~C1Policy.state` of env ``b``, and each robot's detour side after it (a copy)."""
        return (*super().state(b), self.side[b].copy())

    def restore(self, sim: FormationSim, ids, states) -> None:
        """:meth:`C1Policy.restore`, with the detour sides (a C1 state without them: no detour)."""
        super().restore(sim, ids, [st[:4] for st in states])
        for b, st in zip(ids, states, strict=True):
            self.side[b] = st[4] if len(st) == 5 else 0

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:
        super()._compute(sim, ids)
        obst, nobst = sim.obstacle_table
        pick(_escape_kernel, ids.size)(
            ids,
            sim.record.pose,
            sim.record.robot,
            sim.params,
            obst,
            nobst,
            self.far,
            self.turn_gain,
            self.speed,
            self.margin,
            self._action,
            self.side,
        )


class C2Policy(_BatchedPolicy):
    """The paper's comparison controller C2 (consensus tracking, ignores obstacles)."""

    name = "c2"

    def __init__(self, gains: C2Gains | None = None):
        super().__init__()
        self.gains = gains if gains is not None else C2Gains()
        if not isinstance(self.gains, C2Gains):
            raise ValueError(f"gains must be a C2Gains, got {type(self.gains).__name__}")

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:
        pick(_c2_kernel, ids.size)(
            ids,
            sim.record.pose,
            sim.record.team,
            sim.offsets,
            sim.params,
            self.gains.k,
            self.gains.lookahead,
            self._action,
        )


class ZeroPolicy(_BatchedPolicy):
    """Stand still: ``(v, w) = (0, 0)`` for every robot (the floor any policy must beat)."""

    name = "zero"

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:
        self._action[ids] = 0.0


class RandomPolicy(_BatchedPolicy):
    """Uniform random ``(v, w)`` within the limits, from a generator seeded at :meth:`reset`.

    :param seed: seed of the policy's own generator (never the global numpy state).
    """

    name = "random"

    def __init__(self, seed: int = 0):
        super().__init__()
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, sim: FormationSim, env_ids=None) -> None:
        super().reset(sim, env_ids)
        if env_ids is None:
            self.rng = np.random.default_rng(self.seed)

    def _compute(self, sim: FormationSim, ids: np.ndarray) -> None:
        lim = sim.limits[ids][:, None, :]
        self._action[ids] = self.rng.uniform(-1.0, 1.0, (ids.size, sim.n_robots, 2)) * lim
