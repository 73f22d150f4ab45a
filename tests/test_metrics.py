import numpy as np
import pytest

from vs_formation_env import FormationSim, Scenario, paths, rollout


class Constant:
    """Drive straight ahead at a fixed speed."""

    def __init__(self, v):
        self.v = v

    def reset(self, sim, env_ids=None):
        pass

    def act(self, sim):
        a = np.zeros((sim.n_envs, sim.n_robots, 2))
        a[..., 0] = self.v
        return a


def test_one_robot_with_a_known_lateral_offset():
    # place-holder moves along +x at 0.2 m/s for 10 s; the robot drives beside it 0.1 m off.
    sc = Scenario(
        name="hand", path=paths.line((0, 0), (2, 0)), offsets=((0.0, 0.0),), path_law="time", dt=0.1, settle_time=1.0
    )

    class Offset(Constant):
        def reset(self, sim, env_ids=None):
            sim.reset(poses=[[(0.0, 0.1, 0.0)]])

    sim = FormationSim(sc)
    (m,), _ = rollout(sim, Offset(0.2), seed=None)
    # The robot keeps pace for 10 s, then runs on 0.02 m per step while the place-holder stops.
    steps = int(round(m["duration"] / 0.1))
    assert steps == 110
    e = np.array([0.1**2] * 100 + [(0.02 * k) ** 2 + 0.1**2 for k in range(1, 11)])
    assert m["f_obj_integral"] == pytest.approx((e * 0.1).sum())
    assert m["f_obj_max"] == pytest.approx(e.max())
    assert m["rms_formation_error"] == pytest.approx(np.sqrt(e.mean()))
    assert m["rms_tracking_error"] == pytest.approx(np.sqrt(e.mean()))
    assert m["control_effort"] == pytest.approx(0.04 * 11.0)
    assert m["completed"] and m["completion_time"] == pytest.approx(10.0)
    assert m["collisions"] == 0 and m["trapped_robots"] == 0 and m["unconverged_robots"] == 0
    assert m["min_clearance"] is None and m["min_robot_clearance"] is None
    # the largest distance is at the last step, 0.2 m ahead and 0.1 m aside
    assert m["formation_error_max"] == pytest.approx(np.hypot(0.2, 0.1))
    assert m["time_off_formation"] == 0.0 and m["trapped_time"] == 0.0
    assert m["f_obj_per_progress"] == pytest.approx(m["f_obj_integral"] / 10.0)


class FollowSpeed:
    """Drive straight at the place-holder's speed v_d (so a robot beside it stays beside it)."""

    def reset(self, sim, env_ids=None):
        pass

    def act(self, sim):
        a = np.zeros((sim.n_envs, sim.n_robots, 2))
        a[..., 0] = sim.record.desired_velocity[..., 0]
        return a


def line_task(**kw):
    return Scenario(name="hand", path=paths.line((0, 0), (4, 0)), offsets=((0.0, 0.0),), path_law="time", dt=0.1, **kw)


def test_a_robot_pinned_at_an_obstacle_is_trapped_not_unconverged():
    # The robot stands still at x = -0.01, 0.26 m from an obstacle (r 0.2, R 0.3: inside its detection
    # region) while its place-holder leaves at 0.2 m/s: dist = 0.02 k + 0.01 at step k (dt 0.1 s). It is
    # far from step 25 (0.51 m), far for a whole 5 s window from step 74, held throughout and getting no
    # closer: trapped at steps 74-220, the end (s reaches the end at 20 s, then 2 s of settling).
    sc = line_task(obstacles=((0.25, 0.0, 0.2, 0.3),))

    class Pinned(Constant):
        def reset(self, sim, env_ids=None):
            sim.reset(poses=[[(-0.01, 0.0, 0.0)]])

    (m,), _ = rollout(FormationSim(sc), Pinned(0.0), seed=None)
    assert m["duration"] == pytest.approx(22.0)
    assert m["trapped_robots"] == 1 and m["unconverged_robots"] == 0
    assert m["trapped_time"] == pytest.approx(14.7)
    assert m["time_off_formation"] == pytest.approx(19.6)
    assert m["formation_error_max"] == pytest.approx(4.01)
    assert m["collisions"] == 0 and m["completed"]  # the structure itself reached the end


def test_a_robot_parked_beside_a_stopped_place_holder_is_unconverged_not_trapped():
    # 0.6 m to the left of its place-holder all along, with no obstacle: far, never held.
    sc = line_task()

    class Beside(FollowSpeed):
        def reset(self, sim, env_ids=None):
            sim.reset(poses=[[(0.0, 0.6, 0.0)]])

    (m,), _ = rollout(FormationSim(sc), Beside(), seed=None)
    assert m["trapped_robots"] == 0 and m["trapped_time"] == 0.0
    assert m["unconverged_robots"] == 1
    assert m["time_off_formation"] == pytest.approx(m["duration"])
    assert m["formation_error_max"] == pytest.approx(0.6)


def test_a_robot_that_collides_then_finishes_has_reached_the_end_but_not_completed():
    # Straight through an obstacle on the line (the rollout does not stop at collisions).
    sc = line_task(obstacles=((2.0, 0.0, 0.2, 0.3),))
    (m,), _ = rollout(FormationSim(sc), FollowSpeed(), seed=None)
    assert m["collisions"] == 1
    assert m["reached_end"] and not m["completed"]
    assert m["completion_time"] == pytest.approx(20.0)
    assert m["min_clearance"] < 0 and m["min_body_clearance"] == pytest.approx(m["min_clearance"] - 0.175)


def test_a_robot_that_escapes_within_the_window_is_not_trapped():
    # Pinned for 4 s (0.8 m behind), then it closes in at 0.4 m/s and is near again from 4.75 s:
    # far for 2.15 s at most, so the 5 s window never fills.
    sc = line_task(obstacles=((0.25, 0.0, 0.2, 0.3),))

    class PinnedThenFree(FollowSpeed):
        def act(self, sim):
            a = super().act(sim)
            a[..., 0] = 0.0 if sim.t[0] < 4.0 else 0.6
            return a

    (m,), _ = rollout(FormationSim(sc), PinnedThenFree(), seed=None)
    assert m["trapped_time"] == 0.0 and m["trapped_robots"] == 0


def test_a_metric_that_overflowed_is_none_not_inf():
    import vs_formation_env as vfe

    sim = vfe.FormationSim(vfe.get_scenario("paper_set1"))
    rec = sim.reset(seed=0)
    m = vfe.EpisodeMetrics(1, 3)
    m.reset(record=rec)
    m.update(sim.step(np.zeros((1, 3, 2))), sim.dt)
    m._sum["f_int"][0] = np.inf  # what an overflow of the integral would leave
    out = m.summary(0)
    assert out["f_obj_integral"] is None and out["f_obj_mean"] is None
    assert out["duration"] == pytest.approx(0.01)
