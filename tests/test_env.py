import dataclasses
import re

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test, seed_test

import vs_formation_env as vfe
from vs_formation_env.observation import ObsLayout

SHORT = dict(max_steps=60)
CASES = [
    ("paper_set1", {}),
    ("paper_set2", {"path_law": "P1"}),
    ("paper_set3_n2", {}),
    ("paper_set3_n4", {}),
    ("random_easy_train", {}),
    ("random_hard_test_1000001", {"action_mode": "residual"}),
]


def one_robot(**kw):
    return vfe.parallel_env(
        vfe.Scenario(
            name="one",
            path={"kind": "circle", "radius": 2.0},
            offsets=((0, 0),),
            obstacles=((2.5, 0.0, 0.2, 0.3),),
            path_law="P2",
        ),
        **kw,
    )


def six_robots(**kw):
    from vs_formation_env.scenarios import polygon_formation

    return vfe.parallel_env(vfe.get_scenario("paper_set1", offsets=polygon_formation(6, 0.8)), **kw)


@pytest.mark.parametrize("name, kw", CASES)
def test_parallel_api(name, kw):
    parallel_api_test(vfe.parallel_env(name, **kw, **SHORT), num_cycles=80)


@pytest.mark.parametrize("make", [one_robot, six_robots])
def test_parallel_api_for_one_and_six_robots(make):
    parallel_api_test(make(**SHORT), num_cycles=80)


@pytest.mark.parametrize("name, kw", CASES[:3])
def test_aec_api(name, kw):
    api_test(vfe.env(name, **kw, **SHORT), num_cycles=80)


def test_seed_tests():
    parallel_seed_test(lambda: vfe.parallel_env("random_medium_train", init_pos_noise=0.05, **SHORT), num_cycles=40)
    seed_test(lambda: vfe.env("random_easy_train", **SHORT), num_cycles=40)


def test_render_test_and_frames_move():
    render_test(lambda render_mode=None: vfe.env("paper_set1", render_mode=render_mode, **SHORT))
    e = vfe.parallel_env("paper_set1", render_mode="rgb_array")
    e.reset(seed=0)
    f0 = e.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    assert f0.std() > 5  # not blank
    for _ in range(150):
        e.step({a: np.array([0.7, 0.0]) for a in e.agents})
    f1 = e.render()
    assert np.abs(f1.astype(int) - f0.astype(int)).sum() > 1000
    e.close()


def test_max_cycles_truncation():
    e = vfe.parallel_env("paper_set1", max_steps=7)
    e.reset(seed=0)
    for _ in range(7):
        _, _, te, tr, _ = e.step({a: np.zeros(2) for a in e.agents})
    assert all(tr.values()) and not any(te.values()) and e.agents == []
    with pytest.raises(RuntimeError, match="after the episode ended"):
        e.step({})


def rollout(e, seed, policy=None, steps=400):
    obs, infos = e.reset(seed=seed)
    trace = [(obs, infos)]
    pol = policy(e) if policy else None
    for _ in range(steps):
        if not e.agents:
            break
        acts = pol.act(obs) if pol else {a: np.array([0.3, 0.5 * np.sin(len(trace))]) for a in e.agents}
        obs, r, te, tr, infos = e.step(acts)
        trace.append((obs, r, te, tr, infos))
    return trace


def assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    else:
        assert a == b


def test_whole_episode_determinism_and_seed_dependence():
    kw = dict(init_pos_noise=0.05, init_heading_noise=0.1)
    t1 = rollout(vfe.parallel_env("random_medium_train", **kw), 5, steps=2000)
    t2 = rollout(vfe.parallel_env("random_medium_train", **kw), 5, steps=2000)
    assert_same(t1, t2)
    t3 = rollout(vfe.parallel_env("random_medium_train", **kw), 6, steps=50)
    assert not np.array_equal(t1[0][0]["robot_0"], t3[0][0]["robot_0"])


def test_zero_residual_reproduces_c1_bit_for_bit():
    c1 = rollout(vfe.parallel_env("paper_set1"), 0, lambda e: vfe.scripted_policy("c1", e), steps=4000)
    res_env = vfe.parallel_env("paper_set1", action_mode="residual")
    zero = rollout(
        res_env, 0, lambda e: type("Z", (), {"act": lambda self, o: {a: np.zeros(2) for a in e.agents}})(), steps=4000
    )
    assert len(c1) == len(zero) and len(c1) > 3000
    for x, y in zip(c1[1:], zero[1:], strict=True):
        assert_same(x[1:], y[1:])  # rewards, terminations, truncations, infos
        # observations differ only in the last-action slot (residual actions are not physical)
        assert_same(x[0], y[0])


def test_standing_still_scores_worse_than_c1():
    c1 = rollout(vfe.parallel_env("paper_set1"), 0, lambda e: vfe.scripted_policy("c1", e), steps=6000)
    still = rollout(vfe.parallel_env("paper_set1"), 0, None, steps=1)
    e = vfe.parallel_env("paper_set1")
    e.reset(seed=0)
    ret_still = 0.0
    while e.agents:
        _, r, _, _, _ = e.step({a: np.zeros(2) for a in e.agents})
        ret_still += sum(r.values())
    ret_c1 = sum(sum(step[1].values()) for step in c1[1:])
    assert ret_c1 > ret_still + 1.0
    assert still  # the helper ran


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"robot_0": [np.nan, 0.0], "robot_1": [0, 0], "robot_2": [0, 0]}, "finite"),
        ({"robot_0": [np.inf, 0.0], "robot_1": [0, 0], "robot_2": [0, 0]}, "finite"),
        ({"robot_0": [0.0, 0.0, 0.0], "robot_1": [0, 0], "robot_2": [0, 0]}, "shape"),
        ({"robot_0": [0, 0], "robot_1": [0, 0]}, "missing \\['robot_2'\\]"),
        ({"robot_0": [0, 0], "robot_1": [0, 0], "robot_2": [0, 0], "robot_9": [0, 0]}, "unknown \\['robot_9'\\]"),
        ([0, 0], "dict"),
    ],
)
def test_bad_actions_raise_and_leave_the_env_unchanged(bad, match):
    e, clean = vfe.parallel_env("paper_set1"), vfe.parallel_env("paper_set1")
    good = {a: np.array([0.2, 0.1]) for a in e.possible_agents}
    for x in (e, clean):
        x.reset(seed=0)
        x.step(good)
    with pytest.raises(ValueError, match=match):
        e.step(bad)
    assert_same(e.step(good), clean.step(good))


def test_actions_that_are_not_numbers_or_have_the_wrong_shape_are_refused_on_every_face():
    """Strings, dicts and shapes that the action mode would broadcast (a residual or the shield
    adds C1's (B, N, 2) actions) raise ValueError before anything moves."""
    import gymnasium

    from vs_formation_env.sb3_vec_env import FormationVecEnv
    from vs_formation_env.task import EnvOptions, FormationCore

    e, clean = vfe.parallel_env("paper_set1"), vfe.parallel_env("paper_set1")
    good = {a: np.array([0.2, 0.1]) for a in e.possible_agents}
    for x in (e, clean):
        x.reset(seed=0)
    with pytest.raises(ValueError, match="action of robot_1 must be 2 numbers, got \\['a', 'b'\\]"):
        e.step({**good, "robot_1": ["a", "b"]})
    assert_same(e.step(good), clean.step(good))
    g = gymnasium.make("vs_formation_env/Formation-v0")
    g.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an array of 6 numbers"):
        g.step({"robot_0": [0, 0]})
    r = vfe.parallel_env("paper_set1", action_mode="residual")
    r.reset(seed=0)
    with pytest.raises(ValueError, match="actions must have shape \\(N, 2\\) = \\(3, 2\\), got \\(2,\\)"):
        r.step_array(np.array([0.1, 0.2]))
    with pytest.raises(ValueError, match="array of numbers"):
        r.step_array([[0, "x"], [0, 0], [0, 0]])
    assert r.core.sim.steps[0] == 0
    core = FormationCore(vfe.get_scenario("paper_set1"), 4, EnvOptions(shield_clearance=0.3))
    core.reset(seed=0)
    for step in (core.act, core.act_observe):
        for shape in ((2,), (1, 1, 2), (4, 1, 2), (1, 3, 2)):
            with pytest.raises(ValueError, match="actions must have shape \\(B, N, 2\\) = \\(4, 3, 2\\)"):
                step(np.zeros(shape))
    assert (core.sim.steps == 0).all()
    venv = FormationVecEnv("paper_set1", n_envs=2)
    venv.reset()
    with pytest.raises(ValueError, match="actions must have shape \\(6, 2\\), got \\(2, 6\\)"):
        venv.step(np.zeros((2, 6)))  # the transpose: the same size, the robots scrambled
    assert (venv.core.sim.steps == 0).all()


def test_out_of_range_actions_are_clipped():
    e = vfe.parallel_env("paper_set1")
    e.reset(seed=0)
    _, _, _, _, info = e.step({a: np.array([9.0, -9.0]) for a in e.agents})
    obs = e._obs_dict()["robot_0"]
    sl = ObsLayout().slices["last_action"]
    np.testing.assert_allclose(obs[sl], [0.7, -3.0], rtol=1e-6)


def test_bad_constructor_and_reset_arguments():
    with pytest.raises(
        ValueError, match="unknown key\\(s\\) \\['dtt'\\] \\(did you mean 'dt'\\?\\); valid keys: .*action_mode"
    ):
        vfe.parallel_env("paper_set1", dtt=0.1)
    with pytest.raises(ValueError, match="action_mode must be one of"):
        vfe.parallel_env("paper_set1", action_mode="torque")
    with pytest.raises(ValueError, match="render_mode must be one of"):
        vfe.parallel_env("paper_set1", render_mode="ascii")
    e = vfe.parallel_env("paper_set1")
    with pytest.raises(ValueError, match="reset options must be a dict"):
        e.reset(options=[1])
    with pytest.raises(ValueError, match="poses must be a finite array of shape \\(1, 3, 3\\)"):
        e.reset(options={"poses": np.zeros((3, 2))})
    obs, info = e.reset(options={"poses": [(0, 0, 0), (1, 0, 0), (0, 1, 0)]})
    np.testing.assert_array_equal(info["robot_1"]["pose"], (1, 0, 0))
    with pytest.raises(ValueError, match="seed"):
        e.reset(seed=-4)


def test_observation_layout_is_one_definition():
    lay = ObsLayout()
    sl = lay.slices
    assert sl["obstacles"].start == 16 and lay.size == 16 + 6 * 4 + 6 * 3
    assert ObsLayout(include_c1_action=True).size == lay.size + 2
    e = vfe.parallel_env("paper_set1", include_c1_action=True)
    obs, _ = e.reset(seed=0)
    base = e.baseline_actions()
    np.testing.assert_allclose(
        obs["robot_1"][ObsLayout(include_c1_action=True).slices["c1_action"]], base["robot_1"], rtol=1e-6
    )
    # the robot's place-holder error: the start is on the place-holder
    np.testing.assert_allclose(obs["robot_0"][sl["formation_error"]], [0, 0, 0, 1], atol=1e-6)


def test_neighbours_come_nearest_first_ties_to_the_lower_row():
    """The observation's K nearest obstacles and robots: by squared centre distance, then by row;
    the robot itself skipped; -1 once the rows run out; rows at an infinite or NaN distance never."""
    from vs_formation_env.observation import _next_nearest

    def order(points, count, exclude, k):
        out, m, d2 = [], -1, -1.0
        for _ in range(k):
            m, d2 = _next_nearest(points, count, 0.0, 0.0, exclude, d2, m)
            out.append(m)
        return out

    # squared distances 4, 1, 4, 1, 9, 0.25 (row 5 lies beyond count)
    pts = np.array([[2.0, 0], [0, 1.0], [0, -2.0], [-1.0, 0], [3.0, 0], [0.5, 0]])
    assert order(pts, 5, -1, 5) == [1, 3, 0, 2, 4]
    assert order(pts, 5, 3, 6) == [1, 0, 2, 4, -1, -1]
    assert order(pts, 6, 1, 2) == [5, 3]
    assert order(pts, 0, -1, 3) == [-1, -1, -1]
    far = np.array([[np.inf, 0.0], [np.nan, 0.0], [1.0, 1.0]])
    assert order(far, 3, -1, 3) == [2, -1, -1]
    rng = np.random.default_rng(0)
    for _ in range(20):  # against a stable sort by squared distance, rounded to force ties
        p = np.round(rng.normal(size=(7, 2)), 1)
        d2 = p[:, 0] ** 2 + p[:, 1] ** 2
        keep = [m for m in np.argsort(d2, kind="stable") if m != 2]
        assert order(p, 7, 2, 6) == keep


def test_infos_are_flat_numbers_and_fixed_shape_arrays():
    """Every stack (TorchRL, RLlib, Gymnasium's vector infos) can stack them: no None, no dict."""
    from vs_formation_env.task import ROBOT_INFO_KEYS, TEAM_INFO_KEYS

    e = vfe.parallel_env("paper_set1")
    _, infos = e.reset(seed=0)
    _, _, _, _, after = e.step({a: np.array([0.3, 0.1]) for a in e.agents})
    shapes = {"pose": (3,), "desired_pose": (3,), "reference_pose": (3,), "formation_error": (3,)}
    for info in (infos["robot_1"], after["robot_1"]):
        assert tuple(info) == ROBOT_INFO_KEYS + TEAM_INFO_KEYS
        for k, v in info.items():
            if k in shapes:
                assert isinstance(v, np.ndarray) and v.shape == shapes[k] and v.dtype == np.float64, k
            else:
                assert isinstance(v, (bool, float)), k
    rec = e.core.sim.record
    assert after["robot_0"]["team_f_obj"] == rec.f_obj[0] and after["robot_0"]["team_t"] == pytest.approx(0.01)
    np.testing.assert_array_equal(after["robot_2"]["pose"], rec.pose[0, 2])
    assert after["robot_2"]["pose"].base is not rec.pose  # a copy: stepping on never changes it
    # nothing to be clear of: inf, not None
    lone = vfe.Scenario(
        name="lone",
        path={"kind": "line", "start": [0, 0], "end": [3, 0]},
        offsets=[(0, 0)],
        obstacles=[],
        path_law="time",
    )
    _, infos = vfe.parallel_env(lone).reset(seed=0)
    assert infos["robot_0"]["obstacle_clearance"] == np.inf and infos["robot_0"]["robot_clearance"] == np.inf


def test_gymnasium_info_stacks_the_robots():
    import gymnasium

    env = gymnasium.make("vs_formation_env/Formation-v0", scenario="paper_set3_n4")
    _, info = env.reset(seed=1)
    _, _, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    par = vfe.parallel_env("paper_set3_n4")
    par.reset(seed=1)
    _, _, _, _, pinfo = par.step({a: np.zeros(2) for a in par.agents})
    assert info["pose"].shape == (4, 3) and info["collided"].shape == (4,)
    for k, v in pinfo["robot_3"].items():
        np.testing.assert_array_equal(info[k][3] if not k.startswith("team_") else info[k], v, err_msg=k)


@pytest.mark.parametrize("name, kw", [("paper_set1", {}), ("paper_set3_n4", {"action_mode": "residual"})])
def test_gymnasium_env_checks(name, kw):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    e = gymnasium.make("vs_formation_env/Formation-v0", scenario=name, **kw, **SHORT)
    check_env(e.unwrapped, skip_render_check=True)
    sb3_check_env(e.unwrapped, warn=True)
    obs, _ = e.reset(seed=0)
    assert e.observation_space.contains(obs)


def test_gymnasium_zero_residual_is_c1_and_team_reward_is_the_sum():
    g = gymnasium.make("vs_formation_env/Formation-v0", action_mode="residual", max_steps=300)
    p = vfe.parallel_env("paper_set1", max_steps=300)
    g.reset(seed=0)
    p.reset(seed=0)
    pol = vfe.scripted_policy("c1", p)
    for _ in range(300):
        _, rg, tg, trg, _ = g.step(np.zeros(6, dtype=np.float32))
        _, rp, _, _, _ = p.step(pol.act(None))
        assert rg == pytest.approx(sum(rp.values()), rel=1e-12)
    assert trg


def test_c2_scripted_policy_runs_on_the_dicts():
    e = vfe.parallel_env("paper_set1", terminate_on_collision=True)
    obs, _ = e.reset(seed=0)
    pol = vfe.scripted_policy("c2", e)
    collided = False
    while e.agents:
        obs, r, te, tr, info = e.step(pol.act(obs))
        collided = collided or any(te.values())
    assert collided  # C2 ignores obstacles (the paper's point)


def test_reward_hand_value():
    # one robot 0.1 m beside its place-holder on a straight line, near an obstacle, time law (s' = 1)
    sc = vfe.Scenario(
        name="hand",
        path={"kind": "line", "start": [0, 0], "end": [4, 0]},
        offsets=((0, 0),),
        obstacles=((0.0, 0.35, 0.2, 0.3),),
        path_law="time",
        dt=0.1,
    )
    e = vfe.parallel_env(sc, progress_weight=2.0, tracking_weight=3.0)
    e.reset(options={"poses": [(0.0, 0.1, 0.0)]})
    _, r, _, _, info = e.step({"robot_0": np.array([0.2, 0.0])})
    # after the step: robot at (0.02, 0.1), place-holder at (0.02, 0); obstacle 0.25 m away
    d2 = 0.02**2 + 0.25**2
    gamma = ((d2 - 0.09) / (d2 - 0.04)) ** 2
    assert info["robot_0"]["gamma"] == pytest.approx(gamma)
    assert r["robot_0"] == pytest.approx((2.0 * 1.0 - 3.0 * 0.01 - gamma) * 0.1)


def test_collision_penalty_and_gamma_cap():
    sc = vfe.Scenario(
        name="hit",
        path={"kind": "line", "start": [0, 0], "end": [4, 0]},
        offsets=((0, 0),),
        obstacles=((0.3, 0.0, 0.2, 0.3),),
        path_law="time",
        dt=0.1,
    )
    e = vfe.parallel_env(sc, collision_penalty=7.0, gamma_cap=4.0, progress_weight=0.0)
    e.reset(options={"poses": [(0.05, 0.0, 0.0)]})
    _, r, te, _, _ = e.step({"robot_0": np.array([0.7, 0.0])})  # ends at x = 0.12, 0.18 m from the centre
    assert te["robot_0"]
    # place-holder at x = 0.02: e = 0.1^2; Gamma is capped at 4
    assert r["robot_0"] == pytest.approx(-7.0 - (4.0 + 0.1**2) * 0.1)


def test_record_episode_writes_a_gif(tmp_path):
    import imageio.v2 as imageio

    from vs_formation_env.render import record_episode, save_animation

    e = vfe.parallel_env("paper_set1", render_mode="rgb_array")
    n = record_episode(e, vfe.scripted_policy("c1", e), str(tmp_path / "ep.gif"), every=20, max_steps=100)
    assert n == 6
    frames = imageio.mimread(tmp_path / "ep.gif")
    assert len(frames) == 6 and frames[0].shape[:2] == (480, 480)
    assert not any(p.name.endswith(".tmp.gif") for p in tmp_path.iterdir())
    from PIL import Image

    for fps in (20, 10):  # each frame lasts 1/fps s, as the file says
        save_animation(frames, str(tmp_path / f"fps{fps}.gif"), fps=fps)
        with Image.open(tmp_path / f"fps{fps}.gif") as im:
            durations = []
            for k in range(im.n_frames):
                im.seek(k)
                durations.append(im.info["duration"])
        assert durations == [1000 // fps] * 6
    with pytest.raises(ValueError, match=".gif or .mp4"):
        save_animation(frames, str(tmp_path / "ep.avi"))
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        record_episode(vfe.parallel_env("paper_set1"), None, str(tmp_path / "x.gif"))


def test_pettingzoo_state_test_passes_and_the_state_is_the_poses_and_s():
    from pettingzoo.test import state_test

    state_test(vfe.env("random_easy_train", **SHORT), vfe.parallel_env("random_easy_train", **SHORT))
    p = vfe.parallel_env("paper_set1")
    p.reset(seed=0)
    state = p.state()
    assert state.shape == p.state_space.shape == (10,) and p.state_space.contains(state)
    np.testing.assert_allclose(state[:9], p.core.sim.pose[0].ravel(), rtol=1e-6)
    assert state[9] == 0.0 and p.state_space.high[9] == 1.0
    suite = vfe.parallel_env("random_medium_train")
    suite.reset(seed=0)
    space = suite.state_space
    suite.reset(seed=1)  # another field, another path length: the same space
    assert suite.state_space is space and space.contains(suite.state())


def test_aec_form_clips_out_of_range_actions_silently(capsys, caplog):
    import warnings

    e = vfe.env("paper_set1")
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        for _ in e.agent_iter(1000):
            _, _, term, trunc, _ = e.last()
            e.step(None if (term or trunc) else rng.uniform(-50, 50, 2).astype(np.float32))
    out = capsys.readouterr()
    assert out.out == "" and out.err == "" and not caplog.records


def test_masked_sim_step_leaves_held_envs_bit_for_bit():
    sc = vfe.get_scenario("paper_set1")
    sim, ref = vfe.FormationSim(sc, n_envs=3), vfe.FormationSim(sc, n_envs=3)
    for s in (sim, ref):
        s.reset(seed=0)
    act = np.tile([0.2, 0.1], (3, 3, 1))
    for _ in range(5):
        sim.step(act)
        ref.step(act)
    before = sim.record.copy()
    rec = sim.step(act * 2, active=np.array([True, False, True]))
    ref_rec = ref.step(act * 2)
    for now, then in zip(rec.arrays(), before.arrays(), strict=True):
        np.testing.assert_array_equal(now[1], then[1])  # env 1 held still
    np.testing.assert_array_equal(rec.pose[[0, 2]], ref_rec.pose[[0, 2]])
    assert sim.steps.tolist() == [6, 5, 6] and sim.t[1] == ref.t[1] - ref.dt[1]
    with pytest.raises(ValueError, match="active must be a bool array of shape"):
        sim.step(act, active=[1, 0, 1])


def test_decision_period_holds_the_action_for_k_control_steps():
    k = 5
    held = vfe.parallel_env("paper_set1", decision_period=k)
    single = vfe.parallel_env("paper_set1")
    held.reset(seed=0)
    single.reset(seed=0)
    act = {a: np.array([0.3, -0.4]) for a in held.possible_agents}
    for _ in range(4):
        _, r_held, *_ = held.step(act)
        total = {a: 0.0 for a in act}
        for step in range(k):
            _, r, *_ = single.step(act)
            total = {a: r[a] if step == 0 else total[a] + r[a] for a in act}
        np.testing.assert_array_equal(held.core.sim.pose, single.core.sim.pose)
        assert r_held == total
    assert held.core.sim.steps[0] == 4 * k


@pytest.mark.parametrize("scale", [0.3, 2.0])  # 2.0: full authority
def test_zero_residual_with_a_decision_period_is_still_c1_at_every_control_step(scale):
    k = 7
    e = vfe.parallel_env("paper_set1", action_mode="residual", decision_period=k, residual_scale=scale)
    e.reset(seed=0)
    c1 = vfe.parallel_env("paper_set1")
    c1.reset(seed=0)
    pol = vfe.scripted_policy("c1", c1)
    zero = {a: np.zeros(2) for a in e.possible_agents}
    for _ in range(30):
        e.step(zero)
        for _ in range(k):
            c1.step(pol.act(None))
        np.testing.assert_array_equal(e.core.sim.pose, c1.core.sim.pose)


def test_an_episode_ending_inside_a_decision_period_ends_there():
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    venv = FormationVecEnv("paper_set1", n_envs=2, decision_period=5, max_steps=7)
    venv.reset()
    venv.step(np.zeros((venv.num_envs, 2), dtype=np.float32))
    _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), dtype=np.float32))
    assert dones.all()
    assert infos[0]["formation"]["duration"] == pytest.approx(7 * 0.01)  # not 10 control steps
    assert infos[0]["TimeLimit.truncated"]


def test_residual_scale_two_gives_full_authority_over_c1():
    """With residual_scale = 2 any (v, w) inside the limits is reachable whatever C1 asks for."""
    e = vfe.parallel_env("paper_set1", action_mode="residual", residual_scale=2.0, include_c1_action=True)
    obs, _ = e.reset(seed=0)
    lim = np.array([e.scenario.v_max, e.scenario.w_max])
    target = np.array([-0.7, 3.0])  # the opposite corner of the box
    c1 = e.baseline_actions()
    layout = e.options.layout
    for a in e.possible_agents:
        np.testing.assert_allclose(obs[a][layout.slices["c1_action"]], c1[a], rtol=1e-6)  # the policy sees it
    residual = {a: (target - c1[a]) / (2.0 * lim) for a in e.possible_agents}
    assert all(np.all(np.abs(r) <= 1.0) for r in residual.values())
    e.step(residual)
    np.testing.assert_allclose(e.core.sim.record.action[0], np.tile(target, (3, 1)), atol=1e-12)


def test_the_shield_hands_a_robot_to_c1_near_a_collision():
    # full speed at an obstacle on the path: a collision without the shield, none with it
    sc = vfe.Scenario(
        name="wall",
        path=vfe.paths.line((0, 0), (4, 0)),
        offsets=((0.0, 0.0),),
        obstacles=((1.5, 0.0, 0.2, 0.3),),
        path_law="time",
    )
    ahead = {"robot_0": np.array([0.7, 0.0])}
    for shield, collides in ((0.0, True), (0.1, False)):
        e = vfe.parallel_env(sc, shield_clearance=shield, terminate_on_collision=False)
        e.reset(seed=0)
        hit, closest = False, np.inf
        while e.agents:
            _, _, _, _, info = e.step(ahead)
            hit |= info["robot_0"]["collided"]
            closest = min(closest, info["robot_0"]["obstacle_clearance"])
        assert hit == collides
        if not collides:
            assert closest > 0.0
    with pytest.raises(ValueError, match="shield_clearance must be"):
        vfe.parallel_env(sc, shield_clearance=-0.1)


def test_the_shield_applies_c1s_action_exactly():
    sc = vfe.get_scenario("paper_set1")
    e = vfe.parallel_env(sc, shield_clearance=10.0)  # every robot always shielded
    e.reset(seed=0)
    c1 = e.baseline_actions()
    e.step({a: np.array([-0.7, 3.0]) for a in e.possible_agents})
    np.testing.assert_array_equal(e.core.sim.record.action[0], np.stack([c1[a] for a in e.possible_agents]))


@pytest.mark.parametrize("scenario", ["paper_set2", "random_dynamic_train_7", "random_dynamic_train_5"])
def test_an_env_started_from_a_snapshot_goes_on_bit_for_bit(scenario):
    """Everything that decides the future is in the snapshot: the poses, s, the clock, the delayed
    commands, the noise key, the moving obstacles' table, C1's replanning memory (the dynamic level
    has every disturbance on)."""
    kw = dict(action_mode="residual", include_c1_action=True, observe_dynamics=True)
    a = vfe.parallel_env(scenario, **kw)
    a.reset(seed=3)
    rng = np.random.default_rng(0)
    acts = [{r: rng.uniform(-0.3, 0.3, 2) for r in a.possible_agents} for _ in range(500)]
    for k in range(300):
        obs, *_ = a.step(acts[k])
    snap = a.snapshot()
    ahead = [a.step(acts[k]) for k in range(300, 500) if a.agents]
    b = vfe.parallel_env("paper_set1", **kw)  # another task: the snapshot brings its own
    start, _ = b.reset(seed=99, options={"snapshot": snap})
    for r in a.possible_agents:
        np.testing.assert_array_equal(start[r], obs[r])
    assert b.scenario is snap.sim.scenario
    for k, (o, rew, te, tr, info) in enumerate(ahead, start=300):
        o2, rew2, te2, tr2, info2 = b.step(acts[k])
        for r in a.possible_agents:
            np.testing.assert_array_equal(o2[r], o[r], err_msg=f"step {k}")
            assert rew2[r] == rew[r] and te2[r] == te[r] and tr2[r] == tr[r]
            np.testing.assert_array_equal(info2[r]["pose"], info[r]["pose"])
            assert info2[r]["team_t"] == info[r]["team_t"] and info2[r]["team_s"] == info[r]["team_s"]
    # the snapshot is a copy: stepping on did not change it, so it starts an env there again
    c = vfe.parallel_env(scenario, **kw)
    again, _ = c.reset(options={"snapshot": snap})
    np.testing.assert_array_equal(again["robot_0"], obs["robot_0"])


def test_bad_snapshots_are_refused_and_change_nothing():
    e = vfe.parallel_env("paper_set1")
    e.reset(seed=0)
    for _ in range(20):
        obs, *_ = e.step({r: np.array([0.3, 0.1]) for r in e.agents})
    four = vfe.parallel_env("paper_set3_n4")
    four.reset(seed=0)
    with pytest.raises(ValueError, match="a state of 4 robots cannot start an env of 3"):
        e.reset(options={"snapshot": four.snapshot()})
    with pytest.raises(ValueError, match="must be a snapshot\\(\\) of an env, got dict"):
        e.reset(options={"snapshot": {"pose": 0}})
    with pytest.raises(ValueError, match="'poses' and 'snapshot' exclude each other"):
        e.reset(options={"snapshot": e.snapshot(), "poses": np.zeros((3, 3))})
    good = e.snapshot()
    bad = {
        "state.pose must hold finite numbers": dataclasses.replace(good.sim, pose=np.full((3, 3), np.nan)),
        "state.s must be a finite number >= 0": dataclasses.replace(good.sim, s=-1.0),
        "state.steps must be an integer in": dataclasses.replace(good.sim, steps=-5),
        "state.key must be an integer in": dataclasses.replace(good.sim, key=-1),
        "state.queue must be a float array of shape (1, 3, 2)": dataclasses.replace(
            good.sim, queue=np.zeros((3, 3, 2))
        ),
        "state.team must hold no NaN": dataclasses.replace(good.sim, team=np.full_like(good.sim.team, np.nan)),
        "state.scenario must be a Scenario": dataclasses.replace(good.sim, scenario="paper_set2"),
    }
    for message, state in bad.items():
        with pytest.raises(ValueError, match=re.escape(message)):
            e.reset(options={"snapshot": dataclasses.replace(good, sim=state)})
    with pytest.raises(ValueError, match="snapshot.c1 must be C1's"):
        e.reset(options={"snapshot": dataclasses.replace(good, c1=good.c1[:3])})
    with pytest.raises(
        ValueError, match=re.escape("snapshot.c1 reference must be a finite float array of shape (3, 5)")
    ):
        e.reset(options={"snapshot": dataclasses.replace(good, c1=(*good.c1[:3], np.zeros((2, 5))))})
    with pytest.raises(ValueError, match="snapshot.reached_at must be a number >= 0"):
        e.reset(options={"snapshot": dataclasses.replace(good, reached_at=float("nan"))})
    slow = vfe.parallel_env("paper_set1", v_max=0.3)
    with pytest.raises(ValueError, match=re.escape("(v_max, w_max, dt) must be the env's (0.3, 3.0, 0.01)")):
        slow.reset(options={"snapshot": good})
    np.testing.assert_array_equal(e.core.observations()[0, 0], obs["robot_0"])  # still 20 steps in
    assert e.core.sim.steps[0] == 20
    sim = vfe.FormationSim([vfe.get_scenario("paper_set1")] * 2)  # the simulator checks every state first
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="state.pose must hold finite numbers"):
        sim.restore([good.sim, bad["state.pose must hold finite numbers"]])
    assert (sim.t == 0.0).all() and (sim.epochs == 1).all()
    with pytest.raises(RuntimeError, match="reset\\(\\) the env before taking a snapshot"):
        vfe.parallel_env("paper_set1").snapshot()
    ended = vfe.parallel_env("paper_set1", max_steps=3)
    ended.reset(seed=0)
    for _ in range(3):
        ended.step({r: np.zeros(2) for r in ended.agents})
    with pytest.raises(RuntimeError, match="the episode has ended"):
        ended.snapshot()


def test_the_one_call_step_follows_a_reset_that_replaces_the_tables():
    """The one-call step keeps its arguments from step to step; a reset to a scenario with more path
    segments, obstacles and delay than the tables hold replaces them, and the step must follow."""
    from vs_formation_env.task import EnvOptions, FormationCore

    small = vfe.get_scenario("paper_set1")
    extra = (vfe.Obstacle(2.0, 1.0, 0.2, 0.3), vfe.Obstacle(-0.5, -1.0, 0.15, 0.3), vfe.Obstacle(3.0, 3.0, 0.2, 0.3))
    big = small.replace(
        name="big",
        path={"kind": "spline", "waypoints": [[-2, -2], [-1, -1.5], [0, -1], [1, 0], [2, 1], [3, 1.5], [4, 3]]},
        obstacles=small.obstacles + extra,
        actuation_delay=2,
    )
    assert big.path.n_segments > small.path.n_segments

    def source(draws):
        def draw(rng):
            draws.append(None)
            return small if len(draws) <= 2 else big  # sized for small, reset once on it, then big

        return draw

    opts = EnvOptions(include_c1_action=True)
    fused, plain = FormationCore(source([]), 1, opts), FormationCore(source([]), 1, opts)
    rng = np.random.default_rng(2)
    for episode in range(2):
        fused.reset(seed=episode), plain.reset(seed=episode)
        assert fused.sim.scenarios[0].name == ("paper_set1" if episode == 0 else "big")
        for _ in range(60):
            a = rng.uniform(-0.5, 0.5, (1, 3, 2))
            rec, rew, te, tr, obs = fused.act_observe(a)
            rec2, rew2, te2, tr2 = plain.act(a)
            np.testing.assert_array_equal(obs, plain.observations())
            for x, y in zip(rec.arrays(), rec2.arrays(), strict=True):
                np.testing.assert_array_equal(x, y)
            assert (rew == rew2).all() and te == te2 and tr == tr2
    assert fused.sim.obstacle_table[0].shape[1] == 5 and rec.robot[0, :, 0].size == 3


@pytest.mark.parametrize("scenario", ["paper_set2", "random_dynamic_train_3"])
def test_the_one_call_step_equals_act_then_observations_bit_for_bit(scenario):
    """FormationCore.act_observe runs the kernels in one compiled call for the single-env faces;
    it must be act() then observations(), exactly (C1's memory, the clock and the record too)."""
    from vs_formation_env.task import EnvOptions, FormationCore

    src = vfe.get_scenario(scenario)
    opts = EnvOptions(action_mode="residual", include_c1_action=True, shield_clearance=0.05, max_steps=700)
    fused, plain = FormationCore(src, 1, opts), FormationCore(src, 1, opts)
    fused.reset(seed=5), plain.reset(seed=5)
    rng = np.random.default_rng(1)
    for k in range(700):
        a = rng.uniform(-0.5, 0.5, (1, src.n_robots, 2))
        rec, rew, te, tr, obs = fused.act_observe(a)
        rec2, rew2, te2, tr2 = plain.act(a)
        np.testing.assert_array_equal(obs, plain.observations(), err_msg=f"step {k}")
        for x, y in zip(rec.arrays(), rec2.arrays(), strict=True):
            np.testing.assert_array_equal(x, y)
        assert (rew == rew2).all() and te == te2 and tr == tr2
        np.testing.assert_array_equal(fused.base, plain.base)
        np.testing.assert_array_equal(fused.c1.reference, plain.c1.reference)
        if te[0] or tr[0]:
            break
    assert k > 100


@pytest.mark.parametrize(
    "old, new, name",
    [("vector", "sb3_vec_env", "FormationVecEnv"), ("vector_env", "gym_vector_env", "FormationVectorEnv")],
)
def test_the_old_module_names_warn_and_give_the_same_classes(old, new, name):
    """``vs_formation_env.vector`` and ``.vector_env`` stay for a release as aliases of the renamed faces."""
    import importlib
    import sys

    sys.modules.pop(f"vs_formation_env.{old}", None)  # an earlier import would not run (and warn) again
    with pytest.warns(
        DeprecationWarning, match=rf"vs_formation_env\.{old} is deprecated; import {name} from vs_formation_env\.{new}"
    ):
        alias = importlib.import_module(f"vs_formation_env.{old}")
    assert getattr(alias, name) is getattr(importlib.import_module(f"vs_formation_env.{new}"), name)
    assert alias.__all__ == [name]


def _faces():
    """Each face, made, reset and stepped, its spaces asked for (the ParallelEnv's once kept it alive)."""
    from vs_formation_env.gym_vector_env import FormationVectorEnv
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    def parallel():
        e = vfe.parallel_env("paper_set1", render_mode="rgb_array")
        e.reset(seed=0)
        e.observation_space("robot_0"), e.action_space("robot_0")
        e.step({a: np.zeros(2) for a in e.agents})
        e.render()
        return e, e

    def aec():
        e = vfe.env("paper_set1")
        e.reset(seed=0)
        e.observation_space("robot_0"), e.action_space("robot_0")
        e.step(np.zeros(2))
        return e, e.unwrapped

    def gym():
        e = gymnasium.make("vs_formation_env/Formation-v0", render_mode="rgb_array")
        e.reset(seed=0)
        e.step(e.action_space.sample())
        e.render()
        return e, e.unwrapped

    def sb3():
        e = FormationVecEnv("paper_set1", n_envs=2, render_mode="rgb_array")
        e.reset()
        e.step(np.zeros((6, 2)))
        e.env_method("baseline_actions"), e.get_images()
        return e, e

    def vector():
        e = FormationVectorEnv(2, "paper_set1", render_mode="rgb_array")
        e.reset(seed=0)
        e.step(np.zeros((2, 6)))
        e.render()
        return e, e

    return [parallel, aec, gym, sb3, vector]


@pytest.mark.parametrize("make", _faces(), ids=lambda f: f.__name__)
def test_a_dropped_env_is_freed_with_its_figure(make):
    """No cache or global list keeps an env (or its rgb_array figure) alive once it is dropped."""
    import gc
    import weakref

    import matplotlib.pyplot as plt

    figures = len(plt.get_fignums())
    env, inner = make()
    alive = weakref.ref(inner)
    del env, inner
    gc.collect()
    assert alive() is None
    assert len(plt.get_fignums()) == figures  # rgb_array frames are drawn outside pyplot


def test_render_and_baseline_actions_before_reset_are_clear_errors():
    from vs_formation_env.gym_env import FormationGymEnv
    from vs_formation_env.gym_vector_env import FormationVectorEnv
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    e = vfe.parallel_env("paper_set1", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="render\\(\\) called before reset\\(\\)"):
        e.render()
    with pytest.raises(RuntimeError, match="baseline_actions\\(\\) called before reset\\(\\)"):
        e.baseline_actions()
    g = FormationGymEnv(render_mode="rgb_array")  # unwrapped: gymnasium.make's order check would say it first
    with pytest.raises(RuntimeError, match="render\\(\\) called before reset\\(\\)"):
        g.render()
    v = FormationVecEnv("paper_set1", n_envs=2, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="baseline_actions\\(\\) called before reset\\(\\)"):
        v.env_method("baseline_actions")
    with pytest.raises(RuntimeError, match="render\\(\\) called before reset\\(\\)"):
        v.get_images()
    with pytest.raises(RuntimeError, match="render\\(\\) called before reset\\(\\)"):
        FormationVectorEnv(2, "paper_set1", render_mode="rgb_array").render()
    e.reset(seed=0)
    assert e.render().shape == (480, 480, 3) and set(e.baseline_actions()) == set(e.agents)


def test_the_sb3_vecenv_gives_each_slot_its_own_baseline_action_and_shares_its_attributes():
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    v = FormationVecEnv("paper_set1", n_envs=2)
    v.reset()
    rows = v.baseline_actions()
    assert rows.shape == (6, 2)
    per_slot = v.env_method("baseline_actions")
    assert len(per_slot) == 6 and all(np.array_equal(per_slot[q], rows[q]) for q in range(6))
    picked = v.env_method("baseline_actions", indices=[4, 1])
    assert np.array_equal(picked[0], rows[4]) and np.array_equal(picked[1], rows[1])
    assert v.get_attr("n_robots", indices=[0, 5]) == [3, 3]
    v.set_attr("curriculum_level", 2)  # a free attribute, shared by every slot
    v.set_attr("curriculum_level", 3, indices=list(range(6)))
    assert v.get_attr("curriculum_level") == [3] * 6
    with pytest.raises(AttributeError, match="FormationVecEnv has no method 'nope'"):
        v.env_method("nope")
    c = FormationVecEnv("paper_set1", n_envs=2, centralised=np.bool_(True))
    assert c.centralised is True and c.num_envs == 2


def test_sb3_vecenv_refuses_bool_and_string_actions_before_stepping():
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    v = FormationVecEnv("paper_set1", n_envs=2)
    v.reset()
    for bad in (np.ones((6, 2), dtype=bool), np.full((6, 2), "0.1"), [[True, 0]] * 6):
        with pytest.raises(ValueError, match="actions must be an array of numbers of shape \\(6, 2\\)"):
            v.step(bad)
    assert (v.core.sim.steps == 0).all()


def test_the_aec_form_follows_pettingzoos_dead_agent_rule(caplog):
    """step(None) retires a done agent and is refused for a live one; a done agent's only action is
    None; a refused action is not kept; a step after every agent is done is PettingZoo's warned no-op."""
    e = vfe.env("paper_set1", max_steps=1)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="step\\(None\\) is for a terminated or truncated agent only"):
        e.step(None)
    with pytest.raises(ValueError, match="action of robot_0 must be finite"):
        e.step(np.array([np.nan, 0.0]))
    assert e.agent_selection == "robot_0"
    for _ in e.possible_agents:  # one cycle: max_steps=1 truncates every agent
        e.step(np.array([0.1, 0.0]))
    assert all(e.truncations.values()) and e.agents == e.possible_agents
    with pytest.raises(ValueError, match="robot_0 is done \\(terminated or truncated\\): its only action is None"):
        e.step(np.zeros(2))
    assert e.agents == e.possible_agents
    for _ in e.possible_agents:
        e.step(None)
    assert e.agents == []
    with caplog.at_level("WARNING"):
        assert e.step(np.zeros(2)) is None
    assert "step() called after all agents are terminated or truncated" in caplog.text
    assert e.agents == []


def test_max_episode_steps_is_the_limit_of_the_episode_in_force():
    """The Gymnasium env's max_episode_steps: the scenario's step limit, the episode's own for a
    source that draws a new field (with a new path length) at every reset, None before the first."""
    from vs_formation_env.gym_env import FormationGymEnv

    fixed = FormationGymEnv("paper_set1")
    sc = vfe.get_scenario("paper_set1")
    assert fixed.max_episode_steps == int(np.ceil(sc.episode_time_limit / sc.dt - 1e-9))
    suite = FormationGymEnv("random_medium_train")
    assert suite.max_episode_steps is None
    limits = []
    for seed in (0, 1):
        suite.reset(seed=seed)
        s = suite.core.sim.scenarios[0]
        limits.append(suite.max_episode_steps)
        assert limits[-1] == int(np.ceil(s.episode_time_limit / s.dt - 1e-9))
    assert limits[0] != limits[1]
    assert FormationGymEnv("random_medium_train", max_steps=50).max_episode_steps == 50
    assert FormationGymEnv("paper_set1", max_cycles=40).max_episode_steps == 40
    with pytest.raises(ValueError, match="give max_steps or max_cycles \\(its other name\\), not both"):
        FormationGymEnv("paper_set1", max_cycles=40, max_steps=50)
