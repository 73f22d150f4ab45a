"""The RLlib side of a ``train.rllib_ppo`` run: its RLModule, and the trained module as a batched policy.

:class:`FormationPPOModule` is the network ``train.rllib_ppo`` trains: separate actor and critic
MLPs (tanh, like SB3's ``MlpPolicy``) and a state-independent log standard deviation. In residual
mode the actor's last layer starts at zero, so the untrained policy's mean is exactly zero and
the first policy *is* C1.

:class:`RLlibPolicy` is the trained module behind the interface of ``train.policy.LearnedPolicy``
(``reset(sim, env_ids)``, ``act(sim)`` -> physical actions): it loads the module from a checkpoint
with ``RLModule.from_checkpoint`` (no Ray cluster is started or needed) and runs its deterministic
forward pass (the mean action) with torch, on the same observations and with the same decision
period and residual mapping as the training env. ``python -m train.evaluate --model RUN`` uses it.

Checkpoints hold pickles (RLlib's format): load only checkpoints you trust.
"""

from __future__ import annotations

import collections
import json
import os

import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.apis import ValueFunctionAPI
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.core.rl_module.torch import TorchRLModule
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from torch import nn

import vs_formation_env as vfe
from vs_formation_env.task import EnvOptions

from .policy import CONFIG_NAME, CheckpointError, LearnedPolicy, env_options
from .rllib_run import CHECKPOINTS, LAST_NAME, MODULE_ID, PROGRESS_NAME, RLLIB_MARKER, args_from_config


class FormationRLlibEnv(ParallelPettingZooEnv):
    """``vs_formation_env.parallel_env`` as RLlib's ``MultiAgentEnv``, seeded by us and without infos.

    RLlib seeds sub-env ``i`` of EnvRunner ``w`` with ``seed + w + i``, so runners with more
    than one env would share seeds (runner 1's second env is runner 2's first), and after a seeded
    first reset a random-field suite draws every later field from the env's own stream: those
    envs would see the same fields. This env ignores RLlib's seed and takes ``own_seed``, unique
    per (runner, env), on its first reset. PPO never reads the per-robot infos, so none are
    shipped (they cost about a fifth of the sampling rate).
    """

    def __init__(self, env, own_seed: int):
        super().__init__(env)
        self._own_seed: int | None = int(own_seed)

    def reset(self, *, seed=None, options=None):
        seed, self._own_seed = self._own_seed, None  # first reset: ours; later: the env's stream
        obs, _ = super().reset(seed=seed, options=options)
        return obs, {}

    def step(self, action_dict):
        obs, rewards, terminated, truncated, _ = super().step(action_dict)
        return obs, rewards, terminated, truncated, {}


#: envs made so far in this process, per EnvRunner index (RLlib's context has no sub-env index)
_MADE: collections.Counter = collections.Counter()


def env_seed(run_seed: int, runner: int, index: int) -> int:
    """The first-reset seed of env ``index`` of EnvRunner ``runner``: distinct for every pair."""
    return int(np.random.SeedSequence([run_seed, runner, index]).generate_state(1)[0])


def make_env(ctx) -> FormationRLlibEnv:
    """RLlib's env creator (``ctx``: the EnvContext of ``train.rllib_ppo``'s ``env_config``); runs in
    each EnvRunner process, so it also caps torch's threads there."""
    torch.set_num_threads(int(ctx["torch_threads"]))
    runner = int(getattr(ctx, "worker_index", 0))
    index = _MADE[runner]
    _MADE[runner] += 1
    env = vfe.parallel_env(ctx["scenario"], **ctx["scenario_overrides"], **ctx["env_options"])
    return FormationRLlibEnv(env, env_seed(int(ctx["seed"]), runner, index))


def _mlp(sizes: list[int], out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), nn.Tanh()]
    layers.append(nn.Linear(sizes[-1], out))
    return nn.Sequential(*layers)


class FormationPPOModule(TorchRLModule, ValueFunctionAPI):
    """Actor ``pi`` (observation -> mean action), critic ``vf`` and a free ``log_std``.

    ``model_config``: ``net_arch`` (hidden layer sizes, default [128, 128]), ``log_std_init``
    (default -2) and ``zero_mean`` (zero the actor's last layer: the untrained mean is exactly 0).
    The action distribution is RLlib's default for a Box, a diagonal Gaussian over
    ``ACTION_DIST_INPUTS = [mean, log_std]``; its deterministic form is the mean.
    """

    def setup(self):
        cfg = self.model_config or {}
        n_obs = int(np.prod(self.observation_space.shape))
        n_act = int(np.prod(self.action_space.shape))
        hidden = [int(n) for n in cfg.get("net_arch", [128, 128])]
        self.pi = _mlp([n_obs] + hidden, n_act)
        self.vf = _mlp([n_obs] + hidden, 1)
        self.log_std = nn.Parameter(torch.full((n_act,), float(cfg.get("log_std_init", -2.0))))
        if cfg.get("zero_mean", True):
            with torch.no_grad():
                self.pi[-1].weight.zero_()
                self.pi[-1].bias.zero_()

    def _forward(self, batch, **kwargs):
        mean = self.pi(batch[Columns.OBS])
        return {Columns.ACTION_DIST_INPUTS: torch.cat([mean, self.log_std.expand_as(mean)], dim=-1)}

    def compute_values(self, batch, embeddings=None):
        return self.vf(batch[Columns.OBS]).squeeze(-1)


class RLlibModel:
    """An RLModule behind SB3's ``predict(obs, deterministic)`` -> ``(actions, None)``, so that
    :class:`~train.policy.LearnedPolicy` and ``train.residual_ppo.evaluate_model`` drive it unchanged.

    ``deterministic=True`` is the module's deterministic action distribution (the Gaussian's mean);
    ``False`` samples it. ``num_timesteps`` is the agent-steps it was trained for.
    """

    def __init__(self, module: RLModule, num_timesteps: int = 0):
        self.module, self.num_timesteps = module, int(num_timesteps)
        module.eval()

    def predict(self, obs, deterministic: bool = True):
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.as_tensor(np.asarray(obs, dtype=np.float32))})
            dist = self.module.get_inference_action_dist_cls().from_logits(out[Columns.ACTION_DIST_INPUTS])
            action = (dist.to_deterministic() if deterministic else dist).sample()
        return action.numpy().astype(np.float64), None


class RLlibPolicy(LearnedPolicy):
    """A trained (or freshly built) :class:`FormationPPOModule` as a batched policy.

    :param module: an RLModule, or the path of a run folder or checkpoint of ``train.rllib_ppo``.
    :param options: the env options it was trained with (default: those in the run's config.json).
    """

    def __init__(self, module, options: EnvOptions | None = None, name: str = "model"):
        steps = 0
        if isinstance(module, (str, os.PathLike)):
            ckpt, run = find_checkpoint(os.fspath(module))
            if options is None:
                options = env_options(read_run_config(run))
            steps = read_progress(ckpt).get("agent_steps", 0)
            module = load_module(ckpt)
        if options is None:
            raise ValueError("options: the env options the module was trained with are needed")
        super().__init__(RLlibModel(module, steps), options, centralised=False, name=name)


def find_checkpoint(path: str) -> tuple[str, str]:
    """``(checkpoint folder, run folder)`` of a run folder (its newest checkpoint, from
    ``RUN/checkpoints/last.json``) or of one of its checkpoint folders; a CheckpointError otherwise."""
    path = os.path.abspath(path)
    if os.path.isfile(os.path.join(path, RLLIB_MARKER)):
        return path, os.path.dirname(os.path.dirname(path))
    last = os.path.join(path, CHECKPOINTS, LAST_NAME)
    if os.path.isfile(last):
        try:
            with open(last, encoding="utf-8") as fh:
                name = json.load(fh)["checkpoint"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{last!r} is damaged ({type(exc).__name__}: {exc})") from None
        ckpt = os.path.join(path, CHECKPOINTS, name)
        if not os.path.isfile(os.path.join(ckpt, RLLIB_MARKER)):
            raise CheckpointError(f"{last!r} names checkpoint {name!r}, which is missing or incomplete")
        return ckpt, path
    raise CheckpointError(
        f"{path!r} is neither a train.rllib_ppo run folder (with checkpoints/{LAST_NAME}) nor one of its checkpoints"
    )


def read_run_config(run: str) -> dict:
    """The ``config.json`` of a ``train.rllib_ppo`` run folder."""
    path = os.path.join(run, CONFIG_NAME)
    try:
        with open(path, encoding="utf-8") as fh:
            config = json.load(fh)
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"cannot read {path!r}: it records the task the policy was trained on ({exc})") from None
    if config.get("trainer") != "rllib":
        raise CheckpointError(f"{path!r} is not the config of a train.rllib_ppo run")
    return config


def read_progress(ckpt: str) -> dict:
    """Iteration and step counts saved with a checkpoint (empty for a checkpoint without them)."""
    path = os.path.join(ckpt, PROGRESS_NAME)
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def module_path(ckpt: str) -> str:
    """Where an algorithm checkpoint keeps the shared RLModule (RLlib's layout)."""
    return os.path.join(ckpt, "learner_group", "learner", "rl_module", MODULE_ID)


def load_module(ckpt: str) -> RLModule:
    """The shared RLModule of an algorithm checkpoint, on the CPU, without a Ray cluster."""
    path = module_path(ckpt)
    if not os.path.isdir(path):
        raise CheckpointError(f"checkpoint {ckpt!r} holds no RLModule {MODULE_ID!r} (looked in {path!r})")
    try:
        return RLModule.from_checkpoint(path)
    except Exception as exc:  # pickle, torch and key errors for damaged files
        raise CheckpointError(f"cannot load the RLModule in {path!r} ({type(exc).__name__}: {exc})") from None


def load_run(path: str):
    """``(model, train args, task)`` of a run folder or checkpoint, in the form
    ``train.residual_ppo.evaluate_model`` takes (``train.evaluate`` calls this)."""
    ckpt, run = find_checkpoint(path)
    config = read_run_config(run)
    args = args_from_config(config)
    task = (config["scenario_overrides"], env_options(config))
    return RLlibModel(load_module(ckpt), read_progress(ckpt).get("agent_steps", 0)), args, task
