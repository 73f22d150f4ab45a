"""The small CLIs (``python -m vs_formation_env``, ``train.curve``, training's scenario check):
a mistake is one line on stderr, exit code 2, before anything runs or is written."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys

import pytest

from train import curve, residual_ppo, rllib_ppo
from train.rllib_run import auto_address, check_address, parse_address, probe
from vs_formation_env import __main__ as one_episode

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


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


def test_a_named_law_of_set_2_with_another_law_is_one_line(tmp_path, capsys):
    from baselines import evaluate
    from vs_formation_env import get_scenario

    out = tmp_path / "out"
    assert evaluate.main(["--scenario", "paper_set2_p1", "--law", "P2", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "error: scenario 'paper_set2_p1' fixes path_law 'P1' (its name says so), got path_law 'P2'; "
        "for another law name paper_set2 (--scenario paper_set2 --law P2)"
    )
    assert not out.exists()
    assert get_scenario("paper_set2_p1", path_law="P1").path_law == "P1"  # the same law: as named
    assert get_scenario("paper_set2", path_law="P1").path_law == "P1"


# ---- train.rllib_ppo --address: every wait on a cluster bounded, checked without Ray -----------
@pytest.fixture
def listening():
    """A port where a socket listens (and never answers; room for the tests' connections in its queue)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(16)
        yield s.getsockname()[1]


@pytest.fixture
def closed():
    """A port where nothing listens: one the system just gave out and took back."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_closed_port_is_refused_at_once_and_a_listening_one_accepted(listening, closed):
    assert probe("127.0.0.1", closed, timeout=60) == "connection refused"  # not "no answer within 60 s"
    assert probe("127.0.0.1", listening, timeout=60) is None
    assert probe("no-such-host.invalid", 6379, timeout=60) == "cannot resolve host 'no-such-host.invalid'"
    assert check_address(f"127.0.0.1:{listening}", 60) == f"127.0.0.1:{listening}"
    assert check_address(f"ray://127.0.0.1:{listening}", 60) == f"ray://127.0.0.1:{listening}"
    assert check_address(None, 60) is None and check_address("local", 60) is None  # a local Ray: nothing to reach
    for form in (f"127.0.0.1:{closed}", f"ray://127.0.0.1:{closed}"):
        with pytest.raises(ValueError) as refused:
            check_address(form, 60)
        assert str(refused.value) == (
            f"--address {form}: connection refused: no Ray cluster answers there; start one with "
            "`ray start --head` (on its head machine), or leave --address out for a local Ray"
        )


@pytest.mark.parametrize(
    "text, message",
    [
        ("local:1", "--address 'local:1': 'local' takes no port; a cluster's address is HOST:PORT"),
        ("auto:6379", "--address 'auto:6379': 'auto' takes no port"),
        ("head:0", "--address 'head:0': the port must be in 1-65535, got 0"),
        ("head:70000", "--address 'head:70000': the port must be in 1-65535, got 70000"),
        ("http://head:6379", "--address must be 'auto', 'local', 'HOST:PORT' or 'ray://HOST:PORT'"),
    ],
)
def test_an_address_that_names_no_cluster_is_refused(text, message):
    with pytest.raises(ValueError, match="^" + re.escape(message)):
        parse_address(text)


def test_auto_finds_the_cluster_as_ray_does_or_says_what_to_run(tmp_path, listening, closed):
    env = {"RAY_TMPDIR": str(tmp_path)}
    record = tmp_path / "ray" / "ray_current_cluster"  # what `ray start` writes
    with pytest.raises(ValueError) as none:
        check_address("auto", 60, env)
    assert str(none.value) == (
        f"--address auto: no Ray cluster on this machine (no RAY_ADDRESS, no {record}); start one with "
        "`ray start --head` (on its head machine), or leave --address out for a local Ray"
    )
    record.parent.mkdir()
    record.write_text(f"127.0.0.1:{listening}\n")
    assert auto_address(env) == (f"127.0.0.1:{listening}", str(record))
    assert check_address("auto", 60, env) == f"127.0.0.1:{listening}"
    record.write_text(f"127.0.0.1:{closed}")  # a cluster that has stopped
    with pytest.raises(ValueError) as stopped:
        check_address("auto", 60, env)
    assert str(stopped.value).startswith(f"--address auto (127.0.0.1:{closed}, from {record}): connection refused")
    env["RAY_ADDRESS"] = f"ray://127.0.0.1:{listening}"  # RAY_ADDRESS comes first, as in Ray
    assert check_address("auto", 60, env) == f"ray://127.0.0.1:{listening}"


def test_rllib_with_an_address_where_nothing_listens_is_one_line_and_writes_nothing(tmp_path, closed, capsys):
    out = tmp_path / "run"
    assert rllib_ppo.main(["--address", f"127.0.0.1:{closed}", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: --address 127.0.0.1:{closed}: connection refused") and "ray start --head" in err
    assert len(err.splitlines()) == 1 and list(tmp_path.iterdir()) == []
    assert rllib_ppo.main(["--connect-timeout", "0", "--out", str(out)]) == 2
    assert "--connect-timeout must be a number in (0.0, 300.0], got 0.0" in capsys.readouterr().err


WAITS_FOR_EVER = """
import threading
from train.rllib_run import exit_after
exit_after(0.5, "error: gave up")
threading.Event().wait(600)
"""


def test_the_watchdog_of_a_connection_ends_the_process_with_one_line():
    done = subprocess.run([sys.executable, "-c", WAITS_FOR_EVER], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr == "error: gave up\n"


@pytest.mark.parametrize("scenario", ["random_medium_test", "random_hard_val", "random_easy_test_1000004"])
def test_training_refuses_the_evaluation_splits(scenario, tmp_path, capsys):
    assert residual_ppo.main(["--scenario", scenario, "--out", str(tmp_path / "run")]) == 2
    assert "split, which evaluation reports on" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("module", "args", "hint"),
    [
        ("baselines.evaluate", ["--dt", "0.005", "0.01"], "(--dt takes one comma-separated value: --dt 0.005,0.01)"),
        ("baselines.evaluate", ["--seeds", "0", "1"], "(--seeds takes one comma-separated value: --seeds 0,1)"),
        (
            "baselines.suite",
            ["--levels", "easy", "hard"],
            "(--levels takes one comma-separated value: --levels easy,hard)",
        ),
    ],
)
def test_a_list_flag_given_values_apart_says_it_takes_commas(module, args, hint, tmp_path, capsys):
    main = __import__(module, fromlist=["main"]).main
    with pytest.raises(SystemExit) as exit_:
        main([*args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "unrecognized arguments" in err and hint in err
    assert not (tmp_path / "out").exists()


def test_seeds_outside_the_split_name_its_range_and_the_others(tmp_path, capsys):
    from baselines import evaluate

    out = tmp_path / "out"
    assert evaluate.main(["--scenario", "random_medium_test", "--seeds", "0-9", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "error: --seeds 0 is not a seed of random_medium_test: its test split holds the seeds 1000000-1999999 "
        "(the documented 1000000-1000099); splits: random_medium_train 0-999999, random_medium_test "
        "1000000-1999999, random_medium_val 2000000-2999999"
    )
    assert not out.exists()
