"""PPO training throughput (agent-steps/s): our VecEnv against SB3 + SuperSuit on mpe2 simple_spread (N = 3).

    python benchmarks/ppo_throughput.py [--slots 96] [--rollouts 4] [--repeats 2]

Both sides train the same SB3 PPO (same n_steps, batch size, epochs, network)
for ``--rollouts`` rollouts over ``--slots`` agent slots: ours with 32
formations of 3 robots in residual mode, theirs with 32 copies of
simple_spread's 3 agents through ``supersuit.pettingzoo_env_to_vec_env_v1`` and
``concat_vec_envs_v1``. Runs alternate (this machine's speed drifts); the
median rates and the median paired ratio are printed. Needs ``pip install -e ".[bench]"``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

PPO_KW = dict(
    n_steps=64,
    batch_size=1024,
    n_epochs=5,
    learning_rate=3e-4,
    verbose=0,
    device="cpu",
    policy_kwargs=dict(net_arch=[128, 128]),
)


def ours(slots: int):
    from stable_baselines3.common.vec_env import VecMonitor

    from vs_formation_env.sb3_vec_env import FormationVecEnv

    return VecMonitor(FormationVecEnv("random_medium_train", n_envs=slots // 3, action_mode="residual"))


def theirs(slots: int):
    import supersuit as ss
    from peers import simple_spread
    from stable_baselines3.common.vec_env import VecMonitor

    env = simple_spread().parallel_env(N=3, continuous_actions=True, max_cycles=100)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, slots // 3, num_cpus=0, base_class="stable_baselines3")
    return VecMonitor(venv)


def rate(make_venv, slots: int, rollouts: int) -> float:
    from stable_baselines3 import PPO

    venv = make_venv(slots)
    model = PPO("MlpPolicy", venv, **PPO_KW)  # no seed: SuperSuit's ConcatVecEnv has no seed() under SB3 2.x
    model.learn(PPO_KW["n_steps"] * slots)  # warm-up: compilation, first allocations
    t0 = time.perf_counter()
    model.learn(rollouts * PPO_KW["n_steps"] * slots, reset_num_timesteps=False)
    return rollouts * PPO_KW["n_steps"] * slots / (time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=96)
    ap.add_argument("--rollouts", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--torch-threads", type=int, default=1, help="torch threads on both sides (default 1, as training)")
    args = ap.parse_args(argv)
    import importlib.util

    import torch

    torch.set_num_threads(args.torch_threads)
    missing = [m for m in ("supersuit", "mpe2") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"vs_formation_env VecEnv + PPO: {rate(ours, args.slots, args.rollouts):.0f} agent-steps/s")
        print(f'{" and ".join(missing)} not installed: pip install -e ".[bench]" for the comparison')
        return
    mine, peer = [], []
    for _ in range(args.repeats):
        mine.append(rate(ours, args.slots, args.rollouts))
        peer.append(rate(theirs, args.slots, args.rollouts))
    ratios = np.array(mine) / np.array(peer)
    print(f"vs_formation_env VecEnv + PPO: {np.median(mine):.0f} agent-steps/s")
    print(f"SuperSuit + mpe2 simple_spread + PPO: {np.median(peer):.0f} agent-steps/s")
    print(f"ratio: {np.median(ratios):.2f}x (range {ratios.min():.2f}-{ratios.max():.2f}x)")


if __name__ == "__main__":
    main()
