"""Closed-loop throughput of the batched simulator driven by the paper's C1.

    python benchmarks/batched_closed_loop.py [--steps 200] [--batches 1 64 1024 4096]

Scenario: ``paper_set1`` (N = 3 robots, 2 obstacles) with a third obstacle
added on the path so that three obstacles are in play. One env-step is one
control period: ``C1Policy.act`` plus ``FormationSim.step``. Prints one line
per batch size, ``B=4096: 1234567 env-steps/s``, the median of ``--repeats``
timings (this machine's timings vary between repetitions).

Peer, in the same run: VMAS ``navigation`` (3 agents, CPU, zero actions), the
batched multi-robot simulator of PEERS.md (``pip install -e ".[bench]"``;
skipped with a note if it is missing). Its task differs (it simulates lidar
and forces, we a kinematic formation and a controller): the ratio is a scale,
not a like-for-like contest.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vs_formation_env.config import Obstacle
from vs_formation_env.controllers import C1Policy
from vs_formation_env.scenarios import paper_set1
from vs_formation_env.sim import FormationSim


def scenario():
    sc = paper_set1()
    return sc.replace(name="bench", obstacles=sc.obstacles + (Obstacle(0.5, -0.3, 0.2, 0.3),))


def closed_loop_rate(batch: int, steps: int, repeats: int = 3) -> float:
    sim = FormationSim(scenario(), n_envs=batch)
    policy = C1Policy()
    sim.reset(seed=0)
    policy.reset(sim)
    for _ in range(5):  # warm-up (compilation happens on the first call)
        sim.step(policy.act(sim))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step(policy.act(sim))
        rates.append(batch * steps / (time.perf_counter() - t0))
    return float(np.median(rates))


def vmas_rate(batch: int, steps: int, repeats: int = 3) -> float | None:
    try:
        import torch
        import vmas
    except ImportError:
        return None
    torch.set_num_threads(2)
    env = vmas.make_env("navigation", num_envs=batch, device="cpu", continuous_actions=True, n_agents=3, seed=0)
    env.reset()
    actions = [torch.zeros(batch, 2) for _ in range(3)]
    for _ in range(3):
        env.step(actions)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        rates.append(batch * steps / (time.perf_counter() - t0))
    return float(np.median(rates))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="timed control steps per batch size")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--repeats", type=int, default=3, help="timings per batch size (the median is shown)")
    ap.add_argument("--no-peer", action="store_true", help="skip the VMAS comparison")
    args = ap.parse_args(argv)
    for b in args.batches:
        rate = closed_loop_rate(b, args.steps if b > 1 else 20 * args.steps, args.repeats)
        print(f"B={b}: {rate:.0f} env-steps/s", flush=True)
        if args.no_peer:
            continue
        peer = vmas_rate(b, max(10, args.steps // 10) if b > 1 else args.steps, args.repeats)
        if peer is None:
            print("  (VMAS not installed: pip install -e \".[bench]\" for the peer)", flush=True)
        else:
            print(f"  VMAS navigation B={b}: {peer:.0f} env-steps/s; ratio {rate / peer:.1f}x", flush=True)


if __name__ == "__main__":
    main()
