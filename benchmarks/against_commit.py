"""The working tree against an earlier commit, in paired blocks: is a change as fast as the code before it?

    python benchmarks/against_commit.py --rev 07ed137                 # the single env and B = 4096
    python benchmarks/against_commit.py --rev HEAD~3 --workloads batch --batch 1024 --repeats 31

Each side runs in a worker process of its own that imports the package from its own source tree
(the commit's is exported with ``git archive`` into a temporary folder; each side has a numba cache
of its own there).
The workers take turns: one timed block of ours, one of theirs, ``--repeats`` times, after a
warm-up block each (compilation). Every pair gives a ratio (ours over theirs, rates in steps per
second, so above 1 is faster); the median and the range of the ratios are printed. The machine's
speed drifts within seconds, and both sides of a pair see about the same drift.

Workloads (each uses only names both versions have):

* ``single``: one ``FormationParallelEnv`` on ``paper_set1`` stepped with fixed actions (dicts in,
  dicts out, reset at the episode's end): the one-env step;
* ``batch``: ``FormationSim`` + ``C1Policy`` on ``--batch`` copies of ``paper_set1``: the batched
  closed loop;
* ``reset``: one env at a time of a ``FormationSim`` over 64 random medium fields
  (``random_field_sampler``) reset afresh, as a vector env resets the envs whose episode ended
  (rate in resets per second).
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

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent

# The worker: reads "NAME STEPS" lines, answers with the rate of one block of that workload.
WORKER = r"""
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import vs_formation_env as vfe
from vs_formation_env.controllers import C1Policy
from vs_formation_env.scenarios import paper_set1
from vs_formation_env.sim import FormationSim

assert os.path.dirname(os.path.dirname(vfe.__file__)) == sys.argv[1], vfe.__file__
batch = int(sys.argv[2])
env = vfe.FormationParallelEnv("paper_set1")
env.reset(seed=0)
act = {a: np.array([0.15, 0.05], dtype=np.float32) for a in env.possible_agents}
sim = FormationSim(paper_set1(), n_envs=batch)
sim.reset(seed=0)
c1 = C1Policy()
c1.reset(sim)

def single(steps):
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        env.step(act)
    return steps / (time.perf_counter() - t0)

def closed_loop(steps):
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(c1.act(sim))
    return steps * batch / (time.perf_counter() - t0)

fields = FormationSim(vfe.random_field_sampler("medium"), n_envs=64)
fields.reset(seed=0)

def partial_reset(steps):
    t0 = time.perf_counter()
    for k in range(steps):
        fields.reset(env_ids=[k % 64])
    return steps / (time.perf_counter() - t0)

blocks = {"single": single, "batch": closed_loop, "reset": partial_reset}
for line in sys.stdin:
    name, steps = line.split()
    print(json.dumps(blocks[name](int(steps))), flush=True)
"""

#: Timed steps per block of each workload (about half a second each on a 2-core machine).
STEPS = {"single": 8000, "batch": 120, "reset": 1000}


def export(rev: str, into: pathlib.Path) -> pathlib.Path:
    """The package of commit ``rev`` (as ``git archive`` gives it) under ``into``."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "vs_formation_env"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


class Worker:
    """One side: a process running :data:`WORKER` on the package found under ``tree``."""

    def __init__(self, tree: pathlib.Path, batch: int, cache: pathlib.Path):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", WORKER, str(tree), str(batch)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )

    def block(self, name: str, steps: int) -> float:
        self.proc.stdin.write(f"{name} {steps}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker for {name!r} died (exit code {self.proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def compare(ours: Worker, theirs: Worker, name: str, steps: int, repeats: int) -> dict:
    """Alternate ``repeats`` blocks of each side after a warm-up block each; the paired ratios."""
    ours.block(name, steps // 4)
    theirs.block(name, steps // 4)
    mine, other = [], []
    for k in range(repeats):
        first, second = (ours, theirs) if k % 2 == 0 else (theirs, ours)  # who goes first alternates
        a, b = first.block(name, steps), second.block(name, steps)
        mine.append(a if first is ours else b)
        other.append(b if first is ours else a)
    ratios = np.array(mine) / np.array(other)
    return {
        "workload": name,
        "ours_per_s": float(np.median(mine)),
        "theirs_per_s": float(np.median(other)),
        "ratio_median": float(np.median(ratios)),
        "ratio_range": [float(ratios.min()), float(ratios.max())],
        "pairs": repeats,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", required=True, help="the commit to compare the working tree with (any git revision)")
    ap.add_argument("--workloads", nargs="+", choices=sorted(STEPS), default=sorted(STEPS, reverse=True))
    ap.add_argument("--batch", type=int, default=4096, help="B of the batch workload (default: 4096)")
    ap.add_argument("--repeats", type=int, default=21, help="pairs of blocks per workload (default: 21)")
    args = ap.parse_args(argv)
    if args.batch < 1 or args.repeats < 1:
        ap.error("--batch and --repeats must be at least 1")
    with tempfile.TemporaryDirectory(prefix="vfe-rev-") as tmp:
        try:
            (pathlib.Path(tmp) / "tree").mkdir()
            theirs_tree = export(args.rev, pathlib.Path(tmp) / "tree")
        except subprocess.CalledProcessError as e:
            ap.error(f"--rev {args.rev!r}: git archive failed: {e.stderr.decode().strip()}")
        ours = Worker(ROOT, args.batch, pathlib.Path(tmp) / "cache-ours")
        theirs = Worker(theirs_tree, args.batch, pathlib.Path(tmp) / "cache-theirs")
        try:
            print(f"working tree against {args.rev}: ratio = our rate / theirs, paired blocks", file=sys.stderr)
            for name in args.workloads:
                row = compare(ours, theirs, name, STEPS[name], args.repeats)
                lo, hi = row["ratio_range"]
                unit = "env-steps/s" if name == "batch" else "steps/s"
                print(
                    f"{name:7s} ours {row['ours_per_s']:12.0f} {unit}, theirs {row['theirs_per_s']:12.0f}: "
                    f"ratio {row['ratio_median']:.3f} (range {lo:.3f}-{hi:.3f}, {row['pairs']} pairs)"
                )
        finally:
            ours.close()
            theirs.close()


if __name__ == "__main__":
    main()
