"""``train.report``: the per-run table reads what the runs measured and applies the stated bar."""

import json

from train import report


def _comparison(baseline, mean, base_mean, p, collisions, unfinished, base_unfinished):
    f = {
        "mean": mean,
        "baseline_mean": base_mean,
        "ratio_of_means": mean / base_mean,
        "ratio_of_means_ci95": [0.5 * mean / base_mean, 1.5 * mean / base_mean],
        "wilcoxon_p": p,
        "better": 70,
        "worse": 30,
    }
    return {
        "policy": "model",
        "baseline": baseline,
        "n_seeds": 100,
        "metrics": {"f_obj_integral": f},
        "collision_runs": {"policy": collisions, "baseline": 0},
        "unfinished_runs": {"policy": unfinished, "baseline": base_unfinished},
    }


def _run(tmp_path, name, comparisons, passes=True):
    run = tmp_path / name
    (run / "eval_final").mkdir(parents=True)
    (run / "eval").mkdir()
    train = {"seed": 3, "residual_base": "c1_escape", "action_mode": "residual"}
    (run / "eval_final" / "results.json").write_text(
        json.dumps({"config": {"train": train}, "comparisons": comparisons})
    )
    selection = {"chosen_steps": 2_500_000, "candidates": [{"passes": passes}]}
    (run / "eval" / "selection.json").write_text(json.dumps(selection))
    return str(run)


def test_a_row_meets_the_target_only_below_the_baseline_with_p_under_001_and_no_more_failures(tmp_path):
    run = _run(
        tmp_path,
        "a",
        [
            _comparison("c1", 20.0, 160.0, 1e-9, 0, 0, 14),  # meets it
            _comparison("c1_escape", 20.0, 22.0, 0.02, 0, 0, 2),  # p too large
        ],
    )
    rows = {r["baseline"]: r for r in report.run_rows(run, ["c1", "c1_escape"])}
    assert rows["c1"]["target"] and not rows["c1_escape"]["target"]
    assert rows["c1"]["ratio_of_means"] == 0.125 and rows["c1"]["seed"] == 3
    worse = _run(tmp_path, "b", [_comparison("c1_escape", 20.0, 22.0, 1e-4, 1, 0, 2)])  # a collision run
    assert not report.run_rows(worse, ["c1_escape"])[0]["target"]
    more = _run(tmp_path, "c", [_comparison("c1_escape", 20.0, 22.0, 1e-4, 0, 3, 2)])  # more unfinished runs
    assert not report.run_rows(more, ["c1_escape"])[0]["target"]


def test_the_table_says_a_fallback_and_counts_the_runs_meeting_the_target(tmp_path, capsys):
    a = _run(tmp_path, "a", [_comparison("c1_escape", 20.0, 22.0, 1e-4, 0, 0, 2)])
    b = _run(tmp_path, "b", [_comparison("c1_escape", 30.0, 22.0, 1e-4, 0, 0, 2)], passes=False)
    assert report.main([a, b, "--baseline", "c1_escape"]) == 0
    out = capsys.readouterr().out
    assert "target against c1_escape: 1 of 2 runs" in out
    assert out.count("fallback: no evaluation passed") == 1
    assert "| 0.91 [0.45, 1.36] |" in out  # 20 / 22


def test_a_missing_baseline_or_folder_is_one_line(tmp_path, capsys):
    a = _run(tmp_path, "a", [_comparison("c1", 20.0, 22.0, 1e-4, 0, 0, 2)])
    assert report.main([a, "--baseline", "c1_escape"]) == 2
    err = capsys.readouterr().err
    assert "was not compared with 'c1_escape' (its baselines: ['c1'])" in err and err.count("\n") == 1
    assert report.main([str(tmp_path / "nope")]) == 2
    assert "no such run folder" in capsys.readouterr().err


def test_a_run_evaluated_on_one_seed_has_no_interval_and_a_row_all_the_same(tmp_path):
    """An evaluation of one seed has no bootstrap interval (None): the row says so, no traceback."""
    one = _comparison("c1", 20.0, 160.0, 1.0, 0, 0, 0)
    one["n_seeds"], one["metrics"]["f_obj_integral"]["ratio_of_means_ci95"] = 1, None
    rows = report.run_rows(_run(tmp_path, "one", [one]), ["c1"])
    assert rows[0]["ratio_ci95"] == [None, None] and not rows[0]["target"]
    assert "0.12 [-]" in report.markdown(rows)
