"""``python -m train.rllib_ppo``: train one residual PPO policy shared by every robot with RLlib, scaled out.

    python -m train.rllib_ppo --out runs/rllib                              # local Ray, 2 env runners
    python -m train.rllib_ppo --out runs/rllib --resume                     # continue from the last checkpoint
    python -m train.rllib_ppo --address auto --num-env-runners 16 --out runs/rllib_cluster   # join a cluster

RLlib's PPO (new API stack) on the PettingZoo ParallelEnv ``vs_formation_env.parallel_env``
in residual mode: every robot maps to the one RLModule ``shared`` (parameter sharing). The
actor's last layer starts at zero, so the first policy is the paper's controller C1 exactly.
Steps are counted in agent-steps (one step of one robot; an env-step of N robots is N of them),
as in ``train.residual_ppo``: ``--total-timesteps`` and ``--train-batch-size`` are agent-steps.
Env runners are Ray actors (separate processes, one CPU each); ``--num-env-runners 0`` samples
in this process. The learner runs in this process.

Writes under ``--out``: ``config.json`` (every flag and the full task), ``checkpoints/iter_NNNNNN/``
(RLlib checkpoints, every ``--checkpoint-freq`` iterations and at the end, each renamed into place
whole) with ``RUN/checkpoints/last.json`` naming the newest, and ``train_summary.json``. One progress
line per iteration. Ctrl-C and SIGTERM save a checkpoint first. An ``--out`` that holds a run is
refused without ``--resume`` (which refuses changed task and PPO flags) or ``--force`` (which
deletes its checkpoints). Evaluate with ``python -m train.evaluate --model OUT --out DIR``.
Checkpoints hold pickles: load only checkpoints you trust. See docs/rllib.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from vs_formation_env.io import write_json
from vs_formation_env.task import EnvOptions

from .policy import CONFIG_NAME, check_training_scenario, flag, refuse_changed_flags
from .residual_ppo import Args as SB3Args
from .residual_ppo import Terminated, on_sigterm

#: train.residual_ppo's defaults: the task flags of both trainers default to the same task
SB3_TASK = SB3Args()

#: The one RLModule every robot maps to (parameter sharing).
MODULE_ID = "shared"
#: ``<out>/checkpoints/`` holds one folder per checkpoint and, in LAST_NAME, the name of the newest.
CHECKPOINTS = "checkpoints"
LAST_NAME = "last.json"
#: Written into each checkpoint folder beside RLlib's files: its iteration and step counts.
PROGRESS_NAME = "vs_formation_progress.json"
#: RLlib's marker file of an algorithm checkpoint.
RLLIB_MARKER = "rllib_checkpoint.json"
#: The env name registered with Ray Tune's registry.
ENV_NAME = "vs_formation_parallel"


@dataclass
class Args:
    """Training arguments (each is a ``--flag``)."""

    scenario: str = "random_medium_train"
    """Training scenario: a name, a TOML file, or random_<level>_train (a new field per episode)."""
    total_timesteps: int = 3_000_000
    """Agent-steps in total (one step of one robot; an env-step of N robots is N agent-steps)."""
    num_env_runners: int = 2
    """RLlib EnvRunner actors (one process and one CPU each); 0 samples in this process."""
    num_envs_per_runner: int = 1
    """Formations each env runner steps together (its module sees one batch of all their robots)."""
    address: str | None = None
    """Ray cluster to join: 'auto' (the cluster this machine joined with `ray start`), 'HOST:PORT'
    or 'ray://HOST:10001' (Ray Client); 'local' or none: start a local Ray on this machine's cores."""
    residual_scale: float = SB3_TASK.residual_scale
    """A full residual adds this fraction of (v_max, w_max) to C1's action (2: the policy can override
    C1 entirely). The task flags' defaults are train.residual_ppo's."""
    decision_period: int = SB3_TASK.decision_period
    """Control periods each action is held for (C1 and the simulator keep --dt; --gamma is per decision)."""
    dt: float = SB3_TASK.dt
    """Control period, s."""
    include_c1_action: bool = SB3_TASK.include_c1_action
    """Show each robot C1's action in its observation."""
    shield_clearance: float = SB3_TASK.shield_clearance
    """The shield, m (0: off): within this distance of a collision a robot gets C1's action."""
    lr: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.995
    """Discount factor (per decision)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_param: float = 0.2
    """PPO clip range."""
    entropy_coeff: float = 0.0
    """Entropy bonus."""
    train_batch_size: int = 6144
    """Agent-steps sampled per iteration (over all env runners)."""
    minibatch_size: int = 1024
    """Agent-steps per SGD minibatch."""
    num_epochs: int = 5
    """Passes over each batch."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian policy (small: start near C1)."""
    net_arch: list = field(default_factory=lambda: [128, 128])
    """Hidden layers of the actor and of the critic."""
    seed: int = 0
    """Seed of the envs (each env runner's env gets its own stream) and of torch."""
    checkpoint_freq: int = 10
    """Iterations between checkpoints (one is always written at the end)."""
    out: str = "runs/rllib_ppo"
    """Output folder."""
    resume: bool = False
    """Continue from the last checkpoint in --out (the task and PPO flags must match its config.json)."""
    force: bool = False
    """Start afresh in an --out that holds a run (its checkpoints are deleted)."""
    torch_threads: int = 1
    """Torch threads in this process and in each env runner (1: the nets are small and cores are shared)."""

    @property
    def centralised(self) -> bool:
        """Always per-robot slots (what ``train.residual_ppo.evaluate_model`` asks)."""
        return False


#: Flags that may change on ``--resume``: how long, where, on how many runners and how often to save.
RESUMABLE = frozenset(
    {
        "total_timesteps",
        "num_env_runners",
        "num_envs_per_runner",
        "address",
        "checkpoint_freq",
        "out",
        "resume",
        "force",
        "torch_threads",
    }
)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the help, and the module docstring's layout kept."""


def build_parser(suppress_defaults: bool = False) -> argparse.ArgumentParser:
    """One ``--flag`` per field of :class:`Args`, its help text the field's docstring
    (``suppress_defaults``: a parser whose namespace holds only the flags given)."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    body = ast.parse(inspect.getsource(Args)).body[0].body
    for node, nxt in zip(body, body[1:] + [None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    ap = argparse.ArgumentParser(
        prog="python -m train.rllib_ppo",
        description=__doc__.split("\n\n")[0],
        formatter_class=_Formatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    for f in dataclasses.fields(Args):
        option = flag(f.name)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        kw = {"default": argparse.SUPPRESS if suppress_defaults else default, "help": docs[f.name]}
        if isinstance(default, bool):
            ap.add_argument(option, action=argparse.BooleanOptionalAction, **kw)
        elif isinstance(default, list):
            ap.add_argument(option, type=int, nargs="+", metavar="N", **kw)
        elif default is None:
            ap.add_argument(option, **kw)
        else:
            ap.add_argument(option, type=type(default), **kw)
    return ap


#: 'auto', 'local', 'HOST:PORT' or 'ray://HOST:PORT'
_ADDRESS = re.compile(r"^(auto|local|(ray://)?[A-Za-z0-9_.\-]+:\d{1,5})$")


def check_args(a: Args) -> None:
    """Every flag in its range (a ValueError naming the flag and what is allowed), before Ray starts."""
    check_training_scenario(a.scenario)
    for name in ("total_timesteps", "num_envs_per_runner", "train_batch_size", "minibatch_size", "num_epochs"):
        _check_int(name, getattr(a, name), 1)
    for name in ("checkpoint_freq", "torch_threads", "decision_period"):
        _check_int(name, getattr(a, name), 1)
    _check_int("num_env_runners", a.num_env_runners, 0)
    _check_int("seed", a.seed, 0)
    if a.decision_period > 10_000:
        raise ValueError(f"--decision-period must be an integer in [1, 10000], got {a.decision_period}")
    if a.minibatch_size > a.train_batch_size:
        raise ValueError(
            f"--minibatch-size must be at most --train-batch-size ({a.train_batch_size}), got {a.minibatch_size}"
        )
    ranges = {  # name: (low, high, low open)
        "lr": (0.0, 1.0, True),
        "gamma": (0.0, 1.0, True),
        "gae_lambda": (0.0, 1.0, False),
        "clip_param": (0.0, 10.0, True),
        "entropy_coeff": (0.0, 10.0, False),
        "log_std_init": (-20.0, 2.0, False),
        "residual_scale": (0.0, 2.0, False),
        "dt": (0.0, 1.0, True),
        "shield_clearance": (0.0, 10.0, False),
    }
    for name, (lo, hi, lo_open) in ranges.items():
        v = getattr(a, name)
        ok = isinstance(v, (int, float)) and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if not ok:
            raise ValueError(f"{flag(name)} must be a number in {'(' if lo_open else '['}{lo}, {hi}], got {v!r}")
    if not a.net_arch or any(not isinstance(n, int) or not 1 <= n <= 4096 for n in a.net_arch):
        raise ValueError(f"--net-arch must be one or more layer sizes in [1, 4096], got {a.net_arch!r}")
    if a.address is not None and not _ADDRESS.match(a.address):
        raise ValueError(f"--address must be 'auto', 'local', 'HOST:PORT' or 'ray://HOST:PORT', got {a.address!r}")
    if a.resume and a.force:
        raise ValueError("--resume and --force exclude each other: continue the run, or start it afresh")
    if not a.out:
        raise ValueError("--out must name a folder")
    _check_scenario(a)


def _check_int(name: str, v, low: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ValueError(f"{flag(name)} must be an integer >= {low}, got {v!r}")


def _check_scenario(a: Args) -> None:
    """The scenario name (or file) and the task's own checks, with the flag named."""
    from vs_formation_env.scenarios import get_scenario_source, parse_random_name

    try:
        overrides, _ = task_of(a)
    except ValueError as exc:
        raise ValueError(f"the task flags are invalid: {exc}") from None
    suite = parse_random_name(a.scenario)
    if suite is not None and suite.split != "train":
        raise ValueError(f"--scenario must be a train field or suite (random_<level>_train...), got {a.scenario!r}")
    try:
        get_scenario_source(a.scenario, **overrides)
    except (ValueError, OSError) as exc:
        raise ValueError(f"--scenario {a.scenario!r}: {exc}") from None


def task_of(a: Args) -> tuple[dict, EnvOptions]:
    """``(scenario overrides, env options)``: the task a run trains on, saved in ``config.json``;
    ``train.evaluate`` rebuilds exactly this task from it."""
    return {"dt": a.dt}, EnvOptions(
        action_mode="residual",
        residual_scale=a.residual_scale,
        decision_period=a.decision_period,
        include_c1_action=a.include_c1_action,
        shield_clearance=a.shield_clearance,
    )


def run_config(a: Args) -> dict:
    """What ``config.json`` holds: every flag, the full task, and what wrote it."""
    import ray

    overrides, options = task_of(a)
    return {
        **dataclasses.asdict(a),
        "trainer": "rllib",
        "ray_version": ray.__version__,
        "module_id": MODULE_ID,
        "step_unit": "agent-steps",
        "scenario_overrides": overrides,
        "env_options": options.to_dict(),
    }


def args_from_config(config: dict) -> Args:
    """The :class:`Args` of a saved ``config.json`` (keys it does not know are left out)."""
    return Args(**{k: v for k, v in config.items() if k in Args.__dataclass_fields__})


def _ckpt_root(a: Args) -> str:
    return os.path.join(a.out, CHECKPOINTS)


def _read_last(out: str) -> dict:
    """``RUN/checkpoints/last.json`` of a run (name, iteration and step counts of the newest checkpoint), or {}."""
    try:
        with open(os.path.join(out, CHECKPOINTS, LAST_NAME), encoding="utf-8") as fh:
            last = json.load(fh)
    except (OSError, ValueError):
        return {}
    return last if isinstance(last, dict) else {}


def last_checkpoint(out: str) -> str | None:
    """The newest checkpoint folder of a run (named in ``RUN/checkpoints/last.json``), or None."""
    name = _read_last(out).get("checkpoint")
    if not isinstance(name, str):
        return None
    path = os.path.join(out, CHECKPOINTS, name)
    return path if os.path.isfile(os.path.join(path, RLLIB_MARKER)) else None


def check_out(a: Args) -> None:
    """``--out`` holds no run, or ``--resume`` continues the same run, or ``--force`` starts afresh."""
    if os.path.exists(a.out) and not os.path.isdir(a.out):
        raise ValueError(f"--out {a.out!r} is a file, not a folder")
    config = os.path.join(a.out, CONFIG_NAME)
    if a.resume:
        if not os.path.isfile(config) or last_checkpoint(a.out) is None:
            raise ValueError(
                f"--resume: {a.out!r} holds no run to continue (no config.json and checkpoints/{LAST_NAME})"
            )
        with open(config, encoding="utf-8") as fh:
            saved = json.load(fh)
        if saved.get("trainer") != "rllib":
            raise ValueError(f"--resume: {a.out!r} holds a run of another trainer, not train.rllib_ppo")
        refuse_changed_flags(a, saved, RESUMABLE)
    elif (os.path.isfile(config) or os.path.isdir(_ckpt_root(a))) and not a.force:
        raise ValueError(f"--out {a.out!r} already holds a run; pass --resume to continue it or --force to start over")


def resume_seed(a: Args, agent_steps: int) -> int:
    """The run seed after ``agent_steps``: resuming draws new episodes, not a replay of the first ones."""
    if agent_steps == 0:
        return a.seed
    return int(np.random.SeedSequence([a.seed, agent_steps]).generate_state(1)[0])


def build_config(a: Args, run_seed: int):
    """The ``PPOConfig``: the env, the runners, one shared module, PPO's settings, in agent-steps."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from .rllib_policy import FormationPPOModule

    overrides, options = task_of(a)
    env_config = {
        "scenario": a.scenario,
        "scenario_overrides": overrides,
        "env_options": options.to_dict(),
        "seed": run_seed,
        "torch_threads": a.torch_threads,
    }
    module = RLModuleSpec(
        module_class=FormationPPOModule,
        model_config={"net_arch": list(a.net_arch), "log_std_init": a.log_std_init, "zero_mean": True},
    )
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .env_runners(
            num_env_runners=a.num_env_runners,
            num_envs_per_env_runner=a.num_envs_per_runner,
            num_cpus_per_env_runner=1,
        )
        .multi_agent(
            policies={MODULE_ID},
            policy_mapping_fn=_to_shared,
            count_steps_by="agent_steps",
        )
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: module}))
        .training(
            lr=a.lr,
            gamma=a.gamma,
            lambda_=a.gae_lambda,
            clip_param=a.clip_param,
            entropy_coeff=a.entropy_coeff,
            train_batch_size_per_learner=a.train_batch_size,
            minibatch_size=a.minibatch_size,
            num_epochs=a.num_epochs,
        )
        .learners(num_learners=0)
        .debugging(seed=run_seed)
    )


def _to_shared(agent_id, *args, **kwargs) -> str:
    """Every robot to the one module (parameter sharing)."""
    return MODULE_ID


def _start_ray(a: Args):
    import logging

    import ray

    if a.address in (None, "local"):
        cores = os.cpu_count() or 1
        if a.num_env_runners > cores:
            print(
                f"note: {a.num_env_runners} env runners on {cores} cores: they share them",
                file=sys.stderr,
                flush=True,
            )
        # address="local": a new Ray, even where `ray start` left a cluster running (None would join it)
        ray.init(
            address="local",
            num_cpus=max(cores, a.num_env_runners),
            include_dashboard=False,
            logging_level=logging.WARNING,
        )
    else:
        ray.init(address=a.address, logging_level=logging.WARNING)


def _counts(result: dict) -> tuple[int, int]:
    """``(agent-steps, env-steps)`` sampled over the run's lifetime, from an iteration's result."""
    runners = result.get("env_runners", {})
    agent = runners.get("num_agent_steps_sampled_lifetime", 0)
    agent = sum(agent.values()) if isinstance(agent, dict) else agent
    return int(agent or 0), int(runners.get("num_env_steps_sampled_lifetime", 0) or 0)


def _progress_line(result: dict, agent0: int, env0: int) -> str:
    agent, env = _counts(result)
    dt = float(result.get("time_this_iter_s") or float("nan"))
    runners = result.get("env_runners", {})
    ret = runners.get("episode_return_mean")
    episodes = runners.get("num_episodes_lifetime")
    if ret is None or (isinstance(ret, float) and math.isnan(ret)):
        ret_text = "mean episode return n/a (no episode finished yet)"
    else:
        ret_text = f"mean episode return {ret:.3f} (team, last episodes; {int(episodes or 0)} finished)"
    return (
        f"iter {result.get('training_iteration')}: {agent} agent-steps, {env} env-steps; "
        f"{(env - env0) / dt:.0f} env-steps/s ({(agent - agent0) / dt:.0f} agent-steps/s) in {dt:.1f} s; {ret_text}"
    )


def _runner_processes(algo, a: Args) -> list[dict]:
    """Host and pid of each process that samples (the EnvRunner actors; this one with 0 runners)."""

    def where(runner) -> dict:
        import socket

        return {"host": socket.gethostname(), "pid": os.getpid()}

    return list(algo.env_runner_group.foreach_env_runner(where, local_env_runner=a.num_env_runners == 0))


def save_checkpoint(algo, a: Args, agent_steps: int, env_steps: int) -> str:
    """``algo.save_to_path`` into a fresh folder, renamed into place whole; then ``last.json``."""
    root = _ckpt_root(a)
    os.makedirs(root, exist_ok=True)
    name = f"iter_{algo.iteration:06d}"
    final = os.path.join(root, name)
    tmp = tempfile.mkdtemp(prefix=f".{name}.", dir=root)
    try:
        algo.save_to_path(tmp)
        progress = {"iteration": algo.iteration, "agent_steps": agent_steps, "env_steps": env_steps}
        write_json(os.path.join(tmp, PROGRESS_NAME), progress)
        if os.path.isdir(final):  # the same iteration saved twice (an interrupt right after a save)
            shutil.rmtree(final)
        os.replace(tmp, final)
    finally:
        if os.path.isdir(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
    write_json(os.path.join(root, LAST_NAME), {"checkpoint": name, **progress})
    return final


def train(a: Args) -> int:
    check_args(a)
    check_out(a)
    import torch

    torch.set_num_threads(a.torch_threads)
    start_ckpt = last_checkpoint(a.out) if a.resume else None
    done0 = _read_last(a.out) if start_ckpt else {}
    if int(done0.get("agent_steps", 0)) >= a.total_timesteps:
        print(f"{a.out} is trained to {done0['agent_steps']} agent-steps already: raise --total-timesteps to go on")
        return 0
    if a.force and os.path.isdir(_ckpt_root(a)):
        shutil.rmtree(_ckpt_root(a))
    os.makedirs(a.out, exist_ok=True)

    if a.address in (None, "local"):
        # A local Ray binds to loopback only (read when ray is first imported): nothing of it is
        # reachable from other machines, and none of its traffic leaves this one.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray
    from ray.tune.registry import register_env

    from .rllib_policy import make_env

    _start_ray(a)
    algo = None
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        register_env(ENV_NAME, make_env)
        config = build_config(a, resume_seed(a, int(done0.get("agent_steps", 0))))
        algo = config.build_algo()
        if start_ckpt is not None:
            algo.restore_from_path(os.path.abspath(start_ckpt))
            print(f"resumed from {start_ckpt} ({done0.get('agent_steps')} agent-steps)", flush=True)
        write_json(os.path.join(a.out, CONFIG_NAME), run_config(a))
        runners = _runner_processes(algo, a)
        hosts = sorted({r["host"] for r in runners})
        print(f"sampling in {len(runners)} process(es) on {', '.join(hosts)}: pids {[r['pid'] for r in runners]}")
        agent, env = int(done0.get("agent_steps", 0)), int(done0.get("env_steps", 0))
        agent_start, env_start, saved_at = agent, env, algo.iteration
        t0 = time.perf_counter()
        try:
            while agent < a.total_timesteps:
                result = algo.train()
                print(_progress_line(result, agent, env), flush=True)
                agent, env = _counts(result)
                if algo.iteration % a.checkpoint_freq == 0:
                    save_checkpoint(algo, a, agent, env)
                    saved_at = algo.iteration
        except (KeyboardInterrupt, Terminated) as exc:
            path = save_checkpoint(algo, a, agent, env) if algo.iteration > saved_at else last_checkpoint(a.out)
            name = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(f"{name} at {agent} agent-steps; checkpoint {path} (continue with --resume)", file=sys.stderr)
            return 143 if isinstance(exc, Terminated) else 130
        except Exception:
            if algo.iteration > saved_at:  # keep what was learnt before the error
                path = save_checkpoint(algo, a, agent, env)
                print(f"error at {agent} agent-steps; saved {path}", file=sys.stderr)
            raise
        wall = time.perf_counter() - t0
        path = save_checkpoint(algo, a, agent, env) if algo.iteration > saved_at else last_checkpoint(a.out)
        write_json(
            os.path.join(a.out, "train_summary.json"),
            {
                "agent_steps": agent,
                "env_steps": env,
                "iterations": algo.iteration,
                "wall_clock_s": wall,
                "agent_steps_per_s": (agent - agent_start) / wall if wall > 0 else None,
                "env_steps_per_s": (env - env_start) / wall if wall > 0 else None,
                "checkpoint": os.path.basename(path) if path else None,
                "num_env_runners": a.num_env_runners,
                "num_envs_per_runner": a.num_envs_per_runner,
                "env_runners": runners,
            },
        )
        print(f"trained to {agent} agent-steps ({env} env-steps) in {wall:.0f} s; checkpoint {path}", flush=True)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        if algo is not None:
            algo.stop()
        ray.shutdown()


def parse_args(argv=None) -> Args:
    """The flags; with ``--resume``, a flag not given takes its value from the run's config.json."""
    args = Args(**vars(build_parser().parse_args(argv)))
    given = set(vars(build_parser(suppress_defaults=True).parse_args(argv)))
    saved = _read_config(args.out) if args.resume else {}
    if saved.get("trainer") == "rllib":
        keep = {
            k: saved[k] for k in Args.__dataclass_fields__ if k in saved and k not in given | {"resume", "force", "out"}
        }
        args = dataclasses.replace(args, **keep)
    # absolute: RLlib saves checkpoints through pyarrow, which refuses a relative path ("empty scheme")
    return dataclasses.replace(args, out=os.path.abspath(args.out)) if args.out else args


def _read_config(out: str) -> dict:
    try:
        with open(os.path.join(out, CONFIG_NAME), encoding="utf-8") as fh:
            config = json.load(fh)
    except (OSError, ValueError):
        return {}
    return config if isinstance(config, dict) else {}


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        check_args(args)
        check_out(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    missing = [m for m in ("ray", "torch") if importlib.util.find_spec(m) is None]
    if missing:
        print(f'error: RLlib training needs {", ".join(missing)}: pip install -e ".[rllib]"', file=sys.stderr)
        return 2
    return train(args)


if __name__ == "__main__":
    sys.exit(main())
