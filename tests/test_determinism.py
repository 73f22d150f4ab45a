"""The determinism contract (docs/architecture.md, "Determinism contract"): env i of a batch of B
goes the same way bit for bit as the same env alone, through the serial or the parallel kernels,
at any thread count; and each episode's record carries a hash of its trajectory."""

import csv
import hashlib
import json
import struct

import numba
import numpy as np
import pytest

import vs_formation_env as vfe
from baselines import evaluate
from vs_formation_env import _jit
from vs_formation_env.gym_vector_env import FormationVectorEnv
from vs_formation_env.metrics import TRAJECTORY_HASH, EpisodeMetrics, TrajectoryHash
from vs_formation_env.sb3_vec_env import FormationVecEnv
from vs_formation_env.task import EnvOptions, FormationCore

#: One field with every disturbance on (moving obstacles, actuation delay and noise, sensing noise
#: that C1 sees), and start noise so that each seed starts elsewhere.
TASK = dict(init_pos_noise=0.05, init_heading_noise=0.1)
SCENARIO = "random_dynamic_train_5"
OPTIONS = EnvOptions(action_mode="residual")
STEPS, SEED = 30, 11  # steps of each batch-invariance run; its reset seed
NAMES = ("pose", "action", "robot", "team", "reward", "obs", "terminated", "truncated")  # what run() records


@pytest.fixture(params=[1, 2], ids=["1 thread", "2 threads"])
def threads(request):
    before = numba.get_num_threads()
    numba.set_num_threads(request.param)
    yield request.param
    numba.set_num_threads(before)


@pytest.fixture(params=[_jit.NEVER, 1], ids=["serial kernels", "parallel kernels"])
def variant(request, monkeypatch):
    monkeypatch.setattr(_jit, "PARALLEL_MIN_BATCH", request.param)  # 1: every batch runs the parallel twins
    return request.param


def run(core: FormationCore, actions: np.ndarray, seed: int) -> tuple[list, list]:
    """``core`` reset with ``seed`` and stepped under the residual ``actions`` ``(steps, B, N, 2)``
    (``act_observe``, the faces' step): each step's arrays, and each env's run record
    (``EpisodeMetrics.summary``: the metrics and the trajectory hash)."""
    rec = core.reset(seed=seed)
    metrics = EpisodeMetrics(core.sim.n_envs, core.sim.n_robots)
    metrics.reset(record=rec)
    out = []
    for action in actions:
        rec, rewards, terminated, truncated, obs = core.act_observe(action, metrics)
        out.append((rec.pose.copy(), rec.action.copy(), rec.robot.copy(), rec.team.copy(), rewards, obs))
        out[-1] += (terminated.copy(), truncated.copy())
    return out, [metrics.summary(b) for b in range(core.sim.n_envs)]


@pytest.mark.parametrize("B", [1, 7, pytest.param(4096, marks=pytest.mark.slow)])
def test_env_i_of_a_batch_is_env_i_alone_bit_for_bit(B, variant, threads):
    sc = vfe.get_scenario(SCENARIO, **TASK)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (STEPS, B, sc.n_robots, 2))
    together, records = run(FormationCore(sc, B, OPTIONS), actions, SEED)
    picked = sorted({0, 1 % B, B // 2, B - 2 if B > 1 else 0, B - 1}) if B > 7 else range(B)
    hashes = set()
    for b in picked:
        alone, (record,) = run(FormationCore(sc, 1, OPTIONS), actions[:, b : b + 1], SEED + b)  # env b: seed + b
        for k, (step, single) in enumerate(zip(together, alone, strict=True)):
            for name, x, y in zip(NAMES, step, single, strict=True):
                np.testing.assert_array_equal(x[b], y[0], err_msg=f"env {b}, step {k}: {name}")
        assert records[b] == record  # the run's metrics and its trajectory hash
        hashes.add(record[TRAJECTORY_HASH])
    assert len(hashes) == len(picked)  # the envs went different ways, and their hashes say so


def _python_hash(states: list) -> str:
    """:class:`TrajectoryHash` as its docstring says, in plain Python: per state, per robot x, y,
    theta, v, w, then s, as float64 bits folded into two lanes; BLAKE2b-128 of the lanes and the count."""
    mask = (1 << 64) - 1

    def fold(h, word, mul, rot):
        x = ((h ^ word) * mul) & mask
        return ((x << rot) | (x >> (64 - rot))) & mask

    h1, h2 = 0x243F6A8885A308D3, 0x13198A2E03707344
    for pose, action, s in states:
        numbers = [v for i in range(len(pose)) for v in (*pose[i], *action[i])] + [s]
        for v in numbers:
            word = struct.unpack("<Q", struct.pack("<d", v))[0]
            h1, h2 = fold(h1, word, 0x9E3779B97F4A7C15, 31), fold(h2, word, 0xC2B2AE3D27D4EB4F, 27)
    data = struct.pack("<QQq", h1, h2, len(states))
    return hashlib.blake2b(data, digest_size=16).hexdigest()


def _episode(tweak=None) -> tuple[str, list]:
    """A 12-step episode of paper_set1 under (0.3, 0.1) for every robot (within the limits, so the
    applied action is the action); ``tweak`` moves robot 1's v of step 5 by one ulp."""
    env = vfe.parallel_env("paper_set1")
    env.reset(seed=0)
    rec = env.core.sim.record
    hashes = TrajectoryHash(1)
    hashes.update(rec)
    states = [(rec.pose[0].tolist(), rec.action[0].tolist(), float(rec.s[0]))]
    for k in range(12):
        a = np.tile([0.3, 0.1], (3, 1))
        if tweak is not None and k == 5:
            a[1, 0] = np.nextafter(0.3, tweak)
        rec, *_ = env.step_array(a)
        hashes.update(rec)
        states.append((rec.pose[0].tolist(), rec.action[0].tolist(), float(rec.s[0])))
    return hashes.hexdigest(0), states


def test_the_trajectory_hash_is_the_documented_fold_and_sees_one_ulp():
    digest, states = _episode()
    assert digest == _python_hash(states) and len(digest) == 32
    assert _episode()[0] == digest  # two identical runs
    up, down = _episode(np.inf)[0], _episode(-np.inf)[0]
    assert len({digest, up, down}) == 3  # one ulp of one action, either way


def test_the_batched_faces_report_the_hash_at_an_episode_end():
    """The Gymnasium VectorEnv (an object array, None where a sub-env did not end) and the SB3 VecEnv
    (a string in the ended env's dict) give the hash of the episode, which is the hash of the same
    task run on a core by hand (a zero residual is C1)."""
    kw = dict(action_mode="residual", max_steps=15, **TASK)
    gym_env = FormationVectorEnv(num_envs=2, scenario="paper_set1", **kw)
    gym_env.reset(seed=4)
    sb3 = FormationVecEnv("paper_set1", n_envs=2, centralised=True, **kw)
    sb3.seed(4)
    sb3.reset()
    zero = np.zeros((2, 6))
    for k in range(14):
        _, _, _, _, info = gym_env.step(zero)
        _, _, dones, _ = sb3.step(zero)
        assert "formation" not in info and not dones.any()
        if k == 4:  # sub-env 1 of the VectorEnv starts again: at step 15 only sub-env 0 ends
            gym_env.reset(options={"reset_mask": np.array([False, True])})
    _, _, _, truncated, info = gym_env.step(zero)
    _, _, dones, infos = sb3.step(zero)
    assert truncated.tolist() == [True, False] and dones.all()
    core = FormationCore(vfe.get_scenario("paper_set1", **TASK), 2, EnvOptions(action_mode="residual", max_steps=15))
    _, records = run(core, np.zeros((15, 2, 3, 2)), 4)
    hashes = info["formation"][TRAJECTORY_HASH]
    assert hashes.dtype == object and hashes[1] is None
    assert hashes[0] == infos[0]["formation"][TRAJECTORY_HASH] == records[0][TRAJECTORY_HASH]
    assert infos[1]["formation"][TRAJECTORY_HASH] == records[1][TRAJECTORY_HASH] != records[0][TRAJECTORY_HASH]


def test_results_json_and_csv_carry_each_runs_hash_and_two_runs_agree(tmp_path, capsys):
    args = ["--scenario", "paper_set1", "--set", "time_limit=1", "--policy", "c1", "--seeds", "0,1"]
    args += ["--perturb", "0.01", "--figures", "none", "--quiet"]
    runs = []
    for name in ("a", "b"):
        assert evaluate.main([*args, "--out", str(tmp_path / name)]) == 0
        data = json.loads((tmp_path / name / "results.json").read_text())
        assert data["version"] == evaluate.SCHEMA_VERSION == 4
        runs.append([r["metrics"][TRAJECTORY_HASH] for r in data["runs"]])
        with open(tmp_path / name / "results.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert [r[TRAJECTORY_HASH] for r in rows] == runs[-1]
    capsys.readouterr()
    assert runs[0] == runs[1] and runs[0][0] != runs[0][1]  # the same runs agree; the seeds differ
    sim = vfe.FormationSim(vfe.get_scenario("paper_set1", time_limit=1, init_pos_noise=0.01, init_heading_noise=0.01))
    (metrics,), _ = vfe.rollout(sim, vfe.C1Policy(), seed=0)  # the evaluator's seed 0, on its own
    assert metrics[TRAJECTORY_HASH] == runs[0][0]
