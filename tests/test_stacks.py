"""The env from the RL stacks its users already use, unmodified: every snippet of
docs/stacks.md ("From your RL stack") runs here (the ones whose stack the dev extra installs), and
TorchRL's PettingZoo wrapper passes its own spec check on both PettingZoo forms."""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest

import vs_formation_env as vfe

ROOT = pathlib.Path(__file__).resolve().parents[1]


def readme_snippets() -> dict[str, str]:
    """``stack -> code`` of docs/stacks.md's ``<!-- stack: NAME -->`` python blocks."""
    text = (ROOT / "docs" / "stacks.md").read_text()
    return dict(re.findall(r"<!-- stack: (\w+) -->\n```python\n(.*?)```", text, re.S))


#: the snippets the dev extra can run; rllib's runs in the RLlib environment (tests_rllib/)
IN_DEV = ("sb3", "gymnasium_vector", "torchrl")


def test_the_stacks_page_has_a_snippet_per_stack():
    assert set(readme_snippets()) >= set(IN_DEV) | {"rllib"}


@pytest.mark.parametrize("stack", IN_DEV)
def test_readme_stack_snippet_runs(stack):
    code = readme_snippets()[stack]
    code = code.replace("num_envs=1024", "num_envs=8").replace("total_timesteps=20_000", "total_timesteps=256")
    namespace: dict = {}
    exec(compile(code, f"docs/stacks.md[{stack}]", "exec"), namespace)  # noqa: S102 - our own docs


@pytest.mark.parametrize("form", ["parallel", "aec"])
def test_torchrl_pettingzoo_wrapper_checks_specs_and_rolls_out(form):
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    make = vfe.parallel_env if form == "parallel" else vfe.env
    env = PettingZooWrapper(make("random_medium_train", max_steps=40), use_mask=form == "aec", seed=0)
    check_env_specs(env)
    agents = ["robot_0", "robot_1", "robot_2"]
    if form == "parallel":  # one group: parameter sharing over the robots
        assert env.group_map == {"robot": agents}
    else:  # the AEC form acts one agent at a time: a group each
        assert env.group_map == {a: [a] for a in agents}
    group, n = ("robot", 3) if form == "parallel" else ("robot_1", 1)
    td = env.rollout(50, break_when_any_done=False)  # through an end of episode and its reset
    assert np.isfinite(td[group, "observation"].numpy()).all()
    assert td[group, "info", "pose"].shape == (50, n, 3) and td[group, "info", "team_f_obj"].shape == (50, n)
    if form == "parallel":  # the wrapper's rewards are the env's own, robot for robot
        ref = vfe.parallel_env("random_medium_train", max_steps=40)
        ref.reset(seed=0)
        for k in range(3):
            _, r, *_ = ref.step({a: td["robot", "action"][k, i].numpy() for i, a in enumerate(agents)})
            np.testing.assert_allclose(td["next", "robot", "reward"][k, :, 0].numpy(), list(r.values()), rtol=1e-6)
