"""The per-robot observation: its layout (named slices, defined once) and its batched builder.

Every robot sees a vector of the same size whatever N, so one shared policy
serves all robots. All positions are in the robot's own frame (x ahead,
y to the left). Values are clipped into the documented bounds, so an
observation is always inside its Box (and never NaN).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import prange

from ._jit import Bound, bound_pair, jit, jit_parallel, pick, pick_bound
from .disturbances import STREAM_SENSE_OBSTACLE, STREAM_SENSE_ROBOT, sense
from .dynamics import saturate as _clip
from .dynamics import to_body
from .potential import gamma_term
from .record import (
    O_BIG_R,
    O_R,
    O_VX,
    O_VY,
    O_X,
    O_Y,
    P_INFLATE,
    P_ROBOT_BIG_R,
    P_ROBOT_R,
    P_S_END,
    P_SENSE_NOISE,
    P_SENSE_RANGE,
    P_VMAX,
    P_WMAX,
    R_FAILED,
    R_VD,
    R_WD,
    R_XI_TH,
    R_XI_X,
    R_XI_Y,
    REF_TH,
    REF_V,
    REF_W,
    REF_X,
    REF_Y,
    T_S,
    T_SDOT,
    TH,
    StepRecord,
    X,
    Y,
)

if TYPE_CHECKING:
    from .sim import FormationSim

#: Positions and errors are clipped to +-POS_RANGE m.
POS_RANGE = 10.0
#: Velocities are clipped to +-VEL_FACTOR times the robot's limit.
VEL_FACTOR = 10.0
#: Radii are clipped to [0, RADIUS_RANGE] m.
RADIUS_RANGE = 10.0
#: Entries per listed neighbour (obstacle or robot): x, y, r, R, min(Gamma, cap), mask.
NEIGHBOUR_SIZE = 6
#: The parts of the vector, in order, with their sizes (the neighbour lists' sizes depend on K).
_FIXED_PARTS = (
    ("formation_error", 4),
    ("reference_error", 4),
    ("desired_velocity", 2),
    ("reference_velocity", 2),
    ("last_action", 2),
    ("progress", 1),
    ("sdot", 1),
)


class LayoutArgs(NamedTuple):
    """An :class:`ObsLayout` as the observation kernel reads it."""

    offsets: np.ndarray  #: start of each part of ``PART_NAMES`` (-1: absent), int64
    k_obstacles: int
    k_robots: int
    gamma_cap: float


@dataclass(frozen=True)
class ObsLayout:
    """Where each quantity sits in a robot's observation vector.

    :param k_obstacles: the K nearest obstacles listed (zero-padded, with a mask).
    :param k_robots: the K nearest other robots listed.
    :param include_c1_action: append the scripted C1 action for this robot.
    :param gamma_cap: the cap on the Gamma entries.
    :param dynamics: append each listed obstacle's velocity and each listed robot's failed flag
        (for moving obstacles and robot failures, ``docs/beyond_the_paper.md``).
    """

    k_obstacles: int = 4
    k_robots: int = 3
    include_c1_action: bool = False
    gamma_cap: float = 10.0
    dynamics: bool = False

    @functools.cached_property
    def slices(self) -> Mapping[str, slice]:
        """Name -> slice into the vector, in order (computed once per layout: do not modify it)."""
        sizes = list(_FIXED_PARTS) + [
            ("obstacles", NEIGHBOUR_SIZE * self.k_obstacles),
            ("robots", NEIGHBOUR_SIZE * self.k_robots),
        ]
        if self.include_c1_action:
            sizes.append(("c1_action", 2))
        if self.dynamics:
            sizes += [("obstacle_velocity", 2 * self.k_obstacles), ("robot_failed", self.k_robots)]
        out, at = {}, 0
        for name, n in sizes:
            out[name] = slice(at, at + n)
            at += n
        return out

    @functools.cached_property
    def size(self) -> int:
        """Entries per robot."""
        return list(self.slices.values())[-1].stop

    @functools.cached_property
    def kernel_args(self) -> LayoutArgs:
        """What the observation kernel needs of the layout, as one :class:`LayoutArgs`."""
        return LayoutArgs(self.offsets, self.k_obstacles, self.k_robots, float(self.gamma_cap))

    @functools.cached_property
    def offsets(self) -> np.ndarray:
        """Start index of each part of ``PART_NAMES`` (-1: absent), read-only: what the kernel writes through."""
        sl = self.slices
        out = np.array([sl[name].start if name in sl else -1 for name in PART_NAMES], dtype=np.int64)
        out.setflags(write=False)
        return out

    def bounds(self, v_max: float, w_max: float) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` float32 arrays of the observation Box for these robot limits."""
        lo, hi = np.zeros(self.size, np.float32), np.zeros(self.size, np.float32)
        sl = self.slices

        def put(name, low, high):
            lo[sl[name]], hi[sl[name]] = low, high

        err = np.array([POS_RANGE, POS_RANGE, 1.0, 1.0])
        put("formation_error", -err, err)
        put("reference_error", -err, err)
        vel = VEL_FACTOR * np.array([v_max, w_max])
        put("desired_velocity", -vel, vel)
        put("reference_velocity", -vel, vel)
        put("last_action", -np.array([v_max, w_max]), np.array([v_max, w_max]))
        put("progress", 0.0, 1.0)
        put("sdot", -1.0, 1.0)
        neighbour_lo = np.tile([-POS_RANGE, -POS_RANGE, 0.0, 0.0, 0.0, 0.0], self.k_obstacles + self.k_robots)
        neighbour_hi = np.tile(
            [POS_RANGE, POS_RANGE, RADIUS_RANGE, RADIUS_RANGE, self.gamma_cap, 1.0], self.k_obstacles + self.k_robots
        )
        lo[sl["obstacles"].start : sl["robots"].stop] = neighbour_lo
        hi[sl["obstacles"].start : sl["robots"].stop] = neighbour_hi
        if self.include_c1_action:
            put("c1_action", -np.array([v_max, w_max]), np.array([v_max, w_max]))
        if self.dynamics:
            put("obstacle_velocity", -VEL_FACTOR * v_max, VEL_FACTOR * v_max)
            put("robot_failed", 0.0, 1.0)
        return lo, hi

    def table(self) -> list[tuple]:
        """Rows ``(index range, name, meaning, unit)`` for the docs."""
        meanings = {
            "formation_error": ("xi_x, xi_y (eq. 15), sin xi_th, cos xi_th: place-holder minus robot", "m, m, -, -"),
            "reference_error": ("e_x, e_y (eq. 21), sin e_th, cos e_th: C1 reference minus robot", "m, m, -, -"),
            "desired_velocity": ("v_d, w_d of the place-holder (eq. 4)", "m/s, rad/s"),
            "reference_velocity": ("v_r, w_r of the C1 reference (eq. 10)", "m/s, rad/s"),
            "last_action": ("the (v, w) applied at the last step (saturated)", "m/s, rad/s"),
            "progress": ("s / s_end", "-"),
            "sdot": ("s' of the path law (eqs. 17, 20)", "-"),
            "obstacles": (
                f"K = {self.k_obstacles} nearest obstacles, each (x, y, r, R, min(Gamma, cap), mask)",
                "m, m, m, m, -, -",
            ),
            "robots": (
                f"K = {self.k_robots} nearest other robots, each (x, y, r, R, min(Gamma, cap), mask)",
                "m, m, m, m, -, -",
            ),
            "c1_action": ("the scripted C1 action for this robot (option)", "m/s, rad/s"),
            "obstacle_velocity": (
                "each listed obstacle's velocity in the robot frame, 0 for an empty slot (option)",
                "m/s",
            ),
            "robot_failed": ("1 for each listed robot that has failed (option)", "-"),
        }
        rows = []
        for name, sl in self.slices.items():
            meaning, unit = meanings[name]
            span = f"{sl.start}" if sl.stop - sl.start == 1 else f"{sl.start}-{sl.stop - 1}"
            rows.append((span, name, meaning, unit))
        return rows


@jit
def _next_nearest(points, count, x, y, exclude, after_d2, after):
    """The row of ``points[:count]`` (columns 0, 1) nearest to ``(x, y)`` that comes after row
    ``after`` at squared distance ``after_d2``, in the order of (squared distance, row), skipping
    row ``exclude``: ``(row, its squared distance)``, ``(-1, inf)`` when none is left.

    Called from ``(-1, -1.0)`` on, each call gives the next nearest row: the rows nearest first,
    ties to the lower row. It walks the rows once per call and allocates nothing (the observation
    kernel asks for a few neighbours of every robot at every step)."""
    best, best_d2 = -1, np.inf
    for m in range(count):
        if m != exclude:
            d2 = (points[m, 0] - x) ** 2 + (points[m, 1] - y) ** 2
            if (d2 > after_d2 or (d2 == after_d2 and m > after)) and d2 < best_d2:
                best, best_d2 = m, d2
    return best, best_d2


# indices into ObsLayout.offsets()
PART_NAMES = tuple(name for name, _ in _FIXED_PARTS) + (
    "obstacles",
    "robots",
    "c1_action",
    "obstacle_velocity",
    "robot_failed",
)
(_FORM, _REF, _VD, _VR, _LAST, _PROG, _SDOT, _OBST, _ROB, _C1, _OVEL, _RFAIL) = range(len(PART_NAMES))


@jit
def _neighbour(o, at, c, s, ox, oy, r, R, gamma_cap):
    """Write one neighbour (relative position ``(ox, oy)`` in the world frame) at ``o[at:at+6]``."""
    bx, by = to_body(c, s, ox, oy)
    o[at] = _clip(bx, POS_RANGE)
    o[at + 1] = _clip(by, POS_RANGE)
    o[at + 2] = min(r, RADIUS_RANGE)
    o[at + 3] = min(R, RADIUS_RANGE)
    o[at + 4] = min(gamma_term(-ox, -oy, r, R)[0], gamma_cap)
    o[at + 5] = 1.0


@jit
def _own_terms(o, off, robot, team, params, reference, last_action, b, i, c, s, x, y, th):
    """The robot's own entries: formation and reference errors, velocities, last action, progress."""
    vmax, wmax = params[b, P_VMAX], params[b, P_WMAX]
    at = off[_FORM]
    o[at] = _clip(robot[b, i, R_XI_X], POS_RANGE)
    o[at + 1] = _clip(robot[b, i, R_XI_Y], POS_RANGE)
    o[at + 2], o[at + 3] = math.sin(robot[b, i, R_XI_TH]), math.cos(robot[b, i, R_XI_TH])
    at = off[_REF]
    ex, ey = to_body(c, s, reference[b, i, REF_X] - x, reference[b, i, REF_Y] - y)
    o[at] = _clip(ex, POS_RANGE)
    o[at + 1] = _clip(ey, POS_RANGE)
    eth = reference[b, i, REF_TH] - th
    o[at + 2], o[at + 3] = math.sin(eth), math.cos(eth)
    o[off[_VD]] = _clip(robot[b, i, R_VD], VEL_FACTOR * vmax)
    o[off[_VD] + 1] = _clip(robot[b, i, R_WD], VEL_FACTOR * wmax)
    o[off[_VR]] = _clip(reference[b, i, REF_V], VEL_FACTOR * vmax)
    o[off[_VR] + 1] = _clip(reference[b, i, REF_W], VEL_FACTOR * wmax)
    o[off[_LAST]] = _clip(last_action[b, i, 0], vmax)
    o[off[_LAST] + 1] = _clip(last_action[b, i, 1], wmax)
    o[off[_PROG]] = min(max(team[b, T_S] / params[b, P_S_END], 0.0), 1.0)
    o[off[_SDOT]] = _clip(team[b, T_SDOT], 1.0)


@jit_parallel
def _obs_kernel(record, state, reference, c1_action, layout, out):
    """Every robot's observation of the state of ``record`` (a
    :class:`~vs_formation_env.record.RecordArrays`) into ``out``, with the simulator's obstacle
    table, noise keys and parameters from ``state`` (a :class:`~vs_formation_env.sim.SimArrays`),
    C1's ``reference`` and ``c1_action``, at the places of ``layout`` (:class:`LayoutArgs`)."""
    pose, robot, team, steps, last_action = record.pose, record.robot, record.team, record.steps, record.action
    params, obst, nobst, keys = state.params, state.obst, state.nobst, state.keys
    off, k_obs, k_rob, gamma_cap = layout.offsets, layout.k_obstacles, layout.k_robots, layout.gamma_cap
    B, n = pose.shape[0], pose.shape[1]
    for b in prange(B):
        infl = params[b, P_INFLATE]
        sense_range, sigma = params[b, P_SENSE_RANGE], params[b, P_SENSE_NOISE]
        m_count = nobst[b]
        for i in range(n):
            o = out[b, i]
            x, y, th = pose[b, i, X], pose[b, i, Y], pose[b, i, TH]
            c, s = math.cos(th), math.sin(th)
            _own_terms(o, off, robot, team, params, reference, last_action, b, i, c, s, x, y, th)
            # K nearest obstacles, then K nearest other robots, by centre distance; what is out of
            # the sensing range is an empty slot, what is in it is seen with the env's noise
            at, m, d2 = off[_OBST], -1, -1.0
            for q in range(k_obs):
                m, d2 = _next_nearest(obst[b], m_count, x, y, -1, d2, m)
                seen, sx, sy = False, 0.0, 0.0
                if m >= 0:
                    ox, oy = obst[b, m, O_X] - x, obst[b, m, O_Y] - y
                    seen, sx, sy = sense(
                        keys[b],
                        steps[b],
                        i,
                        m,
                        STREAM_SENSE_OBSTACLE,
                        sigma,
                        sense_range,
                        ox,
                        oy,
                        obst[b, m, O_R],
                        np.inf,
                    )
                if seen:
                    r, R = obst[b, m, O_R] + infl, obst[b, m, O_BIG_R] + infl
                    _neighbour(o, at, c, s, sx, sy, r, R, gamma_cap)
                else:
                    o[at : at + NEIGHBOUR_SIZE] = 0.0
                if off[_OVEL] >= 0:
                    vx, vy = to_body(c, s, obst[b, m, O_VX], obst[b, m, O_VY]) if seen else (0.0, 0.0)
                    o[off[_OVEL] + 2 * q] = _clip(vx, VEL_FACTOR * params[b, P_VMAX])
                    o[off[_OVEL] + 2 * q + 1] = _clip(vy, VEL_FACTOR * params[b, P_VMAX])
                at += NEIGHBOUR_SIZE
            rr, rR = params[b, P_ROBOT_R] + infl, params[b, P_ROBOT_BIG_R] + infl
            at, j, d2 = off[_ROB], -1, -1.0
            for q in range(k_rob):
                j, d2 = _next_nearest(pose[b], n, x, y, i, d2, j)
                seen, sx, sy = False, 0.0, 0.0
                if j >= 0:
                    ox, oy = pose[b, j, X] - x, pose[b, j, Y] - y
                    seen, sx, sy = sense(
                        keys[b],
                        steps[b],
                        i,
                        j,
                        STREAM_SENSE_ROBOT,
                        sigma,
                        sense_range,
                        ox,
                        oy,
                        params[b, P_ROBOT_R],
                        np.inf,
                    )
                if seen:
                    _neighbour(o, at, c, s, sx, sy, rr, rR, gamma_cap)
                else:
                    o[at : at + NEIGHBOUR_SIZE] = 0.0
                if off[_RFAIL] >= 0:
                    o[off[_RFAIL] + q] = robot[b, j, R_FAILED] if seen else 0.0
                at += NEIGHBOUR_SIZE
            if off[_C1] >= 0:
                o[off[_C1]] = _clip(c1_action[b, i, 0], params[b, P_VMAX])
                o[off[_C1] + 1] = _clip(c1_action[b, i, 1], params[b, P_WMAX])


def observation_calls() -> tuple[Bound, Bound]:
    """The observation kernel bound for one owner (:func:`build_observations`' ``calls``)."""
    return bound_pair(_obs_kernel)


def build_observations(
    sim: FormationSim,
    record: StepRecord,
    reference: np.ndarray,
    c1_action: np.ndarray,
    layout: ObsLayout,
    calls: tuple[Bound, Bound] | None = None,
) -> np.ndarray:
    """Observations ``(B, N, layout.size)`` float32 for the simulator's current state.

    :param reference: ``(B, N, 5)`` C1 reference ``(x_r, y_r, th_r, v_r, w_r)``.
    :param c1_action: ``(B, N, 2)`` the scripted action (read only with ``include_c1_action``).
    :param calls: an owner's :func:`observation_calls`, whose arguments keep their types (a core's);
        default: through numba's dispatcher, for any arrays.
    """
    out = np.empty((sim.n_envs, sim.n_robots, layout.size), dtype=np.float32)
    kernel = pick_bound(calls, sim.n_envs) if calls is not None else pick(_obs_kernel, sim.n_envs)
    kernel(record.arrays(), sim.arrays(), reference, c1_action, layout.kernel_args, out)
    return out
