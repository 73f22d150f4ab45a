"""The `>>>` examples in the env docstrings (their specification) and the README's quick start run."""

import doctest
import importlib
import pathlib
import re

import pytest


@pytest.mark.parametrize("name", ["vs_formation_env.env", "vs_formation_env.gym_env"])
def test_docstring_examples(name):
    # by dotted path: the package's ``env`` attribute is the AEC factory, not the module
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_readme_quick_start_runs():
    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"## Quick start\n\n```python\n(.*?)```", text, re.S).group(1)
    block = block.replace("n_envs=1024", "n_envs=4")  # same code, a smaller batch
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert len(namespace["metrics"]) == 4
