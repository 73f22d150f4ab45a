"""Random fields drawn in compiled code (vs_formation_env.fields) and the simulator's batched reset
over them: the fields are the ones of the per-env implementation they replaced, a batch reset is
every env's per-env reset bit for bit, and the envs' Scenarios are built when asked for."""

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from vs_formation_env import FormationSim, fields, paths, random_field, random_field_sampler
from vs_formation_env.scenarios import LEVELS, SPLITS, RandomFieldSampler

#: sha256 of the first 50 seeds and the last seed of every level and split (their path tables, path
#: ends and obstacles), computed with the pure-Python implementation of ``random_field`` that the
#: compiled draw replaced (commit f2f839b, NumPy 2.4.6). The same seeds must give the same fields.
FIELDS_DIGEST = "c292c9b05752282b8306b11b4c01c52922958a769900010d577f3afe34259c84"
OBSTACLE_KEYS = ("x", "y", "r", "R", "vx", "vy", "ax", "ay", "period", "phase")


def test_the_fields_are_those_of_the_implementation_they_replaced():
    h = hashlib.sha256()
    for level in LEVELS:
        for split, (lo, hi) in SPLITS.items():
            for seed in [*range(lo, lo + 50), hi - 1]:
                sc = random_field(level, seed, split)
                h.update(sc.path.table.tobytes())
                h.update(np.float64(sc.path.s_end).tobytes())
                h.update(np.array([[getattr(o, k) for k in OBSTACLE_KEYS] for o in sc.obstacles]).tobytes())
    assert h.hexdigest() == FIELDS_DIGEST


@pytest.mark.parametrize("level", list(LEVELS))
def test_a_field_keeps_the_rules_of_its_draw(level):
    """The rules of fields.py's docstring, checked on the Scenarios: the path starts at the origin
    along +x with a 1 m line at 0.2 m/s, each obstacle's detection disc is 1.5 m clear of the start
    and of every other's, and it stands off the path by at most the level's largest gap."""
    lv = LEVELS[level]
    for seed in range(40):
        sc = random_field(level, seed)
        start = sc.path.evaluate(0.0)
        assert start[0].tolist() == [0.0, 0.0] and start[1].tolist() == pytest.approx([0.2, 0.0])
        assert sc.path.n_segments == lv.n_moves + 1 and sc.path.table[0, paths.DURATION] == pytest.approx(5.0)
        pts = sc.path.points(4000)
        obst = sc.obstacles
        assert 1 <= len(obst) <= lv.n_obstacles
        for k, o in enumerate(obst):
            assert (o.r, o.R) in (fields.SMALL_RADII, fields.LARGE_RADII)
            assert math.hypot(o.x, o.y) >= o.R + fields.START_CLEARANCE
            assert np.min(np.hypot(pts[:, 0] - o.x, pts[:, 1] - o.y)) <= lv.gap[1] + 1e-9
            for other in obst[:k]:
                assert math.hypot(o.x - other.x, o.y - other.y) >= o.R + other.R
            moving = bool(o.ax or o.ay)
            assert moving <= (lv.moving_fraction > 0)
            if moving:
                assert 0.3 <= math.hypot(o.ax, o.ay) <= 0.8 and 6.0 <= o.period <= 15.0


class PerEnv:
    """A sampler's draw through the per-env path of the simulator (a plain callable): the reference
    the compiled batched reset must equal."""

    def __init__(self, sampler):
        self.sampler = sampler

    def __call__(self, rng):
        return self.sampler(rng)


def sim_state(sim: FormationSim) -> dict:
    rec = sim.record
    return dict(
        pose=sim.pose,
        tab=sim._tab,
        nseg=sim._nseg,
        obst=sim._obst,
        motion=sim._motion,
        nobst=sim._nobst,
        params=sim.params,
        keys=sim._keys,
        fail_t=sim._fail_t,
        offsets=sim._offsets,
        queue=sim._queue,
        time_limits=sim.time_limits,
        settle=sim.settle_times,
        rng=sim._rng,
        noise=sim._noise,
        epochs=sim.epochs,
        robot=rec.robot,
        team=rec.team,
    )


def assert_same(a: FormationSim, b: FormationSim) -> None:
    sa, sb = sim_state(a), sim_state(b)
    for key in sa:
        x, y = sa[key], sb[key]
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), key
        if x.dtype.kind == "f":
            assert np.array_equal(np.signbit(x), np.signbit(y)), key
    assert [sc.name for sc in a.scenarios] == [sc.name for sc in b.scenarios]
    assert all(same_scenario(x, y) for x, y in zip(a.scenarios, b.scenarios, strict=True))


def same_scenario(x, y) -> bool:
    """Equal Scenarios (a Path compares by identity; its table and end by value here)."""
    rest = [f.name for f in dataclasses.fields(x) if f.name != "path"]
    return (
        all(getattr(x, k) == getattr(y, k) for k in rest)
        and np.array_equal(x.path.table, y.path.table)
        and x.path.s_end == y.path.s_end
    )


@pytest.mark.parametrize(
    "level, overrides, n_envs",
    [
        ("medium", {}, 200),  # a parallel batch
        ("medium", {}, 7),  # a serial one
        ("easy", {}, 70),
        ("hard", {}, 70),
        ("dynamic", {}, 70),
        ("medium", dict(n_robots=2, dt=0.02, init_pos_noise=0.05, init_heading_noise=0.1), 70),
        ("medium", dict(time_limit=30.0, settle_time=1.0, failures=((1, 3.0),), actuation_delay=3), 70),
    ],
)
def test_a_batched_reset_is_every_envs_per_env_reset(level, overrides, n_envs):
    sampler = random_field_sampler(level, "train", **overrides)
    assert sampler.compiled_fields() is not None and PerEnv(sampler) is not None
    fast, slow = FormationSim(sampler, n_envs=n_envs), FormationSim(PerEnv(sampler), n_envs=n_envs)
    fast.reset(seed=11), slow.reset(seed=11)
    assert_same(fast, slow)
    fast.reset(), slow.reset()  # the generators go on
    assert_same(fast, slow)
    ids = list(range(1, n_envs, 3))
    poses = np.random.default_rng(0).uniform(-1, 1, (len(ids), fast.n_robots, 3)) * 4
    fast.reset(env_ids=ids, poses=poses), slow.reset(env_ids=ids, poses=poses)
    assert_same(fast, slow)
    seeds = [5 * b + 2**40 for b in ids]
    fast.reset(seed=seeds, env_ids=ids), slow.reset(seed=seeds, env_ids=ids)
    assert_same(fast, slow)


def test_a_seed_beyond_int64_is_seeded_as_numpy_seeds_it():
    sampler = random_field_sampler("medium")
    fast, slow = FormationSim(sampler, n_envs=3), FormationSim(PerEnv(sampler), n_envs=3)
    seeds = [2**64 + 5, 3, 2**63]
    fast.reset(seed=seeds), slow.reset(seed=seeds)
    assert_same(fast, slow)


def test_an_override_of_the_field_itself_goes_the_per_env_way():
    from vs_formation_env.config import Obstacle

    sampler = random_field_sampler("medium", obstacles=(Obstacle(3.0, 1.0, 0.2, 0.3),))
    assert sampler.compiled_fields() is None
    sim = FormationSim(sampler, n_envs=4)
    sim.reset(seed=0)
    assert sim._nobst.tolist() == [1, 1, 1, 1]

    class Shifted(RandomFieldSampler):  # a subclass that draws its own way is not compiled
        def __call__(self, rng):
            return self.scenario(self.lo + 1)

    assert Shifted("medium").compiled_fields() is None


def test_an_envs_scenario_is_built_when_asked_for_and_is_the_samplers():
    sampler = random_field_sampler("hard", "val")
    sim = FormationSim(sampler, n_envs=5)
    sim.reset(seed=3)
    pending = sim.scenarios._seeds.copy()
    assert (pending >= SPLITS["val"][0]).all()  # none built by the reset
    assert same_scenario(sim.scenarios[-1], sampler.scenario(int(pending[4]))) and sim.scenarios._seeds[4] == -1
    assert [sc.meta["seed"] for sc in sim.scenarios[1:3]] == pending[1:3].tolist()
    with pytest.raises(IndexError):
        sim.scenarios[5]
    state = sim.state(0)  # a state carries its Scenario, and restores anywhere
    other = FormationSim(random_field_sampler("hard", "val"), n_envs=2)
    other.reset(seed=0)
    other.restore([state], env_ids=[1])
    assert other.scenarios[1] is state.scenario and other.params[1].tolist() == sim.params[0].tolist()
