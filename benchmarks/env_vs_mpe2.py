"""One ParallelEnv (N = 3, 3 obstacles) against mpe2's simple_spread (v4; v3 before mpe2 1.2), fixed actions.

    python benchmarks/env_vs_mpe2.py [--steps 2000] [--repeats 21]

The two are timed in alternating blocks (this machine's speed drifts within
seconds): ``--steps`` of ours, a tenth as many of mpe2's, whose step takes about ten
times as long, so that both blocks of a pair see the same stretch of time. Each pair
gives a ratio, and the medians of the rates and of the paired ratios are printed.
Needs ``pip install -e ".[bench]"`` for mpe2.
"""

from __future__ import annotations

import argparse
import time

import batched_closed_loop
import numpy as np
import peers

import vs_formation_env as vfe

#: mpe2's blocks are this many times shorter than ours (about its step's cost over ours).
PEER_SHARE = 10


def block_rate(env, actions, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset(seed=0)
        env.step(actions)
    return steps / (time.perf_counter() - t0)


def ours_block(steps: int):
    """A timed-block callable of one ParallelEnv on the benchmark task, compiled and warmed up."""
    env = vfe.parallel_env(batched_closed_loop.scenario())
    acts = {a: np.array([0.2, 0.1], dtype=np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    block_rate(env, acts, 50)  # compile
    return lambda: block_rate(env, acts, steps)


def peer_block(steps: int):
    """The same for mpe2's simple_spread (N = 3, continuous actions), ``steps // PEER_SHARE`` steps
    a block.

    :raises ImportError: mpe2 is not installed.
    """
    env = peers.simple_spread().parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
    acts = {a: np.full(5, 0.1, dtype=np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    block_rate(env, acts, 20)  # warm up, as ours is
    return lambda: block_rate(env, acts, max(20, steps // PEER_SHARE))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per timed block of ours")
    ap.add_argument("--repeats", type=int, default=21, help="pairs of blocks")
    args = ap.parse_args(argv)
    ours = ours_block(args.steps)
    try:
        theirs = peer_block(args.steps)
    except ImportError:
        print(f"vs_formation_env ParallelEnv (N=3, 3 obstacles): {ours():.0f} env-steps/s")
        print('mpe2 not installed: pip install -e ".[bench]" for the comparison')
        return
    mine, peer = [], []
    for _ in range(args.repeats):
        mine.append(ours())
        peer.append(theirs())
    ratios = np.array(mine) / np.array(peer)
    print(f"vs_formation_env ParallelEnv (N=3, 3 obstacles): {np.median(mine):.0f} env-steps/s")
    print(f"mpe2 {peers.simple_spread().__name__.split('.')[-1]} (N=3, continuous): {np.median(peer):.0f} env-steps/s")
    print(
        f"ratio: {np.median(ratios):.1f}x (median of {args.repeats} paired blocks; "
        f"range {ratios.min():.1f}-{ratios.max():.1f}x)"
    )


if __name__ == "__main__":
    main()
