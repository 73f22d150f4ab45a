"""RLlib PPO sampling + training throughput on 1 and 2 env runners, with SB3's train.residual_ppo as the peer.

    python benchmarks/rllib_scaling.py [--scenario random_medium_train] [--iterations 3] [--repeats 2]
        [--runners 1 2] [--envs-per-runner 1] [--sb3-python .venv/bin/python]

Every block is one fresh process that builds one trainer, runs one warm-up iteration (Ray's start,
compilation and first allocations are not timed), then times ``--iterations`` full PPO iterations:
sampling plus the update plus the weight sync. Both sides train the same task (residual mode;
``--residual-scale``, ``--decision-period``, ``--include-c1-action``, ``--shield-clearance``,
by default the trainers' shared defaults) with the same PPO settings: 6144 agent-steps per iteration (RLlib's
train batch; SB3's 32 formations x 3 robots x 64 steps), 5 epochs of 1024-step minibatches,
128x128 nets, one torch thread per process. RLlib steps one formation per env runner (times
``--envs-per-runner``), each runner its own process; SB3 steps its 32 formations as one batch in
one process. The blocks alternate (RLlib on each runner count, then SB3, in a rotating order) over
``--repeats`` rounds, because this machine's speed drifts; the table gives the median rates and
the median of each round's ratio to SB3.

RLlib needs ``pip install -e ".[rllib]"``; SB3 needs ``.[train]``. The two need not share a venv:
``--sb3-python`` runs the SB3 blocks with another interpreter (the main venv's).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: PPO settings shared by both sides (train.rllib_ppo's and train.residual_ppo's defaults agree on them)
BATCH, MINIBATCH, EPOCHS, NET = 6144, 1024, 5, [128, 128]


#: The task flags both sides train with (task flags of both trainers: train/cli.py declares them).
TASK_FLAGS = ("residual_scale", "decision_period", "include_c1_action", "shield_clearance")


def task(args) -> dict:
    """The values of the task flags both sides train with."""
    return {name: getattr(args, name) for name in TASK_FLAGS}


def rllib_block(scenario: str, runners: int, envs: int, iterations: int, task: dict) -> dict:
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # a local Ray on loopback only
    import logging

    import ray
    import torch
    from ray.tune.registry import register_env

    from train.rllib_policy import make_env
    from train.rllib_ppo import ENV_NAME, Args, build_config

    torch.set_num_threads(1)
    a = Args(
        scenario=scenario,
        num_env_runners=runners,
        num_envs_per_runner=envs,
        **task,
        train_batch_size=BATCH,
        minibatch_size=MINIBATCH,
        num_epochs=EPOCHS,
        net_arch=NET,
    )
    ray.init(
        address="local",
        num_cpus=max(os.cpu_count() or 1, runners),
        include_dashboard=False,
        logging_level=logging.ERROR,
    )
    try:
        register_env(ENV_NAME, make_env)
        algo = build_config(a, 0).build_algo()
        algo.train()  # warm-up
        env0 = algo.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime"))
        t0 = time.perf_counter()
        for _ in range(iterations):
            result = algo.train()
        wall = time.perf_counter() - t0
        env1 = result["env_runners"]["num_env_steps_sampled_lifetime"]
        agents = result["env_runners"]["num_agent_steps_sampled_lifetime"]
        algo.stop()
    finally:
        ray.shutdown()
    n_robots = sum(agents.values()) / env1
    return {"env_steps_per_s": (env1 - env0) / wall, "agent_steps_per_s": (env1 - env0) * n_robots / wall}


def sb3_block(scenario: str, iterations: int, task: dict) -> dict:
    import tempfile

    import torch

    from train.residual_ppo import Args, make_venv, new_model

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="bench_sb3_") as tmp:
        a = Args(
            scenario=scenario,
            n_envs=32,
            n_steps=BATCH // 96,
            batch_size=MINIBATCH,
            n_epochs=EPOCHS,
            net_arch=NET,
            action_mode="residual",
            eval_freq=0,
            **task,
            out=tmp,  # TensorBoard's folder; switched off below
        )
        venv = make_venv(a)
        model = new_model(a, venv)
        model.tensorboard_log = None  # no TensorBoard: not part of what is timed
        rollout = a.n_steps * venv.num_envs
        model.learn(rollout)  # warm-up
        t0 = time.perf_counter()
        model.learn(iterations * rollout, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
    n_robots = venv.num_envs // a.n_envs
    return {"env_steps_per_s": iterations * rollout / n_robots / wall, "agent_steps_per_s": iterations * rollout / wall}


def run_block(python: str, kind: str, args, runners: int = 0) -> dict:
    cmd = [python, os.path.abspath(__file__), "--block", kind, "--scenario", args.scenario]
    from train.cli import task_argv

    cmd += ["--iterations", str(args.iterations), *task_argv(task(args))]
    cmd += ["--block-runners", str(runners), "--envs-per-runner", str(args.envs_per_runner)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"block {kind} {runners} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    return json.loads(lines[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--scenario", default="random_medium_train", help="training scenario of both sides")
    ap.add_argument("--iterations", type=int, default=3, help="timed PPO iterations per block (after one warm-up)")
    ap.add_argument("--repeats", type=int, default=2, help="rounds of alternating blocks")
    ap.add_argument("--runners", type=int, nargs="+", default=[1, 2], help="RLlib env-runner counts to measure")
    ap.add_argument("--envs-per-runner", type=int, default=1, help="RLlib formations per env runner")
    from train.cli import add_task_flags

    add_task_flags(ap, TASK_FLAGS)  # as both trainers have them: the training recipe's defaults
    ap.add_argument("--sb3-python", default=sys.executable, help="interpreter with .[train] for the SB3 blocks")
    ap.add_argument("--no-sb3", action="store_true", help="leave out the SB3 peer")
    ap.add_argument("--block", choices=["rllib", "sb3"], help=argparse.SUPPRESS)
    ap.add_argument("--block-runners", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.block == "rllib":
        res = rllib_block(args.scenario, args.block_runners, args.envs_per_runner, args.iterations, task(args))
        print(json.dumps(res))
        return 0
    if args.block == "sb3":
        print(json.dumps(sb3_block(args.scenario, args.iterations, task(args))))
        return 0
    if args.iterations < 1 or args.repeats < 1 or any(r < 0 for r in args.runners) or args.envs_per_runner < 1:
        ap.error("--iterations, --repeats and --envs-per-runner must be >= 1, --runners >= 0")
    configs = [("rllib", r) for r in args.runners] + ([] if args.no_sb3 else [("sb3", 0)])
    rates: dict[tuple, list[dict]] = {c: [] for c in configs}
    t_start = time.perf_counter()
    for rep in range(args.repeats):
        order = configs[rep % len(configs) :] + configs[: rep % len(configs)]  # rotate: no side always first
        for kind, runners in order:
            python = args.sb3_python if kind == "sb3" else sys.executable
            res = run_block(python, kind, args, runners)
            rates[(kind, runners)].append(res)
            name = f"RLlib, {runners} env runner(s)" if kind == "rllib" else "SB3 train.residual_ppo"
            print(f"round {rep + 1}: {name}: {res['env_steps_per_s']:.0f} env-steps/s", file=sys.stderr, flush=True)
    cores = os.cpu_count()
    print(
        f"\n{args.scenario}, residual {task(args)}, {BATCH} agent-steps per iteration, "
        f"{args.iterations} timed iterations per block, {args.repeats} rounds, {cores} cores "
        f"({time.perf_counter() - t_start:.0f} s)\n"
    )
    print("| trainer | env-steps/s (median) | range | agent-steps/s (median) | ratio to SB3 (median of rounds) |")
    print("|---|---|---|---|---|")
    sb3 = None if args.no_sb3 else np.array([r["env_steps_per_s"] for r in rates[("sb3", 0)]])
    for kind, runners in configs:
        env = np.array([r["env_steps_per_s"] for r in rates[(kind, runners)]])
        agent = np.array([r["agent_steps_per_s"] for r in rates[(kind, runners)]])
        if kind == "rllib":
            name = f"RLlib PPO, {runners} env runner(s) x {args.envs_per_runner} env(s)"
        else:
            name = "SB3 PPO (train.residual_ppo), 32 formations in one process"
        ratio = "-" if sb3 is None else f"{np.median(env / sb3):.3f}"
        print(f"| {name} | {np.median(env):.0f} | {env.min():.0f}-{env.max():.0f} | {np.median(agent):.0f} | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
