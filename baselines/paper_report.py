"""``paper_report.md``: each claim of the paper (its Sec. 4) tested over a sweep of dt and start offsets.

The closed loop is chaotic after about 10 s and its outcome depends on the
control period (``docs/model.md``, "Known sensitivities"), so a claim checked at
one setting can be an accident of that setting. ``--paper`` therefore runs
every comparison of the paper at each dt of a sweep, once from the paper's
start (the robots on their place-holders: the *nominal* run) and once per seed
from starts perturbed by Gaussian noise of ``sigma`` (m and rad). Each claim is
judged in every run; the report gives the fraction of runs where it holds, the
settings where it does and does not, and says in a sentence when the verdict
depends on dt or on the offset.

Set 2's laws are compared fairly: over a common time window (the shorter of
the two runs) and per unit of path progress, not over runs of different
lengths.
"""

from __future__ import annotations

import numpy as np

from .jobs import Job, compare, resolve_scenarios, setting_overrides
from .stats import paired_comparison

#: The paper's comparisons: (scenario, label in the results, policy, law, overrides).
PAPER_JOBS = [
    ("paper_set1", "paper_set1", "c1", "P1", {}),
    ("paper_set1", "paper_set1", "c2", "P1", {}),
    ("paper_set2", "paper_set2", "c1", "P1", {}),
    ("paper_set2", "paper_set2_k10", "c1", "P2", {"k": 10.0}),
    ("paper_set3_n2", "paper_set3_n2", "c1", "P2", {}),
    ("paper_set3_n3", "paper_set3_n3", "c1", "P2", {}),
    ("paper_set3_n4", "paper_set3_n4", "c1", "P2", {}),
]
#: The default sweep: about two minutes on two cores.
DEFAULT_DTS = (0.005, 0.01, 0.02)
DEFAULT_SIGMA = 1e-9
DEFAULT_SEEDS = tuple(range(10))
#: "keeps the formation": no collision, the path completed, and no robot far from its
#: place-holder for more than this fraction of the run.
FORMATION_TIME_FRACTION = 0.1
SET2 = ("paper_set2", "paper_set2_k10")


def paper_jobs(dts, sigma, seeds) -> list:
    """The jobs of the sweep: per dt, the nominal run and (sigma > 0) the perturbed ensemble."""
    dts = list(DEFAULT_DTS) if dts is None else dts
    sigma = DEFAULT_SIGMA if sigma is None else sigma
    seeds = list(DEFAULT_SEEDS) if seeds is None else seeds
    jobs = []
    for dt in dts:
        for spec, label, pol, law, kw in PAPER_JOBS:
            settings = [(0.0, [0])] + ([(sigma, seeds)] if sigma > 0 else [])
            for perturb, sds in settings:
                _, scs, sds = resolve_scenarios(spec, sds, law, {**kw, **setting_overrides(dt, perturb)})
                # set 2 records every seed (for the common-window integrals); the others seed 0 of the nominal run
                record = tuple(range(len(sds))) if label in SET2 else ((0,) if perturb == 0 else ())
                jobs.append(Job(label, scs, sds, pol, law, scs[0].dt, perturb, record=record))
    return jobs


# ---- per-run judgements -------------------------------------------------------------------------
def window_integrals(trajectories: dict) -> dict:
    """``{(dt, perturb, seed): (P1, P2)}``: set 2's F_obj integrals over the common time window
    ``[0, min(T_P1, T_P2)]`` of each paired run (right Riemann sums, as the metrics)."""
    out = {}
    for (label, _, _, dt, perturb), (traj, _, seeds) in trajectories.items():
        if label != SET2[0]:
            continue
        other = trajectories.get((SET2[1], "c1", "P2", dt, perturb))
        if other is None:
            continue
        for q, seed in enumerate(seeds):
            if seed not in other[2]:
                continue
            r = other[2].index(seed)
            t1, f1 = traj["t"][1:, q], traj["f_obj"][1:, q]
            t2, f2 = other[0]["t"][1:, r], other[0]["f_obj"][1:, r]
            out[(dt, perturb, seed)] = (t1, f1, t2, f2)
    return out


def _window_pair(series, duration_p1: float, duration_p2: float) -> tuple[float, float, float]:
    t1, f1, t2, f2 = series
    end = min(duration_p1, duration_p2) + 1e-9
    dt = t1[1] - t1[0] if len(t1) > 1 else 0.0
    return float(f1[t1 <= end].sum() * dt), float(f2[t2 <= end].sum() * dt), end


def _formation_kept(m: dict) -> bool:
    return (
        m["collisions"] == 0 and m["completed"] and m["time_off_formation"] <= FORMATION_TIME_FRACTION * m["duration"]
    )


#: (where, the paper's claim, a short label, judge(metrics by (label, policy, law), set-2 window integrals or None))
CLAIMS = [
    (
        "set 1",
        "C1 keeps clear of the obstacles (no collision)",
        "C1: no collision",
        lambda m, w: m["paper_set1", "c1", "P1"]["collisions"] == 0,
    ),
    ("set 1", "C1 completes the path", "C1 completes", lambda m, w: m["paper_set1", "c1", "P1"]["completed"]),
    (
        "set 1",
        "C2 runs into an obstacle's singular region",
        "C2 hits a singular region",
        lambda m, w: m["paper_set1", "c2", "P1"]["collisions"] > 0,
    ),
    (
        "set 1",
        "F_obj(C1) << F_obj(C2) (integral at least 10x lower)",
        "F_obj C1 << C2",
        lambda m, w: (
            m["paper_set1", "c2", "P1"]["f_obj_integral"] >= 10 * m["paper_set1", "c1", "P1"]["f_obj_integral"]
        ),
    ),
    (
        "set 2",
        "P1 stalls at the large obstacle (never reaches the end)",
        "P1 stalls",
        lambda m, w: not m[SET2[0], "c1", "P1"]["reached_end"],
    ),
    ("set 2", "P2 (k = 10) completes the path", "P2 completes", lambda m, w: m[SET2[1], "c1", "P2"]["completed"]),
    (
        "set 2",
        "P2 gives a lower F_obj than P1 over a common time window",
        "P2 < P1, common window",
        lambda m, w: w is not None and w[1] < w[0],
    ),
    (
        "set 3",
        "C1-P2 keeps the formation (no collision, completed, far < 10% of the time) for N = 2, 3, 4",
        "formation kept, N = 2-4",
        lambda m, w: all(_formation_kept(m[f"paper_set3_n{n}", "c1", "P2"]) for n in (2, 3, 4)),
    ),
    (
        "limit",
        "a robot can be left trapped at an obstacle (the paper's own limit), in set 2 under P1 or P2",
        "a robot is trapped",
        lambda m, w: m[SET2[0], "c1", "P1"]["trapped_time"] > 0 or m[SET2[1], "c1", "P2"]["trapped_time"] > 0,
    ),
]


def judge(runs: list[dict], trajectories: dict) -> list[dict]:
    """One row per (dt, perturb, seed) setting: the metrics by job and each claim's verdict."""
    settings: dict[tuple, dict] = {}
    for r in runs:
        settings.setdefault((r["dt"], r["perturb"], r["seed"]), {})[r["scenario"], r["policy"], r["law"]] = r["metrics"]
    series = window_integrals(trajectories)
    rows = []
    for (dt, perturb, seed), m in sorted(settings.items()):
        w = None
        if (dt, perturb, seed) in series:
            w = _window_pair(
                series[(dt, perturb, seed)], m[SET2[0], "c1", "P1"]["duration"], m[SET2[1], "c1", "P2"]["duration"]
            )
        verdicts = [bool(test(m, w)) for _, _, _, test in CLAIMS]
        rows.append({"dt": dt, "perturb": perturb, "seed": seed, "metrics": m, "window": w, "holds": verdicts})
    return rows


# ---- comparisons for results.json ------------------------------------------------------------
def paper_comparisons(runs: list[dict], rows: list[dict]) -> list[dict]:
    """Set 1's C2 against C1 and set 2's P2 against P1, paired by seed, per (dt, perturb); ``rows``
    is :func:`judge`'s output for the same runs."""
    out = []
    cells = sorted({(r["dt"], r["perturb"]) for r in runs})
    for dt, perturb in cells:

        def pick(label, pol, law, dt=dt, perturb=perturb):
            return [
                r
                for r in runs
                if (r["scenario"], r["policy"], r["law"], r["dt"], r["perturb"]) == (label, pol, law, dt, perturb)
            ]

        c = compare(pick("paper_set1", "c2", "P1"), pick("paper_set1", "c1", "P1"))
        if c:
            out.append(c)
        c = compare(pick(SET2[1], "c1", "P2"), pick(SET2[0], "c1", "P1"))
        if c:
            mine = [r for r in rows if (r["dt"], r["perturb"]) == (dt, perturb) and r["window"] is not None]
            c["baseline"] = "c1 (P1)"
            c["policy"] = "c1 (P2, k = 10)"
            c["metrics"]["f_obj_common_window"] = paired_comparison(
                [r["window"][1] for r in mine], [r["window"][0] for r in mine]
            )
            c["metrics"]["f_obj_per_progress"] = paired_comparison(
                [r["metrics"][SET2[1], "c1", "P2"]["f_obj_per_progress"] for r in mine],
                [r["metrics"][SET2[0], "c1", "P1"]["f_obj_per_progress"] for r in mine],
            )
            out.append(c)
    return out


# ---- the report ----------------------------------------------------------------------------------
def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def _yes(flag: bool) -> str:
    return "yes" if flag else "**no**"


def verdict(rows: list[dict], k: int) -> str:
    """A plain sentence on where claim ``k`` holds, naming a dependence on dt or on the start offset."""
    dts = sorted({r["dt"] for r in rows})
    nominal = {r["dt"]: r["holds"][k] for r in rows if r["perturb"] == 0}
    perturbed = {dt: [r["holds"][k] for r in rows if r["dt"] == dt and r["perturb"] > 0] for dt in dts}
    every = [r["holds"][k] for r in rows]
    if all(every):
        return "holds in every run"
    if not any(every):
        return "holds in no run"
    parts = []
    held = [dt for dt in dts if nominal.get(dt)]
    if held and len(held) < len(nominal):
        parts.append(
            "depends on dt: from the paper's start it holds at dt = "
            + ", ".join(f"{d:g}" for d in held)
            + " s, not at "
            + ", ".join(f"{d:g}" for d in dts if not nominal.get(d))
            + " s"
        )
    for dt in dts:
        p = perturbed[dt]
        if p and (0 < sum(p) < len(p) or (dt in nominal and bool(sum(p)) != nominal[dt])):
            sigma = next(r["perturb"] for r in rows if r["perturb"] > 0)
            parts.append(
                f"at dt = {dt:g} s it depends on a {sigma:g} m start offset "
                f"(paper's start: {'yes' if nominal.get(dt) else 'no'}; offsets: {sum(p)} of {len(p)})"
            )
    return "; ".join(parts) if parts else "holds in some runs"


def paper_report(rows: list[dict], comparisons: list[dict]) -> str:
    """The report's Markdown from :func:`judge`'s rows and :func:`paper_comparisons`."""
    dts = sorted({r["dt"] for r in rows})
    sigmas = sorted({r["perturb"] for r in rows if r["perturb"] > 0})
    n_perturbed = len({r["seed"] for r in rows if r["perturb"] > 0})
    sweep = f"dt = {', '.join(f'{d:g}' for d in dts)} s"
    if sigmas:
        sweep += (
            f"; at each dt the paper's start and {n_perturbed} starts perturbed by Gaussian noise"
            f" of {sigmas[0]:g} m / rad"
        )
    lines = [
        "# The paper's claims against this implementation\n",
        "Chen et al. 2020, simulated with `python -m baselines.evaluate --paper`: limits 0.7 m/s and 3 rad/s, the",
        "readings of docs/model.md. Swept: " + sweep + ". Each claim is judged in every run.",
        "The closed loop is chaotic after about 10 s and its outcome depends on dt, so a verdict from one run",
        "can be an accident of that run: read the last column.\n",
        "| set | the paper says | paper's start, by dt | all runs | verdict |",
        "|---|---|---|---|---|",
    ]
    for k, (where, text, _, _) in enumerate(CLAIMS):
        nominal = ", ".join(f"{r['dt']:g}: {_yes(r['holds'][k])}" for r in rows if r["perturb"] == 0)
        held = sum(r["holds"][k] for r in rows)
        lines.append(f"| {where} | {text} | {nominal} | {held} of {len(rows)} | {verdict(rows, k)} |")
    lines += ["", *_set2_section(rows, comparisons), "", *_nominal_section(rows), "", _NOTES]
    return "\n".join(lines) + "\n"


def _set2_section(rows: list[dict], comparisons: list[dict]) -> list[str]:
    out = [
        "## Set 2: P1 against P2, compared fairly\n",
        "P2 ends sooner, so its whole-run F_obj integral is not comparable with P1's. Below, both laws over the",
        "same window [0, min(T_P1, T_P2)] and per second of nominal path covered (F_obj integral / s_final),",
        "paired by start. Ratio < 1: P2 lower.\n",
        "| dt (s) | start noise | runs | window F_obj, P1 | window F_obj, P2 | ratio P2 / P1 [95%] | Wilcoxon p "
        "| per progress, ratio P2 / P1 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        if "f_obj_common_window" not in c["metrics"]:
            continue
        w, pp = c["metrics"]["f_obj_common_window"], c["metrics"]["f_obj_per_progress"]
        if not w.get("n"):
            continue
        ci = w.get("ratio_of_means_ci95")
        ci_text = f"[{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "-"
        out.append(
            f"| {c['dt']:g} | {c['perturb']:g} | {w['n']} | {w['baseline_mean']:.4g} | {w['mean']:.4g} "
            f"| {_fmt(w.get('ratio_of_means'), '.3f')} {ci_text} | {_fmt(w.get('wilcoxon_p'), '.2g')} "
            f"| {_fmt(pp.get('ratio_of_means'), '.3f')} |"
        )
    return out


def _nominal_section(rows: list[dict]) -> list[str]:
    nominal = [r for r in rows if r["perturb"] == 0]
    if not nominal:
        return []
    r = min(nominal, key=lambda r: abs(r["dt"] - 0.01))
    m = r["metrics"]
    c1, c2 = m["paper_set1", "c1", "P1"], m["paper_set1", "c2", "P1"]
    p1, p2 = m[SET2[0], "c1", "P1"], m[SET2[1], "c1", "P2"]
    out = [
        f"## The numbers of the paper's start at dt = {r['dt']:g} s\n",
        "| run | collisions | closest pass d - r (m) | body clearance (m) | completed at (s) | F_obj integral "
        "| time off formation (s) | trapped robots (end) | trapped time (robot-s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    named = [("set 1, C1", c1), ("set 1, C2", c2), ("set 2, C1-P1", p1), ("set 2, C1-P2 (k = 10)", p2)]
    named += [(f"set 3, N = {n}", m[f"paper_set3_n{n}", "c1", "P2"]) for n in (2, 3, 4)]
    for name, x in named:
        out.append(
            f"| {name} | {x['collisions']} | {_fmt(x['min_clearance'])} | {_fmt(x['min_body_clearance'])} "
            f"| {_fmt(x['completion_time'], '.1f')} | {_fmt(x['f_obj_integral'])} | {x['time_off_formation']:.1f} "
            f"| {x['trapped_robots']} | {x['trapped_time']:.1f} |"
        )
    if r["window"] is not None:
        out.append(
            f"\nSet 2 over the common window [0, {r['window'][2]:.1f} s]: F_obj integral {r['window'][0]:.4g} (P1) "
            f"and {r['window'][1]:.4g} (P2, k = 10)."
        )
    out.append(
        "\nA negative body clearance means a 0.175 m robot body would overlap the obstacle: the paper models the"
        " robots as points."
    )
    return out


_NOTES = """## Where we differ, and why

* **Set 2, P1 does not stall at dt = 0.01 s.** With the sign readings of docs/model.md and the normalised
  law, P1 slows the structure at the large obstacle but does not stop it: s' = 1 - (2/pi) atan(V) stays
  positive while V is bounded. Over a common window the two laws give nearly the same F_obj: the robot
  that lags sits where Gamma ~ 0, so exp(-kF) ~ 1 and P2 acts like P1.
* **C2's collision is a graze.** robot_1's (the paper's robot 2) place-holder path is tangent to the
  singular circle of obstacle (-1, 0.2), so C2, which ignores obstacles, reaches d = r at t = 5 s. F_obj
  then meets the numerical floor of Gamma (d^2 - r^2 floored at 1e-12 r^2). A tiny start offset can
  remove the collision event; the F_obj claim holds either way.
* The paper gives no initial poses, no k, and not the last segment of set 3; docs/model.md lists the
  choices taken and the option that changes each.
"""


def claims_figure(rows: list[dict], path: str) -> None:
    """``paper_claims.png``: the fraction of runs in which each claim holds, against dt (``rows``: :func:`judge`'s)."""
    from .figures import _plt, _save

    plt = _plt()
    dts = sorted({r["dt"] for r in rows})
    frac = np.array(
        [[np.mean([r["holds"][k] for r in rows if r["dt"] == dt]) for dt in dts] for k in range(len(CLAIMS))]
    )
    fig, ax = plt.subplots(figsize=(8.0, 6.0))
    ax.imshow(frac, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for k in range(len(CLAIMS)):
        for j, dt in enumerate(dts):
            sel = [r["holds"][k] for r in rows if r["dt"] == dt]
            ax.text(j, k, f"{sum(sel)}/{len(sel)}", ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(dts)), [f"{d:g}" for d in dts])
    ax.set_yticks(range(len(CLAIMS)), [f"{w}: {short}" for w, _, short, _ in CLAIMS], fontsize=9)
    ax.set_xlabel("control period dt (s)")
    ax.set_title("Runs in which each claim of the paper holds\n(the paper's start and the perturbed starts, per dt)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
