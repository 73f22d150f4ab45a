"""The residual's base controller (``EnvOptions.residual_base``): a zero residual over
``c1_escape`` is ``c1_escape`` bit for bit, on every face, and a model's base is saved with it."""

import json

import numpy as np
import pytest

import vs_formation_env as vfe
from train import residual_ppo
from train.policy import LearnedPolicy, env_options, read_config
from vs_formation_env.controllers import C1EscapePolicy

# a hard test field where C1 leaves the run unfinished and the escape finishes it (F_obj 399 -> 44)
SEED, STEPS = 1000003, 2500


def _field(**kw):
    return vfe.random_field("hard", SEED, "test", time_limit=STEPS * 0.01, **kw)


def _episode(env, policy=None):
    """(rewards, poses) of every step of one episode of a ParallelEnv: ``policy(obs)`` or zero actions."""
    obs, _ = env.reset(seed=0)
    rewards, poses = [], []
    while env.agents:
        act = policy(obs) if policy else {a: np.zeros(2) for a in env.agents}
        obs, r, _, _, info = env.step(act)
        rewards.append([r[a] for a in env.possible_agents])
        poses.append(env.unwrapped.core.sim.record.pose.copy())
    return np.array(rewards), np.array(poses)


def test_zero_residual_over_c1_escape_is_c1_escape_bit_for_bit_on_the_parallel_env():
    sc = _field()
    zero = _episode(vfe.parallel_env(sc, action_mode="residual", residual_base="c1_escape"))
    scripted_env = vfe.parallel_env(sc)
    pol = vfe.scripted_policy("c1_escape", scripted_env)
    escape = _episode(scripted_env, pol.act)
    np.testing.assert_array_equal(zero[0], escape[0])
    np.testing.assert_array_equal(zero[1], escape[1])
    c1 = _episode(vfe.parallel_env(sc, action_mode="residual"))  # the default base: C1
    assert not np.array_equal(c1[1], zero[1])  # the escape acts on this field within the episode


class _Zero:
    """A model whose deterministic action is zero (a residual that changes nothing)."""

    num_timesteps = 0

    def predict(self, obs, deterministic=True):
        return np.zeros((obs.shape[0], 2), dtype=np.float32), None


def test_a_learned_zero_residual_over_c1_escape_scores_as_c1_escape_in_the_batched_harness():
    sc = _field()
    options = vfe.EnvOptions(action_mode="residual", residual_scale=2.0, residual_base="c1_escape")
    (learned,), _ = vfe.rollout(vfe.FormationSim(sc), LearnedPolicy(_Zero(), options))
    (escape,), _ = vfe.rollout(vfe.FormationSim(sc), C1EscapePolicy())
    (c1,), _ = vfe.rollout(vfe.FormationSim(sc), vfe.C1Policy())
    assert learned == escape
    assert learned["f_obj_integral"] != c1["f_obj_integral"]


def test_the_sb3_vec_env_zero_residual_over_c1_escape_pays_c1_escapes_rewards():
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    sc = _field()
    v = FormationVecEnv(sc, n_envs=1, action_mode="residual", residual_base="c1_escape", max_steps=600)
    v.seed(0)
    v.reset()
    total = np.zeros(v.num_envs)
    for _ in range(600):
        _, rew, done, _ = v.step(np.zeros((v.num_envs, 2), dtype=np.float32))
        total += rew
    assert done.all()
    e = vfe.parallel_env(sc, max_steps=600)
    obs, _ = e.reset(seed=0)
    pol, ret = vfe.scripted_policy("c1_escape", e), np.zeros(len(e.possible_agents))
    while e.agents:
        obs, r, *_ = e.step(pol.act(obs))
        ret += [r[a] for a in e.possible_agents]
    np.testing.assert_array_equal(total, ret)


def test_the_base_is_a_checked_option_saved_and_restored_with_the_model(tmp_path):
    with pytest.raises(ValueError, match="residual_base must be one of 'c1', 'c1_escape'"):
        vfe.EnvOptions(residual_base="c3")
    args = residual_ppo.Args(n_envs=2, out=str(tmp_path), residual_base="c1_escape")
    _, options = residual_ppo.task_of(args)
    assert options.residual_base == "c1_escape"
    config = {"env_options": options.to_dict(), **{"train": "x"}}
    (tmp_path / "config.json").write_text(json.dumps(config))
    assert env_options(read_config(str(tmp_path / "model.zip"))).residual_base == "c1_escape"
    # a config saved before the option existed trained on C1
    legacy = {k: v for k, v in options.to_dict().items() if k != "residual_base"}
    assert vfe.EnvOptions.from_dict(legacy).residual_base == "c1"


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", "\xff\xfe"], ids=["corrupt", "not an object", "not utf-8"])
def test_a_models_unreadable_config_is_one_line_naming_the_file(tmp_path, text, capsys):
    from train import evaluate

    (tmp_path / "model.zip").write_bytes(b"PK")
    (tmp_path / "model.config.json").write_bytes(text.encode("latin-1"))
    assert evaluate.main(["--model", str(tmp_path / "model.zip"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "model.config.json" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_a_snapshot_of_an_escape_based_env_goes_on_bit_for_bit_with_its_detour_sides():
    from vs_formation_env.task import EnvOptions, FormationCore

    sc = _field()
    options = EnvOptions(action_mode="residual", residual_base="c1_escape")
    a = FormationCore(sc, 1, options)
    a.reset(seed=0)
    zero = np.zeros((1, len(sc.offsets), 2))
    for _ in range(STEPS):  # into the field, until the escape has started a detour
        a.act(zero)
        if a.c1.side.any():
            break
    assert a.c1.side.any()
    snap = a.snapshot(0)
    assert len(snap.c1) == 5
    b = FormationCore(sc, 1, options)
    b.reset(seed=0)
    b.restore([snap])
    np.testing.assert_array_equal(b.c1.side, a.c1.side)
    for _ in range(300):
        ra, rb = a.act(zero)[0], b.act(zero)[0]
        np.testing.assert_array_equal(ra.pose, rb.pose)
    # the same snapshot starts a C1-based env (C1 keeps no detour), and a C1 one an escape-based env
    c = FormationCore(sc, 1, EnvOptions(action_mode="residual"))
    c.reset(seed=0)
    c.restore([snap])
    b.restore([c.snapshot(0)])
    assert not b.c1.side.any()
    bad = type(snap)(snap.sim, (*snap.c1[:4], np.full(len(snap.c1[4]), 2)), snap.reached_at)
    with pytest.raises(ValueError, match=r"snapshot.c1 side .* in \{-1, 0, 1\}"):
        b.restore([bad])


def test_checkpoints_are_selected_against_the_base_the_residual_corrects(tmp_path):
    def evaluation(steps, f_obj, unfinished):
        folder = tmp_path / "eval" / f"step_{steps}"
        folder.mkdir(parents=True)
        comps = [
            {
                "policy": "model",
                "baseline": base,
                "collision_runs": {"policy": 0, "baseline": 0},
                "unfinished_runs": {"policy": unfinished, "baseline": base_unfinished},
                "metrics": {"f_obj_integral": {"mean": f_obj, "baseline_mean": base_f, "ratio_of_means": 0.0}},
            }
            for base, base_f, base_unfinished in (("c1", 160.0, 14), ("c1_escape", 22.0, 2))
        ]
        train = {"residual_base": "c1_escape"}
        results = {"config": {"model_steps": steps, "train": train}, "comparisons": comps}
        (folder / "results.json").write_text(json.dumps(results))
        (folder / "model.zip").write_bytes(b"weights")

    evaluation(100, 15.0, 5)  # the lowest mean, and fewer unfinished runs than C1, but more than the base's 2
    evaluation(200, 18.0, 1)
    args = residual_ppo.Args(out=str(tmp_path), residual_base="c1_escape", eval_seeds=10)
    sel = residual_ppo.select_model(args, 200)
    assert sel["chosen_steps"] == 200
    assert [(c["base"], c["base_unfinished_runs"], c["passes"]) for c in sel["candidates"]] == [
        ("c1_escape", 2, False),
        ("c1_escape", 2, True),
    ]


def test_a_run_says_when_its_weights_are_the_fallback():
    passed = {"chosen": "eval/step_2/model.zip", "chosen_steps": 2, "candidates": [{"passes": False}, {"passes": True}]}
    failed = {"chosen": "checkpoints/last.zip", "chosen_steps": 3, "candidates": [{"passes": False}]}
    assert residual_ppo.selection_note(passed, "c1").endswith("chosen on the validation seeds (eval/selection.json)")
    note = residual_ppo.selection_note(failed, "c1_escape")
    assert "checkpoints/last.zip (3 steps), the fallback: no evaluated weights passed" in note
    assert "more unfinished runs than c1_escape" in note and "chosen on" not in note
