"""The reward's terms by name and the safety cost, against the reward's definition (reward.py) on
hand-computable cases."""

import numpy as np
import pytest

from vs_formation_env.env import FormationParallelEnv
from vs_formation_env.info import ROBOT_INFO_KEYS
from vs_formation_env.reward import REWARD_TERMS
from vs_formation_env.scenarios import paper_set1
from vs_formation_env.task import EnvOptions, FormationCore


def _core(**options):
    core = FormationCore(paper_set1(), 2, EnvOptions(action_mode="residual", **options))
    core.reset(seed=3)
    return core


def test_each_term_is_its_definition_and_they_sum_to_the_reward():
    opts = dict(tracking_weight=2.0, progress_weight=3.0, gamma_cap=0.5)
    core = _core(**opts)
    ob = core.sim.scenarios[0].obstacles[0]
    poses = core.sim.record.pose.copy()
    poses[:, 0] = (ob.x + ob.r + 0.05, ob.y, 0.0)  # robot 0 inside obstacle 0's detection region
    core.reset(seed=3, poses=poses)
    rng = np.random.default_rng(0)
    for _ in range(5):  # the robots pushed off their place-holders: every term is non-zero
        rec, rewards, _, _ = core.act(rng.uniform(-1.0, 1.0, (2, 3, 2)))
    dt, n = rec.t[0] / rec.steps[0], 3
    gamma = np.minimum(rec.gamma_obstacles + rec.gamma_robots, 0.5)
    expected = {
        "tracking": -2.0 * rec.tracking_term * dt,
        "gamma": -gamma * dt,
        "progress": np.repeat(3.0 / n * rec.sdot[:, None] * dt, n, axis=1),
        "collision": np.zeros((2, n)),
    }
    for k, name in enumerate(REWARD_TERMS):
        np.testing.assert_allclose(core.terms[..., k], expected[name], rtol=1e-12, atol=0.0, err_msg=name)
    np.testing.assert_allclose(core.terms.sum(axis=-1), rewards, rtol=1e-12, atol=1e-15)
    assert (core.terms[..., 2] > 0).all() and (core.terms[..., 0] < 0).all() and (core.terms[:, 0, 1] < 0).all()


def test_a_collision_costs_its_penalty_and_a_cost_of_one():
    sc = paper_set1()
    core = FormationCore(sc, 1, EnvOptions(action_mode="residual", collision_penalty=7.0))
    ob = sc.obstacles[0]
    poses = core.reset(seed=0).pose.copy()
    poses[0, 1] = (ob.x + 0.5 * ob.r, ob.y, 0.0)  # robot 1 starts inside obstacle 0's singular disc
    core.reset(seed=0, poses=poses)
    assert core.cost[0].tolist() == [0.0, 1.0, 0.0]  # at the reset already
    rec, rewards, terminated, _ = core.act(np.zeros((1, 3, 2)))
    assert rec.collided[0].tolist() == [False, True, False] and terminated[0]
    assert core.terms[0, :, 3].tolist() == [0.0, -7.0, 0.0]
    assert core.cost[0].tolist() == [0.0, 1.0, 0.0]
    np.testing.assert_allclose(core.terms.sum(axis=-1), rewards, rtol=1e-12)


@pytest.mark.parametrize("clearance", [0.0, 0.3])
def test_the_cost_is_one_within_the_shield_clearance(clearance):
    sc = paper_set1()
    core = FormationCore(sc, 1, EnvOptions(action_mode="residual", shield_clearance=clearance))
    ob = sc.obstacles[0]
    poses = core.reset(seed=0).pose.copy()
    poses[0, 2] = (ob.x + ob.r + 0.2, ob.y, 0.0)  # 0.2 m from the singular radius, not in collision
    core.reset(seed=0, poses=poses)
    near = core.sim.record.obstacle_clearance[0, 2]
    assert 0.15 < near < 0.25
    assert core.cost[0, 2] == (1.0 if clearance > near else 0.0)


def test_a_decision_period_sums_the_terms_over_its_steps():
    core = _core(decision_period=4)
    single = _core()
    rec, rewards, _, _ = core.act(np.zeros((2, 3, 2)))
    total = np.zeros((2, 3, len(REWARD_TERMS)))
    for _ in range(4):
        single.act(np.zeros((2, 3, 2)))
        total += single.terms
    np.testing.assert_allclose(core.terms, total, rtol=1e-12)
    np.testing.assert_allclose(core.terms.sum(axis=-1), rewards, rtol=1e-12)


def test_the_env_info_names_the_terms_and_they_sum_to_each_agent_s_reward():
    env = FormationParallelEnv("paper_set1", action_mode="residual")
    env.reset(seed=1)
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for _ in range(30):
        _, rewards, _, _, infos = env.step(zero)
    for a in env.agents:
        info = infos[a]
        assert tuple(k for k in info if k in ROBOT_INFO_KEYS) == ROBOT_INFO_KEYS
        parts = [info[f"reward_{name}"] for name in REWARD_TERMS]
        assert all(isinstance(x, float) for x in parts) and info["cost"] in (0.0, 1.0)
        assert sum(parts) == pytest.approx(rewards[a], rel=1e-12, abs=1e-15)


def test_the_evaluator_s_return_is_the_env_s_episode_return():
    """``rollout``'s ``return`` metrics for C1 equal the rewards a face pays a zero residual (C1
    exactly) over the same episode, summed over steps and robots."""
    from vs_formation_env.controllers import C1Policy
    from vs_formation_env.rollout import rollout
    from vs_formation_env.sim import FormationSim

    options = dict(action_mode="residual", terminate_on_collision=False, progress_weight=2.0)
    env = FormationParallelEnv("paper_set1", **options)
    env.reset(seed=5)
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    total, terms, steps = 0.0, np.zeros(len(REWARD_TERMS)), 0
    while env.agents and steps < 10_000:
        _, rewards, _, _, infos = env.step(zero)
        total += sum(rewards.values())
        terms += [sum(infos[a][f"reward_{n}"] for a in infos) for n in REWARD_TERMS]
        steps += 1
    [m], _ = rollout(FormationSim(paper_set1(), n_envs=1), C1Policy(), seed=5, options=EnvOptions(**options))
    assert m["duration"] == pytest.approx(steps * 0.01)
    assert m["return"] == pytest.approx(total, rel=1e-9)
    for k, name in enumerate(REWARD_TERMS):
        assert m[f"return_{name}"] == pytest.approx(terms[k], rel=1e-9, abs=1e-12), name
    assert m["return_progress"] > 0 and m["episode_cost"] == 0.0
