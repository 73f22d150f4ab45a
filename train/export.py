"""``python -m train.export --model PATH``: a trained model's actor as plain arrays (``vs_formation_env.mlp``).

Writes ``<stem>.policy.npz`` and ``<stem>.policy.json`` beside the model (``--out STEM`` elsewhere).
``train.evaluate`` then evaluates the policy with the compiled kernel of ``vs_formation_env.mlp``
instead of torch: in float64 with a fixed order of operations, so its figures are the same on any
x86-64 machine, and without loading a pickle. An SB3 PPO model (``model.zip``, a checkpoint, a run
folder) and an RLlib module (``train.rllib_ppo``'s ``FormationPPOModule``) export the same way.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from vs_formation_env.mlp import ACTIVATIONS, MlpPolicy

#: The suffix of an exported policy's files beside its model: ``<stem>.policy.npz``, ``.policy.json``.
POLICY_SUFFIX = ".policy"


def _torch_activation(module) -> str:
    name = type(module).__name__.lower()
    if name not in ACTIVATIONS:
        raise ValueError(f"cannot export an activation {type(module).__name__}: one of {sorted(ACTIVATIONS)}")
    return name


def from_sequential(layers, low: float = -1.0, high: float = 1.0) -> MlpPolicy:
    """An :class:`MlpPolicy` of torch modules in order: ``Linear`` layers with one kind of
    activation between them, a ``Linear`` last (``Flatten`` and ``Identity`` are skipped)."""
    weights, biases, kinds = [], [], set()
    for module in layers:
        name = type(module).__name__
        if name == "Linear":
            weights.append(module.weight.detach().cpu().double().numpy())
            bias = module.bias
            biases.append(np.zeros(module.out_features) if bias is None else bias.detach().cpu().double().numpy())
        elif name in ("Flatten", "Identity"):
            continue
        else:
            kinds.add(_torch_activation(module))
    if len(kinds) > 1:
        raise ValueError(f"cannot export a network with several activations {sorted(kinds)}")
    if not weights or type(list(layers)[-1]).__name__ != "Linear":
        raise ValueError("the network must end with a Linear layer (the mean action)")
    return MlpPolicy(tuple(weights), tuple(biases), kinds.pop() if kinds else "tanh", low, high)


def from_sb3(model) -> MlpPolicy:
    """The deterministic actor of an SB3 PPO ``MlpPolicy``: ``policy_net`` then ``action_net``, clipped
    to the action space (what ``model.predict(obs, deterministic=True)`` returns)."""
    policy = model.policy
    if getattr(policy, "squash_output", False):
        raise ValueError("cannot export a policy with squashed outputs (tanh on the mean)")
    extractor = type(policy.features_extractor).__name__
    if extractor != "FlattenExtractor":
        raise ValueError(f"cannot export a features extractor {extractor} (only the flat observation)")
    space = model.action_space
    low, high = float(np.min(space.low)), float(np.max(space.high))
    net = from_sequential([*policy.mlp_extractor.policy_net, policy.action_net], low, high)
    return dataclasses.replace(net, num_timesteps=int(model.num_timesteps))


def from_rllib(module) -> MlpPolicy:
    """The deterministic actor of ``train.rllib_policy.FormationPPOModule``: ``pi``, clipped to the
    action box [-1, 1] as RLlib clips actions to the space."""
    return from_sequential(list(module.pi), -1.0, 1.0)


def exported_beside(model_path: str) -> str | None:
    """The stem of the exported policy beside a model file (``<stem>.policy.json`` and ``.npz``), or None."""
    stem = os.path.splitext(model_path)[0] + POLICY_SUFFIX
    return stem if os.path.isfile(stem + ".json") and os.path.isfile(stem + ".npz") else None


def export_model(path: str, out: str | None = None) -> tuple[str, str]:
    """Export the model at ``path`` (as ``train.evaluate --model`` takes it) to ``out`` (a stem;
    default ``<model stem>.policy``); returns the two paths written."""
    from .policy import load_model

    model = load_model(path)
    policy = from_sb3(model)
    stem = out if out is not None else os.path.splitext(path)[0] + POLICY_SUFFIX
    return policy.save(stem)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", required=True, help="an SB3 model.zip (or checkpoint)")
    ap.add_argument("--out", default=None, help="the stem of the files to write (default: <model>.policy)")
    args = ap.parse_args(argv)
    from .policy import CheckpointError

    try:
        npz, meta = export_model(args.model, args.out)
    except (CheckpointError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {npz} and {meta}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
