import math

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
    with pytest.raises(ValueError, match="unknown key\\(s\\) \\['dtt'\\]; valid keys: .*dt"):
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
