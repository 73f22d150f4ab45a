"""The data contract: column layouts of every batched array, and :class:`StepRecord`.

The simulator, the controllers, the observation builder, the metrics and the
faces exchange plain float arrays with a leading batch axis. This module is
the one place that says what each column of each array means, so a reader of
any kernel can look a column up here, and a new quantity is added here first.

=========== ==================== ==========================================================
array       shape                columns
=========== ==================== ==========================================================
params      ``(B, N_PARAMS)``    ``P_*``: one env's numbers (dt, limits, law, radii, ...)
pose        ``(B, N, 3)``        ``X, Y, TH``: robot pose, m, m, rad
obstacles   ``(B, M, 6)``        ``O_X, O_Y, O_R, O_BIG_R, O_VX, O_VY``: centre, radii, velocity
robot       ``(B, N, N_ROBOT)``  ``R_*``: per-robot quantities of one state
team        ``(B, N_TEAM)``      ``T_*``: per-env (team) quantities of one state
reference   ``(B, N, 5)``        ``REF_*``: C1's reference ``(x_r, y_r, th_r, v_r, w_r)``
=========== ==================== ==========================================================

Symbols and equation numbers are those of ``docs/model.md``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# fmt: off  (the column tables are laid out by hand, one comment per group)
# ---- params: one env's numbers ---------------------------------------------------------------
(
    P_DT,
    P_SUBSTEPS,
    P_VMAX,
    P_WMAX,
    P_LAW,
    P_ALPHA,
    P_K,
    P_NORMALISED,
    P_INFLATE,
    P_BODY,
    P_ROBOT_R,
    P_ROBOT_BIG_R,
    P_S_END,
    P_MOVING,  # 1 when some obstacle moves
    P_DELAY,  # actuation delay, control periods
    P_ACT_MUL,  # std of the multiplicative actuation noise
    P_ACT_ADD,  # std of the additive actuation noise, as a fraction of (v_max, w_max)
    P_SENSE_RANGE,  # sensing range, m (inf: unlimited)
    P_SENSE_NOISE,  # std of the sensed positions, m
    P_C1_SENSED,  # 1 when C1's potential is the sensed one
    P_FAILURES,  # 1 when some robot is scheduled to fail
) = range(21)
N_PARAMS = 21

# ---- pose and obstacle columns ----------------------------------------------------------------
X, Y, TH = range(3)
O_X, O_Y, O_R, O_BIG_R, O_VX, O_VY = range(6)  # centre, radii, velocity of the centre
N_OBSTACLE_COLS = 6
#: the motion table (the simulator's own): start centre, drift, amplitude, omega, phase
(M_X, M_Y, M_VX, M_VY, M_AX, M_AY, M_OMEGA, M_PHASE) = range(8)
N_MOTION_COLS = 8

# ---- robot: per-robot quantities of one state -------------------------------------------------
(
    R_XD,
    R_YD,
    R_THD,
    R_VD,
    R_WD,  # desired pose and velocities (eqs. 3-4)
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_GX,
    R_GY,  # Gamma from obstacles / robots, grad of their sum (eqs. 5-7)
    R_ETA,  # 1 inside some detection region (eq. 11)
    R_XI_X,
    R_XI_Y,
    R_XI_TH,  # formation error in the body frame (eq. 15)
    R_E,  # robot's tracking term of F_obj (eq. 39)
    R_CLEAR_OBS,
    R_CLEAR_OBS_BODY,  # min over obstacles of d - r, and d - r - body
    R_CLEAR_ROB,
    R_CLEAR_ROB_BODY,  # min over robots of d - robot_r, and d - 2 body
    R_COLLIDED,  # 1 when in collision under the collision model
    R_FAILED,  # 1 once the robot has failed (frozen)
) = range(20)
N_ROBOT_COLS = 20

# ---- team: per-env quantities of one state ----------------------------------------------------
(T_S, T_SDOT, T_V, T_F, T_FOBJ, T_X0, T_Y0, T_TH0, T_VX0, T_VY0, T_W0, T_AT_END) = range(12)
N_TEAM_COLS = 12

# ---- reference: C1's replanned reference per robot --------------------------------------------
REF_X, REF_Y, REF_TH, REF_V, REF_W = range(5)
N_REF_COLS = 5
# fmt: on

#: The reward's terms, the columns of the ``(B, N, len(REWARD_TERMS))`` terms arrays (``reward.py``).
REWARD_TERMS = ("tracking", "gamma", "progress", "collision")


class RecordArrays(NamedTuple):
    """The arrays of one :class:`StepRecord`, as one bundle for the kernels (the step kernel fills
    one; the controllers, the reward, the clock and the observation read one). Fields as there."""

    robot: np.ndarray
    team: np.ndarray
    collided: np.ndarray
    pose: np.ndarray
    action: np.ndarray
    t: np.ndarray
    steps: np.ndarray


class StepRecord:
    """The quantities of one batched state, computed once (read-only arrays).

    :ivar robot: ``(B, N, N_ROBOT_COLS)``, columns ``R_*``.
    :ivar team: ``(B, N_TEAM_COLS)``, columns ``T_*``.
    :ivar collided: ``(B, N)`` bool: robot i was in collision at some substep of the step.
    :ivar pose: ``(B, N, 3)`` poses after the step.
    :ivar action: ``(B, N, 2)`` the applied (saturated) ``(v, w)`` of the step.
    :ivar t: ``(B,)`` time, s.
    :ivar steps: ``(B,)`` control steps since the reset.

    The properties below name the columns; shapes are ``(B, N)`` per robot and
    ``(B,)`` per env unless noted.
    """

    __slots__ = ("robot", "team", "collided", "pose", "action", "t", "steps")

    def __init__(self, robot, team, collided, pose, action, t, steps):
        self.robot, self.team, self.collided = robot, team, collided
        self.pose, self.action, self.t, self.steps = pose, action, t, steps
        for arr in (robot, team, collided, pose, action, t, steps):
            arr.setflags(write=False)

    @staticmethod
    def empty(n_envs: int, n_robots: int) -> RecordArrays:
        """Uninitialised arrays for a record of B envs and N robots."""
        B, N = n_envs, n_robots
        return RecordArrays(
            np.empty((B, N, N_ROBOT_COLS)),
            np.empty((B, N_TEAM_COLS)),
            np.empty((B, N), dtype=np.bool_),
            np.empty((B, N, 3)),
            np.empty((B, N, 2)),
            np.empty(B),
            np.empty(B, dtype=np.int64),
        )

    def arrays(self) -> RecordArrays:
        """The record's arrays (read-only) as one bundle."""
        return RecordArrays(self.robot, self.team, self.collided, self.pose, self.action, self.t, self.steps)

    # per robot ------------------------------------------------------------------------
    @property
    def desired_pose(self) -> np.ndarray:
        """``(x_di, y_di, th_di)`` (eqs. 3-4), ``(B, N, 3)``."""
        return self.robot[:, :, R_XD : R_THD + 1]

    @property
    def desired_velocity(self) -> np.ndarray:
        """``(v_di, w_di)`` (eq. 4) at the current ``s'``, ``(B, N, 2)``."""
        return self.robot[:, :, R_VD : R_WD + 1]

    @property
    def gamma_obstacles(self) -> np.ndarray:
        """``Gamma_i`` from the static obstacles (eq. 5)."""
        return self.robot[:, :, R_GAMMA_OBS]

    @property
    def gamma_robots(self) -> np.ndarray:
        """``Gamma_i`` from the other robots, each a round obstacle."""
        return self.robot[:, :, R_GAMMA_ROB]

    @property
    def gamma(self) -> np.ndarray:
        """``Gamma_i``: obstacles plus robots."""
        return self.robot[:, :, R_GAMMA_OBS] + self.robot[:, :, R_GAMMA_ROB]

    @property
    def grad_gamma(self) -> np.ndarray:
        """``dGamma_i / d(x_i, y_i)`` (eq. 7), ``(B, N, 2)``."""
        return self.robot[:, :, R_GX : R_GY + 1]

    @property
    def eta(self) -> np.ndarray:
        """``eta_i`` (eq. 11): True inside some detection region."""
        return self.robot[:, :, R_ETA] != 0.0

    @property
    def formation_error(self) -> np.ndarray:
        """``(xi_x, xi_y, xi_th)`` (eq. 15): desired minus actual, in the robot frame, ``(B, N, 3)``."""
        return self.robot[:, :, R_XI_X : R_XI_TH + 1]

    @property
    def tracking_term(self) -> np.ndarray:
        """Robot i's term of F_obj (eq. 39): ``dx^2 + dy^2 + sin^2(dth/2)``."""
        return self.robot[:, :, R_E]

    @property
    def obstacle_clearance(self) -> np.ndarray:
        """``min_m (d_im - r_m)``: centre to singular radius, m (inf without obstacles)."""
        return self.robot[:, :, R_CLEAR_OBS]

    @property
    def obstacle_body_clearance(self) -> np.ndarray:
        """``min_m (d_im - r_m - body_radius)``, m."""
        return self.robot[:, :, R_CLEAR_OBS_BODY]

    @property
    def robot_clearance(self) -> np.ndarray:
        """``min_j (d_ij - robot_r)``, m (inf for a single robot)."""
        return self.robot[:, :, R_CLEAR_ROB]

    @property
    def robot_body_clearance(self) -> np.ndarray:
        """``min_j (d_ij - 2 body_radius)``, m."""
        return self.robot[:, :, R_CLEAR_ROB_BODY]

    @property
    def in_collision(self) -> np.ndarray:
        """True where robot i is in collision now, under the scenario's collision model."""
        return self.robot[:, :, R_COLLIDED] != 0.0

    @property
    def failed(self) -> np.ndarray:
        """True where robot i has failed (it stands still from its failure time on)."""
        return self.robot[:, :, R_FAILED] != 0.0

    # per env --------------------------------------------------------------------------
    @property
    def s(self) -> np.ndarray:
        """Path parameter ``s`` (eq. 3)."""
        return self.team[:, T_S]

    @property
    def sdot(self) -> np.ndarray:
        """``s'`` of the path law at this state (0 once ``s`` reached the path end)."""
        return self.team[:, T_SDOT]

    @property
    def V(self) -> np.ndarray:
        """Formation error ``V`` (eq. 14)."""
        return self.team[:, T_V]

    @property
    def F(self) -> np.ndarray:
        """``F = sum_i Gamma_i`` (defined with P2, Sec. 3.4)."""
        return self.team[:, T_F]

    @property
    def f_obj(self) -> np.ndarray:
        """``F_obj`` (eq. 39), unclipped."""
        return self.team[:, T_FOBJ]

    @property
    def at_end(self) -> np.ndarray:
        """True where ``s`` has reached the path's end (the structure stops there)."""
        return self.team[:, T_AT_END] != 0.0

    @property
    def centre_pose(self) -> np.ndarray:
        """``(x0, y0, th0)`` of the structure's centre, ``(B, 3)``."""
        return self.team[:, T_X0 : T_TH0 + 1]

    @property
    def centre_velocity(self) -> np.ndarray:
        """``(x0', y0', th0')``: time derivatives at the current ``s'``, ``(B, 3)``."""
        return self.team[:, T_VX0 : T_W0 + 1]

    def copy(self) -> StepRecord:
        return StepRecord(*(a.copy() for a in self.arrays()))
