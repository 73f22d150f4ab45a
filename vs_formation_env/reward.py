"""The reward of the task (decision 3 of ``docs/design.md``), from one step's record.

Reward of robot i at a control step:
``-(tracking_weight * e_i + min(Gamma_i, gamma_cap)) * dt + progress_weight * s' * dt / N``
``- collision_penalty`` if robot i collided during the step, with ``e_i`` robot i's tracking term
of F_obj (eq. 39), ``Gamma_i`` its potential (eq. 7) and ``s'`` the path-parameter rate (eqs. 14-20).
A failed robot gets the progress term only (its terms have left F_obj).
"""

from __future__ import annotations

from typing import NamedTuple

from ._jit import jit
from .record import P_DT, R_E, R_FAILED, R_GAMMA_OBS, R_GAMMA_ROB, T_SDOT


class RewardWeights(NamedTuple):
    """The reward's weights (the ``EnvOptions`` fields of the same names), as one bundle for the kernels."""

    tracking_weight: float
    gamma_cap: float
    progress_weight: float
    collision_penalty: float


@jit
def _reward_kernel(record, params, weights, rewards):
    """``rewards[b, i]`` of the step whose record is ``record`` (a ``RecordArrays``), see the module docstring."""
    robot, team, collided = record.robot, record.team, record.collided
    B, n = collided.shape
    for b in range(B):
        dt = params[b, P_DT]
        progress = weights.progress_weight / n * team[b, T_SDOT]
        for i in range(n):
            if robot[b, i, R_FAILED] != 0.0:  # a failed robot's terms have left F_obj
                rewards[b, i] = progress * dt
            else:
                gamma = min(robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB], weights.gamma_cap)
                rewards[b, i] = (progress - weights.tracking_weight * robot[b, i, R_E] - gamma) * dt
            if collided[b, i]:
                rewards[b, i] -= weights.collision_penalty
