import math

import numpy as np
import pytest

from vs_formation_env import Obstacle, Scenario, get_scenario, paths

BASE = dict(name="t", path=paths.line((0, 0), (1, 0)), offsets=((0.0, 0.0),))

BAD_SCENARIOS = [
    (dict(offsets=()), "offsets must hold at least one"),
    (dict(offsets=((0.0, 0.0, 1.0),)), "offsets must be an \\(N, 2\\)"),
    (dict(offsets=((0.0, math.nan),)), "offsets must be finite"),
    (dict(obstacles=((0, 0, -0.2, 0.3),)), "obstacle.r must be a finite number in \\[1e-06, 10000.0\\]"),
    (dict(obstacles=((0, 0, 0.2, 0.2),)), "obstacle.R must be greater than obstacle.r"),
    (dict(obstacles=((0, math.nan, 0.2, 0.3),)), "obstacle.y must be a finite number"),
    (
        dict(
            obstacles=({"x": 0, "y": 0, "r": 0.2, "R": 0.3, "h": 1},),
        ),
        "unknown key\\(s\\) \\['h'\\]",
    ),
    (dict(path_law="P3"), "path_law must be one of 'time', 'P1', 'P2'"),
    (dict(law_form="exact"), "law_form must be one of"),
    (dict(collision_model="mesh"), "collision_model must be one of 'paper', 'body'"),
    (dict(dt=0.0), "dt must be a finite number in \\[1e-05, 1.0\\]"),
    (dict(dt=math.nan), "dt must be a finite number"),
    (dict(dt=2.0), "dt must be a finite number in \\[1e-05, 1.0\\]"),
    (dict(substeps=0), "substeps must be an integer in \\[1, 1000\\]"),
    (dict(substeps=2.5), "substeps must be an integer"),
    (dict(v_max=-1.0), "v_max must be"),
    (dict(w_max=math.inf), "w_max must be"),
    (dict(k=0.0), "k must be"),
    (dict(alpha=math.nan), "alpha must be"),
    (dict(robot_R=0.1), "robot_R must be greater than robot_r"),
    (dict(time_limit=-3.0), "time_limit must be"),
    (dict(workspace=(1, 0, 0, 1)), "workspace must be"),
    (dict(name=""), "name must be a non-empty string"),
    (dict(path={"kind": "blob"}), "path kind 'blob' is unknown"),
    (dict(dt="0.1"), "dt must be a number"),
]


@pytest.mark.parametrize("change, match", BAD_SCENARIOS)
def test_bad_scenario_values_name_the_field(change, match):
    with pytest.raises(ValueError, match=match):
        Scenario(**{**BASE, **change})


def test_unknown_override_lists_the_valid_keys():
    sc = Scenario(**BASE)
    with pytest.raises(ValueError, match="unknown key\\(s\\) \\['dtt'\\] \\(did you mean 'dt'\\?\\); valid keys: .*dt"):
        sc.replace(dtt=0.1)
    with pytest.raises(ValueError, match="unknown key"):
        Scenario.from_dict({**BASE, "colour": 1})


def test_unknown_scenario_name_lists_the_known_ones():
    with pytest.raises(
        ValueError,
        match=r"unknown scenario 'paper_set9' \(did you mean 'paper_set3'\?\); "
        r"known: paper_set1.*random_medium_test.*<file>.toml",
    ):
        get_scenario("paper_set9")


def test_a_suite_name_is_not_one_scenario():
    with pytest.raises(ValueError, match="'random_medium_test' is a suite"):
        get_scenario("random_medium_test")


def test_replace_validates_and_keeps_the_original():
    sc = get_scenario("paper_set1")
    with pytest.raises(ValueError):
        sc.replace(dt=-1)
    assert sc.dt == 0.01
    assert sc.replace(dt=0.02).dt == 0.02


def test_obstacle_from_value_forms():
    assert Obstacle.from_value((1, 2, 0.2, 0.3)) == Obstacle(1, 2, 0.2, 0.3)
    assert Obstacle.from_value({"x": 1, "y": 2, "r": 0.2, "R": 0.3}) == Obstacle(1, 2, 0.2, 0.3)
    with pytest.raises(ValueError, match="missing key"):
        Obstacle.from_value({"x": 1, "y": 2, "r": 0.2})


def test_law_names_on_the_command_line_ignore_case():
    from vs_formation_env.config import law_choice

    assert [law_choice(x) for x in ("p2", "P1", "TIME", "fast")] == ["P2", "P1", "time", "fast"]


def test_the_paper_report_rows_are_scenario_names():
    sc = get_scenario("paper_set2_k10")
    assert sc.name == "paper_set2_k10" and sc.k == 10.0 and sc.path_law == "P2"
    base = get_scenario("paper_set2")
    assert base.k == 1.0 and (sc.obstacles, sc.offsets) == (base.obstacles, base.offsets)


def test_no_bool_string_or_oversized_int_is_read_as_a_number():
    """One check of every number (vs_formation_env.checks): True is not 1, '1' is not 1.0, and an
    integer beyond the float range is out of range, not an OverflowError."""
    from vs_formation_env.checks import check_choice, check_number, real, real_array, reals_only

    huge = 10**400
    for name in ("dt", "v_max", "alpha", "time_limit", "settle_time"):
        with pytest.raises(ValueError, match=f"^{name} must be a finite number in .*got 1000"):
            Scenario(**BASE).replace(**{name: huge})
        with pytest.raises(ValueError, match=f"^{name} must be a number in .*got True$"):
            Scenario(**BASE).replace(**{name: True})
    with pytest.raises(ValueError, match="offsets must hold finite numbers, got an integer too large"):
        Scenario(**BASE).replace(offsets=[[huge, 0]])
    assert real(huge) == math.inf and real(-huge) == -math.inf and real(True) is None and real("1") is None
    assert check_number("x", 3) == 3.0 and isinstance(check_number("x", 3), float)
    assert reals_only([[1, 2.5], (3, 4)]) and not reals_only([[1, True]]) and not reals_only([1, "2"])
    assert not reals_only([None, 1]) and not reals_only([1j]) and not reals_only({"a": 1})
    np_bool = np.array([True, False])
    assert not reals_only(np_bool) and not reals_only([np_bool]) and reals_only(np_bool.astype(float))
    deep = [[0.5]]
    for _ in range(5000):  # deeper than Python's recursion limit: walked with a stack
        deep = [deep]
    assert reals_only(deep)
    with pytest.raises(ValueError, match="must be an array of numbers with rows of equal length"):
        real_array("waypoints", [[0, 0], [1]])
    with pytest.raises(ValueError, match="n_robots must be one of 1, 2; got True"):
        check_choice("n_robots", True, (1, 2))
    assert check_choice("law", "P1", ("time", "P1")) == "P1"


def test_scenario_names_are_printable_text():
    for bad in ("a\x00b", "two\nlines", "tab\there", "\x1b[31mred"):
        with pytest.raises(ValueError, match="name must be a non-empty string of printable characters"):
            Scenario(**{**BASE, "name": bad})
    assert Scenario(**{**BASE, "name": "set 1 (ünïcode)"}).name == "set 1 (ünïcode)"


def test_the_start_positions_are_the_place_holders_at_s_zero():
    # set 1 starts at (-2, 1) heading along +x: the place-holder of offset (lx, ly) is (-2 + lx, 1 + ly)
    sc = get_scenario("paper_set1")
    expected = [(-2 + lx, 1 + ly) for lx, ly in sc.offsets]
    np.testing.assert_allclose(sc.start_positions(), expected, atol=1e-12)
    # a path heading along +y turns the offsets by 90 degrees: (lx, ly) -> (-ly, lx)
    up = Scenario(name="up", path=paths.line((0, 0), (0, 2)), offsets=((0.6, 0.0), (0.0, 0.6)))
    np.testing.assert_allclose(up.start_positions(), [(0.0, 0.6), (-0.6, 0.0)], atol=1e-12)


@pytest.mark.parametrize("model, inflate", [("paper", 0.0), ("body", 0.175)])
def test_a_scenario_that_would_start_in_collision_is_refused_at_the_simulators_own_distance(model, inflate):
    """The simulator's collision test (in_singular_region): a robot on a singular radius, or two
    robots robot_r apart, collide; a hair farther out they do not. Under "body" every radius grows
    by body_radius."""
    from vs_formation_env import FormationSim

    base = dict(BASE, collision_model=model)
    rr, r = 0.175 + inflate, 0.2 + inflate
    with pytest.raises(ValueError, match="robots 0 and 1 are 0 m apart"):
        Scenario(**{**base, "offsets": ((0, 0), (0, 0))})
    with pytest.raises(ValueError, match=f"robots 0 and 1 are {rr:.4g} m apart"):
        Scenario(**{**base, "offsets": ((0, 0), (0, rr))})
    with pytest.raises(ValueError, match=f"robot 0 is {r:.4g} m from the centre of obstacles\\[0\\]"):
        Scenario(**{**base, "obstacles": ((0.0, r, 0.2, 0.3 + inflate),)})
    with pytest.raises(ValueError, match="robot 1 is 0 m from the centre of obstacles\\[1\\]"):
        Scenario(**{**base, "offsets": ((0, 0), (0, 5)), "obstacles": ((3, 3, 0.2, 0.3), (0, 5, 0.2, 0.3))})
    # just outside: accepted, and the simulator agrees that nothing is in collision at the reset
    ok = Scenario(**{**base, "offsets": ((0, 0), (0, rr * 1.0001)), "obstacles": ((3.0, r * 1.0001, 0.2, 0.3),)})
    ok = ok.replace(offsets=((3.0, 0.0), (3.0, -rr * 1.0001)))
    rec = FormationSim(ok).reset()
    assert not rec.in_collision.any() and not rec.collided.any()
    # a moving obstacle is where it stands at t = 0
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        Scenario(**{**base, "obstacles": ({"x": 0, "y": 0, "r": 0.2, "R": 0.3, "ax": 0.5, "period": 10},)})
