"""Determinism across processes, and files that survive a writer killed mid-write."""

import hashlib
import json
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


# ---- one lock per real output folder, leftovers, Ctrl-C ---------------------------------------
EVALUATE = ["--quiet", "--no-figures", "--policy", "zero"]  # one run of paper_set1: the cheapest evaluation


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_the_lock_is_the_real_folder_s_so_a_symlink_to_it_is_refused(tmp_path, capsys):
    from baselines import evaluate
    from vs_formation_env.io import FolderBusy, folder_lock

    real, link = tmp_path / "real", tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)  # dangling until the folder is made
    with folder_lock(link) as held:
        assert held == str(real)
        with pytest.raises(FolderBusy, match="another run is writing"):
            with folder_lock(real):
                pass
        assert evaluate.main(["--out", str(link), *EVALUATE]) == 2
        line = _one_line(capsys.readouterr().err)
        assert "another run is writing" in line and repr(str(real)) in line  # the folder it resolves to
    assert not real.exists() and link.is_symlink()  # nothing was written


def test_a_symlinked_out_stays_a_symlink_and_its_folder_is_replaced(tmp_path, capsys):
    from baselines import evaluate

    real, link = tmp_path / "real", tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    for _ in range(2):  # the second run replaces the folder the link points to, not the link
        assert evaluate.main(["--out", str(link), *EVALUATE]) == 0
        assert link.is_symlink() and os.readlink(link) == str(real)
        assert (real / "results.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".real.lock", "link", "real"]


def test_leftovers_of_a_killed_swap_are_recovered_at_the_next_start_and_said(tmp_path, capsys):
    from vs_formation_env.io import FolderBusy, folder_lock

    out = tmp_path / "out"
    old, new = tmp_path / ".out.old-abc123", tmp_path / ".out.new-def456"  # killed between the renames
    old.mkdir()
    (old / "results.json").write_text("{}")
    new.mkdir()
    with folder_lock(out):
        line = _one_line(capsys.readouterr().err)
        assert (out / "results.json").read_text() == "{}"  # the old set is back, whole
        assert line.startswith(f"note: restored {str(out)!r} from '.out.old-abc123'")
        assert "removed 1 leftover copy beside it (.out.new-def456)" in line
        # a leftover beside a folder that another writer holds is that writer's: left alone
        (tmp_path / ".out.new-live").mkdir()
        with pytest.raises(FolderBusy):
            with folder_lock(out):
                pass
        assert (tmp_path / ".out.new-live").is_dir()
    # killed after the new set was in: the folder stays, both copies beside it go
    (tmp_path / ".out.old-x").mkdir()
    with folder_lock(out):
        line = _one_line(capsys.readouterr().err)
    assert f"removed 2 leftover copies beside {str(out)!r} (.out.new-live, .out.old-x)" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]
    with folder_lock(out):  # nothing left: nothing said
        pass
    assert capsys.readouterr().err == ""


@pytest.fixture
def ctrl_c_raises():
    """SIGINT as a terminal's Ctrl-C reaches a program: Python's KeyboardInterrupt. A pytest-xdist
    worker may have inherited SIGINT ignored (its controller handles Ctrl-C), which would swallow
    the signal this test raises."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_in_evaluate_is_one_line_and_the_folder_is_old_or_whole(tmp_path, monkeypatch, capsys, ctrl_c_raises):
    from baselines import evaluate
    from vs_formation_env import io

    out = tmp_path / "out"
    assert evaluate.main(["--out", str(out), "--quiet", "--no-figures", "--policy", "c1"]) == 0
    before = _snapshot(out)

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    write_text = evaluate.write_text
    for where, fn in (("run_job", interrupt), ("write_text", interrupt)):  # while running; mid-write
        monkeypatch.setattr(evaluate, where, fn)
        assert evaluate.main(["--out", str(out), *EVALUATE]) == 130
        assert _one_line(capsys.readouterr().err) == f"interrupted; {out} left as it was"
        assert _snapshot(out) == before
        assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]  # no half-written copy
        monkeypatch.undo()
    # Ctrl-C between the two renames of the swap is held back until the new set is in
    replace = os.replace

    def replace_then_interrupt(src, dst):
        replace(src, dst)
        if os.path.basename(dst).startswith(".out.old-"):  # the old set is aside, the new one not yet in
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(io.os, "replace", replace_then_interrupt)
    monkeypatch.setattr(evaluate, "write_text", write_text)
    assert evaluate.main(["--out", str(out), *EVALUATE]) == 130
    assert _one_line(capsys.readouterr().err) == f"interrupted; {out} holds this run's results, whole"
    assert {r["policy"] for r in json.loads((out / "results.json").read_text())["runs"]} == {"zero"}
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]


@pytest.mark.parametrize("out", ["/proc/vfe_out", "/proc/vfe_no_such/out"])
def test_an_out_where_nothing_can_be_written_is_one_line(out, capsys):
    from baselines import evaluate

    assert evaluate.main(["--out", out, *EVALUATE]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith("error: cannot ") and repr(out) in line


# ---- a threading layer that does not survive fork ----------------------------------------------
def test_a_fork_unsafe_threading_layer_warns_once_where_processes_would_fork(monkeypatch):
    import numba

    from vs_formation_env import _jit

    monkeypatch.setattr(numba.config, "THREADING_LAYER", "omp")
    assert _jit.fork_unsafe_layer() == "NUMBA_THREADING_LAYER=omp"
    monkeypatch.setattr(_jit, "_forks", lambda: True)
    with pytest.warns(_jit.ForkUnsafeWarning, match="is not fork-safe") as seen:
        assert _jit.warn_if_fork_unsafe()
    assert len(seen) == 1 and "get_context('spawn')" in str(seen[0].message)
    monkeypatch.setattr(_jit, "_forks", lambda: False)  # spawn or forkserver: nothing to warn of
    assert not _jit.warn_if_fork_unsafe()
    for layer in ("workqueue", "tbb", "forksafe"):
        monkeypatch.setattr(numba.config, "THREADING_LAYER", layer)
        assert _jit.fork_unsafe_layer() is None


WARNINGS_AT_IMPORT = """
import sys, warnings
if sys.argv[1] != "fork":
    import multiprocessing
    multiprocessing.set_start_method(sys.argv[1])
with warnings.catch_warnings(record=True) as seen:
    warnings.simplefilter("always")
    import vs_formation_env._jit as jit
print(sum(issubclass(w.category, jit.ForkUnsafeWarning) for w in seen))
"""


@pytest.mark.parametrize("layer, method, warnings", [("omp", "fork", 1), ("omp", "spawn", 0), (None, "fork", 0)])
def test_the_package_warns_at_import_of_omp_where_processes_fork(layer, method, warnings):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    if layer is not None:
        env["NUMBA_THREADING_LAYER"] = layer
    done = subprocess.run(
        [sys.executable, "-c", WARNINGS_AT_IMPORT, method], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == [str(warnings)]
