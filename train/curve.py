"""``python -m train.curve RUN_DIR [--out PNG]``: the learning curve of a training run.

Reads the periodic evaluations ``RUN_DIR/eval/step_*/results.json`` (and
``eval_final``) and plots the learned policy's mean F_obj integral and
completion rate on the validation seeds against C1's, over agent-steps.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import json
import os
import sys

import numpy as np

from vs_formation_env.io import atomic_path


def points(run: str) -> list[tuple[int, dict]]:
    out = []
    for path in glob.glob(os.path.join(run, "eval", "step_*", "results.json")):
        step = int(os.path.basename(os.path.dirname(path)).split("_")[1])
        with open(path, encoding="utf-8") as fh:
            out.append((step, json.load(fh)))
    return sorted(out, key=lambda p: p[0])


def mean_of(data: dict, policy: str, key: str) -> float:
    if policy == "model" and not any(r["policy"] == "model" for r in data["runs"]):
        policy = "ppo"  # the name of runs written before the protocol's naming
    vals = [float(r["metrics"][key]) for r in data["runs"] if r["policy"] == policy and r["metrics"][key] is not None]
    return float(np.mean(vals)) if vals else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.curve", description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a train.residual_ppo output folder")
    ap.add_argument("--out", help="PNG path (default RUN/learning_curve.png)")
    args = ap.parse_args(argv)
    if not os.path.isdir(args.run):
        print(f"error: run folder {args.run!r} does not exist", file=sys.stderr)
        return 2
    if args.out is not None and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        print(f"error: --out {args.out!r}: its folder does not exist", file=sys.stderr)
        return 2
    if importlib.util.find_spec("matplotlib") is None:
        print('error: the curve needs matplotlib: pip install -e ".[plot]"', file=sys.stderr)
        return 2
    pts = points(args.run)
    if not pts:
        print(
            f"error: no evaluations under {args.run}/eval: the run made none (train with --eval-freq N, "
            "in agent-steps, to evaluate on the validation seeds every N steps)",
            file=sys.stderr,
        )
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [0] + [s for s, _ in pts]
    first = pts[0][1]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    c1_f, c1_c = mean_of(first, "c1", "f_obj_integral"), mean_of(first, "c1", "completed")
    a1.plot(steps, [c1_f] + [mean_of(d, "model", "f_obj_integral") for _, d in pts], "o-", label="residual PPO")
    a1.axhline(c1_f, color="k", ls="--", label="C1 (the paper's controller)")
    a1.set_ylabel("mean F_obj integral")
    a1.legend()
    a2.plot(steps, [c1_c] + [mean_of(d, "model", "completed") for _, d in pts], "o-")
    a2.axhline(c1_c, color="k", ls="--")
    a2.set_ylabel("completed (fraction)")
    a2.set_xlabel("agent-steps")
    n = sum(1 for r in first["runs"] if r["policy"] == "c1")
    a1.set_title(f"{os.path.basename(os.path.normpath(args.run))}: {n} validation seeds per point")
    fig.tight_layout()
    out = args.out or os.path.join(args.run, "learning_curve.png")
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
