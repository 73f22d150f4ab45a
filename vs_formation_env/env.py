"""The PettingZoo ParallelEnv (and its AEC form): a thin face over :class:`FormationSim`."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from ._jit import jit
from .config import FIELD_NAMES, Scenario, check_choice, check_int, check_number, reject_unknown
from .controllers import C1Gains, C1Policy
from .observation import ObsLayout, build_observations
from .rollout import EpisodeClock
from .scenarios import get_scenario_source
from .sim import (
    E_AT_END,
    E_F,
    E_FOBJ,
    E_S,
    E_SDOT,
    E_V,
    P_DT,
    R_CLEAR_OBS,
    R_CLEAR_ROB,
    R_E,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_THD,
    R_XD,
    R_XI_TH,
    R_XI_X,
    FormationSim,
)

ACTION_MODES = ("absolute", "residual")
#: Keys of ``reset(options=...)``: ``poses``, an ``(N, 3)`` array of start poses (x, y, theta).
RESET_OPTIONS = ("poses",)


@dataclass(frozen=True)
class EnvOptions:
    """Options of the environment faces (the task itself is the :class:`Scenario`)."""

    #: ``"absolute"``: the action is (v, w) in m/s and rad/s; ``"residual"``: an action in [-1, 1]^2,
    #: times ``residual_scale`` times the limits, is added to the C1 action.
    action_mode: str = "absolute"
    #: Fraction of (v_max, w_max) that a full residual action adds.
    residual_scale: float = 0.3
    #: End the episode for every robot at the first collision.
    terminate_on_collision: bool = True
    #: Penalty given to a robot that collides (once, at the step it happens).
    collision_penalty: float = 10.0
    #: Cap on Gamma_i in the reward and the observation.
    gamma_cap: float = 10.0
    #: Weight of the tracking term e_i of F_obj in the reward.
    tracking_weight: float = 1.0
    #: Weight of the progress term s' dt (shared equally by the robots).
    progress_weight: float = 1.0
    #: Truncate after this many steps (``None``: the scenario's time limit over dt).
    max_steps: int | None = None
    #: K nearest obstacles in the observation.
    k_obstacles: int = 4
    #: K nearest other robots in the observation.
    k_robots: int = 3
    #: Append the scripted C1 action to each robot's observation.
    include_c1_action: bool = False
    #: Gains of the C1 controller whose reference (and, in residual mode, action) the env uses.
    c1_gains: C1Gains = dataclasses.field(default_factory=C1Gains)

    def __post_init__(self):
        check_choice("action_mode", self.action_mode, ACTION_MODES)
        for name in ("residual_scale", "collision_penalty", "tracking_weight", "progress_weight"):
            check_number(name, getattr(self, name), low=0.0)
        check_number("gamma_cap", self.gamma_cap, low=0.0, low_open=True)
        for name in ("terminate_on_collision", "include_c1_action"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.max_steps is not None:
            check_int("max_steps", self.max_steps, low=1)
        check_int("k_obstacles", self.k_obstacles, low=0, high=64)
        check_int("k_robots", self.k_robots, low=0, high=64)
        if not isinstance(self.c1_gains, C1Gains):
            raise ValueError(f"c1_gains must be a C1Gains, got {self.c1_gains!r}")

    @property
    def layout(self) -> ObsLayout:
        return ObsLayout(self.k_obstacles, self.k_robots, self.include_c1_action, self.gamma_cap)


OPTION_NAMES = tuple(f.name for f in dataclasses.fields(EnvOptions))


def split_overrides(overrides: dict) -> tuple[dict, dict]:
    """Keyword overrides -> (scenario fields, env options); unknown names are an error."""
    reject_unknown("env", overrides, FIELD_NAMES + OPTION_NAMES)
    return ({k: v for k, v in overrides.items() if k in FIELD_NAMES},
            {k: v for k, v in overrides.items() if k in OPTION_NAMES})


#: record columns read into each robot's info, in this order
_INFO_COLUMNS = [R_GAMMA_OBS, R_GAMMA_ROB, R_E, R_CLEAR_OBS, R_CLEAR_ROB]


@jit
def _reward_kernel(robot, env, collided, params, tracking_weight, gamma_cap, progress_weight, penalty, out):
    B, n = collided.shape
    for b in range(B):
        dt = params[b, P_DT]
        progress = progress_weight / n * env[b, E_SDOT]
        for i in range(n):
            gamma = min(robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB], gamma_cap)
            out[b, i] = (progress - tracking_weight * robot[b, i, R_E] - gamma) * dt
            if collided[b, i]:
                out[b, i] -= penalty


class FormationCore:
    """What every face shares: the simulator, the env's C1, reward and episode logic, batched.

    Reward of robot i at a step (DESIGN.md decision 3):
    ``-(tracking_weight * e_i + min(Gamma_i, gamma_cap)) * dt + progress_weight * s' * dt / N``
    ``- collision_penalty`` if robot i collided during the step.
    """

    def __init__(self, source, n_envs: int, options: EnvOptions, sim: FormationSim | None = None):
        """:param sim: an existing simulator to serve (then ``source`` and ``n_envs`` are ignored)."""
        self.options = options
        self.sim = sim if sim is not None else FormationSim(source, n_envs=n_envs)
        self.c1 = C1Policy(options.c1_gains)
        self.layout = options.layout
        self.clock = EpisodeClock(self.sim, options.terminate_on_collision, options.max_steps)

    def reset(self, seed=None, env_ids=None, poses=None):
        rec = self.sim.reset(seed=seed, env_ids=env_ids, poses=poses)
        self.sync(env_ids)
        return rec

    def sync(self, env_ids=None) -> None:
        """Start the env's C1 and clock on envs that the simulator has just reset."""
        self.c1.reset(self.sim, env_ids)
        self.clock.reset(self.sim.record, env_ids)
        self.base = self.c1.act(self.sim)

    def refresh(self) -> None:
        """Follow a step that someone else applied to the simulator."""
        self.base = self.c1.act(self.sim)

    def from_normalised(self, action: np.ndarray) -> np.ndarray:
        """(B, N, 2) actions in [-1, 1] -> env actions: times the limits (absolute) or as is (residual)."""
        action = np.clip(action, -1.0, 1.0)
        if self.options.action_mode == "absolute":
            return action * self.limits()
        return action

    def limits(self):
        return self.sim.limits[:, None, :]  # (B, 1, 2)

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """(B, N, 2) env actions -> (v, w) for the simulator, per the action mode.

        The simulator saturates to the limits, so no clip is needed here beyond the residual's.
        """
        if self.options.action_mode == "residual":
            return self.base + np.clip(action, -1.0, 1.0) * (self.options.residual_scale * self.limits())
        return action

    def step(self, physical: np.ndarray):
        rec = self.sim.step(physical)
        self.base = self.c1.act(self.sim)
        return rec

    def observations(self) -> np.ndarray:
        return build_observations(self.sim, self.sim.record, self.c1.reference, self.base, self.layout)

    def rewards(self, rec) -> np.ndarray:
        """``(B, N)`` rewards of the step that produced ``rec`` (see the class docstring)."""
        o = self.options
        out = np.empty(rec.collided.shape)
        _reward_kernel(rec.robot, rec.env, rec.collided, self.sim.params, o.tracking_weight, o.gamma_cap,
                       o.progress_weight, o.collision_penalty, out)
        return out



class FormationParallelEnv(ParallelEnv):
    """Virtual-structure formation control among round obstacles (Chen et al. 2020).

    ## Description
    N unicycle robots keep the place-holders of a virtual structure whose centre
    moves along a path ``R0(s)``; the simulator advances ``s`` by the scenario's
    law (``time``, ``P1`` or ``P2``). Round obstacles and the other robots
    repel through the potential Gamma (eqs. 5-7). The paper's controller C1
    is available as the scripted baseline (``scripted_policy("c1", env)``)
    and, in residual mode, as the base the action corrects.

    ## Agents
    ``robot_0 ... robot_{N-1}``; all act every step and all leave together.

    ## Action space
    ``action_mode="absolute"``: ``Box([-v_max, -w_max], [v_max, w_max])``, (v, w) in m/s,
    rad/s (defaults 0.7, 3.0). ``action_mode="residual"``: ``Box(-1, 1, (2,))``; the
    applied action is ``clip(a_C1 + residual_scale * a * (v_max, w_max))``. Finite
    values outside the box are clipped; NaN/inf, a wrong shape, or a missing or
    unknown agent raise ``ValueError`` and leave the env unchanged.

    ## Observation space
    A float32 Box of ``ObsLayout.size`` entries per robot (58 by default), the
    same for any N; see ``ObsLayout.table()`` and the README for the table.

    ## Rewards
    Per robot, per step: ``-(e_i + min(Gamma_i, gamma_cap)) dt + s' dt / N``, minus
    ``collision_penalty`` at a collision; ``e_i`` is robot i's tracking term of
    F_obj (eq. 39). Robots' rewards sum to the team's. Unclipped F_obj is in info.

    ## Episode end
    Termination: a collision (``terminate_on_collision``). Truncation: ``settle_time``
    after ``s`` reached the path's end, or the scenario's time limit
    (``max_steps``).

    ## Info
    Per robot: ``pose``, ``desired_pose``, ``reference_pose``, ``gamma``,
    ``formation_error``, ``tracking_term``, ``obstacle_clearance``,
    ``robot_clearance`` (``None`` when there is no obstacle / no other robot), ``collided``;
    and ``team`` with ``f_obj``, ``V``, ``F``,
    ``s``, ``sdot``, ``t``, ``at_end``.

    ## Arguments
    ``parallel_env(scenario="paper_set1", render_mode=None, **overrides)``: any
    :class:`Scenario` field (``dt``, ``path_law``, ``v_max``, ``w_max``, ...) or
    :class:`EnvOptions` field (``action_mode``, ``terminate_on_collision``,
    ``max_steps``, ...). ``scenario`` is a registered name, a ``.toml`` file,
    ``random_<level>_<split>_<seed>`` (one field) or ``random_<level>_<split>``
    (a new field at every reset).

    ## Version History
    * v0: initial release.

    >>> import vs_formation_env
    >>> env = vs_formation_env.parallel_env("paper_set1")
    >>> obs, infos = env.reset(seed=0)
    >>> sorted(obs)
    ['robot_0', 'robot_1', 'robot_2']
    >>> obs["robot_0"].shape
    (58,)
    """

    metadata = {"name": "vs_formation_v0", "render_modes": ["human", "rgb_array"], "render_fps": 20,
                "is_parallelizable": True}

    def __init__(self, scenario="paper_set1", render_mode: str | None = None, max_cycles: int | None = None,
                 **overrides):
        if max_cycles is not None:  # pettingzoo.make's name for max_steps
            overrides.setdefault("max_steps", max_cycles)
        scenario_kw, option_kw = split_overrides(overrides)
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        self.options = EnvOptions(**option_kw)
        self._source = get_scenario_source(scenario, **scenario_kw)
        self.render_mode = render_mode
        self.core = FormationCore(self._source, 1, self.options)
        sc = self.core.sim.scenarios[0]
        self.possible_agents = [f"robot_{i}" for i in range(sc.n_robots)]
        self.agents: list[str] = []
        lo, hi = self.options.layout.bounds(sc.v_max, sc.w_max)
        self._obs_space = spaces.Box(lo, hi, dtype=np.float32)
        if self.options.action_mode == "residual":
            self._act_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        else:
            lim = np.array([sc.v_max, sc.w_max], dtype=np.float32)
            self._act_space = spaces.Box(-lim, lim, dtype=np.float32)
        self._renderer = None
        self._done = True

    @property
    def scenario(self) -> Scenario:
        return self.core.sim.scenarios[0]

    @functools.cache  # noqa: B019 - one space object per agent, as PettingZoo expects
    def observation_space(self, agent):
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent):
        return self._act_space

    def reset(self, seed=None, options=None):
        poses = None
        if options is not None:
            if not isinstance(options, dict):
                raise ValueError(f"reset options must be a dict or None, got {type(options).__name__}")
            unknown = sorted(set(options) - set(RESET_OPTIONS))
            if unknown:  # PettingZoo's own API test passes an arbitrary key, so this warns
                import gymnasium

                gymnasium.logger.warn(f"reset options {unknown} are ignored; valid: {list(RESET_OPTIONS)}")
            poses = options.get("poses")
            if poses is not None:
                poses = np.asarray(poses, dtype=np.float64)[None]
        rec = self.core.reset(seed=seed, poses=poses)
        self.agents = list(self.possible_agents)
        self._done = False
        if self.render_mode == "human":
            self.render()
        return self._obs_dict(), self._infos(rec)

    def step(self, actions):
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        arr = self._check_actions(actions)
        physical = self.core.to_physical(arr[None])
        rec = self.core.step(physical)
        term, trunc = self.core.clock.update(rec)
        rewards = self.core.rewards(rec)[0]
        obs, infos = self._obs_dict(), self._infos(rec)
        agents = self.agents
        r = {a: float(rewards[i]) for i, a in enumerate(agents)}
        te = {a: bool(term[0]) for a in agents}
        tr = {a: bool(trunc[0]) for a in agents}
        if term[0] or trunc[0]:
            self.agents = []
            self._done = True
        if self.render_mode == "human":
            self.render()
        return obs, r, te, tr, infos

    def _check_actions(self, actions) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if len(actions) != len(self.agents) or any(a not in actions for a in self.agents):
            missing = [a for a in self.agents if a not in actions]
            unknown = [a for a in actions if a not in self.agents]
            raise ValueError(f"actions must name exactly the live agents {self.agents}; "
                             f"missing {missing}, unknown {unknown}")
        try:
            out = np.array([actions[a] for a in self.agents], dtype=np.float64)
        except (ValueError, TypeError):
            out = None
        if out is None or out.shape != (len(self.agents), 2):
            for a in self.agents:
                shape = np.shape(actions[a])
                if shape != (2,):
                    raise ValueError(f"action of {a} must have shape (2,), got {shape}")
        if not np.isfinite(out).all():
            bad = [a for i, a in enumerate(self.agents) if not np.isfinite(out[i]).all()]
            raise ValueError(f"action of {bad[0]} must be finite, got {out[self.agents.index(bad[0])].tolist()}")
        return out

    def _obs_dict(self):
        obs = self.core.observations()[0]
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, rec):
        """Info dicts; arrays are read-only views of the step's record (never recycled while held)."""
        ref = self.core.c1.reference[0].copy()
        env = rec.env[0].tolist()
        team = {"f_obj": env[E_FOBJ], "V": env[E_V], "F": env[E_F], "s": env[E_S], "sdot": env[E_SDOT],
                "t": float(rec.t[0]), "at_end": env[E_AT_END] != 0.0}
        robot = rec.robot[0]
        pose, desired, xi = rec.pose[0], robot[:, R_XD:R_THD + 1], robot[:, R_XI_X:R_XI_TH + 1]
        rows = robot[:, _INFO_COLUMNS].tolist()  # one conversion for every scalar of every robot
        hit = rec.collided[0].tolist()
        inf = float("inf")
        return {a: {"pose": pose[i], "desired_pose": desired[i], "reference_pose": ref[i, :3],
                    "gamma": rows[i][0] + rows[i][1], "formation_error": xi[i], "tracking_term": rows[i][2],
                    "obstacle_clearance": rows[i][3] if rows[i][3] != inf else None,
                    "robot_clearance": rows[i][4] if rows[i][4] != inf else None,
                    "collided": hit[i], "team": team}
                for i, a in enumerate(self.possible_agents)}

    def baseline_actions(self) -> dict:
        """The scripted C1 action for each live agent at the current state (physical units)."""
        return {a: self.core.base[0, i].copy() for i, a in enumerate(self.agents)}

    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.render_mode)
        return self._renderer.draw(self.core.sim, self.core.c1.reference, 0)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self):
        """The global state: every robot's pose and the path parameter, float32."""
        return np.concatenate([self.core.sim.pose[0].ravel(), self.core.sim.s[:1]]).astype(np.float32)


def parallel_env(scenario="paper_set1", render_mode=None, **overrides) -> FormationParallelEnv:
    """The PettingZoo ParallelEnv; see :class:`FormationParallelEnv`."""
    return FormationParallelEnv(scenario, render_mode=render_mode, **overrides)


def env(scenario="paper_set1", render_mode=None, **overrides):
    """The AEC form: ``parallel_to_aec`` with out-of-bounds clipping and order enforcement."""
    aec = parallel_to_aec(parallel_env(scenario, render_mode=render_mode, **overrides))
    aec = wrappers.ClipOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)


raw_env = parallel_env
