"""The fused step: kernels of several modules run in one compiled call.

This is the one module that imports other modules' kernels. Each call from Python into a kernel
costs about a microsecond of argument unboxing, which was most of a one-env step, so
``FormationCore.act_observe`` runs the step, C1, the reward with the episode clock, and the
observations here, in one call (:func:`_act_observe_kernel`), in the same order as the separate
calls and so bit for bit the same. Every argument is a named bundle built by its owner:

* ``state``: the simulator's :class:`~vs_formation_env.sim.SimArrays`, and ``epochs`` its reset counts;
* ``c1_arrays``: C1's :class:`~vs_formation_env.controllers.C1Arrays`;
* ``weights``: the reward's :class:`~vs_formation_env.reward.RewardWeights`;
* ``clock``: the episode clock's :class:`~vs_formation_env.clock.ClockArrays`;
* ``layout``: the observation's :class:`~vs_formation_env.observation.LayoutArgs`;
* ``record``: the :class:`~vs_formation_env.record.RecordArrays` the step fills, and ``outcome`` the
  :class:`Outcome` (reward, its terms, the safety cost, the episode's end).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._jit import jit
from .clock import _clock_kernel
from .controllers import _c1_kernel, _restamp
from .observation import _obs_kernel
from .reward import _reward_kernel, _terms_kernel
from .sim import _step_kernel


class Outcome(NamedTuple):
    """What a control step gives the learner, as one bundle the kernels fill."""

    rewards: np.ndarray  #: (B, N) each robot's reward (``reward.py``)
    terminated: np.ndarray  #: (B,) bool
    truncated: np.ndarray  #: (B,) bool
    terms: np.ndarray  #: (B, N, len(REWARD_TERMS)) the reward's terms by name
    cost: np.ndarray  #: (B, N) the safety cost, 1.0 or 0.0

    @staticmethod
    def around(terms: np.ndarray, cost: np.ndarray) -> Outcome:
        """Fresh rewards and episode flags, with the terms and the cost written into ``terms``
        ``(B, N, len(REWARD_TERMS))`` and ``cost`` ``(B, N)`` (a core's own, overwritten at each
        step: nobody outside it holds them)."""
        B, N = cost.shape
        return Outcome(np.empty((B, N)), np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_), terms, cost)


@jit
def _outcome_kernel(record, params, weights, clock, outcome):
    """The reward and its terms (:mod:`~vs_formation_env.reward`) then the episode clock
    (:func:`~vs_formation_env.clock._clock_kernel`) of the step whose record is ``record``, into
    ``outcome`` (an :class:`Outcome`), in one call from Python."""
    _reward_kernel(record, params, weights, outcome.rewards)
    _terms_kernel(record, params, weights, outcome.terms, outcome.cost)
    _clock_kernel(record, clock, outcome.terminated, outcome.truncated)


@jit
def _act_observe_kernel(
    state, epochs, c1_arrays, weights, clock, layout, active, action, old_team, record, outcome, obs
):
    """One control step of the serial kernels, in the order of ``FormationCore.act`` then
    ``observations``: the simulator's step, C1 on the new state, the reward and the episode clock,
    the observations. First what stays from step to step (``FormationCore._kernel_plan``), then
    the step's actions and new arrays."""
    _step_kernel(state, active, action, old_team, record)
    count = _restamp(epochs, record.steps, c1_arrays.stamp, c1_arrays.ids)
    if count:
        _c1_kernel(c1_arrays.ids[:count], record.pose, record.robot, state.params, c1_arrays)
    _outcome_kernel(record, state.params, weights, clock, outcome)
    _obs_kernel(record, state, c1_arrays.reference, c1_arrays.action, layout, obs)
