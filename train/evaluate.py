"""``python -m train.evaluate --model PATH --out DIR``: a trained model beside C1 and C2, paired with C1.

The same metrics, tables, figures and paired comparison against C1 as
``baselines.evaluate --baseline c1`` (the learned policy is one more policy of
that harness, named ``model``), on the 100 documented test seeds of the level it
was trained on (``--seeds`` takes ``baselines.evaluate``'s syntax: the test
seeds 1000000-1000099, or validation seeds 2000000-2000099 for choosing a
checkpoint). The model's ``config.json`` (written by ``train.residual_ppo``), or
``<name>.config.json`` as for ``models/residual_medium.zip``, must sit beside it
or one folder up: it holds the task the model was trained on, which evaluation
rebuilds exactly. A ``train.rllib_ppo`` run folder, or one
of its checkpoint folders, is evaluated the same way (docs/rllib.md). SB3 models
are pickles inside zip files: load only files you trust.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

from baselines.evaluate import UsageError, check_out, parse_seeds
from baselines.pool import add_workers_flag, check_workers
from vs_formation_env.io import FolderError, folder_lock
from vs_formation_env.mlp import MlpPolicy
from vs_formation_env.scenarios import SPLITS, TEST_SEEDS, get_scenario, parse_random_name, random_field

from .export import exported_beside
from .policy import CheckpointError, env_options, load_model, missing_extra, read_config
from .residual_ppo import Args, evaluate_model


def split_of(seeds: list[int]) -> str:
    """``"test"`` or ``"val"``: the split that holds every seed, or a UsageError."""
    for name in ("test", "val"):
        lo, hi = SPLITS[name]
        if all(lo <= s < hi for s in seeds):
            return name
    raise UsageError(
        f"--seeds must all be test seeds [{SPLITS['test'][0]}, {SPLITS['test'][1]}) or all validation seeds "
        f"[{SPLITS['val'][0]}, {SPLITS['val'][1]})"
    )


def other_task(train_args: Args, task: tuple, scenario: str | None, n_robots: int | None) -> tuple:
    """``(train_args, task)`` for ``--scenario`` and ``--n-robots``: the scenario replaced, the team
    size added to the scenario overrides; a UsageError for a centralised model (its joint observation
    fixes N) or a team size its scenario cannot take."""
    if scenario is None and n_robots is None:
        return train_args, task
    if train_args.centralised and n_robots is not None:
        raise UsageError("--n-robots: a centralised model's joint observation is made for its own team size")
    if scenario is not None:
        suite = parse_random_name(scenario)
        if suite is not None and suite.seed is not None:
            raise UsageError(f"--scenario {scenario!r} is one field: name the suite, e.g. random_{suite.level}")
        train_args = dataclasses.replace(train_args, scenario=scenario)
    overrides, opts = task
    if n_robots is not None:
        overrides = {**overrides, "n_robots": n_robots}
    name = train_args.scenario
    suite = parse_random_name(name)
    try:  # built once here, so a bad name or team size is one line before anything runs
        if suite is not None:
            random_field(suite.level, SPLITS["test"][0], "test", **overrides)
        else:
            get_scenario(name, **overrides)
    except (KeyError, TypeError) as exc:
        raise UsageError(f"--scenario {name!r}: {exc}") from None
    return train_args, (overrides, opts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m train.evaluate",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--model",
        required=True,
        help="model.zip or a checkpoint, a train.residual_ppo run folder, or a train.rllib_ppo run",
    )
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument(
        "--seeds", default=f"{TEST_SEEDS[0]}-{TEST_SEEDS[-1]}", help="e.g. 1000000-1000099 or 2000000-2000019"
    )
    ap.add_argument(
        "--scenario",
        help="evaluate on another scenario than the one trained on: a random suite (random_hard) or a "
        "named one (paper_set3; one seed is one run there); the model's env options are kept "
        "(default: the training level's suite)",
    )
    ap.add_argument(
        "--n-robots",
        type=int,
        metavar="N",
        help="team size of the fields (random_field's n_robots, paper_set3's 2-4), for a policy per robot: "
        "e.g. 5 to test a team size the model was not trained on (default: the scenario's own)",
    )
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures and replay.html")
    ap.add_argument(
        "--torch",
        action="store_true",
        help="run the SB3 model with torch even where its exported policy (<model>.policy.npz, train.export) "
        "sits beside it; by default the exported policy runs in the compiled kernel (float64, the same on "
        "any x86-64 machine) and torch is not needed",
    )
    add_workers_flag(ap)
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    try:
        if os.path.isdir(args.model) and os.path.isfile(os.path.join(args.model, "model.zip")):
            args.model = os.path.join(args.model, "model.zip")  # a train.residual_ppo run folder
        rllib = os.path.isdir(args.model)  # a train.rllib_ppo run (train/rllib_policy.py)
        if not rllib and not os.path.isfile(args.model):
            raise CheckpointError(f"model file {args.model!r} does not exist")
        seeds = parse_seeds(args.seeds)
        split = split_of(seeds)
        check_out(args.out)
        if not args.no_figures and (problem := missing_extra(("matplotlib",), "plot", "figures")) is not None:
            raise UsageError(f"{problem} (or pass --no-figures)")
        exported = None if (rllib or args.torch) else exported_beside(args.model)
        needs = ("stable_baselines3", "torch")
        if not rllib and exported is None and (problem := missing_extra(needs, "train", "an SB3 model")):
            raise UsageError(problem)
        if rllib:
            try:
                from .rllib_policy import load_run
            except ImportError as exc:
                raise CheckpointError(f'{args.model!r} is an RLlib run: pip install -e ".[rllib]" ({exc})') from None
            model, train_args, task = load_run(args.model)
        else:
            config = read_config(args.model)
            model = MlpPolicy.load(exported) if exported is not None else load_model(args.model, device="cpu")
            train_args = Args(**{k: v for k, v in config.items() if k in Args.__dataclass_fields__})
            task = (config.get("scenario_overrides", {"dt": train_args.dt}), env_options(config))
        train_args, task = other_task(train_args, task, args.scenario, args.n_robots)
    except (CheckpointError, UsageError, ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        with folder_lock(args.out):  # one writer per output folder, as every CLI that writes one
            figures = not args.no_figures
            workers = check_workers(args.workers)
            evaluate_model(model, train_args, args.out, seeds, figures, task, split, quiet=args.quiet, workers=workers)
    except FolderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
