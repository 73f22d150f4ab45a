"""Drawing the world beyond the paper: moving obstacles' trails and failed robots, in the evaluation's
trajectory figures (``baselines.figures``) and in the rendered frames (``vs_formation_env.render``)."""

import numpy as np
import pytest

import vs_formation_env as vfe
from vs_formation_env.disturbances import obstacle_state

pytest.importorskip("matplotlib")

MOVING = ("random_dynamic_test_1000000", dict(time_limit=12.0, dt=0.05))
FAILING = ("paper_set1", dict(failures=[(2, 5.0)], time_limit=12.0))


def centre(o, t):
    return np.array(obstacle_state(o.x, o.y, o.vx, o.vy, o.ax, o.ay, o.omega, o.phase, t)[:2])


def figure_of(monkeypatch, name, kw):
    """The trajectory figure (not saved) of C1's run on ``name`` with ``kw``, its trajectory and sim."""
    from baselines import figures
    from baselines.evaluate import Job, run_job

    drawn = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: drawn.setdefault(path, fig))
    sc = vfe.get_scenario(name, **kw)
    _, traj, sim = run_job(Job(name, [sc], [0], "c1", sc.path_law, sc.dt, 0.0), record=True)
    figures.trajectory_figure(traj, sim, "t", name)
    return drawn[name].axes[0], traj, sim


def figures_events(flags):
    from baselines.figures import _events

    return _events(flags)


def legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def dashed_red(ax):
    return [line for line in ax.lines if line.get_linestyle() == "--" and line.get_color() == "tab:red"]


def failed_squares(ax):
    return [line for line in ax.lines if line.get_marker() == "s" and line.get_markerfacecolor() == "k"]


def test_the_trajectory_figure_draws_each_moving_obstacle_trail_from_the_closed_form(monkeypatch):
    import matplotlib.colors as mcolors

    ax, traj, sim = figure_of(monkeypatch, *MOVING)
    moving = [o for o in sim.scenarios[0].obstacles if o.moving]
    t_end = float(traj["t"][-1, 0])
    trails = dashed_red(ax)
    assert moving and t_end > 0 and len(trails) == len(moving)
    for o, trail in zip(moving, trails, strict=True):
        xy = trail.get_xydata()
        np.testing.assert_array_equal(xy[0], (o.x, o.y))  # t = 0: the start centre
        np.testing.assert_allclose(xy[-1], centre(o, t_end), atol=1e-12)
        mid = len(xy) // 2  # the points between are the closed form at evenly spaced times
        np.testing.assert_allclose(xy[mid], centre(o, t_end * mid / (len(xy) - 1)), atol=1e-12)
    red = mcolors.to_rgb("tab:red")
    discs = [p for p in ax.patches if type(p).__name__ == "Circle" and p.get_fill() and p.get_facecolor()[:3] == red]
    # the discs as drawn for every obstacle are where the obstacles are at the end: where the trails end
    ends = {tuple(np.round(p.center, 9)) for p in discs if p.get_alpha() == 0.7}
    for trail in trails:
        assert tuple(np.round(trail.get_xydata()[-1], 9)) in ends
    # and a moving one's disc r is drawn faint where it started
    faint = {(*np.round(p.center, 9), p.get_radius()) for p in discs if p.get_alpha() < 0.7}
    assert faint == {(round(o.x, 9), round(o.y, 9), o.r) for o in moving}
    assert "moving obstacle (trail)" in legend_texts(ax)


def test_the_trajectory_figure_marks_a_failed_robot_where_it_stopped(monkeypatch):
    ax, traj, sim = figure_of(monkeypatch, *FAILING)
    t, pose = traj["t"][:, 0], traj["pose"][:, 0, 2]
    assert sim.failure_times[0, 2] == 5.0
    marks = failed_squares(ax)
    assert len(marks) == 1
    at = marks[0].get_xydata()[0]
    k = int(np.flatnonzero((pose[:, :2] == at).all(axis=1))[0])  # the first state at the mark
    assert figures_events(traj["failed"][:, 0]) == [(k, 2)]  # where the flag turns on
    assert abs(t[k] - 5.0) < 0.5 * sim.scenarios[0].dt  # at the failure time, to the step
    assert np.abs(pose[k - 1] - pose[k]).max() > 0  # robot 2 moved into the mark ...
    np.testing.assert_array_equal(pose[k:], np.broadcast_to(pose[k], pose[k:].shape))  # ... and stands there
    labels = [a for a in ax.texts if a.get_text().startswith("failed")]
    assert [a.get_text() for a in labels] == ["failed t=5.0 s"]
    np.testing.assert_array_equal(labels[0].xy, at)
    texts = legend_texts(ax)
    assert "robot failed (time)" in texts and "moving obstacle (trail)" not in texts


def test_a_static_run_without_failures_gets_neither_trails_nor_failure_marks(monkeypatch):
    ax, _, _ = figure_of(monkeypatch, "paper_set1", dict(time_limit=6.0))
    assert not dashed_red(ax) and not failed_squares(ax)
    texts = legend_texts(ax)
    assert "moving obstacle (trail)" not in texts and "robot failed (time)" not in texts


def a_frame(name, kw, seconds):
    """A :class:`Renderer` that drew env 0 of a sim on ``name`` after ``seconds`` of C1, the frame, the sim."""
    from vs_formation_env.render import Renderer

    sim = vfe.FormationSim([vfe.get_scenario(name, **kw)])
    sim.reset(seed=0)
    policy = vfe.C1Policy()
    policy.reset(sim)
    for _ in range(round(seconds / sim.scenarios[0].dt)):
        sim.step(policy.act(sim))
    renderer = Renderer()
    frame = renderer.draw(sim, policy.reference)
    return renderer, frame, sim


def test_a_frame_draws_the_last_seconds_of_each_moving_obstacle():
    from vs_formation_env.render import TRAIL_SECONDS

    renderer, frame, sim = a_frame(*MOVING, seconds=7.0)
    assert frame.shape == (480, 480, 3) and frame.std() > 5
    t = float(sim.record.t[0])
    assert t > TRAIL_SECONDS
    moving = [o for o in sim.scenarios[0].obstacles if o.moving]
    trails = [line for line in renderer.ax.lines if line.get_color() == "tab:red"]
    assert moving and len(trails) == len(moving)
    for o, trail in zip(moving, trails, strict=True):
        xy = trail.get_xydata()
        np.testing.assert_allclose(xy[0], centre(o, t - TRAIL_SECONDS), atol=1e-12)
        np.testing.assert_allclose(xy[-1], centre(o, t), atol=1e-12)
    now = sim.obstacles(0)  # the discs are where the obstacles are now: where the trails end
    ends = [trail.get_xydata()[-1] for trail in trails]
    assert all(np.abs(now[:, :2] - end).sum(axis=1).min() < 1e-9 for end in ends)
    legend = [text.get_text() for text in renderer.ax.get_legend().get_texts()]
    assert f"obstacle trail, last {TRAIL_SECONDS:g} s" in legend
    renderer.close()


def test_a_frame_greys_out_a_failed_robot_only_once_it_failed():
    import matplotlib.colors as mcolors

    from vs_formation_env.render import FAILED_GREY

    grey, blue = mcolors.to_rgb(FAILED_GREY), mcolors.to_rgb("tab:blue")

    def bodies(renderer, sim):
        """The fill colour of each robot's body (the circles of body radius, in robot order)."""
        body = sim.scenarios[0].body_radius
        circles = [p for p in renderer.ax.patches if type(p).__name__ == "Circle" and p.get_radius() == body]
        assert len(circles) == sim.n_robots
        return [mcolors.to_rgb(p.get_facecolor()) for p in circles]

    for seconds, failed in ((4.0, False), (6.0, True)):
        renderer, _, sim = a_frame(*FAILING, seconds=seconds)
        assert bool(sim.record.failed[0, 2]) is failed
        assert bodies(renderer, sim) == [blue, blue, grey if failed else blue]
        labels = [text.get_text() for text in renderer.ax.texts]
        assert ("2 failed" in labels) is failed and ("2" in labels) is not failed
        legend = [text.get_text() for text in renderer.ax.get_legend().get_texts()]
        assert ("failed robot (stands still)" in legend) is failed
        assert not any(text.startswith("obstacle trail") for text in legend)  # set 1's obstacles stand still
        renderer.close()
