"""Determinism across processes, and files that survive a writer killed mid-write."""

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import vs_formation_env as vfe

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def digest_here(seed: int) -> str:
    """A hash of a C1 rollout's observations and rewards (run here and in fresh processes)."""
    env = vfe.parallel_env("random_medium_train", init_pos_noise=0.05, init_heading_noise=0.1)
    obs, _ = env.reset(seed=seed)
    h = hashlib.sha256()
    pol = vfe.scripted_policy("c1", env)
    for _ in range(600):
        if not env.agents:
            break
        obs, rew, *_ = env.step(pol.act(obs))
        for a in sorted(obs):
            h.update(obs[a].tobytes())
            h.update(np.float64(rew[a]).tobytes())
    return h.hexdigest()


def test_same_seed_is_bit_identical_across_processes():
    run = [sys.executable, "-c", "from tests.test_reliability import digest_here; print(digest_here(17))"]
    a = subprocess.run(run, capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip()
    b = subprocess.run(run, capture_output=True, text=True, check=True, cwd=ROOT).stdout.strip()
    assert a == b == digest_here(17)
    assert digest_here(18) != a


WRITER = textwrap.dedent("""
    import sys
    from vs_formation_env.io import write_text
    path = sys.argv[1]
    big = "y" * (64 * 1024 * 1024)
    print("ready", flush=True)
    while True:
        write_text(path, big)
""")


def test_a_writer_killed_mid_write_leaves_the_old_file_whole(tmp_path):
    target = tmp_path / "results.json"
    old = "x" * 1000
    target.write_text(old)
    for delay in (0.05, 0.2, 0.5):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        content = target.read_text()
        assert content in (old, "y" * (64 * 1024 * 1024))  # never a truncated file
        old = content
        for leftover in tmp_path.glob(".results.json.*.tmp.json"):
            leftover.unlink()  # a killed writer may leave its temporary, never the target half-written


FORK_SCRIPT = """
import multiprocessing as mp
import numpy as np
import numba
import vs_formation_env as vfe

def child(_):
    sim = vfe.FormationSim(vfe.random_field_sampler("easy"), n_envs=70)
    sim.reset(seed=0)
    return float(sim.step(np.zeros((70, 3, 2))).pose.sum())

sim = vfe.FormationSim(vfe.random_field_sampler("easy"), n_envs=70)   # B >= 64: the parallel kernels
sim.reset(seed=0)
parent = float(sim.step(np.zeros((70, 3, 2))).pose.sum())
with mp.get_context("fork").Pool(1) as pool:
    (forked,) = pool.map_async(child, [0]).get(timeout=60)
print(numba.threading_layer(), forked == parent)
"""


def test_a_child_forked_after_parallel_kernels_still_runs_them():
    """The default threading layer survives fork (GNU OpenMP, numba's default without TBB, does not)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    env["VFE_PARALLEL_MIN_BATCH"] = "64"  # the default layer runs serially; this test needs the parallel kernels
    done = subprocess.run([sys.executable, "-c", FORK_SCRIPT], capture_output=True, text=True, timeout=240, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    layer, same = done.stdout.split()
    assert layer in ("workqueue", "tbb") and same == "True"


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_output_folder_is_old_or_whole_when_a_run_fails_at_any_file(tmp_path, monkeypatch, capsys):
    from baselines import evaluate

    out = tmp_path / "out"
    base = ["--out", str(out), "--quiet", "--no-figures", "--policy", "c1"]
    assert evaluate.main(base) == 0
    before = _snapshot(out)
    real = {"write_json": evaluate.write_json, "write_text": evaluate.write_text}
    for boundary in range(3):  # fail at the 1st, 2nd and 3rd file of the new set
        calls = []
        for name, fn in real.items():

            def failing(path, data, fn=fn, calls=calls, boundary=boundary):
                if len(calls) == boundary:
                    raise OSError("disk full (simulated)")
                calls.append(path)
                fn(path, data)

            monkeypatch.setattr(evaluate, name, failing)
        with pytest.raises(OSError, match="simulated"):
            evaluate.main(base + ["--policy", "zero"])
        assert _snapshot(out) == before, f"failure at file {boundary} changed the folder"
        assert not [p for p in tmp_path.iterdir() if ".new-" in p.name or ".old-" in p.name]
    for name, fn in real.items():
        monkeypatch.setattr(evaluate, name, fn)
    assert evaluate.main(base + ["--policy", "zero"]) == 0
    assert _snapshot(out) != before


def test_stale_figures_never_outlive_their_run(tmp_path):
    from baselines import evaluate

    out = tmp_path / "out"
    assert evaluate.main(["--out", str(out), "--quiet", "--policy", "c1"]) == 0
    assert any(p.suffix == ".png" for p in out.iterdir())
    assert evaluate.main(["--out", str(out), "--quiet", "--policy", "c1", "--no-figures"]) == 0
    assert not any(p.suffix == ".png" for p in out.iterdir())


def test_a_second_writer_is_refused_and_outputs_respect_the_umask(tmp_path, capsys):
    from baselines import evaluate
    from vs_formation_env.io import folder_lock

    out = tmp_path / "out"
    with folder_lock(out):
        assert evaluate.main(["--out", str(out), "--quiet", "--no-figures"]) == 2
    assert "another run is writing" in capsys.readouterr().err and not out.exists()
    old = os.umask(0o022)
    try:
        assert evaluate.main(["--out", str(out), "--quiet", "--no-figures"]) == 0
    finally:
        os.umask(old)
    assert {oct(p.stat().st_mode & 0o777) for p in out.iterdir()} == {"0o644"}
    assert oct(out.stat().st_mode & 0o777) == "0o755"


def test_a_run_killed_between_the_two_renames_leaves_the_old_folder_recoverable(tmp_path):
    from vs_formation_env.io import replaced_folder

    out = tmp_path / "out"
    aside = tmp_path / ".out.old-abc123"  # what a SIGKILL after the first rename leaves
    aside.mkdir()
    (aside / "results.json").write_text("{}")
    (tmp_path / ".out.new-def456").mkdir()  # and an unfinished new set
    with pytest.raises(RuntimeError):
        with replaced_folder(out):
            raise RuntimeError("the next run fails too")
    assert (out / "results.json").read_text() == "{}"  # the old set is back, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.slow
def test_sigkill_mid_run_leaves_the_old_folder(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "baselines.evaluate", "--out", str(out), "--quiet", "--no-figures"]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    assert subprocess.run(cmd + ["--policy", "c1"], cwd=root, timeout=300).returncode == 0
    before = _snapshot(out)
    long_run = cmd + ["--scenario", "random_hard_test", "--policy", "c1", "--policy", "c2", "--policy", "c1_escape"]
    proc = subprocess.Popen(long_run, cwd=root)  # 300 hard runs: far longer than the 3 s before the kill
    time.sleep(3)
    proc.kill()
    proc.wait(timeout=60)
    assert _snapshot(out) == before
    assert subprocess.run(cmd + ["--policy", "zero"], cwd=root, timeout=300).returncode == 0  # cleans up
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == ["out"]
