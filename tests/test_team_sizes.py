"""Teams of several sizes: random fields of any team size, a training batch of mixed teams
(``MixedTeamVecEnv``, ``--team-sizes``), and evaluation on a team size not trained on
(``train.evaluate --n-robots``)."""

import json

import numpy as np
import pytest

import vs_formation_env as vfe
from train import evaluate as train_evaluate
from train import residual_ppo
from train.export import from_sb3
from train.policy import env_options, load_model
from vs_formation_env.sb3_vec_env import FormationVecEnv, MixedTeamVecEnv, team_shares
from vs_formation_env.scenarios import DIAMOND, PAIR, TRIANGLE, RandomFieldSampler, team_offsets


def test_a_field_is_the_same_for_any_team_size_and_its_formation_is_the_teams():
    default = vfe.random_field("medium", 1000007, "test")
    for n in (1, 2, 3, 4, 5, 8):
        sc = vfe.random_field("medium", 1000007, "test", n_robots=n)
        assert sc.n_robots == n and sc.offsets == team_offsets(n)
        assert sc.obstacles == default.obstacles  # the draws do not depend on N
        assert np.array_equal(sc.path.table, default.path.table) and sc.name == default.name
    assert vfe.random_field("hard", 1000007, "test").offsets == DIAMOND
    assert (team_offsets(2), team_offsets(3), team_offsets(4)) == (PAIR, TRIANGLE, DIAMOND)
    five = np.array(team_offsets(5))  # beyond set 3's: the regular polygon of radius 0.6 m
    assert np.allclose(np.hypot(five[:, 0], five[:, 1]), 0.6) and np.allclose(five[0], (0.6, 0.0))
    assert np.allclose(np.hypot(*(five[1] - five[0])), 2 * 0.6 * np.sin(np.pi / 5))


@pytest.mark.parametrize("n", [0, 9, 2.5, "3", True])
def test_a_team_size_out_of_range_is_one_error_naming_it(n):
    with pytest.raises(ValueError, match=r"n_robots must be an integer in \[1, 8\]"):
        vfe.random_field("medium", 0, "train", n_robots=n)


def test_slots_are_shared_equally_among_the_team_sizes():
    assert team_shares((2, 3, 4), 32) == [16, 11, 8]  # 32, 33 and 32 robot slots
    assert team_shares((3,), 32) == [32]
    assert team_shares((2, 8), 1) == [1, 1]  # every size gets at least one formation


def _mixed(**kw):
    return MixedTeamVecEnv("random_medium_train", (2, 3, 4), n_envs=4, action_mode="residual", max_steps=7, **kw)


def test_a_mixed_batch_steps_and_resets_each_team_as_its_own_vec_env_would():
    mixed = _mixed()
    shares = team_shares((2, 3, 4), 4)  # [2, 1, 1] formations: 4, 3 and 4 slots
    assert mixed.num_envs == 11 and mixed.get_attr("n_robots") == [2] * 4 + [3] * 3 + [4] * 4
    alone = [
        FormationVecEnv(
            RandomFieldSampler("medium", "train", n_robots=k), n_envs=m, action_mode="residual", max_steps=7
        )
        for k, m in zip((2, 3, 4), shares, strict=True)
    ]
    mixed.seed(10)
    for env, offset in zip(alone, (0, 4, 7), strict=True):
        env.seed(10 + offset)  # slot q of the mixed batch has seed 10 + q, as in SB3's VecEnv
    obs = mixed.reset()
    assert np.array_equal(obs, np.concatenate([env.reset() for env in alone]))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(16):  # two whole episodes of 7 steps and more: every team resets twice
        act = rng.uniform(-1, 1, (mixed.num_envs, 2)).astype(np.float32)
        obs, rew, done, infos = mixed.step(act)
        parts = [env.step(act[lo:hi]) for env, lo, hi in zip(alone, (0, 4, 7), (4, 7, 11), strict=True)]
        assert np.array_equal(obs, np.concatenate([p[0] for p in parts]))  # the fresh fields after a reset too
        assert np.array_equal(rew, np.concatenate([p[1] for p in parts]))
        assert np.array_equal(done, np.concatenate([p[2] for p in parts]))
        for got, want in zip(infos, [i for p in parts for i in p[3]], strict=True):
            assert got.keys() == want.keys()
            if "formation" in got:
                assert got["formation"] == want["formation"]
        ends += int(done.sum())
    assert ends == 2 * mixed.num_envs  # each slot ended two episodes (by the clock: max_steps 7)
    sizes = [sc.n_robots for env in mixed.teams for sc in env.core.sim.scenarios]
    assert sizes == [2, 2, 3, 4]  # the fields drawn at the resets kept each team's size


def test_a_mixed_batch_refuses_what_it_cannot_be():
    with pytest.raises(ValueError, match=r"scenario must be a random suite random_<level>_<split>"):
        MixedTeamVecEnv("paper_set1", (2, 3))
    with pytest.raises(ValueError, match=r"team_sizes must be distinct"):
        MixedTeamVecEnv("random_medium_train", (3, 3))
    with pytest.raises(ValueError, match=r"team_sizes must be an integer in \[1, 8\]"):
        MixedTeamVecEnv("random_medium_train", (2, 9))
    with pytest.raises(ValueError, match=r"centralised"):
        MixedTeamVecEnv("random_medium_train", (2, 3), centralised=True)
    mixed = _mixed()
    with pytest.raises(ValueError, match=r"actions must have shape \(11, 2\), got \(10, 2\); nothing was stepped"):
        mixed.step_async(np.zeros((10, 2)))


@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--team-sizes", "2", "2"], "team_sizes must be distinct"),
        (["--team-sizes", "2", "3", "--centralised"], "does not combine with"),
        (["--team-sizes", "2", "3", "--hard-fraction", "0.5"], "does not combine with"),
        (["--team-sizes", "2", "3", "--scenario", "paper_set1"], "need a random_<level>_train scenario"),
    ],
)
def test_team_size_flags_are_checked_before_anything_runs(flags, match):
    with pytest.raises(ValueError, match=match):
        residual_ppo.check_args(residual_ppo.parse_args(flags))


SMALL = ["--n-envs", "2", "--n-steps", "20", "--batch-size", "50", "--n-epochs", "1", "--net-arch", "8"]


@pytest.fixture(scope="module")
def mixed_run(tmp_path_factory):
    """A tiny mixed-team training run over c1_escape, its folder."""
    out = tmp_path_factory.mktemp("mixed") / "run"
    flags = SMALL + ["--team-sizes", "2", "3", "--residual-base", "c1_escape", "--total-timesteps", "200"]
    assert residual_ppo.main(flags + ["--eval-freq", "0", "--out", str(out)]) == 0
    return out


def test_a_mixed_team_run_trains_saves_its_sizes_and_exports_its_actor(mixed_run):
    config = json.loads((mixed_run / "config.json").read_text())
    assert config["team_sizes"] == [2, 3] and config["env_options"]["residual_base"] == "c1_escape"
    model = load_model(str(mixed_run / "model.zip"))
    assert model.n_envs == 2 + 3  # team_shares((2, 3), 2) == [1, 1]: one formation of each size
    saved = vfe.mlp.MlpPolicy.load(str(mixed_run / "model.policy"))
    want = from_sb3(model)
    assert all(np.array_equal(a, b) for a, b in zip(saved.weights, want.weights, strict=True))


def _short(task):
    """A task whose episodes last 2 s: the runs are as long ones begin, and cheap."""
    overrides, opts = task
    return {**overrides, "time_limit": 2.0}, opts


def test_a_model_is_evaluated_on_a_team_size_it_was_not_trained_on(mixed_run, tmp_path, capsys):
    config = json.loads((mixed_run / "config.json").read_text())
    args = residual_ppo.Args(**{k: v for k, v in config.items() if k in residual_ppo.Args.__dataclass_fields__})
    task = (config["scenario_overrides"], env_options(config))
    model = from_sb3(load_model(str(mixed_run / "model.zip")))
    five_args, five = train_evaluate.other_task(args, task, None, 5)  # --n-robots 5
    assert five[0] == {"dt": 0.01, "n_robots": 5} and five_args == args
    runs = residual_ppo.evaluate_model(model, five_args, str(tmp_path / "n5"), [1000000], False, _short(five), steps=1)
    assert {r["scenario"] for r in runs} == {"random_medium_test_n5"}
    assert {r["policy"] for r in runs} == {"c1", "c2", "c1_escape", "model"}
    # the runs are those of 5-robot fields: C1 there as the harness runs it on the same field
    field = vfe.random_field("medium", 1000000, "test", n_robots=5, dt=0.01, time_limit=2.0)
    metrics, _ = vfe.rollout(vfe.FormationSim([field]), vfe.C1Policy(), seed=[1000000])
    c1 = next(r for r in runs if r["policy"] == "c1")
    assert c1["metrics"]["f_obj_integral"] == metrics[0]["f_obj_integral"]
    set3_args, set3 = train_evaluate.other_task(args, task, "paper_set3", 2)  # --scenario paper_set3 --n-robots 2
    runs = residual_ppo.evaluate_model(model, set3_args, str(tmp_path / "s3"), [1000000], False, _short(set3), steps=1)
    assert {r["scenario"] for r in runs} == {"paper_set3_n2"}


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--n-robots", "9"], "n_robots must be an integer in [1, 8]"),
        (["--scenario", "paper_set3", "--n-robots", "5"], "n_robots must be one of"),
        (["--scenario", "random_hard_test_1000000"], "is one field: name the suite, e.g. random_hard"),
        (["--scenario", "paper_set1", "--n-robots", "2"], "unknown key(s) ['n_robots']"),
    ],
)
def test_a_scenario_or_team_size_the_model_cannot_take_is_one_line(mixed_run, tmp_path, capsys, flags, message):
    out = tmp_path / "bad"
    assert train_evaluate.main(["--model", str(mixed_run), "--out", str(out), "--no-figures", *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_the_base_controllers_validation_runs_are_run_once_and_equal_a_fresh_run(mixed_run, tmp_path, monkeypatch):
    import baselines.evaluate as be

    model = from_sb3(load_model(str(mixed_run / "model.zip")))
    a = residual_ppo.Args(residual_base="c1_escape", out=str(tmp_path), eval_seeds=2, dt=0.01)
    task = _short(residual_ppo.task_of(a))
    seeds = [2000000, 2000001]

    def evaluate(name, cache=None):
        return residual_ppo.evaluate_model(
            model, a, str(tmp_path / name), seeds, False, task, "val", steps=5, cache=cache
        )

    fresh = evaluate("fresh")
    cache: dict = {}
    evaluate("first", cache)
    assert sorted(k[0][1] for k in cache) == ["c1", "c1_escape"]
    ran = []
    real = be.run_job
    monkeypatch.setattr(be, "run_job", lambda job, **kw: ran.append(job.policy_spec) or real(job, **kw))
    again = evaluate("again", cache)
    assert ran == ["model"]  # the scripted runs came from the cache
    assert again == fresh
