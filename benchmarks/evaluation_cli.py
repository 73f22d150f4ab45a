"""Wall time of the evaluation CLIs as a user runs them, in paired blocks: a learned policy's
evaluation against the scripted one it is compared with.

    python benchmarks/evaluation_cli.py                 # 5 pairs, the shipped medium model
    python benchmarks/evaluation_cli.py --repeats 3 --workers 1 2

Each block is one fresh process (imports, compiled kernels loaded from numba's cache, the runs,
the files written), as a user's command is:

* ``model``: ``python -m train.evaluate --model MODEL --no-figures`` on the model's 100 test seeds
  (four jobs: the model, its base ``c1_escape``, C1 and C2), once per ``--workers`` value;
* ``c1``: ``python -m baselines.evaluate --scenario random_medium_test --policy c1 --no-figures``
  on the same seeds (one job), the peer.

The blocks alternate (c1, then each model variant), ``--repeats`` times after one warm-up round,
and every model block is divided by the c1 block of its round (this machine's speed drifts within
seconds). Prints each variant's median ratio and range, and the medians of the wall times.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def timed(command: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(command, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="models/residual_escape_medium.zip")
    ap.add_argument("--repeats", type=int, default=5, help="rounds after the warm-up")
    ap.add_argument("--workers", type=int, nargs="+", default=[2], help="train.evaluate --workers values to time")
    args = ap.parse_args(argv)
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        c1 = [py, "-m", "baselines.evaluate", "--scenario", "random_medium_test", "--policy", "c1",
              "--no-figures", "--quiet", "--out", os.path.join(tmp, "c1")]  # fmt: skip
        model = {
            w: [
                py,
                "-m",
                "train.evaluate",
                "--model",
                args.model,
                "--no-figures",
                "--quiet",
                "--workers",
                str(w),
                "--out",
                os.path.join(tmp, f"model_w{w}"),
            ]  # fmt: skip
            for w in args.workers
        }
        times: dict[str, list[float]] = {"c1": [], **{f"model, --workers {w}": [] for w in args.workers}}
        for rnd in range(args.repeats + 1):
            row = {"c1": timed(c1), **{f"model, --workers {w}": timed(cmd) for w, cmd in model.items()}}
            if rnd:  # round 0 warms the caches
                for key, value in row.items():
                    times[key].append(value)
                print("  " + ", ".join(f"{k} {v:.1f} s" for k, v in row.items()), file=sys.stderr, flush=True)
    print(f"{os.cpu_count()} CPUs, Python {sys.version.split()[0]}; {args.repeats} rounds; model {args.model}")
    print(f"c1 alone (baselines.evaluate --policy c1): median {statistics.median(times['c1']):.1f} s")
    for w in args.workers:
        key = f"model, --workers {w}"
        ratios = [m / c for m, c in zip(times[key], times["c1"], strict=True)]
        print(
            f"train.evaluate --workers {w}: median {statistics.median(times[key]):.1f} s, "
            f"{statistics.median(ratios):.2f}x c1 alone (range {min(ratios):.2f}-{max(ratios):.2f}x)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
