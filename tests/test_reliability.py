"""Determinism across processes, and files that survive a writer killed mid-write."""

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np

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
