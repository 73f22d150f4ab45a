"""``python -m train.residual_ppo``: train a (residual) PPO policy shared by every robot.

    python -m train.residual_ppo --out runs/medium                       # the documented defaults
    python -m train.residual_ppo --total-timesteps 4000 --out runs/smoke  # a smoke run
    python -m train.residual_ppo --out runs/medium --resume               # continue from the last checkpoint

Residual mode (default): the action is C1's plus ``residual_scale`` times a learned correction
in [-1, 1]; the policy's mean output is exactly zero at the start (zeroed last layer) with a
small standard deviation, so training starts from the paper's controller. Writes under
``--out``: ``config.json``, ``checkpoints/`` (every ``--checkpoint-freq`` steps, ``last.zip``
always; written atomically), TensorBoard logs in ``tb/`` (SB3's and ours:
``formation/f_obj_integral``, ``formation/collisions``, ``formation/completed``),
``eval/`` (periodic evaluations on validation seeds against C1, each with the weights it
evaluated), and at the end ``model.zip`` (the evaluated weights chosen on the validation seeds,
``--select``; the final weights are ``checkpoints/last.zip``) with ``eval_final/`` (its evaluation
on the test seeds) beside it. Ctrl-C and SIGTERM save ``checkpoints/last.zip`` first (as does an
error after the first update). An ``--out`` that holds a run is refused without ``--resume``
(which refuses changed flags) or ``--force`` (not both), and a second writer of the folder while a
run writes it (the same path, a symlink to it, a second ``--resume``) is refused.

SB3 checkpoints are pickles inside zip files: load only checkpoints you trust.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib.util
import json
import math
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from vs_formation_env.config import check_choice
from vs_formation_env.io import FolderError, atomic_path, folder_lock, write_json
from vs_formation_env.scenarios import (
    LEVELS,
    SPLITS,
    TEST_SEEDS,
    VALIDATION_SEEDS,
    FieldMixture,
    check_team_sizes,
    parse_random_name,
)
from vs_formation_env.task import EnvOptions

from . import cli
from .cli import Terminated, on_sigterm, task_field, task_of
from .export import POLICY_SUFFIX, from_sb3
from .policy import (
    CONFIG_NAME,
    CheckpointError,
    check_training_scenario,
    flag,
    load_model,
    missing_extra,
    refuse_changed_flags,
)


@dataclass
class Args:
    """Training arguments (each is a ``--flag``; defaults are the documented run)."""

    scenario: str = "random_medium_train"
    """Training scenario: a name, a TOML file, or ``random_<level>_train`` (a new field per episode)."""
    total_timesteps: int = 3_000_000
    """Agent-steps in total (one step of one robot is one agent-step), rounded up to whole rollouts of
    ``n_steps`` x slots (6,144 agent-steps at the defaults)."""
    n_envs: int = 32
    """Formations simulated in parallel (slots = n_envs x robots)."""
    # the task flags: their defaults (the training recipe's or the env options'), ranges and help are train.cli's
    action_mode: str = task_field("action_mode")
    residual_scale: float = task_field("residual_scale")
    residual_base: str = task_field("residual_base")
    centralised: bool = False
    """One slot per formation with the joint observation and action, instead of one per robot."""
    dt: float = task_field("dt")
    include_c1_action: bool = task_field("include_c1_action")
    observe_dynamics: bool = task_field("observe_dynamics")
    shield_clearance: float = task_field("shield_clearance")
    gamma_cap: float = task_field("gamma_cap")
    collision_penalty: float = task_field("collision_penalty")
    decision_period: int = task_field("decision_period")
    n_steps: int = 64
    """PPO rollout length per slot."""
    batch_size: int = 1024
    """PPO minibatch size."""
    n_epochs: int = 5
    """PPO epochs per rollout."""
    learning_rate: float = 3e-4
    """Adam learning rate (at the start, with ``--lr-schedule linear``)."""
    lr_schedule: str = "linear"
    """``linear``: the learning rate falls linearly to 0 at ``--total-timesteps``, so that the last
    updates barely move the policy; or ``constant``."""
    gamma: float = 0.995
    """Discount factor per decision: a horizon of 1 / (1 - gamma) = 200 decisions, 20 s at the default
    decision period of 10 x 10 ms (a detour round an obstacle pays off over tens of seconds)."""
    gae_lambda: float = 0.95
    """GAE lambda: advantages average returns over about 1 / (1 - gamma lambda) = 18 decisions (1.8 s)."""
    clip_range: float = 0.2
    """PPO clip range."""
    ent_coef: float = 0.0
    """Entropy bonus."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian policy (small: start near the baseline)."""
    net_arch: list = field(default_factory=lambda: [128, 128])
    """Hidden layers of the policy and value networks."""
    critic_warmup_steps: int = 0
    """Agent-steps at the start during which only the critic learns (the actor is frozen)."""
    hard_fraction: float = 0.0
    """Share of training episodes (0: off) drawn from the training fields where C1 leaves a robot
    trapped, the run unfinished or a collision: found once per run by running C1 on the first
    ``--hard-pool`` seeds of the training split (``hard_seeds.json``). Needs a ``random_<level>_train``
    scenario."""
    hard_pool: int = 1000
    """How many training seeds C1 is run on to find the hard fields of ``--hard-fraction`` and
    ``--trapped-starts``."""
    trapped_starts: float = 0.0
    """Share of resets (0: off) that start where C1 stays stuck instead of on a fresh field: on each
    hard field (see ``--hard-fraction``) where C1 ends with a robot trapped, the moment that robot's
    last trapped spell began (``train.trapped.trapped_snapshots``). The episode goes on from
    there. Needs a ``random_<level>_train`` scenario."""
    curriculum: str = ""
    """A level to start on (e.g. ``easy``; empty: off): its share of episodes falls linearly from 1 to 0
    over ``--curriculum-steps``, and the training level's rises from 0 to 1. Both levels must have the
    same number of robots. Needs a ``random_<level>_train`` scenario."""
    curriculum_steps: int = 1_000_000
    """Agent-steps over which ``--curriculum`` hands over to the training level."""
    team_sizes: list = field(default_factory=list)
    """Train teams of several sizes at once, e.g. ``--team-sizes 2 3 4`` (empty: the level's own team):
    formations of each size over the same random-field suite, with equal shares of the robot slots
    (``MixedTeamVecEnv``). Validation and the final evaluation use the level's own team size;
    ``train.evaluate --n-robots N`` tests any other. Needs a ``random_<level>_train`` scenario, per robot."""
    seed: int = 0
    """Seed of PPO and of the training envs."""
    checkpoint_freq: int = 100_000
    """Agent-steps between checkpoints."""
    eval_freq: int = 500_000
    """Agent-steps between evaluations on validation seeds (0: none; the final evaluation on the test
    seeds is then skipped too, and so is ``--select``)."""
    eval_seeds: int = 100
    """How many of the validation seeds (2000000-) each periodic evaluation uses (never the test seeds)."""
    select: bool = True
    """Make ``model.zip`` the evaluated weights (each periodic evaluation's, and the final ones) that
    pass on the validation seeds (no collision run, no more unfinished runs than the base controller) with the lowest
    mean F_obj integral, instead of the final weights (``checkpoints/last.zip``); ``eval/selection.json``
    says which and why (when none passes: the fewest collision runs, then unfinished runs, then the
    lowest mean). Needs ``--eval-freq``."""
    out: str = "runs/residual_ppo"
    """Output folder."""
    resume: bool = False
    """Continue from ``<out>/checkpoints/last.zip``, keeping the step count (the run's other flags must match)."""
    force: bool = False
    """Start afresh in an ``--out`` that already holds a run (its files are overwritten)."""
    progress_bar: bool = False
    """SB3's progress bar (needs tqdm and rich)."""
    torch_threads: int = 1
    """Threads torch may use. 1 by default: the nets are small, and torch's spinning threads slow the
    simulator (and anything else on the machine) several-fold when the cores are shared."""


def build_parser(suppress_defaults: bool = False) -> argparse.ArgumentParser:
    """One ``--flag`` per field of :class:`Args` (``suppress_defaults``: a parser whose namespace holds
    only the flags given); see ``train.cli.build_parser``."""
    return cli.build_parser(Args, "python -m train.residual_ppo", __doc__, suppress_defaults)


def parse_args(argv=None) -> Args:
    """The flags; with ``--resume``, a flag not given takes the run's value from its ``config.json``
    (for a flag newer than the run, what the run did: :data:`BEFORE_THE_FLAG`)."""
    args = Args(**vars(build_parser().parse_args(argv)))
    if not args.resume:
        return args
    given = set(vars(build_parser(suppress_defaults=True).parse_args(argv)))
    try:
        saved = cli.read_saved_config(args.out)
    except ValueError:
        return args  # check_out says why there is no run to continue
    return cli.keep_saved_flags(args, given, {**BEFORE_THE_FLAG, **saved})


#: Flags that may change on ``--resume`` (how long, where and how often to report); the others define the run.
RESUMABLE = frozenset(
    {
        "total_timesteps",
        "out",
        "resume",
        "force",
        "progress_bar",
        "checkpoint_freq",
        "eval_freq",
        "eval_seeds",
        "select",
        "torch_threads",
    }
)


#: The range of each of PPO's numbers, ``name: (low, high, low excluded)``.
PPO_RANGES = {
    "learning_rate": (0.0, 1.0, True),
    "gamma": (0.0, 1.0, True),
    "gae_lambda": (0.0, 1.0, False),
    "clip_range": (0.0, 10.0, True),
    "ent_coef": (0.0, 10.0, False),
    "log_std_init": (-20.0, 2.0, False),
}


#: What a run saved before a flag existed did, for the flags that came later: a resume must match it.
BEFORE_THE_FLAG = {
    "lr_schedule": "constant",
    "hard_fraction": 0.0,
    "trapped_starts": 0.0,
    "curriculum": "",
    "residual_base": "c1",
    "team_sizes": [],
}


def check_args(a: Args) -> None:
    """Every flag in its range (a ValueError naming the flag and what is allowed), before anything runs."""
    cli.check_resume_or_force(a)
    cli.check_task_flags(a)
    if a.lr_schedule not in ("constant", "linear"):
        raise ValueError(f"--lr-schedule must be 'constant' or 'linear', got {a.lr_schedule!r}")
    for name in (
        "total_timesteps",
        "n_envs",
        "n_steps",
        "batch_size",
        "n_epochs",
        "checkpoint_freq",
        "eval_seeds",
        "torch_threads",
    ):
        if getattr(a, name) < 1:
            raise ValueError(f"{flag(name)} must be >= 1, got {getattr(a, name)}")
    if a.eval_freq < 0 or a.critic_warmup_steps < 0:
        raise ValueError("--eval-freq and --critic-warmup-steps must be >= 0")
    cli.check_ranges(a, PPO_RANGES)
    if not a.net_arch or any(not isinstance(n, int) or n < 1 for n in a.net_arch):
        raise ValueError(f"--net-arch must be one or more layer sizes >= 1, got {a.net_arch!r}")
    if a.eval_seeds > len(VALIDATION_SEEDS):
        raise ValueError(f"--eval-seeds must be at most {len(VALIDATION_SEEDS)}, got {a.eval_seeds}")
    check_training_scenario(a.scenario)
    check_mixture(a)
    task_of(a)  # the task's own validation, of the options together


def check_mixture(a: Args) -> None:
    """``--hard-fraction``, ``--hard-pool``, ``--curriculum`` and ``--curriculum-steps`` in range."""
    for name in ("hard_fraction", "trapped_starts"):
        v = getattr(a, name)
        if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
            raise ValueError(f"{flag(name)} must be a number in [0, 1], got {v!r}")
    if not 1 <= a.hard_pool <= SPLITS["train"][1] - SPLITS["train"][0]:
        raise ValueError(f"--hard-pool must be in [1, {SPLITS['train'][1] - SPLITS['train'][0]}], got {a.hard_pool}")
    if a.curriculum_steps < 1:
        raise ValueError(f"--curriculum-steps must be >= 1, got {a.curriculum_steps}")
    default = Args.__dataclass_fields__
    if a.hard_pool != default["hard_pool"].default and not (a.hard_fraction or a.trapped_starts):
        raise ValueError("--hard-pool does nothing without --hard-fraction or --trapped-starts")
    if a.curriculum_steps != default["curriculum_steps"].default and not a.curriculum:
        raise ValueError("--curriculum-steps does nothing without --curriculum")
    if a.team_sizes:
        check_team_sizes(a.team_sizes)
        if a.hard_fraction or a.curriculum or a.trapped_starts or a.centralised:
            raise ValueError(
                "--team-sizes trains on fresh fields of the suite, per robot: it does not combine with "
                "--hard-fraction, --trapped-starts, --curriculum or --centralised"
            )
    if not (a.hard_fraction or a.curriculum or a.trapped_starts or a.team_sizes):
        return
    suite = parse_random_name(a.scenario)
    if suite is None or suite.seed is not None:
        raise ValueError(
            "--hard-fraction, --trapped-starts, --curriculum and --team-sizes need a random_<level>_train scenario, "
            f"got --scenario {a.scenario!r}"
        )
    if a.curriculum:
        check_choice("--curriculum", a.curriculum, tuple(LEVELS))
        if a.curriculum == suite.level:
            raise ValueError(f"--curriculum {a.curriculum!r} is the training level itself: name an easier level")
        if LEVELS[a.curriculum].n_robots != LEVELS[suite.level].n_robots:
            raise ValueError(
                f"--curriculum {a.curriculum!r} has {LEVELS[a.curriculum].n_robots} robots and the training "
                f"level {suite.level!r} {LEVELS[suite.level].n_robots}: a curriculum keeps the number of robots"
            )


def hard_seeds(a: Args) -> list[int]:
    """The fields of ``--hard-fraction`` and ``--trapped-starts``: the first ``--hard-pool`` training
    seeds of the level on which C1 leaves a robot trapped, the run unfinished or a collision. Found
    by a batched C1 run, or read back from ``<out>/hard_seeds.json`` on ``--resume``. Writes nothing
    (:func:`write_hard_seeds` does, once the run has started)."""
    from vs_formation_env import FormationSim, rollout
    from vs_formation_env.controllers import C1Policy

    path = os.path.join(a.out, "hard_seeds.json")
    if a.resume and os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            return list(json.load(fh)["seeds"])
    lo = SPLITS["train"][0]
    seeds = list(range(lo, lo + a.hard_pool))
    print(f"running C1 on {len(seeds)} training fields to find the hard ones ...", file=sys.stderr, flush=True)
    sim = FormationSim(training_fields(a, seeds))
    metrics, _ = rollout(sim, C1Policy(), seed=seeds)
    hard = [
        k for k, m in zip(seeds, metrics, strict=True) if m["trapped_robots"] or not m["completed"] or m["collisions"]
    ]
    if not hard:
        raise ValueError(f"C1 struggles on none of the first {a.hard_pool} training fields; raise --hard-pool")
    print(f"{len(hard)} of {len(seeds)} fields are hard (hard_seeds.json)", file=sys.stderr, flush=True)
    return hard


def training_fields(a: Args, seeds) -> list:
    """The training split's fields ``seeds`` of ``--scenario``'s level, under the run's overrides."""
    from vs_formation_env import random_field

    level, (overrides, _) = parse_random_name(a.scenario).level, task_of(a)
    return [random_field(level, k, "train", **overrides) for k in seeds]


def write_hard_seeds(a: Args, hard: list[int]) -> None:
    """``<out>/hard_seeds.json``: the hard fields and how they were found (read back on resume)."""
    lo = SPLITS["train"][0]
    write_json(
        os.path.join(a.out, "hard_seeds.json"),
        {
            "level": parse_random_name(a.scenario).level,
            "screened": [lo, lo + a.hard_pool - 1],
            "rule": "C1 leaves a robot trapped, the run unfinished, or a collision",
            "seeds": list(hard),
        },
    )


def trapped_starts(a: Args, hard: list[int]) -> list:
    """The ``--trapped-starts`` snapshots: C1 run on the hard fields, each taken where a robot's
    last trapped spell began (deterministic, so a resumed run rebuilds the same ones)."""
    from train.trapped import trapped_snapshots

    snaps = [x for x in trapped_snapshots(training_fields(a, hard)) if x is not None]
    if not snaps:
        raise ValueError(f"--trapped-starts: C1 ends trapped on none of the {len(hard)} hard fields; raise --hard-pool")
    print(f"{len(snaps)} trapped starts, from {len(hard)} hard fields", file=sys.stderr, flush=True)
    return snaps


def mixture_weights(a: Args, steps: int) -> list[float]:
    """The weights of :func:`training_source`'s pools after ``steps`` agent-steps: the curriculum
    level (if any), the training level, its hard fields (if any)."""
    handed = min(steps / a.curriculum_steps, 1.0) if a.curriculum else 1.0
    weights = [1.0 - handed] if a.curriculum else []
    weights.append(handed * (1.0 - a.hard_fraction))
    if a.hard_fraction:
        weights.append(handed * a.hard_fraction)
    return weights


def training_source(a: Args, hard: list[int] | None = None):
    """What the training envs draw from: ``--scenario`` itself, or with ``--hard-fraction`` or
    ``--curriculum`` a :class:`~vs_formation_env.scenarios.FieldMixture` of its level's pools."""
    if not (a.hard_fraction or a.curriculum):
        return a.scenario
    level = parse_random_name(a.scenario).level
    pools = ([(a.curriculum, None)] if a.curriculum else []) + [(level, None)]
    if a.hard_fraction:
        pools.append((level, hard))
    overrides, _ = task_of(a)
    return FieldMixture(pools, mixture_weights(a, 0), "train", **overrides)


def check_out(a: Args) -> None:
    """``--out`` holds no run, or ``--resume`` continues the same run, or ``--force`` overwrites one."""
    if os.path.exists(a.out) and not os.path.isdir(a.out):
        raise ValueError(f"--out {a.out!r} is a file, not a folder")
    config = os.path.join(a.out, CONFIG_NAME)
    if a.resume:
        ckpt = os.path.join(a.out, "checkpoints", "last.zip")
        if not os.path.isfile(ckpt) or not os.path.isfile(config):
            raise ValueError(f"--resume: {a.out!r} holds no run to continue (no config.json and checkpoints/last.zip)")
        refuse_changed_flags(a, {**BEFORE_THE_FLAG, **cli.read_saved_config(a.out)}, RESUMABLE)
    elif os.path.isfile(config) and not a.force:
        raise ValueError(f"--out {a.out!r} already holds a run; pass --resume to continue it or --force to start over")


def resume_seed(a: Args, steps: int) -> int:
    """The env seed on resuming after ``steps`` agent-steps: new episodes, not a replay of the first ones."""
    return int(np.random.SeedSequence([a.seed, steps]).generate_state(1)[0])


def run_config(a: Args) -> dict:
    """What ``config.json`` holds: every flag, and the full task (scenario overrides, every env option)."""
    overrides, options = task_of(a)
    return {**dataclasses.asdict(a), "scenario_overrides": overrides, "env_options": options.to_dict()}


def make_venv(a: Args, hard: list[int] | None = None, starts: list | None = None, start_seed: int | None = None):
    """``(VecMonitor over the training FormationVecEnv (a MixedTeamVecEnv with --team-sizes), its
    FieldMixture or None)``.

    :param hard: :func:`hard_seeds` (found here when needed and not given).
    :param starts: :func:`trapped_starts` (likewise).
    :param start_seed: the seed of the trapped-start draws (default ``--seed``)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from vs_formation_env.sb3_vec_env import FormationVecEnv, MixedTeamVecEnv

    overrides, options = task_of(a)
    if a.team_sizes:
        venv = MixedTeamVecEnv(a.scenario, a.team_sizes, n_envs=a.n_envs, **overrides, **options.to_dict())
        venv.seed(a.seed)
        return VecMonitor(venv), None
    if hard is None and (a.hard_fraction or a.trapped_starts):
        hard = hard_seeds(a)
    source = training_source(a, hard)
    kw = {} if isinstance(source, FieldMixture) else overrides  # a mixture carries the overrides itself
    venv = FormationVecEnv(source, n_envs=a.n_envs, centralised=a.centralised, **kw, **options.to_dict())
    venv.seed(a.seed)
    if a.trapped_starts:
        starts = trapped_starts(a, hard) if starts is None else starts
        venv.start_from(starts, a.trapped_starts, seed=a.seed if start_seed is None else start_seed)
    return VecMonitor(venv), source if isinstance(source, FieldMixture) else None


def learning_rate(a: Args):
    """SB3's ``learning_rate``: the number, or for ``--lr-schedule linear`` a function of the progress
    remaining (1 at the start, 0 at ``--total-timesteps``). SB3 computes the progress from the run's
    total, so a resumed run with the same total follows the same line, and one with a larger total
    follows the line to the new total (the rate rises at the resume)."""
    if a.lr_schedule == "constant":
        return a.learning_rate
    return LinearRate(a.learning_rate)


class LinearRate:
    """``rate * progress_remaining``: a plain class, so that it pickles into checkpoints."""

    def __init__(self, rate: float):
        self.rate = rate

    def __call__(self, progress_remaining: float) -> float:
        # the last rollout can end past --total-timesteps (whole rollouts), where SB3's progress is < 0
        return self.rate * max(progress_remaining, 0.0)


def new_model(a: Args, venv):
    import torch
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=a.n_steps,
        batch_size=a.batch_size,
        n_epochs=a.n_epochs,
        learning_rate=learning_rate(a),
        gamma=a.gamma,
        gae_lambda=a.gae_lambda,
        clip_range=a.clip_range,
        ent_coef=a.ent_coef,
        seed=a.seed,
        tensorboard_log=os.path.join(a.out, "tb"),
        verbose=0,
        policy_kwargs=dict(net_arch=list(a.net_arch), log_std_init=a.log_std_init),
        device="cpu",
    )
    if a.action_mode == "residual":
        with torch.no_grad():  # mean output exactly zero: the first policy is C1
            model.policy.action_net.weight.zero_()
            model.policy.action_net.bias.zero_()
    return model


def save_atomic(model, path: str) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with atomic_path(path) as tmp:
        model.save(tmp)
        produced = tmp if os.path.exists(tmp) and os.path.getsize(tmp) > 0 else tmp + ".zip"
        if produced != tmp:
            os.replace(produced, tmp)


def callbacks(a: Args, mixture: FieldMixture | None = None):
    from stable_baselines3.common.callbacks import BaseCallback

    class FormationLog(BaseCallback):
        """Our metrics to TensorBoard, and periodic checkpoints (atomic), and the critic warm-up."""

        def __init__(self):
            super().__init__()
            self.last_ckpt = 0
            self.last_eval = 0
            self.frozen = False
            self.ended, self.f_sum, self.f_n = 0, 0.0, 0  # episodes since the last progress line
            self.team = None  # each slot's robots per formation, read at the first step
            self.base_runs: dict = {}  # the base controllers' validation runs, run once (evaluate_model)

        def _on_rollout_start(self) -> None:
            if mixture is not None and a.curriculum:  # the curriculum hands over as training goes on
                mixture.weights = mixture_weights(a, self.model.num_timesteps)  # self.num_timesteps lags here

        def _on_training_start(self) -> None:
            self.last_ckpt = self.last_eval = self.num_timesteps
            self.t_line, self.steps_line = time.perf_counter(), self.num_timesteps
            self._set_actor_frozen(self.num_timesteps < a.critic_warmup_steps)

        def _set_actor_frozen(self, frozen: bool) -> None:
            pol = self.model.policy
            actor = list(pol.mlp_extractor.policy_net.parameters()) + list(pol.action_net.parameters()) + [pol.log_std]
            for p in actor:
                p.requires_grad_(not frozen)
            self.frozen = frozen

        def _on_step(self) -> bool:
            if self.team is None:  # each slot's team size: every robot of a formation reports its end
                env = self.training_env
                self.team = [1] * env.num_envs if env.get_attr("centralised")[0] else env.get_attr("n_robots")
            for q, info in enumerate(self.locals.get("infos", [])):
                m = info.get("formation")
                if m is not None:
                    self.ended += 1 / self.team[q]
                    if m["f_obj_integral"] is not None:  # None: it overflowed
                        self.logger.record_mean("formation/f_obj_integral", m["f_obj_integral"])
                        self.f_sum, self.f_n = self.f_sum + m["f_obj_integral"], self.f_n + 1
                    self.logger.record_mean("formation/collisions", m["collisions"])
                    self.logger.record_mean("formation/completed", float(m["completed"]))
                    self.logger.record_mean("formation/trapped_robots", m["trapped_robots"])
            if self.frozen and self.num_timesteps >= a.critic_warmup_steps:
                self._set_actor_frozen(False)
            if self.num_timesteps - self.last_ckpt >= a.checkpoint_freq:
                self.last_ckpt = self.num_timesteps
                save_atomic(self.model, os.path.join(a.out, "checkpoints", f"step_{self.num_timesteps}.zip"))
                save_atomic(self.model, os.path.join(a.out, "checkpoints", "last.zip"))
                self._progress_line()
            if a.eval_freq and self.num_timesteps - self.last_eval >= a.eval_freq:
                self.last_eval = self.num_timesteps
                evaluate_on_validation(self.model, a, self.base_runs)
            return True

        def _progress_line(self) -> None:
            """One line per checkpoint on stderr (unless SB3's progress bar is on)."""
            if a.progress_bar:
                return
            now = time.perf_counter()
            rate = (self.num_timesteps - self.steps_line) / max(now - self.t_line, 1e-9)
            f = f"{self.f_sum / self.f_n:.4g}" if self.f_n else "-"  # every slot of a formation has its F_obj
            pct = 100 * self.num_timesteps / a.total_timesteps
            print(
                f"step {self.num_timesteps} of {a.total_timesteps} ({pct:.0f}%): {rate:,.0f} agent-steps/s; "
                f"{round(self.ended)} episodes ended since the last line, their mean F_obj integral {f}",
                file=sys.stderr,
                flush=True,
            )
            self.t_line, self.steps_line = now, self.num_timesteps
            self.ended, self.f_sum, self.f_n = 0, 0.0, 0

    return FormationLog()


def evaluate_model(
    model,
    a: Args,
    out: str,
    seeds: list[int],
    figures: bool = True,
    task: tuple[dict, EnvOptions] | None = None,
    split: str = "test",
    quiet: bool = True,
    steps: int | None = None,
    cache: dict | None = None,
    workers: int = 1,
) -> list[dict]:
    """The learned policy (``model``) beside C1 and C2 on seeds of the training level, via the baselines
    harness, with the paired comparison against C1.

    :param task: ``(scenario overrides, env options)`` as saved with the model; default :func:`task_of`.
    :param split: ``"test"`` for a reported result, ``"val"`` for checkpoint selection during training.
    :param steps: the model's agent-steps, for the config (default ``model.num_timesteps``: an SB3 model).
    :param cache: the scripted policies' runs of earlier calls of one training run, by job and seeds:
        read, and filled with what this call runs (they are deterministic, so each runs once per run).
    :param workers: processes running the jobs at once (:func:`baselines.pool.run_jobs`).
    """
    from baselines.evaluate import Job, run_and_write
    from vs_formation_env import get_scenario, random_field
    from vs_formation_env.scenarios import parse_random_name

    from .policy import LearnedPolicy

    overrides, opts = task if task is not None else task_of(a)
    suite = parse_random_name(a.scenario)
    team = f"_n{overrides['n_robots']}" if "n_robots" in overrides else ""  # a team size not the level's
    if suite is not None and suite.seed is None:
        label = f"random_{suite.level}_{split}{team}"
        scenarios = [random_field(suite.level, s, split, **overrides) for s in seeds]
    else:
        label = f"{a.scenario}{team}"
        scenarios = [get_scenario(a.scenario, **overrides)] * len(seeds)
    law, dt = scenarios[0].path_law, scenarios[0].dt
    bases = ("c1",) if opts.residual_base == "c1" else ("c1", opts.residual_base)
    scripted = (*bases[:1], "c2", *bases[1:]) if split == "test" else bases  # C2 is not needed to select
    jobs = [Job(label, scenarios, seeds, name, law, dt) for name in scripted]
    # a partial of picklable parts runs in a worker process (baselines.pool); a torch model stays here
    make = functools.partial(LearnedPolicy, model, opts, a.centralised)
    jobs.append(Job(label, scenarios, seeds, "model", law, dt, factory=make))
    os.makedirs(out, exist_ok=True)
    steps = int(model.num_timesteps if steps is None else steps)
    config = {"model_steps": steps, "train": dataclasses.asdict(a), "split": split}
    known = {} if cache is None else cache
    cached = {j.key: known[j.key, tuple(seeds)] for j in jobs if (j.key, tuple(seeds)) in known}
    runs = run_and_write(jobs, out, config, figures=figures, quiet=quiet, baseline=bases, done=cached, workers=workers)
    if cache is not None:
        for job in jobs[:-1]:  # the scripted ones
            cache[job.key, tuple(seeds)] = [r for r in runs if r["policy"] == job.policy_spec]
    return runs


def evaluate_on_validation(model, a: Args, cache: dict | None = None) -> str:
    """Evaluate ``model`` on the run's validation seeds into ``eval/step_<steps>/``, with the weights
    evaluated beside the results (``model.zip``) so that :func:`select_model` can choose them.

    The actor runs exported (:func:`train.export.from_sb3`, the compiled float64 kernel that
    ``train.evaluate`` runs too), and the base controllers' runs come from ``cache`` after the first
    evaluation (:func:`evaluate_model`)."""
    out = os.path.join(a.out, "eval", f"step_{model.num_timesteps}")
    seeds = list(VALIDATION_SEEDS[: a.eval_seeds])
    evaluate_model(from_sb3(model), a, out, seeds, split="val", figures=False, steps=model.num_timesteps, cache=cache)
    save_atomic(model, os.path.join(out, "model.zip"))
    return out


def validation_verdict(results: dict) -> dict:
    """What :func:`select_model` reads from one evaluation's ``results.json``: the model's mean F_obj
    integral, its collision and unfinished runs against its base controller's (``--residual-base``:
    C1 or ``c1_escape``) on the same seeds, and whether it passes (no collision run, no more
    unfinished runs than the base)."""
    base = results["config"].get("train", {}).get("residual_base", "c1")  # the controller the residual corrects
    comp = next(c for c in results["comparisons"] if c["policy"] == "model" and c["baseline"] == base)
    f = comp["metrics"]["f_obj_integral"]
    collisions, unfinished = comp["collision_runs"]["policy"], comp["unfinished_runs"]
    return {
        "steps": results["config"]["model_steps"],
        "f_obj_mean": f["mean"],
        "base": base,
        "base_f_obj_mean": f["baseline_mean"],
        "ratio_of_means": f["ratio_of_means"],
        "collision_runs": collisions,
        "unfinished_runs": unfinished["policy"],
        "base_unfinished_runs": unfinished["baseline"],
        "passes": collisions == 0 and unfinished["policy"] <= unfinished["baseline"],
    }


def selection_note(selection: dict, base: str) -> str:
    """The line a run prints about :func:`select_model`'s choice: which weights, and whether they
    were chosen or are the fallback (no evaluation passed)."""
    chosen = f"model.zip: {selection['chosen']} ({selection['chosen_steps']} steps)"
    if any(c["passes"] for c in selection["candidates"]):
        return f"{chosen}, chosen on the validation seeds (eval/selection.json)"
    return (
        f"{chosen}, the fallback: no evaluated weights passed (each had a collision run or more unfinished "
        f"runs than {base}), so the fewest collision runs, then unfinished runs, then the lowest mean "
        "(eval/selection.json)"
    )


def select_model(a: Args, steps: int) -> dict:
    """Choose ``model.zip`` among the run's validation evaluations up to ``steps`` agent-steps
    (see ``--select``): the passing one with the lowest mean F_obj integral, or the final weights
    when none passes. Reads only ``eval/``, so a resumed run chooses among all of its evaluations.
    Writes ``eval/selection.json`` and returns it."""
    root = os.path.join(a.out, "eval")
    candidates = []
    for name in os.listdir(root) if os.path.isdir(root) else []:  # ordered by steps below
        folder = os.path.join(root, name)
        results, weights = os.path.join(folder, "results.json"), os.path.join(folder, "model.zip")
        if not (os.path.isfile(results) and os.path.isfile(weights)):
            continue
        with open(results, encoding="utf-8") as fh:
            verdict = validation_verdict(json.load(fh))
        if verdict["steps"] <= steps:
            candidates.append({**verdict, "weights": os.path.relpath(weights, a.out)})
    candidates.sort(key=lambda c: c["steps"])
    passing = [c for c in candidates if c["passes"]]

    def mean(c):  # None where every run's F_obj overflowed: last
        return math.inf if c["f_obj_mean"] is None else c["f_obj_mean"]

    if passing:
        chosen = min(passing, key=mean)
    else:  # e.g. the dynamic level, where no policy avoids every collision: the safest, then the best
        chosen = min(candidates, key=lambda c: (c["collision_runs"], c["unfinished_runs"], mean(c)), default=None)
    selection = {
        "rule": "lowest mean F_obj integral on the validation seeds among evaluations with no collision run "
        f"and no more unfinished runs than the base controller ({a.residual_base}); if none passes, the "
        "evaluation with the fewest collision runs, then unfinished runs, then the lowest mean; the final "
        "weights if there is no evaluation",
        "validation_seeds": [VALIDATION_SEEDS[0], VALIDATION_SEEDS[a.eval_seeds - 1]],
        "chosen": chosen["weights"] if chosen else os.path.join("checkpoints", "last.zip"),
        "chosen_steps": chosen["steps"] if chosen else steps,
        "candidates": candidates,
    }
    os.makedirs(root, exist_ok=True)
    write_json(os.path.join(root, "selection.json"), selection)
    return selection


def train(a: Args) -> int:
    """Check the flags, then train under the lock of ``--out`` (``vs_formation_env.io.folder_lock``),
    held to the run's end: a second writer of the folder (the same path, a symlink to it, a second
    ``--resume``) is refused (:class:`~vs_formation_env.io.FolderBusy`), and ``--out`` is checked
    under it."""
    check_args(a)
    with folder_lock(a.out):
        return _train(a)


def _train(a: Args) -> int:
    import torch

    check_out(a)
    torch.set_num_threads(a.torch_threads)
    ckpt = os.path.join(a.out, "checkpoints", "last.zip")
    # what can fail on the task is done before anything is written
    hard = hard_seeds(a) if a.hard_fraction or a.trapped_starts else None
    starts = trapped_starts(a, hard) if a.trapped_starts else None
    resumed = load_model(ckpt, device="cpu", tensorboard_log=os.path.join(a.out, "tb")) if a.resume else None
    steps_done = resumed.num_timesteps if resumed is not None else 0
    os.makedirs(a.out, exist_ok=True)
    if not a.resume and os.path.isdir(os.path.join(a.out, "eval")):  # --force: no stale candidates for --select
        shutil.rmtree(os.path.join(a.out, "eval"))
    if hard is not None:
        write_hard_seeds(a, hard)
    venv, mixture = make_venv(a, hard, starts, start_seed=resume_seed(a, steps_done) if a.resume else None)
    if mixture is not None:  # a resumed curriculum draws its first fields by the weights it had reached
        mixture.weights = mixture_weights(a, steps_done)
    if resumed is not None:
        model = resumed
        model.set_env(venv)  # checks the spaces and the number of envs, as loading with env= does
        model.get_env().seed(resume_seed(a, steps_done))
    else:
        model = new_model(a, venv)
    write_json(os.path.join(a.out, CONFIG_NAME), run_config(a))
    start = model.num_timesteps
    remaining = a.total_timesteps - start
    t0 = time.perf_counter()
    log = callbacks(a, mixture)
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        if remaining > 0:
            model.learn(
                remaining,
                callback=log,
                reset_num_timesteps=not a.resume,
                progress_bar=a.progress_bar,
                tb_log_name="ppo",
            )
    except (KeyboardInterrupt, Terminated) as exc:
        save_atomic(model, ckpt)
        name = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"{name} at {model.num_timesteps} steps; saved {ckpt} (continue with --resume)", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    except Exception:
        if model.num_timesteps > start:  # keep what was learnt before the error
            save_atomic(model, ckpt)
            print(f"error at {model.num_timesteps} steps; saved {ckpt}", file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    wall = time.perf_counter() - t0
    trained = int(model.num_timesteps)
    save_atomic(model, ckpt)
    if a.eval_freq and a.select:
        if not os.path.isfile(os.path.join(a.out, "eval", f"step_{trained}", "model.zip")):
            evaluate_on_validation(model, a, log.base_runs)  # the final weights are a candidate too
        selection = select_model(a, trained)
        print(selection_note(selection, a.residual_base), file=sys.stderr, flush=True)
        model = load_model(os.path.join(a.out, selection["chosen"]), device="cpu")
    save_atomic(model, os.path.join(a.out, "model.zip"))
    policy = from_sb3(model)  # the actor as plain arrays beside it: train.evaluate runs it in the kernel
    policy.save(os.path.join(a.out, "model" + POLICY_SUFFIX))
    if a.eval_freq:
        print(
            f"trained to {trained} steps; final evaluation on {len(TEST_SEEDS)} test seeds ...",
            file=sys.stderr,
            flush=True,
        )
    runs = []
    if a.eval_freq:
        figures = importlib.util.find_spec("matplotlib") is not None  # the train extra does not need plot's
        if not figures:
            print('note: no figures in eval_final/ (pip install -e ".[plot]" for them)', file=sys.stderr)
        final = os.path.join(a.out, "eval_final")
        runs = evaluate_model(
            policy, a, final, seeds=list(TEST_SEEDS), figures=figures, quiet=False, steps=model.num_timesteps
        )
    write_json(
        os.path.join(a.out, "train_summary.json"),
        {
            "steps": trained,
            "model_steps": int(model.num_timesteps),
            "wall_clock_s": wall,
            "agent_steps_per_s": (trained - start) / wall if wall > 0 else None,
            "eval_runs": len(runs),
        },
    )
    print(f"trained to {trained} steps in {wall:.0f} s; wrote {a.out}/model.zip ({int(model.num_timesteps)} steps)")
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    problem = missing_extra(("stable_baselines3", "torch"), "train", "training")
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        return train(args)
    except (ValueError, CheckpointError, FolderError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
