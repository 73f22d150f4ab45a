"""Building and resetting large batches: wall time and memory per env, against VMAS.

    python benchmarks/large_batch.py                       # B = 1,000 and 10,000
    python benchmarks/large_batch.py --batches 10000 100000 1000000 --repeats 3

Each case runs in a fresh process (so memory is that of the batch alone) and prints its times and
the growth of the process's resident memory (``/proc/self/statm``) from before the batch was built:

* ``random``: ``FormationSim(random_field_sampler("medium", "train"), n_envs=B)`` and its
  ``reset(seed=0)``, which draws a new random medium field for every env (the training scenario
  ``random_medium_train``), in compiled code, straight into the simulator's arrays;
* ``per-env``: the same fields through the simulator's per-env path (the sampler behind a plain
  callable, so each env's field is a ``Scenario`` built in Python), the way every reset went before
  the compiled draw; only up to ``--per-env-max`` envs (it is some 500 times slower);
* ``fixed``: ``FormationSim(paper_set1(), n_envs=B)`` and its ``reset(seed=0)``: one scenario for
  every env, so the reset only places the robots;
* ``vmas`` (the peer, in the same run when VMAS is installed: ``pip install -e ".[bench]"``):
  ``vmas.make_env("navigation", num_envs=B, n_agents=3)`` on the CPU and its ``reset()``.

The cases of a batch size alternate, ``--repeats`` times, and the medians are printed.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CASES = ("random", "per-env", "fixed", "vmas")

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
    source = paper_set1() if case == "fixed" else random_field_sampler("medium", "train")
    if case == "per-env":
        sampler = source
        source = lambda rng: sampler(rng)  # a plain callable: the per-env path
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
    ap.add_argument("--repeats", type=int, default=3, help="rounds of the cases per batch size")
    ap.add_argument("--per-env-max", type=int, default=10000, help="the largest B of the per-env case")
    args = ap.parse_args(argv)
    print(f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}; {args.repeats} rounds; medians")
    for batch in args.batches:
        seen: dict[str, list[dict]] = {case: [] for case in CASES}
        for _ in range(args.repeats):
            for case in CASES:
                if case == "per-env" and batch > args.per_env_max:
                    continue
                got = run_case(case, batch)
                if got is not None:
                    seen[case].append(got)
        for case in CASES:
            rows = seen[case]
            if not rows:
                why = "more than --per-env-max envs" if case == "per-env" else "not installed"
                print(f"B={batch} {case}: skipped ({why})")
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
