"""What the command lines of both trainers (``train.residual_ppo``, ``train.rllib_ppo``) share: the
task flags and the training recipe, the task a run trains on (:func:`task_of`), the parser built
from an ``Args`` dataclass, the range checks, ``--resume``'s flags, and SIGTERM.

A task flag is an env option (:class:`~vs_formation_env.options.EnvOptions`) or a scenario field
that training sets for every field (:data:`SCENARIO_FLAGS`). Its range and help text are its
declaration there, and so is its default, unless the training recipe (:data:`RECIPE`) sets
another on purpose. A trainer's ``Args`` lists the task flags it has, each as
``name: type = task_field("name")``, and declares nothing else about them.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import math
import os
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from vs_formation_env.config import SCENARIO_RANGES, Scenario, check_number
from vs_formation_env.options import OPTION_NAMES, EnvOptions, check_option, declaration, option_default, option_help

from .policy import CONFIG_NAME, flag

#: Scenario fields a trainer sets for every training field (the scenario overrides of its task), with
#: their help; their defaults are the :class:`~vs_formation_env.config.Scenario` field's, their ranges
#: :data:`~vs_formation_env.config.SCENARIO_RANGES`.
SCENARIO_FLAGS = {"dt": "Control period, s, of every training field."}

#: The type of a task flag's values, by the kind of its declaration.
_TYPES = {"number": float, "integer": int, "switch": bool, "choice": str}


def check_task_value(name: str, value: Any, label: str | None = None) -> Any:
    """``value`` checked against the declaration of task flag ``name``: a ValueError naming ``label``
    (default ``name``) and what is allowed."""
    if name in SCENARIO_FLAGS:
        low, high, low_open = SCENARIO_RANGES[name]
        return check_number(label or name, value, low=low, high=high, low_open=low_open)
    _type(name)
    return check_option(name, value, label)


def _type(name: str) -> type:
    """The type of task flag ``name``'s values, by the kind of its declaration."""
    if name in SCENARIO_FLAGS:
        return float
    kind = declaration(name).metadata["kind"] if name in OPTION_NAMES else None
    if kind not in _TYPES:
        raise ValueError(f"{name!r} is no task flag: a number, integer, switch or choice env option, or dt")
    return _TYPES[kind]


def declared_default(name: str) -> Any:
    """The default of task flag ``name`` in its declaration (the env option's, or the scenario field's)."""
    if name in SCENARIO_FLAGS:
        return Scenario.__dataclass_fields__[name].default
    return option_default(name)


@dataclass(frozen=True)
class Recipe:
    """A named training recipe: the task values the trainers' flags default to where they differ, on
    purpose, from the declarations' defaults, each with why (the flag's help says it)."""

    name: str
    #: task flag -> (value, why it is the recipe's)
    settings: Mapping[str, tuple[Any, str]]

    def __post_init__(self):
        object.__setattr__(self, "settings", types.MappingProxyType(dict(self.settings)))
        for name, (value, _) in self.settings.items():
            check_task_value(name, value, f"recipe {self.name!r}: {name}")
            if value == declared_default(name):
                raise ValueError(f"recipe {self.name!r}: {name} = {value!r} is the declared default already")

    def default(self, name: str) -> Any:
        """The default of task flag ``name``: the recipe's value, else the declaration's."""
        return self.settings[name][0] if name in self.settings else declared_default(name)

    def values(self) -> dict[str, Any]:
        """Every value the recipe sets."""
        return {name: value for name, (value, _) in self.settings.items()}


#: The documented training recipe (docs/training_results.md, "The documented result"): what
#: ``python -m train.residual_ppo`` and ``python -m train.rllib_ppo`` train on without task flags.
RECIPE = Recipe(
    "documented",
    {
        "action_mode": ("residual", "training starts from C1 exactly and learns a correction"),
        "residual_scale": (
            2.0,
            "the policy can override C1 entirely (C1's action is within the limits, so C1 plus twice the "
            "limits reaches any action)",
        ),
        "include_c1_action": (True, "each robot sees the C1 action that a full-authority residual corrects"),
        "decision_period": (
            10,
            "a decision every 0.1 s at dt 0.01, so that a discount of 0.995 per decision is a 20 s horizon "
            "(a detour round an obstacle pays off over tens of seconds)",
        ),
        "shield_clearance": (0.05, "a 5 cm shield, in training and (saved with the model) in evaluation"),
    },
)


def task_help(name: str, recipe: Recipe = RECIPE) -> str:
    """The help text of task flag ``name``: its declaration's, and why the recipe's default if it sets one."""
    text = SCENARIO_FLAGS[name] if name in SCENARIO_FLAGS else option_help(name)
    if name in recipe.settings:
        value, why = recipe.settings[name]
        text += f" Training recipe {value!r}: {why}."
    return text


def task_field(name: str) -> Any:
    """The field of a trainer's ``Args`` for task flag ``name``: the recipe's default or the declaration's,
    and :func:`task_help` (the field takes no docstring of its own)."""
    _type(name)  # an unknown name fails here, as the trainer is imported
    return dataclasses.field(default=RECIPE.default(name), metadata={"task": name, "help": task_help(name)})


def task_flag_names(args) -> list[str]:
    """The task flags of the ``Args`` dataclass (or instance) ``args``, in their order."""
    return [f.name for f in dataclasses.fields(args) if "task" in f.metadata]


def task_of(a) -> tuple[dict, EnvOptions]:
    """``(scenario overrides, env options)``: the task a run of either trainer trains on, built in this
    one place from ``a``'s task flags (an option the trainer has no flag for takes its declared default;
    ``a`` may fix one as a property, as ``train.rllib_ppo`` fixes the residual action mode).

    Both are saved in ``config.json``; evaluation rebuilds exactly this task from them.
    """
    overrides = {name: getattr(a, name) for name in SCENARIO_FLAGS}
    return overrides, EnvOptions(**{name: getattr(a, name) for name in OPTION_NAMES if hasattr(a, name)})


def check_task_flags(a) -> None:
    """Every task flag of ``a`` within its declaration: a ValueError naming the flag and what is allowed."""
    for name in task_flag_names(a):
        check_task_value(name, getattr(a, name), flag(name))


def check_ranges(a, ranges: Mapping[str, tuple[float, float, bool]]) -> None:
    """Each number of ``a`` named in ``ranges`` within its ``(low, high, low excluded)``: a ValueError
    naming the flag and the range."""
    for name, (lo, hi, lo_open) in ranges.items():
        v = getattr(a, name)
        ok = isinstance(v, (int, float)) and math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if not ok:
            raise ValueError(f"{flag(name)} must be a number in {'(' if lo_open else '['}{lo}, {hi}], got {v!r}")


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the help, and the module docstring's layout kept."""


def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of the dataclass ``cls`` in its source, as one line."""
    docs: dict[str, str] = {}
    body = ast.parse(inspect.getsource(cls)).body[0].body
    for node, nxt in zip(body, body[1:] + [None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def add_flag(ap: argparse.ArgumentParser, name: str, default: Any, help: str, kind: type, suppress: bool = False):
    """``--name`` on ``ap`` for a value of type ``kind``: a switch for a bool (``--x`` / ``--no-x``), N+
    integers for a list, a string for a None default. ``suppress``: no default in the namespace."""
    option = flag(name)
    kw = {"default": argparse.SUPPRESS if suppress else default, "help": help}
    if kind is bool:
        ap.add_argument(option, action=argparse.BooleanOptionalAction, **kw)
    elif kind is list:
        ap.add_argument(option, type=int, nargs="+", metavar="N", **kw)
    elif default is None:
        ap.add_argument(option, **kw)
    else:
        ap.add_argument(option, type=kind, **kw)


def add_task_flags(ap: argparse.ArgumentParser, names, recipe: Recipe = RECIPE) -> None:
    """The task flags ``names`` on a parser of their own (a benchmark's), as the trainers have them."""
    for name in names:
        add_flag(ap, name, recipe.default(name), task_help(name, recipe), _type(name))


def task_argv(values: Mapping[str, Any]) -> list[str]:
    """The command-line flags that give the task flags ``values`` (the inverse of :func:`add_task_flags`)."""
    argv: list[str] = []
    for name, value in values.items():
        if isinstance(value, bool):
            argv.append(flag(name) if value else "--no-" + flag(name)[2:])
        else:
            argv += [flag(name), str(value)]
    return argv


def build_parser(cls, prog: str, doc: str, suppress_defaults: bool = False) -> argparse.ArgumentParser:
    """One ``--flag`` per field of the dataclass ``cls``, its help the field's docstring, or for a task
    flag (:func:`task_field`) its declaration's. ``doc``, the trainer's module docstring, gives the
    description (its first paragraph) and the epilog (the rest). ``suppress_defaults``: a parser whose
    namespace holds only the flags given."""
    docs = field_docs(cls)
    ap = argparse.ArgumentParser(
        prog=prog, description=doc.split("\n\n")[0], formatter_class=_Formatter, epilog=doc.split("\n\n", 1)[1]
    )
    for f in dataclasses.fields(cls):
        if ("help" in f.metadata) == (f.name in docs):
            raise TypeError(f"{cls.__name__}.{f.name} needs one help text: a docstring, or a task_field's")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        kind = _type(f.name) if "task" in f.metadata else type(default)
        add_flag(ap, f.name, default, f.metadata.get("help", docs.get(f.name)), kind, suppress_defaults)
    return ap


def check_resume_or_force(a) -> None:
    """``--resume`` and ``--force`` together: a ValueError (continue the run, or start it afresh)."""
    if a.resume and a.force:
        raise ValueError("--resume and --force exclude each other: continue the run, or start it afresh")


#: How JSON names the kind of each value ``json.load`` returns.
_JSON_KINDS = {list: "an array", str: "a string", int: "a number", float: "a number", bool: "true or false"}


def read_saved_config(out: str) -> dict:
    """The run's saved ``<out>/config.json`` (its flags), for ``--resume``: a ValueError naming the
    file if it cannot be read, is not JSON (cut short, corrupt) or holds no JSON object."""
    path = os.path.join(out, CONFIG_NAME)
    try:
        with open(path, encoding="utf-8") as fh:
            saved = json.load(fh)
    except OSError as exc:
        raise ValueError(f"--resume: cannot read {path!r}: {exc.strerror}") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"--resume: {path!r} is not valid JSON ({exc}); the run's flags cannot be read") from None
    if not isinstance(saved, dict):
        kind = "null" if saved is None else _JSON_KINDS.get(type(saved), type(saved).__name__)
        raise ValueError(f"--resume: {path!r} holds {kind}, not an object of the run's flags")
    return saved


def keep_saved_flags(args, given: set[str], saved: dict):
    """``--resume``: ``args`` with each flag not ``given`` taken from the run's saved ``config.json``
    (``saved``), except ``--resume``, ``--force`` and ``--out`` themselves."""
    mine = given | {"resume", "force", "out"}
    keep = {k: saved[k] for k in type(args).__dataclass_fields__ if k in saved and k not in mine}
    return dataclasses.replace(args, **keep)


class Terminated(Exception):
    """SIGTERM during training: saved like Ctrl-C (both trainers handle it the same way)."""


def on_sigterm(signum, frame):
    """The SIGTERM handler of a training run: raise :class:`Terminated` where the run is."""
    raise Terminated
