"""``python -m baselines.evaluate``: run policies over scenarios, batched, and write tables and figures.

    python -m baselines.evaluate                                   # C1 vs C2 on paper_set1 (< 1 min)
    python -m baselines.evaluate --paper --out results/paper        # the paper's claims over a dt x offset sweep
    python -m baselines.evaluate --scenario random_medium_test --policy c1 --policy c2 --baseline c1
    python -m baselines.evaluate --scenario paper_set2 --dt 0.005,0.01,0.02 --perturb 1e-3 --seeds 0-19
    python -m baselines.evaluate --scenario my_task.toml --policy mypkg.agents:make_policy

Scenarios: a registered name, a ``.toml`` file, or a random-field suite
``random_<level>_<split>`` whose ``--seeds`` are the suite's seeds (default:
the 100 documented test seeds 1000000-1000099; ``random_<level>_val`` holds the
validation seeds 2000000-2000099 for tuning). For a fixed scenario ``--seeds`` are reset seeds:
they matter only with start noise, e.g. ``--perturb``. Policies: the registry
(``c1``, ``c1_escape``, ``c2``, ``zero``, ``random``) or ``module:callable`` returning an
object with ``reset(sim)`` and ``act(sim) -> (B, N, 2)`` actions in m/s and
rad/s (a learned policy plugs in the same way).

The protocol: every policy runs on the same seeds, so results are paired.
``--dt`` sweeps the control period, ``--perturb SIGMA`` adds Gaussian noise of
SIGMA (m and rad) to every start pose, drawn from each seed (an ensemble), and
``--baseline P`` adds, for every other policy, paired statistics per scenario
and dt: ratios of means and per-seed ratios with bootstrap 95% intervals, the
Wilcoxon signed-rank p, seeds better / worse, runs with a collision and
unfinished runs (``baselines/stats.py``).

Outputs under ``--out``, which is replaced whole at the end of a run (a reader
sees the old set of files or the new one, never a mix; a second run into the
same folder is refused while the first runs): ``results.json`` (schema ``RESULTS_SCHEMA``), ``results.csv``,
``summary.md``, PNG figures of each job's first seed (trajectories with the
formation polygon, tracking errors, F_obj over time), the recorded trajectories of those seeds
(``records.npz`` and its index ``records.json``) and ``replay.html``, the runs as one
self-contained page (``--no-html``: none; ``vs_formation_env/replay.py``) and, with ``--paper``,
``paper_report.md`` and ``paper_claims.png``. Every file is written to a
temporary name and renamed. Bad input: a one-line error and exit code 2,
before anything is run or written.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import os
import sys

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import numpy as np

import vs_formation_env as vfe
from vs_formation_env.config import FIELD_NAMES, NONE_DEFAULT, PATH_LAWS, law_choice
from vs_formation_env.io import FolderError, folder_lock, replaced_folder, write_json, write_text
from vs_formation_env.metrics import METRIC_NAMES, TRAJECTORY_HASH
from vs_formation_env.policies import POLICIES, build_policy

from .jobs import CommaListParser, Job, UsageError, compare, resolve_scenarios, run_job, setting_overrides
from .pool import add_workers_flag, check_workers, run_jobs

SCHEMA_VERSION = 4  # 3: the reward metrics (return, return_<term>, episode_cost); 4: each run's trajectory_hash

_NUMBER = {"type": ["number", "null"]}
_INTERVAL = {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 2, "maxItems": 2}

#: The schema of ``results.json`` (JSON Schema draft 2020-12).
RESULTS_SCHEMA = {
    "type": "object",
    "required": ["version", "config", "runs", "comparisons"],
    "properties": {
        "version": {"const": SCHEMA_VERSION},
        "config": {"type": "object"},
        "runs": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["scenario", "policy", "law", "dt", "perturb", "seed", "n_robots", "metrics"],
                "properties": {
                    "scenario": {"type": "string"},
                    "policy": {"type": "string"},
                    "law": {"enum": list(PATH_LAWS)},
                    "dt": {"type": "number", "exclusiveMinimum": 0},
                    "perturb": {"type": "number", "minimum": 0},
                    "seed": {"type": "integer"},
                    "n_robots": {"type": "integer", "minimum": 1},
                    "metrics": {
                        "type": "object",
                        "required": [*METRIC_NAMES, TRAJECTORY_HASH],
                        "properties": {
                            **{k: {"type": ["number", "boolean", "null", "integer"]} for k in METRIC_NAMES},
                            TRAJECTORY_HASH: {"type": "string", "pattern": "^[0-9a-f]{32}$"},
                        },
                    },
                },
            },
        },
        "comparisons": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["scenario", "law", "dt", "perturb", "policy", "baseline", "n_seeds", "metrics"],
                "properties": {
                    "n_seeds": {"type": "integer", "minimum": 1},
                    "collision_runs": {"type": "object"},
                    "unfinished_runs": {"type": "object"},
                    "metrics": {
                        "type": "object",
                        "additionalProperties": {
                            "type": "object",
                            "required": ["n"],
                            "properties": {
                                "n": {"type": "integer"},
                                "wilcoxon_p": _NUMBER,
                                "ratio_of_means": _NUMBER,
                                "ratio_of_means_ci95": _INTERVAL,
                                "median_ratio_ci95": _INTERVAL,
                                "mean_difference_ci95": _INTERVAL,
                            },
                        },
                    },
                },
            },
        },
    },
}


# ---- policies --------------------------------------------------------------------------------
def check_policy(spec: str) -> None:
    """Build the policy once, so that a spec that does not make a policy fails before anything runs."""
    try:
        build_policy(spec)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


# ---- scenarios, seeds, settings ---------------------------------------------------------------
def parse_seeds(text: str | None, flag: str = "--seeds") -> list[int] | None:
    """``"3"``, ``"0,2,5"`` or ``"1000000-1000019"`` (the one seed syntax of every CLI)."""
    if text is None:
        return None
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                lo, hi = part.split("-", 1)
                seeds.extend(range(int(lo), int(hi) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise UsageError(f"{flag} must look like 3, 0,2,5 or 10-19; got {text!r}") from None
    if not seeds:
        raise UsageError(f"{flag} selects zero seeds")
    if any(s < 0 for s in seeds):
        raise UsageError(f"{flag} must be non-negative, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"{flag} names a seed twice: {text!r}")
    return seeds


def parse_dt_list(text: str | None) -> list[float | None]:
    """``--dt 0.005,0.01``: control periods in (0, 1] s; None keeps each scenario's own."""
    if text is None:
        return [None]
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--dt must be a comma-separated list of numbers in (0, 1] s, got {text!r}") from None
    bad = [v for v in values if not (math.isfinite(v) and 0.0 < v <= 1.0)]
    if bad:
        raise UsageError(f"--dt entries must be finite numbers in (0, 1] s, got {bad[0]!r} in {text!r}")
    if len(set(values)) != len(values):
        raise UsageError(f"--dt names a value twice: {text!r}")
    return values


def parse_perturb(value: float | None) -> float:
    """``--perturb SIGMA``: the standard deviation of the start-pose noise, m and rad, >= 0 and <= 1."""
    if value is None:
        return 0.0
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise UsageError(f"--perturb must be a finite number in [0, 1] (m and rad), got {value!r}")
    return float(value)


#: The scenario fields ``--set`` can set: all but what defines the task itself (its name, path,
#: formation, obstacles and free data).
SETTABLE = tuple(f for f in FIELD_NAMES if f not in ("name", "path", "offsets", "obstacles", "meta"))


def parse_sets(items: list[str] | None) -> dict:
    """``--set FIELD=VALUE`` (repeatable): scenario fields for every scenario, checked against the
    Scenario's fields before anything runs. VALUE is TOML (``3``, ``0.05``, ``"sensed"``,
    ``[[0, 20.0]]``); a bare word is a string (``sensed``), and ``none`` gives a field whose
    default is none (``sensing_range``, ``time_limit``, ``workspace``) that default."""
    out: dict = {}
    for item in items or []:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise UsageError(f"--set takes FIELD=VALUE (e.g. --set sensing_noise=0.05), got {item!r}")
        if name not in SETTABLE:
            raise UsageError(f"--set {name!r} is not a scenario field it can set; fields: {', '.join(SETTABLE)}")
        if name in out:
            raise UsageError(f"--set names {name!r} twice")
        text = text.strip()
        try:
            out[name] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            if text == "none" and name in NONE_DEFAULT:
                out[name] = None  # the default "none given" (TOML has no null)
                continue
            if text.isidentifier():  # a bare word is a string: --set c1_sensing=sensed
                out[name] = text
                continue
            raise UsageError(
                f"--set {name}: {text!r} is not a TOML value (a number, a quoted string or an array)"
            ) from None
    return out


# ---- running -------------------------------------------------------------------------------
def run_key(r: dict) -> tuple:
    """The cell a run belongs to: (scenario, policy, law, dt, perturb)."""
    return (r["scenario"], r["policy"], r["law"], r["dt"], r["perturb"])


def aggregate(runs: list[dict]) -> list[dict]:
    """Mean, standard deviation and a 95% t-interval per cell and metric."""
    groups: dict[tuple, list] = {}
    for r in runs:
        groups.setdefault(run_key(r), []).append(r["metrics"])
    out = []
    for (sc, pol, law, dt, perturb), ms in groups.items():
        row = {"scenario": sc, "policy": pol, "law": law, "dt": dt, "perturb": perturb, "n": len(ms)}
        for key in METRIC_NAMES:
            vals = np.array([float(m[key]) for m in ms if m[key] is not None], dtype=float)
            if vals.size == 0:
                row[key] = {"mean": None, "std": None, "ci95": None}
                continue
            std = float(vals.std(ddof=1)) if vals.size > 1 else 0.0
            half = _t975(vals.size - 1) * std / math.sqrt(vals.size) if vals.size > 1 else 0.0
            row[key] = {"mean": float(vals.mean()), "std": std, "ci95": half}
        out.append(row)
    return out


# fmt: off
_T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042]
# fmt: on


def _t975(dof: int) -> float:
    """Student-t 97.5% quantile (two-sided 95% interval half-width factor)."""
    return _T975[dof - 1] if dof <= len(_T975) else 1.96


def comparisons(runs: list[dict], baseline: str | tuple[str, ...] | None) -> list[dict]:
    """Every other policy against ``baseline`` (or against each of a tuple of baselines, in turn),
    per (scenario, law, dt, perturb) cell."""
    if baseline is None:
        return []
    if isinstance(baseline, tuple):  # a policy is not compared again with a baseline it was compared with
        return [c for k, b in enumerate(baseline) for c in comparisons(runs, b) if c["policy"] not in baseline[:k]]
    cells: dict[tuple, dict[str, list]] = {}
    for r in runs:
        sc, pol, law, dt, perturb = run_key(r)
        cells.setdefault((sc, law, dt, perturb), {}).setdefault(pol, []).append(r)
    out = []
    for by_policy in cells.values():
        if baseline not in by_policy:
            continue
        for pol, prs in by_policy.items():
            if pol != baseline:
                c = compare(prs, by_policy[baseline])
                if c:
                    out.append(c)
    return out


SUMMARY_COLUMNS = (
    "f_obj_integral",
    "completed",
    "completion_time",
    "time_off_formation",
    "trapped_robots",
    "unconverged_robots",
    "collisions",
    "min_clearance",
    "min_body_clearance",
    "min_robot_clearance",
)


def _cell(agg: dict, n: int) -> str:
    if agg["mean"] is None:
        return "-"
    if n > 1:
        return f"{_num(agg['mean'])} ± {_num(agg['ci95'], 2)}"
    return _num(agg["mean"])


def _num(x: float | None, digits: int = 4) -> str:
    """A number for a table: ``-`` for none, 0 for a spread that is 0 to print precision."""
    if x is None:
        return "-"
    if x != 0 and abs(x) < 1e-12:
        return "0"
    return f"{x:.{digits}g}"


def _p_value(p: float | None) -> str:
    """A p-value for a table: two significant digits however small (``_num`` would print a tiny
    one as 0), and ``< 1e-300`` where the normal approximation's tail underflows to 0."""
    if p is None:
        return "-"
    return "< 1e-300" if p == 0 else f"{p:.2g}"


#: What each column of ``summary.md`` is: its unit, which way is better, and whether it counts at the
#: end of the run or at any time during it (the metrics are defined in ``vs_formation_env.metrics``).
COLUMN_NOTES = {
    "f_obj_integral": "the integral of the paper's objective F_obj (eq. 39) over the run, sum_k F_obj dt; "
    "lower is better",
    "completed": "share of runs whose path parameter s reached the path's end with no collision on the way; "
    "higher is better",
    "completion_time": "s, when s first reached the path's end, over the runs that reached it (a run that "
    "reached it after a collision counts here but not in completed); lower is better",
    "time_off_formation": "s, time during which some robot was far from its place-holder; lower is better",
    "trapped_robots": "robots trapped at the end of the run (a robot trapped for a while and freed later is "
    "not counted; the figures mark every trapped spell); lower is better",
    "unconverged_robots": "robots still far from their place-holders over the run's last seconds, and not "
    "trapped, at the end; lower is better",
    "collisions": "collision events at any time during the run (a robot entering collision); 0 is the goal",
    "min_clearance": "m, the smallest distance d - r from a robot's centre to an obstacle's singular "
    "radius over the run (the paper's point robot); higher is safer, below 0 a collision",
    "min_body_clearance": "m, min_clearance minus the body radius (a real robot's body); higher is safer",
    "min_robot_clearance": "m, the smallest robot-to-robot gap between bodies over the run; higher is safer",
}


def column_notes() -> str:
    """The legend under the summary table: each column's unit and direction (:data:`COLUMN_NOTES`)."""
    lines = [
        "Each cell is the mean over the row's n runs that have a value, ± the half-width of its 95% t interval "
        "where n > 1.\n"
    ]
    lines += [f"- `{name}`: {COLUMN_NOTES[name]}." for name in SUMMARY_COLUMNS]
    return "\n".join(lines) + "\n"


def summary_markdown(rows: list[dict]) -> str:
    head = "| scenario | policy | law | dt (s) | perturb | n | " + " | ".join(SUMMARY_COLUMNS) + " |"
    lines = [head, "|" + "---|" * (6 + len(SUMMARY_COLUMNS))]
    for r in rows:
        cells = [_cell(r[key], r["n"]) for key in SUMMARY_COLUMNS]
        lines.append(
            f"| {r['scenario']} | {r['policy']} | {r['law']} | {r['dt']:g} | {r['perturb']:g} | {r['n']} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines) + "\n"


def _interval(ci) -> str:
    return "-" if ci is None else f"[{_num(ci[0], 3)}, {_num(ci[1], 3)}]"


def comparison_markdown(comps: list[dict]) -> str:
    """One row per comparison: the F_obj integral's paired statistics, counts, and completion time."""
    if not comps:
        return ""
    baselines = sorted({c["baseline"] for c in comps})
    lines = [
        f"## Paired comparisons against {baselines[0]}\n" if len(baselines) == 1 else "## Paired comparisons\n",
        "Per seed, the policy and the baseline ran on the same field and start. Ratios are policy / baseline "
        "(below 1 is better); intervals are 95% bootstrap intervals over seeds; p is the two-sided Wilcoxon "
        "signed-rank test of the paired differences.\n",
        "| scenario | dt (s) | perturb | policy | n | F_obj ratio of means | median per-seed ratio | Wilcoxon p "
        "| better / worse | collision runs | unfinished runs | completion time diff (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in comps:
        f, ct = c["metrics"]["f_obj_integral"], c["metrics"]["completion_time"]
        ratio = f"{_num(f.get('ratio_of_means'), 3)} {_interval(f.get('ratio_of_means_ci95'))}"
        median = f"{_num(f.get('median_ratio'), 3)} {_interval(f.get('median_ratio_ci95'))}"
        diff = f"{_num(ct.get('mean_difference'), 3)} {_interval(ct.get('mean_difference_ci95'))} (n {ct['n']})"
        who = c["policy"] if len(baselines) == 1 else f"{c['policy']} vs {c['baseline']}"
        lines.append(
            f"| {c['scenario']} | {c['dt']:g} | {c['perturb']:g} | {who} | {c['n_seeds']} | {ratio} "
            f"| {median} | {_p_value(f.get('wilcoxon_p'))} | {f.get('better', 0)} / {f.get('worse', 0)} "
            f"| {c['collision_runs']['policy']} vs {c['collision_runs']['baseline']} "
            f"| {c['unfinished_runs']['policy']} vs {c['unfinished_runs']['baseline']} | {diff} |"
        )
    return "\n".join(lines) + "\n"


def results_csv(runs: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["scenario", "policy", "law", "dt", "perturb", "seed", "n_robots", *METRIC_NAMES, TRAJECTORY_HASH])
    for r in runs:
        w.writerow(
            [
                r["scenario"],
                r["policy"],
                r["law"],
                r["dt"],
                r["perturb"],
                r["seed"],
                r["n_robots"],
                *("" if r["metrics"][k] is None else r["metrics"][k] for k in METRIC_NAMES),
                r["metrics"][TRAJECTORY_HASH],
            ]
        )
    return buf.getvalue()


# ---- the CLI -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = CommaListParser(
        comma_flags=("--seeds", "--dt"),
        prog="python -m baselines.evaluate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    ap.add_argument("--scenario", action="append", help="repeatable (default: paper_set1)")
    ap.add_argument(
        "--policy", action="append", help=f"repeatable: {', '.join(POLICIES)} or module:callable (default: c1, c2)"
    )
    ap.add_argument("--law", type=law_choice, choices=PATH_LAWS, help="override every scenario's path law")
    ap.add_argument("--seeds", help="e.g. 0, 0,1,2 or 1000000-1000099 (default: see the notes below)")
    ap.add_argument(
        "--dt", help="comma-separated control periods to sweep, s, e.g. 0.005,0.01 (default: each scenario's)"
    )
    ap.add_argument("--perturb", type=float, help="std of Gaussian start-pose noise, m and rad (default: 0)")
    ap.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="repeatable: a scenario field for every scenario, VALUE in TOML (e.g. actuation_delay=2)",
    )
    ap.add_argument(
        "--baseline",
        help="policy the others are compared with, seed by seed (one of --policy; 'none' for no comparison) "
        "(default: c1 when --policy is not given, so the main job compares C2 with C1)",
    )
    ap.add_argument("--out", default="results/evaluate", help="output folder (default: results/evaluate)")
    ap.add_argument(
        "--paper",
        action="store_true",
        help="the paper's claims over a sweep (default dt 0.005,0.01,0.02 and 10 start offsets of 1e-9), "
        "written to paper_report.md",
    )
    ap.add_argument(
        "--figures",
        choices=("first", "all", "none"),
        default="first",
        help="PNG figures of each job's first seed, of every seed, or none (default: first)",
    )
    ap.add_argument("--no-figures", action="store_true", help="the same as --figures none")
    ap.add_argument("--hide-bodies", action="store_true", help="do not draw the robots' bodies in the figures")
    ap.add_argument(
        "--html",
        dest="html",
        action="store_true",
        help="write replay.html, the recorded seeds as one self-contained page (default: on with the figures)",
    )
    ap.add_argument("--no-html", dest="html", action="store_false", help="do not write replay.html")
    ap.set_defaults(html=None)  # None: with the figures
    add_workers_flag(ap)
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    return ap


def plan(args) -> list[Job]:
    seeds = parse_seeds(args.seeds)
    if args.paper:
        if args.scenario or args.policy or args.law or args.baseline or args.set:
            raise UsageError(
                "--paper runs fixed comparisons; do not combine it with "
                "--scenario, --policy, --law, --baseline or --set"
            )
        from .paper_report import paper_jobs

        dts = parse_dt_list(args.dt) if args.dt is not None else None
        sigma = parse_perturb(args.perturb) if args.perturb is not None else None
        return paper_jobs(dts, sigma, seeds)
    dts = parse_dt_list(args.dt)
    sigma = parse_perturb(args.perturb)
    fields = parse_sets(args.set)
    for name, flag, given in (("dt", "--dt", args.dt), ("path_law", "--law", args.law)):
        if name in fields and given is not None:
            raise UsageError(f"--set {name} and {flag} both given; use one")
    policies = args.policy or ["c1", "c2"]
    if len(set(policies)) != len(policies):
        raise UsageError(f"--policy names a policy twice: {policies}")
    for pol in policies:
        check_policy(pol)  # validate every policy before anything runs
    if args.baseline is None and not args.policy and not args.paper:
        args.baseline = "c1"  # the main job: C1 against C2, paired
    if args.baseline == "none":
        args.baseline = None
    if args.baseline is not None and args.baseline not in policies:
        raise UsageError(f"--baseline {args.baseline!r} is not among the policies {policies}")
    specs = args.scenario or ["paper_set1"]
    if len(set(specs)) != len(specs):
        raise UsageError(f"--scenario names a scenario twice: {specs}")
    jobs, label_of = [], {}
    for spec in specs:
        for dt in dts:
            kw = {**fields, **setting_overrides(dt, sigma)}
            label, scs, sds = resolve_scenarios(spec, seeds, args.law, kw)
            if label_of.setdefault(label, spec) != spec:  # results are keyed by name: one name, one scenario
                first = label_of[label]
                raise UsageError(f"--scenario {first!r} and {spec!r} are both named {label!r}; rename one (its 'name')")
            if len({s.n_robots for s in scs}) > 1:
                raise UsageError(f"scenario {spec!r} mixes robot counts across seeds")
            for pol in policies:
                jobs.append(Job(label, scs, sds, pol, scs[0].path_law, scs[0].dt, sigma))
    return jobs


#: The files a run writes into ``--out`` (besides PNG figures).
OUTPUT_FILES = frozenset(
    {"results.json", "results.csv", "summary.md", "paper_report.md", "records.json", "records.npz", "replay.html"}
)


def is_previous_output(path: str) -> bool:
    """Whether the folder ``path`` holds a run of this harness and nothing else (its files and
    figures), which a new run may replace whole."""
    if any(name not in OUTPUT_FILES and not name.endswith(".png") for name in os.listdir(path)):
        return False
    try:
        with open(os.path.join(path, "results.json"), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "runs" in data and "version" in data


def check_out(path: str) -> None:
    """``--out`` can be replaced: not a file; empty, missing or a previous run's output (it is
    replaced whole, so a folder of other files is refused, never deleted); and its parent can be
    created and written."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f"output folder {path!r} is a file")
    if os.path.isdir(path) and os.listdir(path) and not is_previous_output(path):
        raise UsageError(
            f"output folder {path!r} holds files that are not a previous evaluation's; a run replaces its "
            "--out whole, so choose a new or empty folder"
        )
    parent = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create output folder {path!r}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"output folder {path!r} is not writable (its parent {parent!r} is not)")


def main(argv=None) -> int:
    """The CLI: exit code 0, 2 for a usage error or a busy or unwritable ``--out`` (one line), 130 on
    Ctrl-C (one line saying whether ``--out`` holds the old set of files or this run's whole)."""
    args = build_parser().parse_args(argv)
    held: dict = {}  # the identity of --out once this run holds its lock
    try:
        return _main(args, held)
    except KeyboardInterrupt:  # the folder is swapped whole or not at all (replaced_folder holds Ctrl-C back)
        swapped = "out" in held and _identity(args.out) != held["out"]
        now = "holds this run's results, whole" if swapped else "left as it was"
        print(f"interrupted; {args.out} {now}", file=sys.stderr)
        return 130


def _identity(path: str) -> tuple | None:
    """The folder ``path`` is (device and inode, through symlinks), or None: a swap makes it another."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _main(args, held: dict) -> int:
    if args.no_figures:
        args.figures = "none"
    try:
        jobs = plan(args)
        if args.figures == "all":  # record every seed's trajectory (memory grows with the seeds)
            jobs = [dataclasses.replace(j, record=tuple(range(len(j.seeds)))) for j in jobs]
        if args.figures != "none":
            _check_matplotlib()
        check_out(args.out)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    config = {
        "scenarios": sorted({j.label for j in jobs}),
        "policies": sorted({j.policy_spec for j in jobs}),
        "law": args.law,
        "seeds": args.seeds,
        "dt": sorted({j.dt for j in jobs}),
        "perturb": sorted({j.perturb for j in jobs}),
        "set": parse_sets(args.set) if not args.paper else {},
        "baseline": args.baseline,
        "paper": args.paper,
        "vs_formation_env": vfe.__version__,
    }
    try:
        with folder_lock(args.out):  # held for the run; --paper adds its own comparisons: set 1's C2 and set 2's P2
            held["out"] = _identity(args.out)
            run_and_write(
                jobs,
                args.out,
                config,
                figures=args.figures != "none",
                html=args.html,
                quiet=args.quiet,
                bodies=not args.hide_bodies,
                paper=args.paper,
                baseline=args.baseline,
                workers=check_workers(args.workers),
            )
    except FolderError as exc:  # another writer holds --out, or its place cannot be written
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _check_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError('figures need matplotlib: pip install -e ".[plot]" (or pass --no-figures)') from None


def run_and_write(
    jobs: list[Job],
    out: str,
    config: dict,
    figures: bool = True,
    quiet: bool = False,
    paper: bool = False,
    baseline: str | tuple[str, ...] | None = None,
    bodies: bool = True,
    html: bool | None = None,
    done: dict | None = None,
    workers: int = 1,
) -> list[dict]:
    """Run every job and write results.json, results.csv, summary.md (and figures, the paper report).

    :param html: write the records and ``replay.html`` (None: when ``figures``); the records are
        written whenever figures or the page are.
    :param done: the runs of jobs run before, by :attr:`Job.key`: those jobs are not run again (a
        deterministic policy on the same seeds gives the same runs; no trajectory is recorded).
    :param workers: processes running jobs at once (:func:`baselines.pool.run_jobs`); the runs are
        the same for any number."""
    html = figures if html is None else html
    todo = [job for job in jobs if done is None or job.key not in done]
    bar = None if quiet else _progress(len(todo))
    recording = figures or html or paper
    results = dict(zip(
        (job.key for job in todo),
        run_jobs(todo, [recording and bool(job.record) for job in todo], workers, bar, run=run_job),
        strict=True,
    ))  # fmt: skip
    runs, trajectories = [], {}
    for job in jobs:
        if job.key not in results:
            runs.extend(done[job.key])
            continue
        job_runs, traj, sim = results[job.key]
        runs.extend(job_runs)
        if traj is not None:
            trajectories[job.key] = (traj, sim, [job.seeds[i] for i in job.record])
    rows = aggregate(runs)
    comps = comparisons(runs, baseline)
    if paper:
        from .paper_report import claims_figure, judge, paper_comparisons, paper_report

        judged = judge(runs, trajectories)  # every claim in every run, once
        comps += paper_comparisons(runs, judged)
    table = summary_markdown(rows)
    check_out(out)  # again: the folder may have filled while the jobs ran
    with replaced_folder(out) as tmp:  # the folder is replaced whole: never old and new files side by side
        write_json(
            os.path.join(tmp, "results.json"),
            {"version": SCHEMA_VERSION, "config": config, "runs": runs, "comparisons": comps},
        )
        write_text(os.path.join(tmp, "results.csv"), results_csv(runs))
        if figures:
            from . import figures as figs

            figs.write_all({k: v for k, v in trajectories.items() if _figure_job(k, paper, jobs)}, tmp, bodies)
        pictures = sorted(f for f in os.listdir(tmp) if f.endswith(".png"))
        if pictures:
            table += "\nFigures in this folder: " + ", ".join(f"[{f}]({f})" for f in pictures) + ".\n"
        text = "# Summary\n\n" + table + "\n" + column_notes() + "\n" + comparison_markdown(comps)
        write_text(os.path.join(tmp, "summary.md"), text)
        if figures or html:  # the recorded seeds, and the page that replays them (vs_formation_env/replay.py)
            from vs_formation_env import replay

            recorded = {k: v for k, v in trajectories.items() if _figure_job(k, paper, jobs)}
            if recorded:
                replay.write_records(recorded, tmp, runs)
                if html:
                    replay.write_replay(tmp, os.path.join(tmp, "replay.html"), os.path.basename(os.path.abspath(out)))
        if paper:
            write_text(os.path.join(tmp, "paper_report.md"), paper_report(judged, comps))
            if figures:
                claims_figure(judged, os.path.join(tmp, "paper_claims.png"))
    if not quiet:
        print(table)
        print(comparison_markdown(comps))
    print(  # --quiet too: where the results are is the one line a quiet run prints
        f"wrote {out}/results.json, results.csv, summary.md"
        + (", figures" if figures else "")
        + (", records" if figures or html else "")
        + (", replay.html" if html else "")
        + (", paper_report.md" if paper else "")
    )
    return runs


def _figure_job(key: tuple, paper: bool, jobs: list[Job]) -> bool:
    """In paper mode only the nominal runs at the dt nearest the paper-like 0.01 s get figures (the
    sweep would give hundreds)."""
    if not paper:
        return True
    nearest = min({j.dt for j in jobs}, key=lambda d: abs(d - 0.01))
    _, _, _, dt, perturb = key
    return perturb == 0 and dt == nearest


class _Progress:
    """One line per job on stderr; on a terminal, that line also counts the simulated seconds."""

    def __init__(self, total: int):
        self.total, self.tty, self.line, self.shown = total, sys.stderr.isatty(), "", -1.0

    def __call__(self, n: int, job: Job) -> None:
        self.done()  # end the previous job's line
        self.line = (
            f"[{n + 1}/{self.total}] {job.label} / {job.policy_spec} / {job.law} / dt {job.dt:g}"
            + (f" / perturb {job.perturb:g}" if job.perturb else "")
            + f" ({len(job.seeds)} seed{'s' if len(job.seeds) != 1 else ''})"
        )
        self.shown = -1.0
        end = "" if self.tty else "\n"
        print(self.line, end=end, file=sys.stderr, flush=True)

    def ended(self, count: int, job: Job, seconds: float) -> None:
        """With workers: job ``count`` of the total has ended, ``seconds`` after the first started."""
        print(
            f"[{count}/{self.total}] {job.label} / {job.policy_spec} / {job.law} / dt {job.dt:g}"
            + (f" / perturb {job.perturb:g}" if job.perturb else "")
            + f" ({len(job.seeds)} seed{'s' if len(job.seeds) != 1 else ''}): done at {seconds:.0f} s",
            file=sys.stderr,
            flush=True,
        )

    def tick(self, t: float, horizon: float) -> None:
        if self.tty and t - self.shown >= 1.0:  # at most once per simulated second
            self.shown = t
            print(f"\r{self.line}: t = {t:.0f} of at most {horizon:.0f} s", end="", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.tty and self.line:
            print(file=sys.stderr, flush=True)
            self.line = ""


def _progress(total: int) -> _Progress:
    return _Progress(total)


if __name__ == "__main__":
    sys.exit(main())
