"""Recorded trajectories: the refactor guard.

``compute()`` runs a fixed set of closed loops through every face (the batched
simulator with C1 and C2, serial and parallel kernels, the ParallelEnv with its
observations and rewards, the SB3 VecEnv in residual mode) and returns named
arrays. ``tests/test_golden.py`` compares them with ``tests/data/golden.npz``,
written by ``python -m tests.golden --write`` from the code as it was before a
change that must not change results.

The closed loop is chaotic after about 10 s, so a last-bit difference in any
kernel shows up as a large one here. On the toolchain that wrote the file the
comparison is exact; on another (numba, LLVM, numpy or libm versions differ,
recorded in the file) only the first, non-chaotic seconds are compared, to
1e-9.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

PATH = pathlib.Path(__file__).with_name("data") / "golden.npz"
#: steps of the short (non-chaotic) prefix compared on any toolchain
PREFIX = 300
#: every EVERY-th step is kept (a difference anywhere propagates to the later ones)
EVERY = 10


def toolchain() -> str:
    import numba

    return f"numba {numba.__version__}, numpy {np.__version__}, python {sys.version.split()[0]}"


def _closed_loop(sim, policy, steps, seed, out, key):
    rec = sim.reset(seed=seed)
    policy.reset(sim)
    rows = {"pose": [], "desired": [], "gamma": [], "xi": [], "f_obj": [], "s": [], "sdot": [], "action": []}
    for _ in range(steps):
        act = policy.act(sim)
        rec = sim.step(act)
        rows["pose"].append(rec.pose.copy())
        rows["desired"].append(rec.desired_pose.copy())
        rows["gamma"].append(rec.gamma.copy())
        rows["xi"].append(rec.formation_error.copy())
        rows["f_obj"].append(rec.f_obj.copy())
        rows["s"].append(rec.s.copy())
        rows["sdot"].append(rec.sdot.copy())
        rows["action"].append(act)
    for name, vals in rows.items():
        out[f"{key}/{name}"] = np.stack(vals)[::EVERY]


def hard70(out: dict) -> None:
    """The batch of 70 (recorded through the parallel kernels; under the default threading layer
    it now runs serially, and ``test_golden`` replays it both ways)."""
    import vs_formation_env as vfe

    noisy = vfe.random_field_sampler("hard", "train", init_pos_noise=0.05, init_heading_noise=0.1)
    _closed_loop(vfe.FormationSim(noisy, n_envs=70), vfe.C1Policy(), 400, 5, out, "hard70_c1")


def compute() -> dict[str, np.ndarray]:
    import vs_formation_env as vfe
    from vs_formation_env.sb3_vec_env import FormationVecEnv

    out: dict[str, np.ndarray] = {}
    _closed_loop(vfe.FormationSim(vfe.get_scenario("paper_set1")), vfe.C1Policy(), 2900, 0, out, "set1_c1")
    _closed_loop(vfe.FormationSim(vfe.get_scenario("paper_set1")), vfe.C2Policy(), 600, 0, out, "set1_c2")
    _closed_loop(vfe.FormationSim(vfe.get_scenario("paper_set2", k=10.0)), vfe.C1Policy(), 3300, 0, out, "set2_c1")
    medium = [vfe.random_field("medium", s, "test") for s in (1000000, 1000001, 1000002)]
    _closed_loop(vfe.FormationSim(medium), vfe.C1Policy(), 2000, 0, out, "medium3_c1")
    hard70(out)

    env = vfe.parallel_env("paper_set3_n4", include_c1_action=True, collision_model="body")
    obs, _ = env.reset(seed=0)
    c1 = vfe.scripted_policy("c1", env)
    o_rows, r_rows = [np.stack([obs[a] for a in env.possible_agents])], []
    for _ in range(PREFIX * 2):
        obs, rew, _, _, _ = env.step(c1.act(obs))
        o_rows.append(np.stack([obs[a] for a in env.possible_agents]))
        r_rows.append([rew[a] for a in env.possible_agents])
    out["parallel/obs"], out["parallel/reward"] = np.stack(o_rows)[::EVERY], np.array(r_rows)

    venv = FormationVecEnv("random_easy_train", n_envs=4, action_mode="residual", max_steps=250)
    venv.seed(7)
    o_rows, r_rows, d_rows = [venv.reset()], [], []
    rng = np.random.default_rng(42)
    for _ in range(PREFIX * 2):
        obs, rew, done, _ = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))
        o_rows.append(obs)
        r_rows.append(rew)
        d_rows.append(done)
    out["vec/obs"], out["vec/reward"], out["vec/done"] = np.stack(o_rows)[::EVERY], np.stack(r_rows), np.stack(d_rows)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"(re)write {PATH.name} from the current code")
    args = ap.parse_args(argv)
    if not args.write:
        ap.print_help()
        return 0
    data = compute()
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, __toolchain__=np.array(toolchain()), **data)
    print(f"wrote {PATH} ({PATH.stat().st_size / 1e6:.2f} MB, {len(data)} arrays; {toolchain()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
