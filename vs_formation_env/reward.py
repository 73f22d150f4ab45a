"""The reward of the task (decision 3 of ``docs/design.md``), from one step's record.

Reward of robot i at a control step:
``-(tracking_weight * e_i + min(Gamma_i, gamma_cap)) * dt + progress_weight * s' * dt / N``
``- collision_penalty`` if robot i collided during the step, with ``e_i`` robot i's tracking term
of F_obj (eq. 39), ``Gamma_i`` its potential (eq. 7) and ``s'`` the path-parameter rate (eqs. 14-20).
A failed robot gets the progress term only (its terms have left F_obj).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import Bound, jit
from .record import (
    P_DT,
    P_INFLATE,
    R_CLEAR_OBS,
    R_CLEAR_ROB,
    R_E,
    R_FAILED,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    REWARD_TERMS,
    T_SDOT,
)


class RewardWeights(NamedTuple):
    """The reward's weights (the ``EnvOptions`` fields of the same names), as one bundle for the kernels."""

    tracking_weight: float
    gamma_cap: float
    progress_weight: float
    collision_penalty: float
    #: ``shield_clearance``: a robot this close to a collision costs 1 (:func:`_terms_kernel`)
    shield_clearance: float

    @classmethod
    def of(cls, options) -> RewardWeights:
        """The weights of an ``EnvOptions`` (or of anything with attributes of those names)."""
        return cls(*(float(getattr(options, name)) for name in cls._fields))


#: The reward's terms (``record.REWARD_TERMS``), in the order of the last axis of
#: :func:`reward_terms` and of the ``reward_*`` info entries: ``tracking`` ``-tracking_weight * e_i * dt``, ``gamma``
#: ``-min(Gamma_i, gamma_cap) * dt``, ``progress`` ``progress_weight * s' * dt / N``, ``collision``
#: ``-collision_penalty`` at a step in which robot i collided (else 0). A failed robot's tracking and
#: gamma terms are 0. They sum to the reward up to the rounding of the last bit. The safety cost
#: (the ``cost`` info entry, as Safety-Gymnasium names it) is 1 at a step in which the robot
#: collided or ends within ``shield_clearance`` of a collision, else 0.


@jit
def _robot_terms(robot, team, collided, weights, b, i, n):
    """Robot i's ``(progress, tracking, gamma)`` rates (per second) and collision penalty: the one
    place the reward's maths is written (:func:`_reward_kernel`, :func:`_terms_kernel`)."""
    progress = weights.progress_weight / n * team[b, T_SDOT]
    tracking, gamma = 0.0, 0.0
    if robot[b, i, R_FAILED] == 0.0:  # a failed robot's terms have left F_obj
        tracking = weights.tracking_weight * robot[b, i, R_E]
        gamma = min(robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB], weights.gamma_cap)
    collision = weights.collision_penalty if collided[b, i] else 0.0
    return progress, tracking, gamma, collision


@jit
def _reward_kernel(record, params, weights, rewards):
    """``rewards[b, i]`` of the step whose record is ``record`` (a ``RecordArrays``), see the module docstring."""
    robot, team, collided = record.robot, record.team, record.collided
    B, n = collided.shape
    for b in range(B):
        dt = params[b, P_DT]
        for i in range(n):
            progress, tracking, gamma, collision = _robot_terms(robot, team, collided, weights, b, i, n)
            rewards[b, i] = (progress - tracking - gamma) * dt - collision


@jit
def _near(robot, params, b, i, clearance):
    """Whether robot i of env b is within ``clearance`` of a collision: its centre closer than that
    to the singular radius of an obstacle or another robot, under the scenario's collision model
    (the body model grows every radius by ``P_INFLATE``)."""
    return min(robot[b, i, R_CLEAR_OBS], robot[b, i, R_CLEAR_ROB]) - params[b, P_INFLATE] < clearance


@jit
def _near_kernel(robot, params, clearance, out):
    """``out[b, i]``: :func:`_near` for every robot (the shield's test)."""
    for b in range(out.shape[0]):
        for i in range(out.shape[1]):
            out[b, i] = _near(robot, params, b, i, clearance)


@jit
def _terms_kernel(record, params, weights, terms, cost):
    """``terms[b, i, k]``: term ``REWARD_TERMS[k]`` of robot i's reward at the step of ``record``;
    ``cost[b, i]``: its safety cost, 1.0 when it collided during the step or ends it within
    ``shield_clearance`` of a collision (:func:`_near`), else 0.0."""
    robot, team, collided = record.robot, record.team, record.collided
    B, n = collided.shape
    for b in range(B):
        dt = params[b, P_DT]
        for i in range(n):
            progress, tracking, gamma, collision = _robot_terms(robot, team, collided, weights, b, i, n)
            terms[b, i, 0] = -tracking * dt
            terms[b, i, 1] = -gamma * dt
            terms[b, i, 2] = progress * dt
            terms[b, i, 3] = -collision
            near = collided[b, i] or _near(robot, params, b, i, weights.shield_clearance)
            cost[b, i] = 1.0 if near else 0.0


def terms_call() -> Bound:
    """The terms kernel bound for one owner (:func:`reward_terms`' ``call``)."""
    return Bound(_terms_kernel)


def reward_terms(record, params: np.ndarray, weights: RewardWeights, call=None) -> tuple[np.ndarray, np.ndarray]:
    """``(terms (B, N, len(REWARD_TERMS)), cost (B, N))``: the terms of each robot's reward and its
    safety cost at the step whose record is ``record`` (a :class:`~vs_formation_env.record.StepRecord`),
    with the simulator's ``params``. ``call``: an owner's :func:`terms_call`, whose arguments keep
    their types (the rollout's); default: through numba's dispatcher."""
    B, N = record.collided.shape
    terms, cost = np.empty((B, N, len(REWARD_TERMS))), np.empty((B, N))
    (call if call is not None else _terms_kernel)(record.arrays(), params, weights, terms, cost)
    return terms, cost
