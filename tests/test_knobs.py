"""One declaration per knob, and no import circles outside the package.

Each env option's default, range and help text are declared once, on ``EnvOptions``; the trainers'
task flags take them from there (``train/cli.py``), with the documented training recipe as the
one place where a trainer's default differs on purpose. The documented commands keep every default
they had when this was built (the tables below), so the README's runs stay reproducible.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import pathlib
import re

import pytest

from train import cli, residual_ppo, rllib_ppo
from vs_formation_env.config import SCENARIO_RANGES, Scenario
from vs_formation_env.options import OPTION_NAMES, OPTION_RANGES, EnvOptions, option_help

ROOT = pathlib.Path(__file__).resolve().parents[1]
TASK_NAMES = set(OPTION_NAMES) | set(cli.SCENARIO_FLAGS)
TRAINERS = {"train.residual_ppo": residual_ppo, "train.rllib_ppo": rllib_ppo}

#: Every flag's value of ``python -m train.residual_ppo`` and ``python -m train.rllib_ppo`` without
#: flags, as it was before the options were declared once: the README's runs depend on each.
DOCUMENTED_DEFAULTS = {
    "train.residual_ppo": {
        "scenario": "random_medium_train",
        "total_timesteps": 3_000_000,
        "n_envs": 32,
        "action_mode": "residual",
        "residual_scale": 2.0,
        "residual_base": "c1",  # added later, with the value the runs before it had
        "centralised": False,
        "dt": 0.01,
        "include_c1_action": True,
        "observe_dynamics": False,
        "shield_clearance": 0.05,
        "gamma_cap": 10.0,
        "collision_penalty": 10.0,
        "decision_period": 10,
        "n_steps": 64,
        "batch_size": 1024,
        "n_epochs": 5,
        "learning_rate": 3e-4,
        "lr_schedule": "linear",
        "gamma": 0.995,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "log_std_init": -2.0,
        "net_arch": [128, 128],
        "critic_warmup_steps": 0,
        "hard_fraction": 0.0,
        "hard_pool": 1000,
        "trapped_starts": 0.0,
        "curriculum": "",
        "curriculum_steps": 1_000_000,
        "team_sizes": [],  # added later: the level's own team, as the documented run had
        "seed": 0,
        "checkpoint_freq": 100_000,
        "eval_freq": 500_000,
        "eval_seeds": 100,
        "select": True,
        "out": "runs/residual_ppo",
        "resume": False,
        "force": False,
        "progress_bar": False,
        "torch_threads": 1,
    },
    "train.rllib_ppo": {
        "scenario": "random_medium_train",
        "total_timesteps": 3_000_000,
        "num_env_runners": 2,
        "num_envs_per_runner": 1,
        "address": None,
        "connect_timeout": 15.0,
        "residual_scale": 2.0,
        "decision_period": 10,
        "dt": 0.01,
        "include_c1_action": True,
        "shield_clearance": 0.05,
        "lr": 3e-4,
        "gamma": 0.995,
        "gae_lambda": 0.95,
        "clip_param": 0.2,
        "entropy_coeff": 0.0,
        "train_batch_size": 6144,
        "minibatch_size": 1024,
        "num_epochs": 5,
        "log_std_init": -2.0,
        "net_arch": [128, 128],
        "seed": 0,
        "checkpoint_freq": 10,
        "out": "runs/rllib_ppo",
        "resume": False,
        "force": False,
        "torch_threads": 1,
    },
}
#: The task both trainers train on without flags (``task_of``), as it was.
DOCUMENTED_TASK = (
    {"dt": 0.01},
    {
        "action_mode": "residual",
        "residual_scale": 2.0,
        "residual_base": "c1",
        "terminate_on_collision": True,
        "collision_penalty": 10.0,
        "gamma_cap": 10.0,
        "tracking_weight": 1.0,
        "progress_weight": 1.0,
        "max_steps": None,
        "k_obstacles": 4,
        "k_robots": 3,
        "include_c1_action": True,
        "observe_dynamics": False,
        "c1_gains": {"c1": 10.0, "c2": 5.0, "c3": 1.0, "c4": 1.0, "k_p": 1.0},
        "decision_period": 10,
        "shield_clearance": 0.05,
    },
)


# ---- the documented defaults ----------------------------------------------------------------
@pytest.mark.parametrize("name", TRAINERS)
def test_every_default_of_the_documented_commands_is_unchanged(name):
    module = TRAINERS[name]
    parsed = vars(module.build_parser().parse_args([]))
    assert parsed == DOCUMENTED_DEFAULTS[name]
    for key, value in parsed.items():  # 2 and 2.0 compare equal; a flag's type must not change either
        assert type(value) is type(DOCUMENTED_DEFAULTS[name][key]), key
    assert dataclasses.asdict(module.Args()) == parsed
    overrides, options = module.task_of(module.Args())
    assert (overrides, options.to_dict()) == DOCUMENTED_TASK


# ---- one declaration ------------------------------------------------------------------------
def test_option_ranges_are_read_from_the_declarations():
    numbers = {f.name: f.metadata["range"] for f in dataclasses.fields(EnvOptions) if f.metadata["kind"] == "number"}
    assert OPTION_RANGES == numbers and set(numbers) >= {"residual_scale", "gamma_cap", "shield_clearance"}
    tree = ast.parse((ROOT / "vs_formation_env" / "options.py").read_text())
    for node in ast.walk(tree):  # computed, not a literal table beside the fields
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "OPTION_RANGES" for t in node.targets):
            assert not isinstance(node.value, ast.Dict), "OPTION_RANGES is written out instead of read"


@pytest.mark.parametrize("field", dataclasses.fields(EnvOptions), ids=lambda f: f.name)
def test_each_option_is_checked_by_its_own_declaration(field):
    """The declaration holds the help and the allowed values, and EnvOptions enforces exactly those."""
    meta = field.metadata
    assert meta["help"] and meta["help"] == " ".join(meta["help"].split()), "one line of help"
    if meta["range"] is not None:
        low, high, low_open = meta["range"]
        EnvOptions(**{field.name: high})  # the bounds are in
        if not low_open:
            EnvOptions(**{field.name: low})
        for outside in (low - 1, low if low_open else None, high + 1):
            if outside is not None:
                with pytest.raises(ValueError, match=f"^{field.name} must be"):
                    EnvOptions(**{field.name: outside})
    elif meta["kind"] == "choice":
        with pytest.raises(ValueError, match=f"^{field.name} must be one of"):
            EnvOptions(**{field.name: "no such choice"})
    elif meta["kind"] == "switch":
        with pytest.raises(ValueError, match=f"^{field.name} must be True or False"):
            EnvOptions(**{field.name: 1})


def _task_declarations(path: pathlib.Path) -> list[str]:
    """What ``path`` declares about a task flag itself: a field named like one that is not
    ``task_field(<its name>)`` or that carries a docstring, a range table or a ``--flag`` for one, or a
    comparison of one with a number (a range check)."""
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, ast.ClassDef) and isinstance(body, list):
            for stmt, nxt in zip(body, body[1:] + [None], strict=True):
                if isinstance(stmt, ast.AnnAssign) and getattr(stmt.target, "id", None) in TASK_NAMES:
                    name, value = stmt.target.id, stmt.value
                    ok = (
                        isinstance(value, ast.Call)
                        and getattr(value.func, "id", getattr(value.func, "attr", None)) == "task_field"
                        and [getattr(a, "value", None) for a in value.args] == [name]
                    )
                    if not ok:
                        found.append(f"{path.name}:{stmt.lineno}: field {name} with a default of its own")
                    if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                        found.append(f"{path.name}:{nxt.lineno}: help text of its own for {name}")
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value in TASK_NAMES and isinstance(value, ast.Tuple):
                    found.append(f"{path.name}:{key.lineno}: a range or setting of its own for {key.value}")
        if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
            for arg in node.args:
                if isinstance(arg, ast.Constant) and str(arg.value).lstrip("-").replace("-", "_") in TASK_NAMES:
                    found.append(f"{path.name}:{node.lineno}: a flag of its own for {arg.value}")
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            names = [s.attr for s in sides if isinstance(s, ast.Attribute) and s.attr in TASK_NAMES]
            numbers = [s for s in sides if isinstance(s, ast.Constant) and type(s.value) in (int, float)]
            if names and numbers:
                found.append(f"{path.name}:{node.lineno}: a range check of its own for {names[0]}")
    return found


def _trainer_sources() -> list[pathlib.Path]:
    """The modules that expose task flags or build on them (train/cli.py holds the recipe: the one place)."""
    paths = sorted((ROOT / "train").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
    return [p for p in paths if p.name != "cli.py"]


def test_no_trainer_or_benchmark_declares_an_option_again():
    found = [line for path in _trainer_sources() for line in _task_declarations(path)]
    assert not found, "\n".join(found)


def test_the_declaration_check_sees_each_kind_of_second_declaration(tmp_path):
    """The old trainers' forms, each found (the check is not vacuous)."""
    fake = tmp_path / "old_trainer.py"
    fake.write_text(
        "class Args:\n"
        "    residual_scale: float = 2.0\n"
        "    shield_clearance: float = task_field('shield_clearance')\n"
        "    '''The shield, m.'''\n"
        "    dt: float = task_field('gamma_cap')\n"
        "    n_envs: int = 32\n"
        "RANGES = {'residual_scale': (0.0, 2.0, False), 'gamma': (0.0, 1.0, True)}\n"
        "ap.add_argument('--decision-period', type=int, default=10)\n"
        "if a.decision_period > 10_000:\n"
        "    pass\n"
    )
    found = _task_declarations(fake)
    assert sorted(line.split(": ", 1)[1] for line in found) == sorted(
        [
            "field residual_scale with a default of its own",
            "help text of its own for shield_clearance",
            "field dt with a default of its own",
            "a range or setting of its own for residual_scale",
            "a flag of its own for --decision-period",
            "a range check of its own for decision_period",
        ]
    )


@pytest.mark.parametrize("name", TRAINERS)
def test_each_task_flag_takes_the_declaration_s_default_or_the_recipe_s(name):
    args = TRAINERS[name].Args
    task = [f for f in dataclasses.fields(args) if f.name in TASK_NAMES]
    assert task and all(f.metadata.get("task") == f.name for f in task)
    for f in task:
        if f.name in cli.RECIPE.settings:
            assert f.default == cli.RECIPE.settings[f.name][0], f.name
        elif f.name in OPTION_NAMES:
            assert f.default == EnvOptions.__dataclass_fields__[f.name].default, f.name
        else:
            assert f.default == Scenario.__dataclass_fields__[f.name].default, f.name


@pytest.mark.parametrize("name", TRAINERS)
def test_each_task_flag_has_the_declaration_s_help_text(name):
    parser = TRAINERS[name].build_parser()
    helps = {a.dest: a.help for a in parser._actions}
    task = [n for n in helps if n in TASK_NAMES]
    assert task
    for option in task:
        declared = cli.SCENARIO_FLAGS[option] if option in cli.SCENARIO_FLAGS else option_help(option)
        assert helps[option] == cli.task_help(option) and helps[option].startswith(declared), option
        if option in cli.RECIPE.settings:  # what it adds: the recipe's value and why
            value, why = cli.RECIPE.settings[option]
            assert helps[option] == f"{declared} Training recipe {value!r}: {why}."
        else:
            assert helps[option] == declared


def test_the_recipe_holds_only_values_that_differ_from_the_declarations():
    assert cli.RECIPE.values() == {
        "action_mode": "residual",
        "residual_scale": 2.0,
        "include_c1_action": True,
        "decision_period": 10,
        "shield_clearance": 0.05,
    }
    with pytest.raises(ValueError, match="is the declared default already"):
        cli.Recipe("restated", {"gamma_cap": (10.0, "the default again")})
    with pytest.raises(ValueError, match="residual_scale must be a finite number in \\[0.0, 10.0\\]"):
        cli.Recipe("out of range", {"residual_scale": (11.0, "too much")})


def test_a_bad_task_flag_is_refused_by_its_declaration_with_the_flag_named(tmp_path):
    low, high, _ = OPTION_RANGES["residual_scale"]
    out = ["--out", str(tmp_path / "run")]
    for module in TRAINERS.values():  # check_args, not main: a check that let it through would train
        with pytest.raises(ValueError, match=re.escape(f"--residual-scale must be a finite number in [{low}, {high}]")):
            module.check_args(module.parse_args(["--residual-scale", str(high * 1.5), *out]))
        with pytest.raises(ValueError, match=re.escape(f"--dt must be a finite number in [{SCENARIO_RANGES['dt'][0]}")):
            module.check_args(module.parse_args(["--dt", "0", *out]))
        with pytest.raises(ValueError, match="--decision-period must be an integer in \\[1, 10000\\]"):
            module.check_args(module.parse_args(["--decision-period", "10001", *out]))
    assert not (tmp_path / "run").exists()


def test_rllib_resume_keeps_the_flags_left_out(tmp_path):
    """``train.rllib_ppo --resume``: a flag not given takes the run's value (no Ray needed to parse)."""
    out = tmp_path / "run"
    out.mkdir()
    saved = {**dataclasses.asdict(rllib_ppo.Args()), "trainer": "rllib", "lr": 0.001, "residual_scale": 1.0}
    (out / "config.json").write_text(json.dumps(saved))
    args = rllib_ppo.parse_args(["--resume", "--out", str(out), "--residual-scale", "0.5"])
    assert args.lr == 0.001 and args.residual_scale == 0.5 and args.out == str(out) and args.resume


def test_rllib_ppo_is_no_client_of_residual_ppo():
    assert "residual_ppo" not in _imported_modules(ROOT / "train" / "rllib_ppo.py", "train")


# ---- import circles -------------------------------------------------------------------------
def _imported_modules(path: pathlib.Path, package: str) -> set[str]:
    """Every module ``path`` (a module of ``package``) imports, at the top or inside functions, as
    ``package.module`` or ``module`` (relative and ``from package import module`` included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package if node.level else (node.module or "")
            if node.level and node.module:
                base = f"{package}.{node.module}"
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)  # from package import module
    return {m.split(".", 1)[1] if m.startswith(package + ".") else m for m in out}


def import_graph(folders: list[pathlib.Path]) -> dict[str, set[str]]:
    """``package.module -> the modules of these folders it imports``, each folder a package."""
    modules = {f"{d.name}.{p.stem}": p for d in folders for p in d.glob("*.py") if p.stem != "__init__"}
    graph = {}
    for name, path in modules.items():
        package = name.split(".")[0]
        found = {m if "." in m else f"{package}.{m}" for m in _imported_modules(path, package)}
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def find_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each import circle of ``graph`` once (its modules in import order)."""
    circles, seen = [], set()

    def walk(node, path):
        for nxt in sorted(graph[node]):
            if nxt in path:
                circle = path[path.index(nxt) :]
                key = frozenset(circle)
                if key not in seen:
                    seen.add(key)
                    circles.append(circle)
            else:
                walk(nxt, path + [nxt])

    for start in sorted(graph):
        walk(start, [start])
    return circles


def test_no_import_circles_in_baselines_and_train():
    graph = import_graph([ROOT / "baselines", ROOT / "train"])
    assert "train.rllib_run" in graph["train.rllib_policy"] and "baselines.jobs" in graph["baselines.paper_report"]
    circles = find_circles(graph)
    assert not circles, "\n".join(" -> ".join(c + c[:1]) for c in circles)


def test_the_circle_check_sees_a_circle_through_a_function_level_import(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("from .b import thing\n")
    (pkg / "b.py").write_text("def f():\n    from pkg import c\n")
    (pkg / "c.py").write_text("def g():\n    from . import a\n")
    (pkg / "d.py").write_text("import pkg.a\n")
    graph = import_graph([pkg])
    assert graph == {"pkg.a": {"pkg.b"}, "pkg.b": {"pkg.c"}, "pkg.c": {"pkg.a"}, "pkg.d": {"pkg.a"}}
    assert find_circles(graph) == [["pkg.a", "pkg.b", "pkg.c"]]
