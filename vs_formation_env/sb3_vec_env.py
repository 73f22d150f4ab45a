"""A Stable-Baselines3 ``VecEnv`` over the batched simulator (no SuperSuit in between).

Per-robot mode (default, parameter sharing): each robot of each of the B envs
is one slot, so ``num_envs = B * N``; slot ``b * N + i`` is robot ``i`` of env
``b``, its observation is robot i's (``ObsLayout``) and its reward robot i's.
Centralised mode: one slot per env, with the joint observation and action.

Actions are the normalised ``[-1, 1]^2`` per robot: times the limits in
absolute mode, the residual on C1 in residual mode (zero reproduces C1).

When env ``b``'s episode ends, all its slots are done together; their infos
hold ``terminal_observation`` and ``TimeLimit.truncated`` (True when the
episode was cut by the clock, not ended by a collision), ``formation`` (the
run's metrics, :mod:`vs_formation_env.metrics`), and env ``b`` is reset at
once: the returned observation is the new episode's first. ``seed(k)``
seeds the next reset: env ``b`` gets the seed of its first slot.

There are no sub-envs: ``get_attr``, ``set_attr`` and ``env_method`` reach this VecEnv itself,
whose attributes every slot shares. ``env_method`` of a method with a row per slot
(:data:`PER_SLOT_METHODS`, e.g. ``baseline_actions``) gives each slot its own row; ``set_attr``
refuses ``indices`` that leave out a slot (it cannot set a value for some slots only) and the
attributes fixed when the VecEnv is made (:data:`FIXED_ATTRIBUTES`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn
except ImportError as exc:  # pragma: no cover - exercised only without the train extra
    raise ImportError('the SB3 VecEnv needs stable-baselines3: pip install -e ".[train]"') from exc

from .checks import reals_only, shown
from .config import check_bool, check_int, check_number
from .faces import build_face, check_render_envs
from .metrics import EpisodeMetrics
from .render import DrawsFrames
from .task import check_snapshot

#: Methods whose result has one row per slot: ``env_method`` gives each slot its own row.
PER_SLOT_METHODS = ("baseline_actions",)
#: Attributes fixed when the VecEnv is made (the task, the layout of the slots, the spaces): ``set_attr``
#: refuses them, as changing one would leave the simulator, the spaces and the slots disagreeing.
FIXED_ATTRIBUTES = (
    "action_space",
    "centralised",
    "core",
    "metrics",
    "n_formations",
    "n_robots",
    "num_envs",
    "observation_space",
    "options",
    "render_envs",
    "render_mode",
)


class FormationVecEnv(DrawsFrames, VecEnv):
    """B formation envs as an SB3 VecEnv.

    :param scenario: as for ``parallel_env`` (a name, a TOML file, ``random_<level>_<split>``, ...).
    :param n_envs: B, the number of simulated formations.
    :param centralised: one slot per env with joint observation/action instead of one per robot.
    :param render_mode: ``"rgb_array"``: ``render()`` / ``get_images()`` draw the formations
        ``render_envs`` (default: the first), as SB3's ``VecVideoRecorder`` needs.
    :param overrides: scenario fields and :class:`EnvOptions` fields, e.g. ``action_mode="residual"``.
    """

    def __init__(
        self,
        scenario="random_medium_train",
        n_envs: int = 16,
        centralised: bool = False,
        render_mode: str | None = None,
        render_envs: tuple[int, ...] = (0,),
        **overrides,
    ):
        centralised = check_bool("centralised", centralised)
        parts = build_face(scenario, n_envs, overrides, render_mode=render_mode, render_modes=("rgb_array",))
        self.options, self.core = parts.options, parts.core
        self.n_formations, self.n_robots = self.core.sim.n_envs, self.core.sim.n_robots
        self.centralised = centralised
        self._fit = parts.fit  # what a start_from snapshot's scenario must share with the spaces
        per = 1 if not centralised else self.n_robots
        slots = self.n_formations * (1 if centralised else self.n_robots)
        self.render_mode = render_mode  # read by VecEnv.__init__ through get_attr
        super().__init__(slots, parts.observation_space(per), parts.normalised_action_space(per))
        self.render_envs = check_render_envs(render_envs, self.n_formations)
        self.metrics = EpisodeMetrics(self.n_formations, self.n_robots)
        self._actions: np.ndarray | None = None
        self._started = False
        self._starts: list = []  # snapshots a share of the resets start from (start_from)
        self._start_fraction = 0.0
        self._start_rng = np.random.default_rng(0)

    def start_from(self, snapshots, fraction: float, seed: int = 0) -> None:
        """From the next reset on, each formation that resets starts, with probability ``fraction``,
        at one of ``snapshots`` (drawn uniformly; :meth:`FormationCore.snapshot`, e.g. the moments C1
        got trapped) instead of a fresh field: exploration where the baseline struggles. Its episode
        goes on from there (the snapshot's clock, ``s`` and C1 memory). ``fraction`` 0 turns it off."""
        fraction = check_number("fraction", fraction, low=0.0, high=1.0)
        seed = check_int("seed", seed, low=0)
        if not isinstance(snapshots, (list, tuple)):
            raise ValueError(f"snapshots must be a list of Snapshots, got {type(snapshots).__name__}")
        if fraction > 0.0 and not snapshots:
            raise ValueError("snapshots must not be empty when fraction > 0")
        for x in snapshots:  # every one is checked before anything changes
            check_snapshot(x, self.n_robots, self._fit, clock=self.core.clock)
        self._starts, self._start_fraction = list(snapshots), fraction
        self._start_rng = np.random.default_rng(seed)

    def _restart(self, env_ids: np.ndarray) -> None:
        """After a reset of ``env_ids``: start the share :meth:`start_from` asks for at snapshots."""
        if not self._start_fraction:
            return
        pick = env_ids[self._start_rng.random(env_ids.size) < self._start_fraction]
        if pick.size:
            chosen = self._start_rng.integers(len(self._starts), size=pick.size)
            self.core.restore([self._starts[k] for k in chosen], env_ids=pick)

    # -- layout of slots ------------------------------------------------------------------
    def _to_slots(self, per_robot: np.ndarray) -> np.ndarray:
        """(B, N, ...) -> (num_envs, ...)."""
        B, N = self.n_formations, self.n_robots
        if self.centralised:
            return per_robot.reshape(B, -1) if per_robot.ndim > 2 else per_robot.sum(axis=1)
        return per_robot.reshape(B * N, *per_robot.shape[2:])

    def _obs(self) -> np.ndarray:
        return self._to_slots(self.core.observations())

    # -- VecEnv API -----------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        seeds = None
        if any(s is not None for s in self._seeds):
            per = 1 if self.centralised else self.n_robots
            seeds = [
                int(self._seeds[b * per]) if self._seeds[b * per] is not None else b for b in range(self.n_formations)
            ]
        self.core.reset(seed=seeds)
        self._restart(np.arange(self.n_formations))
        self.metrics.reset(record=self.core.sim.record)
        self._reset_seeds()
        self._reset_options()
        self._started = True
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if not self._started:
            raise RuntimeError("reset() the VecEnv before stepping it")
        want = (self.num_envs, *self.action_space.shape)
        try:
            a = np.asarray(self._actions, dtype=np.float64)
            if not reals_only(self._actions):  # numpy would read True and '1' as 1.0
                raise TypeError
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"actions must be an array of numbers of shape {want}; nothing was stepped") from None
        if a.shape != want:  # a transposed or flat array of the same size would scramble the robots
            raise ValueError(f"actions must have shape {want}, got {a.shape}; nothing was stepped")
        a = a.reshape(self.n_formations, self.n_robots, 2)
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (found NaN or inf); nothing was stepped")
        core = self.core
        rec, rewards, terminated, truncated, obs = core.act_observe(
            core.from_normalised(a), metrics=self.metrics, checked=True
        )
        done_envs = np.flatnonzero(terminated | truncated)
        obs = self._to_slots(obs)
        per = 1 if self.centralised else self.n_robots
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        dones = np.zeros(self.num_envs, dtype=bool)
        if done_envs.size:
            summaries = {int(b): self.metrics.summary(int(b)) for b in done_envs}
            core.reset(env_ids=done_envs)
            self._restart(done_envs)
            self.metrics.reset(done_envs, core.sim.record)
            fresh = self._obs()
            for b in done_envs:
                for q in range(b * per, (b + 1) * per):
                    dones[q] = True
                    infos[q]["terminal_observation"] = obs[q].copy()  # obs[q] is overwritten below
                    infos[q]["TimeLimit.truncated"] = bool(truncated[b] and not terminated[b])
                    infos[q]["formation"] = summaries[int(b)]
                obs[b * per : (b + 1) * per] = fresh[b * per : (b + 1) * per]
        return obs, self._to_slots(rewards), dones, infos  # float64: returns equal the env's exactly

    def close(self) -> None:
        self.close_renderer()

    def get_images(self) -> list[np.ndarray]:
        """Frames of the formations ``render_envs`` (``render_mode="rgb_array"``); SB3's ``render``
        tiles them."""
        return [] if self.render_mode is None else self.frames(self.render_envs)

    def baseline_actions(self) -> np.ndarray:
        """C1's actions for the current state, in the normalised action space of the slots:
        ``(num_envs, 2)`` (``(num_envs, 2N)`` centralised), slot ``q``'s in row ``q``."""
        if not self._started:
            raise RuntimeError("baseline_actions() called before reset(): reset the VecEnv first")
        lim = self.core.limits()
        if self.options.action_mode == "residual":
            return np.zeros((self.num_envs, self.action_space.shape[0]), dtype=np.float32)
        return self._to_slots(np.clip(self.core.base / lim, -1, 1)).astype(np.float32)

    # attributes and methods are those of this VecEnv itself: there are no sub-envs
    def _slots(self, indices) -> list[int]:
        """``indices`` (None, an int or a list of them, as SB3 takes them) as slot numbers in
        ``[0, num_envs)``, or a ValueError."""
        return [check_int("indices", q, low=0, high=self.num_envs - 1) for q in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._slots(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set ``attr_name`` of this VecEnv, shared by every slot: ``indices`` must be None or name
        every slot, and an attribute of :data:`FIXED_ATTRIBUTES` is refused (make a new VecEnv)."""
        if attr_name in FIXED_ATTRIBUTES:
            raise ValueError(
                f"set_attr: {attr_name!r} is fixed when the VecEnv is made (the task, the slots, the spaces); "
                f"make a new FormationVecEnv with it instead"
            )
        slots = self._slots(indices)
        if indices is not None and sorted(set(slots)) != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr: indices {shown(indices)} leave out slots, but this VecEnv is one batched "
                f"simulator whose attributes every slot shares; set {attr_name!r} without indices"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call ``method_name`` of this VecEnv once (there is one batched env) and give each slot of
        ``indices`` its result: its own row for :data:`PER_SLOT_METHODS`, else the whole result."""
        slots = self._slots(indices)
        method = getattr(self, method_name, None)
        if not callable(method):
            raise AttributeError(f"FormationVecEnv has no method {method_name!r}")
        result = method(*method_args, **method_kwargs)
        if method_name in PER_SLOT_METHODS:
            return [result[q] for q in slots]
        return [result for _ in slots]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._slots(indices)]


def team_shares(team_sizes, n_envs: int) -> list[int]:
    """The formations of each team size in a :class:`MixedTeamVecEnv` of ``n_envs``: equal shares of
    the ``n_envs * mean(team_sizes)`` robot slots, so every size trains on as many robot-steps
    (size ``k`` gets ``round(n_envs * mean / (len(team_sizes) * k))`` formations, at least one)."""
    mean = sum(team_sizes) / len(team_sizes)
    return [max(1, round(n_envs * mean / (len(team_sizes) * k))) for k in team_sizes]


class MixedTeamVecEnv(VecEnv):
    """Teams of several sizes in one SB3 VecEnv: a :class:`FormationVecEnv` per team size over the
    same random-field suite, their slots one after the other (the sizes in the order given).

    Every formation keeps its size (a simulator's N is fixed); each size's fields are drawn from
    the suite as for one size (:func:`~vs_formation_env.scenarios.random_field` with ``n_robots``).
    The observation has the same size for any team (``ObsLayout`` reads the ``k_robots`` nearest
    neighbours, padded), so one per-robot policy acts in all of them; centralised mode, whose joint
    observation grows with N, is refused.

    :param scenario: a random suite ``random_<level>_<split>``.
    :param team_sizes: the team sizes, e.g. ``(2, 3, 4)``.
    :param n_envs: formations' worth of robot slots, shared equally among the sizes (:func:`team_shares`).
    :param overrides: scenario fields and :class:`EnvOptions` fields, for every size.

    ``get_attr`` gives each slot its own team's value (``n_robots`` is per slot); ``set_attr`` and
    ``env_method`` reach the teams holding the slots; ``seed(k)`` seeds slot ``q`` with ``k + q``
    as in SB3's VecEnv.
    """

    def __init__(self, scenario="random_medium_train", team_sizes=(2, 3, 4), n_envs: int = 32, **overrides):
        from .options import split_overrides
        from .scenarios import RandomFieldSampler, check_team_sizes, parse_random_name

        parsed = parse_random_name(scenario) if isinstance(scenario, str) else None
        if parsed is None or parsed.seed is not None:
            raise ValueError(
                f"scenario must be a random suite random_<level>_<split> (a new field at each reset) for teams "
                f"of several sizes, got {shown(scenario)}"
            )
        if overrides.get("centralised"):
            raise ValueError("centralised mode's joint observation grows with N: teams of several sizes are per robot")
        sizes = check_team_sizes(team_sizes)
        n_envs = check_int("n_envs", n_envs, low=1)
        scenario_kw, option_kw = split_overrides({k: v for k, v in overrides.items() if k != "centralised"})
        self.team_sizes = sizes
        self.teams = [
            FormationVecEnv(
                RandomFieldSampler(parsed.level, parsed.split, n_robots=k, **scenario_kw), n_envs=m, **option_kw
            )
            for k, m in zip(sizes, team_shares(sizes, n_envs), strict=True)
        ]
        self.offsets = np.cumsum([0] + [t.num_envs for t in self.teams])
        first = self.teams[0]
        self.options, self.centralised, self.render_mode = first.options, False, None
        super().__init__(int(self.offsets[-1]), first.observation_space, first.action_space)

    def _where(self, q: int) -> tuple[int, int]:
        """Slot ``q`` as ``(team, slot within the team)``."""
        t = int(np.searchsorted(self.offsets, q, side="right")) - 1
        return t, q - int(self.offsets[t])

    def _by_team(self, indices) -> dict[int, list[int]]:
        """``indices`` grouped by team, as slots within each team, in order."""
        groups: dict[int, list[int]] = {}
        for q in self._get_indices(indices):
            t, j = self._where(check_int("indices", q, low=0, high=self.num_envs - 1))
            groups.setdefault(t, []).append(j)
        return groups

    def reset(self) -> VecEnvObs:
        for t, team in enumerate(self.teams):  # each team's slots keep the seeds and options SB3 set for them
            team._seeds = self._seeds[self.offsets[t] : self.offsets[t + 1]]
            team._options = self._options[self.offsets[t] : self.offsets[t + 1]]
        obs = np.concatenate([team.reset() for team in self.teams])
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        want = (self.num_envs, *self.action_space.shape)
        shape = getattr(actions, "shape", None)
        if shape != want:  # split by slots below: a wrong shape would hand robots the wrong rows
            raise ValueError(f"actions must have shape {want}, got {shape}; nothing was stepped")
        for t, team in enumerate(self.teams):
            team.step_async(actions[self.offsets[t] : self.offsets[t + 1]])

    def step_wait(self) -> VecEnvStepReturn:
        results = [team.step_wait() for team in self.teams]
        obs, rewards, dones, infos = zip(*results, strict=True)
        return np.concatenate(obs), np.concatenate(rewards), np.concatenate(dones), [i for part in infos for i in part]

    def close(self) -> None:
        for team in self.teams:
            team.close()

    def get_images(self) -> list[np.ndarray]:
        return []

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [v for t, js in self._by_team(indices).items() for v in self.teams[t].get_attr(attr_name, js)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set ``attr_name`` of every team (``indices`` must be None: a team's slots share it)."""
        if indices is not None:
            raise ValueError(f"set_attr: set {attr_name!r} without indices; every team's slots share it")
        for team in self.teams:
            team.set_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [
            v
            for t, js in self._by_team(indices).items()
            for v in self.teams[t].env_method(method_name, *method_args, indices=js, **method_kwargs)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
