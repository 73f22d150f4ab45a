"""The PettingZoo ParallelEnv (and its AEC form): a thin face over :class:`FormationSim`."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from .checks import reals_only
from .config import Scenario, all_finite, shown
from .faces import RESET_OPTIONS as RESET_OPTIONS  # reset()'s keys, named here as before
from .faces import SingleEnvFace
from .info import OUTCOME_INFO_KEYS

#: Robot positions in :meth:`FormationParallelEnv.state` are clipped to +-this, m.
STATE_POS_RANGE = 1000.0


class FormationParallelEnv(SingleEnvFace, ParallelEnv):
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
    same for any N; see ``ObsLayout.table()`` and docs/env.md for the table.

    ## Rewards
    Per robot, per step: ``-(e_i + min(Gamma_i, gamma_cap)) dt + s' dt / N``, minus
    ``collision_penalty`` at a collision; ``e_i`` is robot i's tracking term of
    F_obj (eq. 39). Robots' rewards sum to the team's. Unclipped F_obj is in info.

    ## Episode end
    Termination: a collision (``terminate_on_collision``). Truncation: ``settle_time``
    after ``s`` reached the path's end, or the scenario's time limit
    (``max_steps``).

    ## Info
    Per robot, flat (numbers and fixed-shape arrays, see :data:`~vs_formation_env.task.ROBOT_INFO_KEYS`): ``pose``,
    ``desired_pose``, ``reference_pose`` (each ``(3,)``), ``gamma``, ``formation_error`` (``(3,)``),
    ``tracking_term``, ``obstacle_clearance``, ``robot_clearance`` (``inf`` when there is no
    obstacle / no other robot), ``collided``, the step's reward by term (``reward_tracking``,
    ``reward_gamma``, ``reward_progress``, ``reward_collision``: they sum to the reward) and the
    safety ``cost`` (1.0 in collision or within ``shield_clearance`` of one, else 0.0); and the
    team's ``team_f_obj``, ``team_V``, ``team_F``, ``team_s``, ``team_sdot``, ``team_t``,
    ``team_at_end``.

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

    metadata = {
        "name": "vs_formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self, scenario="paper_set1", render_mode: str | None = None, max_cycles: int | None = None, **overrides
    ):
        parts = self._build(scenario, render_mode, overrides, max_steps=max_cycles)  # pettingzoo.make's max_cycles
        sc = parts.scenario
        self.possible_agents = [f"robot_{i}" for i in range(sc.n_robots)]
        self.agents: list[str] = []
        self._live: frozenset[str] = frozenset()
        self._obs_space = parts.observation_space()
        self._act_space = parts.env_action_space()
        per = np.array([STATE_POS_RANGE, STATE_POS_RANGE, np.pi], dtype=np.float32)
        n = len(self.possible_agents)
        self._state_space = spaces.Box(
            np.append(-np.tile(per, n), np.float32(0.0)), np.append(np.tile(per, n), np.float32(1.0)), dtype=np.float32
        )

    @property
    def scenario(self) -> Scenario:
        return self.core.sim.scenarios[0]

    def observation_space(self, agent):
        """The observation space of ``agent``: one object, the same at every call, as PettingZoo
        expects (and no cache that would keep the env alive)."""
        return self._obs_space

    def action_space(self, agent):
        """The action space of ``agent``: one object, the same at every call."""
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        rec = self._start(seed, options)
        self.agents = list(self.possible_agents)
        self._live = frozenset(self.agents)  # what step's action dict must name
        return self._obs_dict(), self._infos(rec)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        if self._done:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        agents = self.agents
        rec, rewards, term, trunc, obs = self._advance(self._check_actions(actions), checked=True)
        obs, infos = dict(zip(self.possible_agents, obs, strict=True)), self._infos(rec)
        r = dict(zip(agents, rewards.tolist(), strict=True))
        te = dict.fromkeys(agents, term)
        tr = dict.fromkeys(agents, trunc)
        return obs, r, te, tr, infos

    def step_array(self, actions: np.ndarray) -> tuple:
        """Step under ``(N, 2)`` finite actions in the action space's units (agent order), without
        the dicts: ``(record, rewards (N,), terminated, truncated)``."""
        n = len(self.possible_agents)
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be an (N, 2) = ({n}, 2) array of numbers") from None
        if a.shape != (n, 2):
            raise ValueError(f"actions must have shape (N, 2) = ({n}, 2), got {a.shape}")
        return self._advance(a)[:4]

    def _advance(self, actions: np.ndarray, checked: bool = False) -> tuple:
        """:meth:`step_array` with the observations (see :meth:`SingleEnvFace._advance`); every agent
        leaves when the episode ends."""
        out = super()._advance(actions, checked)
        if self._done:
            self.agents = []
        return out

    def _check_actions(self, actions) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        if actions.keys() != self._live:
            missing = [a for a in self.agents if a not in actions]
            unknown = [a for a in actions if a not in self.agents]
            raise ValueError(
                f"actions must name exactly the live agents {self.agents}; missing {missing}, unknown {unknown}"
            )
        values = [actions[a] for a in self.agents]
        out = None
        if all(map(reals_only, values)):
            try:
                out = np.array(values, dtype=np.float64)
            except (ValueError, TypeError, OverflowError):
                out = None
        if out is None or out.shape != (len(self.agents), 2) or not all_finite(out):
            for a, v in zip(self.agents, values, strict=True):
                self.check_action(a, v)  # raises for the first agent whose action is bad
            raise ValueError("actions must be 2 finite numbers per agent")  # not reached
        return out

    def check_action(self, agent: str, action) -> np.ndarray:
        """``action`` of ``agent`` as a finite float64 ``(2,)`` array in the action space's units,
        or a ValueError naming the agent and what is wrong: not 2 real numbers (a bool or a string is
        not one), a wrong shape, a NaN or an infinity. Nothing changes either way."""
        try:
            a = np.asarray(action, dtype=np.float64) if reals_only(action) else None
        except (ValueError, TypeError, OverflowError):
            a = None
        if a is None:
            raise ValueError(f"action of {agent} must be 2 numbers, got {shown(action)}")
        if a.shape != (2,):
            raise ValueError(f"action of {agent} must have shape (2,), got {a.shape}")
        if not all_finite(a):
            raise ValueError(f"action of {agent} must be finite, got {a.tolist()}")
        return a

    def _obs_dict(self):
        return dict(zip(self.possible_agents, self.core.observations()[0], strict=True))

    def _infos(self, rec):
        """Info dicts (see :data:`~vs_formation_env.task.ROBOT_INFO_KEYS`): numbers and fixed-shape
        float arrays only, so that any stack can stack them into tensors; fresh copies, never views
        of the simulator's arrays."""
        vectors, numbers, team = self.core.info_values(rec, 0)
        vectors, numbers = iter(vectors), iter(numbers)
        out = {}
        for a, hit in zip(self.possible_agents, rec.collided[0].tolist(), strict=True):
            info = {
                "pose": next(vectors),
                "desired_pose": next(vectors),
                "reference_pose": next(vectors),
                "gamma": next(numbers),
                "formation_error": next(vectors),
                "tracking_term": next(numbers),
                "obstacle_clearance": next(numbers),
                "robot_clearance": next(numbers),
                "collided": hit,
            }
            info.update(zip(OUTCOME_INFO_KEYS, numbers, strict=False))  # takes this robot's numbers only
            info.update(team)
            out[a] = info
        return out

    def snapshot(self):
        """The env's whole state now, for ``reset(options={"snapshot": ...})`` of this or another env
        with as many robots, the same limits and the same dt: it then goes on bit for bit as this one
        would, under the same actions (a :class:`~vs_formation_env.task.Snapshot`; holds copies)."""
        if self.core.sim.record is None:
            raise RuntimeError("reset() the env before taking a snapshot")
        if self._done:
            raise RuntimeError("the episode has ended: take a snapshot before it ends (or after the next reset)")
        return self.core.snapshot(0)

    def baseline_actions(self) -> dict:
        """The scripted C1 action for each live agent at the current state (physical units)."""
        if self.core.sim.record is None:
            raise RuntimeError("baseline_actions() called before reset(): reset the env first")
        return {a: self.core.base[0, i].copy() for i, a in enumerate(self.agents)}

    @property
    def state_space(self) -> spaces.Box:
        """Box of :meth:`state`: each robot's ``(x, y, theta)`` (positions within +-STATE_POS_RANGE m,
        theta in [-pi, pi]) in agent order, then the progress ``s / s_end`` in [0, 1]. It is the same
        for every scenario a source draws, as a centralised critic needs."""
        return self._state_space

    def state(self) -> np.ndarray:
        """The global state: every robot's pose and the path progress, float32 (see :attr:`state_space`)."""
        out = np.append(self.core.sim.pose[0].ravel(), self.core.sim.s[0] / self.scenario.path.s_end)
        return np.clip(out.astype(np.float32), self._state_space.low, self._state_space.high)


def parallel_env(scenario="paper_set1", render_mode=None, **overrides) -> FormationParallelEnv:
    """The PettingZoo ParallelEnv; see :class:`FormationParallelEnv`."""
    return FormationParallelEnv(scenario, render_mode=render_mode, **overrides)


class FormationAECEnv(parallel_to_aec_wrapper):
    """The AEC form of :class:`FormationParallelEnv`: PettingZoo's ``parallel_to_aec``, with its
    dead-agent rule enforced and each action checked when it is given.

    ``step(None)`` is for a terminated or truncated agent only (it retires the agent, PettingZoo's
    ``_was_dead_step``), and such an agent's only action is None; a live agent's action must be 2
    finite numbers (:meth:`FormationParallelEnv.check_action`). A refused action raises ValueError
    and is not stored: the env is as before, and the same agent is still to act."""

    def step(self, action) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            if action is not None:
                raise ValueError(
                    f"{agent} is done (terminated or truncated): its only action is None, which retires "
                    f"it; got {shown(action)}"
                )
        elif action is None:
            raise ValueError(
                f"step(None) is for a terminated or truncated agent only; {agent} is live: give its action, 2 numbers"
            )
        else:
            action = self.env.check_action(agent, action)
        super().step(action)


def env(scenario="paper_set1", render_mode=None, **overrides):
    """The AEC form (:class:`FormationAECEnv`) with PettingZoo's order enforcement. Out-of-range
    finite actions are clipped by the env itself, silently, exactly as in the parallel form. A
    ``step`` after every agent is done is PettingZoo's no-op with its warning (``reset()`` first)."""
    return wrappers.OrderEnforcingWrapper(FormationAECEnv(parallel_env(scenario, render_mode=render_mode, **overrides)))


raw_env = parallel_env
