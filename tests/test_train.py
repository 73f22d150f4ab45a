import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import types

import numpy as np
import pytest

import vs_formation_env as vfe
from train import residual_ppo
from train.policy import LearnedPolicy, load_model
from vs_formation_env.sb3_vec_env import FormationVecEnv
from vs_formation_env.task import EnvOptions

ROOT = pathlib.Path(__file__).resolve().parents[1]
SMALL = [
    "--n-envs",
    "2",
    "--n-steps",
    "50",
    "--batch-size",
    "100",
    "--n-epochs",
    "1",
    "--eval-freq",
    "0",
    "--scenario",
    "random_easy_train",
    "--net-arch",
    "32",
    "32",
]


def test_vecenv_spaces_reset_and_step():
    v = FormationVecEnv("paper_set1", n_envs=3)
    assert v.num_envs == 9
    v.seed(4)
    obs = v.reset()
    assert obs.shape == (9, 58) and obs.dtype == np.float32
    assert all(v.observation_space.contains(o) for o in obs)
    obs, rew, done, infos = v.step(np.zeros((9, 2), dtype=np.float32))
    assert obs.shape == (9, 58) and rew.shape == (9,) and done.shape == (9,) and len(infos) == 9
    assert v.get_attr("n_robots") == [3] * 9 and v.env_method("baseline_actions", indices=[0])[0].shape == (2,)
    c = FormationVecEnv("paper_set1", n_envs=3, centralised=True)
    assert c.num_envs == 3 and c.reset().shape == (3, 174) and c.action_space.shape == (6,)


def test_vecenv_auto_reset_fills_terminal_observation_and_truncation():
    v = FormationVecEnv("paper_set1", n_envs=2, max_steps=5)
    v.seed(0)
    first = v.reset()
    for _ in range(5):
        obs, rew, done, infos = v.step(np.zeros((6, 2), dtype=np.float32))
    assert done.all()
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])
    np.testing.assert_array_equal(obs, first)  # reset to the same seeds' starts (fixed scenario, no noise)
    assert infos[0]["formation"]["duration"] == pytest.approx(0.05)
    # a collision is a termination, not a truncation
    hit = FormationVecEnv(
        vfe.Scenario(
            name="hit",
            path={"kind": "line", "start": [0, 0], "end": [4, 0]},
            offsets=((0, 0),),
            obstacles=((0.3, 0.0, 0.2, 0.3),),
            path_law="time",
        ),
        n_envs=1,
    )
    hit.reset()
    for _ in range(100):
        _, _, done, infos = hit.step(np.array([[1.0, 0.0]], dtype=np.float32))
        if done[0]:
            break
    assert done[0] and infos[0]["TimeLimit.truncated"] is False and infos[0]["formation"]["collisions"] == 1


def test_vecenv_seeding_is_honoured():
    def first_obs(seed):
        v = FormationVecEnv("random_medium_train", n_envs=2, init_pos_noise=0.1)
        v.seed(seed)
        return v.reset()

    np.testing.assert_array_equal(first_obs(5), first_obs(5))
    assert not np.array_equal(first_obs(5), first_obs(6))


def test_zero_residual_returns_equal_the_scripted_baseline_bit_for_bit():
    v = FormationVecEnv("paper_set1", n_envs=2, action_mode="residual", max_steps=400)
    v.seed(10)
    v.reset()
    returns = np.zeros(6)
    for _ in range(400):
        _, rew, done, _ = v.step(np.zeros((6, 2), dtype=np.float32))
        returns += rew
    assert done.all()
    for b in range(2):
        e = vfe.parallel_env("paper_set1", max_steps=400)
        obs, _ = e.reset(seed=10 + 3 * b)  # env b takes the seed of its first slot
        pol, ret = vfe.scripted_policy("c1", e), np.zeros(3)
        while e.agents:
            obs, r, *_ = e.step(pol.act(obs))
            ret += [r[a] for a in e.possible_agents]
        np.testing.assert_array_equal(returns[3 * b : 3 * b + 3], ret)


@pytest.mark.parametrize(
    "flags",
    [{}, {"decision_period": 1, "residual_scale": 0.3, "include_c1_action": False, "shield_clearance": 0.0}],
    ids=["default recipe", "short-horizon recipe"],
)
def test_untrained_residual_policy_is_c1_exactly(tmp_path, flags):
    args = residual_ppo.Args(n_envs=2, out=str(tmp_path), **flags)
    model = residual_ppo.new_model(args, residual_ppo.make_venv(args)[0])
    sc = vfe.get_scenario("paper_set1")
    _, options = residual_ppo.task_of(args)  # the task the model is trained and evaluated on
    assert options.action_mode == "residual" and options.residual_scale == args.residual_scale
    (m_ppo,), _ = vfe.rollout(vfe.FormationSim(sc), LearnedPolicy(model, options))
    (m_c1,), _ = vfe.rollout(vfe.FormationSim(sc), vfe.C1Policy())
    assert m_ppo == m_c1


def test_the_dynamic_level_trains_with_what_it_needs_to_see_and_starts_as_c1(tmp_path):
    args = residual_ppo.Args(n_envs=2, out=str(tmp_path), scenario="random_dynamic_train", observe_dynamics=True)
    venv, _ = residual_ppo.make_venv(args)
    layout = residual_ppo.task_of(args)[1].layout
    assert "obstacle_velocity" in layout.slices and venv.observation_space.shape == (layout.size,)
    model = residual_ppo.new_model(args, venv)
    sc = vfe.get_scenario("random_dynamic_train_5")  # moving obstacles, noise C1 senses, a delay
    (m_ppo,), _ = vfe.rollout(vfe.FormationSim(sc), LearnedPolicy(model, residual_ppo.task_of(args)[1]))
    (m_c1,), _ = vfe.rollout(vfe.FormationSim(sc), vfe.C1Policy())
    assert m_ppo == m_c1


@pytest.mark.slow
def test_smoke_training_resume_and_checkpoints(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert residual_ppo.main(SMALL + ["--total-timesteps", "2400", "--checkpoint-freq", "600", "--out", out]) == 0
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("step ")]
    assert len(lines) == 4 and "of 2400 (100%)" in lines[-1] and "agent-steps/s" in lines[-1]  # one per checkpoint
    assert load_model(os.path.join(out, "model.zip")).num_timesteps == 2400
    assert (
        residual_ppo.main(SMALL + ["--total-timesteps", "4800", "--checkpoint-freq", "600", "--out", out, "--resume"])
        == 0
    )
    model = load_model(os.path.join(out, "checkpoints", "last.zip"))
    assert model.num_timesteps == 4800
    names = set(os.listdir(os.path.join(out, "checkpoints")))
    assert {"last.zip", "step_600.zip", "step_2400.zip", "step_4200.zip"} <= names
    assert not [n for n in names if ".tmp" in n]
    assert os.listdir(os.path.join(out, "tb"))


def _saved_run(out, *flags):
    """A run folder as training leaves it: config.json of these flags (the checkpoint is the caller's)."""
    args = residual_ppo.Args(**vars(residual_ppo.build_parser().parse_args([*SMALL, *flags, "--out", str(out)])))
    (out / "checkpoints").mkdir(parents=True)
    (out / "config.json").write_text(json.dumps(residual_ppo.run_config(args)))


def test_missing_or_corrupt_checkpoint_is_a_clear_error(tmp_path, capsys):
    out = tmp_path / "run"
    assert residual_ppo.main(SMALL + ["--out", str(out), "--resume"]) == 2
    assert "holds no run to continue" in capsys.readouterr().err
    _saved_run(out)
    (out / "checkpoints" / "last.zip").write_bytes(b"not a zip file at all")
    assert residual_ppo.main(SMALL + ["--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "is corrupt or not an SB3 PPO model" in err and "Traceback" not in err


def test_resume_refuses_changed_flags_and_a_run_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    _saved_run(out, "--residual-scale", "0.3")
    (out / "checkpoints" / "last.zip").write_bytes(b"x")
    before = (out / "config.json").read_text()
    assert residual_ppo.main(SMALL + ["--out", str(out), "--resume", "--residual-scale", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "flags differ from its config.json: --residual-scale 0.3 -> 0.5" in err
    assert residual_ppo.main(SMALL + ["--out", str(out)]) == 2
    assert "already holds a run; pass --resume to continue it or --force" in capsys.readouterr().err
    assert (out / "config.json").read_text() == before  # nothing was written


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--gamma", "2"], "--gamma must be a number in (0.0, 1.0]"),
        (["--gamma", "0"], "--gamma must be a number in (0.0, 1.0]"),
        (["--learning-rate=-1e-3"], "--learning-rate must be a number in (0.0, 1.0]"),
        (["--gae-lambda", "1.5"], "--gae-lambda must be a number in [0.0, 1.0]"),
        (["--log-std-init", "nan"], "--log-std-init must be a number in [-20.0, 2.0]"),
        (["--net-arch", "0"], "--net-arch must be one or more layer sizes >= 1"),
        (["--residual-scale=-1"], "--residual-scale must be a finite number in [0.0, 10.0]"),
        (["--eval-seeds", "101"], "--eval-seeds must be at most 100"),
        (["--hard-fraction", "1.5"], "--hard-fraction must be a number in [0, 1]"),
        (["--hard-pool", "0"], "--hard-pool must be in [1, 1000000]"),
        (["--trapped-starts", "-0.1"], "--trapped-starts must be a number in [0, 1]"),
        (["--curriculum-steps", "0"], "--curriculum-steps must be >= 1"),
        (["--curriculum", "hard"], "--curriculum 'hard' has 4 robots and the training level 'easy' 3"),
        (["--curriculum", "eazy"], "--curriculum must be one of"),
        (["--hard-fraction", "0.5", "--scenario", "paper_set1"], "need a random_<level>_train scenario"),
        (["--curriculum", "easy"], "--curriculum 'easy' is the training level itself"),
        (["--hard-pool", "500"], "--hard-pool does nothing without --hard-fraction or --trapped-starts"),
        (["--curriculum-steps", "500"], "--curriculum-steps does nothing without --curriculum"),
    ],
)
def test_bad_hyper_parameters_exit_2_before_anything_is_written(tmp_path, capsys, flags, message):
    out = tmp_path / "run"
    assert residual_ppo.main(SMALL + flags + ["--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_second_writer_of_a_run_folder_is_refused_by_path_symlink_or_resume(tmp_path, capsys):
    from train import rllib_ppo
    from vs_formation_env.io import folder_lock

    out, link = tmp_path / "run", tmp_path / "link"
    link.symlink_to(out, target_is_directory=True)
    _saved_run(out)
    (out / "checkpoints" / "last.zip").write_bytes(b"x")
    with folder_lock(out):  # a run writing the folder
        before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
        for flags in ([], ["--force"], ["--resume"]):
            for target in (out, link):
                assert residual_ppo.main(SMALL + flags + ["--out", str(target)]) == 2
                assert "another run is writing" in _one_line(capsys.readouterr().err)
        for target in (out, link):  # train.rllib_ppo takes the lock before it needs Ray
            assert rllib_ppo.main(["--out", str(target), "--force"]) == 2
            assert "another run is writing" in _one_line(capsys.readouterr().err)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written
    assert (out / "checkpoints" / "last.zip").read_bytes() == b"x"


def test_the_lock_is_held_for_the_whole_training_run(tmp_path, monkeypatch):
    from vs_formation_env.io import FolderBusy, folder_lock

    seen = []

    def train_under_test(a):  # where the run trains: another writer must be refused all along
        with pytest.raises(FolderBusy):
            with folder_lock(a.out):
                pass
        seen.append(a.out)
        return 0

    monkeypatch.setattr(residual_ppo, "_train", train_under_test)
    assert residual_ppo.main(SMALL + ["--out", str(tmp_path / "run")]) == 0
    assert seen == [str(tmp_path / "run")]
    with folder_lock(tmp_path / "run"):  # released at the end
        pass


@pytest.mark.parametrize("trainer", ["train.residual_ppo", "train.rllib_ppo"])
def test_resume_and_force_together_are_refused(trainer, tmp_path, capsys):
    from train import rllib_ppo

    module = residual_ppo if trainer == "train.residual_ppo" else rllib_ppo
    assert module.main(["--resume", "--force", "--out", str(tmp_path / "run")]) == 2
    assert _one_line(capsys.readouterr().err) == (
        "error: --resume and --force exclude each other: continue the run, or start it afresh"
    )
    assert list(tmp_path.iterdir()) == []  # refused before anything, the lock file included


@pytest.mark.parametrize(
    "content, says",
    [
        (b'{"seed": 0', "is not valid JSON (Expecting ',' delimiter: line 1 column 11 (char 10))"),
        (b"[1, 2]", "holds an array, not an object of the run's flags"),
        (b"null", "holds null, not an object of the run's flags"),
        (b"\xff\xfe{}", "is not valid JSON ("),
    ],
    ids=["cut short", "an array", "null", "not UTF-8"],
)
def test_a_corrupt_or_non_object_config_json_on_resume_is_named(content, says, tmp_path, capsys):
    from train import rllib_ppo

    out = tmp_path / "run"
    _saved_run(out)
    (out / "checkpoints" / "last.zip").write_bytes(b"x")
    (out / "config.json").write_bytes(content)
    assert residual_ppo.main(SMALL + ["--out", str(out), "--resume"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"error: --resume: {str(out / 'config.json')!r} ") and says in line
    rllib = tmp_path / "rllib"  # a train.rllib_ppo run folder with a checkpoint
    (rllib / "checkpoints" / "iter_000001").mkdir(parents=True)
    (rllib / "checkpoints" / "iter_000001" / "rllib_checkpoint.json").write_text("{}")
    (rllib / "checkpoints" / "last.json").write_text('{"checkpoint": "iter_000001"}')
    (rllib / "config.json").write_bytes(content)
    assert rllib_ppo.main(["--out", str(rllib), "--resume"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"error: --resume: {str(rllib / 'config.json')!r} ") and says in line
    assert (out / "config.json").read_bytes() == content == (rllib / "config.json").read_bytes()


@pytest.mark.parametrize("out", ["/proc/vfe_run", "/proc/vfe_no_such/run"])
def test_training_into_an_out_where_nothing_can_be_written_is_one_line(out, capsys):
    assert residual_ppo.main(SMALL + ["--out", out]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("error: cannot ") and repr(out) in line


def test_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert residual_ppo.main(SMALL + ["--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_a_flag_left_out_on_resume_keeps_the_run_s_value(tmp_path):
    """Resuming without repeating a flag continues the run as it was, reporting flags included: a
    run without evaluations (--eval-freq 0) used to resume with the default evaluations."""
    out = tmp_path / "run"
    assert residual_ppo.main(SMALL + ["--eval-freq", "0", "--total-timesteps", "300", "--out", str(out)]) == 0
    args = residual_ppo.parse_args(["--resume", "--total-timesteps", "600", "--out", str(out)])
    saved = json.loads((out / "config.json").read_text())
    assert args.eval_freq == 0 and args.scenario == saved["scenario"] and args.n_envs == saved["n_envs"]
    assert args.total_timesteps == 600
    assert residual_ppo.main(["--resume", "--total-timesteps", "600", "--out", str(out)]) == 0
    assert not (out / "eval").exists() and not (out / "eval_final").exists()
    assert json.loads((out / "config.json").read_text())["eval_freq"] == 0


def test_resume_seeds_new_episodes():
    a = residual_ppo.Args()
    assert residual_ppo.resume_seed(a, 1000) != residual_ppo.resume_seed(a, 2000)
    assert residual_ppo.resume_seed(a, 1000) == residual_ppo.resume_seed(residual_ppo.Args(), 1000)


def test_bad_training_arguments(capsys):
    assert residual_ppo.main(["--action-mode", "torque"]) == 2
    assert "--action-mode must be" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_leaves_a_usable_checkpoint(tmp_path, sig, code, word):
    out = str(tmp_path / "run")
    cmd = [
        sys.executable,
        "-m",
        "train.residual_ppo",
        *SMALL,
        "--total-timesteps",
        "10000000",
        "--checkpoint-freq",
        "100000000",
        "--out",
        out,
    ]
    # a pytest-xdist worker may run with SIGINT ignored, which a child inherits (and Python then
    # installs no KeyboardInterrupt for it): the child starts with Ctrl-C as a terminal gives it
    proc = subprocess.Popen(
        cmd,
        stderr=subprocess.PIPE,
        text=True,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    while not os.path.exists(os.path.join(out, "tb")) and time.time() < deadline:
        time.sleep(0.5)
    time.sleep(8)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert f"{word} at" in err and "continue with --resume" in err
    assert load_model(os.path.join(out, "checkpoints", "last.zip")).num_timesteps > 0


@pytest.mark.slow
def test_train_evaluate_cli(tmp_path, capsys):
    from train.evaluate import main as evaluate_main

    out = str(tmp_path / "run")
    assert residual_ppo.main(SMALL + ["--total-timesteps", "600", "--out", out]) == 0
    assert (
        evaluate_main(
            [
                "--model",
                os.path.join(out, "model.zip"),
                "--out",
                str(tmp_path / "ev"),
                "--seeds",
                "1000000-1000001",
                "--no-figures",
                "--quiet",
            ]
        )
        == 0
    )
    text = (tmp_path / "ev" / "summary.md").read_text()
    assert "| model |" in text and "| c1 |" in text and "| c2 |" in text
    assert "## Paired comparisons against c1" in text
    assert evaluate_main(["--model", str(tmp_path / "nope.zip"), "--out", str(tmp_path / "x")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad_seeds = ["--model", os.path.join(out, "model.zip"), "--out", str(tmp_path / "y"), "--seeds", "3"]
    assert evaluate_main(bad_seeds) == 2 and "must all be test seeds" in capsys.readouterr().err


def test_config_saves_the_full_task_and_evaluation_rebuilds_it():
    from train.policy import env_options
    from train.residual_ppo import Args, run_config, task_of
    from vs_formation_env.task import OPTION_NAMES

    a = Args(action_mode="absolute", residual_scale=0.5, dt=0.02)
    config = json.loads(json.dumps(run_config(a)))  # as written to and read from config.json
    assert set(config["env_options"]) == set(OPTION_NAMES)
    assert config["scenario_overrides"] == {"dt": 0.02}
    assert env_options(config) == task_of(a)[1]
    assert env_options(config).residual_scale == 0.5 and env_options(config).action_mode == "absolute"


def test_env_options_round_trip_and_reject_unknown_gains():
    opts = EnvOptions(gamma_cap=50.0, c1_gains=vfe.C1Gains(c1=3.0))
    assert EnvOptions.from_dict(opts.to_dict()) == opts
    with pytest.raises(ValueError, match="c1_gains: unknown key"):
        EnvOptions(c1_gains={"c9": 1.0})
    with pytest.raises(ValueError, match="env options: unknown key"):
        EnvOptions.from_dict({"gamma_kap": 1.0})


def test_learned_policy_decides_every_decision_period_steps():
    class Counter:
        """A model whose action is the number of predictions so far (scaled), to see when it decides."""

        calls = 0

        def predict(self, slots, deterministic=True):
            Counter.calls += 1
            return np.full((slots.shape[0], 2), 0.01 * Counter.calls), None

    opts = EnvOptions(action_mode="absolute", decision_period=4)
    sim = vfe.FormationSim(vfe.get_scenario("paper_set1"))
    pol = LearnedPolicy(Counter(), opts)
    sim.reset(seed=0)
    pol.reset(sim)
    seen = []
    for _ in range(12):
        a = pol.act(sim)
        seen.append(a[0, 0, 0])
        sim.step(a)
    assert Counter.calls == 3
    assert seen == [seen[0]] * 4 + [seen[4]] * 4 + [seen[8]] * 4 and len(set(seen)) == 3


@pytest.mark.slow
def test_the_shipped_model_evaluates_without_training(tmp_path, capsys):
    """models/residual_medium.zip with its config: the documented task, runnable as the README says."""
    from train.evaluate import main as evaluate_main
    from train.policy import env_options, read_config

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    model = os.path.join(root, "models", "residual_medium.zip")
    opts = env_options(read_config(model))
    assert (opts.decision_period, opts.residual_scale, opts.include_c1_action, opts.shield_clearance) == (
        10,
        2.0,
        True,
        0.05,
    )
    out = tmp_path / "ev"
    assert (
        evaluate_main(["--model", model, "--out", str(out), "--seeds", "1000000-1000001", "--no-figures", "--quiet"])
        == 0
    )
    comps = json.loads((out / "results.json").read_text())["comparisons"]
    assert {c["policy"] for c in comps} == {"c2", "model"} and all(c["n_seeds"] == 2 for c in comps)


def test_train_evaluate_takes_a_run_folder_as_the_model(tmp_path, capsys):
    import shutil

    from train import evaluate as train_evaluate

    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(ROOT / "models" / "residual_medium.zip", run / "model.zip")
    shutil.copy(ROOT / "models" / "residual_medium.config.json", run / "config.json")
    args = ["--model", str(run), "--out", str(tmp_path / "ev"), "--seeds", "1000000", "--no-figures", "--quiet"]
    assert train_evaluate.main(args) == 0
    assert (tmp_path / "ev" / "results.json").exists()


def _evaluation(out, steps, f_obj, collisions=0, unfinished=0, c1_unfinished=1, weights=True):
    """An ``eval/step_<steps>/`` folder as a periodic evaluation leaves it, with hand-set verdicts."""
    folder = out / "eval" / f"step_{steps}"
    folder.mkdir(parents=True)
    comparison = {
        "policy": "model",
        "baseline": "c1",
        "collision_runs": {"policy": collisions, "baseline": 0},
        "unfinished_runs": {"policy": unfinished, "baseline": c1_unfinished},
        "metrics": {"f_obj_integral": {"mean": f_obj, "baseline_mean": 100.0, "ratio_of_means": f_obj / 100.0}},
    }
    results = {"config": {"model_steps": steps}, "comparisons": [comparison]}
    (folder / "results.json").write_text(json.dumps(results))
    if weights:
        (folder / "model.zip").write_bytes(b"weights")


def test_selection_takes_the_lowest_passing_mean_on_the_validation_seeds(tmp_path):
    args = residual_ppo.Args(out=str(tmp_path), eval_seeds=10)
    _evaluation(tmp_path, 100, 60.0)
    _evaluation(tmp_path, 200, 40.0, collisions=1)  # lower, but a run collided
    _evaluation(tmp_path, 300, 45.0, unfinished=2)  # lower, but more unfinished runs than C1's 1
    _evaluation(tmp_path, 400, 50.0)  # the lowest that passes
    _evaluation(tmp_path, 500, 10.0)  # after the steps considered (a later part of a resumed run)
    _evaluation(tmp_path, 450, 5.0, weights=False)  # results without the weights: not a candidate
    sel = residual_ppo.select_model(args, 450)
    assert sel["chosen"] == os.path.join("eval", "step_400", "model.zip") and sel["chosen_steps"] == 400
    assert [c["steps"] for c in sel["candidates"]] == [100, 200, 300, 400]
    assert [c["passes"] for c in sel["candidates"]] == [True, False, False, True]
    assert sel["validation_seeds"] == [2000000, 2000009]
    assert json.loads((tmp_path / "eval" / "selection.json").read_text()) == sel
    # nothing passes: the fewest collision runs, then unfinished runs, then the lowest mean
    args = residual_ppo.Args(out=str(tmp_path / "none"))
    _evaluation(tmp_path / "none", 100, 1.0, collisions=3)
    _evaluation(tmp_path / "none", 200, 9.0, collisions=1, unfinished=4)
    _evaluation(tmp_path / "none", 300, 8.0, collisions=1, unfinished=4)  # as safe, lower mean
    _evaluation(tmp_path / "none", 400, 2.0, collisions=2)
    sel = residual_ppo.select_model(args, 400)
    assert sel["chosen"] == os.path.join("eval", "step_300", "model.zip") and sel["chosen_steps"] == 300
    assert not any(c["passes"] for c in sel["candidates"])
    # no evaluation at all: the final weights
    sel = residual_ppo.select_model(residual_ppo.Args(out=str(tmp_path / "empty")), 100)
    assert sel["chosen"] == os.path.join("checkpoints", "last.zip") and sel["chosen_steps"] == 100


def test_a_selecting_run_ships_the_chosen_weights_and_tests_them(tmp_path, capsys):
    out = tmp_path / "run"
    flags = [f for f in SMALL if f not in ("--eval-freq", "0")]
    code = residual_ppo.main(
        flags + ["--total-timesteps", "1200", "--eval-freq", "400", "--eval-seeds", "2", "--out", str(out)]
    )
    assert code == 0
    sel = json.loads((out / "eval" / "selection.json").read_text())
    steps = [c["steps"] for c in sel["candidates"]]  # every 400 agent-steps, at the next whole vec step
    assert len(steps) == 3 and 400 <= steps[0] < 406 and steps[-1] == 1200  # the final weights are one too
    chosen = load_model(str(out / sel["chosen"]))
    shipped = load_model(str(out / "model.zip"))
    assert shipped.num_timesteps == sel["chosen_steps"]
    for a, b in zip(chosen.policy.parameters(), shipped.policy.parameters(), strict=True):
        assert np.array_equal(a.detach().numpy(), b.detach().numpy())
    assert load_model(str(out / "checkpoints" / "last.zip")).num_timesteps == 1200
    final = json.loads((out / "eval_final" / "results.json").read_text())
    assert final["config"]["model_steps"] == sel["chosen_steps"] and final["config"]["split"] == "test"
    assert f"model.zip: {sel['chosen']}" in capsys.readouterr().err


def test_curriculum_hands_over_linearly_and_hard_fields_keep_their_share():
    a = residual_ppo.Args(curriculum="easy", curriculum_steps=1000, hard_fraction=0.25)
    assert residual_ppo.mixture_weights(a, 0) == [1.0, 0.0, 0.0]
    assert residual_ppo.mixture_weights(a, 500) == [0.5, 0.375, 0.125]
    assert residual_ppo.mixture_weights(a, 5000) == [0.0, 0.75, 0.25]
    assert residual_ppo.mixture_weights(residual_ppo.Args(hard_fraction=0.25), 0) == [0.75, 0.25]
    assert residual_ppo.training_source(residual_ppo.Args()) == "random_medium_train"  # no mixture: as named
    # the training envs start on the curriculum's level, and each rollout follows the schedule
    a = residual_ppo.Args(scenario="random_medium_train", curriculum="easy", curriculum_steps=1000, n_envs=4)
    venv, mix = residual_ppo.make_venv(a)
    assert {sc.meta["level"] for sc in venv.venv.core.sim.scenarios} == {"easy"}
    callback = residual_ppo.callbacks(a, mix)
    callback.model = types.SimpleNamespace(num_timesteps=250)
    callback._on_rollout_start()
    assert mix.weights == (0.75, 0.25)


def test_hard_fields_are_those_where_c1_struggles(tmp_path, capsys):
    a = residual_ppo.Args(hard_fraction=0.5, hard_pool=40, out=str(tmp_path))
    hard = residual_ppo.hard_seeds(a)
    fields = [vfe.random_field("medium", k, "train") for k in range(40)]
    metrics, _ = vfe.rollout(vfe.FormationSim(fields), vfe.C1Policy(), seed=list(range(40)))
    struggles = [k for k, m in enumerate(metrics) if m["trapped_robots"] or not m["completed"] or m["collisions"]]
    assert hard == struggles and 0 < len(hard) < 40
    assert not (tmp_path / "hard_seeds.json").exists()  # finding them writes nothing
    residual_ppo.write_hard_seeds(a, hard)
    saved = json.loads((tmp_path / "hard_seeds.json").read_text())
    assert saved["seeds"] == hard and saved["screened"] == [0, 39] and saved["level"] == "medium"
    mix = residual_ppo.training_source(a, hard)
    assert mix.pools == [("medium", None), ("medium", tuple(hard))] and mix.weights == (0.5, 0.5)
    assert f"{len(hard)} of 40 fields are hard" in capsys.readouterr().err


def test_a_curriculum_run_with_hard_fields_trains_and_resumes(tmp_path):
    out = str(tmp_path / "run")
    flags = ["random_medium_train" if f == "random_easy_train" else f for f in SMALL]
    flags += ["--curriculum", "easy", "--curriculum-steps", "600", "--hard-fraction", "0.5", "--hard-pool", "12"]
    assert residual_ppo.main(flags + ["--total-timesteps", "1200", "--out", out]) == 0
    hard = json.loads(open(os.path.join(out, "hard_seeds.json")).read())["seeds"]
    assert residual_ppo.main(flags + ["--total-timesteps", "1800", "--out", out, "--resume"]) == 0
    assert json.loads(open(os.path.join(out, "hard_seeds.json")).read())["seeds"] == hard  # read back, not redrawn
    assert load_model(os.path.join(out, "checkpoints", "last.zip")).num_timesteps == 1800


def test_a_linear_learning_rate_falls_to_zero_and_never_below():
    rate = residual_ppo.learning_rate(residual_ppo.Args(lr_schedule="linear", learning_rate=4e-4))
    assert rate(1.0) == 4e-4 and rate(0.25) == pytest.approx(1e-4) and rate(0.0) == 0.0
    assert rate(-0.002) == 0.0  # the last whole rollout can end past --total-timesteps
    constant = residual_ppo.Args(learning_rate=4e-4, lr_schedule="constant")
    assert residual_ppo.learning_rate(constant) == 4e-4  # the number itself


def test_a_linear_learning_rate_survives_a_checkpoint_and_resume(tmp_path, capsys):
    out = str(tmp_path / "run")
    flags = SMALL + ["--lr-schedule", "linear", "--learning-rate", "1e-3", "--out", out]
    assert residual_ppo.main(flags + ["--total-timesteps", "1200"]) == 0
    model = load_model(os.path.join(out, "checkpoints", "last.zip"))
    assert model.lr_schedule(0.5) == pytest.approx(5e-4) and model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert residual_ppo.main(flags + ["--total-timesteps", "2400", "--resume"]) == 0
    lr = load_model(os.path.join(out, "checkpoints", "last.zip")).policy.optimizer.param_groups[0]["lr"]
    assert lr == 0.0  # the last update of the resumed run was at (or past) --total-timesteps
    assert residual_ppo.main(SMALL + ["--lr-schedule", "cosine", "--out", str(tmp_path / "x")]) == 2
    assert "--lr-schedule must be 'constant' or 'linear'" in capsys.readouterr().err


def test_trapped_snapshots_are_where_c1_ends_trapped():
    from train.trapped import trapped_snapshots

    fields = [vfe.random_field("medium", k, "train") for k in range(24)]
    snaps = trapped_snapshots(fields)
    metrics, _ = vfe.rollout(vfe.FormationSim(fields), vfe.C1Policy(), seed=0)
    assert [x is not None for x in snaps] == [m["trapped_robots"] > 0 for m in metrics]
    assert any(snaps)
    for b, x in enumerate(snaps):
        if x is not None:  # C1 from the snapshot on is C1 from the start: it stays stuck to the end
            assert x.sim.scenario is fields[b] and 0.0 < x.sim.t < metrics[b]["duration"]


def test_a_vec_env_starts_a_share_of_its_resets_at_snapshots(tmp_path):
    e = vfe.parallel_env("paper_set2", action_mode="residual")
    e.reset(seed=0)
    for _ in range(400):
        e.step({r: np.zeros(2) for r in e.agents})
    snap = e.snapshot()
    expected = e.core.observations()[0]
    v = FormationVecEnv("random_medium_train", n_envs=40, action_mode="residual")
    v.seed(1)
    v.start_from([snap], 0.5, seed=3)
    obs = v.reset().reshape(40, 3, -1)
    started = [b for b in range(40) if v.core.sim.t[b] == snap.sim.t]
    assert 10 <= len(started) <= 30  # binomial(40, 0.5): sd 3.2
    for b in started:
        np.testing.assert_array_equal(obs[b], expected)
    assert all(v.core.sim.t[b] == 0.0 for b in range(40) if b not in started)
    v.start_from([], 0.0)  # off again
    assert (v.reset().reshape(40, 3, -1) is not None) and (v.core.sim.t == 0.0).all()
    with pytest.raises(ValueError, match="fraction must be a finite number in \\[0.0, 1.0\\]"):
        v.start_from([snap], 2.0)
    with pytest.raises(ValueError, match="must not be empty"):
        v.start_from([], 0.5)
    four = vfe.parallel_env("paper_set3_n4")
    four.reset(seed=0)
    with pytest.raises(ValueError, match="a state of 4 robots cannot start an env of 3"):
        v.start_from([four.snapshot()], 0.5)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        v.start_from([snap], 1.0, seed=-1)  # checked before anything changes: still off
    assert (v.reset() is not None) and (v.core.sim.t == 0.0).all()
    fast = vfe.parallel_env("paper_set2", v_max=0.5)
    fast.reset(seed=0)
    with pytest.raises(ValueError, match="\\(v_max, w_max, dt\\) must be the env's \\(0.7, 3.0, 0.01\\)"):
        v.start_from([fast.snapshot()], 0.5)


def test_a_run_with_trapped_starts_trains(tmp_path, capsys):
    out = str(tmp_path / "run")
    flags = ["random_medium_train" if f == "random_easy_train" else f for f in SMALL]
    flags += ["--trapped-starts", "0.5", "--hard-pool", "24", "--total-timesteps", "600", "--out", out]
    assert residual_ppo.main(flags) == 0
    err = capsys.readouterr().err
    assert "trapped starts, from" in err and "fields are hard" in err


def test_a_failing_screen_writes_nothing_and_an_old_run_resumes_only_as_it_was(tmp_path, capsys):
    out = tmp_path / "run"
    flags = ["random_medium_train" if f == "random_easy_train" else f for f in SMALL]
    assert residual_ppo.main(flags + ["--trapped-starts", "0.5", "--hard-pool", "1", "--out", str(out)]) == 2
    assert "C1 struggles on none of the first 1 training fields" in capsys.readouterr().err
    assert not out.exists()
    # a run saved before --lr-schedule existed trained at a constant rate: its resume must say so
    old = tmp_path / "old"
    assert residual_ppo.main(SMALL + ["--lr-schedule", "constant", "--total-timesteps", "600", "--out", str(old)]) == 0
    config = json.loads((old / "config.json").read_text())
    del config["lr_schedule"]
    (old / "config.json").write_text(json.dumps(config))
    resumed = SMALL + ["--total-timesteps", "1200", "--resume", "--out", str(old)]
    assert residual_ppo.main(resumed + ["--lr-schedule", "linear"]) == 2
    assert "--lr-schedule 'constant' -> 'linear'" in capsys.readouterr().err
    assert residual_ppo.main(resumed) == 0  # the flag left out: the run's own, constant, rate
    assert json.loads((old / "config.json").read_text())["lr_schedule"] == "constant"


def test_a_resumed_curriculum_starts_from_the_weights_it_had_reached(tmp_path, monkeypatch):
    out = str(tmp_path / "run")
    flags = ["random_medium_train" if f == "random_easy_train" else f for f in SMALL]
    flags += ["--curriculum", "easy", "--curriculum-steps", "300", "--out", out]  # easy -> medium by step 300
    assert residual_ppo.main(flags + ["--total-timesteps", "600"]) == 0
    made = []
    make = residual_ppo.make_venv
    monkeypatch.setattr(residual_ppo, "make_venv", lambda *a, **k: made.append(make(*a, **k)) or made[-1])
    assert residual_ppo.main(flags + ["--total-timesteps", "900", "--resume"]) == 0  # one rollout of 0.5 s
    fields = made[0][0].venv.core.sim.scenarios  # drawn at the resumed run's first reset; none has ended
    assert {sc.meta["level"] for sc in fields} == {"medium"}
