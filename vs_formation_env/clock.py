"""When an episode ends: :class:`EpisodeClock`, one definition for the rollout loop and every face."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ._jit import Bound, jit
from .record import T_AT_END, StepRecord

if TYPE_CHECKING:
    from .sim import FormationSim


def steps_within(time_limit, dt):
    """The number of control periods ``dt`` that a time limit holds (rounded up; a limit of a whole
    number of periods within 1e-9 of one is that number). Arrays or scalars."""
    return np.ceil(np.asarray(time_limit) / dt - 1e-9)


class ClockArrays(NamedTuple):
    """An :class:`EpisodeClock`'s arrays, as one bundle for the kernels."""

    reached_at: np.ndarray  #: (B,) the time s first reached the path's end (inf: not yet)
    settle: np.ndarray  #: (B,) how long after that an episode is truncated, s
    step_limit: np.ndarray  #: (B,) int64 the step at which it is truncated at the latest
    terminate_on_collision: bool  #: a collision ends the episode


class EpisodeClock:
    """When each env's episode ends: one definition for the rollout loop and every env face.

    Termination: a collision during the step (when ``terminate_on_collision``).
    Truncation: ``settle_time`` after ``s`` first reached the path's end, or at
    the step limit: ``max_steps``, or else the scenario's time limit over ``dt``.
    """

    def __init__(self, sim: FormationSim, terminate_on_collision: bool = True, max_steps: int | None = None):
        self.sim, self.terminate_on_collision, self.max_steps = sim, terminate_on_collision, max_steps
        B = sim.n_envs
        self.reached_at = np.full(B, np.inf)  # time s first reached the path end
        self.step_limit = np.zeros(B, dtype=np.int64)
        self.settle = np.zeros(B)
        self.arrays = ClockArrays(self.reached_at, self.settle, self.step_limit, bool(terminate_on_collision))
        self._update_call = Bound(_clock_kernel)  # its arguments' types are fixed here (_jit.Bound)

    def reset(self, rec: StepRecord, env_ids=None) -> None:
        """Start the clock of the given envs (default: all) at the reset state ``rec``."""
        ids = np.arange(self.sim.n_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        if self.max_steps is not None:
            self.step_limit[ids] = self.max_steps
        else:  # step_limit_for, for every env at once (the simulator holds each one's limit and dt)
            self.step_limit[ids] = steps_within(self.sim.time_limits[ids], self.sim.dt[ids])
        self.settle[ids] = self.sim.settle_times[ids]
        self.reached_at[ids] = np.where(rec.at_end[ids], 0.0, np.inf)

    def step_limit_for(self, sc) -> int:
        """The step at which an episode of scenario ``sc`` is truncated at the latest."""
        if self.max_steps is not None:
            return self.max_steps
        return int(steps_within(sc.episode_time_limit, sc.dt))

    def update(self, rec: StepRecord) -> tuple[np.ndarray, np.ndarray]:
        """``(terminated, truncated)``, each ``(B,)``, after a step whose record is ``rec``."""
        terminated = np.empty(self.sim.n_envs, dtype=np.bool_)
        truncated = np.empty(self.sim.n_envs, dtype=np.bool_)
        self._update_call(rec.arrays(), self.arrays, terminated, truncated)
        return terminated, truncated


@jit
def _clock_kernel(record, clock, terminated, truncated):
    """``terminated``, ``truncated`` of every env after the step whose record is ``record`` (a
    ``RecordArrays``); ``clock.reached_at`` is set at the first step that reaches the path's end."""
    t, steps, team, collided = record.t, record.steps, record.team, record.collided
    reached_at = clock.reached_at
    for b in range(t.shape[0]):
        if team[b, T_AT_END] != 0.0 and reached_at[b] == np.inf:
            reached_at[b] = t[b]
        hit = False
        if clock.terminate_on_collision:
            for i in range(collided.shape[1]):
                hit = hit or collided[b, i]
        terminated[b] = hit
        settled = t[b] - reached_at[b] >= clock.settle[b] - 1e-9  # reached_at is inf before the end
        truncated[b] = (settled or steps[b] >= clock.step_limit[b]) and not hit
