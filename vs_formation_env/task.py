"""The RL task every face shares: the batched core the faces wrap (:class:`FormationCore`), and
the task's one entry for its pieces.

The PettingZoo env (:mod:`.env`), the Gymnasium env (:mod:`.gym_env`), the SB3 VecEnv
(:mod:`.sb3_vec_env`), the Gymnasium VectorEnv (:mod:`.gym_vector_env`) and a learned policy under
evaluation (``train.policy.LearnedPolicy``) all hold one :class:`FormationCore`: the simulator, the
env's C1 (whose reference the observation carries and whose action a residual corrects), the
reward and the episode clock. The pieces live in a
module each, and this module names them all:

* :mod:`.options`: :class:`EnvOptions`, each option declared once with its range;
* :mod:`.reward`: the reward and its weights;
* :mod:`.clock`: :class:`EpisodeClock`, when an episode ends;
* :mod:`.info`: the info entries (:data:`ROBOT_INFO_KEYS`, :data:`TEAM_INFO_KEYS`);
* :mod:`.snapshot`: :class:`Snapshot`, one env's whole state;
* :mod:`.fused`: the one-call step of the single-env faces.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _jit
from .clock import EpisodeClock
from .fused import Outcome, _act_observe_kernel, _outcome_kernel
from .info import ROBOT_INFO_KEYS, TEAM_INFO_KEYS, batch_info, info_call, info_values, team_info
from .observation import build_observations, observation_calls
from .options import ACTION_MODES, OPTION_NAMES, OPTION_RANGES, RESIDUAL_BASES, EnvOptions, split_overrides
from .policies import POLICIES
from .record import REWARD_TERMS, StepRecord
from .reward import RewardWeights, _near_kernel, _reward_kernel
from .sim import FormationSim, check_actions
from .snapshot import Snapshot, check_snapshot, fit_of

__all__ = [
    "ACTION_MODES",
    "OPTION_NAMES",
    "OPTION_RANGES",
    "RESIDUAL_BASES",
    "ROBOT_INFO_KEYS",
    "TEAM_INFO_KEYS",
    "EnvOptions",
    "EpisodeClock",
    "FormationCore",
    "RewardWeights",
    "Snapshot",
    "check_snapshot",
    "fit_of",
    "info_values",
    "split_overrides",
    "team_info",
]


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
        # the base controller (options.residual_base), by the registry's class of that name: C1, or C1
        # with the scripted escape; both keep C1's replanned reference, which the observation carries
        self.c1 = POLICIES[options.residual_base](options.c1_gains)
        self.layout = options.layout
        self.clock = EpisodeClock(self.sim, options.terminate_on_collision, options.max_steps)
        self.weights = RewardWeights.of(options)
        self._plan = None  # see _kernel_plan
        # the kernels of the separate calls, bound to the argument types this core fixes (_jit.Bound)
        self._outcome_call, self._reward_call = _jit.Bound(_outcome_kernel), _jit.Bound(_reward_kernel)
        self._obs_calls, self._info_call = observation_calls(), info_call()
        # the reward's terms and the safety cost of the last face step (see outcome)
        # (overwritten in place at every step: the faces copy what they report)
        B, N = sim.n_envs, sim.n_robots
        self.terms, self.cost = np.zeros((B, N, len(REWARD_TERMS))), np.zeros((B, N))

    def __getstate__(self) -> dict:
        """Pickled without the kernel plan: it holds a compiled function, and it is rebuilt at the
        next step from the arrays (which the unpickled simulator and C1 hold anew)."""
        state = self.__dict__.copy()
        state["_plan"] = None
        return state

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
            check_snapshot(x, self.sim.n_robots, clock=self.clock)
        ids = self.sim._check_ids(env_ids)
        rec = self.sim.restore([x.sim for x in snapshots], ids)
        self.c1.restore(self.sim, ids, [x.c1 for x in snapshots])
        self.clock.reset(rec, ids)
        self.clock.reached_at[ids] = [x.reached_at for x in snapshots]
        self.base = self.c1.act(self.sim)
        self._start_outcome(ids)
        return rec

    def sync(self, env_ids=None) -> None:
        """Start the env's C1 and clock on envs that the simulator has just reset."""
        self.c1.reset(self.sim, env_ids)
        self.clock.reset(self.sim.record, env_ids)
        self.base = self.c1.act(self.sim)
        self._start_outcome(env_ids)

    def _start_outcome(self, env_ids=None) -> None:
        """The reward's terms (zero: no step yet) and the safety cost of envs that start afresh."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        self.terms[ids] = 0.0
        rec = self.sim.record
        self.cost[ids] = (self.shielded() | rec.collided)[ids]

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
        """``(B, N)`` True where the shield hands robot i to C1 (see ``EnvOptions.shield_clearance``):
        within that clearance of a collision (``reward._near``, the safety cost's test too)."""
        out = np.empty((self.sim.n_envs, self.sim.n_robots), dtype=np.bool_)
        _near_kernel(self.sim.record.robot, self.sim.params, self.options.shield_clearance, out)
        return out

    def step(self, physical: np.ndarray, active=None, *, checked: bool = False) -> StepRecord:
        """Step the simulator under ``(B, N, 2)`` physical actions (envs of the mask ``active`` only);
        C1's next action is computed at once. ``checked``: see ``FormationSim.step_inputs``."""
        rec = self.sim.step(physical, active=active, checked=checked)
        self.base = self.c1.act(self.sim)
        return rec

    def decision_due(self) -> np.ndarray:
        """``(B,)`` True where the policy decides at the present control step: at every
        ``decision_period``-th step since the reset, the action held in between. :meth:`act` holds
        one action for a period; a policy stepped one control step at a time
        (``train.policy.LearnedPolicy``) decides where this is True."""
        return self.sim.steps % self.options.decision_period == 0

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
            out = (rec, *self.outcome(rec))
            if metrics is not None:
                metrics.update(rec, self.sim.dt, None, self.terms, self.cost)
            return out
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
                terms = np.where(running[:, None, None], self.terms, 0.0)
                cost = np.where(running[:, None], self.cost, 0.0)
            else:
                total[running] += rewards[running]
                terms[running] += self.terms[running]
                cost[running] = np.maximum(cost[running], self.cost[running])
            if metrics is not None:
                metrics.update(rec, self.sim.dt, np.flatnonzero(running), self.terms, self.cost)
            terminated |= te & running
            truncated |= tr & running
            running &= ~(te | tr)
            if not running.any():
                break
        self.terms[...], self.cost[...] = terms, cost  # of the whole decision
        return rec, total, terminated, truncated

    def act_observe(self, action: np.ndarray, metrics=None, *, checked: bool = False) -> tuple:
        """:meth:`act` then :meth:`observations`: ``(record, rewards, terminated, truncated,
        observations)``, bit for bit the same. For one decision per step and a batch the serial
        kernels serve (the single-env faces), the step, C1, the rewards with the episode clock and the
        observations run in one compiled call (:func:`~vs_formation_env.fused._act_observe_kernel`):
        each call from Python costs about a microsecond, which is most of a one-env step.

        :param checked: the face has checked that ``action`` is a finite float64 ``(B, N, 2)``
            array, so it is not checked again (the physical action made of it is finite too)."""
        sim = self.sim
        fused = self.options.residual_base == "c1"  # the one-call kernel runs C1's law, not the escape's
        if not fused or self.options.decision_period != 1 or sim.n_envs >= _jit.PARALLEL_MIN_BATCH:
            return (*self.act(action, metrics), self.observations())
        if not checked:
            action = check_actions(action, sim.n_envs, sim.n_robots)
        mask, physical, old_team, out = sim.step_inputs(self.to_physical(action), checked=True)
        B, N = sim.n_envs, sim.n_robots
        outcome = Outcome.around(self.terms, self.cost)
        obs = np.empty((B, N, self.layout.size), dtype=np.float32)
        args = (*self._kernel_plan(), mask, physical, old_team, out, outcome, obs)
        plan = self._plan
        if plan[3] is None:  # the compiled function for these argument types, bound once per plan
            plan[3] = _jit.entry_point(_act_observe_kernel, args)
        plan[3](*args)
        rec = sim.commit(out)
        self.base = self.c1.latest()
        if metrics is not None:
            metrics.update(rec, sim.dt, None, self.terms, self.cost)
        return rec, outcome.rewards, outcome.terminated, outcome.truncated, obs

    def _kernel_plan(self) -> tuple:
        """The arguments of :func:`~vs_formation_env.fused._act_observe_kernel` that are the same at
        every step: the simulator's arrays, its reset counts, C1's arrays, the reward weights, the
        clock's arrays and the observation layout. Built again when the simulator or C1 hand out
        new arrays (each keeps one bundle of them until it replaces one); the plan's compiled entry
        point (``_jit.entry_point``) is bound again with it."""
        state, c1_arrays = self.sim.arrays(), self.c1.arrays(self.sim)
        plan = self._plan
        if plan is None or plan[0] is not state or plan[1] is not c1_arrays:
            args = (state, self.sim.epochs, c1_arrays, self.weights, self.clock.arrays, self.layout.kernel_args)
            plan = self._plan = [state, c1_arrays, args, None]
        return plan[2]

    def observations(self) -> np.ndarray:
        """``(B, N, layout.size)`` float32 observations of the current state."""
        return build_observations(self.sim, self.sim.record, self.c1.reference, self.base, self.layout, self._obs_calls)

    def batch_info(self, rec: StepRecord, b: int | None = None) -> dict[str, Any]:
        """Every env's info entries (see :func:`~vs_formation_env.info.batch_info`) of the state of
        ``rec``, with this core's C1 reference."""
        return batch_info(rec, self.c1.reference, self.terms, self.cost, b)

    def info_values(self, rec: StepRecord, b: int) -> tuple:
        """Env ``b``'s info entries for a one-env face (see :func:`~vs_formation_env.info.info_values`)."""
        return info_values(rec, self.c1.reference, self.terms, self.cost, b, self._info_call)

    def outcome(self, rec: StepRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rewards (B, N), terminated (B,), truncated (B,))`` of the step that produced ``rec``:
        :meth:`rewards` and ``clock.update`` in one compiled call (one face step makes one)."""
        outcome = Outcome.around(self.terms, self.cost)
        self._outcome_call(rec.arrays(), self.sim.params, self.weights, self.clock.arrays, outcome)
        return outcome.rewards, outcome.terminated, outcome.truncated

    def rewards(self, rec: StepRecord) -> np.ndarray:
        """``(B, N)`` rewards of the step that produced ``rec`` (see :mod:`.reward`)."""
        out = np.empty(rec.collided.shape)
        self._reward_call(rec.arrays(), self.sim.params, self.weights, out)
        return out
