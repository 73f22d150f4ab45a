"""The info entries every face reports: their names (:data:`ROBOT_INFO_KEYS`,
:data:`TEAM_INFO_KEYS`, and at an episode's end :data:`EPISODE_INFO_KEYS`) and how they are read
from a :class:`~vs_formation_env.record.StepRecord` and C1's reference."""

from __future__ import annotations

import operator

import numpy as np

from ._jit import Bound, jit
from .metrics import METRIC_NAMES, TRAJECTORY_HASH
from .record import (
    R_CLEAR_OBS,
    R_CLEAR_ROB,
    R_E,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_THD,
    R_XD,
    R_XI_TH,
    R_XI_X,
    REF_X,
    REWARD_TERMS,
    T_AT_END,
    T_F,
    T_FOBJ,
    T_S,
    T_SDOT,
    T_V,
    StepRecord,
)

#: Each robot's info entries, a number or a fixed-shape float array each (no ``None``, no nested
#: dict), so that every RL stack can stack them into tensors: ``pose``, ``desired_pose``
#: (x_di, y_di, theta_di of eq. 17), ``reference_pose`` (C1's replanned reference, eq. 26),
#: ``formation_error`` (xi of eq. 19), each ``(3,)``; ``gamma`` (Gamma_i, eq. 7),
#: ``tracking_term`` (e_i of F_obj, eq. 39), the clearances to the nearest obstacle disc and
#: robot (``inf`` when there is nothing to be clear of), ``collided``; the reward's terms of the
#: step by name, ``reward_tracking``, ``reward_gamma``, ``reward_progress``, ``reward_collision``
#: (:data:`~vs_formation_env.reward.REWARD_TERMS`; they sum to the reward), and ``cost``, the
#: safety cost of constrained RL (1.0 at a step in which the robot collided or ends within the
#: shield clearance of a collision, else 0.0).
ROBOT_INFO_KEYS = (
    "pose",
    "desired_pose",
    "reference_pose",
    "gamma",
    "formation_error",
    "tracking_term",
    "obstacle_clearance",
    "robot_clearance",
    "collided",
    *(f"reward_{name}" for name in REWARD_TERMS),
    "cost",
)
#: The last of :data:`ROBOT_INFO_KEYS`: the outcome of the step for each robot.
OUTCOME_INFO_KEYS = ROBOT_INFO_KEYS[ROBOT_INFO_KEYS.index("collided") + 1 :]
#: The per-robot numbers of :func:`info_values`, in order.
NUMBER_KEYS = ("gamma", "tracking_term", "obstacle_clearance", "robot_clearance", *OUTCOME_INFO_KEYS)
_PER_ROBOT = len(NUMBER_KEYS)
#: The team's info entries (the same for every robot): F_obj, V and F of eq. 39 (unclipped), the
#: path parameter s, its rate s', the time t, and whether s has reached the path's end.
TEAM_INFO_KEYS = ("team_f_obj", "team_V", "team_F", "team_s", "team_sdot", "team_t", "team_at_end")
_TEAM_COLUMNS = (T_FOBJ, T_V, T_F, T_S, T_SDOT)
_team_columns = operator.itemgetter(*_TEAM_COLUMNS)  # a record row's values of those columns, in order
_TEAM_COLUMN_INDEX = np.array(_TEAM_COLUMNS, dtype=np.int64)  # the same, for a kernel
#: The entries of ``info["formation"]``, the record of an episode that the batched faces (the SB3
#: VecEnv, the Gymnasium VectorEnv) add at the step that ends it (``EpisodeMetrics.summary``): the
#: run's metrics (:data:`~vs_formation_env.metrics.METRIC_NAMES`, numbers) and ``trajectory_hash``,
#: 32 hex digits (``metrics.TrajectoryHash``: two episodes with the same hash went the same way bit
#: for bit). It is a string, so it is there and not among the per-step entries above, which are
#: numbers for every stack to stack. The SB3 VecEnv gives the entries of the env that ended as a
#: dict; the VectorEnv gives each as an array over its sub-envs, the hashes as an object array (as
#: Gymnasium batches a string) with None where the sub-env did not end.
EPISODE_INFO_KEYS = (*METRIC_NAMES, TRAJECTORY_HASH)


def info_call() -> Bound:
    """The info kernel bound for one owner (:func:`info_values`' ``call``)."""
    return Bound(_info_kernel)


def info_values(
    rec: StepRecord, reference: np.ndarray, terms: np.ndarray, cost: np.ndarray, b: int, call=None
) -> tuple:
    """Env ``b``'s info entries for a one-env face, from one compiled copy of the record's columns
    (cheaper than picking the entries out of the record one by one):

    * the ``(3,)`` vectors, robot by robot: ``pose``, ``desired_pose``, ``reference_pose``,
      ``formation_error`` of robot 0, then of robot 1, ... (rows of one fresh array);
    * the numbers, robot by robot: :data:`NUMBER_KEYS`;
    * the team entries (:func:`team_info`).

    :param reference: ``(B, N, 5)`` C1's reference; ``terms``, ``cost``: the reward's terms
        ``(B, N, len(REWARD_TERMS))`` and the safety cost ``(B, N)`` of the step; ``call``: an
        owner's :func:`info_call`, whose arguments keep their types (a core's); default: through
        numba's dispatcher.
    """
    n, k = rec.pose.shape[1], _PER_ROBOT
    vectors, numbers = np.empty((4 * n, 3)), np.empty(k * n + len(_TEAM_COLUMNS) + 1)
    kernel = call if call is not None else _info_kernel
    kernel(rec.pose, rec.robot, rec.team, rec.t, reference, terms, cost, _TEAM_COLUMN_INDEX, b, vectors, numbers)
    numbers = numbers.tolist()
    return list(vectors), numbers[: k * n], _team_entries(numbers[k * n :], rec.team.item(b, T_AT_END) != 0.0)


@jit
def _info_kernel(pose, robot, team, t, reference, terms, cost, team_columns, b, vectors, numbers):
    # the record's arrays one by one: a one-env face calls this at every step, and a whole bundle
    # would be built and unboxed for four of its arrays
    n, k, n_terms = pose.shape[1], 5 + terms.shape[2], terms.shape[2]
    for i in range(n):
        for c in range(3):
            vectors[4 * i, c] = pose[b, i, c]
            vectors[4 * i + 1, c] = robot[b, i, R_XD + c]
            vectors[4 * i + 2, c] = reference[b, i, REF_X + c]
            vectors[4 * i + 3, c] = robot[b, i, R_XI_X + c]
        numbers[k * i] = robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB]
        numbers[k * i + 1] = robot[b, i, R_E]
        numbers[k * i + 2] = robot[b, i, R_CLEAR_OBS]
        numbers[k * i + 3] = robot[b, i, R_CLEAR_ROB]
        for q in range(n_terms):
            numbers[k * i + 4 + q] = terms[b, i, q]
        numbers[k * i + 4 + n_terms] = cost[b, i]
    for c in range(team_columns.size):
        numbers[k * n + c] = team[b, team_columns[c]]
    numbers[k * n + team_columns.size] = t[b]


def _team_entries(values: list, at_end: bool) -> dict:
    """The :data:`TEAM_INFO_KEYS` dict of the record columns ``_TEAM_COLUMNS`` and the time
    (``values``, Python numbers), and whether ``s`` reached the path's end."""
    return dict(zip(TEAM_INFO_KEYS, (*values, at_end), strict=True))


def team_info(rec: StepRecord, b: int) -> dict:
    """The :data:`TEAM_INFO_KEYS` of env ``b`` of a step record, as Python numbers."""
    row = rec.team[b].tolist()
    return _team_entries([*_team_columns(row), rec.t.item(b)], row[T_AT_END] != 0.0)


def batch_info(
    rec: StepRecord, reference: np.ndarray, terms: np.ndarray, cost: np.ndarray, b: int | None = None
) -> dict:
    """Every env's info entries (:data:`ROBOT_INFO_KEYS` shaped ``(B, N, ...)``,
    :data:`TEAM_INFO_KEYS` shaped ``(B,)``), fresh arrays, for the batched faces; with ``b``,
    env ``b``'s alone (robot entries ``(N, ...)``, team entries as Python numbers).

    :param reference: ``(B, N, 5)`` C1's reference, columns ``REF_*``; ``terms``, ``cost``: as
        in :func:`info_values`."""
    at = slice(None) if b is None else b
    robot, ref = rec.robot[at], reference[at]
    out = {
        "pose": rec.pose[at].copy(),
        "desired_pose": robot[..., R_XD : R_THD + 1].copy(),
        "reference_pose": ref[..., :3].copy(),
        "gamma": robot[..., R_GAMMA_OBS] + robot[..., R_GAMMA_ROB],
        "formation_error": robot[..., R_XI_X : R_XI_TH + 1].copy(),
        "tracking_term": robot[..., R_E].copy(),
        "obstacle_clearance": robot[..., R_CLEAR_OBS].copy(),
        "robot_clearance": robot[..., R_CLEAR_ROB].copy(),
        "collided": rec.collided[at].copy(),
    }
    for q, name in enumerate(REWARD_TERMS):
        out[f"reward_{name}"] = terms[at][..., q].copy()
    out["cost"] = cost[at].copy()
    if b is not None:
        out.update(team_info(rec, b))
        return out
    team = rec.team
    for k, c in zip(TEAM_INFO_KEYS, _TEAM_COLUMNS, strict=False):
        out[k] = team[:, c].copy()
    out["team_t"] = rec.t.astype(np.float64)
    out["team_at_end"] = team[:, T_AT_END] != 0.0
    return out
