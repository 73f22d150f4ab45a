"""The small CLIs (``python -m vs_formation_env``, ``train.curve``, training's scenario check):
a mistake is one line on stderr, exit code 2, before anything runs or is written."""

from __future__ import annotations

import pytest

from train import curve, residual_ppo
from vs_formation_env import __main__ as one_episode


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seed", "-1"], "--seed must be a non-negative integer"),
        (["--gif", "/nonexistent_folder_xyz/x.gif"], "does not exist or is not writable"),
        (["--gif", "x.png"], "--gif must end in .gif or .mp4"),
        (["--every", "5"], "give --gif PATH too"),
        (["--scenario", "paper_set9"], "unknown scenario 'paper_set9'"),
    ],
)
def test_one_episode_cli_mistakes(args, message, capsys):
    assert one_episode.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_curve_cli_mistakes(tmp_path, capsys):
    assert curve.main([str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert curve.main([str(tmp_path), "--out", str(tmp_path / "no" / "c.png")]) == 2
    assert "its folder does not exist" in capsys.readouterr().err
    assert curve.main([str(tmp_path)]) == 2
    assert "--eval-freq" in capsys.readouterr().err


@pytest.mark.parametrize("scenario", ["random_medium_test", "random_hard_val", "random_easy_test_1000004"])
def test_training_refuses_the_evaluation_splits(scenario, tmp_path, capsys):
    assert residual_ppo.main(["--scenario", scenario, "--out", str(tmp_path / "run")]) == 2
    assert "split, which evaluation reports on" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
