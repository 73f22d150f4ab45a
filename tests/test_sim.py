import os

import numba
import numpy as np
import pytest

from vs_formation_env import C1Policy, FormationSim, Obstacle, get_scenario, random_field_sampler

from .conftest import single_obstacle_scenario


def run(sim, steps, seed=3):
    sim.reset(seed=seed)
    pol = C1Policy()
    pol.reset(sim)
    out = []
    for _ in range(steps):
        rec = sim.step(pol.act(sim))
        out.append((rec.pose.copy(), rec.robot.copy(), rec.team.copy()))
    return out


@pytest.mark.parametrize("batch", [5, pytest.param(67, marks=pytest.mark.slow)])
def test_batch_equals_separate_runs_bit_for_bit(batch, monkeypatch):
    import vs_formation_env._jit as jit

    monkeypatch.setattr(jit, "PARALLEL_MIN_BATCH", 64)  # the batch of 67 runs the parallel kernels
    sampler = random_field_sampler("medium", "train", init_pos_noise=0.05, init_heading_noise=0.1)
    together = run(FormationSim(sampler, n_envs=batch), 150)
    for b in (0, batch // 2, batch - 1):
        alone = FormationSim(sampler, n_envs=1)
        # env b of the batch was seeded with seed + b
        alone_run = run(alone, 150, seed=3 + b)
        for (p, r, e), (p1, r1, e1) in zip(together, alone_run, strict=True):
            np.testing.assert_array_equal(p[b], p1[0])
            np.testing.assert_array_equal(r[b], r1[0])
            np.testing.assert_array_equal(e[b], e1[0])


def test_same_seed_same_rollout_different_seed_differs():
    sampler = random_field_sampler("easy", "train", init_pos_noise=0.05)
    a = run(FormationSim(sampler, n_envs=2), 50, seed=11)
    b = run(FormationSim(sampler, n_envs=2), 50, seed=11)
    c = run(FormationSim(sampler, n_envs=2), 50, seed=12)
    np.testing.assert_array_equal(a[-1][0], b[-1][0])
    assert not np.array_equal(a[-1][0], c[-1][0])


def test_partial_reset_leaves_other_envs_alone():
    sc = get_scenario("paper_set1")
    sim = FormationSim(sc, n_envs=3)
    ref = FormationSim(sc, n_envs=3)
    for s in (sim, ref):
        s.reset(seed=0)
    act = np.tile([0.2, 0.1], (3, 3, 1))
    for _ in range(20):
        sim.step(act)
        ref.step(act)
    sim.reset(env_ids=[1])
    np.testing.assert_array_equal(sim.pose[[0, 2]], ref.pose[[0, 2]])
    assert sim.s[1] == 0.0 and sim.steps[1] == 0 and sim.steps[0] == 20
    np.testing.assert_array_equal(sim.record.robot[[0, 2]], ref.record.robot[[0, 2]])


def test_substeps_integrate_the_same_arcs():
    sc = single_obstacle_scenario(Obstacle(3.0, 3.0, 0.2, 0.3))
    fine = FormationSim(sc.replace(dt=0.1, substeps=10))
    coarse = FormationSim(sc.replace(dt=0.01))
    for s in (fine, coarse):
        s.reset()
    a = np.array([[[0.3, 0.7]]])
    fine.step(a)
    for _ in range(10):
        coarse.step(a)
    np.testing.assert_allclose(fine.pose, coarse.pose, atol=1e-13)
    assert fine.s[0] == pytest.approx(coarse.s[0])
    assert fine.t[0] == pytest.approx(0.1)


def test_collision_inside_a_substep_is_caught():
    # a robot that passes through an obstacle between two control instants
    sc = single_obstacle_scenario(Obstacle(1.3, 0.0, 0.05, 0.06), dt=1.0, substeps=20)
    sim = FormationSim(sc)
    sim.reset(poses=[[(1.0, 0.0, 0.0)]])
    rec = sim.step(np.array([[[0.6, 0.0]]]))  # ends at x = 1.6, beyond the obstacle
    assert rec.collided[0, 0] and not rec.in_collision[0, 0]


def test_actions_are_saturated_to_the_limits():
    sc = get_scenario("paper_set1")
    sim = FormationSim(sc)
    sim.reset()
    rec = sim.step(np.array([[[5.0, -9.0], [-5.0, 9.0], [0.1, 0.2]]]))
    np.testing.assert_array_equal(rec.action[0], [[0.7, -3.0], [-0.7, 3.0], [0.1, 0.2]])


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.full((1, 3, 2), np.nan), "finite"),
        (np.array([[[np.inf, 0.0]] * 3]), "finite"),
        (np.zeros((1, 3, 3)), "shape"),
        (np.zeros((2, 3, 2)), "shape"),
    ],
)
def test_bad_actions_raise_and_change_nothing(bad, match):
    sim = FormationSim(get_scenario("paper_set1"))
    clean = FormationSim(get_scenario("paper_set1"))
    for s in (sim, clean):
        s.reset(seed=0)
        s.step(np.full((1, 3, 2), 0.1))
    before = sim.record
    with pytest.raises(ValueError, match=match):
        sim.step(bad)
    assert sim.record is before
    a = np.full((1, 3, 2), 0.2)
    np.testing.assert_array_equal(sim.step(a).robot, clean.step(a).robot)


def test_robot_started_inside_an_obstacle_is_a_collision_on_reset_not_a_nan():
    # a scenario that starts a robot there is refused (tests/test_config.py); the simulator's own
    # reset takes any poses
    sc = single_obstacle_scenario(Obstacle(1.0, 0.0, 0.2, 0.3))
    rec = FormationSim(sc).reset(poses=[[(1.0, 0.0, 0.0)]])
    assert rec.in_collision[0, 0] and rec.collided[0, 0]
    assert not np.isnan(rec.robot).any() and not np.isnan(rec.team).any()
    assert np.isfinite(rec.gamma).all() and np.isfinite(rec.grad_gamma).all() and np.isfinite(rec.f_obj).all()


def test_body_collision_model_inflates_radii():
    ob = Obstacle(1.0, 0.3, 0.2, 0.3)  # centre 0.3 m from the robot at (1, 0)
    paper = FormationSim(single_obstacle_scenario(ob)).reset(poses=[[(1.0, 0.0, 0.0)]])
    body = FormationSim(single_obstacle_scenario(ob, collision_model="body")).reset(poses=[[(1.0, 0.0, 0.0)]])
    assert not paper.in_collision[0, 0] and paper.gamma[0, 0] == 0.0
    assert body.in_collision[0, 0]  # 0.3 < r + body = 0.375
    assert paper.obstacle_clearance[0, 0] == pytest.approx(0.1)
    assert paper.obstacle_body_clearance[0, 0] == pytest.approx(0.1 - 0.175)


def test_robots_are_obstacles_for_each_other():
    sc = single_obstacle_scenario(Obstacle(5.0, 5.0, 0.2, 0.3), offsets=((0.0, 0.0), (0.0, 1.0)))
    rec = FormationSim(sc).reset(poses=[[(0.0, 0.0, 0.0), (0.25, 0.0, 0.0)]])
    r, R = 0.175, 0.3
    expected = ((0.25**2 - R**2) / (0.25**2 - r**2)) ** 2
    np.testing.assert_allclose(rec.gamma_robots[0], [expected, expected])
    assert rec.grad_gamma[0, 0, 0] > 0 > rec.grad_gamma[0, 1, 0]  # each pushed away from the other
    assert rec.robot_clearance[0, 0] == pytest.approx(0.25 - 0.175)
    assert rec.F[0] == pytest.approx(2 * expected)


def test_structure_stops_at_the_path_end():
    sc = get_scenario("paper_set1", path_law="time", dt=0.5)
    sim = FormationSim(sc)
    sim.reset()
    for _ in range(60):
        rec = sim.step(np.zeros((1, 3, 2)))
    assert rec.s[0] == pytest.approx(sc.path.s_end) and rec.sdot[0] == 0.0 and rec.at_end[0]
    np.testing.assert_array_equal(rec.desired_velocity, 0.0)


def test_mismatched_robot_counts_are_rejected():
    with pytest.raises(ValueError, match="robots"):
        FormationSim([get_scenario("paper_set3_n2"), get_scenario("paper_set3_n4")])


def test_one_env_id_may_be_a_plain_or_a_numpy_integer():
    """``env_ids=1`` resets env 1 as ``[1]`` does, through the core too (its clock and C1 used to
    iterate a 0-d array and fail after the simulator had reset the env)."""
    from vs_formation_env.task import EnvOptions, FormationCore

    cores = [FormationCore(get_scenario("paper_set1"), 3, EnvOptions()) for _ in range(4)]
    for core, ids in zip(cores, ([1], 1, np.int64(1), np.array(1)), strict=True):
        core.reset(seed=0)
        core.act_observe(np.full((3, 3, 2), 0.2))
        core.reset(seed=7, env_ids=ids)
        np.testing.assert_array_equal(core.sim.steps, [1, 0, 1])
    for core in cores[1:]:
        for x, y in zip(core.sim.record.arrays(), cores[0].sim.record.arrays(), strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(core.base, cores[0].base)
        np.testing.assert_array_equal(core.clock.reached_at, cores[0].clock.reached_at)


def test_reset_rejects_bad_arguments_and_changes_nothing():
    sim = FormationSim(get_scenario("paper_set1"), n_envs=2)
    sim.reset(seed=0)
    before = sim.record
    with pytest.raises(ValueError, match="env_ids"):
        sim.reset(env_ids=[5])
    with pytest.raises(ValueError, match="seed"):
        sim.reset(seed=-1)
    with pytest.raises(ValueError, match="poses"):
        sim.reset(poses=np.zeros((2, 3, 2)))
    assert sim.record is before


def test_records_are_recycled_only_when_nobody_holds_them():
    from vs_formation_env.sim import RECYCLE_MIN_BATCH

    B = RECYCLE_MIN_BATCH  # smaller batches always get fresh arrays
    sim = FormationSim(get_scenario("paper_set1"), n_envs=B)
    sim.reset()
    a = np.zeros((B, 3, 2))
    ids = []
    for _ in range(6):
        sim.step(a)
        ids.append(id(sim.record.robot))
    assert len(set(ids[2:])) == 2  # two buffers alternate once warmed up
    held = sim.step(a)
    view = sim.record.desired_pose
    snap_rec, snap_view = held.robot.copy(), view.copy()
    del held
    kept = sim.step(a + 0.3)
    for _ in range(5):
        sim.step(a + 0.3 * np.sin(len(ids)))
    np.testing.assert_array_equal(view, snap_view)
    kept_again = kept.robot.copy()
    for _ in range(3):
        sim.step(a)
    np.testing.assert_array_equal(kept.robot, kept_again)
    assert snap_rec.shape == kept.robot.shape


def test_the_parallel_threshold_follows_the_threading_layer():
    import subprocess
    import sys

    def threshold(**env):
        code = "import vs_formation_env._jit as j; print(j.PARALLEL_MIN_BATCH)"
        base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_THREADING_LAYER", "VFE_PARALLEL_MIN_BATCH")}
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**base, **env})
        return done.stdout.strip() or done.stderr.strip().splitlines()[-1]

    assert threshold(NUMBA_THREADING_LAYER="workqueue") == "8192"  # its threads start anew at each parallel region
    assert threshold(NUMBA_THREADING_LAYER="omp") == "64"
    assert threshold(VFE_PARALLEL_MIN_BATCH="128") == "128"
    assert threshold(VFE_PARALLEL_MIN_BATCH="0") == str(2**62)
    assert "VFE_PARALLEL_MIN_BATCH must be an integer >= 0" in threshold(VFE_PARALLEL_MIN_BATCH="many")


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads to choose between")
def test_one_numba_thread_runs_the_serial_kernels(monkeypatch):
    """Above the threshold the parallel variant runs, unless this thread has one numba thread (a
    parallel region on one thread is the serial loop plus its launch)."""
    import vs_formation_env._jit as jit
    from vs_formation_env import controllers

    monkeypatch.setattr(jit, "PARALLEL_MIN_BATCH", 64)
    kernel = controllers._c2_kernel
    pair = (object(), object())
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(2)
        assert jit.pick(kernel, 64) is kernel.parallel and jit.pick(kernel, 63) is kernel
        assert jit.pick_bound(pair, 64) is pair[1] and jit.pick_bound(pair, 63) is pair[0]
        numba.set_num_threads(1)
        assert jit.pick(kernel, 10**6) is kernel and jit.pick_bound(pair, 10**6) is pair[0]
    finally:
        numba.set_num_threads(before)
