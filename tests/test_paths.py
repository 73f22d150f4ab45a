import math

import numpy as np
import pytest

from vs_formation_env import paths

ALL_PATHS = {
    "line": lambda: paths.line((0, 0), (3, 1)),
    "arc": lambda: paths.arc((1, 1), 1.5, 0.3, -2.0),
    "circle": lambda: paths.circle((0, 0), 2.0),
    "lemniscate": lambda: paths.lemniscate((0.5, -0.5), 3.0),
    "spline": lambda: paths.spline([(0, 0), (1, 0.5), (2, -0.3), (3.5, 0.2), (4, 1)]),
    "piecewise": lambda: paths.piecewise((0, 0), 0.4, [("line", 1), ("arc", 1.2, 75), ("arc", 0.8, -120)]),
    "paper_set1": paths.paper_set1,
    "paper_set3": paths.paper_set3,
}


def interior_points(path, n=25):
    """s values away from segment boundaries (where the higher derivatives jump)."""
    starts = path.table[:, paths.S0]
    durs = path.table[:, paths.DURATION]
    pts = []
    for s0, d in zip(starts, durs, strict=True):
        pts.extend(np.linspace(s0 + 0.1 * d, s0 + 0.9 * d, max(2, n // len(starts))))
    return np.array(pts)


@pytest.mark.parametrize("name", sorted(ALL_PATHS))
def test_derivatives_equal_finite_differences(name):
    path = ALL_PATHS[name]()
    s = interior_points(path)
    h = 1e-4
    ev, ev_p, ev_m = path.evaluate(s), path.evaluate(s + h), path.evaluate(s - h)
    for k in range(3):  # d/ds of the k-th derivative is the (k+1)-th
        numeric = (ev_p[:, k] - ev_m[:, k]) / (2 * h)
        scale = max(1.0, np.abs(ev[:, k + 1]).max())
        np.testing.assert_allclose(ev[:, k + 1], numeric, atol=1e-6 * scale, rtol=1e-6)


@pytest.mark.parametrize("name", sorted(ALL_PATHS))
def test_path_is_continuous_with_continuous_tangent(name):
    path = ALL_PATHS[name]()
    for s0 in path.table[1:, paths.S0]:
        a, b = path.evaluate(s0 - 1e-9), path.evaluate(s0 + 1e-9)
        np.testing.assert_allclose(a[0], b[0], atol=1e-8)
        np.testing.assert_allclose(a[1], b[1], atol=1e-7)


def test_paper_set1_matches_equations_md():
    path = paths.paper_set1()
    T1, T2, T3, T4 = 5, 5 + 2.5 * math.pi, 5 + 5 * math.pi, 10 + 5 * math.pi
    assert path.s_end == pytest.approx(T4)
    for s, point in [(0, (-2, 1)), (T1, (-1, 1)), (T2, (0, 0)), (T3, (1, -1)), (T4, (2, -1))]:
        np.testing.assert_allclose(path.evaluate(s)[0], point, atol=1e-12)
    # the four pieces of the set-1 path (docs/model.md, "Readings and choices"), at a point inside each
    s = 3.0
    np.testing.assert_allclose(path.evaluate(s)[0], (-2 + 0.2 * s, 1), atol=1e-12)
    s = T1 + 4.0
    f = 0.2 * (s - T1)
    np.testing.assert_allclose(path.evaluate(s)[0], (-1 + math.sin(f), math.cos(f)), atol=1e-12)
    assert path.heading(s) == pytest.approx(-f)
    s = T2 + 3.0
    f = 0.2 * (s - T2)
    np.testing.assert_allclose(path.evaluate(s)[0], (1 - math.cos(f), -math.sin(f)), atol=1e-12)
    assert path.heading(s) == pytest.approx(-math.pi / 2 + f)
    s = T3 + 2.0
    np.testing.assert_allclose(path.evaluate(s)[0], (1 + 0.2 * (s - T3), -1), atol=1e-12)
    speeds = np.hypot(*path.evaluate(np.linspace(0, T4, 200))[:, 1].T)
    np.testing.assert_allclose(speeds, 0.2, atol=1e-12)


def test_paper_set3_matches_equations_md():
    path = paths.paper_set3()
    T1, T2, T3, T4 = 30, 30 + 10 * math.pi, 50 + 10 * math.pi, 50 + 20 * math.pi
    for s, point in [(0, (-4, -4)), (T1, (2, -4)), (T2, (2, 0)), (T3, (-2, 0)), (T4, (-2, 4))]:
        np.testing.assert_allclose(path.evaluate(s)[0], point, atol=1e-12)
    s = T1 + 7.0
    f = 0.1 * (s - T1)
    np.testing.assert_allclose(path.evaluate(s)[0], (2 + 2 * math.sin(f), -2 - 2 * math.cos(f)), atol=1e-12)
    s = T3 + 9.0
    f = 0.1 * (s - T3)
    np.testing.assert_allclose(path.evaluate(s)[0], (-2 - 2 * math.sin(f), 2 - 2 * math.cos(f)), atol=1e-12)
    np.testing.assert_allclose(path.evaluate(path.s_end)[0], (4, 4), atol=1e-12)


def test_circle_closes_and_has_constant_curvature():
    path = paths.circle((1.0, -1.0), 2.0, speed=0.4)
    np.testing.assert_allclose(path.evaluate(0)[0], path.evaluate(path.s_end)[0], atol=1e-12)
    ev = path.evaluate(np.linspace(0, path.s_end, 50))
    d1, d2 = ev[:, 1], ev[:, 2]
    curvature = (d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]) / np.hypot(*d1.T) ** 3
    np.testing.assert_allclose(curvature, 0.5, rtol=1e-12)
    assert path.s_end == pytest.approx(2 * math.pi * 2.0 / 0.4)


def test_spline_passes_through_waypoints_with_zero_end_curvature():
    pts = np.array([(0, 0), (1, 0.5), (2, -0.3), (3.5, 0.2)])
    path = paths.spline(pts, speed=0.5)
    knots = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T) / 0.5)])
    np.testing.assert_allclose(path.evaluate(knots)[:, 0], pts, atol=1e-12)
    np.testing.assert_allclose(path.evaluate(knots[[0, -1]])[:, 2], 0.0, atol=1e-12)


def test_lemniscate_is_a_figure_eight_with_mean_speed():
    path = paths.lemniscate((0, 0), 3.0, speed=0.3)
    s = np.linspace(0, path.s_end, 20001)
    ev = path.evaluate(s)
    length = np.trapezoid(np.hypot(*ev[:, 1].T), s)
    assert length / path.s_end == pytest.approx(0.3, rel=1e-6)
    # Gerono: x = a sin(t), y = a sin(t) cos(t), t = 2 pi s / s_end for one lap
    t = 2 * np.pi * s / path.s_end
    np.testing.assert_allclose(ev[:, 0, 0], 3.0 * np.sin(t), atol=1e-12)
    np.testing.assert_allclose(ev[:, 0, 1], ev[:, 0, 0] * np.cos(t), atol=1e-12)


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"kind": "spiral"}, "path kind 'spiral' is unknown"),
        ({"kind": "circle", "radius": 2, "colour": "red"}, "unknown keys \\['colour'\\]"),
        ({"kind": "circle", "radius": -1}, "radius must be a finite number > 0"),
        ({"kind": "piecewise", "start": [0, 0], "heading": 0, "moves": [["jump", 1]]}, "moves\\[0\\]"),
        ({"kind": "spline", "waypoints": [[0, 0]]}, "waypoints"),
        ({"radius": 1}, "'kind' key"),
    ],
)
def test_bad_path_specs_are_rejected(spec, match):
    with pytest.raises(ValueError, match=match):
        paths.make_path(spec)


def test_spline_second_derivatives_solve_the_natural_spline_system_in_linear_memory():
    from vs_formation_env import paths

    # three points, equal chords h: 2 (h + h) M1 = 6 ((y2 - y1) / h - (y1 - y0) / h), so M1_y = -3 / h^2
    p = paths.spline([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)], speed=0.5)
    h = np.sqrt(2.0) / 0.5
    m1 = 2 * p.table[1, [paths.X_POLY + 2, paths.Y_POLY + 2]]  # the segment's s^2 coefficient is M1 / 2
    np.testing.assert_allclose(m1, [0.0, -3.0 / h**2], atol=1e-15)
    # a long spline builds (a dense solve would need 20000^2 doubles, 3.2 GB)
    rng = np.random.default_rng(0)
    pts = np.cumsum(np.c_[np.ones(20000), rng.uniform(-1, 1, 20000)], axis=0)
    long = paths.spline(pts.tolist())
    assert long.n_segments == 19999
    knots = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T) / 0.2)])
    np.testing.assert_allclose(long.evaluate(knots[::997])[:, 0], pts[::997], atol=1e-9)
