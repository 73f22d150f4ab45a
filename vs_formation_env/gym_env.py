"""The registered Gymnasium env: the whole team as one centralised agent.

``gymnasium.make("vs_formation_env/Formation-v0", scenario="paper_set1", **overrides)``
after ``import vs_formation_env``.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from .config import all_finite
from .env import FormationParallelEnv


class FormationGymEnv(gymnasium.Env):
    """Centralised formation control: joint observation, joint action.

    ## Observation space
    The N robots' observations (see :class:`FormationParallelEnv`) concatenated
    in agent order: ``Box`` of ``N * ObsLayout.size`` float32.

    ## Action space
    ``Box(-1, 1, (2N,))``, robot i's ``(v, w)`` at ``[2i, 2i+1]``. Absolute mode:
    the action times ``(v_max, w_max)``. Residual mode: the residual of the
    ParallelEnv (a zero action reproduces C1).

    ## Rewards
    The sum of the robots' rewards (the team reward).

    ## Info
    The ParallelEnv's entries (:data:`~vs_formation_env.task.ROBOT_INFO_KEYS`) stacked over the
    robots, e.g. ``info["pose"]`` of shape ``(N, 3)`` and ``info["collided"]`` of shape ``(N,)``,
    and the team's ``team_f_obj``, ``team_V``, ``team_F``, ``team_s``, ``team_sdot``, ``team_t``,
    ``team_at_end`` as scalars.

    ## Episode end
    As the ParallelEnv: termination on collision, truncation after the settle
    time at the path's end or at the time limit (the env truncates itself, so
    its registration sets no ``max_episode_steps``; ``env.unwrapped.max_episode_steps``
    tells the limit in force).

    ## Version History
    * v0: initial release.

    >>> import gymnasium, vs_formation_env
    >>> env = gymnasium.make("vs_formation_env/Formation-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((174,), (6,))
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, scenario="paper_set1", render_mode: str | None = None, **overrides):
        self.par = FormationParallelEnv(scenario, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        agents = self.par.possible_agents
        box = self.par.observation_space(agents[0])
        n = len(agents)
        self.observation_space = spaces.Box(np.tile(box.low, n), np.tile(box.high, n), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)
        self.max_episode_steps = self.par.core.clock.step_limit_for(self.par.scenario)

    def _observation(self) -> np.ndarray:
        return self.par.core.observations()[0].ravel()

    def _info(self) -> dict:
        core = self.par.core
        return core.batch_info(core.sim.record, 0)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.par.reset(seed=seed, options=options)
        return self._observation(), self._info()

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        n = len(self.par.possible_agents)
        try:
            a = np.asarray(action, dtype=np.float64)
        except (ValueError, TypeError):
            raise ValueError(f"action must be an array of {2 * n} numbers, got {action!r}") from None
        if a.shape != (2 * n,):
            raise ValueError(f"action must have shape ({2 * n},), got {a.shape}")
        if not all_finite(a):
            raise ValueError("action must be finite (found NaN or inf)")
        _, rewards, term, trunc, obs = self.par._advance(
            self.par.core.from_normalised(a.reshape(1, n, 2))[0], checked=True
        )
        return obs.ravel(), float(rewards.sum()), term, trunc, self._info()

    def render(self):
        return self.par.render()

    def close(self):
        self.par.close()
