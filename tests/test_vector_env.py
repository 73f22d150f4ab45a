"""The Gymnasium vector face (``FormationVectorEnv``), pickling, and video recording.

Gymnasium has no vector-env checker, so the vector env is checked against Gymnasium's own
``SyncVectorEnv`` over the single env: the same seeds must give the same observations, rewards,
episode ends and autoresets, step for step, in both autoreset modes.
"""

from __future__ import annotations

import pickle

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import vs_formation_env as vfe
from vs_formation_env.gym_vector_env import FormationVectorEnv
from vs_formation_env.task import ROBOT_INFO_KEYS, TEAM_INFO_KEYS

ID = "vs_formation_env/Formation-v0"
#: short episodes (some end by collision, some by the clock) so autoresets happen within the test
TASK = {"scenario": "random_hard_train", "max_steps": 25}


def _actions(rng, env):
    return rng.uniform(-1.5, 1.5, env.action_space.shape).astype(np.float32)  # out of range too: clipped


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_entry_point_matches_the_sync_vector_of_single_envs(mode):
    B = 4
    ours = gymnasium.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", autoreset_mode=mode, **TASK)
    assert isinstance(ours.unwrapped, FormationVectorEnv) and ours.metadata["autoreset_mode"] == mode
    ref = gymnasium.make_vec(ID, num_envs=B, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **TASK)
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    o1, i1 = ours.reset(seed=7)
    o2, i2 = ref.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(80):
        a = _actions(rng, ours)
        o1, r1, te1, tr1, i1 = ours.step(a)
        o2, r2, te2, tr2, i2 = ref.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        for k in ("pose", "collided", "team_f_obj", "team_s"):
            np.testing.assert_array_equal(i1[k], i2[k], err_msg=k)
        if mode == AutoresetMode.SAME_STEP and (te1 | tr1).any():
            for b in np.flatnonzero(te1 | tr1):
                np.testing.assert_array_equal(i1["final_obs"][b], i2["final_obs"][b])
                assert i1["_final_obs"][b] and i1["_formation"][b]
        ends += int((te1 | tr1).sum())
    assert ends >= 8  # the comparison went through several autoresets


def test_next_step_autoreset_ignores_the_action_and_starts_the_episode():
    env = FormationVectorEnv(2, **TASK)
    env.reset(seed=3)
    ended = np.zeros(2, dtype=bool)
    while not ended.any():
        _, _, te, tr, info = env.step(np.zeros(env.action_space.shape, np.float32))
        ended = te | tr
    b = int(np.flatnonzero(ended)[0])
    assert info["_formation"][b] and not np.isnan(info["formation"]["f_obj_integral"][b])
    assert np.isnan(info["formation"]["f_obj_integral"][1 - b]) == (not ended[1 - b])
    obs, r, te, tr, info = env.step(np.ones(env.action_space.shape, np.float32))  # b's action is ignored
    assert r[b] == 0.0 and not te[b] and not tr[b] and info["team_t"][b] == 0.0
    assert env.observation_space.contains(obs)


def test_infos_are_batched_arrays_with_masks():
    env = FormationVectorEnv(3, scenario="paper_set3_n4")
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros((3, 8), np.float32))
    for k in ROBOT_INFO_KEYS + TEAM_INFO_KEYS:
        assert isinstance(info[k], np.ndarray) and info["_" + k].all(), k
        assert info[k].shape[:1] == (3,)
    assert info["pose"].shape == (3, 4, 3) and info["collided"].shape == (3, 4)
    single = vfe.parallel_env("paper_set3_n4")
    single.reset(seed=1)  # sub-env 1 of reset(seed=0)
    _, _, _, _, pinfo = single.step({a: np.zeros(2) for a in single.agents})
    assert info["team_f_obj"][1] == pinfo["robot_0"]["team_f_obj"]
    np.testing.assert_array_equal(info["formation_error"][1, 2], pinfo["robot_2"]["formation_error"])


def test_zero_action_in_residual_mode_is_c1_for_every_sub_env():
    env = FormationVectorEnv(2, scenario="paper_set1", action_mode="residual")
    env.reset(seed=0)
    par = vfe.parallel_env("paper_set1")
    par.reset(seed=1)
    for _ in range(30):
        obs, *_ = env.step(np.zeros((2, 6), np.float32))
        pobs, *_ = par.step(par.baseline_actions())
    np.testing.assert_array_equal(obs[1], np.concatenate([pobs[a] for a in par.possible_agents]))


def test_reset_mask_resets_only_the_masked_sub_envs():
    env = FormationVectorEnv(3, scenario="paper_set1")
    env.reset(seed=0)
    for _ in range(5):
        before, *_ = env.step(np.full((3, 6), 0.5, np.float32))
    obs, info = env.reset(seed=[10, 11, 12], options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs[0], before[0])
    assert info["team_t"].tolist() == [0.05, 0.0, 0.05]
    other = FormationVectorEnv(3, scenario="paper_set1")
    first, _ = other.reset(seed=[0, 11, 2])
    np.testing.assert_array_equal(obs[1], first[1])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda e: e.step(np.zeros((2, 5))), r"actions must have shape \(2, 6\)"),
        (lambda e: e.step(np.full((2, 6), np.nan)), "actions must be finite"),
        (lambda e: e.reset(options={"reset_mask": np.zeros(2, bool)}), "reset_mask must be a bool array"),
        (lambda e: e.reset(options={"mask": 1}), r"reset options \['mask'\] are unknown"),
        (lambda e: e.reset(seed=[1, 2, 3]), "a list of 2 ints"),
        (lambda e: e.step(np.full((2, 6), "0.1")), "actions must hold real numbers only"),
        (lambda e: e.step(np.ones((2, 6), dtype=bool)), "actions must hold real numbers only"),
        (lambda e: e.step([[True] * 6, [0.0] * 6]), "actions must hold real numbers only"),
        (
            lambda e: e.reset(options={"poses": np.zeros((2, 3, 3)), "reset_mask": np.array([False, True])}),
            "reset option 'poses' of env 1 starts the robots in collision: robots 0 and 1 are 0 m apart",
        ),
    ],
)
def test_bad_input_is_a_clear_error_that_changes_nothing(call, match):
    env = FormationVectorEnv(2, scenario="paper_set1")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        call(env)
    np.testing.assert_array_equal(env._observation(), obs)
    assert (env.core.sim.record.t == 0).all()


def test_poses_of_the_sub_envs_that_do_not_reset_are_not_checked():
    env = FormationVectorEnv(2, scenario="paper_set1")
    env.reset(seed=0)
    start = vfe.get_scenario("paper_set1").start_positions()
    poses = np.zeros((2, 3, 3))  # env 0's row puts every robot on one point, but env 0 does not reset
    poses[1, :, :2] = start + 0.01
    env.reset(options={"poses": poses, "reset_mask": np.array([False, True])})
    np.testing.assert_array_equal(env.core.sim.pose[1], poses[1])


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="give max_steps or max_episode_steps \\(its other name\\), not both"):
        FormationVectorEnv(2, max_episode_steps=5, max_steps=6)
    with pytest.raises(ValueError, match="num_envs must be an integer"):
        FormationVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        FormationVectorEnv(2, autoreset_mode="Disabled")
    with pytest.raises(ValueError, match="render_envs must be an integer"):
        FormationVectorEnv(2, render_envs=(2,))


def test_record_episode_statistics_counts_formations_not_robots():
    B = 3
    env = gymnasium.wrappers.vector.RecordEpisodeStatistics(FormationVectorEnv(B, **TASK))
    env.reset(seed=0)
    returns, total = [], np.zeros(B)
    for _ in range(60):
        _, r, te, tr, info = env.step(np.zeros(env.action_space.shape, np.float32))
        total += r
        for b in np.flatnonzero(te | tr):
            assert info["episode"]["r"][b] == pytest.approx(total[b])
            returns.append(total[b])
            total[b] = 0.0
    assert len(returns) >= B


def test_a_cleanrl_style_loop_runs_on_the_vector_env():
    """The loop of CleanRL's PPO (gymnasium >= 1.0): batched obs in, actions out, per-step dones."""
    envs = gymnasium.make_vec(ID, num_envs=8, vectorization_mode="vector_entry_point", **TASK)
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    obs, _ = envs.reset(seed=1)
    W = np.random.default_rng(0).normal(0, 0.01, envs.single_observation_space.shape + envs.single_action_space.shape)
    episodes = 0
    for _ in range(60):
        obs, reward, term, trunc, info = envs.step(np.tanh(obs @ W))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        episodes += int((term | trunc).sum())
    assert episodes >= 8
    envs.close()


@pytest.mark.parametrize("scenario", ["paper_set1", "random_medium_train", "random_hard_test_1000004"])
def test_envs_pickle_before_and_after_render_and_go_on_identically(scenario):
    e = vfe.parallel_env(scenario, render_mode="rgb_array")
    e.reset(seed=0)
    e.step({a: np.array([0.3, 0.2]) for a in e.agents})
    clone = pickle.loads(pickle.dumps(e))  # before render
    e.render()
    after = pickle.loads(pickle.dumps(e))  # after render: the figure is not pickled
    act = {a: np.array([0.2, -0.4]) for a in e.agents}
    o = e.step(act)[0]
    for other in (clone, after):
        assert all(np.array_equal(o[k], v) for k, v in other.step(act)[0].items())
    assert after.render().shape == (480, 480, 3)
    g = gymnasium.make(ID, scenario=scenario, render_mode="rgb_array")
    g.reset(seed=0)
    g.render()
    pickle.loads(pickle.dumps(g.unwrapped))
    v = FormationVectorEnv(2, scenario=scenario, render_mode="rgb_array")
    v.reset(seed=0)
    v.render()
    pickle.loads(pickle.dumps(v))


def test_record_video_writes_a_video(tmp_path):
    env = gymnasium.make(ID, scenario="paper_set1", render_mode="rgb_array", max_steps=20)
    env = gymnasium.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda k: k == 0)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, te, tr, _ = env.step(np.zeros(6, np.float32))
        done = te or tr
    env.close()
    assert [p.suffix for p in tmp_path.iterdir()] == [".mp4"]


def test_sb3_vec_video_recorder_on_the_formation_vecenv(tmp_path):
    from stable_baselines3.common.vec_env import VecVideoRecorder

    from vs_formation_env.sb3_vec_env import FormationVecEnv

    venv = FormationVecEnv("paper_set1", n_envs=2, render_mode="rgb_array", max_steps=30)
    rec = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda s: s == 0, video_length=10)
    rec.reset()
    for _ in range(12):
        rec.step(np.zeros((6, 2), np.float32))
    rec.close()
    assert any(p.suffix == ".mp4" for p in tmp_path.iterdir())
