"""Trapped starts for training: where the paper's controller C1 stays stuck.

:func:`trapped_snapshots` runs C1 on training fields and returns a snapshot of each run at the
moment a robot's last trapped spell began; ``train.residual_ppo --trapped-starts`` starts a share
of its episodes there (``FormationVecEnv.start_from``).
"""

from __future__ import annotations

import numpy as np

from vs_formation_env.metrics import EpisodeMetrics
from vs_formation_env.task import EnvOptions, FormationCore, Snapshot


def trapped_snapshots(scenarios: list, seed: int = 0) -> list[Snapshot | None]:
    """Run C1 to the end on each of ``scenarios`` (batched) and, for each run that ends with a robot
    trapped (``EpisodeMetrics.trapped``: stuck away from its place-holder inside an obstacle's
    detection region), a :class:`Snapshot` at the step that robot's last trapped spell began;
    ``None`` for the other runs. Starting envs there (``FormationVecEnv.start_from``) trains where
    the paper's controller stays stuck (it frees itself from most shorter spells).

    :param seed: the reset seed of the first scenario (``seed + b`` for the others).
    """
    if not isinstance(scenarios, (list, tuple)) or not scenarios:
        raise ValueError(f"scenarios must be a non-empty list of Scenarios, got {type(scenarios).__name__}")
    core = FormationCore(list(scenarios), len(scenarios), EnvOptions(action_mode="residual"))
    rec = core.reset(seed=seed)
    metrics = EpisodeMetrics(core.sim.n_envs, core.sim.n_robots)
    metrics.reset(record=rec)
    zero = np.zeros((core.sim.n_envs, core.sim.n_robots, 2))  # a zero residual: C1 exactly
    running = np.ones(core.sim.n_envs, dtype=np.bool_)
    before = metrics.trapped
    onsets: list[dict[int, Snapshot]] = [{} for _ in range(core.sim.n_envs)]  # robot -> its latest onset
    while running.any():
        _, _, terminated, truncated = core.act(zero, metrics=metrics, active=running)
        now = metrics.trapped
        going = running & ~(terminated | truncated)  # a snapshot of an ended run would start ended
        for b, i in zip(*np.nonzero((now & ~before) & going[:, None]), strict=True):
            onsets[b][int(i)] = core.snapshot(int(b))
        before = now
        running = going
    out: list[Snapshot | None] = []
    for b in range(core.sim.n_envs):
        stuck = [onsets[b][int(i)] for i in np.flatnonzero(before[b]) if int(i) in onsets[b]]
        out.append(max(stuck, key=lambda x: x.sim.steps) if stuck else None)  # the last spell to begin
    return out
