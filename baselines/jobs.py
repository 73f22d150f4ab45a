"""The jobs of an evaluation and the paired comparison of their runs: what ``baselines.evaluate``
(the harness) and ``baselines.paper_report`` (the paper's claims) both build on. It imports
neither of them.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np

import vs_formation_env as vfe
from vs_formation_env.policies import policy_factory
from vs_formation_env.scenarios import SPLITS, TEST_SEEDS, VALIDATION_SEEDS, parse_random_name

from .stats import paired_comparison

#: Metrics compared seed by seed against the baseline (lower is better for each).
COMPARED_METRICS = (
    "f_obj_integral",
    "completion_time",
    "time_off_formation",
    "trapped_time",
    "rms_formation_error",
    "control_effort",
)


class UsageError(Exception):
    """Bad command-line input: reported on one line, exit code 2."""


@dataclass
class Job:
    """One (scenario, policy, law, dt, perturbation) cell, run as one batch over its seeds."""

    label: str
    scenarios: list
    seeds: list
    policy_spec: str
    law: str
    dt: float
    perturb: float = 0.0
    #: makes the policy; default: :func:`make_policy` of ``policy_spec``
    factory: object = None
    #: envs whose trajectory is recorded (for figures and time-window figures); empty: none
    record: tuple = (0,)

    @property
    def key(self) -> tuple:
        return (self.label, self.policy_spec, self.law, self.dt, self.perturb)


# ---- running -------------------------------------------------------------------------------
def make_policy(spec: str):
    """A policy factory from the registry (:data:`vs_formation_env.policies.POLICIES`) or ``module:callable``."""
    try:
        return policy_factory(spec)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run_job(job: Job, record: bool, progress=None):
    """Run one job batched; returns (run dicts, trajectory arrays of ``job.record`` or None, sim).

    :param progress: optional ``(simulated time of the furthest env, horizon)`` callback."""
    sim = vfe.FormationSim(job.scenarios)
    factory = job.factory if job.factory is not None else make_policy(job.policy_spec)
    policy = factory()
    envs = list(job.record) if record else False
    metrics, traj = vfe.rollout(sim, policy, seed=job.seeds, record_trajectory=envs, progress=progress)
    runs = [
        dict(
            scenario=job.label,
            policy=job.policy_spec,
            law=job.law,
            dt=job.dt,
            perturb=job.perturb,
            seed=int(seed),
            n_robots=sim.n_robots,
            metrics=m,
        )
        for seed, m in zip(job.seeds, metrics, strict=True)
    ]
    arrays = None
    if traj is not None:
        arrays = traj.arrays()
        arrays["envs"] = np.asarray(envs, dtype=np.int64)  # the env (seed) of each recorded column
    return runs, arrays, sim


class CommaListParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose "unrecognized arguments" error, where a flag of ``comma_flags``
    was given several values apart (``--dt 0.005 0.01``), says that the flag takes one
    comma-separated value (``--dt 0.005,0.01``)."""

    def __init__(self, *args, comma_flags: tuple[str, ...] = (), **kwargs):
        super().__init__(*args, **kwargs)
        self.comma_flags = comma_flags
        self._argv: list[str] = []

    def parse_known_args(self, args=None, namespace=None):
        self._argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def error(self, message: str):
        if message.startswith("unrecognized arguments"):
            argv = self._argv
            for k, token in enumerate(argv[:-2]):
                if token in self.comma_flags and not argv[k + 1].startswith("-") and not argv[k + 2].startswith("-"):
                    message += f" ({token} takes one comma-separated value: {token} {argv[k + 1]},{argv[k + 2]})"
                    break
        super().error(message)


def resolve_scenarios(spec: str, seeds: list[int] | None, law: str | None, overrides: dict):
    """``(label, scenarios, seeds)``: one scenario per seed for a suite, else the one scenario repeated."""
    kw = dict(overrides)
    if law is not None:
        kw["path_law"] = law
    try:
        suite = parse_random_name(spec)
        if suite is not None and suite.seed is None:
            default = {"test": TEST_SEEDS, "val": VALIDATION_SEEDS}.get(suite.split, range(100))
            chosen = seeds if seeds is not None else list(default)
            lo, hi = SPLITS[suite.split]
            outside = [x for x in chosen if not lo <= x < hi]
            if outside:
                hint = "the documented 1000000-1000099" if suite.split == "test" else f"e.g. {lo}-{lo + 99}"
                raise UsageError(
                    f"--seeds {outside[0]} is not a seed of {spec}: its {suite.split} split holds the seeds "
                    f"{lo}-{hi - 1} ({hint}); splits: "
                    + ", ".join(f"random_{suite.level}_{k} {a}-{b - 1}" for k, (a, b) in SPLITS.items())
                )
            return spec, [vfe.random_field(suite.level, s, suite.split, **kw) for s in chosen], chosen
        sc = vfe.get_scenario(spec, **kw)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    chosen = seeds if seeds is not None else [0]
    return sc.name, [sc] * len(chosen), chosen


def setting_overrides(dt: float | None, perturb: float) -> dict:
    """The scenario fields a protocol setting changes."""
    kw: dict = {}
    if dt is not None:
        kw["dt"] = dt
    if perturb > 0:
        kw["init_pos_noise"] = perturb
        kw["init_heading_noise"] = perturb
    return kw


def compare(policy_runs: list[dict], baseline_runs: list[dict]) -> dict:
    """Paired statistics of one policy against the baseline over their common seeds (one cell)."""
    base = {r["seed"]: r["metrics"] for r in baseline_runs}
    pol = {r["seed"]: r["metrics"] for r in policy_runs}
    seeds = sorted(set(base) & set(pol))
    if not seeds:
        return {}

    def count(ms, test):
        return sum(1 for s in seeds if test(ms[s]))

    first = policy_runs[0]
    return {
        "scenario": first["scenario"],
        "law": first["law"],
        "dt": first["dt"],
        "perturb": first["perturb"],
        "policy": first["policy"],
        "baseline": baseline_runs[0]["policy"],
        "n_seeds": len(seeds),
        "collision_runs": {
            "policy": count(pol, lambda m: m["collisions"] > 0),
            "baseline": count(base, lambda m: m["collisions"] > 0),
        },
        "unfinished_runs": {
            "policy": count(pol, lambda m: not m["completed"]),
            "baseline": count(base, lambda m: not m["completed"]),
        },
        "trapped_robots": {
            "policy": sum(pol[s]["trapped_robots"] for s in seeds),
            "baseline": sum(base[s]["trapped_robots"] for s in seeds),
        },
        "metrics": {
            m: paired_comparison([pol[s][m] for s in seeds], [base[s][m] for s in seeds]) for m in COMPARED_METRICS
        },
    }
