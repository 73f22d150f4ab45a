"""Jobs in worker processes (baselines/pool.py): the same runs as one after another, bit for bit."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import vs_formation_env as vfe
from baselines import evaluate, pool
from baselines.jobs import Job
from train.policy import LearnedPolicy
from vs_formation_env.mlp import MlpPolicy
from vs_formation_env.options import EnvOptions

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEEDS = [1000000, 1000001]


def _a_policy_net(options: EnvOptions) -> MlpPolicy:
    """A small random network of the observation's size (its actions are a residual on C1's)."""
    rng = np.random.default_rng(0)
    size = options.layout.size
    return MlpPolicy((rng.normal(size=(8, size)) * 0.3, rng.normal(size=(2, 8))), (np.zeros(8), np.zeros(2)))


def _jobs() -> list[Job]:
    scs = [vfe.random_field("easy", s, "test") for s in SEEDS]
    options = EnvOptions()
    learned = functools.partial(LearnedPolicy, _a_policy_net(options), options, False)
    here = lambda: LearnedPolicy(_a_policy_net(options), options, False, "here")  # noqa: E731 - does not pickle
    jobs = [Job("easy", scs, SEEDS, name, "P2", scs[0].dt, record=(1,)) for name in ("c1", "c2", "c1_escape")]
    jobs.append(Job("easy", scs, SEEDS, "model", "P2", scs[0].dt, factory=learned, record=(0,)))
    jobs.append(Job("easy", scs, SEEDS, "here", "P2", scs[0].dt, factory=here, record=(0,)))
    return jobs


@pytest.fixture
def started(monkeypatch):
    """The workers run_jobs starts (each says which jobs it ran); jobs this small get workers too."""
    workers = []

    class Seen(pool._Worker):
        def __init__(self, *args):
            super().__init__(*args)
            workers.append(self)

    monkeypatch.setattr(pool, "_Worker", Seen)
    monkeypatch.setattr(pool, "MIN_RUNS", 0)
    return workers


@pytest.mark.slow
def test_workers_give_the_runs_and_trajectories_of_one_process_bit_for_bit(started):
    jobs = _jobs()
    record = [True, False, True, True, True]
    alone = pool.run_jobs(jobs, record, workers=1)
    assert started == []
    side_by_side = pool.run_jobs(jobs, record, workers=3, here=False)  # two workers; this process: job 4
    assert len(started) == 2
    assert sorted(n for w in started for n in w.ran) == [0, 1, 2, 3]  # the model's job (3) in a worker
    assert not pool._portable(jobs[4])
    for (runs_1, traj_1, sim_1), (runs_2, traj_2, sim_2) in zip(alone, side_by_side, strict=True):
        assert runs_1 == runs_2  # every metric and the trajectory hash of every run
        assert (traj_1 is None) == (traj_2 is None)
        if traj_1 is not None:
            assert traj_1.keys() == traj_2.keys()
            for key in traj_1:
                assert traj_1[key].tobytes() == traj_2[key].tobytes(), key
        assert sim_2.n_envs == sim_1.n_envs and sim_2.scenarios[1].name == sim_1.scenarios[1].name
    assert len({r[0][0]["metrics"]["trajectory_hash"] for r in alone}) == 4  # c1, c2, c1_escape, the net
    # the same net run here (a closure) and in a worker (a partial): the same runs
    assert [r["metrics"] for r in side_by_side[3][0]] == [r["metrics"] for r in side_by_side[4][0]]


class _Failing:
    def reset(self, sim):
        pass

    def act(self, sim):
        raise RuntimeError("this policy fails in its worker")


def failing_policy():
    """A ``module:callable`` policy whose act raises (for the test below)."""
    return _Failing()


@pytest.mark.slow
def test_an_error_in_a_worker_is_raised_here(started):
    scs = [vfe.random_field("easy", s, "test") for s in SEEDS]
    jobs = [Job("easy", scs, SEEDS, spec, "P2", scs[0].dt) for spec in ("zero", "tests.test_pool:failing_policy")]
    with pytest.raises(RuntimeError, match="fails in its worker"):
        pool.run_jobs(jobs, [False, False], workers=2, here=False)
    assert len(started) == 1 and started[0].process.poll() is not None  # and the worker is gone


def test_a_small_evaluation_runs_here(monkeypatch):
    """Fewer runs than MIN_RUNS in all: no worker starts (one would take longer to start than they run)."""
    monkeypatch.setattr(pool, "_Worker", lambda *args: pytest.fail("a worker started"))
    scs = [vfe.get_scenario("paper_set1", time_limit=0.05)]
    jobs = [Job("s1", scs, [0], name, "P2", scs[0].dt) for name in ("zero", "c1")]
    assert len(pool.run_jobs(jobs, [False, False], workers=2)) == 2


@pytest.mark.parametrize("value", [0, -1, 1.5, True, "2"])
def test_workers_must_be_a_positive_integer(value):
    with pytest.raises(ValueError, match=r"workers must be an integer >= 1"):
        pool.check_workers(value)


def test_workers_default_to_the_available_cores():
    assert pool.check_workers(None) == pool.available_cores() >= 1
    assert pool.check_workers(3) == 3


@pytest.mark.parametrize("tool", ["baselines.evaluate", "baselines.suite", "train.evaluate"])
def test_a_bad_workers_flag_is_one_line_naming_it(tool, tmp_path, capsys):
    import importlib

    main = importlib.import_module(tool).main
    with pytest.raises(SystemExit) as exit_:
        main(["--out", str(tmp_path / "out"), "--workers", "0"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.endswith("argument --workers: must be an integer >= 1, got '0'")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_and_says_the_folder_is_as_it_was(tmp_path):
    """SIGINT to an evaluation running jobs here and in a worker: one line, exit 130, no worker left."""
    out = tmp_path / "out"
    command = [sys.executable, "-m", "baselines.evaluate", "--scenario", "random_medium_test", "--seeds",
               "1000000-1000599", "--policy", "c1", "--policy", "c1_escape", "--no-figures", "--workers", "2",
               "--out", str(out)]  # fmt: skip
    child = subprocess.Popen(
        command,
        cwd=ROOT,
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # an xdist worker may ignore it
    )
    deadline, workers = time.monotonic() + 120, []
    while time.monotonic() < deadline and not workers and child.poll() is None:
        workers = [p for p in _children_of(child.pid) if "baselines.pool" in _command_line(p)]
        time.sleep(0.2)
    assert workers, "no worker process started"
    time.sleep(4.0)  # the worker warmed up and took its job (each job runs for tens of seconds)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130, err
    assert err.strip().splitlines()[-1] == f"interrupted; {out} left as it was"
    assert not out.exists()
    assert not [p for p in workers if _alive(p)], "a worker outlived the evaluation"


def _children_of(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    parent = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if parent == pid:
                found.append(int(entry))
    return found


def _command_line(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_the_evaluator_passes_workers_through(monkeypatch, tmp_path):
    """``--workers N`` reaches run_jobs, and the results file is the one of one process."""
    seen = []
    real = pool.run_jobs

    def spy(jobs, record, workers=1, bar=None, run=None):
        seen.append(workers)
        return real(jobs, record, 1, bar, run=run)

    monkeypatch.setattr(evaluate, "run_jobs", spy)
    args = ["--policy", "zero", "--policy", "c1", "--no-figures", "--quiet", "--workers", "3"]
    assert evaluate.main([*args, "--out", str(tmp_path / "a")]) == 0
    assert seen == [3]
    runs = json.loads((tmp_path / "a" / "results.json").read_text())["runs"]
    assert {r["policy"] for r in runs} == {"zero", "c1"}
