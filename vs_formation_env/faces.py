"""What the faces are built from, written once.

:func:`build_face` is the one constructor recipe of every face (the PettingZoo ParallelEnv, the
registered Gymnasium env, the SB3 VecEnv, the Gymnasium VectorEnv): the render mode checked
against the face's modes, the face's own name for ``max_steps``, the keyword overrides split into
scenario fields and env options, the scenario source resolved from a name, a ``Scenario``, a
``.toml`` file or a random family, the :class:`~vs_formation_env.task.FormationCore` and the spaces
made for the source's first scenario (:class:`FaceParts`).

:class:`SingleEnvFace` is the episode of one formation that the two single-env faces share: the
``reset`` options (start poses or a snapshot), the step in one compiled call, ``human`` rendering
after each, and ``render``/``close``.

The faces build on this module and never on each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from .config import Scenario, check_choice, check_int, real_array, start_collision
from .record import StepRecord
from .render import DrawsFrames
from .scenarios import get_scenario_source
from .task import EnvOptions, FormationCore, Snapshot, check_snapshot, fit_of, split_overrides

#: Keys of ``reset(options=...)`` of the single-env faces: ``poses``, an ``(N, 3)`` array of start
#: poses (x, y, theta), clear of every collision; ``snapshot``, a ``FormationParallelEnv.snapshot()``
#: to start from (its scenario, poses, path parameter, clock and C1's memory; the episode goes on
#: from there).
RESET_OPTIONS = ("poses", "snapshot")
#: ``reset()``'s own arguments, refused as option keys (they would be ignored there).
RESET_ARGUMENTS = ("seed",)


@dataclass(frozen=True)
class FaceParts:
    """What :func:`build_face` makes: the face's options, its scenario source and its core, and the
    spaces of the source's first scenario (every scenario a source draws shares its limits)."""

    options: EnvOptions
    source: Any
    core: FormationCore

    @property
    def scenario(self) -> Scenario:
        """The first env's scenario, the one the spaces are made for."""
        return self.core.sim.scenarios[0]

    @property
    def fit(self) -> tuple:
        """What the scenario of a snapshot this face starts from must share with its spaces
        (:func:`~vs_formation_env.task.fit_of`)."""
        return fit_of(self.scenario)

    def observation_space(self, robots: int = 1) -> spaces.Box:
        """The float32 Box of ``robots`` robots' observations side by side: 1 for one robot's (a
        ParallelEnv agent's, a per-robot slot's), N for the joint observation of a centralised face."""
        sc = self.scenario
        lo, hi = self.core.layout.bounds(sc.v_max, sc.w_max)
        return spaces.Box(np.tile(lo, robots), np.tile(hi, robots), dtype=np.float32)

    def normalised_action_space(self, robots: int = 1) -> spaces.Box:
        """``Box(-1, 1, (2 * robots,))``: ``robots`` robots' normalised ``(v, w)`` side by side."""
        return spaces.Box(-1.0, 1.0, (2 * robots,), dtype=np.float32)

    def env_action_space(self) -> spaces.Box:
        """One robot's action in the env's own units: ``(v, w)`` within ``(v_max, w_max)`` in absolute
        mode, the residual in ``[-1, 1]^2`` in residual mode."""
        if self.options.action_mode == "residual":
            return self.normalised_action_space()
        sc = self.scenario
        lim = np.array([sc.v_max, sc.w_max], dtype=np.float32)
        return spaces.Box(-lim, lim, dtype=np.float32)


def build_face(
    scenario,
    n_envs: int,
    overrides: dict,
    *,
    render_mode: str | None,
    render_modes,
    max_steps: int | None = None,
    max_steps_name: str = "max_cycles",
) -> FaceParts:
    """The constructor recipe of every face.

    :param scenario: a registered name, a :class:`Scenario`, a ``.toml`` file, ``random_<level>_<split>``
        (a new field at every reset) or ``random_<level>_<split>_<seed>``, or a callable source.
    :param n_envs: B, the formations of the core.
    :param overrides: the face's keyword overrides: scenario fields and :class:`EnvOptions` fields
        (an unknown name is an error naming the valid ones). Not changed.
    :param render_mode: ``None`` or one of ``render_modes``, the modes the face draws in.
    :param max_steps: the value of the face's own name for the ``max_steps`` option
        (``pettingzoo.make``'s ``max_cycles``, ``make_vec``'s ``max_episode_steps``);
        ``max_steps_name`` is that name. Giving both names is an error: one would be ignored.
    """
    if render_mode is not None:
        check_choice("render_mode", render_mode, tuple(render_modes))
    overrides = dict(overrides)
    if max_steps is not None:
        if "max_steps" in overrides:
            raise ValueError(
                f"give max_steps or {max_steps_name} (its other name), not both: got max_steps="
                f"{overrides['max_steps']!r} and {max_steps_name}={max_steps!r}"
            )
        overrides["max_steps"] = max_steps
    scenario_kw, option_kw = split_overrides(overrides)
    options = EnvOptions(**option_kw)
    source = get_scenario_source(scenario, **scenario_kw)
    return FaceParts(options, source, FormationCore(source, n_envs, options))


def check_start_poses(poses, parts: FaceParts, shape: tuple, env_ids=None) -> np.ndarray:
    """The reset option ``poses`` of a face, start poses ``(x, y, theta)`` of ``shape`` (``(N, 3)``
    or ``(B, N, 3)``, of which the rows ``env_ids`` start, default all), as a float64 array; a
    ValueError when an entry is not a real number or when the poses put robots in collision
    (:func:`~vs_formation_env.config.start_collision`: two robots within each other's collision
    distance, or a robot within an obstacle's, at ``t = 0``). The obstacles are those of the face's
    scenario; a source that draws a new field at each reset (not drawn yet) has the robots checked
    against each other only. A wrong shape or a NaN is left to the simulator's check, which names
    the shape."""
    poses = real_array("reset option 'poses'", poses)
    if poses.shape == shape and np.isfinite(poses).all():
        fixed = isinstance(parts.source, Scenario)
        sc = parts.source if fixed else parts.scenario  # the shared limits of any field drawn
        rows = poses.reshape(-1, *shape[-2:])
        for b in range(len(rows)) if env_ids is None else env_ids:
            hit = start_collision(sc, rows[b, :, :2], obstacles=fixed)
            if hit is not None:
                where = f" of env {b}" if len(shape) == 3 else ""
                raise ValueError(f"reset option 'poses'{where} starts the robots in collision: {hit}")
    return poses


def check_render_envs(render_envs, n_envs: int) -> tuple[int, ...]:
    """The envs a batched face draws: indices in ``[0, n_envs)``."""
    return tuple(check_int("render_envs", b, low=0, high=n_envs - 1) for b in render_envs)


class SingleEnvFace(DrawsFrames):
    """The episode of one formation, as the ParallelEnv and the registered Gymnasium env run it.

    The face calls :meth:`_build` in its constructor (it sets ``options``, ``core``,
    ``render_mode``), :meth:`_start` in its ``reset`` and :meth:`_advance` in its ``step``; it has
    ``metadata["render_modes"]``."""

    def _build(self, scenario, render_mode: str | None, overrides: dict, max_steps: int | None = None) -> FaceParts:
        parts = build_face(
            scenario,
            1,
            overrides,
            render_mode=render_mode,
            render_modes=self.metadata["render_modes"],
            max_steps=max_steps,
            max_steps_name="max_cycles",
        )
        self.options, self.core, self.render_mode = parts.options, parts.core, render_mode
        self._parts = parts  # its source and first scenario, against which reset's poses are checked
        self._fit = parts.fit  # what a snapshot's scenario must share with this env's spaces
        self._done = True
        return parts

    def _start(self, seed: int | None, options: dict | None) -> StepRecord:
        """Reset the core as ``reset(seed=seed, options=options)`` asks (see :data:`RESET_OPTIONS`);
        the episode is then running."""
        poses = snapshot = None
        if options is not None:
            if not isinstance(options, dict):
                raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
            misplaced = [k for k in RESET_ARGUMENTS if k in options]
            if misplaced:
                raise ValueError(
                    f"reset option {misplaced[0]!r} is not an option: pass it as reset({misplaced[0]}=...); "
                    f"the options are {list(RESET_OPTIONS)}"
                )
            unknown = sorted(map(str, set(options) - set(RESET_OPTIONS)))
            if unknown:  # PettingZoo's own API test passes an arbitrary key, so this warns
                import gymnasium

                gymnasium.logger.warn(f"reset options {unknown} are ignored; valid: {list(RESET_OPTIONS)}")
            poses, snapshot = options.get("poses"), options.get("snapshot")
            if snapshot is not None and poses is not None:
                raise ValueError("reset options 'poses' and 'snapshot' exclude each other: a snapshot holds the poses")
            if poses is not None:
                poses = check_start_poses(poses, self._parts, (self.core.sim.n_robots, 3))[None]
        if snapshot is not None:
            if not isinstance(snapshot, Snapshot):
                raise ValueError(
                    f"reset option 'snapshot' must be a snapshot() of an env, got {type(snapshot).__name__}"
                )
            try:
                check_snapshot(snapshot, self.core.sim.n_robots, self._fit, clock=self.core.clock)
            except ValueError as exc:
                raise ValueError(f"reset option 'snapshot': {exc}") from None
            self.core.reset(seed=seed)  # the seed seeds the resets after this one
            rec = self.core.restore([snapshot])
        else:
            rec = self.core.reset(seed=seed, poses=poses)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return rec

    def _advance(self, actions: np.ndarray, checked: bool = False) -> tuple:
        """One step under ``(N, 2)`` env actions: ``(record, rewards (N,), terminated, truncated,
        observations (N, size))``, in one compiled call (``FormationCore.act_observe``).
        ``checked``: the face has made ``actions`` a finite float64 ``(N, 2)`` array."""
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        rec, rewards, term, trunc, obs = self.core.act_observe(actions[None], checked=checked)
        term, trunc = bool(term[0]), bool(trunc[0])
        if term or trunc:
            self._done = True
        if self.render_mode == "human":
            self.render()
        return rec, rewards[0], term, trunc, obs[0]

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        return self.frames((0,))[0]

    def close(self):
        self.close_renderer()
