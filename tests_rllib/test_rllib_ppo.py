"""train.rllib_ppo and train.rllib_policy, for real: Ray, two env-runner processes, checkpoints, resume,
and evaluation through train.evaluate. Runs only in a venv with ``.[rllib]`` (``.ci/run`` makes one)."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import ray

import vs_formation_env as vfe
from train import residual_ppo, rllib_ppo
from train.rllib_policy import (
    FormationPPOModule,
    FormationRLlibEnv,
    RLlibPolicy,
    env_seed,
    find_checkpoint,
    load_module,
    make_env,
)
from vs_formation_env.task import EnvOptions

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: one tiny iteration on the easy level: 600 agent-steps = 200 env-steps of 3 robots, over 2 runners
SMALL = [
    "--scenario",
    "random_easy_train",
    "--train-batch-size",
    "600",
    "--minibatch-size",
    "300",
    "--num-epochs",
    "1",
    "--net-arch",
    "32",
    "32",
    "--checkpoint-freq",
    "1",
]


def cli(module: str, *args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


def read(path: str) -> dict:
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One training iteration with two env runners (separate processes): the run folder."""
    out = str(tmp_path_factory.mktemp("rllib") / "run")
    t0 = time.perf_counter()
    proc = cli("train.rllib_ppo", *SMALL, "--num-env-runners", "2", "--total-timesteps", "600", "--out", out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    print(f"one iteration, start to end: {time.perf_counter() - t0:.1f} s")
    return out, proc


def test_one_iteration_on_two_env_runners_writes_config_and_checkpoint(run):
    out, proc = run
    assert "iter 1: 600 agent-steps, 200 env-steps;" in proc.stdout
    assert "env-steps/s" in proc.stdout and "mean episode return" in proc.stdout
    config = read(os.path.join(out, "config.json"))
    assert config["trainer"] == "rllib" and config["module_id"] == "shared" and config["step_unit"] == "agent-steps"
    assert config["num_env_runners"] == 2 and config["scenario"] == "random_easy_train"
    assert EnvOptions.from_dict(config["env_options"]) == rllib_ppo.task_of(rllib_ppo.Args())[1]
    assert config["env_options"]["action_mode"] == "residual"
    last = read(os.path.join(out, "checkpoints", "last.json"))
    assert last == {"checkpoint": "iter_000001", "iteration": 1, "agent_steps": 600, "env_steps": 200}
    ckpt = os.path.join(out, "checkpoints", "iter_000001")
    assert os.path.isfile(os.path.join(ckpt, "rllib_checkpoint.json"))
    assert os.path.isdir(os.path.join(ckpt, "learner_group", "learner", "rl_module", "shared"))
    assert not [n for n in os.listdir(os.path.join(out, "checkpoints")) if n.startswith(".")]  # no leftovers
    summary = read(os.path.join(out, "train_summary.json"))
    pids = [r["pid"] for r in summary["env_runners"]]
    assert len(pids) == 2 and len(set(pids)) == 2 and os.getpid() not in pids  # two separate processes
    assert summary["agent_steps"] == 600 and summary["iterations"] == 1


def test_a_relative_out_holds_the_run(tmp_path):
    """RLlib saves checkpoints through pyarrow, which takes no relative path: a run with
    ``--out rel/run`` (as the README writes it) failed at its first checkpoint."""
    proc = subprocess.run(
        [sys.executable, "-m", "train.rllib_ppo", *SMALL, "--num-env-runners", "0", "--total-timesteps", "600"]
        + ["--out", os.path.join("rel", "run")],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": ROOT},
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = str(tmp_path / "rel" / "run")
    assert rllib_ppo.last_checkpoint(out) is not None
    assert read(os.path.join(out, "config.json"))["out"] == out


def test_resume_refuses_a_changed_flag_then_continues(run):
    out, _ = run
    last_path = os.path.join(out, "checkpoints", "last.json")
    before = read(last_path)
    refused = cli("train.rllib_ppo", "--out", out, "--resume", "--lr", "0.1", "--total-timesteps", "1200")
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [refused.stderr.strip()]  # one line
    assert "flags differ" in refused.stderr and "--lr 0.0003 -> 0.1" in refused.stderr
    assert read(last_path) == before
    # the saved flags are the defaults of a resumed run; the step budget and the runner count may change
    proc = cli("train.rllib_ppo", "--out", out, "--resume", "--total-timesteps", "1200", "--num-env-runners", "1")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"resumed from {os.path.join(out, 'checkpoints', 'iter_000001')} (600 agent-steps)" in proc.stdout
    assert "iter 2: 1200 agent-steps, 400 env-steps;" in proc.stdout
    after = read(last_path)
    assert after["checkpoint"] == "iter_000002" and after["agent_steps"] == 1200 > before["agent_steps"]
    config = read(os.path.join(out, "config.json"))
    assert config["train_batch_size"] == 600 and config["net_arch"] == [32, 32] and config["num_env_runners"] == 1


@pytest.mark.parametrize(
    "flags, names",
    [
        (["--num-env-runners", "-1"], "--num-env-runners"),
        (["--num-envs-per-runner", "0"], "--num-envs-per-runner"),
        (["--total-timesteps", "0"], "--total-timesteps"),
        (["--lr", "0"], "--lr"),
        (["--gamma", "1.5"], "--gamma"),
        (["--residual-scale", "nan"], "--residual-scale"),
        (["--decision-period", "0"], "--decision-period"),
        (["--train-batch-size", "100", "--minibatch-size", "200"], "--minibatch-size"),
        (["--checkpoint-freq", "0"], "--checkpoint-freq"),
        (["--net-arch", "0"], "--net-arch"),
        (["--address", "not an address"], "--address"),
        (["--scenario", "random_easy_test"], "--scenario"),
        (["--scenario", "no_such_scenario"], "--scenario"),
        (["--resume"], "--resume"),
        (["--resume", "--force"], "--resume"),
    ],
)
def test_bad_flags_give_one_clear_line_and_start_nothing(tmp_path, capsys, flags, names):
    out = tmp_path / "run"
    assert rllib_ppo.main([*flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1 and names in err, err
    assert not out.exists() and not ray.is_initialized()


def test_an_existing_run_is_refused_without_resume_or_force(run, capsys):
    out, _ = run
    assert rllib_ppo.main(["--out", out]) == 2
    assert "already holds a run; pass --resume" in capsys.readouterr().err
    assert not ray.is_initialized()


def test_the_default_task_is_train_residual_ppo_s():
    """Both trainers train the same task unless told otherwise (train.rllib_ppo takes the defaults)."""
    assert rllib_ppo.task_of(rllib_ppo.Args()) == residual_ppo.task_of(residual_ppo.Args())


def test_an_address_that_answers_but_is_no_cluster_gives_up_after_the_timeout(tmp_path):
    """A port that accepts TCP connections but speaks no Ray: ray.init alone waits there for ever."""
    old = tmp_path / "run" / "checkpoints"  # a run that --force would start afresh
    old.mkdir(parents=True)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(16)
        port = s.getsockname()[1]
        flags = ["--address", f"127.0.0.1:{port}", "--connect-timeout", "3", "--force", "--out", str(old.parent)]
        proc = cli("train.rllib_ppo", *SMALL, *flags, timeout=120)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines() == [
        f"error: --address 127.0.0.1:{port}: 127.0.0.1:{port} accepts connections but Ray did not connect within "
        "3 s (--connect-timeout); is a Ray cluster's head there (`ray start --head`)?"
    ]
    assert old.is_dir()  # --force deletes nothing before Ray runs


def test_a_second_resume_of_a_run_is_refused_while_the_first_runs(run, capsys):
    from vs_formation_env.io import folder_lock

    out, _ = run
    with folder_lock(out):  # the first
        assert rllib_ppo.main(["--out", out, "--resume", "--total-timesteps", "1200"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: another run is writing") and len(err.splitlines()) == 1
    assert not ray.is_initialized()


def test_a_mistyped_number_is_argparse_s_error():
    proc = cli("train.rllib_ppo", "--total-timesteps", "many", timeout=60)
    assert proc.returncode == 2 and "--total-timesteps: invalid int value: 'many'" in proc.stderr


def test_untrained_module_is_c1_exactly():
    """Zero-initialised actor: the adapter's mean action is 0, so the residual policy is C1, bit for bit."""
    env = vfe.parallel_env("paper_set1", action_mode="residual")
    spec_kw = dict(observation_space=env.observation_space("robot_0"), action_space=env.action_space("robot_0"))
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    module = RLModuleSpec(module_class=FormationPPOModule, model_config={"net_arch": [32, 32]}, **spec_kw).build()
    policy = RLlibPolicy(module, EnvOptions(action_mode="residual", residual_scale=0.3))
    sc = vfe.get_scenario("paper_set1")
    (m_model,), _ = vfe.rollout(vfe.FormationSim(sc), policy)
    (m_c1,), _ = vfe.rollout(vfe.FormationSim(sc), vfe.C1Policy())
    assert m_model == m_c1


def test_adapter_loads_the_checkpoint_without_a_cluster(run):
    out, _ = run
    ckpt, folder = find_checkpoint(out)
    assert folder == os.path.abspath(out) and os.path.basename(ckpt).startswith("iter_")
    assert find_checkpoint(ckpt) == (ckpt, folder)
    module = load_module(ckpt)
    assert isinstance(module, FormationPPOModule)
    policy = RLlibPolicy(out)  # options from the run's config.json
    assert policy.options.action_mode == "residual" and policy.model.num_timesteps > 0
    obs = np.zeros((6, module.observation_space.shape[0]), dtype=np.float32)
    action, _ = policy.model.predict(obs, deterministic=True)
    assert action.shape == (6, 2) and np.isfinite(action).all()
    np.testing.assert_array_equal(action, policy.model.predict(obs, deterministic=True)[0])  # the mean: no noise
    assert not ray.is_initialized()


def test_train_evaluate_evaluates_the_rllib_run(run, tmp_path):
    out, _ = run
    ev = tmp_path / "eval"
    proc = cli("train.evaluate", "--model", out, "--out", str(ev), "--seeds", "1000000-1000001", "--no-figures")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    summary = (ev / "summary.md").read_text()
    assert "| random_easy_test | model |" in summary and "Paired comparisons against c1" in summary
    results = read(str(ev / "results.json"))
    runs = {(r["policy"], r["seed"]) for r in results["runs"]}
    assert runs == {(p, s) for p in ("c1", "c2", "model") for s in (1000000, 1000001)}
    assert [c["policy"] for c in results["comparisons"]] == ["c2", "model"]
    assert results["config"]["model_steps"] == read(os.path.join(out, "checkpoints", "last.json"))["agent_steps"]
    assert results["config"]["train"]["num_env_runners"] in (1, 2) and results["config"]["split"] == "test"
    assert (ev / "results.csv").is_file()


def test_a_folder_that_is_no_rllib_run_is_a_clear_error(tmp_path):
    proc = cli("train.evaluate", "--model", str(tmp_path), "--out", str(tmp_path / "ev"), "--no-figures", timeout=60)
    assert proc.returncode == 2 and "neither a train.rllib_ppo run folder" in proc.stderr


def test_every_env_of_every_runner_gets_its_own_first_field():
    """RLlib would seed runner 1's second env like runner 2's first; ours follow (runner, index) instead."""
    assert len({env_seed(0, w, i) for w in (1, 2, 3) for i in range(4)}) == 12

    class Ctx(dict):
        worker_index = 12345  # an index no other test of this process uses

    options = EnvOptions(action_mode="residual").to_dict()
    ctx = Ctx(
        scenario="random_easy_train", scenario_overrides={"dt": 0.01}, env_options=options, seed=0, torch_threads=1
    )
    a, b = make_env(ctx), make_env(ctx)  # env 0 and env 1 of runner 12345
    assert isinstance(a, FormationRLlibEnv)
    oa, info = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert info == {} and not np.array_equal(oa["robot_0"], ob["robot_0"])
    twin = FormationRLlibEnv(vfe.parallel_env("random_easy_train", action_mode="residual"), env_seed(0, 12345, 0))
    np.testing.assert_array_equal(twin.reset(seed=999)[0]["robot_0"], oa["robot_0"])  # ours, not RLlib's seed
    obs, rewards, term, trunc, infos = a.step({r: np.zeros(2, dtype=np.float32) for r in a.possible_agents})
    assert infos == {} and set(rewards) == set(a.possible_agents) and term["__all__"] is False


def test_the_stacks_page_rllib_snippet_runs():
    """docs/stacks.md's RLlib snippet ("From your RL stack"; tests/test_stacks.py runs the others)."""
    with open(os.path.join(ROOT, "docs", "stacks.md"), encoding="utf-8") as fh:
        text = fh.read()
    code = dict(re.findall(r"<!-- stack: (\w+) -->\n```python\n(.*?)```", text, re.S))["rllib"]
    namespace: dict = {}
    exec(compile(code, "docs/stacks.md[rllib]", "exec"), namespace)  # noqa: S102 - our own docs
    assert set(namespace["rewards"]) == set(namespace["env"].possible_agents)
