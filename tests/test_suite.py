"""``python -m baselines.suite``: the normalised score, rliable's aggregates against hand-computed
cases, the robustness axes (severity 0 is the paper's world bit for bit) and bad input."""

import json
import os

import numpy as np
import pytest

import vs_formation_env as vfe
from baselines import stats, suite
from baselines.evaluate import run_job
from baselines.jobs import Job

MODEL = os.path.join(suite.MODELS_DIR, "residual_medium.policy.npz")


def record(policy, level, seed, f, option=None, severity=None, collisions=0):
    return {
        "policy": policy,
        "level": level,
        "option": option,
        "severity": severity,
        "seed": seed,
        "n_robots": 3,
        "law": "P2",
        "dt": 0.01,
        "metrics": {"f_obj_integral": f, "collisions": collisions},
    }


def entries(*names):
    return [suite.Entry(n, "scripted", n) for n in names]


def summary(runs, levels, *names):
    suite.score_runs(runs, "linear")  # the hand-computed cases below are in the linear form
    return suite.summarise(entries(*names), runs, levels, reps=200)


# ---- the score ---------------------------------------------------------------------------------
def test_linear_score_hand_cases():
    def score(*args):
        return suite.normalised_score(*args, kind="linear")

    assert score(30.0, 1000.0, 30.0) == (1.0, "scored")  # C1 itself
    assert score(1000.0, 1000.0, 30.0) == (0.0, "scored")  # standing still
    assert score(515.0, 1000.0, 30.0) == (0.5, "scored")
    assert score(1e25, 1000.0, 30.0) == (-10.0, "clipped")  # a singular C2 run
    assert score(None, 1000.0, 30.0) == (-10.0, "clipped")
    assert score(float("nan"), 1000.0, 30.0) == (-10.0, "clipped")
    assert score(0.0, 10.0, 9.9) == (10.0, "clipped")  # 100 times C1's gain
    assert score(5.0, 30.0, 30.0) == (None, "no_scale")  # denominator 0
    assert score(5.0, 30.0, 1e23) == (None, "no_scale")  # C1 worse than standing still


def test_log_score_hand_cases():
    score = suite.normalised_score  # the default form
    assert score(30.0, 1000.0, 30.0) == (1.0, "scored")  # C1 itself
    assert score(1000.0, 1000.0, 30.0) == (0.0, "scored")  # standing still
    half_way = np.sqrt(1000.0 * 30.0)  # half of C1's gain in orders of magnitude
    assert score(half_way, 1000.0, 30.0)[0] == pytest.approx(0.5, abs=1e-12)
    assert score(15.0, 1000.0, 30.0)[0] == pytest.approx(1 + np.log(2) / np.log(1000 / 30), abs=1e-12)
    assert score(1e25, 1000.0, 30.0) == (-10.0, "clipped")  # a singular C2 run: ln(1e-22) / ln(33) = -14.5
    assert score(None, 1000.0, 30.0) == (-10.0, "clipped")
    assert score(0.0, 1000.0, 30.0) == (10.0, "clipped")  # no cost at all
    assert score(5.0, 30.0, 30.0) == (None, "no_scale")
    assert score(5.0, 30.0, 0.0) == (None, "no_scale")  # C1 at no cost: no orders of magnitude to scale by
    with pytest.raises(ValueError, match="score must be one of"):
        score(5.0, 30.0, 10.0, kind="ratio")


def test_the_log_form_keeps_what_the_linear_form_compresses_above_c1():
    # the medium level's scale: standing still costs about six times C1's F_obj (1380 against 221)
    zero, c1 = 1380.0, 221.0
    linear = [suite.normalised_score(f, zero, c1, kind="linear")[0] for f in (221.0, 110.5, 22.1)]
    log = [suite.normalised_score(f, zero, c1)[0] for f in (221.0, 110.5, 22.1)]
    assert linear[0] == log[0] == 1.0
    # half and a tenth of C1's F_obj: 1.095 and 1.171 linear (bounded by 1380 / 1159 = 1.19), 1.378 and 2.257 log
    assert linear[1] == pytest.approx(1.0953, abs=1e-4) and linear[2] == pytest.approx(1.1716, abs=1e-4)
    assert log[1] == pytest.approx(1.3784, abs=1e-4) and log[2] == pytest.approx(2.2571, abs=1e-4)


def test_c1_scores_one_and_zero_scores_zero_on_every_level_by_construction():
    levels = ["easy", "medium", "paper_set1"]
    rng = np.random.default_rng(5)
    runs = []
    for lv in levels:
        seeds = [0] if lv == "paper_set1" else [1000000, 1000001, 1000002, 1000003]
        for s in seeds:
            fz, fc = rng.uniform(500, 3000), rng.uniform(1, 400)
            runs += [record("zero", lv, s, fz), record("c1", lv, s, fc), record("c2", lv, s, 1e25)]
    runs += [record("zero", "medium", 1000004, 50.0), record("c1", "medium", 1000004, 50.0)]  # no scale
    runs.append(record("c2", "medium", 1000004, 1e25))
    s = summary(runs, levels, "c1", "zero", "c2")
    for lv in levels:
        assert s["per_level"]["c1"][lv]["iqm"] == 1.0 and s["per_level"]["c1"][lv]["iqm_ci95"] == [1.0, 1.0]
        assert s["per_level"]["zero"][lv]["iqm"] == 0.0 and s["per_level"]["zero"][lv]["iqm_ci95"] == [0.0, 0.0]
    for agg in stats.AGGREGATES:
        assert s["overall"]["c1"][agg] == {"value": 1.0, "ci95": [1.0, 1.0]}
        assert s["overall"]["zero"][agg] == {"value": 0.0, "ci95": [0.0, 0.0]}
    assert s["levels"]["medium"]["no_scale_seeds"] == [1000004]
    assert s["per_level"]["c2"]["medium"] == {**s["per_level"]["c2"]["medium"], "n_seeds": 5, "n_scored": 4}
    assert s["overall"]["c2"]["clipped"] == 9 and s["overall"]["c2"]["iqm"]["value"] == -10.0


def test_iqm_and_interval_against_a_hand_computed_case():
    # levels A = {0, 1}, B = {2, 2}. IQM of {0, 1, 2, 2}: the middle two, (1 + 2) / 2 = 1.5. Resampling
    # within each level, A is {0, 0} (1/4), {0, 1} (1/2) or {1, 1} (1/4) and B stays {2, 2}: the IQM is
    # 1 with probability 1/4, else 1.5, so the 2.5% and 97.5% points are 1 and 1.5. Median and mean of
    # the level means (0.5, 2): 1.25; A's own IQM 0.5 in [0, 1]; B's 2 in [2, 2].
    point, lo, hi = stats.stratified_ci([[0.0, 1.0], [2.0, 2.0]], stats.aggregates)
    assert point.tolist() == [1.5, 1.25, 1.25, 0.5, 2.0]
    assert lo.tolist() == [1.0, 1.0, 1.0, 0.0, 2.0]
    assert hi.tolist() == [1.5, 1.5, 1.5, 1.0, 2.0]
    # the same through the suite: scores 0, 1 on easy and 2, 2 on medium (F_zero 100, F_c1 50)
    runs = []
    for lv, scores in (("easy", (0.0, 1.0)), ("medium", (2.0, 2.0))):
        for s, x in zip((1000000, 1000001), scores, strict=True):
            runs += [record("zero", lv, s, 100.0), record("c1", lv, s, 50.0), record("x", lv, s, 100.0 - 50.0 * x)]
    o = summary(runs, ["easy", "medium"], "c1", "zero", "x")["overall"]["x"]
    assert o["iqm"]["value"] == 1.5 and o["iqm"]["ci95"] == [1.0, 1.5] and o["n_runs"] == 4


def test_iqm_is_the_mean_of_the_middle_half():
    point, _, _ = stats.stratified_ci([np.arange(1.0, 9.0)], stats.aggregates)
    assert point[0] == pytest.approx((3 + 4 + 5 + 6) / 4)  # 1..8 less the two lowest and two highest


def test_a_policy_better_on_every_seed_has_probability_of_improvement_one():
    runs = []
    for lv in ("easy", "medium"):
        for k, s in enumerate(range(1000000, 1000006)):
            fe = 100.0 + 60.0 * k  # c1_escape varies a lot from seed to seed; x is 50 lower on each
            runs += [record("zero", lv, s, 1000.0), record("c1", lv, s, 500.0)]
            runs += [record("c1_escape", lv, s, fe), record("x", lv, s, fe - 50.0)]
    s = summary(runs, ["easy", "medium"], "c1", "zero", "c1_escape", "x")
    poi = {(p["policy"], p["over"]): p for p in s["probability_of_improvement"]}
    for over in ("c1", "c1_escape"):
        assert poi["x", over]["paired"] == 1.0 and poi["x", over]["paired_ci95"] == [1.0, 1.0]
        assert poi["x", over]["n_runs"] == 12 and poi["x", over]["levels"] == ["easy", "medium"]
    # x is not better than every run of c1_escape on other seeds: rliable's unpaired figure is below 1
    # (per level, 21 of the 36 pairs of runs, ties none: 21/36)
    assert poi["x", "c1_escape"]["unpaired"] == pytest.approx(21 / 36)
    assert poi["zero", "c1"]["paired"] == 0.0 and poi["c1", "c1_escape"]["paired"] == 0.0


def test_a_run_without_its_references_is_refused():
    with pytest.raises(suite.UsageError, match="no c1 run on the same seed"):
        suite.score_runs([record("zero", "easy", 1000000, 9.0), record("x", "easy", 1000000, 1.0)])


def test_statistics_leave_the_global_random_state_alone():
    state = np.random.get_state()
    strata = [np.arange(10.0), np.arange(5.0)]
    first, second = (stats.stratified_ci(strata, stats.aggregates, reps=200) for _ in range(2))
    assert all((a == b).all() for a, b in zip(first, second, strict=True))  # its own seeded generator
    after = np.random.get_state()
    assert after[0] == state[0] and (after[1] == state[1]).all() and after[2:] == state[2:]


# ---- the robustness axes -------------------------------------------------------------------------
def test_every_axis_starts_off_with_at_least_five_more_points():
    plain = vfe.random_field("medium", 1000000, "test")
    assert len(suite.ROBUSTNESS_AXES) == 6
    for axis in suite.ROBUSTNESS_AXES:
        assert axis.fields(axis.points[0], plain) == {}, axis.name
        assert len(axis.points) >= 6 and len(set(axis.points)) == len(axis.points)
        assert all(axis.fields(v, plain) for v in axis.points[1:]), axis.name
    assert suite.AXES["actuation_delay"].fields(100, plain) == {"actuation_delay": 10}  # 100 ms at dt 0.01 s


def test_obstacle_speed_and_failure_axes_do_what_they_say():
    plain = vfe.random_field("medium", 1000003, "test")
    for v in suite.AXES["obstacle_speed"].points[1:]:
        obstacles = suite.AXES["obstacle_speed"].fields(v, plain)["obstacles"]
        for o, p in zip(obstacles, plain.obstacles, strict=True):
            assert (o.x, o.y, o.r, o.R) == (p.x, p.y, p.r, p.R) and o.phase == 0.0
            assert 2 * np.pi * np.hypot(o.ax, o.ay) / o.period == pytest.approx(v)  # the peak speed
    plain = vfe.random_field("medium", 1000000, "test")
    failed = [dict(suite.AXES["failure_rate"].fields(p, plain)["failures"]) for p in (0.1, 0.3, 0.5)]
    assert [len(f) for f in failed] == [1, 2, 2]  # this seed's draws
    assert failed[0].items() <= failed[1].items() <= failed[2].items()  # nested: the same robots at the same times
    assert all(0.0 <= t <= plain.path.s_end for t in failed[2].values())


@pytest.mark.slow
def test_severity_zero_is_the_papers_world_bit_for_bit():
    seed = 1000001
    plan = suite.Plan(["medium"], [seed], entries("c1"), robustness=True, quick=False)
    ((job, cells, _),) = suite.plan_jobs(plan)
    assert len(cells) == 1 + sum(len(a.points) - 1 for a in suite.ROBUSTNESS_AXES)
    paper = vfe.random_field("medium", seed, "test")
    assert cells[0].option is None and cells[0].scenario.to_dict() == paper.to_dict() and not paper.beyond_paper
    mixed = suite.run_plan(plan, quiet=True)
    off = next(r for r in mixed if r["option"] is None)
    alone, _, _ = run_job(Job("random_medium_test", [paper], [seed], "c1", "P2", 0.01, record=()), record=False)
    assert off["metrics"] == alone[0]["metrics"]  # every metric exactly, and the trajectory's hash
    assert "trajectory_hash" in off["metrics"]
    assert len({r["metrics"]["f_obj_integral"] for r in mixed}) > 1  # the other points are other worlds


# ---- the command line ----------------------------------------------------------------------------
@pytest.mark.slow
def test_the_suite_end_to_end_and_read_back(tmp_path, capsys):
    jsonschema = pytest.importorskip("jsonschema")
    out = tmp_path / "suite"
    argv = ["--no-defaults", "--levels", "easy", "--seeds", "1000000-1000001", "--out", str(out), "--quiet"]
    assert suite.main(argv) == 0
    said = capsys.readouterr().err.strip().splitlines()  # --quiet: only the line of where it wrote
    assert len(said) == 1 and said[0].startswith(f"wrote {out}/suite.json, suite.md and 3 figures in "), said
    doc = json.loads((out / "suite.json").read_text())
    jsonschema.validate(doc, suite.SUITE_SCHEMA)
    s = doc["summary"]
    assert s["per_level"]["c1"]["easy"]["iqm"] == 1.0 and s["per_level"]["zero"]["easy"]["iqm"] == 0.0
    assert [r["seed"] for r in doc["runs"] if r["policy"] == "c1"] == [1000000, 1000001]
    md = (out / "suite.md").read_text()
    assert md.index("## Normalised score by level") < md.index("## Probability of improvement")
    assert sorted(p.name for p in out.glob("*.png")) == ["aggregates.png", "improvement.png", "profiles.png"]
    again = tmp_path / "again"
    assert suite.main(["--from", str(out), "--out", str(again), "--no-figures", "--quiet"]) == 0
    assert json.loads((again / "suite.json").read_text())["summary"] == s  # the same numbers from the runs
    assert suite.main(argv) == 0  # a previous suite's folder is replaced


def _refused(tmp_path, capsys, argv, *words):
    out = tmp_path / "out"
    assert suite.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and all(w in err[0] for w in words), err
    assert not out.exists() and not (tmp_path / ".out.lock").exists()  # nothing written


def test_an_unknown_level_is_refused(tmp_path, capsys):
    _refused(tmp_path, capsys, ["--levels", "easy,hardest"], "--levels", "'hardest'")


def test_a_model_for_another_number_of_robots_is_refused(tmp_path, capsys):
    _refused(tmp_path, capsys, ["--no-defaults", "--model", MODEL, "--levels", "hard"], "--model", "3 robots", "hard")


def test_a_results_folder_of_another_schema_is_refused(tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    (other / "suite.json").write_text(json.dumps({"schema": suite.SCHEMA, "version": 99}))
    _refused(tmp_path, capsys, ["--from", str(other)], "--from", "version 99")
    (other / "suite.json").unlink()
    (other / "results.json").write_text(json.dumps({"version": 3, "runs": []}))
    _refused(tmp_path, capsys, ["--from", str(other)], "--from", "no suite.json", "baselines.evaluate")


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--quick", "--seeds", "1000000"], ["--quick", "--seeds"]),
        (["--seeds", "5-9"], ["--seeds", "test seeds"]),
        (["--policy", "nosuch"], ["nosuch"]),
        (["--policy", "c1"], ["'c1'", "twice"]),
        (["--from", "x", "--quick"], ["--from", "--quick"]),
    ],
)
def test_other_bad_input_is_one_line(tmp_path, capsys, argv, words):
    _refused(tmp_path, capsys, argv, *words)


def test_a_foreign_output_folder_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert suite.main(["--no-defaults", "--levels", "easy", "--out", str(out)]) == 2
    assert "not a previous suite's" in capsys.readouterr().err and (out / "notes.txt").read_text() == "mine"
