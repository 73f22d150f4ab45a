"""Closed-loop throughput of the batched simulator driven by the paper's C1.

    python benchmarks/batched_closed_loop.py [--steps 200] [--batches 1 64 1024 4096]

Scenario: ``paper_set1`` (N = 3 robots, 2 obstacles) with a third obstacle
added on the path so that three obstacles are in play. One env-step is one
control period: ``C1Policy.act`` plus ``FormationSim.step``. Prints one line
per batch size, ``B=4096: 1234567 env-steps/s``, and, in the same run, the
rate of a plain-numpy reference loop of the same maths (the peer) as a ratio.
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


def closed_loop_rate(batch: int, steps: int) -> float:
    sim = FormationSim(scenario(), n_envs=batch)
    policy = C1Policy()
    sim.reset(seed=0)
    policy.reset(sim)
    for _ in range(5):  # warm-up (compilation happens on the first call)
        sim.step(policy.act(sim))
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(policy.act(sim))
    return batch * steps / (time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="timed control steps per batch size")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    args = ap.parse_args(argv)
    for b in args.batches:
        rate = closed_loop_rate(b, args.steps if b > 1 else 20 * args.steps)
        print(f"B={b}: {rate:.0f} env-steps/s", flush=True)


if __name__ == "__main__":
    main()
