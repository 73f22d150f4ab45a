"""Run a batched policy on a :class:`FormationSim` to the end of every episode.

An episode of env ``b`` ends when ``s`` has been at the path's end for the
scenario's ``settle_time``, when its time limit is reached, or (option) at
the first collision. This is the loop behind ``python -m vs_formation_env``
and ``baselines.evaluate``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .clock import EpisodeClock
from .metrics import EpisodeMetrics
from .options import EnvOptions
from .reward import RewardWeights, reward_terms, terms_call
from .sim import FormationSim


@dataclass
class Trajectory:
    """What a rollout recorded for plotting and the replay, per step: arrays with a leading time axis.

    :param envs: the envs recorded (their order is the second axis of every array); None: all.

    Beside the poses, place-holders (``desired_pose``), flags and F_obj: ``centre`` the virtual
    structure's centre pose, ``gamma`` F = sum_i Gamma_i and ``tracking`` each robot's e_i (the two
    terms of F_obj, eq. 39), ``sdot`` s', and ``obstacles`` the ``(x, y, r, R)`` rows of the
    simulator's obstacle table (zero-padded; ``sim.obstacle_table`` counts the real rows).
    """

    envs: np.ndarray | None = None
    t: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    desired_pose: list = field(default_factory=list)
    formation_error: list = field(default_factory=list)
    f_obj: list = field(default_factory=list)
    s: list = field(default_factory=list)
    sdot: list = field(default_factory=list)
    gamma: list = field(default_factory=list)
    tracking: list = field(default_factory=list)
    centre: list = field(default_factory=list)
    obstacles: list = field(default_factory=list)
    collided: list = field(default_factory=list)
    trapped: list = field(default_factory=list)
    failed: list = field(default_factory=list)

    def add(self, rec, trapped=None, obstacles=None) -> None:
        """Append the step of ``rec``; ``trapped``: the ``(B, N)`` trapped flags of the metrics;
        ``obstacles``: the ``(B, M, >= 4)`` obstacle table now (None: no obstacles)."""
        ids = slice(None) if self.envs is None else self.envs
        self.collided.append(rec.collided[ids].copy())
        if trapped is None:
            trapped = np.zeros(rec.collided.shape, dtype=bool)
        self.trapped.append(trapped[ids].copy())
        self.failed.append(rec.failed[ids].copy())
        self.t.append(rec.t[ids].copy())
        self.pose.append(rec.pose[ids].copy())
        self.desired_pose.append(rec.desired_pose[ids].copy())
        self.formation_error.append(rec.formation_error[ids].copy())
        self.f_obj.append(rec.f_obj[ids].copy())
        self.s.append(rec.s[ids].copy())
        self.sdot.append(rec.sdot[ids].copy())
        self.gamma.append(rec.F[ids].copy())
        self.tracking.append(rec.tracking_term[ids].copy())
        self.centre.append(rec.centre_pose[ids].copy())
        if obstacles is None:
            obstacles = np.zeros((rec.t.shape[0], 0, 4))
        self.obstacles.append(obstacles[ids, :, :4].copy())

    def arrays(self) -> dict:
        """Every recorded quantity stacked over time: ``(T, len(envs), ...)``."""
        return {k: np.stack(v) for k, v in self.__dict__.items() if k != "envs"}


def rollout(
    sim: FormationSim,
    policy,
    seed: int | None = 0,
    stop_on_collision: bool = False,
    record_trajectory: bool | Sequence[int] = False,
    progress=None,
    options: EnvOptions | None = None,
):
    """Reset ``sim`` and ``policy``, run every env to its episode end.

    :param policy: an object with ``reset(sim)`` and ``act(sim) -> (B, N, 2)``.
    :param record_trajectory: True records every env's trajectory, a sequence of env
        indices only theirs (memory grows with what is recorded), False none.
    :param progress: optional callable ``(t_max_done, t_max_total)`` for a progress bar.
    :param options: the env options whose reward scores the runs (the ``return`` metrics);
        default ``EnvOptions()``.
    :returns: ``(metrics, trajectory)``: a list of B metric dicts and a
        :class:`Trajectory` (or ``None``). Envs that finish early stop accruing metrics.
    """
    weights = RewardWeights.of(options if options is not None else EnvOptions())
    scored = terms_call()
    rec = sim.reset(seed=seed)
    policy.reset(sim)
    metrics = EpisodeMetrics(sim.n_envs, sim.n_robots)
    metrics.reset(record=rec)
    clock = EpisodeClock(sim, terminate_on_collision=stop_on_collision)
    clock.reset(rec)
    traj = None
    if record_trajectory is True:
        traj = Trajectory()
    elif record_trajectory is not False and len(record_trajectory):
        traj = Trajectory(envs=np.asarray(record_trajectory, dtype=np.int64))
    if traj is not None:
        traj.add(rec, obstacles=sim.obstacle_table[0])
    running = np.ones(sim.n_envs, dtype=bool)
    horizon = max(sc.episode_time_limit for sc in sim.scenarios)
    while running.any():
        rec = sim.step(policy.act(sim))
        terms, cost = reward_terms(rec, sim.params, weights, scored)
        metrics.update(rec, sim.dt, np.flatnonzero(running), terms, cost)
        if traj is not None:
            traj.add(rec, metrics.trapped, sim.obstacle_table[0])
        terminated, truncated = clock.update(rec)
        running &= ~(terminated | truncated)
        if progress is not None:
            progress(float(sim.t.max()), horizon)
    return [metrics.summary(b) for b in range(sim.n_envs)], traj
