"""``python -m vs_formation_env``: run a scripted controller on a scenario and print its metrics.

python -m vs_formation_env                          # C1 on paper_set1
python -m vs_formation_env --scenario paper_set2 --policy c2 --law P1
python -m vs_formation_env --scenario paper_set2 --gif docs/env.gif --every 40   # and an animation
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from . import FormationSim, get_scenario, rollout
from .config import PATH_LAWS, law_choice
from .policies import POLICIES


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vs_formation_env", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper_set1", help="scenario name or .toml file (default paper_set1)")
    ap.add_argument("--policy", default="c1", choices=tuple(POLICIES), help="scripted policy (default c1)")
    ap.add_argument("--law", type=law_choice, choices=PATH_LAWS, help="override the scenario's path-parameter law")
    ap.add_argument("--seed", type=int, default=0, help="seed of the start noise (default 0)")
    ap.add_argument("--gif", metavar="PATH", help="also write the episode as an animation (.gif or .mp4)")
    ap.add_argument("--every", type=int, default=20, help="with --gif: a frame every EVERY control steps (default 20)")
    args = ap.parse_args(argv)
    try:
        sc = get_scenario(args.scenario, **({"path_law": args.law} if args.law else {}))
        if args.seed < 0:
            raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
        if args.gif is not None:
            _check_animation(args.gif, args.every)
        elif args.every != ap.get_default("every"):
            raise ValueError("--every sets the frame stride of --gif; give --gif PATH too")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    policy = POLICIES[args.policy]()
    t0 = time.perf_counter()
    (metrics,), _ = rollout(FormationSim(sc), policy, seed=args.seed)
    wall = time.perf_counter() - t0
    print(
        f"{args.policy} on {sc.name} (law {sc.path_law}, {sc.n_robots} robots, "
        f"{len(sc.obstacles)} obstacles, dt = {sc.dt} s): {wall:.1f} s wall-clock"
    )
    for key, value in metrics.items():
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<22} {shown}")
    if args.gif is not None:
        from .env import parallel_env
        from .policies import scripted_policy
        from .render import record_episode

        env = parallel_env(sc, render_mode="rgb_array", terminate_on_collision=False)
        n = record_episode(env, scripted_policy(args.policy, env), args.gif, seed=args.seed, every=args.every)
        print(f"wrote {args.gif} ({n} frames, one every {args.every * sc.dt:g} s of the episode)")
    return 0


def _check_animation(path: str, every: int) -> None:
    """Before anything runs: the extension, the frame stride and the plot extra."""
    if not path.lower().endswith((".gif", ".mp4")):
        raise ValueError(f"--gif must end in .gif or .mp4, got {path!r}")
    if every < 1:
        raise ValueError(f"--every must be a positive integer, got {every}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder) or not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"--gif {path!r}: its folder {folder!r} does not exist or is not writable")
    for module in ("matplotlib", "imageio"):
        try:
            __import__(module)
        except ImportError:
            raise ValueError(f'--gif needs {module}: pip install -e ".[plot]"') from None


if __name__ == "__main__":
    sys.exit(main())
