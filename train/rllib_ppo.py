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
deletes its checkpoints), and a second writer of the folder while a run writes it is refused.
``--address`` is checked before Ray starts, every wait bounded by ``--connect-timeout``. Evaluate
with ``python -m train.evaluate --model OUT --out DIR``. Checkpoints hold pickles: load only
checkpoints you trust. See docs/rllib.md.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time

import numpy as np

from vs_formation_env.io import FolderError, folder_lock, write_json

from . import cli
from .cli import Terminated, on_sigterm, task_of
from .policy import CONFIG_NAME, check_training_scenario, flag, refuse_changed_flags
from .rllib_run import (
    CHECKPOINTS,
    LAST_NAME,
    MODULE_ID,
    PROGRESS_NAME,
    RLLIB_MARKER,
    Args,
    check_address,
    exit_after,
    parse_address,
)

#: The env name registered with Ray Tune's registry.
ENV_NAME = "vs_formation_parallel"


#: Flags that may change on ``--resume``: how long, where, on how many runners and how often to save.
RESUMABLE = frozenset(
    {
        "total_timesteps",
        "num_env_runners",
        "num_envs_per_runner",
        "address",
        "connect_timeout",
        "checkpoint_freq",
        "out",
        "resume",
        "force",
        "torch_threads",
    }
)


def build_parser(suppress_defaults: bool = False) -> argparse.ArgumentParser:
    """One ``--flag`` per field of :class:`Args` (``suppress_defaults``: a parser whose namespace holds
    only the flags given); see ``train.cli.build_parser``."""
    return cli.build_parser(Args, "python -m train.rllib_ppo", __doc__, suppress_defaults)


#: The range of each of PPO's numbers, ``name: (low, high, low excluded)``.
PPO_RANGES = {
    "lr": (0.0, 1.0, True),
    "gamma": (0.0, 1.0, True),
    "gae_lambda": (0.0, 1.0, False),
    "clip_param": (0.0, 10.0, True),
    "entropy_coeff": (0.0, 10.0, False),
    "log_std_init": (-20.0, 2.0, False),
}


def check_args(a: Args) -> None:
    """Every flag in its range (a ValueError naming the flag and what is allowed), before Ray starts."""
    check_training_scenario(a.scenario)
    for name in ("total_timesteps", "num_envs_per_runner", "train_batch_size", "minibatch_size", "num_epochs"):
        _check_int(name, getattr(a, name), 1)
    for name in ("checkpoint_freq", "torch_threads"):
        _check_int(name, getattr(a, name), 1)
    _check_int("num_env_runners", a.num_env_runners, 0)
    _check_int("seed", a.seed, 0)
    cli.check_task_flags(a)
    if a.minibatch_size > a.train_batch_size:
        raise ValueError(
            f"--minibatch-size must be at most --train-batch-size ({a.train_batch_size}), got {a.minibatch_size}"
        )
    cli.check_ranges(a, PPO_RANGES)
    if not a.net_arch or any(not isinstance(n, int) or not 1 <= n <= 4096 for n in a.net_arch):
        raise ValueError(f"--net-arch must be one or more layer sizes in [1, 4096], got {a.net_arch!r}")
    parse_address(a.address)
    cli.check_ranges(a, {"connect_timeout": (0.0, 300.0, True)})
    cli.check_resume_or_force(a)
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
        saved = cli.read_saved_config(a.out)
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


def _start_ray(a: Args, address: str | None):
    """``ray.init``: a new local Ray (``address`` None), or the cluster at ``address`` (checked by
    ``rllib_run.check_address``), given ``--connect-timeout`` to connect before the run ends with one line."""
    import logging

    import ray

    if address is None:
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
        watchdog = exit_after(
            a.connect_timeout,
            f"error: --address {a.address}: {address} accepts connections but Ray did not connect within "
            f"{a.connect_timeout:g} s (--connect-timeout); is a Ray cluster's head there (`ray start --head`)?",
        )
        try:
            ray.init(address=address, logging_level=logging.WARNING)
        finally:
            watchdog.cancel()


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


def train(a: Args, address: str | None = None) -> int:
    """Train; :func:`main` checks the flags and ``--out`` first, and holds ``--out``'s lock for the run.

    :param address: what ``rllib_run.check_address`` made of ``--address`` (None: a local Ray)."""
    import torch

    torch.set_num_threads(a.torch_threads)
    start_ckpt = last_checkpoint(a.out) if a.resume else None
    done0 = _read_last(a.out) if start_ckpt else {}
    if int(done0.get("agent_steps", 0)) >= a.total_timesteps:
        print(f"{a.out} is trained to {done0['agent_steps']} agent-steps already: raise --total-timesteps to go on")
        return 0
    if address is None:
        # A local Ray binds to loopback only (read when ray is first imported): nothing of it is
        # reachable from other machines, and none of its traffic leaves this one.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray
    from ray.tune.registry import register_env

    from .rllib_policy import make_env

    _start_ray(a, address)
    algo = None
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        if a.force and os.path.isdir(_ckpt_root(a)):  # once Ray runs: a cluster that never answers deletes nothing
            shutil.rmtree(_ckpt_root(a))
        os.makedirs(a.out, exist_ok=True)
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
        args = cli.keep_saved_flags(args, given, saved)
    # absolute: RLlib saves checkpoints through pyarrow, which refuses a relative path ("empty scheme")
    return dataclasses.replace(args, out=os.path.abspath(args.out)) if args.out else args


def _read_config(out: str) -> dict:
    """The run's config.json, or {} (check_out says what is wrong with it)."""
    try:
        return cli.read_saved_config(out)
    except ValueError:
        return {}


def main(argv=None) -> int:
    """The CLI: the flags and ``--address`` checked (every wait on a cluster bounded by
    ``--connect-timeout``), then ``--out`` locked (``vs_formation_env.io.folder_lock``) for the whole
    run, so that a second writer of the folder (the same path, a symlink to it, a second
    ``--resume``) is refused, and checked under the lock; a mistake is one line and exit code 2."""
    args = parse_args(argv)
    with contextlib.ExitStack() as held:
        try:
            check_args(args)
            address = check_address(args.address, args.connect_timeout)
            held.enter_context(folder_lock(args.out))
            check_out(args)
        except (ValueError, FolderError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        missing = [m for m in ("ray", "torch") if importlib.util.find_spec(m) is None]
        if missing:
            print(f'error: RLlib training needs {", ".join(missing)}: pip install -e ".[rllib]"', file=sys.stderr)
            return 2
        return train(args, address)


if __name__ == "__main__":
    sys.exit(main())
