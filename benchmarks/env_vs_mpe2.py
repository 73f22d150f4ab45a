"""One ParallelEnv (N = 3, 3 obstacles) against mpe2's simple_spread_v3, stepping with fixed actions.

    python benchmarks/env_vs_mpe2.py [--steps 3000] [--repeats 3]

Prints both rates (env-steps/s, medians of ``--repeats``) and the ratio, all
from the same run. Needs ``pip install -e ".[bench]"`` for mpe2.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import vs_formation_env as vfe
from vs_formation_env.config import Obstacle


def rate(env, actions, steps: int, repeats: int) -> float:
    out = []
    env.reset(seed=0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            if not env.agents:
                env.reset(seed=0)
            env.step(actions)
        out.append(steps / (time.perf_counter() - t0))
    return float(np.median(out))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    sc = vfe.get_scenario("paper_set1")
    sc = sc.replace(obstacles=sc.obstacles + (Obstacle(0.5, -0.3, 0.2, 0.3),))
    ours = vfe.parallel_env(sc)
    acts = {a: np.array([0.2, 0.1], dtype=np.float32) for a in ours.possible_agents}
    rate(ours, acts, 50, 1)  # compile
    r_ours = rate(ours, acts, args.steps, args.repeats)
    print(f"vs_formation_env ParallelEnv (N=3, 3 obstacles): {r_ours:.0f} env-steps/s", flush=True)
    try:
        from mpe2 import simple_spread_v3
    except ImportError:
        print('mpe2 not installed: pip install -e ".[bench]" for the comparison')
        return
    peer = simple_spread_v3.parallel_env(N=3, continuous_actions=True, max_cycles=10 ** 9)
    pacts = {a: np.full(5, 0.1, dtype=np.float32) for a in peer.possible_agents}
    r_peer = rate(peer, pacts, args.steps, args.repeats)
    print(f"mpe2 simple_spread_v3 (N=3, continuous): {r_peer:.0f} env-steps/s", flush=True)
    print(f"ratio: {r_ours / r_peer:.1f}x")


if __name__ == "__main__":
    main()
