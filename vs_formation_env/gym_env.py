"""The registered Gymnasium env: the whole team as one centralised agent.

``gymnasium.make("vs_formation_env/Formation-v0", scenario="paper_set1", **overrides)``
after ``import vs_formation_env``. It holds its own :class:`~vs_formation_env.task.FormationCore`
(built and run as the ParallelEnv's, by :mod:`.faces`) and steps it directly.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from .checks import reals_only
from .config import Scenario, all_finite, shown
from .faces import SingleEnvFace


class FormationGymEnv(SingleEnvFace, gymnasium.Env):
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
    tells the limit of the episode in force: a source that draws a new field at each reset has a
    limit per field, so before the first reset it is None there, unless ``max_steps`` fixes it).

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
        max_cycles = overrides.pop("max_cycles", None)  # accepted as by the ParallelEnv
        parts = self._build(scenario, render_mode, overrides, max_steps=max_cycles)
        n = self.core.sim.n_robots
        self.observation_space = parts.observation_space(n)
        self.action_space = parts.normalised_action_space(n)

    @property
    def max_episode_steps(self) -> int | None:
        """The step at which the episode in force is truncated at the latest: ``max_steps``, else the
        time limit of its scenario over ``dt``. Before the first reset, that of the scenario the
        env starts with, or None for a source that draws a new field (and limit) at every reset."""
        if self.core.sim.record is not None:
            return int(self.core.clock.step_limit[0])
        if self.options.max_steps is None and not isinstance(self._parts.source, Scenario):
            return None
        return self.core.clock.step_limit_for(self._parts.scenario)

    def _observation(self) -> np.ndarray:
        return self.core.observations()[0].ravel()

    def _info(self) -> dict:
        return self.core.batch_info(self.core.sim.record, 0)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._start(seed, options)
        return self._observation(), self._info()

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        n = self.core.sim.n_robots
        try:
            a = np.asarray(action, dtype=np.float64) if reals_only(action) else None
        except (ValueError, TypeError, OverflowError):
            a = None
        if a is None:
            raise ValueError(f"action must be an array of {2 * n} numbers, got {shown(action)}")
        if a.shape != (2 * n,):
            raise ValueError(f"action must have shape ({2 * n},), got {a.shape}")
        if not all_finite(a):
            raise ValueError("action must be finite (found NaN or inf)")
        _, rewards, term, trunc, obs = self._advance(self.core.from_normalised(a.reshape(1, n, 2))[0], checked=True)
        return obs.ravel(), float(rewards.sum()), term, trunc, self._info()
