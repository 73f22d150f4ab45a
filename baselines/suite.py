"""``python -m baselines.suite --out DIR``: every policy over the task suite on one scale, the paper's controller = 1.

    python -m baselines.suite --quick --out results/suite_quick     # 10 seeds a level, a few minutes
    python -m baselines.suite --out results/suite                    # the default suite, 100 seeds a level
    python -m baselines.suite --robustness --out results/suite       # plus a sweep of each disturbance
    python -m baselines.suite --policy mypkg.agents:make_policy --out results/mine
    python -m baselines.suite --model runs/medium_s3/model.zip --out results/mine
    python -m baselines.suite --from results/suite results/mine --out results/both

The suite: the random-field levels easy, medium, hard and dynamic on their 100
documented test seeds 1000000-1000099 (``--seeds``, ``--quick`` for the first 10),
and the paper's sets 1-3 (one run each: a fixed scenario). Policies: ``c1`` (the
paper's controller), ``c1_escape``, ``c2``, ``zero`` (standing still) and every
model shipped under ``models/`` (its exported policy, ``<name>.policy.npz`` and
``.json``, with ``<name>.config.json``; no torch), on the level it was trained on
and, marked, on the other levels with its number of robots. ``--policy`` (a
registered name or ``module:callable``, as ``baselines.evaluate`` takes) and
``--model`` add entries; ``--no-defaults`` keeps only ``c1`` and ``zero``, which
every score needs.

Every run gets a normalised score on its seed, ``ln(F_zero / F) / ln(F_zero / F_c1)``
(``--score linear``: ``(F_zero - F) / (F_zero - F_c1)``; both 0: standing still, 1: the paper's
controller, higher is better), clipped to
``SCORE_RANGE``; a seed where C1 does no better than standing still has no scale
and is left out of every policy's score (counted). Aggregates with rliable: IQM,
median and mean with 95% stratified-bootstrap intervals over levels x seeds,
the probability of improvement over ``c1`` and ``c1_escape``, performance
profiles; beside them the raw F_obj and the paired Wilcoxon test per level.
``--robustness`` sweeps each disturbance of ``ROBUSTNESS_AXES`` over the medium
test seeds. Definitions: docs/suite.md.

Outputs under ``--out``, replaced whole at the end (old or new, never a mix; a
second run into the same folder is refused while the first runs):
``suite.json`` (schema ``SUITE_SCHEMA``), ``suite.md`` and PNG figures. Bad input:
one line and exit code 2, before anything runs or is written.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import glob
import json
import math
import os
import sys
import time
from collections.abc import Callable

import numpy as np

import vs_formation_env as vfe
from train.export import POLICY_SUFFIX, exported_beside
from train.policy import CheckpointError, LearnedPolicy, env_options, missing_extra, read_config
from vs_formation_env.config import Scenario, check_choice
from vs_formation_env.io import FolderError, folder_lock, replaced_folder, write_json, write_text
from vs_formation_env.metrics import TRAJECTORY_HASH
from vs_formation_env.mlp import MlpPolicy
from vs_formation_env.scenarios import (
    LEVELS,
    SPLITS,
    SWING_AMPLITUDE,
    SWING_PERIOD,
    TEST_SEEDS,
    parse_random_name,
    swinging,
)

from . import stats
from .evaluate import _interval, _num, _p_value, _Progress, check_out, check_policy, parse_seeds
from .jobs import CommaListParser, Job, UsageError
from .pool import add_workers_flag, check_workers, run_jobs

SCHEMA, SCHEMA_VERSION = "vs-formation-env/suite", 1

#: The suite's levels, in table order: the random-field levels (one field per test seed) and the
#: paper's sets (a fixed scenario, one run each), each the registered scenario of that name.
RANDOM_LEVELS = tuple(LEVELS)
PAPER_LEVELS = {"paper_set1": "paper_set1", "paper_set2": "paper_set2", "paper_set3": "paper_set3_n3"}
SUITE_LEVELS = RANDOM_LEVELS + tuple(PAPER_LEVELS)
#: The scripted policies of the default suite; ``c1`` and ``zero`` are the score's two references.
SCRIPTED = ("c1", "c1_escape", "c2", "zero")
REFERENCE, FLOOR = "c1", "zero"
#: The policies the probability of improvement is taken over.
IMPROVEMENT_OVER = ("c1", "c1_escape")
#: Normalised scores are clipped to this range (a singular C2 run, F ~ 1e25, scores about -1e23 in
#: the linear form and -27 in the log form on the medium level).
SCORE_RANGE = (-10.0, 10.0)
#: The forms of the normalised score (``--score``; :func:`normalised_score`), the default first.
SCORES = ("log", "linear")
#: How each form is written in suite.md.
SCORE_FORMULAS = {
    "log": "ln(F_zero / F) / ln(F_zero / F_c1)",
    "linear": "(F_zero - F) / (F_zero - F_c1)",
}
#: ``--quick``: the first test seeds only.
QUICK_SEEDS = TEST_SEEDS[:10]
#: Thresholds of the performance profiles (normalised score).
PROFILE_TAUS = tuple(np.round(np.linspace(-1.0, 5.0, 121), 10).tolist())
#: The folder of the shipped models (present in a checkout of the repository).
MODELS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models")
#: The metrics kept per run of a robustness point, with its ``trajectory_hash`` (a suite run keeps all).
ROBUSTNESS_METRICS = ("f_obj_integral", "completed", "completion_time", "collisions", "trapped_robots")


# ---- the robustness axes ---------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Axis:
    """One disturbance swept by ``--robustness``: its severity points, the first of them off.

    :param fields: ``(severity, scenario) -> the Scenario fields it sets``; ``{}`` for off, so that
        the first point is the paper's world bit for bit.
    """

    name: str
    label: str
    unit: str
    points: tuple
    fields: Callable[[float | None, Scenario], dict]
    doc: str

    def show(self, value) -> str:
        """A severity for a table: ``off`` for the first point, else the value and its unit."""
        if value == self.points[0]:
            return "off"
        return f"{value:g} {self.unit}".strip()


#: Stream of the failure draws of :data:`ROBUSTNESS_AXES` (distinct from the package's noise streams).
FAILURE_STREAM = 0x5F41_1ED5
#: The swing amplitude of the obstacle-speed axis: the middle of the dynamic level's, m.
SWING_OF_SPEED = float(np.mean(SWING_AMPLITUDE))
#: The dynamic level's fastest swing (largest amplitude over shortest period), peak m/s: 0.84.
DYNAMIC_PEAK_SPEED = 2 * math.pi * SWING_AMPLITUDE[1] / SWING_PERIOD[0]


def _delay(ms, sc: Scenario) -> dict:
    return {"actuation_delay": round(ms * 1e-3 / sc.dt)} if ms else {}


def _sensing_noise(sigma, sc: Scenario) -> dict:
    return {"sensing_noise": sigma, "c1_sensing": "sensed"} if sigma else {}


def _sensing_range(reach, sc: Scenario) -> dict:
    return {} if reach is None else {"sensing_range": reach, "c1_sensing": "sensed"}


def _actuation_noise(sigma, sc: Scenario) -> dict:
    return {"actuation_noise_mul": sigma, "actuation_noise_add": sigma / 2} if sigma else {}


def _failures(share, sc: Scenario) -> dict:
    """Robot i fails at t_i if u_i < share, (u_i, t_i / s_end) uniform draws of the seed's own
    generator: the same draws at every share, so a higher share fails a superset of robots."""
    if not share:
        return {}
    draws = np.random.default_rng([int(sc.meta["seed"]), FAILURE_STREAM]).random((sc.n_robots, 2))
    out = tuple((i, float(t * sc.path.s_end)) for i, (u, t) in enumerate(draws) if u < share)
    return {"failures": out} if out else {}


def _obstacle_speed(speed, sc: Scenario) -> dict:
    """Every obstacle swings across the path at its nearest point (as the dynamic level's moving
    ones do), amplitude :data:`SWING_OF_SPEED`, phase 0, with the peak speed ``speed``."""
    if not speed:
        return {}
    period = 2 * math.pi * SWING_OF_SPEED / speed
    return {"obstacles": tuple(swinging(o, sc.path, SWING_OF_SPEED, period, 0.0) for o in sc.obstacles)}


#: The robustness axes, each from off to the largest setting docs/beyond_the_paper.md documents,
#: on the medium level. Defined here once; docs/suite.md shows this table.
ROBUSTNESS_AXES = (
    Axis(
        "actuation_delay",
        "actuation delay (ms)",
        "ms",
        (0, 10, 20, 30, 50, 100),
        _delay,
        "actuation_delay in control periods of 10 ms: 0 to 10 periods",
    ),
    Axis(
        "sensing_noise",
        "sensing noise std (m)",
        "m",
        (0.0, 0.01, 0.02, 0.03, 0.04, 0.05),
        _sensing_noise,
        "sensing_noise, with c1_sensing = sensed (C1 senses the same noisy positions)",
    ),
    Axis(
        "sensing_range",
        "sensing range (m)",
        "m",
        (None, 2.0, 1.0, 0.5, 0.3, 0.2),
        _sensing_range,
        "sensing_range from unlimited down to 0.2 m, with c1_sensing = sensed",
    ),
    Axis(
        "actuation_noise",
        "actuation noise std (multiplicative; additive half)",
        "",
        (0.0, 0.02, 0.04, 0.06, 0.08, 0.1),
        _actuation_noise,
        "actuation_noise_mul = sigma and actuation_noise_add = sigma / 2 (up to 0.1 and 0.05)",
    ),
    Axis(
        "failure_rate",
        "share of robots that fail",
        "",
        (0.0, 0.1, 0.2, 0.3, 0.4, 0.5),
        _failures,
        "each robot fails with this probability, at a uniform time in the path's nominal duration",
    ),
    Axis(
        "obstacle_speed",
        "obstacle peak speed (m/s)",
        "m/s",
        (0.0, 0.1, 0.2, 0.4, 0.6, round(DYNAMIC_PEAK_SPEED, 2)),
        _obstacle_speed,
        "every obstacle swings across the path (0.55 m amplitude); the last point is the dynamic level's fastest swing",
    ),
)
AXES = {a.name: a for a in ROBUSTNESS_AXES}
#: The level the robustness axes are swept on.
ROBUSTNESS_LEVEL = "medium"


# ---- policies ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Entry:
    """A policy of the suite: a registered or ``module:callable`` spec, or a model."""

    name: str
    kind: str  # "scripted" (registered), "callable" (module:callable) or "model"
    spec: str
    #: a model's number of robots (None: any) and the level it was trained on (None: none of the suite's)
    n_robots: int | None = None
    trained_level: str | None = None
    factory: Callable | None = dataclasses.field(default=None, compare=False)

    def fits(self, level: str) -> bool:
        return self.n_robots is None or self.n_robots == level_robots(level)

    def outside(self, level: str) -> bool:
        """Whether ``level`` is one a model was not trained on (scripted policies: never)."""
        return self.kind == "model" and level != self.trained_level

    def describe(self) -> dict:
        return {
            "name": self.name,
            "kind": self.kind,
            "spec": self.spec,
            "n_robots": self.n_robots,
            "trained_level": self.trained_level,
        }


def level_robots(level: str) -> int:
    if level in LEVELS:
        return LEVELS[level].n_robots
    return vfe.get_scenario(PAPER_LEVELS[level]).n_robots


def _model_files(path: str) -> tuple[str, str]:
    """``(stem of the exported policy, the model path its config is found by)`` of ``--model PATH``."""
    if os.path.isdir(path) and os.path.isfile(os.path.join(path, "model.zip")):
        path = os.path.join(path, "model.zip")  # a train.residual_ppo run folder
    for ext in (".npz", ".json"):
        if path.endswith(POLICY_SUFFIX + ext):
            stem = path[: -len(ext)]
            if not (os.path.isfile(stem + ".npz") and os.path.isfile(stem + ".json")):
                raise UsageError(f"--model {path!r}: needs both {stem}.npz and {stem}.json")
            return stem, stem[: -len(POLICY_SUFFIX)] + ".zip"
    if path.endswith(".zip"):
        if not os.path.isfile(path):
            raise UsageError(f"--model {path!r} does not exist")
        stem = exported_beside(path)
        if stem is None:
            raise UsageError(
                f"--model {path!r} has no exported policy beside it; write it with "
                f"python -m train.export --model {path} (the suite runs exported policies, without torch)"
            )
        return stem, path
    raise UsageError(
        f"--model {path!r} must be a model .zip with its exported policy beside it, a <name>.policy.npz, "
        "or a train.residual_ppo run folder"
    )


def load_model(path: str, name: str | None = None) -> Entry:
    """The suite's entry of a trained model (see :func:`_model_files`), checked against its config:
    the level it was trained on, its number of robots, its observation size."""
    stem, model_path = _model_files(path)
    try:
        config = read_config(model_path)
        options = env_options(config)
        mlp = MlpPolicy.load(stem)
    except (CheckpointError, ValueError, TypeError, KeyError) as exc:
        raise UsageError(f"--model {path!r}: {exc}") from None
    if name is None:
        base = os.path.basename(model_path)[: -len(".zip")]
        name = os.path.basename(os.path.dirname(os.path.abspath(model_path))) if base == "model" else base
    trained = config.get("scenario")
    try:
        parsed = parse_random_name(trained)
        level = parsed.level if parsed is not None else (trained if trained in PAPER_LEVELS else None)
        n_robots = LEVELS[parsed.level].n_robots if parsed is not None else vfe.get_scenario(trained).n_robots
    except (ValueError, TypeError):
        raise UsageError(f"--model {path!r} was trained on {trained!r}, a scenario the suite cannot build") from None
    centralised = bool(config.get("centralised", False))
    need = options.layout.size * (n_robots if centralised else 1)
    if mlp.obs_size != need:
        raise UsageError(
            f"--model {path!r}: its policy takes {mlp.obs_size} inputs, but its config's task gives "
            f"{need} ({n_robots} robots, {'centralised' if centralised else 'per robot'})"
        )
    overrides = config.get("scenario_overrides", {"dt": config.get("dt", 0.01)})
    if level in PAPER_LEVELS:
        reference = vfe.get_scenario(PAPER_LEVELS[level])
    else:  # a random level's field (none of the suite's: a plain one) holds the fields it trains on
        reference = vfe.random_field(level or "easy", TEST_SEEDS[0], "test")
    changed = {k: v for k, v in overrides.items() if getattr(reference, k, v) != v}
    if changed:
        raise UsageError(
            f"--model {path!r} was trained with scenario fields {changed} that differ from the suite's worlds; "
            "the suite compares every policy on the same worlds"
        )

    factory = functools.partial(LearnedPolicy, mlp, options, centralised, name)  # pickles: runs in a worker
    return Entry(name, "model", os.path.relpath(stem + ".npz"), n_robots, level, factory)


def shipped_models(say=print) -> list[Entry]:
    """Every model under :data:`MODELS_DIR` with its exported policy and config (a model without
    its exported policy is skipped, said to ``say``)."""
    entries, seen = [], set()
    for meta in sorted(glob.glob(os.path.join(MODELS_DIR, "*" + POLICY_SUFFIX + ".json"))):
        entries.append(load_model(meta[: -len(".json")] + ".npz"))
        seen.add(meta[: -len(POLICY_SUFFIX + ".json")])
    for zipped in sorted(glob.glob(os.path.join(MODELS_DIR, "*.zip"))):
        if zipped[: -len(".zip")] not in seen:
            say(f"note: {os.path.relpath(zipped)} has no exported policy (python -m train.export), not in the suite")
    return entries


# ---- cells: one (level, setting, seed) world each ---------------------------------------------
@dataclasses.dataclass(frozen=True)
class Cell:
    """One world of the suite: a level's seed, with a robustness setting or none."""

    level: str
    seed: int
    scenario: Scenario
    option: str | None = None
    severity: float | None = None


def level_cells(level: str, seeds: list[int]) -> list[Cell]:
    if level in PAPER_LEVELS:
        return [Cell(level, 0, vfe.get_scenario(PAPER_LEVELS[level]))]
    return [Cell(level, s, vfe.random_field(level, s, "test")) for s in seeds]


def robustness_cells(seeds: list[int]) -> list[Cell]:
    """Every axis's points after the first (the first, off, is the plain level's cell)."""
    out = []
    for s in seeds:
        plain = vfe.random_field(ROBUSTNESS_LEVEL, s, "test")
        for axis in ROBUSTNESS_AXES:
            for value in axis.points[1:]:
                fields = axis.fields(value, plain)
                out.append(Cell(ROBUSTNESS_LEVEL, s, plain.replace(**fields) if fields else plain, axis.name, value))
    return out


@dataclasses.dataclass
class Plan:
    levels: list[str]
    seeds: list[int]
    entries: list[Entry]
    robustness: bool
    quick: bool


def parse_levels(text: str | None) -> list[str]:
    if text is None:
        return list(SUITE_LEVELS)
    levels = [t.strip() for t in text.split(",")]
    for lv in levels:
        if lv not in SUITE_LEVELS:
            raise UsageError(f"--levels: unknown level {lv!r}; levels: {', '.join(SUITE_LEVELS)}")
    if len(set(levels)) != len(levels):
        raise UsageError(f"--levels names a level twice: {text!r}")
    return [lv for lv in SUITE_LEVELS if lv in levels]


def make_plan(args, say=print) -> Plan:
    """The suite a command line asks for, every input checked (UsageError) before anything runs."""
    levels = parse_levels(args.levels)
    if args.quick and args.seeds is not None:
        raise UsageError("--quick takes the first 10 test seeds; give --quick or --seeds, not both")
    seeds = list(QUICK_SEEDS) if args.quick else parse_seeds(args.seeds) or list(TEST_SEEDS)
    lo, hi = SPLITS["test"]
    if not all(lo <= s < hi for s in seeds):
        raise UsageError(f"--seeds must be test seeds, in [{lo}, {hi}) (the documented ones: 1000000-1000099)")
    entries = [Entry(n, "scripted", n) for n in ((REFERENCE, FLOOR) if args.no_defaults else SCRIPTED)]
    for spec in args.policy or []:
        check_policy(spec)
        entries.append(Entry(spec, "scripted" if ":" not in spec else "callable", spec))
    models = [] if args.no_defaults else shipped_models(say)
    models += [load_model(p) for p in args.model or []]
    for m in models:
        if not any(m.fits(lv) for lv in levels):
            fitting = [lv for lv in SUITE_LEVELS if m.fits(lv)]
            raise UsageError(
                f"--model {m.spec!r} is for {m.n_robots} robots; none of the levels {', '.join(levels)} has "
                f"{m.n_robots} ({', '.join(fitting)} {'has' if len(fitting) == 1 else 'have'})"
            )
    entries += models
    names = [e.name for e in entries]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise UsageError(f"policy {twice[0]!r} is in the suite twice (--policy or --model, or a shipped model)")
    return Plan(levels, seeds, entries, args.robustness, args.quick)


def plan_jobs(plan: Plan) -> list[tuple[Job, list[Cell], Entry]]:
    """One batched job per (policy, number of robots): every world of the suite that policy runs
    (a model: the levels with its number of robots), the robustness points beside its level."""
    cells = [c for lv in plan.levels for c in level_cells(lv, plan.seeds)]
    if plan.robustness:
        if ROBUSTNESS_LEVEL not in plan.levels:  # the off point of every axis
            cells += level_cells(ROBUSTNESS_LEVEL, plan.seeds)
        cells += robustness_cells(plan.seeds)
    jobs = []
    for entry in plan.entries:
        mine = [c for c in cells if entry.fits(c.level)]
        for n in sorted({c.scenario.n_robots for c in mine}):
            group = [c for c in mine if c.scenario.n_robots == n]
            names = list(dict.fromkeys(c.level for c in group if c.option is None))
            settings = sum(1 for c in group if c.option is not None)
            label = ", ".join(names) + (f" + {settings} robustness runs" if settings else "")
            scs, seeds = [c.scenario for c in group], [c.seed for c in group]
            job = Job(label, scs, seeds, entry.name, "mixed", scs[0].dt, factory=entry.factory, record=())
            jobs.append((job, group, entry))
    return jobs


class _Ticker(_Progress):
    """``baselines.evaluate``'s progress line; off a terminal it also says the simulated time at
    each quarter of a job's horizon (a suite job can take minutes)."""

    def __call__(self, n: int, job: Job) -> None:
        self.quarter = 0
        super().__call__(n, job)

    def tick(self, t: float, horizon: float) -> None:
        if self.tty:
            return super().tick(t, horizon)
        if horizon > 0 and t >= (self.quarter + 1) * horizon / 4:
            self.quarter = int(4 * t / horizon)
            print(f"    t = {t:.0f} of at most {horizon:.0f} s", file=sys.stderr, flush=True)


def run_plan(plan: Plan, quiet: bool = False, workers: int = 1) -> list[dict]:
    """Run every job of ``plan``, ``workers`` processes at once (:func:`baselines.pool.run_jobs`);
    returns the suite's run records (see :data:`SUITE_SCHEMA`)."""
    jobs = plan_jobs(plan)
    bar = None if quiet else _Ticker(len(jobs))
    results = run_jobs([job for job, _, _ in jobs], [False] * len(jobs), workers, bar)
    records = []
    for (runs, _, _), (_, cells, entry) in zip(results, jobs, strict=True):
        for run, cell in zip(runs, cells, strict=True):
            keep = run["metrics"] if cell.option is None else (*ROBUSTNESS_METRICS, TRAJECTORY_HASH)
            records.append(
                {
                    "policy": entry.name,
                    "level": cell.level,
                    "option": cell.option,
                    "severity": cell.severity,
                    "seed": cell.seed,
                    "n_robots": run["n_robots"],
                    "law": cell.scenario.path_law,
                    "dt": cell.scenario.dt,
                    "metrics": {k: run["metrics"][k] for k in keep},
                }
            )
    return records


# ---- scores ----------------------------------------------------------------------------------
def normalised_score(f, f_zero, f_c1, kind: str = "log") -> tuple[float | None, str]:
    """``(score, status)`` of a run's F_obj integral ``f`` against the same seed's references:
    ``f_zero`` of ``zero`` (standing still) and ``f_c1`` of ``c1`` (the paper's controller). Both
    forms give 0 to standing still and 1 to C1, and more to less F_obj:

    * ``"log"`` (the default): ``ln(f_zero / f) / ln(f_zero / f_c1)``, the share of C1's
      improvement over standing still in orders of magnitude. Halving C1's F_obj adds
      ``ln 2 / ln(f_zero / f_c1)`` (0.38 on the medium level, where standing still costs about six
      times C1's F_obj), whatever the level's scale.
    * ``"linear"``: ``(f_zero - f) / (f_zero - f_c1)``, the share of C1's improvement in F_obj
      itself. Above 1 it is bounded by ``f_zero / (f_zero - f_c1)`` (1.2 on medium): it compresses
      what a policy better than C1 gains into a few hundredths.

    Clipped to :data:`SCORE_RANGE` (status ``"clipped"`` when that changed it, or when ``f`` is
    missing or not finite: the range's low end). A seed where C1 does no better than standing still
    (``f_zero <= f_c1``, which includes a zero denominator, or a reference that is not finite, or for
    the log form ``f_c1 <= 0``) has no scale: ``(None, "no_scale")``.
    """
    check_choice("score", kind, SCORES)
    low, high = SCORE_RANGE
    if not (_finite(f_zero) and _finite(f_c1)) or f_zero <= f_c1 or (kind == "log" and f_c1 <= 0.0):
        return None, "no_scale"
    if not _finite(f):
        return low, "clipped"
    if kind == "log":
        if f <= 0.0:  # no cost at all: infinitely many orders of magnitude below C1's
            return high, "clipped"
        raw = math.log(f_zero / f) / math.log(f_zero / f_c1)
    else:
        raw = (f_zero - f) / (f_zero - f_c1)
    if not math.isfinite(raw) or raw < low or raw > high:
        return (low if not math.isfinite(raw) or raw < low else high), "clipped"
    return raw, "scored"


def _finite(x) -> bool:
    return x is not None and not isinstance(x, bool) and math.isfinite(x)


def _key(r: dict) -> tuple:
    return (r["policy"], r["level"], r["option"], r["severity"], r["seed"])


def score_runs(records: list[dict], kind: str = "log") -> None:
    """Give every record its ``score`` and ``status`` (:func:`normalised_score` of form ``kind``), in place, against
    the ``c1`` and ``zero`` runs on the same seed of the same level (a robustness point: of its
    level's off point, the paper's world). A run without both references is a UsageError."""
    f = {_key(r): r["metrics"]["f_obj_integral"] for r in records}
    for r in records:
        refs = [f.get((who, r["level"], None, None, r["seed"]), "missing") for who in (FLOOR, REFERENCE)]
        if "missing" in refs:
            missing = [who for who, v in zip((FLOOR, REFERENCE), refs, strict=True) if v == "missing"]
            raise UsageError(
                f"policy {r['policy']!r} on {r['level']} seed {r['seed']} has no {' or '.join(missing)} run on the "
                "same seed to be scored against"
            )
        r["score"], r["status"] = normalised_score(r["metrics"]["f_obj_integral"], refs[0], refs[1], kind)


# ---- the summary ------------------------------------------------------------------------------
def _ci(lo, hi) -> list[float]:
    return [float(lo), float(hi)]


def summarise(entries: list[Entry], records: list[dict], levels: list[str], reps: int = stats.N_BOOTSTRAP) -> dict:
    """Every table and figure's numbers from scored run records: per level and over the levels,
    the probability of improvement, the performance profiles, the Wilcoxon tests, robustness."""
    main = [r for r in records if r["option"] is None and r["level"] in levels]
    by = {}  # (policy, level) -> {seed: record}
    for r in main:
        by.setdefault((r["policy"], r["level"]), {})[r["seed"]] = r
    info = {}
    for lv in levels:
        seeds = sorted({r["seed"] for r in main if r["level"] == lv})
        ref = by.get((REFERENCE, lv), {})
        info[lv] = {
            "kind": "paper" if lv in PAPER_LEVELS else "random",
            "n_robots": level_robots(lv),
            "seeds": seeds,
            "no_scale_seeds": [s for s in seeds if s in ref and ref[s]["status"] == "no_scale"],
        }
    per_level, overall, strata_of = {}, {}, {}
    for e in entries:
        ran = [lv for lv in levels if (e.name, lv) in by]
        strata, kept = [], []
        for lv in ran:
            runs = by[(e.name, lv)]
            scored = [runs[s] for s in sorted(runs) if runs[s]["status"] != "no_scale"]
            fs = [runs[s]["metrics"]["f_obj_integral"] for s in sorted(runs)]
            cell = {
                "n_seeds": len(runs),
                "n_scored": len(scored),
                "clipped": sum(r["status"] == "clipped" for r in scored),
                "f_obj_mean": float(np.mean(fs)) if fs and all(_finite(x) for x in fs) else None,
                "outside_training": e.outside(lv),
            }
            if scored:
                strata.append(np.array([r["score"] for r in scored]))
                kept.append(lv)
            per_level.setdefault(e.name, {})[lv] = cell
        strata_of[e.name] = (kept, strata)
        if not strata:
            continue
        point, lo, hi = stats.stratified_ci(strata, stats.aggregates, reps=reps)
        k = len(stats.AGGREGATES)
        for j, lv in enumerate(kept):
            per_level[e.name][lv].update(iqm=float(point[k + j]), iqm_ci95=_ci(lo[k + j], hi[k + j]))
        overall[e.name] = {
            "levels": kept,
            "n_runs": int(sum(len(s) for s in strata)),
            "clipped": int(sum(per_level[e.name][lv]["clipped"] for lv in kept)),
            "outside_training": any(e.outside(lv) for lv in kept),
            **{a: {"value": float(point[i]), "ci95": _ci(lo[i], hi[i])} for i, a in enumerate(stats.AGGREGATES)},
        }
    return {
        "levels": info,
        "per_level": per_level,
        "overall": overall,
        "probability_of_improvement": _improvements(entries, by, levels, reps),
        "performance_profiles": _profiles(strata_of, reps),
        "wilcoxon": _wilcoxon(entries, by, levels),
        "robustness": _robustness(entries, records, reps),
    }


def _scored_pairs(by: dict, x: str, y: str, levels: list[str]) -> tuple[list[str], list, list]:
    """Per level both ran, the two policies' scores on the seeds both were scored on, in seed order."""
    kept, xs, ys = [], [], []
    for lv in levels:
        a, b = by.get((x, lv)), by.get((y, lv))
        if not a or not b:
            continue
        seeds = sorted(s for s in set(a) & set(b) if a[s]["status"] != "no_scale")
        if seeds:
            kept.append(lv)
            xs.append(np.array([a[s]["score"] for s in seeds]))
            ys.append(np.array([b[s]["score"] for s in seeds]))
    return kept, xs, ys


def _improvements(entries, by, levels, reps) -> list[dict]:
    out = []
    names = [e.name for e in entries]
    for over in (o for o in IMPROVEMENT_OVER if o in names):
        for e in entries:
            if e.name == over:
                continue
            kept, xs, ys = _scored_pairs(by, e.name, over, levels)
            if not kept:
                continue
            point, lo, hi = stats.stratified_ci(stats.paired_improvement(xs, ys), stats.mean_of_levels, reps=reps)
            out.append(
                {
                    "policy": e.name,
                    "over": over,
                    "levels": kept,
                    "n_runs": int(sum(len(x) for x in xs)),
                    "paired": float(point[0]),
                    "paired_ci95": _ci(lo[0], hi[0]),
                    "unpaired": stats.unpaired_improvement(xs, ys),
                    "outside_training": any(e.outside(lv) for lv in kept),
                }
            )
    return out


def _profiles(strata_of: dict, reps: int) -> dict:
    taus = np.array(PROFILE_TAUS)
    out = {"tau": list(PROFILE_TAUS), "policies": {}}
    for name, (kept, strata) in strata_of.items():
        if strata:
            point, lo, hi = stats.stratified_ci(strata, stats.profile(taus), reps=reps)
            out["policies"][name] = {
                "levels": kept,
                "n_runs": int(sum(len(s) for s in strata)),
                "fraction": point.tolist(),
                "ci95": [lo.tolist(), hi.tolist()],
            }
    return out


def _wilcoxon(entries, by, levels) -> list[dict]:
    """The paired test per level on the raw F_obj integral (``baselines.stats.paired_comparison``),
    every seed counted, against ``c1`` and ``c1_escape``."""
    out = []
    names = [e.name for e in entries]
    for lv in levels:
        for base in (o for o in IMPROVEMENT_OVER if o in names):
            b = by.get((base, lv))
            for e in entries:
                a = by.get((e.name, lv))
                if e.name == base or not a or not b:
                    continue
                seeds = sorted(set(a) & set(b))
                f = [[m[s]["metrics"]["f_obj_integral"] for s in seeds] for m in (a, b)]
                out.append(
                    {
                        "level": lv,
                        "policy": e.name,
                        "baseline": base,
                        "n_seeds": len(seeds),
                        "collision_runs": [sum(m[s]["metrics"]["collisions"] > 0 for s in seeds) for m in (a, b)],
                        "f_obj_integral": stats.paired_comparison(f[0], f[1]),
                    }
                )
    return out


def _robustness(entries, records, reps) -> dict | None:
    """Per policy and robustness point: the IQM of the score over the level's seeds (those with a
    scale), with rliable's stratified bootstrap per point; None without robustness runs."""
    if not any(r["option"] is not None for r in records):
        return None
    settings = [(None, None)] + [(a.name, v) for a in ROBUSTNESS_AXES for v in a.points[1:]]
    cells = []
    for e in entries:
        runs = {
            (r["option"], r["severity"], r["seed"]): r
            for r in records
            if r["policy"] == e.name and r["level"] == ROBUSTNESS_LEVEL
        }
        seeds = sorted({s for (o, v, s) in runs if o is not None})
        seeds = [s for s in seeds if all((o, v, s) in runs for o, v in settings)]
        seeds = [s for s in seeds if runs[(None, None, s)]["status"] != "no_scale"]
        if not seeds:
            continue
        table = np.array([[runs[(o, v, s)]["score"] for o, v in settings] for s in seeds])
        point, lo, hi = stats.column_ci(table, reps=reps)
        for j, (o, v) in enumerate(settings):
            rows = [runs[(o, v, s)] for s in seeds]
            fs = [r["metrics"]["f_obj_integral"] for r in rows]
            cells.append(
                {
                    "policy": e.name,
                    "option": o,
                    "severity": v,
                    "n": len(seeds),
                    "iqm": float(point[j]),
                    "iqm_ci95": _ci(lo[j], hi[j]),
                    "clipped": sum(r["status"] == "clipped" for r in rows),
                    "collision_runs": sum(r["metrics"]["collisions"] > 0 for r in rows),
                    "f_obj_mean": float(np.mean(fs)) if all(_finite(x) for x in fs) else None,
                    "outside_training": e.outside(ROBUSTNESS_LEVEL),
                }
            )
    return {
        "level": ROBUSTNESS_LEVEL,
        "axes": [
            {"name": a.name, "label": a.label, "unit": a.unit, "points": list(a.points), "doc": a.doc}
            for a in ROBUSTNESS_AXES
        ],
        "cells": cells,
    }


def marl_eval_layout(records: list[dict]) -> dict:
    """The scores in marl-eval's raw-data layout: environment -> task -> algorithm -> run ->
    ``absolute_metrics`` -> metric -> one value per evaluation episode (here: per seed with a
    scale, in seed order). Tasks: the levels, and ``medium/<option>=<severity>`` for robustness."""
    env: dict = {}
    for r in sorted(records, key=lambda r: (r["level"], str(r["option"]), str(r["severity"]), r["seed"])):
        if r["status"] == "no_scale":
            continue
        task = r["level"] if r["option"] is None else f"{r['level']}/{r['option']}={r['severity']}"
        metrics = env.setdefault(task, {}).setdefault(r["policy"], {}).setdefault("run_0", {})
        metrics = metrics.setdefault("absolute_metrics", {"normalised_score": [], "f_obj_integral": []})
        metrics["normalised_score"].append(r["score"])
        metrics["f_obj_integral"].append(r["metrics"]["f_obj_integral"])
    return {"vs_formation_env": env}


_NUMBER = {"type": ["number", "null"]}
_PAIR = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_AGG = {"type": "object", "required": ["value", "ci95"], "properties": {"value": {"type": "number"}, "ci95": _PAIR}}

#: The schema of ``suite.json`` (JSON Schema draft 2020-12); docs/suite.md describes each part.
SUITE_SCHEMA = {
    "type": "object",
    "required": ["schema", "version", "config", "policies", "runs", "summary", "marl_eval"],
    "properties": {
        "schema": {"const": SCHEMA},
        "version": {"const": SCHEMA_VERSION},
        "config": {"type": "object", "required": ["quick", "seeds", "levels", "score_range", "bootstrap"]},
        "policies": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["name", "kind", "spec", "n_robots", "trained_level"],
                "properties": {"kind": {"enum": ["scripted", "callable", "model"]}},
            },
        },
        "runs": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["policy", "level", "option", "severity", "seed", "n_robots", "metrics", "score", "status"],
                "properties": {
                    "level": {"enum": list(SUITE_LEVELS)},
                    "option": {"type": ["string", "null"]},
                    "seed": {"type": "integer"},
                    "score": _NUMBER,
                    "status": {"enum": ["scored", "clipped", "no_scale"]},
                    "metrics": {"type": "object", "required": ["f_obj_integral", "collisions"]},
                },
            },
        },
        "summary": {
            "type": "object",
            "required": [
                "levels",
                "per_level",
                "overall",
                "probability_of_improvement",
                "performance_profiles",
                "wilcoxon",
                "robustness",
            ],
            "properties": {
                "overall": {
                    "type": "object",
                    "additionalProperties": {
                        "type": "object",
                        "required": ["levels", "n_runs", "clipped", "iqm", "median", "mean"],
                        "properties": {"iqm": _AGG, "median": _AGG, "mean": _AGG},
                    },
                },
                "probability_of_improvement": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "required": ["policy", "over", "levels", "n_runs", "paired", "paired_ci95", "unpaired"],
                    },
                },
                "robustness": {"type": ["object", "null"]},
            },
        },
        "marl_eval": {"type": "object"},
    },
}


# ---- writing ----------------------------------------------------------------------------------
def document(config: dict, entries: list[Entry], records: list[dict]) -> dict:
    """``suite.json``: the config, the policies, every scored run, the summary and marl-eval's layout."""
    levels = [lv for lv in SUITE_LEVELS if lv in config["levels"]]
    return {
        "schema": SCHEMA,
        "version": SCHEMA_VERSION,
        "config": config,
        "policies": [e.describe() for e in entries],
        "runs": records,
        "summary": summarise(entries, records, levels, reps=config["bootstrap"]["reps"]),
        "marl_eval": marl_eval_layout(records),
    }


def _iv(x: dict | None, digits: int = 3) -> str:
    return "-" if x is None else f"{_num(x['value'], digits)} {_interval(x['ci95'])}"


def suite_markdown(doc: dict, figures: list[str]) -> str:
    """``suite.md``: the policy x level table first, then the probability of improvement, robustness,
    the aggregates, the Wilcoxon tests and the figures; every number with its run count."""
    s, cfg = doc["summary"], doc["config"]
    levels = list(s["levels"])
    names = [p["name"] for p in doc["policies"]]
    low, high = cfg["score_range"]
    n_seeds = len(cfg["seeds"])
    lines = ["# The task suite: every policy on one scale, the paper's controller = 1\n"]
    if cfg["quick"]:
        lines.append(
            f"**Quick run (`--quick`): {n_seeds} test seeds per random level, not the documented 100; "
            "the intervals are wide and the table is a smoke test, not a result to cite.**\n"
        )
    formula = SCORE_FORMULAS[cfg.get("score", "linear")]  # a suite.json from before the log form: linear
    lines.append(
        f"Normalised score of a run: {formula} on its seed, where F is the run's F_obj "
        f"integral and F_zero, F_c1 those of `zero` (standing still) and `c1` (the paper's controller) on the "
        f"same seed: 0 = standing still, 1 = C1, higher is better; clipped to [{low:g}, {high:g}]. Random levels: "
        f"test seeds {_seed_text(cfg['seeds'])} ({n_seeds} a level); the paper's sets: one run each (a fixed "
        "scenario). Intervals: 95% stratified bootstrap (rliable, each level's seeds resampled within it, "
        f"{cfg['bootstrap']['reps']} resamples, seed {cfg['bootstrap']['seed']}). Definitions: docs/suite.md.\n"
    )
    header = ["policy"] + [f"{lv} (n {len(s['levels'][lv]['seeds'])})" for lv in levels] + ["all levels"]
    lines.append("## Normalised score by level\n")
    lines.append(
        "Each cell: the IQM of the normalised score over the level's seeds, its 95% interval, and after `·` the "
        "mean raw F_obj integral over every seed of the level (lower is better). `all levels`: the IQM over "
        "every scored run of the levels the policy ran on (their count under Aggregates). † a level the "
        "model was not trained on; n/a: another number of robots.\n"
    )
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name in names:
        row = [f"`{name}`"]
        for lv in levels:
            c = s["per_level"].get(name, {}).get(lv)
            if c is None:
                row.append(f"n/a ({s['levels'][lv]['n_robots']} robots)")
                continue
            mark = "†" if c["outside_training"] else ""
            iqm = "-" if "iqm" not in c else f"{_num(c['iqm'], 3)}{mark} {_interval(c['iqm_ci95'])}"
            row.append(f"{iqm} · {_num(c['f_obj_mean'], 3)}")
        o = s["overall"].get(name)
        row.append(_iv(o and o["iqm"]) + ("†" if o and o["outside_training"] else ""))
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    notes = [
        f"{lv}: {len(v['no_scale_seeds'])} seed(s) without a scale (C1 no better than standing still: "
        f"{', '.join(map(str, v['no_scale_seeds']))}), left out of every policy's score there"
        for lv, v in s["levels"].items()
        if v["no_scale_seeds"]
    ]
    if notes:
        lines.append("Seeds without a scale: " + "; ".join(notes) + ". Their raw F_obj is in the means.\n")

    lines.append("## Probability of improvement\n")
    lines.append(
        "Paired: P(the policy scores higher than the other on a seed), ties a half, the mean over seeds of each "
        "level averaged over the levels both ran, with its 95% stratified-bootstrap interval. Unpaired: "
        "rliable's `probability_of_improvement` (a run of one against an independent run of the other, "
        "Mann-Whitney), the literature's figure. Above 0.5: better more often than not.\n"
    )
    lines += ["| policy | over | paired P(X > Y) | unpaired | runs | levels |", "|---|---|---|---|---|---|"]
    for p in s["probability_of_improvement"]:
        mark = " †" if p["outside_training"] else ""
        lines.append(
            f"| `{p['policy']}`{mark} | `{p['over']}` | {_num(p['paired'], 3)} {_interval(p['paired_ci95'])} "
            f"| {_num(p['unpaired'], 3)} | {p['n_runs']} | {len(p['levels'])} |"
        )
    lines.append("")
    lines += _robustness_markdown(s["robustness"], names)

    lines.append("## Aggregates over the levels\n")
    lines.append(
        "rliable's IQM (25% trimmed mean of every scored run, levels pooled), median and mean (of the levels' "
        "mean scores), each with its 95% stratified-bootstrap interval; runs: scored runs (seeds with a scale); "
        f"clipped: runs whose score was clipped to [{low:g}, {high:g}] (singular or non-finite F_obj included).\n"
    )
    lines += ["| policy | IQM | median | mean | runs | levels | clipped runs |", "|---|---|---|---|---|---|---|"]
    for name in names:
        o = s["overall"].get(name)
        if o is None:
            continue
        mark = " †" if o["outside_training"] else ""
        lines.append(
            f"| `{name}`{mark} | {_iv(o['iqm'])} | {_iv(o['median'])} | {_iv(o['mean'])} | {o['n_runs']} "
            f"| {len(o['levels'])} | {o['clipped']} |"
        )
    lines.append("")

    lines.append("## Paired Wilcoxon test per level (raw F_obj)\n")
    lines.append(
        "On every seed of the level (seeds without a scale included): the ratio of mean F_obj integrals "
        "(policy / baseline, below 1 is better) with its 95% bootstrap interval over seeds "
        "(baselines/stats.py), the two-sided Wilcoxon signed-rank p of the paired differences, seeds better / "
        "worse, runs with a collision (policy vs baseline). A paper's set is one run: no test.\n"
    )
    lines += [
        "| level | policy | baseline | n | F_obj ratio of means | Wilcoxon p | better / worse | collision runs |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for w in s["wilcoxon"]:
        f = w["f_obj_integral"]
        p = _p_value(f.get("wilcoxon_p")) if w["n_seeds"] > 1 else "-"
        lines.append(
            f"| {w['level']} | `{w['policy']}` | `{w['baseline']}` | {w['n_seeds']} | "
            f"{_num(f.get('ratio_of_means'), 3)} {_interval(f.get('ratio_of_means_ci95'))} | "
            f"{p} | {f.get('better', 0)} / {f.get('worse', 0)} | "
            f"{w['collision_runs'][0]} vs {w['collision_runs'][1]} |"
        )
    lines.append("")
    if figures:
        lines.append("## Figures\n")
        lines += [f"![{f}]({f})" for f in figures]
        lines.append("")
    lines.append(f"Regenerate: `{cfg['command']}` (vs_formation_env {cfg['vs_formation_env']}).")
    return "\n".join(lines) + "\n"


def _robustness_markdown(rob: dict | None, names: list[str]) -> list[str]:
    if rob is None:
        return []
    cells = {(c["policy"], c["option"], c["severity"]): c for c in rob["cells"]}
    shown = [n for n in names if any(k[0] == n for k in cells)]
    n = max((c["n"] for c in rob["cells"]), default=0)
    lines = [
        "## Robustness\n",
        f"The {rob['level']} level's seeds with a scale ({n} a point), one disturbance at a time "
        "(`ROBUSTNESS_AXES`, docs/suite.md). Each cell: the IQM of the normalised score and its 95% "
        "interval, scored against the same seed's `zero` and `c1` runs in the paper's world (so C1's own "
        "score falls as the world departs from the paper); `off` is that world, one set of runs shared by "
        "every axis.\n",
        "| disturbance | severity | " + " | ".join(f"`{p}`" for p in shown) + " |",
        "|---|---|" + "---|" * len(shown),
    ]
    for axis in ROBUSTNESS_AXES:
        for v in axis.points:
            key = (None, None) if v == axis.points[0] else (axis.name, v)
            row = [axis.name, axis.show(v)]
            for p in shown:
                c = cells.get((p, *key))
                row.append(
                    "-"
                    if c is None
                    else f"{_num(c['iqm'], 3)}{'†' if c['outside_training'] else ''} {_interval(c['iqm_ci95'])}"
                )
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    return lines


def _seed_text(seeds: list[int]) -> str:
    seeds = sorted(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ",".join(map(str, seeds))


def write_figures(doc: dict, folder: str) -> list[str]:
    """The PNG figures of ``doc`` into ``folder``; returns their names."""
    from . import figures as figs

    plt = figs._plt()
    s = doc["summary"]
    names = [p["name"] for p in doc["policies"]]
    colours = {n: plt.get_cmap("tab10")(i % 10) for i, n in enumerate(names)}
    out = []

    def save(fig, name):
        fig.tight_layout()
        figs._save(fig, os.path.join(folder, name))
        plt.close(fig)
        out.append(name)

    prof = s["performance_profiles"]
    if prof["policies"]:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for n, p in prof["policies"].items():
            ax.plot(prof["tau"], p["fraction"], color=colours[n], label=f"{n} ({p['n_runs']} runs)")
            ax.fill_between(prof["tau"], p["ci95"][0], p["ci95"][1], color=colours[n], alpha=0.2, lw=0)
        for x in (0.0, 1.0):
            ax.axvline(x, color="0.5", ls=":", lw=0.8)
        ax.set(xlabel="normalised score tau (0 = standing still, 1 = C1)", ylabel="fraction of runs with score > tau")
        ax.set_title("Performance profiles, levels pooled (95% stratified-bootstrap bands)")
        ax.legend(fontsize=8)
        save(fig, "profiles.png")

    if s["overall"]:
        fig, axes = plt.subplots(1, 3, figsize=(11, 0.5 + 0.45 * len(s["overall"])), sharey=True)
        shown = list(s["overall"])
        floor = -1.0  # a value below is drawn at the edge, with its number (a clipped policy's -10)
        top = max(2.0, *(s["overall"][n][a]["ci95"][1] for n in shown for a in stats.AGGREGATES))
        for ax, agg in zip(axes, stats.AGGREGATES, strict=True):
            for y, n in enumerate(shown):
                v = s["overall"][n][agg]
                if v["ci95"][1] < floor:
                    ax.plot(floor, y, "<", color=colours[n], ms=8)
                    ax.annotate(f"{v['value']:.3g}", (floor, y), xytext=(8, 4), textcoords="offset points", fontsize=8)
                    continue
                lo, hi = max(v["ci95"][0], floor), v["ci95"][1]
                ax.errorbar(
                    max(v["value"], floor), y, xerr=[[v["value"] - lo], [hi - v["value"]]], fmt="o", color=colours[n]
                )
            ax.axvline(1.0, color="0.5", ls=":", lw=0.8)
            ax.axvline(0.0, color="0.5", ls=":", lw=0.8)
            ax.set_xlim(floor - 0.15, top + 0.1)
            ax.set_title(agg.upper() if agg == "iqm" else agg)
            ax.set_xlabel("normalised score (95% interval)")
        axes[0].set_yticks(range(len(shown)), shown)
        axes[0].invert_yaxis()
        save(fig, "aggregates.png")

    poi = s["probability_of_improvement"]
    if poi:
        overs = list(dict.fromkeys(p["over"] for p in poi))
        fig, axes = plt.subplots(1, len(overs), figsize=(5 * len(overs), 0.8 + 0.45 * max(len(names) - 1, 1)))
        axes = np.atleast_1d(axes)
        for ax, over in zip(axes, overs, strict=True):
            rows = [p for p in poi if p["over"] == over]
            for y, p in enumerate(rows):
                lo, hi = p["paired_ci95"]
                ax.errorbar(
                    p["paired"], y, xerr=[[p["paired"] - lo], [hi - p["paired"]]], fmt="o", color=colours[p["policy"]]
                )
            ax.axvline(0.5, color="0.5", ls=":", lw=0.8)
            ax.set_yticks(range(len(rows)), [p["policy"] for p in rows])
            ax.invert_yaxis()
            ax.set(xlim=(-0.02, 1.02), xlabel=f"P(policy beats {over} on a seed)", title=f"over {over}")
        save(fig, "improvement.png")

    rob = s["robustness"]
    if rob is not None:
        cells = {(c["policy"], c["option"], c["severity"]): c for c in rob["cells"]}
        shown = [n for n in names if any(k[0] == n for k in cells)]

        def draw(ax, axis):
            xs = range(len(axis.points))
            for n in shown:
                rows = [cells.get((n, *((None, None) if v == axis.points[0] else (axis.name, v)))) for v in axis.points]
                if any(r is None for r in rows):
                    continue
                ax.plot(xs, [r["iqm"] for r in rows], "o-", color=colours[n], label=n, ms=3)
                ax.fill_between(
                    xs,
                    [r["iqm_ci95"][0] for r in rows],
                    [r["iqm_ci95"][1] for r in rows],
                    color=colours[n],
                    alpha=0.2,
                    lw=0,
                )
            ax.set_xticks(list(xs), [axis.show(v) for v in axis.points], fontsize=7)
            # linear where the policies differ (|score| <= 2), compressed towards the clip at -10,
            # where C2 and the collapses lie, so those do not flatten everything else
            ax.set_yscale("symlog", linthresh=2.0, linscale=1.0)
            ax.set_yticks([-10, -5, -2, -1, 0, 1, 2], ["-10", "-5", "-2", "-1", "0", "1", "2"])
            ax.axhline(1.0, color="0.5", ls=":", lw=0.8)
            ax.axhline(0.0, color="0.5", ls=":", lw=0.8)
            ax.set(xlabel=axis.label, ylabel="IQM normalised score (symlog below -2)")

        n = max((c["n"] for c in rob["cells"]), default=0)
        for axis in ROBUSTNESS_AXES:
            fig, ax = plt.subplots(figsize=(6, 4))
            draw(ax, axis)
            ax.set_title(f"{axis.name}: {rob['level']}, {n} seeds a point (95% bands)", fontsize=9)
            ax.legend(fontsize=7)
            save(fig, f"robustness_{axis.name}.png")
        fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
        for ax, axis in zip(axes.ravel(), ROBUSTNESS_AXES, strict=True):
            draw(ax, axis)
            ax.set_title(axis.name, fontsize=9)
        axes.ravel()[0].legend(fontsize=7)
        fig.suptitle(f"Robustness: IQM normalised score along each disturbance ({rob['level']}, {n} seeds a point)")
        save(fig, "robustness.png")
    return out


# ---- reading earlier results ------------------------------------------------------------------
SUITE_FILES = ("suite.json", "suite.md")


def is_previous_suite(path: str) -> bool:
    """Whether the folder ``path`` holds a suite's output and nothing else (which a run may replace)."""
    if any(name not in SUITE_FILES and not name.endswith(".png") for name in os.listdir(path)):
        return False
    try:
        with open(os.path.join(path, "suite.json"), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and data.get("schema") == SCHEMA


def check_suite_out(path: str) -> None:
    """``--out`` can be replaced whole: missing, empty or a previous suite's output; else as
    ``baselines.evaluate``'s check (a file, an unwritable place)."""
    if os.path.isdir(path) and os.listdir(path):
        if not is_previous_suite(path):
            raise UsageError(
                f"output folder {path!r} holds files that are not a previous suite's; a run replaces its --out "
                "whole, so choose a new or empty folder"
            )
        return
    check_out(path)


def read_results(folders: list[str]) -> tuple[dict, list[Entry], list[dict]]:
    """``(config, entries, records)`` merged from the ``suite.json`` of each folder (``--from``)."""
    configs, entries, records = [], {}, {}
    for folder in folders:
        path = os.path.join(folder, "suite.json")
        if not os.path.isfile(path):
            other = (
                " (a baselines.evaluate folder: the suite reads only suite.json)"
                if os.path.isfile(os.path.join(folder, "results.json"))
                else ""
            )
            raise UsageError(f"--from {folder!r} holds no suite.json{other}")
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--from {folder!r}: suite.json cannot be read ({type(exc).__name__})") from None
        if not isinstance(data, dict) or data.get("schema") != SCHEMA or data.get("version") != SCHEMA_VERSION:
            found = (data.get("schema"), data.get("version")) if isinstance(data, dict) else (None, None)
            raise UsageError(
                f"--from {folder!r}: suite.json is schema {found[0]!r} version {found[1]!r}; this reads "
                f"{SCHEMA!r} version {SCHEMA_VERSION}"
            )
        try:
            configs.append(data["config"])
            for p in data["policies"]:
                e = Entry(p["name"], p["kind"], p["spec"], p["n_robots"], p["trained_level"])
                if entries.setdefault(e.name, e) != e:
                    raise UsageError(f"--from: policy {e.name!r} is another policy in {folder!r} ({e.spec!r})")
            for r in data["runs"]:
                r = {
                    k: r[k]
                    for k in ("policy", "level", "option", "severity", "seed", "n_robots", "law", "dt", "metrics")
                }
                if r["level"] not in SUITE_LEVELS or r["policy"] not in entries:
                    raise UsageError(
                        f"--from {folder!r}: a run of unknown level or policy ({r['level']!r}, {r['policy']!r})"
                    )
                old = records.setdefault(_key(r), r)
                if old["metrics"] != r["metrics"]:
                    raise UsageError(
                        f"--from: policy {r['policy']!r} on {r['level']} seed {r['seed']} has two different results "
                        f"(one in {folder!r}); merge results of one version"
                    )
        except (KeyError, TypeError):
            raise UsageError(
                f"--from {folder!r}: suite.json lacks a field of schema version {SCHEMA_VERSION}"
            ) from None
    seeds = sorted({s for c in configs for s in c["seeds"]})
    levels = [lv for lv in SUITE_LEVELS if any(lv in c["levels"] for c in configs)]
    config = {
        "quick": any(c["quick"] for c in configs),
        "seeds": seeds,
        "levels": levels,
        "robustness": any(c.get("robustness") for c in configs),
        "sources": [os.path.abspath(f) for f in folders],
        "ran_by": [c.get("command") for c in configs],  # the commands that ran the runs read here
    }
    return config, list(entries.values()), list(records.values())


# ---- the CLI ----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = CommaListParser(
        comma_flags=("--seeds", "--levels"),
        prog="python -m baselines.suite",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n\n", 1)[1],
    )
    ap.add_argument("--out", default="results/suite", help="output folder (default: results/suite)")
    ap.add_argument(
        "--policy", action="append", help="repeatable: one more policy, a registered name or module:callable"
    )
    ap.add_argument(
        "--model",
        action="append",
        help="repeatable: one more model (<name>.zip with its exported policy, or .policy.npz)",
    )
    ap.add_argument("--no-defaults", action="store_true", help="run only c1 and zero (the references) and those added")
    ap.add_argument("--levels", help=f"comma-separated, of {', '.join(SUITE_LEVELS)} (default: all)")
    ap.add_argument("--seeds", help="test seeds of the random levels, e.g. 1000000-1000019 (default: 1000000-1000099)")
    ap.add_argument(
        "--quick", action="store_true", help=f"the first {len(QUICK_SEEDS)} test seeds only (said in the output)"
    )
    ap.add_argument(
        "--robustness", action="store_true", help="also sweep every disturbance of ROBUSTNESS_AXES on medium"
    )
    ap.add_argument(
        "--from", dest="sources", nargs="+", metavar="DIR", help="read earlier suite folders instead of running"
    )
    ap.add_argument(
        "--score",
        choices=SCORES,
        default=SCORES[0],
        help="the normalised score's form: log, ln(F_zero/F) / ln(F_zero/F_c1), or linear, (F_zero - F) / "
        "(F_zero - F_c1); both 0 for standing still and 1 for C1 (default: log; docs/suite.md says why)",
    )
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_workers_flag(ap)
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    return ap


def main(argv=None) -> int:
    """The CLI: exit code 0, 2 for a usage error or a busy or unwritable ``--out`` (one line), 130 on
    Ctrl-C (one line saying whether ``--out`` holds the old set of files or this run's whole)."""
    args = build_parser().parse_args(argv)
    state = {"written": False}
    try:
        return _main(args, argv, state)
    except KeyboardInterrupt:  # replaced_folder holds Ctrl-C back while it swaps
        now = "holds this run's results, whole" if state["written"] else "left as it was"
        print(f"interrupted; {args.out} {now}", file=sys.stderr)
        return 130


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _main(args, argv, state: dict) -> int:
    started = time.perf_counter()
    try:
        for module, extra, what in (("rliable", "suite", "the suite"), ("matplotlib", "plot", "figures")):
            if (module != "matplotlib" or not args.no_figures) and (problem := missing_extra((module,), extra, what)):
                raise UsageError(problem + (" (or pass --no-figures)" if module == "matplotlib" else ""))
        if args.sources:
            given = [f for f, v in (("--policy", args.policy), ("--model", args.model), ("--levels", args.levels),
                                    ("--seeds", args.seeds), ("--quick", args.quick), ("--robustness", args.robustness),
                                    ("--no-defaults", args.no_defaults)) if v]  # fmt: skip
            if given:
                raise UsageError(f"--from reads earlier results; it cannot be combined with {', '.join(given)}")
            config, entries, records = read_results(args.sources)
            score_runs(records, args.score)  # a run without its references is bad input: before anything is written
            plan = None
        else:
            plan = make_plan(args, say=_say)
        check_suite_out(args.out)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = "python -m baselines.suite " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        with folder_lock(args.out):
            if plan is not None:
                records = run_plan(plan, quiet=args.quiet, workers=check_workers(args.workers))
                entries = plan.entries
                config = {
                    "quick": plan.quick,
                    "seeds": plan.seeds,
                    "levels": plan.levels,
                    "robustness": plan.robustness,
                }
                score_runs(records, args.score)
            from importlib.metadata import version

            config.update(
                command=command,
                score=args.score,
                score_range=list(SCORE_RANGE),
                bootstrap={
                    "library": f"rliable {version('rliable')}",
                    "method": "percentile",
                    "reps": stats.N_BOOTSTRAP,
                    "seed": stats.BOOTSTRAP_SEED,
                    "confidence": 0.95,
                },
                vs_formation_env=vfe.__version__,
            )
            if not args.quiet:
                _say(f"summarising {len(records)} runs (rliable's bootstrap, {stats.N_BOOTSTRAP} resamples)")
            doc = document(config, entries, records)
            check_suite_out(args.out)  # again: the folder may have filled while the jobs ran
            with replaced_folder(args.out) as tmp:
                figures = [] if args.no_figures else write_figures(doc, tmp)
                write_json(os.path.join(tmp, "suite.json"), doc)
                write_text(os.path.join(tmp, "suite.md"), suite_markdown(doc, figures))
            state["written"] = True
    except (FolderError, UsageError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _say(
        f"wrote {args.out}/suite.json, suite.md"
        + (f" and {len(figures)} figures" if figures else "")
        + f" in {time.perf_counter() - started:.0f} s"
    )  # --quiet too: where it wrote is the one line a quiet run prints, as baselines.evaluate
    return 0


if __name__ == "__main__":
    sys.exit(main())
