"""Building and resetting large batches: wall time and memory per env, against VMAS.

    python benchmarks/large_batch.py                       # B = 1,000 and 10,000
    python benchmarks/large_batch.py --batches 1000 10000 100000 --repeats 3

Each case runs in a fresh process (so memory is that of the batch alone) and prints its times and
the growth of the process's resident memory (``/proc/self/statm``) from before the batch was built:

* ``random``: ``FormationSim(random_field_sampler("medium", "train"), n_envs=B)`` and its
  ``reset(seed=0)``, which draws and builds a new random medium field for every env (the training
  scenario ``random_medium_train``);
* ``fixed``: ``FormationSim(paper_set1(), n_envs=B)`` and its ``reset(seed=0)``: one scenario for
  every env, so the reset only places the robots;
* ``vmas`` (the peer, in the same run when VMAS is installed: ``pip install -e ".[bench]"``):
  ``vmas.make_env("navigation", num_envs=B, n_agents=3)`` on the CPU and its ``reset()``.

A reset of ours is per-env Python (each env's generator, field and placement), so its cost grows
linearly with B: the per-env figures of B = 10,000 carry over to larger batches. The cases of a
batch size alternate (random, fixed, vmas), ``--repeats`` times, and the medians are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CASES = ("random", "fixed", "vmas")

_CHILD = r"""
import json, os, sys, time
case, B = sys.argv[1], int(sys.argv[2])
page = os.sysconf("SC_PAGE_SIZE")

def rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * page

if case == "vmas":
    try:
        import torch, vmas
    except ImportError:
        print(json.dumps(None)); sys.exit(0)
    torch.set_num_threads(2)
    before = rss(); t0 = time.perf_counter()
    env = vmas.make_env("navigation", num_envs=B, device="cpu", continuous_actions=True, n_agents=3, seed=0)
    t1 = time.perf_counter(); env.reset(); t2 = time.perf_counter()
else:
    import vs_formation_env as vfe
    from vs_formation_env.scenarios import paper_set1, random_field_sampler
    source = random_field_sampler("medium", "train") if case == "random" else paper_set1()
    small = vfe.FormationSim(source, n_envs=2); small.reset(seed=0)  # kernels loaded before the timing
    before = rss(); t0 = time.perf_counter()
    sim = vfe.FormationSim(source, n_envs=B)
    t1 = time.perf_counter(); sim.reset(seed=0); t2 = time.perf_counter()
print(json.dumps(dict(build=t1 - t0, reset=t2 - t1, memory=rss() - before)))
"""


def run_case(case: str, batch: int) -> dict | None:
    done = subprocess.run([sys.executable, "-c", _CHILD, case, str(batch)], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1000, 10000], help="batch sizes B")
    ap.add_argument("--repeats", type=int, default=3, help="rounds of the three cases per batch size")
    args = ap.parse_args(argv)
    print(f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}; {args.repeats} rounds; medians")
    for batch in args.batches:
        seen: dict[str, list[dict]] = {case: [] for case in CASES}
        for _ in range(args.repeats):
            for case in CASES:
                got = run_case(case, batch)
                if got is not None:
                    seen[case].append(got)
        for case in CASES:
            rows = seen[case]
            if not rows:
                print(f"B={batch} {case}: skipped (not installed)")
                continue
            build, reset, memory = (statistics.median(r[k] for r in rows) for k in ("build", "reset", "memory"))
            per_env = (build + reset) / batch * 1e6
            print(
                f"B={batch} {case}: build {build:.2f} s, reset {reset:.2f} s ({per_env:.0f} us per env in all), "
                f"memory {memory / batch / 1024:.1f} KiB per env"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
