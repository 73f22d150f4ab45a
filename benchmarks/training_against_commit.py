"""Training throughput of the working tree against an earlier commit, in paired runs.

    python benchmarks/training_against_commit.py --rev f2f839b
    python benchmarks/training_against_commit.py --rev HEAD~2 --repeats 5 -- --scenario random_medium_train

Each run is a fresh ``python -m train.residual_ppo --total-timesteps STEPS --eval-freq 0
--checkpoint-freq STEPS`` process (no evaluation during training, one checkpoint) over the given
training arguments (default: the dynamic level over ``c1_escape`` with ``--observe-dynamics`` and
``--curriculum medium``), one of ours and one of the commit's in turn, ``--repeats`` times, the
order alternating;
the commit's ``vs_formation_env``, ``train`` and ``baselines`` are exported with ``git archive``
into a temporary folder and run from there, each side with a numba cache of its own (warmed by a
first, untimed run each). The rate is the run's own ``agent_steps_per_s`` (its
``train_summary.json``: training only, not the final evaluation); every pair gives a ratio, ours
over theirs (above 1: faster), and the median and range are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
DEFAULT_ARGS = [
    "--scenario", "random_dynamic_train", "--residual-base", "c1_escape",
    "--observe-dynamics", "--curriculum", "medium",
]  # fmt: skip


def export(rev: str, into: pathlib.Path) -> pathlib.Path:
    """The package, ``train`` and ``baselines`` of commit ``rev`` under ``into``."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "vs_formation_env", "train", "baselines"],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def one_run(tree: pathlib.Path, cache: pathlib.Path, out: pathlib.Path, steps: int, extra: list[str]) -> float:
    """Agent-steps per second of one training run of the code under ``tree``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    argv = [sys.executable, "-m", "train.residual_ppo", *extra, "--total-timesteps", str(steps)]
    argv += ["--eval-freq", "0", "--checkpoint-freq", str(steps), "--out", str(out)]
    subprocess.run(argv, check=True, cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return float(json.loads((out / "train_summary.json").read_text())["agent_steps_per_s"])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", required=True, help="the commit to compare the working tree with (any git revision)")
    ap.add_argument("--repeats", type=int, default=3, help="pairs of runs")
    ap.add_argument("--steps", type=int, default=200_000, help="agent-steps of each run")
    ap.add_argument("train_args", nargs="*", help="training arguments after --, instead of the default ones")
    args = ap.parse_args(argv)
    extra = args.train_args or DEFAULT_ARGS
    with tempfile.TemporaryDirectory(prefix="vfe-train-bench-") as tmp:
        tmp = pathlib.Path(tmp)
        (tmp / "theirs").mkdir()
        theirs_tree = export(args.rev, tmp / "theirs")
        sides = {"ours": (ROOT, tmp / "cache-ours"), "theirs": (theirs_tree, tmp / "cache-theirs")}
        for name, (tree, cache) in sides.items():  # warm-up: compile (or load) every kernel once
            one_run(tree, cache, tmp / f"warm-{name}", max(args.steps // 10, 4000), extra)
        rates: dict[str, list[float]] = {"ours": [], "theirs": []}
        for k in range(args.repeats):
            order = ("ours", "theirs") if k % 2 == 0 else ("theirs", "ours")
            for name in order:
                tree, cache = sides[name]
                rates[name].append(one_run(tree, cache, tmp / f"{name}-{k}", args.steps, extra))
        ratios = np.array(rates["ours"]) / np.array(rates["theirs"])
    print(
        f"training throughput, working tree against {args.rev} ({args.repeats} pairs, {args.steps} agent-steps a run)"
    )
    print(f"  ours {np.median(rates['ours']):,.0f} agent-steps/s, theirs {np.median(rates['theirs']):,.0f}")
    print(f"  ratio {np.median(ratios):.3f} (range {ratios.min():.3f}-{ratios.max():.3f})")


if __name__ == "__main__":
    main()
