"""A trained SB3 model as a batched policy, pluggable into ``baselines.evaluate`` like C1 and C2."""

from __future__ import annotations

import json
import os

import numpy as np

from vs_formation_env.task import EnvOptions, FormationCore

CONFIG_NAME = "config.json"


class CheckpointError(Exception):
    """A model or checkpoint file that is missing or cannot be read."""


def flag(name: str) -> str:
    """The command-line flag of an argument field: ``eval_freq`` -> ``--eval-freq``."""
    return "--" + name.replace("_", "-")


def refuse_changed_flags(args, saved: dict, resumable) -> None:
    """``--resume`` continues the same run: a ValueError listing every flag of the dataclass ``args``
    that differs from the run's saved ``config.json`` (``saved``), except those in ``resumable``."""
    import dataclasses

    diff = [
        f"{flag(k)} {saved[k]!r} -> {v!r}"
        for k, v in dataclasses.asdict(args).items()
        if k not in resumable and k in saved and saved[k] != v
    ]
    if diff:
        raise ValueError("--resume continues the same run, but flags differ from its config.json: " + "; ".join(diff))


def check_training_scenario(name) -> None:
    """Training never sees the seeds evaluation reports on: a ``random_<level>_test`` or ``_val``
    suite or field is refused (train on ``random_<level>_train``)."""
    from vs_formation_env.scenarios import parse_random_name

    parsed = parse_random_name(name.lower() if isinstance(name, str) else name)
    if parsed is not None and parsed.split != "train":
        raise ValueError(
            f"--scenario {name!r} is of the {parsed.split} split, which evaluation reports on; "
            f"train on random_{parsed.level}_train"
        )


def missing_extra(modules: tuple[str, ...], extra: str, what: str) -> str | None:
    """The one-line error for a CLI whose optional ``modules`` are not all installed, else None."""
    import importlib.util

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if not missing:
        return None
    first = "pip install torch==2.13.0 (the CPU build; see the README) && " if "torch" in missing else ""
    return f'{what} needs {", ".join(missing)}: {first}pip install -e ".[{extra}]"'


def load_model(path: str, env=None, **kwargs):
    """``PPO.load`` with a clear error for a missing or corrupt file.

    SB3 checkpoints are zip files holding pickled objects: load only files you trust.
    """
    from stable_baselines3 import PPO

    if not os.path.isfile(path):
        raise CheckpointError(f"model file {path!r} does not exist")
    try:
        return PPO.load(path, env=env, **kwargs)
    except Exception as exc:  # SB3 raises zipfile, pickle, torch and key errors for damaged files
        raise CheckpointError(
            f"model file {path!r} is corrupt or not an SB3 PPO model ({type(exc).__name__}: {exc})"
        ) from None


def read_config(model_path: str) -> dict:
    """The training config saved with a model: ``<name>.config.json`` beside ``<name>.zip`` (a shipped
    model), else ``config.json`` in its folder or the folder above (a training run's layout)."""
    folder = os.path.dirname(os.path.abspath(model_path))
    own = os.path.splitext(os.path.abspath(model_path))[0] + ".config.json"
    for path in [own] + [os.path.join(candidate, CONFIG_NAME) for candidate in (folder, os.path.dirname(folder))]:
        if os.path.isfile(path):
            try:
                with open(path, encoding="utf-8") as fh:
                    config = json.load(fh)
            except (OSError, ValueError) as exc:  # unreadable, cut short, not UTF-8, not JSON
                raise CheckpointError(f"the model's config {path!r} cannot be read as JSON ({exc})") from None
            if not isinstance(config, dict):
                raise CheckpointError(f"the model's config {path!r} holds no JSON object of the model's task")
            return config
    raise CheckpointError(f"no {CONFIG_NAME} beside {model_path!r}: it records the env options the model needs")


def env_options(config: dict) -> EnvOptions:
    """The full :class:`EnvOptions` a model was trained with, from its ``config.json``.

    Configs written before every option was saved hold only the action mode and
    residual scale; the other options then take their defaults (the values those
    runs trained with).
    """
    if "env_options" in config:
        return EnvOptions.from_dict(config["env_options"])
    return EnvOptions(action_mode=config["action_mode"], residual_scale=config["residual_scale"])


class LearnedPolicy:
    """``reset(sim)`` / ``act(sim)`` over a trained model (deterministic actions).

    It computes observations exactly as the training VecEnv does (one
    :class:`FormationCore` around the evaluation simulator) and maps the
    model's normalised actions to (v, w) the same way.
    """

    def __init__(self, model, options: EnvOptions, centralised: bool = False, name: str = "model"):
        self.model, self.options, self.centralised, self.name = model, options, centralised, name
        self.core: FormationCore | None = None
        self._held: np.ndarray | None = None

    def reset(self, sim, env_ids=None) -> None:
        if self.core is None or self.core.sim is not sim:
            self.core = FormationCore.around(sim, self.options)
        self.core.sync(env_ids)
        self._held = None

    def act(self, sim) -> np.ndarray:
        """The model's action, decided at every ``decision_period``-th control step of each env and
        held in between (a residual on C1's latest action), exactly as the training faces apply it."""
        core = self.core
        core.refresh()
        B, N = sim.n_envs, sim.n_robots
        due = core.decision_due()
        if self._held is None or self._held.shape != (B, N, 2):
            self._held = np.zeros((B, N, 2))
            due[:] = True
        if due.any():
            obs = core.observations()
            slots = obs.reshape(B, -1) if self.centralised else obs.reshape(B * N, -1)
            action, _ = self.model.predict(slots, deterministic=True)
            self._held[due] = np.asarray(action, dtype=np.float64).reshape(B, N, 2)[due]
        return core.to_physical(core.from_normalised(self._held))
