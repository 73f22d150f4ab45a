"""A Gymnasium ``VectorEnv`` over the batched simulator: the registered id's ``vector_entry_point``.

    envs = gymnasium.make_vec("vs_formation_env/Formation-v0", num_envs=1024,
                              vectorization_mode="vector_entry_point", scenario="random_medium_train")

Each of the ``num_envs`` sub-envs is the centralised Gymnasium env (:class:`FormationGymEnv`):
the joint observation ``(N * ObsLayout.size,)``, the joint action ``(2N,)`` in [-1, 1], the team
reward. All of them are one :class:`FormationSim` stepped by the numba kernels, not one Python
env per slot. Autoreset follows Gymnasium's conventions (``metadata["autoreset_mode"]``):

* ``NEXT_STEP`` (default, as Gymnasium's own vector envs): a sub-env whose episode ended is reset
  at the next ``step``; that step ignores its action and returns the new episode's first
  observation with reward 0 and neither terminated nor truncated.
* ``SAME_STEP``: the sub-env is reset in the step that ended it; the returned observation is the
  new episode's first and ``info["final_obs"]`` / ``info["final_info"]`` hold the last ones
  (``info["formation"]`` is in both ``info`` and ``final_info``).

``info`` holds, every step, the Gymnasium env's entries batched: ``pose`` ``(B, N, 3)``,
``collided`` ``(B, N)``, ``team_f_obj`` ``(B,)``, ... (:data:`~vs_formation_env.task.ROBOT_INFO_KEYS`,
:data:`~vs_formation_env.task.TEAM_INFO_KEYS`), each with its ``_key`` mask; and, for the sub-envs
whose episode ended, ``info["formation"]``: the episode's metrics (:mod:`vs_formation_env.metrics`)
as float arrays ``(B,)``, NaN where a metric is undefined (e.g. ``completion_time`` of a run that did
not reach the end) or the sub-env did not end, and its ``trajectory_hash`` as an object array of
strings, None where the sub-env did not end (:data:`~vs_formation_env.info.EPISODE_INFO_KEYS`),
with the mask ``info["_formation"]``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .config import check_choice, check_int, real_array
from .faces import RESET_ARGUMENTS, build_face, check_render_envs, check_start_poses
from .metrics import METRIC_NAMES, TRAJECTORY_HASH, EpisodeMetrics
from .render import DrawsFrames

_MODES = {m.value: m for m in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)}
#: Keys of ``reset(options=...)`` (see :meth:`FormationVectorEnv.reset`).
VECTOR_RESET_OPTIONS = ["reset_mask", "poses"]


class FormationVectorEnv(DrawsFrames, gymnasium.vector.VectorEnv):
    """``num_envs`` centralised formation envs in one batched simulator (see the module docstring).

    :param num_envs: B, the number of sub-envs.
    :param scenario: as for ``gymnasium.make`` (a name, a TOML file, ``random_<level>_<split>``, ...).
    :param render_mode: ``"rgb_array"``: :meth:`render` returns the frames of ``render_envs``.
    :param autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (or their values).
    :param render_envs: the sub-envs :meth:`render` draws (default: the first).
    :param max_episode_steps: as ``max_steps`` (the name ``make_vec`` passes from a spec).
    :param overrides: scenario fields and :class:`EnvOptions` fields, e.g. ``action_mode="residual"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 16,
        scenario="paper_set1",
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_envs: tuple[int, ...] = (0,),
        max_episode_steps: int | None = None,
        **overrides,
    ):
        num_envs = check_int("num_envs", num_envs, low=1)
        if isinstance(autoreset_mode, AutoresetMode):
            autoreset_mode = autoreset_mode.value
        mode = _MODES[check_choice("autoreset_mode", autoreset_mode, tuple(_MODES))]
        self.render_envs = check_render_envs(render_envs, num_envs)  # checked before the overrides
        parts = build_face(
            scenario,
            num_envs,
            overrides,
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            max_steps=max_episode_steps,
            max_steps_name="max_episode_steps",
        )
        self._parts = parts  # its source and first scenario, against which reset's poses are checked
        self.options, self.core = parts.options, parts.core
        self.num_envs, self.n_robots = num_envs, self.core.sim.n_robots
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.render_mode = render_mode
        n = self.n_robots
        self.single_observation_space = parts.observation_space(n)
        self.single_action_space = parts.normalised_action_space(n)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metrics = EpisodeMetrics(num_envs, n)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._mask = np.ones(num_envs, dtype=np.bool_)  # the `_key` masks: every sub-env has every entry
        self._mask.flags.writeable = False
        self._started = False

    # -- helpers ----------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        return self.core.observations().reshape(self.num_envs, -1)

    def _info(self, rec) -> dict[str, Any]:
        info: dict[str, Any] = {}
        for k, v in self.core.batch_info(rec).items():
            info[k], info["_" + k] = v, self._mask
        return info

    def _formation(self, ended: np.ndarray) -> dict[str, np.ndarray]:
        out = {k: np.full(self.num_envs, np.nan) for k in METRIC_NAMES}
        out[TRAJECTORY_HASH] = np.full(self.num_envs, None, dtype=object)  # a string, as Gymnasium batches one
        for b in np.flatnonzero(ended).tolist():
            for k, v in self.metrics.summary(b).items():
                if v is not None:
                    out[k][b] = v if k == TRAJECTORY_HASH else float(v)
        return out

    # -- VectorEnv API ----------------------------------------------------------------------
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset every sub-env, or those of ``options["reset_mask"]`` (a ``(B,)`` bool array).

        ``seed``: ``None`` (each sub-env's generator goes on), an int (sub-env ``b`` gets
        ``seed + b``) or a list of B ints. ``options["poses"]``: ``(B, N, 3)`` start poses (the reset ones' rows).
        """
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        for k in RESET_ARGUMENTS:
            if k in options:
                raise ValueError(
                    f"reset option {k!r} is not an option: pass it as reset({k}=...); "
                    f"the options are {VECTOR_RESET_OPTIONS}"
                )
        unknown = sorted(map(str, set(options) - set(VECTOR_RESET_OPTIONS)))
        if unknown:
            raise ValueError(f"reset options {unknown} are unknown; valid: {VECTOR_RESET_OPTIONS}")
        if isinstance(seed, (list, tuple, np.ndarray)) and len(seed) != self.num_envs:
            raise ValueError(f"seed must be None, an int or a list of {self.num_envs} ints, got {len(seed)} seeds")
        mask = options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"reset_mask must be a bool array of shape ({self.num_envs},) with a True entry")
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        poses = options.get("poses")
        if poses is not None:
            poses = check_start_poses(poses, self._parts, (self.num_envs, self.n_robots, 3), ids.tolist())
            if poses.shape[:1] != (self.num_envs,):
                raise ValueError(f"poses must have shape ({self.num_envs}, {self.n_robots}, 3), got {poses.shape}")
            poses = poses[ids]
        rec = self.core.reset(
            seed=[seed[b] for b in ids.tolist()] if isinstance(seed, (list, tuple, np.ndarray)) else seed,
            env_ids=None if mask is None else ids,
            poses=poses,
        )
        self.metrics.reset(None if mask is None else ids, rec)
        self._autoreset[ids] = False
        self._started = True
        return self._observation(), self._info(rec)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._started:
            raise RuntimeError("reset() the vector env before stepping it")
        B, N = self.num_envs, self.n_robots
        a = real_array("actions", actions)
        if a.shape != (B, 2 * N):
            raise ValueError(f"actions must have shape ({B}, {2 * N}), got {a.shape}; nothing was stepped")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (found NaN or inf); nothing was stepped")
        core = self.core
        starting = self._autoreset.copy()
        if starting.any():  # NEXT_STEP: these sub-envs start their next episode instead of stepping
            ids = np.flatnonzero(starting)
            core.reset(env_ids=ids)
            self.metrics.reset(ids, core.sim.record)
        rec, rewards, terminated, truncated = core.act(
            core.from_normalised(a.reshape(B, N, 2)), metrics=self.metrics, active=~starting if starting.any() else None
        )
        reward = rewards.sum(axis=1)
        ended = terminated | truncated
        info = self._info(rec)
        obs = self._observation()
        if ended.any():
            info["formation"], info["_formation"] = self._formation(ended), ended.copy()
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = np.full(B, None, dtype=object)
                for b in np.flatnonzero(ended).tolist():
                    final_obs[b] = obs[b].copy()
                final_info = {k: v for k, v in info.items() if not k.startswith("_")}
                final_info.update({"_" + k: ended.copy() for k in list(final_info)})
                ids = np.flatnonzero(ended)
                fresh = core.reset(env_ids=ids)
                self.metrics.reset(ids, fresh)
                obs = self._observation()
                info = self._info(fresh)
                info.update(formation=final_info["formation"], _formation=ended.copy())
                info.update(final_obs=final_obs, _final_obs=ended.copy(), final_info=final_info, _final_info=ended)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = ended
        return obs, reward, terminated, truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """The frames of the sub-envs ``render_envs`` (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        return tuple(self.frames(self.render_envs))

    def close_extras(self, **kwargs) -> None:
        self.close_renderer()
