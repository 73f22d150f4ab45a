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
