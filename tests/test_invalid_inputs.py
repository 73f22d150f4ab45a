"""Walk docs/INVALID_INPUTS.md: every row raises its documented error and changes nothing."""

import json
import pathlib
import re
import shlex

import gymnasium
import numpy as np
import pytest

import vs_formation_env as vfe
from baselines.evaluate import main as evaluate_main
from vs_formation_env import paths
from vs_formation_env.gym_vector_env import FormationVectorEnv
from vs_formation_env.sb3_vec_env import FormationVecEnv
from vs_formation_env.scenarios import load_toml

TABLE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "INVALID_INPUTS.md"


def rows():
    out = []
    for line in TABLE.read_text().splitlines():
        # cells split at the unescaped pipes; an escaped pipe inside a cell is a literal one
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        if len(cells) == 4 and cells[0].isdigit():
            out.append((int(cells[0]), cells[1], cells[2].strip("`"), cells[3]))
    return out


ROWS = rows()
BASE = dict(name="t", path={"kind": "line", "start": [0, 0], "end": [1, 0]}, offsets=[[0.0, 0.0]])
GOOD_STEP = {"robot_0": np.array([0.2, 0.1]), "robot_1": np.array([0.2, 0.1]), "robot_2": np.array([0.2, 0.1])}


def test_the_catalogue_is_large_and_numbered():
    assert len(ROWS) >= 30
    assert [r[0] for r in ROWS] == list(range(1, len(ROWS) + 1))


def stepped_env(**kw):
    e = vfe.parallel_env("paper_set1", **kw)
    e.reset(seed=0)
    e.step(GOOD_STEP)
    return e


@pytest.mark.parametrize("number, surface, text, message", ROWS, ids=[f"{r[0]}-{r[1]}" for r in ROWS])
def test_row(number, surface, text, message, tmp_path, capsys, monkeypatch):
    if surface == "cli":
        out = tmp_path / "out"
        monkeypatch.chdir(tmp_path)
        assert evaluate_main(shlex.split(text) + ["--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1
        assert not out.exists() or not any(out.iterdir())
        return
    value = json.loads(text)
    if surface == "Scenario":
        base = vfe.Scenario(**BASE)
        with pytest.raises(ValueError) as exc:
            vfe.Scenario.from_dict({**BASE, **value})
        with pytest.raises(ValueError):
            base.replace(**value)
        assert base.to_dict() == vfe.Scenario(**BASE).to_dict()
    elif surface == "Obstacle":
        with pytest.raises(ValueError) as exc:
            vfe.Obstacle.from_value(value)
    elif surface == "path":
        with pytest.raises(ValueError) as exc:
            paths.make_path(value)
    elif surface == "toml":
        f = tmp_path / "bad.toml"
        f.write_text(value if isinstance(value, str) else "".join(text * times for text, times in value))
        with pytest.raises(ValueError) as exc:
            load_toml(f)
    elif surface == "scenario":
        with pytest.raises(ValueError) as exc:
            vfe.get_scenario(value)
    elif surface == "env":
        with pytest.raises(ValueError) as exc:
            vfe.parallel_env("paper_set1", **value)
    elif surface in ("env.reset", "env.step"):
        e, clean = stepped_env(), stepped_env()
        with pytest.raises(ValueError) as exc:
            if surface == "env.reset":
                e.reset(**value)
            else:
                e.step(value)  # as JSON gives it: lists, bools and strings kept
        a, b = e.step(GOOD_STEP), clean.step(GOOD_STEP)
        np.testing.assert_array_equal(a[0]["robot_0"], b[0]["robot_0"])
        assert a[1] == b[1]
    elif surface == "gym.step":
        g = gymnasium.make("vs_formation_env/Formation-v0")
        g.reset(seed=0)
        before = g.unwrapped.core.sim.pose.copy()
        with pytest.raises(ValueError) as exc:
            g.step(value)  # as JSON gives it: bools and strings kept
        np.testing.assert_array_equal(g.unwrapped.core.sim.pose, before)
    elif surface == "aec.step":
        e, clean = vfe.env("paper_set1"), vfe.env("paper_set1")
        for x in (e, clean):
            x.reset(seed=0)
        with pytest.raises(ValueError) as exc:
            e.step(value)
        assert e.agent_selection == clean.agent_selection == "robot_0"
        for x in (e, clean):  # a whole cycle: the refused action was not kept
            for _ in x.possible_agents:
                x.step(np.array([0.2, 0.1]))
        np.testing.assert_array_equal(e.observe("robot_0"), clean.observe("robot_0"))
        assert e.rewards == clean.rewards
    elif surface == "vecenv":
        with pytest.raises(ValueError) as exc:
            FormationVecEnv("paper_set1", n_envs=2, **value)
    elif surface == "vecenv.set_attr":
        v = FormationVecEnv("paper_set1", n_envs=2)
        v.reset()
        before = dict(vars(v))
        with pytest.raises(ValueError) as exc:
            v.set_attr(*value)
        assert vars(v).keys() == before.keys() and all(vars(v)[k] is x for k, x in before.items())
    elif surface == "vector.reset":
        envs, clean = FormationVectorEnv(2, "paper_set1"), FormationVectorEnv(2, "paper_set1")
        for x in (envs, clean):
            x.reset(seed=0)
            x.step(np.full((2, 6), 0.3))
        with pytest.raises(ValueError) as exc:
            envs.reset(**value)
        a, b = envs.step(np.full((2, 6), 0.3)), clean.step(np.full((2, 6), 0.3))
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    elif surface == "sim.step":
        sim = vfe.FormationSim(vfe.get_scenario("paper_set1"))
        rec = sim.reset(seed=0)
        with pytest.raises(ValueError) as exc:
            sim.step(np.array(value, dtype=float))
        assert sim.record is rec and sim.steps[0] == 0
    elif surface == "sim.reset":
        sim = vfe.FormationSim(vfe.get_scenario("paper_set1"), n_envs=2)
        sim.reset(seed=0)
        sim.step(np.zeros((2, 3, 2)))
        rec, pose = sim.record, sim.pose.copy()
        with pytest.raises(ValueError) as exc:
            sim.reset(**value)
        assert sim.record is rec and (sim.steps == 1).all() and (sim.pose == pose).all()
    else:
        pytest.fail(f"row {number}: unknown surface {surface!r}")
    assert message in str(exc.value), f"row {number}: {exc.value}"
