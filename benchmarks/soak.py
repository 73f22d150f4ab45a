"""Soak: millions of robot-steps of random and scripted actions over random configs, checking invariants.

    python benchmarks/soak.py [--robot-steps 10000000] [--batch 256]

Configs: N from 1 to 8, 0 to 20 obstacles of random sizes, random line/arc
paths and formations, every path law (normalised), both collision models.
Actions: uniform random far beyond the limits, or C1's, in alternating segments.
Envs are reset as their episodes end (collisions do not end them here).
Checked at every step: observations finite and inside their Box, rewards
finite, s never decreasing, Gamma finite. Reports the resident memory after
warm-up and at the end; exit code 1 if an invariant breaks.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time

import numpy as np

import vs_formation_env as vfe
from vs_formation_env.task import EnvOptions, FormationCore


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def sampler(n_robots: int):
    def draw(rng: np.random.Generator) -> vfe.Scenario:
        moves = [
            ("line", float(rng.uniform(0.5, 2.0)))
            if rng.random() < 0.5
            else ("arc", float(rng.uniform(0.8, 3.0)), float(rng.choice([-1, 1]) * rng.uniform(20, 150)))
            for _ in range(int(rng.integers(1, 5)))
        ]
        obstacles = []
        for _ in range(int(rng.integers(0, 21))):
            r = float(rng.uniform(0.05, 0.6))
            x, y = float(rng.uniform(-4, 4)), float(rng.uniform(-4, 4))
            obstacles.append((x, y, r, r + float(rng.uniform(0.02, 0.5))))
        return vfe.Scenario(
            name="soak",
            path={
                "kind": "piecewise",
                "start": [0, 0],
                "heading": float(rng.uniform(-3, 3)),
                "moves": moves,
                "speed": float(rng.uniform(0.1, 0.6)),
            },
            offsets=rng.uniform(-1.5, 1.5, (n_robots, 2)).tolist(),
            obstacles=obstacles,
            path_law=str(rng.choice(["time", "P1", "P2"])),
            k=float(rng.uniform(0.1, 20)),
            collision_model=str(rng.choice(["paper", "body"])),
            init_pos_noise=float(rng.uniform(0, 0.3)),
            dt=0.05,
            time_limit=20.0,
        )

    return draw


def soak_batch(n_robots: int, batch: int, steps: int, rng: np.random.Generator) -> int:
    core = FormationCore(sampler(n_robots), batch, EnvOptions(terminate_on_collision=False))
    rec = core.reset(seed=int(rng.integers(2**31)))
    lo, hi = core.layout.bounds(0.7, 3.0)
    s_prev = rec.s.copy()
    for k in range(steps):
        if (k // 50) % 2 == 0:
            actions = rng.uniform(-20, 20, (batch, n_robots, 2))
        else:
            actions = core.base
        rec = core.step(core.to_physical(actions))
        obs, rew = core.observations(), core.rewards(rec)
        term, trunc = core.clock.update(rec)
        bad = []
        if not np.isfinite(obs).all() or (obs < lo).any() or (obs > hi).any():
            bad.append("observation outside its Box or not finite")
        if not np.isfinite(rew).all():
            bad.append("non-finite reward")
        if (rec.s < s_prev - 1e-12).any():
            bad.append("s decreased")
        if not np.isfinite(rec.gamma).all():
            bad.append("non-finite Gamma")
        if bad:
            raise AssertionError(f"N={n_robots}, step {k}: " + "; ".join(bad))
        done = np.flatnonzero(term | trunc)
        s_prev = rec.s.copy()
        if done.size:
            rec = core.reset(env_ids=done)
            s_prev[done] = rec.s[done]
    return steps * batch * n_robots


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--robot-steps", type=int, default=10_000_000, help="at least this many, in whole rounds (default 10 M)"
    )
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    soak_batch(3, 8, 20, rng)  # warm-up: compile every kernel
    start_mb = rss_mb()
    print(f"resident memory after warm-up: {start_mb:.1f} MiB", flush=True)
    done, t0, rounds = 0, time.perf_counter(), 0
    try:
        while done < args.robot_steps:
            n = int(rng.integers(1, 9))
            done += soak_batch(n, args.batch, 400, rng)
            rounds += 1
            if rounds == 1:
                steady_mb = rss_mb()  # after the first full-size batch has allocated its arrays
            if rounds % 10 == 0:
                print(f"  {done / 1e6:.1f} M robot-steps, {rss_mb():.1f} MiB", flush=True)
    except AssertionError as exc:
        print(f"INVARIANT BROKEN: {exc}", file=sys.stderr)
        return 1
    end_mb = rss_mb()
    print(f"{done} robot-steps in {time.perf_counter() - t0:.0f} s, every invariant held")
    print(
        f"resident memory: {start_mb:.1f} MiB after warm-up, {steady_mb:.1f} MiB after the first "
        f"round, {end_mb:.1f} MiB at the end ({end_mb - steady_mb:+.1f} MiB since the first round)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
