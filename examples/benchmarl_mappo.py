"""A short BenchMARL MAPPO run on the formation env, through TorchRL's PettingZoo wrapper, unmodified.

    pip install torch==2.13.0 torchvision==0.28.0 && pip install -e . benchmarl
    python examples/benchmarl_mappo.py --frames 12000 --out runs/benchmarl

BenchMARL pins an older TorchRL (< 0.12) than the one the ``torchrl`` extra resolves, and needs
torchvision, so install it in its own virtual environment; pin torchvision to the release that
matches your torch (0.28.0 for torch 2.13.0), or pip replaces torch with a CUDA build.

The env is the PettingZoo ParallelEnv; TorchRL groups the robots into one group ``robot``, so
MAPPO shares one actor over them and its critic sees every robot's observation. The action is
the absolute ``(v, w)``; pass ``--residual`` to learn a correction to the paper's controller C1
instead. BenchMARL writes its csv logs and the experiment's json under ``--out``.
"""

from __future__ import annotations

import argparse
import pathlib

from benchmarl.algorithms import MappoConfig
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

import vs_formation_env as vfe


class FormationTaskClass(TaskClass):
    """The formation env as a BenchMARL task; ``config`` holds ``parallel_env``'s keywords."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        config = dict(self.config)
        return lambda: PettingZooWrapper(vfe.parallel_env(**config), seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env) -> bool:
        return False

    def max_steps(self, env) -> int:
        return self.config["max_steps"]

    def group_map(self, env):
        return env.group_map

    def _only(self, env, key):
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            for k in list(spec[group].keys()):
                if k != key:
                    del spec[group][k]
        return spec

    def observation_spec(self, env):
        return self._only(env, "observation")

    def info_spec(self, env):
        return self._only(env, "info")

    def state_spec(self, env):
        return None

    def action_mask_spec(self, env):
        return None

    def action_spec(self, env):
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "vs_formation"


class FormationTask(Task):
    FORMATION = None

    @staticmethod
    def associated_class():
        return FormationTaskClass


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--scenario", default="random_medium_train", help="a scenario name or random suite")
    ap.add_argument("--frames", type=int, default=12_000, help="agent-group frames to collect in total")
    ap.add_argument("--frames-per-batch", type=int, default=2_000, help="frames collected per training iteration")
    ap.add_argument("--max-steps", type=int, default=400, help="episode length cap, control steps")
    ap.add_argument("--residual", action="store_true", help="learn a residual on C1 instead of (v, w)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/benchmarl", help="folder for BenchMARL's logs")
    args = ap.parse_args(argv)
    if args.frames < args.frames_per_batch or args.frames_per_batch < 1:
        ap.error("--frames must be at least --frames-per-batch, which must be positive")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_kw = {"scenario": args.scenario, "max_steps": args.max_steps}
    if args.residual:
        env_kw["action_mode"] = "residual"
    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = args.frames
    config.on_policy_collected_frames_per_batch = args.frames_per_batch
    config.on_policy_n_envs_per_worker = 1
    config.on_policy_minibatch_size = min(400, args.frames_per_batch)
    config.on_policy_n_minibatch_iters = 4
    config.evaluation = False
    config.render = False
    config.loggers = ["csv"]
    config.save_folder = str(out)
    config.checkpoint_interval = 0
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    experiment = Experiment(
        task=FormationTask.FORMATION.get_task(config=env_kw),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=config,
    )
    experiment.run()
    print(
        f"BenchMARL MAPPO: {experiment.total_frames} frames in {experiment.n_iters_performed} iterations; logs in {out}"
    )


if __name__ == "__main__":
    main()
