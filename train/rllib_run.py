"""A ``train.rllib_ppo`` run as data: its flags (:class:`Args`) and the layout of its folder.

Both ``train.rllib_ppo`` (which writes runs) and ``train.rllib_policy`` (which reads them back)
import this module, and it imports neither: it needs no Ray.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .cli import task_field

#: The one RLModule every robot maps to (parameter sharing).
MODULE_ID = "shared"
#: ``<out>/checkpoints/`` holds one folder per checkpoint and, in LAST_NAME, the name of the newest.
CHECKPOINTS = "checkpoints"
LAST_NAME = "last.json"
#: Written into each checkpoint folder beside RLlib's files: its iteration and step counts.
PROGRESS_NAME = "vs_formation_progress.json"
#: RLlib's marker file of an algorithm checkpoint.
RLLIB_MARKER = "rllib_checkpoint.json"


@dataclass
class Args:
    """Training arguments of ``train.rllib_ppo`` (each is a ``--flag``)."""

    scenario: str = "random_medium_train"
    """Training scenario: a name, a TOML file, or random_<level>_train (a new field per episode)."""
    total_timesteps: int = 3_000_000
    """Agent-steps in total (one step of one robot; an env-step of N robots is N agent-steps)."""
    num_env_runners: int = 2
    """RLlib EnvRunner actors (one process and one CPU each); 0 samples in this process."""
    num_envs_per_runner: int = 1
    """Formations each env runner steps together (its module sees one batch of all their robots)."""
    address: str | None = None
    """Ray cluster to join: 'auto' (the cluster this machine joined with `ray start`), 'HOST:PORT'
    or 'ray://HOST:10001' (Ray Client); 'local' or none: start a local Ray on this machine's cores."""
    # the task flags: their defaults (the training recipe's or the env options'), ranges and help are train.cli's
    residual_scale: float = task_field("residual_scale")
    decision_period: int = task_field("decision_period")
    dt: float = task_field("dt")
    include_c1_action: bool = task_field("include_c1_action")
    shield_clearance: float = task_field("shield_clearance")
    lr: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.995
    """Discount factor (per decision)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_param: float = 0.2
    """PPO clip range."""
    entropy_coeff: float = 0.0
    """Entropy bonus."""
    train_batch_size: int = 6144
    """Agent-steps sampled per iteration (over all env runners)."""
    minibatch_size: int = 1024
    """Agent-steps per SGD minibatch."""
    num_epochs: int = 5
    """Passes over each batch."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian policy (small: start near C1)."""
    net_arch: list = field(default_factory=lambda: [128, 128])
    """Hidden layers of the actor and of the critic."""
    seed: int = 0
    """Seed of the envs (each env runner's env gets its own stream) and of torch."""
    checkpoint_freq: int = 10
    """Iterations between checkpoints (one is always written at the end)."""
    out: str = "runs/rllib_ppo"
    """Output folder."""
    resume: bool = False
    """Continue from the last checkpoint in --out (the task and PPO flags must match its config.json)."""
    force: bool = False
    """Start afresh in an --out that holds a run (its checkpoints are deleted)."""
    torch_threads: int = 1
    """Torch threads in this process and in each env runner (1: the nets are small and cores are shared)."""

    @property
    def action_mode(self) -> str:
        """Always residual, so no flag: the actor's last layer starts at zero, and the first policy is C1."""
        return "residual"

    @property
    def centralised(self) -> bool:
        """Always per-robot slots (what ``train.residual_ppo.evaluate_model`` asks)."""
        return False


def args_from_config(config: dict) -> Args:
    """The :class:`Args` of a saved ``config.json`` (keys it does not know are left out)."""
    return Args(**{k: v for k, v in config.items() if k in Args.__dataclass_fields__})
