"""Run a batched policy on a :class:`FormationSim` to the end of every episode.

An episode of env ``b`` ends when ``s`` has been at the path's end for the
scenario's ``settle_time``, when its time limit is reached, or (option) at
the first collision. This is the loop behind ``python -m vs_formation_env``
and ``baselines.evaluate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._jit import jit
from .metrics import EpisodeMetrics
from .sim import E_AT_END, FormationSim


@dataclass
class Trajectory:
    """What a rollout recorded for plotting, per step: arrays with a leading time axis."""

    t: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    desired_pose: list = field(default_factory=list)
    formation_error: list = field(default_factory=list)
    f_obj: list = field(default_factory=list)
    s: list = field(default_factory=list)

    def add(self, rec) -> None:
        self.t.append(rec.t.copy())
        self.pose.append(rec.pose.copy())
        self.desired_pose.append(rec.desired_pose.copy())
        self.formation_error.append(rec.formation_error.copy())
        self.f_obj.append(rec.f_obj.copy())
        self.s.append(rec.s.copy())

    def arrays(self) -> dict:
        return {k: np.stack(v) for k, v in self.__dict__.items()}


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

    def reset(self, rec, env_ids=None) -> None:
        ids = np.arange(self.sim.n_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        for b in ids:
            self.step_limit[b] = self.step_limit_for(self.sim.scenarios[b])
            self.settle[b] = self.sim.scenarios[b].settle_time
        self.reached_at[ids] = np.where(rec.at_end[ids], 0.0, np.inf)

    def step_limit_for(self, sc) -> int:
        """The step at which an episode of scenario ``sc`` is truncated at the latest."""
        if self.max_steps is not None:
            return self.max_steps
        return int(np.ceil(sc.episode_time_limit / sc.dt - 1e-9))

    def update(self, rec) -> tuple[np.ndarray, np.ndarray]:
        """``(terminated, truncated)``, each ``(B,)``, after a step whose record is ``rec``."""
        terminated = np.empty(self.sim.n_envs, dtype=np.bool_)
        truncated = np.empty(self.sim.n_envs, dtype=np.bool_)
        _clock_kernel(rec.t, rec.steps, rec.env, rec.collided, self.reached_at, self.settle, self.step_limit,
                      self.terminate_on_collision, terminated, truncated)
        return terminated, truncated


@jit
def _clock_kernel(t, steps, env, collided, reached_at, settle, step_limit, on_collision, terminated, truncated):
    for b in range(t.shape[0]):
        if env[b, E_AT_END] != 0.0 and reached_at[b] == np.inf:
            reached_at[b] = t[b]
        hit = False
        if on_collision:
            for i in range(collided.shape[1]):
                hit = hit or collided[b, i]
        terminated[b] = hit
        settled = t[b] - reached_at[b] >= settle[b] - 1e-9  # reached_at is inf before the end
        truncated[b] = (settled or steps[b] >= step_limit[b]) and not hit


def rollout(sim: FormationSim, policy, seed: int | None = 0, stop_on_collision: bool = False,
            record_trajectory: bool = False, progress=None):
    """Reset ``sim`` and ``policy``, run every env to its episode end.

    :param policy: an object with ``reset(sim)`` and ``act(sim) -> (B, N, 2)``.
    :param progress: optional callable ``(t_max_done, t_max_total)`` for a progress bar.
    :returns: ``(metrics, trajectory)``: a list of B metric dicts and a
        :class:`Trajectory` (or ``None``). Envs that finish early stop accruing metrics.
    """
    rec = sim.reset(seed=seed)
    policy.reset(sim)
    metrics = EpisodeMetrics(sim.n_envs, sim.n_robots)
    metrics.reset(record=rec)
    clock = EpisodeClock(sim, terminate_on_collision=stop_on_collision)
    clock.reset(rec)
    traj = Trajectory() if record_trajectory else None
    if traj is not None:
        traj.add(rec)
    running = np.ones(sim.n_envs, dtype=bool)
    horizon = max(sc.episode_time_limit for sc in sim.scenarios)
    while running.any():
        rec = sim.step(policy.act(sim))
        metrics.update(rec, sim.dt, np.flatnonzero(running))
        if traj is not None:
            traj.add(rec)
        terminated, truncated = clock.update(rec)
        running &= ~(terminated | truncated)
        if progress is not None:
            progress(float(sim.t.max()), horizon)
    return [metrics.summary(b) for b in range(sim.n_envs)], traj
