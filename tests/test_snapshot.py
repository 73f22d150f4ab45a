"""Snapshots are checked against the physical ranges of scenarios, and refused in one line that
names the field and its range, changing nothing (``vs_formation_env.snapshot.check_snapshot``)."""

import dataclasses
import math
import pickle
import re

import numpy as np
import pytest

import vs_formation_env as vfe
from vs_formation_env.config import Obstacle
from vs_formation_env.snapshot import SNAPSHOT_FORMAT, position_bound
from vs_formation_env.task import EnvOptions, FormationCore

STEPS = 20  # the env of every case has run this many steps of (0.3, 0.1)


@pytest.fixture(scope="module")
def running():
    """paper_set1 (two obstacles), 20 steps in: its observations, and a function giving a fresh
    snapshot of it (each case spoils its own copy)."""
    env = vfe.parallel_env("paper_set1")
    env.reset(seed=0)
    for _ in range(STEPS):
        obs, *_ = env.step({a: np.array([0.3, 0.1]) for a in env.agents})
    return env, obs


def _sim(snap, **changes):
    return dataclasses.replace(snap, sim=dataclasses.replace(snap.sim, **changes))


def _c1(snap, k, value):
    """``snap`` with C1's array ``k`` (R_a, active, action, reference) set to ``value``."""
    arrays = list(snap.c1)
    arrays[k] = value
    return dataclasses.replace(snap, c1=tuple(arrays))


def _obstacle_error(**fields) -> str:
    """What ``Obstacle`` itself says of paper_set1's first obstacle with ``fields`` changed."""
    with pytest.raises(ValueError) as caught:
        Obstacle(**{**dataclasses.asdict(vfe.get_scenario("paper_set1").obstacles[0]), **fields})
    return str(caught.value)


def _spoil_pose(snap):
    snap.sim.pose[1, 0] = 1e300
    return snap


def _spoil_heading(snap):
    snap.sim.pose[0, 2] = 4.0
    return snap


def _spoil_obstacle(col, value):
    def spoil(snap):
        snap.sim.obstacles[0, col] = value
        return snap

    return spoil


def _spoil_scenario(snap):
    sc = dataclasses.replace(snap.sim.scenario)
    object.__setattr__(sc, "alpha", 1e300)  # as an edited pickle could hold it
    return _sim(snap, scenario=sc)


S_END = vfe.get_scenario("paper_set1").path.s_end
LIMIT = 5342  # ceil(53.4159... s / 0.01 s): paper_set1's time limit, 2 s_end + settle_time, in steps
CASES = {
    "pose": (_spoil_pose, "snapshot.sim.pose x, y must be within 102020 m of the origin"),
    "heading": (_spoil_heading, "snapshot.sim.pose headings must be in [-pi, pi], got 4"),
    "s beyond the path's end": (
        lambda x: _sim(x, s=1e300),
        f"snapshot.sim.s must be in [0, {S_END:g}] (the path's s_end), got 1e+300",
    ),
    "t beyond the episode": (
        lambda x: _sim(x, t=1e300),
        f"snapshot.sim.t must be in [0, {LIMIT * 0.01:g}] s (the episode's {LIMIT} steps of 0.01 s), got 1e+300",
    ),
    "steps beyond the episode": (
        lambda x: _sim(x, steps=LIMIT + 1),
        f"snapshot.sim.steps must be in [0, {LIMIT}] (the episode's step limit), got {LIMIT + 1}",
    ),
    "reached_at after t": (
        lambda x: dataclasses.replace(x, reached_at=5.0),
        "snapshot.reached_at must be inf (not yet) or in [0, t = 0.2] s, got 5.0",
    ),
    "obstacle r -1": (_spoil_obstacle(2, -1.0), "snapshot.sim.obstacles[0]: " + _obstacle_error(r=-1.0)),
    "obstacle R < r": (_spoil_obstacle(3, 0.1), "snapshot.sim.obstacles[0]: " + _obstacle_error(R=0.1)),
    "obstacle centre": (
        _spoil_obstacle(0, 1e300),
        "snapshot.sim.obstacles[0] centre must be within 102020 m of the origin in x and y (at t)",
    ),
    "obstacle velocity": (
        _spoil_obstacle(4, 1e300),
        "snapshot.sim.obstacles[0] velocity must be within 200 m/s in x and y",
    ),
    "command beyond the limits": (
        lambda x: _sim(x, last_action=np.full((3, 2), 5.0)),
        "snapshot.sim.last_action must hold (v, w) within (v_max, w_max) = (0.7, 3)",
    ),
    "C1's reference": (
        lambda x: _c1(x, 3, np.full((3, 5), 1e300)),
        "snapshot.c1 reference x, y must be within 102020 m of the origin",
    ),
    "C1's R_a": (lambda x: _c1(x, 0, np.full((3, 3), 1e300)), "snapshot.c1 R_a x, y must be within 102020 m"),
    "C1's action": (
        lambda x: _c1(x, 2, np.full((3, 2), 1e300)),
        "snapshot.c1 action must hold (v, w) within (v_max, w_max) = (0.7, 3)",
    ),
    "scenario": (_spoil_scenario, "snapshot.sim.scenario: alpha must be a finite number in [0.0, 100.0], got 1e+300"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_snapshot_outside_the_physical_ranges_is_refused_in_one_line_and_changes_nothing(running, case):
    env, obs = running
    spoil, message = CASES[case]
    with pytest.raises(ValueError, match=re.escape(message)) as caught:
        env.reset(options={"snapshot": spoil(env.snapshot())})
    assert "\n" not in str(caught.value)
    assert env.core.sim.steps[0] == STEPS  # the env was not reset
    np.testing.assert_array_equal(env.core.observations()[0, 0], obs["robot_0"])


def test_the_bound_of_positions_is_the_scenarios_widened_by_the_way_covered(running):
    """1e5 m (positions of scenarios) + 2 x 1e3 m (offsets, an obstacle's swing) + 100 m/s x t: a
    robot on the bound starts; one ulp beyond it is refused."""
    env, _ = running
    t = env.snapshot().sim.t
    assert position_bound(t) == 1e5 + 2e3 + 100.0 * t
    on = env.snapshot()
    on.sim.pose[0, 0] = position_bound(t)
    start, _ = vfe.parallel_env("paper_set1").reset(options={"snapshot": on})
    assert start["robot_0"].shape == env.observation_space("robot_0").shape
    beyond = env.snapshot()
    beyond.sim.pose[0, 0] = np.nextafter(position_bound(t), np.inf)
    with pytest.raises(ValueError, match="snapshot.sim.pose x, y must be within"):
        vfe.parallel_env("paper_set1").reset(options={"snapshot": beyond})


def test_t_is_bounded_by_the_episode_of_the_env_it_starts(running):
    """The step limit is the restoring env's: ``max_steps`` when given, else the scenario's time
    limit over dt."""
    env, _ = running  # 20 steps in
    snap = env.snapshot()
    with pytest.raises(ValueError, match=re.escape("snapshot.sim.steps must be in [0, 10] (the episode's step limit)")):
        vfe.parallel_env("paper_set1", max_steps=10).reset(options={"snapshot": snap})
    long = vfe.parallel_env("paper_set1", time_limit=0.1, max_steps=30)  # 10 steps by the scenario's limit
    long.reset(seed=0)
    for _ in range(STEPS):
        long.step({a: np.zeros(2) for a in long.agents})
    late = long.snapshot()  # t = 0.2 s, past the scenario's 0.1 s, within the env's 30 steps
    again = vfe.parallel_env("paper_set1", time_limit=0.1, max_steps=30)
    again.reset(options={"snapshot": late})
    assert again.core.sim.t[0] == late.sim.t
    with pytest.raises(ValueError, match=re.escape("snapshot.sim.steps must be in [0, 10]")):
        vfe.parallel_env("paper_set1", time_limit=0.1).reset(options={"snapshot": late})


def test_a_snapshot_of_an_older_format_is_refused_naming_its_version(running):
    env, obs = running
    old = env.snapshot()  # as pickled before the obstacle table, when snapshots carried no format number
    del vars(old)["version"]
    del vars(old.sim)["obstacles"]
    old = pickle.loads(pickle.dumps(old))
    message = f"reset option 'snapshot': snapshot format 0; this version reads {SNAPSHOT_FORMAT}"
    with pytest.raises(ValueError, match=re.escape(message)):
        env.reset(options={"snapshot": old})
    newer = env.snapshot()
    object.__setattr__(newer, "version", SNAPSHOT_FORMAT + 1)
    with pytest.raises(ValueError, match=re.escape(f"snapshot format {SNAPSHOT_FORMAT + 1}; this version reads")):
        env.reset(options={"snapshot": pickle.loads(pickle.dumps(newer))})
    assert env.core.sim.steps[0] == STEPS
    np.testing.assert_array_equal(env.core.observations()[0, 0], obs["robot_0"])
    kept = pickle.loads(pickle.dumps(env.snapshot()))  # this format goes through a pickle and starts
    assert kept.version == SNAPSHOT_FORMAT
    vfe.parallel_env("paper_set1").reset(options={"snapshot": kept})


def test_the_batched_core_checks_every_snapshot_before_it_restores_any(running):
    env, _ = running
    core = FormationCore(vfe.get_scenario("paper_set1"), 2, EnvOptions())
    core.reset(seed=0)
    bad = _spoil_pose(env.snapshot())
    with pytest.raises(ValueError, match="snapshot.sim.pose x, y must be within"):
        core.restore([env.snapshot(), bad])
    assert (core.sim.t == 0.0).all() and (core.sim.epochs == 1).all()
    core.restore([env.snapshot(), env.snapshot()])
    assert (core.sim.steps == STEPS).all() and math.isfinite(core.sim.t[0])
