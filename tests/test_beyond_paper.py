"""The world beyond the paper: moving obstacles, sensing, actuation delay and noise, robot failures.

Each feature is checked against a closed form or a hand-computable case; with every feature off
the golden trajectories (tests/test_golden.py) guard that nothing changed.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import vs_formation_env as vfe
from vs_formation_env import paths
from vs_formation_env.potential import gamma_term
from vs_formation_env.record import R_ETA, R_GAMMA_OBS, R_GX, R_GY

LINE = paths.line((0.0, 0.0), (20.0, 0.0), speed=0.2)


def one_robot(**fields) -> vfe.Scenario:
    """One robot on a straight line, no obstacle unless given."""
    base = dict(name="t", path=LINE, offsets=[(0.0, 0.0)], path_law="time")
    return vfe.Scenario(**{**base, **fields})


def run(sim, actions, steps):
    out = []
    for n in range(steps):
        out.append(sim.step(actions(n) if callable(actions) else actions))
    return out


# ---- moving obstacles ---------------------------------------------------------------------------
def test_a_moving_obstacle_follows_the_closed_form_at_every_step():
    ob = vfe.Obstacle(3.0, 2.0, 0.2, 0.3, vx=-0.1, vy=0.05, ax=0.4, ay=-0.2, period=4.0, phase=0.7)
    sim = vfe.FormationSim(one_robot(obstacles=[ob], dt=0.01))
    sim.reset(seed=0)
    w = 2 * math.pi / 4.0
    for n in range(1, 701):
        sim.step(np.zeros((1, 1, 2)))
        if n % 50:
            continue
        t = n * 0.01
        table = sim.obstacle_table[0][0, 0]
        swing = math.sin(w * t + 0.7) - math.sin(0.7)
        assert table[0] == pytest.approx(3.0 - 0.1 * t + 0.4 * swing, abs=1e-12)
        assert table[1] == pytest.approx(2.0 + 0.05 * t - 0.2 * swing, abs=1e-12)
        assert table[4] == pytest.approx(-0.1 + 0.4 * w * math.cos(w * t + 0.7), abs=1e-12)
        assert table[5] == pytest.approx(0.05 - 0.2 * w * math.cos(w * t + 0.7), abs=1e-12)


def test_gamma_is_that_of_the_obstacle_where_it_is_now():
    ob = vfe.Obstacle(1.0, 0.25, 0.1, 0.5, vx=-0.5)
    sim = vfe.FormationSim(one_robot(obstacles=[ob]))
    sim.reset(seed=0)
    for rec in run(sim, np.zeros((1, 1, 2)), 120):
        t = rec.t[0]
        g, gx, gy = gamma_term(0.0 - (1.0 - 0.5 * t), 0.0 - 0.25, 0.1, 0.5)
        assert rec.robot[0, 0, R_GAMMA_OBS] == pytest.approx(g, rel=1e-12, abs=1e-300)
        assert rec.robot[0, 0, R_GX] == pytest.approx(gx, rel=1e-12, abs=1e-300)


def test_an_obstacle_driving_into_a_standing_robot_collides_when_its_disc_reaches_it():
    # the centre starts 1 m ahead and comes at 0.5 m/s: it reaches r = 0.2 at t = 1.6 s
    sim = vfe.FormationSim(one_robot(obstacles=[vfe.Obstacle(1.0, 0.0, 0.2, 0.4, vx=-0.5)], dt=0.01))
    sim.reset(seed=0)
    hits = [rec.t[0] for rec in run(sim, np.zeros((1, 1, 2)), 200) if rec.collided[0, 0]]
    assert hits and hits[0] == pytest.approx(1.6, abs=0.011)


def test_a_held_env_keeps_its_obstacles_where_they_are():
    ob = vfe.Obstacle(2.0, 1.0, 0.2, 0.3, vx=0.3)
    sim = vfe.FormationSim([one_robot(obstacles=[ob])] * 2)
    sim.reset(seed=0)
    sim.step(np.zeros((2, 1, 2)))
    before = sim.obstacle_table[0][1].copy()
    sim.step(np.zeros((2, 1, 2)), active=np.array([True, False]))
    assert np.array_equal(sim.obstacle_table[0][1], before)
    assert sim.obstacle_table[0][0, 0, 0] > before[0, 0]


def test_the_observation_carries_the_obstacle_velocity_in_the_robot_frame():
    ob = vfe.Obstacle(1.0, 0.0, 0.1, 0.3, vx=0.2, vy=-0.1)
    env = vfe.parallel_env(one_robot(obstacles=[ob]), observe_dynamics=True, k_obstacles=2)
    obs, _ = env.reset(seed=0)
    sl = env.core.layout.slices["obstacle_velocity"]
    o = obs["robot_0"]
    heading = env.core.sim.pose[0, 0, 2]
    c, s = math.cos(heading), math.sin(heading)
    assert o[sl][:2] == pytest.approx([c * 0.2 + s * -0.1, -s * 0.2 + c * -0.1], abs=1e-6)
    assert np.all(o[sl][2:] == 0.0)  # the empty slot
    assert env.observation_space("robot_0").contains(o)


# ---- sensing ------------------------------------------------------------------------------------
def ring_of_obstacles():
    """Obstacles whose edges lie 0.5, 1.5 and 2.5 m from a robot at the origin."""
    return [vfe.Obstacle(0.0, d + 0.1, 0.1, 0.3) for d in (0.5, 1.5, 2.5)]


def test_what_lies_beyond_the_sensing_range_is_masked_out_of_the_observation():
    env = vfe.parallel_env(one_robot(obstacles=ring_of_obstacles(), sensing_range=2.0), k_obstacles=3)
    obs, _ = env.reset(seed=0)
    o = obs["robot_0"][env.core.layout.slices["obstacles"]].reshape(3, 6)
    assert list(o[:, 5]) == [1.0, 1.0, 0.0]
    assert np.all(o[2] == 0.0)


def test_with_sensed_c1_only_obstacles_in_range_push_and_none_beyond():
    # the robot sits inside the detection region of an obstacle whose edge is 0.15 m away
    near = vfe.Obstacle(0.0, 0.25, 0.1, 0.4)
    sc = one_robot(obstacles=[near], sensing_range=0.2, c1_sensing="sensed")
    rec = vfe.FormationSim(sc).reset(seed=0)
    _, gx, gy = gamma_term(0.0, -0.25, 0.1, 0.4)
    assert (rec.robot[0, 0, R_GX], rec.robot[0, 0, R_GY], rec.robot[0, 0, R_ETA]) == pytest.approx((gx, gy, 1.0))
    rec = vfe.FormationSim(sc.replace(sensing_range=0.1)).reset(seed=0)
    assert (rec.robot[0, 0, R_GX], rec.robot[0, 0, R_GY], rec.robot[0, 0, R_ETA]) == (0.0, 0.0, 0.0)
    assert rec.robot[0, 0, R_GAMMA_OBS] > 0.0  # F_obj still sees the truth


def test_sensed_c1_without_noise_or_range_is_the_truth():
    sc = vfe.get_scenario("paper_set1")
    truth, sensed = (vfe.FormationSim(sc.replace(**kw)) for kw in ({}, dict(sensing_range=1e5, c1_sensing="sensed")))
    a, b = truth.reset(seed=0), sensed.reset(seed=0)
    c1a, c1b = vfe.C1Policy(), vfe.C1Policy()
    c1a.reset(truth)
    c1b.reset(sensed)
    for _ in range(800):
        a, b = truth.step(c1a.act(truth)), sensed.step(c1b.act(sensed))
        np.testing.assert_allclose(b.grad_gamma, a.grad_gamma, rtol=1e-9, atol=1e-12)
        assert np.array_equal(b.eta, a.eta)


def noisy_env(sigma=0.05, **kw):
    far = [vfe.Obstacle(1.0, 0.5, 0.1, 0.3), vfe.Obstacle(-2.0, 1.0, 0.1, 0.3)]
    return vfe.parallel_env(one_robot(obstacles=far, sensing_noise=sigma, **kw), k_obstacles=2)


def test_sensing_noise_is_gaussian_with_the_given_std_and_fresh_each_step():
    env = noisy_env(0.05)
    env.reset(seed=3)
    sl = env.core.layout.slices["obstacles"]
    zero = {"robot_0": np.zeros(2, np.float32)}
    seen = []
    for _ in range(4000):
        obs, *_ = env.step(zero)
        seen.append(obs["robot_0"][sl][:2])  # the nearest obstacle, robot frame; the robot stands still
    seen = np.array(seen, dtype=np.float64)
    truth = np.array([1.0, 0.5])  # heading 0, at the origin
    err = seen - truth
    assert np.abs(err.mean(axis=0)).max() < 0.004  # 4 standard errors of 0.05 / sqrt(4000)
    assert err.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.05)
    assert abs(np.corrcoef(err[:-1, 0], err[1:, 0])[0, 1]) < 0.06  # independent steps


def test_noise_never_shifts_the_seeded_field_or_start():
    field = "random_medium_train_17"
    quiet = vfe.FormationSim(vfe.get_scenario(field, init_pos_noise=0.1))
    noisy = vfe.FormationSim(vfe.get_scenario(field, init_pos_noise=0.1, sensing_noise=0.1, actuation_noise_mul=0.2))
    a, b = quiet.reset(seed=5), noisy.reset(seed=5)
    assert np.array_equal(a.pose, b.pose)
    assert np.array_equal(quiet.obstacle_table[0], noisy.obstacle_table[0])


def test_asking_for_the_observation_twice_gives_the_same_draw_and_a_seed_repeats_it():
    env = noisy_env(0.1)
    first, _ = env.reset(seed=11)
    again, _ = env.reset(seed=11)
    other, _ = env.reset(seed=12)
    assert np.array_equal(first["robot_0"], again["robot_0"])
    assert not np.array_equal(first["robot_0"], other["robot_0"])
    assert np.array_equal(env.core.observations(), env.core.observations())


# ---- actuation ----------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [1, 3])
def test_a_delay_applies_each_command_exactly_k_steps_later(k):
    sim = vfe.FormationSim(one_robot(actuation_delay=k))
    sim.reset(seed=0)
    command = lambda n: np.array([[[0.01 * (n + 1), -0.02 * (n + 1)]]])  # noqa: E731
    applied = [rec.action[0, 0].copy() for rec in run(sim, command, 12)]
    for n, a in enumerate(applied):
        want = [0.0, 0.0] if n < k else command(n - k)[0, 0]
        assert a == pytest.approx(want, abs=0.0)


def test_delay_restarts_at_reset():
    sim = vfe.FormationSim(one_robot(actuation_delay=2))
    sim.reset(seed=0)
    run(sim, np.full((1, 1, 2), 0.3), 5)
    sim.reset(seed=0)
    assert np.all(sim.step(np.full((1, 1, 2), 0.1)).action == 0.0)


def test_actuation_noise_has_the_given_statistics():
    sim = vfe.FormationSim(one_robot(actuation_noise_mul=0.1, actuation_noise_add=0.02, v_max=10.0, w_max=10.0))
    sim.reset(seed=1)
    cmd = np.array([[[0.5, 1.0]]])
    applied = np.array([rec.action[0, 0] for rec in run(sim, cmd, 6000)])
    # v = 0.5 (1 + 0.1 e1) + 0.02 * 10 e2: mean 0.5, std sqrt(0.05^2 + 0.2^2)
    assert applied.mean(axis=0) == pytest.approx([0.5, 1.0], abs=4 * 0.23 / math.sqrt(6000))
    assert applied[:, 0].std() == pytest.approx(math.hypot(0.05, 0.2), rel=0.05)
    assert applied[:, 1].std() == pytest.approx(math.hypot(0.1, 0.2), rel=0.05)


def test_noisy_commands_stay_within_the_limits():
    sim = vfe.FormationSim(one_robot(actuation_noise_mul=1.0, actuation_noise_add=1.0))
    sim.reset(seed=2)
    applied = np.array([rec.action[0, 0] for rec in run(sim, np.array([[[0.7, 3.0]]]), 500)])
    assert np.all(np.abs(applied[:, 0]) <= 0.7) and np.all(np.abs(applied[:, 1]) <= 3.0)


# ---- failures -----------------------------------------------------------------------------------
def test_a_failed_robot_freezes_and_leaves_v_and_f_obj():
    sc = vfe.get_scenario("paper_set1", failures=[(2, 3.0)])
    sim, c1 = vfe.FormationSim(sc), vfe.C1Policy()
    sim.reset(seed=0)
    c1.reset(sim)
    recs = run(sim, lambda n: c1.act(sim), 1500)
    fail_at = next(q for q, rec in enumerate(recs) if rec.failed[0, 2])
    assert recs[fail_at].t[0] == pytest.approx(3.0, abs=1e-9)
    frozen = recs[fail_at].pose[0, 2]
    for rec in recs[fail_at + 1 :]:  # the steps from the failure on apply nothing
        assert np.array_equal(rec.pose[0, 2], frozen) and np.all(rec.action[0, 2] == 0.0)
    for rec in recs[fail_at:]:
        live = rec.tracking_term[0, :2].sum() + rec.gamma[0, :2].sum()
        assert rec.f_obj[0] == pytest.approx(live, rel=1e-12)
    assert not recs[fail_at - 1].failed[0, 2]


def test_the_others_avoid_a_robot_that_failed_in_their_way():
    # a column: the leader stops at 2 s, right on the follower's way (5 cm to one side of it)
    sc = one_robot(offsets=[(0.6, 0.0), (0.0, 0.05)], path_law="P1", failures=[(0, 2.0)])
    sim, c1 = vfe.FormationSim(sc), vfe.C1Policy()
    sim.reset(seed=0)
    c1.reset(sim)
    recs = run(sim, lambda n: c1.act(sim), 6000)
    assert max(rec.gamma_robots[0, 1] for rec in recs) > 0.0  # it came close enough to feel it
    assert not any(rec.collided[0].any() for rec in recs)
    assert recs[-1].pose[0, 1, 0] > recs[-1].pose[0, 0, 0] + 5.0  # and went on past it


def test_metrics_leave_a_failed_robot_out():
    sc = vfe.get_scenario("paper_set1", failures=[(0, 5.0)])
    (metrics,), _ = vfe.rollout(vfe.FormationSim(sc), vfe.C1Policy(), seed=0)
    assert metrics["trapped_robots"] == 0 and metrics["unconverged_robots"] == 0
    assert metrics["collisions"] == 0 and metrics["reached_end"]


# ---- determinism and the level ------------------------------------------------------------------
EVERY_FEATURE = dict(
    sensing_range=1.5,
    sensing_noise=0.03,
    c1_sensing="sensed",
    actuation_delay=2,
    actuation_noise_mul=0.05,
    actuation_noise_add=0.01,
    failures=[(1, 20.0)],
)

_FINGERPRINT = """
import json, sys, numpy as np, vs_formation_env as vfe
sc = vfe.get_scenario("random_dynamic_test_1000004", **json.loads(sys.argv[1]))
env = vfe.parallel_env(sc, observe_dynamics=True)
obs, _ = env.reset(seed=9)
c1 = vfe.scripted_policy("c1", env)
total = 0.0
for _ in range(600):
    obs, rew, term, trunc, info = env.step(c1.act(obs))
    total += sum(float(np.float64(o).sum()) for o in obs.values()) + sum(rew.values())
print(repr(total))
"""


def test_every_feature_on_is_deterministic_across_processes():
    arg = json.dumps(EVERY_FEATURE)
    runs = [subprocess.run([sys.executable, "-c", _FINGERPRINT, arg], capture_output=True, text=True, check=True)]
    runs.append(subprocess.run([sys.executable, "-c", _FINGERPRINT, arg], capture_output=True, text=True, check=True))
    assert runs[0].stdout == runs[1].stdout and runs[0].stdout.strip()
    local = {}
    exec(compile(_FINGERPRINT.replace("sys.argv[1]", repr(arg)).replace("print(repr(total))", ""), "fp", "exec"), local)
    assert repr(local["total"]) == runs[0].stdout.strip()


def test_the_dynamic_level_has_its_world_and_splits():
    sc = vfe.get_scenario("random_dynamic_test_1000000")
    assert "moving_obstacles" in sc.beyond_paper and sc.actuation_delay == 2 and sc.c1_sensing == "sensed"
    assert sc.sensing_noise > 0.0 and sc.sensing_range is not None
    assert sum(o.moving for o in sc.obstacles) >= 1
    # the static levels draw exactly the fields they drew before the dynamic level existed
    assert all(not o.moving for o in vfe.get_scenario("random_medium_test_1000000").obstacles)
    assert vfe.get_scenario("random_medium_test_1000000").beyond_paper == ()


def test_the_scenario_file_round_trip_keeps_every_feature():
    sc = vfe.get_scenario("random_dynamic_test_1000002", **EVERY_FEATURE)
    again = vfe.Scenario.from_dict(sc.to_dict())
    assert again.to_dict() == sc.to_dict() and again.obstacles == sc.obstacles
    assert again.failures == ((1, 20.0),) and again.c1_sensing == "sensed"
    assert "failures" not in vfe.get_scenario("paper_set1").to_dict()  # the paper's world reads as before
