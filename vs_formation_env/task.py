"""The RL task every face shares: options, reward, episode clock, and the batched core the faces wrap.

The PettingZoo env (:mod:`.env`), the Gymnasium env (:mod:`.gym_env`), the SB3
VecEnv (:mod:`.vector`) and a learned policy under evaluation
(``train.policy.LearnedPolicy``) all hold one :class:`FormationCore`: the
simulator, the env's C1 (whose reference the observation carries and whose
action a residual corrects), the reward and the episode clock. A new reward
term, observation option or episode rule goes here, once, and every face has it.
"""

from __future__ import annotations

import dataclasses
import operator
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _jit
from ._jit import jit
from .config import FIELD_NAMES, check_choice, check_int, check_number, reject_unknown
from .controllers import C1Gains, C1Policy, _c1_kernel, _restamp
from .observation import ObsLayout, _obs_kernel, build_observations
from .record import (
    P_DT,
    P_INFLATE,
    R_CLEAR_OBS,
    R_CLEAR_ROB,
    R_E,
    R_FAILED,
    R_GAMMA_OBS,
    R_GAMMA_ROB,
    R_THD,
    R_XD,
    R_XI_TH,
    R_XI_X,
    REF_X,
    T_AT_END,
    T_F,
    T_FOBJ,
    T_S,
    T_SDOT,
    T_V,
    StepRecord,
)
from .sim import EnvState, FormationSim, _step_kernel, check_actions, check_state

#: ``absolute``: the action is (v, w); ``residual``: a correction added to C1's action.
ACTION_MODES = ("absolute", "residual")

#: Each robot's info entries, a number or a fixed-shape float array each (no ``None``, no nested
#: dict), so that every RL stack can stack them into tensors: ``pose``, ``desired_pose``
#: (x_di, y_di, theta_di of eq. 17), ``reference_pose`` (C1's replanned reference, eq. 26),
#: ``formation_error`` (xi of eq. 19), each ``(3,)``; ``gamma`` (Gamma_i, eq. 7),
#: ``tracking_term`` (e_i of F_obj, eq. 39), the clearances to the nearest obstacle disc and
#: robot (``inf`` when there is nothing to be clear of), ``collided``.
ROBOT_INFO_KEYS = (
    "pose",
    "desired_pose",
    "reference_pose",
    "gamma",
    "formation_error",
    "tracking_term",
    "obstacle_clearance",
    "robot_clearance",
    "collided",
)
#: The team's info entries (the same for every robot): F_obj, V and F of eq. 39 (unclipped), the
#: path parameter s, its rate s', the time t, and whether s has reached the path's end.
TEAM_INFO_KEYS = ("team_f_obj", "team_V", "team_F", "team_s", "team_sdot", "team_t", "team_at_end")
_TEAM_COLUMNS = (T_FOBJ, T_V, T_F, T_S, T_SDOT)
_team_columns = operator.itemgetter(*_TEAM_COLUMNS)  # a record row's values of those columns, in order
_TEAM_COLUMN_INDEX = np.array(_TEAM_COLUMNS, dtype=np.int64)  # the same, for a kernel


def info_values(rec: StepRecord, reference: np.ndarray, b: int) -> tuple[list, list, dict]:
    """Env ``b``'s info entries for a one-env face, from one compiled copy of the record's columns
    (cheaper than picking the entries out of the record one by one):

    * the ``(3,)`` vectors, robot by robot: ``pose``, ``desired_pose``, ``reference_pose``,
      ``formation_error`` of robot 0, then of robot 1, ... (rows of one fresh array);
    * the numbers, robot by robot: ``gamma``, ``tracking_term``, ``obstacle_clearance``,
      ``robot_clearance``;
    * the team entries (:func:`team_info`).
    """
    n = rec.pose.shape[1]
    vectors, numbers = np.empty((4 * n, 3)), np.empty(4 * n + len(_TEAM_COLUMNS) + 1)
    _info_kernel(rec.pose, rec.robot, reference, rec.team, rec.t, _TEAM_COLUMN_INDEX, b, vectors, numbers)
    numbers = numbers.tolist()
    return list(vectors), numbers[: 4 * n], _team_entries(numbers[4 * n :], rec.team.item(b, T_AT_END) != 0.0)


@jit
def _info_kernel(pose, robot, reference, team, t, team_columns, b, vectors, numbers):
    n = pose.shape[1]
    for i in range(n):
        for k in range(3):
            vectors[4 * i, k] = pose[b, i, k]
            vectors[4 * i + 1, k] = robot[b, i, R_XD + k]
            vectors[4 * i + 2, k] = reference[b, i, REF_X + k]
            vectors[4 * i + 3, k] = robot[b, i, R_XI_X + k]
        numbers[4 * i] = robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB]
        numbers[4 * i + 1] = robot[b, i, R_E]
        numbers[4 * i + 2] = robot[b, i, R_CLEAR_OBS]
        numbers[4 * i + 3] = robot[b, i, R_CLEAR_ROB]
    for c in range(team_columns.size):
        numbers[4 * n + c] = team[b, team_columns[c]]
    numbers[4 * n + team_columns.size] = t[b]


def _team_entries(values: list, at_end: bool) -> dict:
    """The :data:`TEAM_INFO_KEYS` dict of the record columns ``_TEAM_COLUMNS`` and the time
    (``values``, Python numbers), and whether ``s`` reached the path's end."""
    return dict(zip(TEAM_INFO_KEYS, (*values, at_end), strict=True))


def team_info(rec: StepRecord, b: int) -> dict:
    """The :data:`TEAM_INFO_KEYS` of env ``b`` of a step record, as Python numbers."""
    row = rec.team[b].tolist()
    return _team_entries([*_team_columns(row), rec.t.item(b)], row[T_AT_END] != 0.0)


#: The range of each numeric :class:`EnvOptions` weight, ``name: (low, high, low excluded)``:
#: bounds that keep every reward finite.
OPTION_RANGES = {
    "residual_scale": (0.0, 10.0, False),
    "collision_penalty": (0.0, 1e6, False),
    "tracking_weight": (0.0, 1e3, False),
    "progress_weight": (0.0, 1e3, False),
    "gamma_cap": (0.0, 1e6, True),
}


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
    #: Append each listed obstacle's velocity and each listed robot's failed flag to the observation
    #: (for moving obstacles and robot failures).
    observe_dynamics: bool = False
    #: Gains of the C1 controller whose reference (and, in residual mode, action) the env uses.
    c1_gains: C1Gains = dataclasses.field(default_factory=C1Gains)
    #: Control periods an action is held for: the policy decides every ``decision_period`` steps of
    #: ``dt`` while the simulator and C1 keep running at ``dt`` (a residual is added to C1's latest
    #: action at each of them). A face's step then spans that many control periods, its reward is
    #: their sum, and an episode that ends inside the period ends there.
    decision_period: int = 1
    #: The shield, m (0: off): a robot within this distance of a collision (centre to the singular
    #: radius of an obstacle or another robot, under the scenario's collision model) gets C1's action
    #: instead of the policy's. It is part of the task, so a model is evaluated with the shield it
    #: was trained with.
    shield_clearance: float = 0.0

    def __post_init__(self):
        check_choice("action_mode", self.action_mode, ACTION_MODES)
        for name, (low, high, low_open) in OPTION_RANGES.items():
            check_number(name, getattr(self, name), low=low, high=high, low_open=low_open)
        for name in ("terminate_on_collision", "include_c1_action", "observe_dynamics"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.max_steps is not None:
            check_int("max_steps", self.max_steps, low=1, high=10**9)
        check_int("k_obstacles", self.k_obstacles, low=0, high=64)
        check_int("k_robots", self.k_robots, low=0, high=64)
        check_int("decision_period", self.decision_period, low=1, high=10_000)
        check_number("shield_clearance", self.shield_clearance, low=0.0, high=10.0)
        if isinstance(self.c1_gains, dict):  # the table form of to_dict / a config file
            reject_unknown("c1_gains", self.c1_gains, [f.name for f in dataclasses.fields(C1Gains)])
            object.__setattr__(self, "c1_gains", C1Gains(**self.c1_gains))
        if not isinstance(self.c1_gains, C1Gains):
            raise ValueError(f"c1_gains must be a C1Gains or a table of its fields, got {self.c1_gains!r}")

    @property
    def layout(self) -> ObsLayout:
        """The observation layout these options give."""
        return ObsLayout(self.k_obstacles, self.k_robots, self.include_c1_action, self.gamma_cap, self.observe_dynamics)

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON values (the gains as a table); :meth:`from_dict` inverts it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvOptions:
        """Options from :meth:`to_dict`'s form; an unknown key is an error naming the valid ones."""
        if not isinstance(data, dict):
            raise ValueError(f"env options must be a table of fields, got {type(data).__name__}")
        reject_unknown("env options", data, OPTION_NAMES)
        return cls(**data)


OPTION_NAMES = tuple(f.name for f in dataclasses.fields(EnvOptions))


def split_overrides(overrides: dict) -> tuple[dict, dict]:
    """Keyword overrides -> (scenario fields, env options); unknown names are an error."""
    reject_unknown("env", overrides, FIELD_NAMES + OPTION_NAMES)
    return (
        {k: v for k, v in overrides.items() if k in FIELD_NAMES},
        {k: v for k, v in overrides.items() if k in OPTION_NAMES},
    )


@jit
def _reward_kernel(robot, team, collided, params, tracking_weight, gamma_cap, progress_weight, penalty, out):
    B, n = collided.shape
    for b in range(B):
        dt = params[b, P_DT]
        progress = progress_weight / n * team[b, T_SDOT]
        for i in range(n):
            if robot[b, i, R_FAILED] != 0.0:  # a failed robot's terms have left F_obj
                out[b, i] = progress * dt
            else:
                gamma = min(robot[b, i, R_GAMMA_OBS] + robot[b, i, R_GAMMA_ROB], gamma_cap)
                out[b, i] = (progress - tracking_weight * robot[b, i, R_E] - gamma) * dt
            if collided[b, i]:
                out[b, i] -= penalty


class FormationCore:
    """What every face shares: the simulator, the env's C1, reward and episode logic, batched.

    Reward of robot i at a step (decision 3 of ``docs/design.md``):
    ``-(tracking_weight * e_i + min(Gamma_i, gamma_cap)) * dt + progress_weight * s' * dt / N``
    ``- collision_penalty`` if robot i collided during the step. A failed robot gets the progress
    term only (its terms have left F_obj).
    """

    def __init__(self, source, n_envs: int, options: EnvOptions):
        """:param source: a scenario source of :class:`FormationSim`; ``n_envs``: B."""
        self._attach(FormationSim(source, n_envs=n_envs), options)

    @classmethod
    def around(cls, sim: FormationSim, options: EnvOptions) -> FormationCore:
        """A core serving an existing simulator (e.g. the evaluation harness's), stepped by someone else."""
        core = cls.__new__(cls)
        core._attach(sim, options)
        return core

    def _attach(self, sim: FormationSim, options: EnvOptions) -> None:
        self.options = options
        self.sim = sim
        self.c1 = C1Policy(options.c1_gains)
        self.layout = options.layout
        self.clock = EpisodeClock(self.sim, options.terminate_on_collision, options.max_steps)
        self._plan = None  # see _kernel_plan

    def reset(self, seed=None, env_ids=None, poses=None) -> StepRecord:
        """Reset the simulator's envs (see :meth:`FormationSim.reset`), then C1 and the clock on them."""
        ids = None if env_ids is None else self.sim._check_ids(env_ids)  # one form for all three
        rec = self.sim.reset(seed=seed, env_ids=ids, poses=poses)
        self.sync(ids)
        return rec

    def snapshot(self, b: int) -> Snapshot:
        """Env ``b``'s whole state (simulator, C1's memory, the episode clock), to start an env of
        this or another core there with :meth:`restore`."""
        sim_state = self.sim.state(b)
        return Snapshot(sim_state, self.c1.state(b), float(self.clock.reached_at[b]))

    def restore(self, snapshots, env_ids=None) -> StepRecord:
        """Start the envs ``env_ids`` (default: all) at ``snapshots`` (one each): they go on bit for
        bit as the envs the snapshots were taken from, under the same actions. Every snapshot is
        checked (:func:`check_snapshot`) before anything changes."""
        if not isinstance(snapshots, (list, tuple)):
            raise ValueError(
                f"snapshots must be a list of Snapshot (FormationCore.snapshot), got {type(snapshots).__name__}"
            )
        for x in snapshots:
            check_snapshot(x, self.sim.n_robots)
        ids = self.sim._check_ids(env_ids)
        rec = self.sim.restore([x.sim for x in snapshots], ids)
        self.c1.restore(self.sim, ids, [x.c1 for x in snapshots])
        self.clock.reset(rec, ids)
        self.clock.reached_at[ids] = [x.reached_at for x in snapshots]
        self.base = self.c1.act(self.sim)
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
        action = np.asarray(action).clip(-1.0, 1.0)  # the method: half np.clip's fixed cost
        if self.options.action_mode == "absolute":
            return action * self.limits()
        return action

    def limits(self) -> np.ndarray:
        """``(v_max, w_max)`` of each env, shaped ``(B, 1, 2)`` to broadcast over robots."""
        return self.sim.limits[:, None, :]  # (B, 1, 2)

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """(B, N, 2) env actions -> (v, w) for the simulator, per the action mode.

        The simulator saturates to the limits, so no clip is needed here beyond the residual's.
        """
        if self.options.action_mode == "residual":
            action = self.base + np.asarray(action).clip(-1.0, 1.0) * (self.options.residual_scale * self.limits())
        if self.options.shield_clearance > 0.0:
            action = np.where(self.shielded()[..., None], self.base, action)
        return action

    def shielded(self) -> np.ndarray:
        """``(B, N)`` True where the shield hands robot i to C1 (see ``EnvOptions.shield_clearance``)."""
        rec = self.sim.record
        inflate = self.sim.params[:, None, P_INFLATE]  # the body model's growth of every radius
        clearance = np.minimum(rec.obstacle_clearance, rec.robot_clearance) - inflate
        return clearance < self.options.shield_clearance

    def step(self, physical: np.ndarray, active=None, *, checked: bool = False) -> StepRecord:
        """Step the simulator under ``(B, N, 2)`` physical actions (envs of the mask ``active`` only);
        C1's next action is computed at once. ``checked``: see ``FormationSim.step_inputs``."""
        rec = self.sim.step(physical, active=active, checked=checked)
        self.base = self.c1.act(self.sim)
        return rec

    def act(
        self, action: np.ndarray, metrics=None, active: np.ndarray | None = None
    ) -> tuple[StepRecord, np.ndarray, np.ndarray, np.ndarray]:
        """Hold the ``(B, N, 2)`` env ``action`` for ``decision_period`` control steps.

        :param metrics: an :class:`~vs_formation_env.metrics.EpisodeMetrics` to fold every control
            step into (only the envs still running).
        :param active: ``(B,)`` mask of the envs to step (default: all); the others are left as
            they are, with zero reward and neither terminated nor truncated.
        :returns: ``(record, rewards (B, N) summed over the steps, terminated (B,), truncated (B,))``.
            An env whose episode ends inside the period is not stepped again (``FormationSim.step``'s
            mask), so its record is its terminal state.
        """
        action = check_actions(action, self.sim.n_envs, self.sim.n_robots)  # before the mode broadcasts it
        if active is None and self.options.decision_period == 1:  # the common case, without the masks
            rec = self.step(self.to_physical(action), checked=True)  # finite: made of a checked action
            if metrics is not None:
                metrics.update(rec, self.sim.dt)
            return (rec, *self.outcome(rec))
        running = np.ones(self.sim.n_envs, dtype=np.bool_) if active is None else np.array(active, dtype=np.bool_)
        terminated = np.zeros(self.sim.n_envs, dtype=np.bool_)
        truncated = np.zeros(self.sim.n_envs, dtype=np.bool_)
        total = None
        if not running.any():  # nothing to step
            zeros = np.zeros(self.sim.n_envs, dtype=np.bool_)
            return self.sim.record, np.zeros((self.sim.n_envs, self.sim.n_robots)), zeros, zeros.copy()
        for _ in range(self.options.decision_period):
            rec = self.step(self.to_physical(action), active=None if running.all() else running, checked=True)
            rewards, te, tr = self.outcome(rec)
            if total is None:
                total = np.where(running[:, None], rewards, 0.0) if active is not None else rewards
            else:
                total[running] += rewards[running]
            if metrics is not None:
                metrics.update(rec, self.sim.dt, np.flatnonzero(running))
            terminated |= te & running
            truncated |= tr & running
            running &= ~(te | tr)
            if not running.any():
                break
        return rec, total, terminated, truncated

    def act_observe(self, action: np.ndarray, metrics=None, *, checked: bool = False) -> tuple:
        """:meth:`act` then :meth:`observations`: ``(record, rewards, terminated, truncated,
        observations)``, bit for bit the same. For one decision per step and a batch the serial
        kernels serve (the single-env faces), the step, C1, the rewards with the episode clock and the
        observations run in one compiled call (:func:`_act_observe_kernel`): each call from Python
        costs about a microsecond, which is most of a one-env step.

        :param checked: the face has checked that ``action`` is a finite float64 ``(B, N, 2)``
            array, so it is not checked again (the physical action made of it is finite too)."""
        sim = self.sim
        if self.options.decision_period != 1 or sim.n_envs >= _jit.PARALLEL_MIN_BATCH:
            return (*self.act(action, metrics), self.observations())
        if not checked:
            action = check_actions(action, sim.n_envs, sim.n_robots)
        mask, physical, old_team, out = sim.step_inputs(self.to_physical(action), checked=True)
        B, N = sim.n_envs, sim.n_robots
        rewards, terminated, truncated = np.empty((B, N)), np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_)
        obs = np.empty((B, N, self.layout.size), dtype=np.float32)
        _act_observe_kernel(*self._kernel_plan(), mask, physical, old_team, *out, rewards, terminated, truncated, obs)
        rec = sim.commit(out)
        self.base = self.c1.latest()
        if metrics is not None:
            metrics.update(rec, sim.dt)
        return rec, rewards, terminated, truncated, obs

    def _kernel_plan(self) -> tuple:
        """The arguments of :func:`_act_observe_kernel` that are the same at every step: the
        simulator's state arrays, its reset counts, C1's arrays, the reward weights with the
        clock's arrays and the observation layout. Built again when the simulator or C1 hand out
        new arrays (each keeps one tuple of them until it replaces one)."""
        state, c1_args = self.sim.state_arguments(), self.c1.kernel_arguments(self.sim)
        plan = self._plan
        if plan is None or plan[0] is not state or plan[1] is not c1_args:
            lay = self.layout
            layout = (lay.offsets, lay.k_obstacles, lay.k_robots, lay.gamma_cap)
            args = (*state, self.sim.epochs, *c1_args, *self._outcome_arguments(), *layout)
            plan = self._plan = (state, c1_args, args)
        return plan[2]

    def observations(self) -> np.ndarray:
        """``(B, N, layout.size)`` float32 observations of the current state."""
        return build_observations(self.sim, self.sim.record, self.c1.reference, self.base, self.layout)

    def batch_info(self, rec: StepRecord, b: int | None = None) -> dict[str, Any]:
        """Every env's info entries (:data:`ROBOT_INFO_KEYS` shaped ``(B, N, ...)``,
        :data:`TEAM_INFO_KEYS` shaped ``(B,)``), fresh arrays, for the batched faces; with ``b``,
        env ``b``'s alone (robot entries ``(N, ...)``, team entries as Python numbers)."""
        at = slice(None) if b is None else b
        robot, ref = rec.robot[at], self.c1.reference[at]
        out = {
            "pose": rec.pose[at].copy(),
            "desired_pose": robot[..., R_XD : R_THD + 1].copy(),
            "reference_pose": ref[..., :3].copy(),
            "gamma": robot[..., R_GAMMA_OBS] + robot[..., R_GAMMA_ROB],
            "formation_error": robot[..., R_XI_X : R_XI_TH + 1].copy(),
            "tracking_term": robot[..., R_E].copy(),
            "obstacle_clearance": robot[..., R_CLEAR_OBS].copy(),
            "robot_clearance": robot[..., R_CLEAR_ROB].copy(),
            "collided": rec.collided[at].copy(),
        }
        if b is not None:
            out.update(team_info(rec, b))
            return out
        team = rec.team
        for k, c in zip(TEAM_INFO_KEYS, _TEAM_COLUMNS, strict=False):
            out[k] = team[:, c].copy()
        out["team_t"] = rec.t.astype(np.float64)
        out["team_at_end"] = team[:, T_AT_END] != 0.0
        return out

    def outcome(self, rec: StepRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rewards (B, N), terminated (B,), truncated (B,))`` of the step that produced ``rec``:
        :meth:`rewards` and ``clock.update`` in one compiled call (one face step makes one)."""
        B, N = rec.collided.shape
        rewards, terminated, truncated = np.empty((B, N)), np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_)
        _outcome_kernel(
            rec.robot,
            rec.team,
            rec.collided,
            rec.t,
            rec.steps,
            self.sim.params,
            *self._outcome_arguments(),
            rewards,
            terminated,
            truncated,
        )
        return rewards, terminated, truncated

    def _outcome_arguments(self) -> tuple:
        """The reward weights and the episode clock's arrays, in the order :func:`_outcome_kernel` takes them."""
        o, clock = self.options, self.clock
        return (
            o.tracking_weight,
            o.gamma_cap,
            o.progress_weight,
            o.collision_penalty,
            clock.reached_at,
            clock.settle,
            clock.step_limit,
            clock.terminate_on_collision,
        )

    def rewards(self, rec: StepRecord) -> np.ndarray:
        """``(B, N)`` rewards of the step that produced ``rec`` (see the class docstring)."""
        o = self.options
        out = np.empty(rec.collided.shape)
        _reward_kernel(
            rec.robot,
            rec.team,
            rec.collided,
            self.sim.params,
            o.tracking_weight,
            o.gamma_cap,
            o.progress_weight,
            o.collision_penalty,
            out,
        )
        return out


def trapped_snapshots(scenarios: list, seed: int = 0) -> list[Snapshot | None]:
    """Run C1 to the end on each of ``scenarios`` (batched) and, for each run that ends with a robot
    trapped (``EpisodeMetrics.trapped``: stuck away from its place-holder inside an obstacle's
    detection region), a :class:`Snapshot` at the step that robot's last trapped spell began;
    ``None`` for the other runs. Starting envs there (``FormationVecEnv.start_from``) trains where
    the paper's controller stays stuck (it frees itself from most shorter spells).

    :param seed: the reset seed of the first scenario (``seed + b`` for the others).
    """
    from .metrics import EpisodeMetrics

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


def fit_of(sc) -> tuple[float, float, float]:
    """What a scenario must share with an env's spaces and clock for a snapshot of it to start
    there: ``(v_max, w_max, dt)`` (the action and observation bounds, the control period)."""
    return (sc.v_max, sc.w_max, sc.dt)


def check_snapshot(x, n_robots: int, fit: tuple | None = None) -> None:
    """A ValueError naming the first part of ``x`` that is not a :class:`Snapshot` of ``n_robots``
    robots as :meth:`FormationCore.snapshot` makes one (the simulator's part: ``sim.check_state``);
    with ``fit``, also unless its scenario has that :func:`fit_of` (an env's spaces and clock)."""
    if not isinstance(x, Snapshot):
        raise ValueError(f"a snapshot must be a Snapshot (FormationCore.snapshot), got {type(x).__name__}")
    check_state(x.sim, n_robots)
    shapes = ((n_robots, 3), (n_robots,), (n_robots, 2), (n_robots, 5))  # R_a, active, action, reference
    c1 = x.c1
    if not isinstance(c1, tuple) or len(c1) != 4 or not all(isinstance(v, np.ndarray) for v in c1):
        raise ValueError("snapshot.c1 must be C1's (R_a, active, action, reference) arrays (C1Policy.state)")
    for name, v, shape in zip(("R_a", "active", "action", "reference"), c1, shapes, strict=True):
        kind = "b" if name == "active" else "f"
        if v.shape != shape or v.dtype.kind != kind or (kind == "f" and not np.isfinite(v).all()):
            what = "a bool" if kind == "b" else "a finite float"
            raise ValueError(f"snapshot.c1 {name} must be {what} array of shape {shape}")
    r = x.reached_at
    if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not r >= 0.0:  # inf: not yet
        raise ValueError(f"snapshot.reached_at must be a number >= 0 (inf: not yet), got {r!r}")
    if fit is not None and fit_of(x.sim.scenario) != tuple(fit):
        raise ValueError(
            f"its scenario's (v_max, w_max, dt) must be the env's {tuple(fit)}, got {fit_of(x.sim.scenario)}"
        )


@dataclass(frozen=True, eq=False)
class Snapshot:
    """One env's whole state for :meth:`FormationCore.restore`: the simulator's
    :class:`~vs_formation_env.sim.EnvState`, C1's replanning memory with its latest action and
    reference, and the time ``s`` first reached the path's end (``inf``: not yet)."""

    sim: EnvState
    c1: tuple
    reached_at: float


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

    def reset(self, rec: StepRecord, env_ids=None) -> None:
        """Start the clock of the given envs (default: all) at the reset state ``rec``."""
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

    def update(self, rec: StepRecord) -> tuple[np.ndarray, np.ndarray]:
        """``(terminated, truncated)``, each ``(B,)``, after a step whose record is ``rec``."""
        terminated = np.empty(self.sim.n_envs, dtype=np.bool_)
        truncated = np.empty(self.sim.n_envs, dtype=np.bool_)
        _clock_kernel(
            rec.t,
            rec.steps,
            rec.team,
            rec.collided,
            self.reached_at,
            self.settle,
            self.step_limit,
            self.terminate_on_collision,
            terminated,
            truncated,
        )
        return terminated, truncated


@jit
def _clock_kernel(t, steps, team, collided, reached_at, settle, step_limit, on_collision, terminated, truncated):
    for b in range(t.shape[0]):
        if team[b, T_AT_END] != 0.0 and reached_at[b] == np.inf:
            reached_at[b] = t[b]
        hit = False
        if on_collision:
            for i in range(collided.shape[1]):
                hit = hit or collided[b, i]
        terminated[b] = hit
        settled = t[b] - reached_at[b] >= settle[b] - 1e-9  # reached_at is inf before the end
        truncated[b] = (settled or steps[b] >= step_limit[b]) and not hit


@jit
def _outcome_kernel(
    robot, team, collided, t, steps, params, tracking_weight, gamma_cap, progress_weight, penalty,
    reached_at, settle, step_limit, on_collision, rewards, terminated, truncated,
):  # fmt: skip
    """:func:`_reward_kernel` then :func:`_clock_kernel`, in one call from Python."""
    _reward_kernel(robot, team, collided, params, tracking_weight, gamma_cap, progress_weight, penalty, rewards)
    _clock_kernel(t, steps, team, collided, reached_at, settle, step_limit, on_collision, terminated, truncated)


@jit
def _act_observe_kernel(
    pose, s, t, steps, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, queue, last_action,
    epochs, stamp, ids, gains, ra, c1_active, c1_action, reference,
    tracking_weight, gamma_cap, progress_weight, penalty, reached_at, settle, step_limit, on_collision,
    layout, k_obs, k_rob, obs_gamma_cap,
    active, action, old_team, robot, team, collided, out_pose, out_action, out_t, out_steps,
    rewards, terminated, truncated, obs,
):  # fmt: skip
    """One control step of the serial kernels, in the order of ``FormationCore.act`` then
    ``observations``: the simulator's step, C1 on the new state, the rewards and the episode
    clock, the observations. The arguments are those of the kernels: first what stays from step
    to step (``FormationCore._kernel_plan``), then the step's actions and new arrays."""
    _step_kernel(
        pose, s, t, steps, tab, nseg, offsets, obst, nobst, motion, fail_t, keys, params, queue, last_action,
        active, action, old_team, robot, team, collided, out_pose, out_action, out_t, out_steps,
    )  # fmt: skip
    count = _restamp(epochs, steps, stamp, ids)
    if count:
        _c1_kernel(ids[:count], out_pose, robot, params, gains, ra, c1_active, c1_action, reference)
    _outcome_kernel(
        robot, team, collided, out_t, out_steps, params, tracking_weight, gamma_cap, progress_weight, penalty,
        reached_at, settle, step_limit, on_collision, rewards, terminated, truncated,
    )  # fmt: skip
    _obs_kernel(
        out_pose, robot, team, params, obst, nobst, keys, out_steps, reference, out_action, c1_action, layout,
        k_obs, k_rob, obs_gamma_cap, obs,
    )  # fmt: skip
