"""Property-based tests (hypothesis): random valid configs and action sequences keep every promise."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vs_formation_env as vfe
from vs_formation_env import paths
from vs_formation_env.potential import gamma_term

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def path_specs(draw):
    kind = draw(st.sampled_from(["piecewise", "circle", "lemniscate", "spline", "line"]))
    speed = draw(st.floats(0.1, 0.6))
    if kind == "piecewise":
        moves = [
            ("line", draw(st.floats(0.5, 2.0)))
            if draw(st.booleans())
            else ("arc", draw(st.floats(0.8, 3.0)), draw(st.floats(20, 150)) * draw(st.sampled_from([-1, 1])))
            for _ in range(draw(st.integers(1, 4)))
        ]
        return {"kind": kind, "start": [0, 0], "heading": draw(st.floats(-3, 3)), "moves": moves, "speed": speed}
    if kind == "circle":
        return {"kind": kind, "radius": draw(st.floats(1.0, 4.0)), "speed": speed, "laps": 0.5}
    if kind == "lemniscate":
        return {"kind": kind, "a": draw(st.floats(2.0, 4.0)), "speed": speed, "laps": 0.5}
    if kind == "spline":
        pts = np.cumsum(
            np.array(draw(st.lists(st.tuples(st.floats(0.5, 1.5), st.floats(-0.8, 0.8)), min_size=2, max_size=5))),
            axis=0,
        )
        return {"kind": kind, "waypoints": [[0.0, 0.0]] + pts.tolist(), "speed": speed}
    return {"kind": "line", "start": [0, 0], "end": [draw(st.floats(1, 4)), draw(st.floats(-2, 2))], "speed": speed}


@st.composite
def scenarios(draw):
    # distinct cells 0.5 m apart: place-holders beyond two robots' collision distance (a scenario
    # that starts in collision is refused), and the obstacles that would cover a start left out
    cells = draw(st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3)), min_size=1, max_size=8, unique=True))
    offsets = [(0.5 * a, 0.5 * b) for a, b in cells]
    obstacles = []
    for _ in range(draw(st.integers(0, 20))):
        r = draw(st.floats(0.05, 0.6))
        obstacles.append((draw(st.floats(-4, 4)), draw(st.floats(-4, 4)), r, r + draw(st.floats(0.02, 0.5))))
    base = vfe.Scenario(
        name="prop",
        path=draw(path_specs()),
        offsets=offsets,
        path_law=draw(st.sampled_from(["time", "P1", "P2"])),
        alpha=draw(st.floats(0.0, 1.0)),
        k=draw(st.floats(0.1, 20.0)),
        collision_model=draw(st.sampled_from(["paper", "body"])),
        init_pos_noise=draw(st.floats(0.0, 0.3)),
        dt=draw(st.sampled_from([0.01, 0.05, 0.1])),
        substeps=draw(st.integers(1, 3)),
    )
    return base.replace(obstacles=clear_of_the_start(base, obstacles))


def clear_of_the_start(sc, obstacles):
    """The obstacles ``(x, y, r, R)`` that leave every start place-holder of ``sc`` out of collision."""
    starts, infl = sc.start_positions(), sc.body_radius if sc.collision_model == "body" else 0.0
    return [o for o in obstacles if np.hypot(*(starts - o[:2]).T).min() > (o[2] + infl) * (1 + 1e-6)]


def all_finite(x) -> bool:
    if isinstance(x, dict):
        return all(all_finite(v) for v in x.values())
    if x is None or isinstance(x, (bool, str)):
        return True
    return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    sc=scenarios(),
    mode=st.sampled_from(["absolute", "residual"]),
    seed=st.integers(0, 2**16),
    actions=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=1, max_size=30),
)
def test_no_nan_or_inf_and_observations_stay_in_their_spaces(sc, mode, seed, actions):
    env = vfe.parallel_env(sc, action_mode=mode, terminate_on_collision=False, max_steps=40)
    obs, infos = env.reset(seed=seed)
    space = env.observation_space(env.possible_agents[0])
    s_prev = infos[env.possible_agents[0]]["team_s"]
    for k in range(40):
        for a in env.possible_agents:
            assert space.contains(obs[a]) and all_finite(obs[a])
            # a clearance is inf when there is nothing to be clear of; everything else is finite
            assert all_finite({k: v for k, v in infos[a].items() if not k.endswith("_clearance")})
            assert not any(math.isnan(infos[a][k]) for k in ("obstacle_clearance", "robot_clearance"))
        if not env.agents:
            break
        v, w = actions[k % len(actions)]
        obs, rew, term, trunc, infos = env.step({a: np.array([v, w]) for a in env.agents})
        assert all(math.isfinite(r) for r in rew.values())
        s = infos[env.possible_agents[0]]["team_s"]
        assert s >= s_prev  # normalised laws: s' in [0, 1]
        s_prev = s


@settings(max_examples=60, deadline=None)
@given(sc=scenarios(), seed=st.integers(0, 2**16))
def test_gamma_is_finite_and_collisions_on_reset_are_reported(sc, seed):
    rec = vfe.FormationSim(sc).reset(seed=seed)
    assert np.isfinite(rec.gamma).all() and np.isfinite(rec.grad_gamma).all() and np.isfinite(rec.f_obj).all()
    assert not np.isnan(rec.robot).any()
    # a robot inside some singular radius is reported as colliding, on reset
    pose = rec.pose[0]
    infl = sc.body_radius if sc.collision_model == "body" else 0.0
    for i, (x, y, _) in enumerate(pose):
        inside = any(math.hypot(x - o.x, y - o.y) < o.r + infl - 1e-9 for o in sc.obstacles)
        if inside:
            assert rec.in_collision[0, i]


@given(
    r=st.floats(0.01, 2.0),
    extra=st.floats(1e-3, 2.0),
    ang=st.floats(0, 2 * math.pi),
    rel=st.sampled_from([1e-12, 1e-9, 1e-6, 1e-3, 0.1, 0.5]),
)
def test_potential_is_finite_and_outward_near_the_singular_radius(r, extra, ang, rel):
    R = r + extra
    d = min(r * (1 + rel), R * (1 - 1e-9))
    g, gx, gy = gamma_term(d * math.cos(ang), d * math.sin(ang), r, R)
    assert math.isfinite(g) and math.isfinite(gx) and math.isfinite(gy)
    assert gx * math.cos(ang) + gy * math.sin(ang) <= 0  # Gamma grows inwards: the force pushes out


def test_controller_saturates_instead_of_overflowing_at_the_singular_radius():
    r = 0.2
    for rel in (1e-12, 1e-9, 0.0):
        sc = vfe.Scenario(
            name="edge",
            path=paths.line((0, 0), (4, 0)),
            offsets=((0, 0),),
            obstacles=((1.0 + r * (1 + rel), 0.0, r, 0.3),),
            path_law="time",
        )
        sim = vfe.FormationSim(sc)
        sim.reset(poses=[[(1.0, 0.0, 0.0)]])
        pol = vfe.C1Policy()
        pol.reset(sim)
        for _ in range(50):
            a = pol.act(sim)
            assert np.isfinite(a).all() and abs(a[0, 0, 0]) <= 0.7 and abs(a[0, 0, 1]) <= 3.0
            assert not np.isnan(pol.reference).any()
            sim.step(a)


def test_reference_stays_finite_when_eta_toggles_every_step():
    # the robot steps back and forth across the detection radius R = 0.3 of an obstacle ahead
    sc = vfe.Scenario(
        name="toggle",
        path=paths.line((0, 0), (4, 0)),
        offsets=((0, 0),),
        obstacles=((1.3, 0.0, 0.2, 0.3),),
        path_law="time",
        dt=0.01,
    )
    sim = vfe.FormationSim(sc)
    sim.reset(poses=[[(1.0 - 0.0005, 0.0, 0.0)]])
    pol = vfe.C1Policy()
    pol.reset(sim)
    etas = []
    for k in range(200):
        pol.act(sim)
        assert np.isfinite(pol.reference).all()
        etas.append(bool(sim.record.eta[0, 0]))
        sim.step(np.array([[[0.1 if k % 2 == 0 else -0.1, 0.0]]]))
    assert sum(a != b for a, b in zip(etas, etas[1:], strict=False)) > 150  # it really toggled


def _edge_value(draw, low, high, low_open):
    """A value at an edge of [low, high] or log-uniform inside it (the ranges span decades)."""
    lo = max(low, 1e-9) if low_open or low == 0 else low
    pick = draw(st.sampled_from(["low", "high", "inside"]))
    if pick == "low":
        return float(np.nextafter(low, np.inf)) if low_open else float(low)
    if pick == "high":
        return float(high)
    return float(10 ** draw(st.floats(math.log10(lo), math.log10(high))))


@st.composite
def extreme_scenarios(draw):
    """Scenarios with fields drawn over the whole documented ranges (config.SCENARIO_RANGES)."""
    from vs_formation_env.config import SCENARIO_RANGES

    kw = {}
    for name in ("alpha", "k", "v_max", "w_max", "body_radius", "dt", "init_pos_noise", "init_heading_noise"):
        kw[name] = _edge_value(draw, *SCENARIO_RANGES[name])
    lo_r, hi_r, _ = SCENARIO_RANGES["robot_r"]
    kw["robot_r"] = _edge_value(draw, lo_r, 1.0, False)
    kw["robot_R"] = kw["robot_r"] * draw(st.sampled_from([1.0 + 1e-9, 1.5, 100.0]))
    r = _edge_value(draw, 1e-6, 10.0, False)
    obstacles = [
        (draw(st.floats(-5, 5)), draw(st.floats(-5, 5)), r, r * draw(st.sampled_from([1.0 + 1e-9, 2.0, 50.0])))
    ]
    model = draw(st.sampled_from(["paper", "body"]))
    reach = kw["robot_r"] + (kw["body_radius"] if model == "body" else 0.0)  # two robots' collision distance
    spread = max(1.0, 1.01 * reach / math.hypot(0.5, 0.4))  # the formation spread beyond it
    base = vfe.Scenario(
        name="edges",
        path={"kind": "line", "start": [0, 0], "end": [3, 0]},
        offsets=[(0.0, 0.0), (-0.5 * spread, 0.4 * spread)],
        path_law=draw(st.sampled_from(["time", "P1", "P2"])),
        collision_model=model,
        **kw,
    )
    return base.replace(obstacles=clear_of_the_start(base, obstacles))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=extreme_scenarios(), seed=st.integers(0, 1000), residual_scale=st.sampled_from([0.0, 2.0, 10.0]))
def test_the_documented_ranges_keep_observations_actions_and_rewards_finite(sc, seed, residual_scale):
    """Every value the validation admits, up to its bounds: no NaN or inf reaches a learner."""
    env = vfe.parallel_env(
        sc, action_mode="residual", residual_scale=residual_scale, terminate_on_collision=False, max_steps=6,
        gamma_cap=1e6, collision_penalty=1e6, tracking_weight=1e3, progress_weight=1e3,
    )  # fmt: skip
    obs, _ = env.reset(seed=seed)
    space = env.observation_space(env.possible_agents[0])
    rng = np.random.default_rng(seed)
    while env.agents:
        base = env.baseline_actions()
        assert all(np.isfinite(a).all() for a in base.values())
        for o in obs.values():
            assert np.isfinite(o).all() and space.contains(o)
        obs, rew, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        assert all(math.isfinite(r) for r in rew.values())
