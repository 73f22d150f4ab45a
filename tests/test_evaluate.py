import json

import numpy as np
import pytest

import vs_formation_env as vfe
from baselines import evaluate
from baselines.evaluate import RESULTS_SCHEMA, main


def run_cli(args, capsys):
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_default_run_writes_every_file(tmp_path, capsys):
    code, out, _ = run_cli(["--out", str(tmp_path), "--quiet"], capsys)
    assert code == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {
        "results.json",
        "results.csv",
        "summary.md",
        "fobj_paper_set1.png",
        "traj_paper_set1_c1_P1.png",
        "traj_paper_set1_c2_P1.png",
        "errors_paper_set1_c1_P1.png",
    } <= names
    assert not [n for n in names if ".tmp" in n]
    jsonschema = pytest.importorskip("jsonschema")
    data = json.loads((tmp_path / "results.json").read_text())
    jsonschema.validate(data, RESULTS_SCHEMA)
    assert {r["policy"] for r in data["runs"]} == {"c1", "c2"}
    csv_lines = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 3
    assert csv_lines[0].startswith("scenario,policy,law,dt,perturb,seed,n_robots,f_obj_integral")
    summary = (tmp_path / "summary.md").read_text()
    assert "| paper_set1 | c1 | P1 | 0.01 | 0 | 1 |" in summary
    # the main job compares C2 with C1, seed by seed, without being asked
    assert [(c["policy"], c["baseline"]) for c in data["comparisons"]] == [("c2", "c1")]
    assert "## Paired comparisons against c1" in summary and data["config"]["baseline"] == "c1"
    # every column says its unit, its direction, and when it counts
    assert "- `f_obj_integral`: the integral of the paper's objective F_obj (eq. 39)" in summary
    assert "- `trapped_robots`: robots trapped at the end of the run" in summary
    assert "- `collisions`: collision events at any time during the run" in summary
    assert "Figures in this folder: [errors_paper_set1_c1_P1.png](errors_paper_set1_c1_P1.png)" in summary
    assert out.strip() == f"wrote {tmp_path}/results.json, results.csv, summary.md, figures, records, replay.html"


def test_baseline_none_turns_the_main_jobs_comparison_off(tmp_path, capsys):
    code, _, _ = run_cli(["--out", str(tmp_path), "--quiet", "--baseline", "none", "--no-figures"], capsys)
    assert code == 0
    assert json.loads((tmp_path / "results.json").read_text())["comparisons"] == []
    assert "Paired comparisons" not in (tmp_path / "summary.md").read_text()


def test_figures_are_real_images(tmp_path, capsys):
    import matplotlib.image as mpimg

    assert run_cli(["--out", str(tmp_path), "--quiet", "--policy", "c1"], capsys)[0] == 0
    for name in ("traj_paper_set1_c1_P1.png", "errors_paper_set1_c1_P1.png", "fobj_paper_set1.png"):
        img = mpimg.imread(tmp_path / name)
        assert img.shape[:2] == ((600, 1020) if name.startswith("traj_") else (600, 800))  # + the legend beside
        assert img[..., :3].std() > 0.05  # not blank


def test_suite_with_seed_range_and_aggregates(tmp_path, capsys):
    code, _, _ = run_cli(
        [
            "--scenario",
            "random_easy_test",
            "--seeds",
            "1000000-1000002",
            "--policy",
            "c1",
            "--policy",
            "zero",
            "--out",
            str(tmp_path),
            "--quiet",
            "--no-figures",
        ],
        capsys,
    )
    assert code == 0
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert sorted({r["seed"] for r in runs}) == [1000000, 1000001, 1000002]
    c1 = [r["metrics"]["f_obj_integral"] for r in runs if r["policy"] == "c1"]
    zero = [r["metrics"]["f_obj_integral"] for r in runs if r["policy"] == "zero"]
    assert np.mean(c1) < np.mean(zero)
    rows = evaluate.aggregate(runs)
    row = next(r for r in rows if r["policy"] == "c1")
    vals = np.array(c1)
    assert row["f_obj_integral"]["mean"] == pytest.approx(vals.mean())
    assert row["f_obj_integral"]["ci95"] == pytest.approx(4.303 * vals.std(ddof=1) / np.sqrt(3))


def test_plugged_in_policy_by_import_path(tmp_path, capsys):
    code, _, _ = run_cli(
        ["--policy", "vs_formation_env.controllers:ZeroPolicy", "--out", str(tmp_path), "--quiet", "--no-figures"],
        capsys,
    )
    assert code == 0
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert runs[0]["policy"] == "vs_formation_env.controllers:ZeroPolicy"
    # standing still on set 1: no obstacle holds any robot at the start, so all three are unconverged
    assert runs[0]["metrics"]["unconverged_robots"] == 3 and runs[0]["metrics"]["trapped_robots"] == 0


@pytest.mark.slow
def test_paper_switch_reproduces_the_claims_directions(tmp_path, capsys):
    # the default dt sweep with 4 instead of 10 perturbed starts (time)
    assert run_cli(["--paper", "--seeds", "0-3", "--out", str(tmp_path), "--quiet", "--no-figures"], capsys)[0] == 0
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    m = {(r["scenario"], r["policy"], r["law"]): r["metrics"] for r in runs if r["dt"] == 0.01 and r["perturb"] == 0}
    c1, c2 = m[("paper_set1", "c1", "P1")], m[("paper_set1", "c2", "P1")]
    assert c1["f_obj_max"] < c2["f_obj_max"] and c1["collisions"] < c2["collisions"]
    p1, p2 = m[("paper_set2", "c1", "P1")], m[("paper_set2_k10", "c1", "P2")]
    assert p2["completed"] and p2["completion_time"] <= p1["completion_time"]
    for n in (2, 3, 4):
        assert m[(f"paper_set3_n{n}", "c1", "P2")]["collisions"] == 0
    report = (tmp_path / "paper_report.md").read_text()
    assert "| set 1 | C1 keeps clear of the obstacles (no collision) | 0.005: yes, 0.01: yes, 0.02: yes |" in report
    assert "depends on dt" in report and "Where we differ" in report and "compared fairly" in report
    assert (tmp_path / "paper_claims.png").exists() is False  # --no-figures
    comps = json.loads((tmp_path / "results.json").read_text())["comparisons"]
    fair = [c for c in comps if "f_obj_common_window" in c["metrics"] and c["perturb"] > 0]
    assert {c["dt"] for c in fair} == {0.005, 0.01, 0.02} and all(c["n_seeds"] == 4 for c in fair)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenario", "paper_set9"], "unknown scenario 'paper_set9'"),
        (["--policy", "c3"], "unknown policy 'c3'"),
        (["--policy", "nonexistent_module_xyz:make"], "cannot import policy"),
        (["--policy", "baselines.evaluate:NOPE"], "cannot import policy"),
        (["--seeds", "5-3"], "zero seeds"),
        (["--seeds", "a,b"], "--seeds must look like"),
        (["--paper", "--policy", "c1"], "--paper runs fixed comparisons"),
        (["--dt", "0.01,0,0.02"], "--dt entries must be finite numbers in (0, 1] s, got 0.0"),
        (["--dt", "0.01,-1"], "--dt entries must be finite numbers in (0, 1] s"),
        (["--dt", "fast"], "--dt must be a comma-separated list"),
        (["--perturb", "-0.1"], "--perturb must be a finite number in [0, 1]"),
        (["--perturb", "nan"], "--perturb must be a finite number in [0, 1]"),
        (["--policy", "c1", "--policy", "c2", "--baseline", "zero"], "--baseline 'zero' is not among the policies"),
        (["--policy", "c1", "--policy", "c1"], "--policy names a policy twice"),
        (["--seeds", "1,1"], "--seeds names a seed twice"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code, _, err = run_cli(args + ["--out", str(out)], capsys)
    assert code == 2
    assert err.strip().startswith("error:") and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run_cli(["--out", str(blocker / "sub"), "--quiet"], capsys)
    assert code == 2 and "cannot create output folder" in err


def test_dt_sweep_perturbed_ensemble_and_paired_comparison(tmp_path, capsys):
    """Every policy on the same seeds, per dt; the comparison pairs them seed by seed."""
    args = ["--scenario", "random_easy_test", "--seeds", "1000000-1000003", "--policy", "c1", "--policy", "zero"]
    args += ["--baseline", "c1", "--dt", "0.01,0.02", "--perturb", "0.01", "--out", str(tmp_path), "--quiet"]
    assert run_cli(args + ["--no-figures"], capsys)[0] == 0
    data = json.loads((tmp_path / "results.json").read_text())
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(data, RESULTS_SCHEMA)
    runs = data["runs"]
    assert len(runs) == 2 * 2 * 4 and {r["dt"] for r in runs} == {0.01, 0.02} and {r["perturb"] for r in runs} == {0.01}
    (comp_01,) = [c for c in data["comparisons"] if c["dt"] == 0.01]
    assert comp_01["policy"] == "zero" and comp_01["baseline"] == "c1" and comp_01["n_seeds"] == 4
    f = comp_01["metrics"]["f_obj_integral"]
    zero = {r["seed"]: r["metrics"]["f_obj_integral"] for r in runs if r["policy"] == "zero" and r["dt"] == 0.01}
    c1 = {r["seed"]: r["metrics"]["f_obj_integral"] for r in runs if r["policy"] == "c1" and r["dt"] == 0.01}
    assert f["ratio_of_means"] == pytest.approx(np.mean(list(zero.values())) / np.mean(list(c1.values())))
    assert f["worse"] == 4 and f["wilcoxon_p"] == pytest.approx(2 / 16)  # 4 of 4 worse: exact p = 2 / 2^4
    assert comp_01["unfinished_runs"] == {"policy": 4, "baseline": 0}
    assert "## Paired comparisons against c1" in (tmp_path / "summary.md").read_text()


def test_perturbation_changes_the_start_and_seeds_make_an_ensemble(tmp_path, capsys):
    args = ["--scenario", "paper_set1", "--policy", "c1", "--seeds", "0-2", "--out", str(tmp_path), "--quiet"]
    assert run_cli(args + ["--no-figures", "--perturb", "0.05"], capsys)[0] == 0
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    values = {round(r["metrics"]["f_obj_integral"], 9) for r in runs}
    assert len(values) == 3  # three seeds, three different starts
    assert run_cli(args + ["--no-figures"], capsys)[0] == 0
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert len({r["metrics"]["f_obj_integral"] for r in runs}) == 1  # no noise: the seed does not matter


def test_validation_suite_defaults_to_the_validation_seeds():
    label, scenarios, seeds = evaluate.resolve_scenarios("random_easy_val", None, None, {})
    assert seeds == list(range(2_000_000, 2_000_100)) and scenarios[0].name == "random_easy_val_2000000"
    _, _, test_seeds = evaluate.resolve_scenarios("random_easy_test", None, None, {})
    assert not set(seeds) & set(test_seeds) and len(test_seeds) == 100


def test_figure_events_are_the_steps_a_flag_turns_on():
    from baselines.figures import _events

    flags = np.array([[0, 0], [1, 0], [1, 0], [0, 1], [1, 1]], dtype=bool)
    assert _events(flags) == [(1, 0), (3, 1), (4, 0)]


def test_figures_all_draws_every_seed_and_marks_a_collision(tmp_path, capsys):
    args = ["--scenario", "paper_set1", "--policy", "c2", "--seeds", "0,1", "--figures", "all"]
    assert run_cli(args + ["--out", str(tmp_path), "--quiet", "--hide-bodies"], capsys)[0] == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == [
        "errors_paper_set1_c2_P1_seed0.png",
        "errors_paper_set1_c2_P1_seed1.png",
        "fobj_paper_set1_seed0.png",
        "fobj_paper_set1_seed1.png",
        "traj_paper_set1_c2_P1_seed0.png",
        "traj_paper_set1_c2_P1_seed1.png",
    ]
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert all(r["metrics"]["collisions"] > 0 for r in runs)  # C2 hits set 1's first obstacle: a cross is drawn


def test_the_trajectory_figure_marks_collisions_and_trapped_robots_where_they_happen(monkeypatch):
    from baselines import figures
    from baselines.evaluate import Job, run_job

    drawn = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.setdefault(path, fig))
    for name, pol, law, marker, key in (
        ("paper_set1", "c2", "P1", "X", "collided"),
        ("paper_set2", "c1", "P2", "D", "trapped"),
    ):
        sc = vfe.get_scenario(name)
        _, traj, sim = run_job(Job(name, [sc], [0], pol, law, sc.dt, 0.0), record=True)
        figures.trajectory_figure(traj, sim, "t", name)
        ax = drawn[name].axes[0]
        at = [tuple(np.round(line.get_xydata()[0], 9)) for line in ax.lines if line.get_marker() == marker]
        events = figures._events(traj[key][:, 0])
        assert events and len(at) == len(events)
        assert at == [tuple(np.round(traj["pose"][k, 0, i, :2], 9)) for k, i in events]


def test_two_scenarios_with_one_name_are_refused_not_merged(tmp_path, capsys):
    for tag, end in (("a", 2), ("b", 3)):
        (tmp_path / f"{tag}.toml").write_text(
            f'name = "twin"\noffsets = [[0, 0]]\n[path]\nkind = "line"\nstart = [0, 0]\nend = [{end}, 0]\n'
        )
    out = tmp_path / "out"
    args = ["--scenario", str(tmp_path / "a.toml"), "--scenario", str(tmp_path / "b.toml"), "--out", str(out)]
    code, _, err = run_cli(args, capsys)
    assert code == 2 and "are both named 'twin'" in err and not out.exists()


def test_an_out_folder_of_other_files_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("not ours")
    code, _, err = run_cli(["--out", str(out), "--quiet", "--no-figures"], capsys)
    assert code == 2 and "holds files that are not a previous evaluation's" in err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    # a previous run's folder is ours to replace, even with its figures
    prev = tmp_path / "prev"
    assert run_cli(["--out", str(prev), "--quiet"], capsys)[0] == 0
    assert run_cli(["--out", str(prev), "--quiet", "--no-figures"], capsys)[0] == 0
    assert not list(prev.glob("*.png"))  # replaced whole: no stale figures
    (prev / "results.json").write_text("{}")  # a results.json that is not ours
    assert run_cli(["--out", str(prev), "--quiet", "--no-figures"], capsys)[0] == 2


def test_p_values_keep_two_digits_however_small():
    """summary.md printed a Wilcoxon p of 3e-14 as 0 (the spread formatter's rounding)."""
    from baselines.evaluate import _p_value

    assert [_p_value(p) for p in (0.0213, 3e-14, 0.0, None)] == ["0.021", "3e-14", "< 1e-300", "-"]
