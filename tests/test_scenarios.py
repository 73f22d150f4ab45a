import numpy as np
import pytest

from vs_formation_env import FormationSim, get_scenario, random_field, random_field_sampler
from vs_formation_env.scenarios import SPLITS, load_toml, polygon_formation


def test_paper_scenarios_are_as_documented():
    s1 = get_scenario("paper_set1")
    assert s1.n_robots == 3 and s1.path_law == "P1" and s1.alpha == 1.0
    assert [(o.x, o.y, o.r, o.R) for o in s1.obstacles] == [(-1, 0.2, 0.2, 0.3), (1, -1.9, 0.2, 0.3)]
    s2 = get_scenario("paper_set2")
    assert s2.path_law == "P2" and (1.0, -1.0, 0.5, 0.8) in [(o.x, o.y, o.r, o.R) for o in s2.obstacles]
    assert get_scenario("paper_set2_p1").path_law == "P1"
    for n in (2, 3, 4):
        assert get_scenario(f"paper_set3_n{n}").n_robots == n
    with pytest.raises(ValueError, match="n_robots must be one of 2, 3, 4"):
        get_scenario("paper_set3", n_robots=5)


def test_toml_round_trip(tmp_path):
    sc = get_scenario("paper_set2", k=10.0)
    path = tmp_path / "s.toml"
    lines = [
        f'name = "{sc.name}"',
        f'path_law = "{sc.path_law}"',
        f"k = {sc.k}",
        f"offsets = {[list(o) for o in sc.offsets]}",
        "[path]",
        'kind = "paper_set1"',
    ]
    for o in sc.obstacles:
        lines += ["[[obstacles]]", f"x = {o.x}", f"y = {o.y}", f"r = {o.r}", f"R = {o.R}"]
    path.write_text("\n".join(lines))
    loaded = load_toml(path)
    assert loaded.obstacles == sc.obstacles and loaded.offsets == sc.offsets and loaded.k == 10.0
    np.testing.assert_array_equal(loaded.path.table, sc.path.table)
    assert get_scenario(str(path)).name == sc.name


@pytest.mark.parametrize(
    "text, match",
    [
        ("name = 'x'\noffsets = [[0, 0]]\n[path]\nkind = 'circle'\nradius = 1\nbogus = 2", "unknown keys"),
        ("name = 'x'\noffsets = [[0, 0]]\ncolour = 3\n[path]\nkind = 'circle'", "unknown key\\(s\\) \\['colour'\\]"),
        ("name = = 'x'", "not valid TOML"),
        ("name = 'x'\n[path]\nkind = 'circle'", "missing required key 'offsets'"),
    ],
)
def test_bad_toml_files(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_toml(path)


def test_missing_toml_file():
    with pytest.raises(ValueError, match="cannot be read"):
        load_toml("/nonexistent/x.toml")


def test_random_fields_are_seeded_and_split():
    a, b = random_field("medium", 7), random_field("medium", 7)
    assert a.obstacles == b.obstacles and np.array_equal(a.path.table, b.path.table)
    assert random_field("medium", 8).obstacles != a.obstacles
    assert random_field("hard", 7).n_robots == 4
    with pytest.raises(ValueError, match="seed must be an integer in \\[1000000, 1999999\\]"):
        random_field("medium", 5, "test")
    with pytest.raises(ValueError, match="seed must be an integer in \\[0, 999999\\]"):
        random_field("medium", 1_000_000, "train")
    assert SPLITS["train"][1] <= SPLITS["test"][0]
    assert get_scenario("random_easy_test_1000003").meta["seed"] == 1_000_003


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
def test_random_fields_start_clear_of_every_obstacle(level):
    sampler = random_field_sampler(level)
    sim = FormationSim(sampler, n_envs=40)
    rec = sim.reset(seed=0)
    assert not rec.in_collision.any()
    assert (rec.obstacle_clearance > 0.5).all()
    assert all(len(sc.obstacles) >= 1 for sc in sim.scenarios)


def test_polygon_formation():
    pts = np.array(polygon_formation(6, 0.8))
    np.testing.assert_allclose(np.hypot(*pts.T), 0.8)
    assert pts[0] == pytest.approx((0.8, 0.0))


def test_scenario_files_are_regular_small_files_and_errors_name_them(tmp_path):
    from vs_formation_env.scenarios import MAX_TOML_BYTES, load_toml

    with pytest.raises(ValueError, match="is not a regular file"):
        load_toml("/dev/null")
    with pytest.raises(ValueError, match="is not a regular file"):
        load_toml(tmp_path)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_TOML_BYTES + "\n")
    with pytest.raises(ValueError, match=f"scenario files may hold at most {MAX_TOML_BYTES}"):
        load_toml(big)
    bad = tmp_path / "bad.toml"
    bad.write_text('offsets = [[0, 0]]\ndt = 5\n[path]\nkind = "line"\nstart = [0, 0]\nend = [1, 0]\n')
    with pytest.raises(ValueError, match=r"scenario file '.*bad.toml': dt must be a finite number in \[1e-05, 1.0\]"):
        load_toml(bad)


def test_scenario_names_are_case_insensitive_file_names_are_not():
    from vs_formation_env.scenarios import get_scenario_source

    assert get_scenario("Paper_Set1").name == "paper_set1"
    assert get_scenario("RANDOM_easy_TEST_1000003").meta["seed"] == 1000003
    assert callable(get_scenario_source("Random_Medium_Train"))
    with pytest.raises(ValueError, match="cannot be read"):
        get_scenario("Missing_File.toml")


def test_the_variants_of_a_paper_set_have_names_of_their_own():
    """Results are keyed by name: set 2 under P1 and under P2 must be two rows of one run."""
    names = [get_scenario(n).name for n in ("paper_set2", "paper_set2_p1", "paper_set2_p2", "paper_set2_k10")]
    assert names == ["paper_set2", "paper_set2_p1", "paper_set2_p2", "paper_set2_k10"]
    assert get_scenario("paper_set2_p2").obstacles == get_scenario("paper_set2").obstacles


def test_field_mixture_draws_each_pool_by_its_weight_and_follows_new_weights():
    import pickle

    from vs_formation_env.scenarios import FieldMixture

    hard = [11, 22, 33]
    mix = FieldMixture([("easy", None), ("medium", hard)], [1.0, 3.0], dt=0.02)
    rng = np.random.default_rng(5)
    drawn = [mix(rng) for _ in range(400)]
    from_hard = [sc for sc in drawn if sc.meta["level"] == "medium"]
    assert abs(len(from_hard) / 400 - 0.75) < 0.07  # binomial sd 0.022
    assert {sc.meta["seed"] for sc in from_hard} == set(hard)
    assert all(sc.dt == 0.02 for sc in drawn)  # the overrides reach every field
    easy = [sc for sc in drawn if sc.meta["level"] == "easy"]
    assert len({sc.meta["seed"] for sc in easy}) == len(easy)  # the whole split: no repeats in ~100 draws
    last = drawn[-1]
    assert last.to_dict() == random_field(last.meta["level"], last.meta["seed"], "train", dt=0.02).to_dict()
    mix.weights = [0.0, 1.0]
    assert all(mix(rng).meta["level"] == "medium" for _ in range(50))
    huge = FieldMixture([("easy", None), ("medium", None)], [1e308, 1e308])  # no overflow: half each
    assert abs(sum(huge(rng).meta["level"] == "easy" for _ in range(200)) / 200 - 0.5) < 0.12
    again = pickle.loads(pickle.dumps(mix))
    assert (
        again.weights == (0.0, 1.0)
        and again(np.random.default_rng(1)).to_dict() == mix(np.random.default_rng(1)).to_dict()
    )
    sim = FormationSim(mix, n_envs=3)  # a simulator source like any other
    assert {sc.meta["seed"] for sc in sim.scenarios} <= set(hard)


@pytest.mark.parametrize(
    "pools, weights, message",
    [
        ([], [], "pools must be a non-empty list of \\(level, seeds\\) pairs"),
        (None, [1], "pools must be a non-empty list"),
        ([("medium",)], [1], "each pool must be a \\(level, seeds\\) pair"),
        ([("medium", 5)], [1], "the seeds of pool 'medium' must be a list of seeds or None"),
        ([("medium", None)], 1.0, "weights must be a list of 1 non-negative numbers"),
        ([("medium", None), ("hard", None)], [1, 1], "same number of robots"),
        ([("medium", [1_000_000])], [1], "seeds must be an integer in \\[0, 999999\\]"),
        ([("medium", [])], [1], "must not be empty"),
        ([("medium", None)], [0], "not all zero"),
        ([("medium", None)], [-1], "weights must be a finite number in \\[0.0, inf\\]"),
        ([("medium", None)], [1, 1], "weights must be 1 non-negative numbers"),
        ([("mediun", None)], [1], "level"),
    ],
)
def test_field_mixture_rejects_bad_pools_and_weights(pools, weights, message):
    from vs_formation_env.scenarios import FieldMixture

    with pytest.raises(ValueError, match=message):
        FieldMixture(pools, weights)
