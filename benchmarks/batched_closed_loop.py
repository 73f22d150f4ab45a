"""Closed-loop throughput of the batched simulator driven by the paper's C1.

    python benchmarks/batched_closed_loop.py [--steps 200] [--batches 1 64 1024 4096]
    python benchmarks/batched_closed_loop.py --features --batches 4096 --repeats 7

Scenario: ``paper_set1`` (N = 3 robots, 2 obstacles) with a third obstacle
added on the path so that three obstacles are in play. One env-step is one
control period: ``C1Policy.act`` plus ``FormationSim.step``. Prints one line
per batch size, ``B=4096: 1234567 env-steps/s``, the median of ``--repeats``
blocks, alternated with the peer's (this machine's speed drifts within seconds).

Peer, in the same run: VMAS ``navigation`` (3 agents, CPU, zero actions), the
nearest batched multi-robot simulator (``pip install -e ".[bench]"``;
skipped with a note if it is missing). Its task differs (it simulates lidar
and forces, we a kinematic formation and a controller): the ratio is a scale,
not a like-for-like contest. ``benchmarks/run.py`` also pairs the loop with JaxMARL's MPE
``simple_spread`` (:class:`JaxMarlLoop`: ``jax.jit`` over ``lax.scan``, the way JAX environments
are meant to run) when jaxmarl is installed.

``--features``: the same loop with every option beyond the paper on (every obstacle swinging,
sensing range and noise that C1 senses too, a delay of 2 control periods, multiplicative and
additive actuation noise, a scheduled failure), against the paper's world as the peer, in
paired blocks: the ratio is what the options cost.
"""

from __future__ import annotations

import argparse
import os
import time

# Blocks of ours and of the peer alternate; OpenMP threads that spin-wait after their work
# (torch's, and numba's omp layer) would steal the cores from the other side. Passive waiting,
# set before either library loads, treats both the same.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np

from vs_formation_env.config import Obstacle
from vs_formation_env.controllers import C1Policy
from vs_formation_env.scenarios import paper_set1
from vs_formation_env.sim import FormationSim


def scenario(features: bool = False):
    """The benchmark task; with ``features``, every option beyond the paper on."""
    sc = paper_set1()
    sc = sc.replace(name="bench", obstacles=sc.obstacles + (Obstacle(0.5, -0.3, 0.2, 0.3),))
    if not features:
        return sc
    swing = tuple(
        Obstacle(o.x, o.y, o.r, o.R, vx=0.01, ax=0.3, ay=0.2, period=8.0, phase=0.5 * n)
        for n, o in enumerate(sc.obstacles)
    )
    return sc.replace(
        obstacles=swing,
        sensing_range=2.0,
        sensing_noise=0.02,
        c1_sensing="sensed",
        actuation_delay=2,
        actuation_noise_mul=0.05,
        actuation_noise_add=0.01,
        failures=((2, 1e5),),  # checked at every step, never reached
    )


class ClosedLoop:
    """Simulator + C1 at batch size B, timed in blocks."""

    def __init__(self, batch: int, features: bool = False):
        self.batch = batch
        self.sim = FormationSim(scenario(features), n_envs=batch)
        self.policy = C1Policy()
        self.sim.reset(seed=0)
        self.policy.reset(self.sim)
        self.block(5)  # warm-up (compilation happens on the first call)

    def block(self, steps: int) -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            self.sim.step(self.policy.act(self.sim))
        return self.batch * steps / (time.perf_counter() - t0)


class VmasLoop:
    """VMAS navigation with 3 agents at batch size B, zero actions."""

    def __init__(self, batch: int):
        import torch
        import vmas

        torch.set_num_threads(2)
        self.batch = batch
        self.env = vmas.make_env(
            "navigation", num_envs=batch, device="cpu", continuous_actions=True, n_agents=3, seed=0
        )
        self.env.reset()
        self.actions = [torch.zeros(batch, 2) for _ in range(3)]
        self.block(3)

    def block(self, steps: int) -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            self.env.step(self.actions)
        return self.batch * steps / (time.perf_counter() - t0)


class JaxMarlLoop:
    """JaxMARL's MPE ``simple_spread`` (3 agents, CPU) at batch size B: ``env.step`` vmapped over the
    batch and scanned over a block's steps inside one ``jax.jit`` (the way JaxMARL is meant to run),
    zero actions (no-op). A block's steps are one compiled call; its compilation is the warm-up."""

    def __init__(self, batch: int):
        import jax
        import jax.numpy as jnp
        from jaxmarl import make

        self.batch, self.jax = batch, jax
        env = make("MPE_simple_spread_v3")
        keys = jax.random.split(jax.random.PRNGKey(0), batch)
        _, self.state = jax.vmap(env.reset)(keys)
        actions = {a: jnp.zeros((batch,), dtype=jnp.int32) for a in env.agents}
        step = jax.vmap(env.step)

        def run(state, key, steps):
            def body(carry, _):
                state, key = carry
                key, sub = jax.random.split(key)
                _, state, reward, _, _ = step(jax.random.split(sub, batch), state, actions)
                return (state, key), reward[env.agents[0]].sum()

            (state, key), _ = jax.lax.scan(body, (state, key), None, length=steps)
            return state, key

        self.run = jax.jit(run, static_argnums=2)
        self.key = jax.random.PRNGKey(1)
        self.compiled: set[int] = set()

    def block(self, steps: int) -> float:
        if steps not in self.compiled:  # each block length is its own compiled program
            self.jax.block_until_ready(self.run(self.state, self.key, steps))
            self.compiled.add(steps)
        t0 = time.perf_counter()
        self.state, self.key = self.jax.block_until_ready(self.run(self.state, self.key, steps))
        return self.batch * steps / (time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100, help="timed control steps per block")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--repeats", type=int, default=5, help="blocks per batch size (medians are shown)")
    ap.add_argument("--no-peer", action="store_true", help="skip the VMAS comparison")
    ap.add_argument(
        "--features", action="store_true", help="every option beyond the paper on, against the paper's world"
    )
    args = ap.parse_args(argv)
    if args.features:
        features(args)
        return
    try:
        import vmas  # noqa: F401

        have_peer = not args.no_peer
    except ImportError:
        have_peer = False
        if not args.no_peer:
            print('(VMAS not installed: pip install -e ".[bench]" for the peer)')
    for b in args.batches:
        ours = ClosedLoop(b)
        steps = args.steps if b > 1 else 20 * args.steps
        peer = VmasLoop(b) if have_peer else None
        mine, theirs = [], []
        for _ in range(args.repeats):  # alternate blocks: the machine's speed drifts within seconds
            mine.append(ours.block(steps))
            if peer is not None:
                theirs.append(peer.block(max(5, steps // 10)))
        print(f"B={b}: {np.median(mine):.0f} env-steps/s", flush=True)
        if peer is not None:
            ratios = np.array(mine) / np.array(theirs)
            print(
                f"  VMAS navigation B={b}: {np.median(theirs):.0f} env-steps/s; "
                f"ratio {np.median(ratios):.1f}x (paired blocks, range {ratios.min():.1f}-{ratios.max():.1f}x)",
                flush=True,
            )


def features(args) -> None:
    """Every option beyond the paper on, against the paper's world, in alternating blocks."""
    for b in args.batches:
        steps = args.steps if b > 1 else 20 * args.steps
        plain, full = ClosedLoop(b), ClosedLoop(b, features=True)
        ours, peer = [], []
        for _ in range(args.repeats):
            peer.append(plain.block(steps))
            ours.append(full.block(steps))
        ratios = np.array(ours) / np.array(peer)
        print(
            f"B={b}: every feature on {np.median(ours):.0f} env-steps/s, the paper's world "
            f"{np.median(peer):.0f}; ratio {np.median(ratios):.2f}x "
            f"(paired blocks, range {ratios.min():.2f}-{ratios.max():.2f}x)",
            flush=True,
        )


if __name__ == "__main__":
    main()
