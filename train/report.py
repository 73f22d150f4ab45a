"""``python -m train.report RUN...``: one row per training run, from its own files, against each
scripted baseline it was evaluated beside.

    python -m train.report runs/medium_esc_s0 runs/medium_esc_s1 --baseline c1 --baseline c1_escape

A run folder of ``train.residual_ppo`` holds ``eval/selection.json`` (which weights ``model.zip``
is, chosen on the validation seeds) and ``eval_final/results.json`` (``model.zip`` on the test
seeds, paired with C1 and the run's base controller). Nothing is run again: the table is what the
runs measured. For each baseline the row gives the mean F_obj integral of the model and of the
baseline, the ratio of means with its 95% bootstrap interval, the two-sided Wilcoxon p of the
paired differences, the seeds where the model is better / worse, and the runs with a collision and
unfinished runs (model vs baseline). The last column, ``target``, says whether the row meets the
bar of a learned policy that beats that baseline: mean F_obj below the baseline's with p < 0.01,
no collision run and no more unfinished runs than the baseline.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

#: The bar a learned policy passes against a baseline (see the module's docstring).
TARGET_P = 0.01


def _load(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot be read as JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def run_rows(run: str, baselines: list[str]) -> list[dict]:
    """One dict per baseline for the run folder ``run`` (see the module's docstring)."""
    results = _load(os.path.join(run, "eval_final", "results.json"))
    sel_path = os.path.join(run, "eval", "selection.json")
    selection = _load(sel_path) if os.path.isfile(sel_path) else {}
    train = results.get("config", {}).get("train", {})
    rows = []
    for base in baselines:
        comp = next(
            (c for c in results.get("comparisons", []) if c["policy"] == "model" and c["baseline"] == base), None
        )
        if comp is None:
            available = sorted({c["baseline"] for c in results.get("comparisons", []) if c["policy"] == "model"})
            raise ValueError(f"{run}: the model was not compared with {base!r} (its baselines: {available})")
        f = comp["metrics"]["f_obj_integral"]
        lo, hi = f.get("ratio_of_means_ci95") or (None, None)  # None: fewer than two seeds, or no ratio
        collisions, unfinished = comp["collision_runs"], comp["unfinished_runs"]
        better = f["mean"] < f["baseline_mean"] and f["wilcoxon_p"] < TARGET_P
        rows.append(
            {
                "run": run,
                "seed": train.get("seed"),
                "base": train.get("residual_base", "c1"),
                "action_mode": train.get("action_mode"),
                "baseline": base,
                "chosen_steps": selection.get("chosen_steps"),
                "fallback": bool(selection) and not any(c.get("passes") for c in selection.get("candidates", [])),
                "n": comp["n_seeds"],
                "f_obj_mean": f["mean"],
                "baseline_f_obj_mean": f["baseline_mean"],
                "ratio_of_means": f["ratio_of_means"],
                "ratio_ci95": [lo, hi],
                "wilcoxon_p": f["wilcoxon_p"],
                "better": f["better"],
                "worse": f["worse"],
                "collision_runs": collisions["policy"],
                "unfinished_runs": unfinished["policy"],
                "baseline_unfinished_runs": unfinished["baseline"],
                "target": better and collisions["policy"] == 0 and unfinished["policy"] <= unfinished["baseline"],
            }
        )
    return rows


def markdown(rows: list[dict]) -> str:
    """The rows as one Markdown table, grouped by baseline."""
    head = (
        "| run | training seed | against | chosen at (agent-steps) | F_obj mean (model / baseline) "
        "| ratio of means [95%] | Wilcoxon p | better / worse seeds | collision runs | unfinished runs "
        "(model vs baseline) | target |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in sorted(rows, key=lambda r: (r["baseline"], str(r["run"]))):
        chosen = "-" if r["chosen_steps"] is None else f"{r['chosen_steps'] / 1e6:.1f} M"
        if r["fallback"]:
            chosen += " (fallback: no evaluation passed)"
        lo, hi = r["ratio_ci95"]
        interval = "[-]" if lo is None else f"[{lo:.2f}, {hi:.2f}]"  # one seed has no interval
        lines.append(
            f"| {os.path.basename(os.path.normpath(r['run']))} | {r['seed']} | {r['baseline']} | {chosen} "
            f"| {r['f_obj_mean']:.1f} / {r['baseline_f_obj_mean']:.1f} "
            f"| {r['ratio_of_means']:.2f} {interval} | {r['wilcoxon_p']:.1g} | {r['better']} / {r['worse']} "
            f"| {r['collision_runs']} | {r['unfinished_runs']} vs {r['baseline_unfinished_runs']} "
            f"| {'yes' if r['target'] else 'no'} |"
        )
    n = len({r["run"] for r in rows})
    met = {b: sum(r["target"] for r in rows if r["baseline"] == b) for b in sorted({r["baseline"] for r in rows})}
    tail = (
        "\n\n"
        + "; ".join(f"target against {b}: {k} of {n} runs" for b, k in met.items())
        + (
            f" (mean F_obj below the baseline's with Wilcoxon p < {TARGET_P}, no collision run, "
            "no more unfinished runs than the baseline; test seeds, paired)\n"
        )
    )
    return head + "\n".join(lines) + tail


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.report", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="train.residual_ppo output folders (each with eval_final/results.json)")
    ap.add_argument(
        "--baseline",
        action="append",
        help="scripted policy to compare with, as the run evaluated it (repeatable; default: c1 and each run's base)",
    )
    ap.add_argument("--json", metavar="PATH", help="also write the rows as JSON to PATH")
    args = ap.parse_args(argv)
    try:
        rows = []
        for run in args.runs:
            if not os.path.isdir(run):
                raise ValueError(f"{run}: no such run folder")
            base = _load(os.path.join(run, "eval_final", "results.json")).get("config", {}).get("train", {})
            baselines = args.baseline or list(dict.fromkeys(["c1", base.get("residual_base", "c1")]))
            rows += run_rows(run, baselines)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(markdown(rows), end="")
    if args.json:
        from vs_formation_env.io import write_json

        write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
