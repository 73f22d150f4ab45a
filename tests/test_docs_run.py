"""Every command line of the README and the site runs (``tests/test_docs.py`` only parses them): each
distinct one, as written with cheap flags appended, exits with code 0 in a working folder of its own.

What runs:

- The commands are ``test_docs.documented_commands()`` but the synopses (a span with ``[`` or
  ``...``, or a tool's name alone). A command that reads what an earlier one wrote runs after it, in
  one test: :data:`SEQUENCES` lists those chains in the documentation's order. Every other command
  runs alone, and commands whose cheap forms are the same run once. A command that cannot run here
  is in :data:`EXEMPT`, with why. A sequence step or an exemption that is no documented command
  fails a test, so neither table can go stale, and a new command in the docs runs by itself (and
  fails loudly if it needs a producer or an exemption).
- The documentation's placeholders take the values of :data:`RUN_VALUES`.

How it is made cheap (the documented settings are hours of CPU; this module's budget in CI is about
two minutes):

- Every command gets its tool's flags of :data:`CHEAP` appended. argparse's last value wins, so they
  take effect, and every documented flag is still parsed and used.
- What no flag reaches is set in process while the tool runs: :data:`NO_FLAG`, and
  :func:`short_episodes`, which ends every episode at :data:`EPISODE_S` simulated seconds (an
  episode is 30-100 s, 3,000-10,000 steps, and only ``baselines.evaluate`` has a flag for it).
- The tools run in this process: a ``python -m tool`` command calls the tool's ``main(argv)`` (a
  fresh Python for each would pay the imports and numba's cache loading again), with ``sys.argv``
  as Python sets it and the working folder first on ``sys.path`` as ``python -m`` puts it; a
  ``python path.py`` command runs the script at that path in the working folder
  (:func:`runpy.run_path`), as ``python`` does. A ``SystemExit`` is the exit code.
- The PNG figures are left out: at about 1 s a job they would be most of the time, and
  ``tests/test_evaluate.py`` draws and checks them. Whole-length runs and their numbers are the
  other tests' business (``test_evaluate``, ``test_train``, ``test_suite``, ``test_paper_claims``).

Where it runs: the working folder is the test's ``tmp_path``, holding *copies* of the repository's
inputs the commands read (:data:`INPUTS`). Copies, not symlinks, so that whatever a command writes
lands in the copy, never in the repository: the relative outputs (``results/...``, ``runs/...``,
``docs/env.gif``, ``docs/suite``) and the files ``benchmarks/run.py`` finds beside itself
(``docs/speed.md``). :func:`repository_untouched` checks it: no file of :data:`PROTECTED` changes,
and no path a command names appears in the repository. The tests are independent of each other
(pytest-xdist may share them out).

The times in the comments were measured on the project's 2-core x86-64 VM on 2026-12-17.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import runpy
import shlex
import shutil
import sys

import pytest

from .test_docs import ROOT, clis, documented_commands

pytestmark = pytest.mark.slow

#: Every episode ends by this simulated time at the latest, s (:func:`short_episodes`).
EPISODE_S = 2.0

#: The repository's files and folders the commands read, copied into each working folder.
INPUTS = ("models", "examples", "benchmarks", "docs/suite", "docs/speed.md")

#: The documentation's placeholders, as values a command runs with (test_docs.PLACEHOLDERS holds
#: values that parse). ``K`` is a training seed, also in ``runs/medium_sK``.
RUN_VALUES = {"K": "0", "PATH": "models/residual_medium.zip"}

#: The evaluations' jobs in this process, not in worker processes (their default is one per core): a
#: worker is a fresh interpreter, which pays the imports and numba's cache loading again, and runs
#: without the in-process settings below (NO_FLAG, short_episodes).
IN_PROCESS = ("--workers", "1")

#: Flags appended to every command of a tool, each with why. A key ``(tool, flag)`` is the rule for
#: the tool's commands that have that flag, instead of the tool's own.
CHEAP: dict = {
    # the first test seed, not the 100 (a fixed scenario takes it as a reset seed); no PNG figures,
    # but the records and replay.html, which --no-figures alone drops (cheap; docs/replay.md reads them)
    "baselines.evaluate": [*IN_PROCESS, "--seeds", "1000000", "--no-figures", "--html"],
    # --paper sweeps 3 dt x 10 start offsets: one dt and one offset (the ensemble's code still runs)
    ("baselines.evaluate", "--paper"): [*IN_PROCESS, "--dt", "0.02", "--seeds", "0", "--no-figures"],
    # every level and policy, on the first test seed, no figures; --quick (its 10 seeds) and --from
    # (it runs nothing) refuse --seeds
    "baselines.suite": [*IN_PROCESS, "--seeds", "1000000", "--no-figures"],
    ("baselines.suite", "--quick"): [*IN_PROCESS, "--no-figures"],
    ("baselines.suite", "--from"): [*IN_PROCESS, "--no-figures"],
    "train.evaluate": [*IN_PROCESS, "--seeds", "1000000", "--no-figures"],
    # one PPO update: a rollout of 8 steps of one formation (of each size with --team-sizes), one
    # epoch in minibatches of 8 (a factor of every rollout), and one validation seed for --select's
    # evaluation; the final evaluation keeps its 100 test seeds (batched, and short: EPISODE_S) and
    # runs them in this process
    "train.residual_ppo": [
        *("--total-timesteps", "1", "--n-envs", "1", "--n-steps", "8"),
        *("--batch-size", "8", "--n-epochs", "1", "--eval-seeds", "1"),
    ],
    # the first and the last frame of the episode (0.4 s of drawing a frame)
    ("vs_formation_env", "--gif"): ["--every", "1000"],
    # one block of 2 steps at B = 8: the loop and its printout, not a measurement
    "benchmarks/batched_closed_loop.py": ["--steps", "2", "--batches", "8", "--repeats", "1"],
    # one round at B = 10: three fresh processes and their printout, not a measurement
    "benchmarks/large_batch.py": ["--batches", "10", "--repeats", "1"],
}

#: Cheap settings no flag reaches: ``{tool: {dotted name: value}}``, set while the tool runs (``"*"``:
#: every tool; a name that no longer exists fails the test), each with why. ``sys.modules.NAME =
#: None`` hides a module, as an install without the extra that brings it has it.
NO_FLAG = {
    "*": {
        # 50 resamples, not 2,000, for every bootstrap interval: the same code, and 2,000 are half a
        # minute of the suite's --quick (rliable's stratified bootstrap)
        "baselines.stats.N_BOOTSTRAP": 50,
    },
    "train.residual_ppo": {
        # its final evaluation draws the PNG figures wherever matplotlib is, with no flag to skip them;
        # a `.[train]` install has no matplotlib, and the tool then says so and draws none
        "sys.modules.matplotlib": None,
    },
}

_RAY = "ray is not in the main venv (CI's RLlib stage runs tests_rllib/ in a venv of its own)"
#: Documented commands that cannot run here, each with why.
EXEMPT = {
    "python -m train.rllib_ppo --out runs/rllib": f"RLlib: {_RAY}",
    "python -m train.rllib_ppo --out runs/rllib --resume --total-timesteps 6000000": f"RLlib: {_RAY}",
    "python -m train.rllib_ppo --num-env-runners 2 --out runs/rllib": f"RLlib: {_RAY}",
    "python -m train.rllib_ppo --address auto --num-env-runners 16 --num-envs-per-runner 4 --out runs/rllib_cluster": (
        f"a Ray cluster (--address auto), and there is none; {_RAY}"
    ),
    "python -m train.rllib_ppo --address auto --num-env-runners 16 --out runs/rllib_cluster": (
        f"a Ray cluster (--address auto), and there is none; {_RAY}"
    ),
    "python -m train.evaluate --model runs/rllib --out runs/rllib/test": f"an RLlib run, to make and to load: {_RAY}",
    "python -m train.evaluate --model runs/rllib/checkpoints/iter_000100 --out DIR": f"an RLlib checkpoint: {_RAY}",
    "python -m train.evaluate --model runs/rllib --out DIR --seeds 2000000-2000019": f"an RLlib run: {_RAY}",
    "python benchmarks/rllib_scaling.py --sb3-python .venv/bin/python": f"RLlib's throughput: {_RAY}",
    "python benchmarks/rllib_scaling.py --iterations 2 --repeats 2 --sb3-python .venv/bin/python": (
        f"RLlib's throughput: {_RAY}"
    ),
    "python benchmarks/run.py --scaling --contended": (
        "the speed measurement itself, timed blocks against peers: its shortest form (--quick) is 24 s of "
        "both cores and --contended adds two busy processes (tests/test_benchmarks.py checks the table of "
        "docs/speed.md against benchmarks/results.json, what it writes)"
    ),
    "python benchmarks/evaluation_cli.py --model models/residual_medium.zip --repeats 5": (
        "a timing of the evaluation CLIs themselves: fresh processes on 100 seeds each, in paired rounds, "
        "minutes by design (train.evaluate of the shipped model is run in this module)"
    ),
    "python benchmarks/against_commit.py --rev REV": (
        "exports a commit and compiles every kernel afresh in two worker processes (a numba cache each) "
        "before its timed blocks: minutes by design"
    ),
    "python benchmarks/against_commit.py --rev f2f839b --workloads reset single --repeats 9": (
        "exports a commit from the git history (a test's working folder of copies has none) and compiles "
        "every kernel afresh in two worker processes before its timed blocks: minutes by design"
    ),
    "python benchmarks/training_against_commit.py --rev f2f839b": (
        "exports a commit from the git history (a test's working folder of copies has none) and times "
        "eight training runs in fresh processes: minutes by design"
    ),
    "python -m tests.golden --write": (
        "rewrites the committed tests/data/golden.npz, by design (a fixed path, no --out); "
        "tests/test_golden.py runs the same golden.compute() on every run"
    ),
}


# ---- the steps of a test -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Command:
    """One command line: ``python -m tool argv`` or ``python tool argv`` (a script's path)."""

    tool: str
    argv: tuple[str, ...]

    @classmethod
    def parse(cls, line: str) -> Command:
        words = shlex.split(line, comments=True)
        return cls(words[2], tuple(words[3:])) if words[1] == "-m" else cls(words[1], tuple(words[2:]))

    @property
    def line(self) -> str:
        """The command as one types it: a space between words, quotes where the shell needs them."""
        head = f"python {self.tool}" if self.tool.endswith(".py") else f"python -m {self.tool}"
        return " ".join([head, *map(shlex.quote, self.argv)])

    def filled(self, values: dict) -> Command:
        """The command with the placeholders of ``values`` replaced (``K``, and the K of ``medium_sK``)."""
        argv = self.argv
        for name, value in values.items():
            argv = tuple(re.sub(rf"(?<![A-Z]){name}(?![A-Za-z])", value, w) for w in argv)
        return Command(self.tool, argv)

    def cheap(self) -> Command:
        """The command with its cheap flags appended (:data:`CHEAP`)."""
        special = [f for k, f in CHEAP.items() if isinstance(k, tuple) and k[0] == self.tool and k[1] in self.argv]
        return Command(self.tool, self.argv + tuple(special[0] if special else CHEAP.get(self.tool, ())))


@dataclasses.dataclass(frozen=True)
class Run:
    """A step that runs a documented command (``line``, as the docs write it) with placeholder values."""

    line: str
    values: tuple = ()

    @property
    def documented(self) -> Command:
        return Command.parse(self.line)

    @property
    def command(self) -> Command:
        """What runs: the documented command, filled in and cheap."""
        return self.documented.filled({**RUN_VALUES, **dict(self.values)}).cheap()


@dataclasses.dataclass(frozen=True)
class Copy:
    """A step the docs leave to the reader: copy the folder ``src`` to each of ``dests``."""

    src: str
    dests: tuple[str, ...]

    def __call__(self, cwd: pathlib.Path) -> None:
        for dest in self.dests:
            shutil.copytree(cwd / self.src, cwd / dest)


@dataclasses.dataclass(frozen=True)
class Write:
    """A step the docs leave to the reader: write the file ``path``."""

    path: str
    text: str

    def __call__(self, cwd: pathlib.Path) -> None:
        (cwd / self.path).parent.mkdir(parents=True, exist_ok=True)
        (cwd / self.path).write_text(self.text)


def other_seeds(run: str) -> Copy:
    """``run`` (a folder ending ``_s0``) copied to seeds 1-3: four training seeds would be four times
    the cost of one, for no other code."""
    return Copy(run, tuple(run.removesuffix("0") + str(k) for k in (1, 2, 3)))


#: Commands that read an earlier command's output, each after its producer, in the documentation's
#: order. A :class:`Run` is a documented command; :class:`Copy` and :class:`Write` are what the docs
#: leave to the reader, or a cheaper producer, said in a comment.
SEQUENCES = {
    "the recipe, its evaluation and its curve (README, docs/training.md)": [
        Run("python -m train.residual_ppo --out runs/medium"),
        Run("python -m train.evaluate --model runs/medium/model.zip --out runs/medium/test"),
        Run("python -m train.curve runs/medium"),
    ],
    "teams of 2-4 robots, evaluated on 5 and on paper_set3 (docs/training.md)": [
        Run("python -m train.residual_ppo --team-sizes 2 3 4 --residual-base c1_escape --out runs/mixed"),
        Run("python -m train.evaluate --model runs/mixed --n-robots 5 --out runs/mixed/eval_n5"),
        Run(
            "python -m train.evaluate --model runs/mixed --scenario paper_set3 --n-robots 2 --seeds 1000000 "
            "--out runs/mixed/set3_n2"
        ),
    ],
    "the mixed-team model's results (docs/training_results.md)": [
        Run(
            "python -m train.residual_ppo --team-sizes 2 3 4 --residual-base c1_escape --seed 0 --out runs/mixed_esc_s0"
        ),
        Run(
            "python -m train.evaluate --model runs/mixed_esc_s0 --n-robots 5 --out runs/mixed_esc_s0/eval_n5 "
            "--no-figures"
        ),
        Run(
            "python -m train.evaluate --model runs/mixed_esc_s0 --scenario paper_set3 --n-robots 2 --seeds 1000000 "
            "--out runs/mixed_esc_s0/set3_n2"
        ),
    ],
    "four training seeds over c1_escape on medium, and their report (docs/training_results.md)": [
        Run("python -m train.residual_ppo --residual-base c1_escape --seed K --out runs/medium_esc_sK"),
        other_seeds("runs/medium_esc_s0"),
        Run(
            "python -m train.report runs/medium_esc_s0 runs/medium_esc_s1 runs/medium_esc_s2 runs/medium_esc_s3 "
            "--baseline c1_escape --baseline c1"
        ),
    ],
    "four training seeds over c1_escape on hard, and their report (docs/training_results.md)": [
        Run(
            "python -m train.residual_ppo --scenario random_hard_train --residual-base c1_escape --seed K "
            "--out runs/hard_esc_sK"
        ),
        other_seeds("runs/hard_esc_s0"),
        Run(
            "python -m train.report runs/hard_esc_s0 runs/hard_esc_s1 runs/hard_esc_s2 runs/hard_esc_s3 "
            "--baseline c1_escape --baseline c1"
        ),
    ],
    "training seed 3's model exported and in the suite, seed 2's curve (docs/suite.md, training_results.md)": [
        Run("python -m train.residual_ppo --seed K --out runs/medium_sK", (("K", "3"),)),
        Copy("runs/medium_s3", ("runs/medium_s2",)),  # training seed 2: one training run, not two
        Run("python -m train.curve runs/medium_s2"),
        Run("python -m train.export --model runs/medium_s3/model.zip"),
        Run("python -m baselines.suite --no-defaults --model runs/medium_s3/model.zip --out results/mine"),
    ],
    "your policy in the suite, beside the committed results (docs/suite.md)": [
        # the reader's policy package, which the page asks for: C1 stands in
        Write(
            "mypkg/agents.py", "from vs_formation_env import C1Policy\n\n\ndef make_policy():\n    return C1Policy()\n"
        ),
        # --from refuses two results of one policy and seed that differ, and the committed docs/suite
        # holds whole-length runs: the folder it reads here is the page's regeneration command's, cheap
        Run("python -m baselines.suite --out docs/suite"),
        Run("python -m baselines.suite --no-defaults --policy mypkg.agents:make_policy --out results/mine"),
        Run("python -m baselines.suite --from docs/suite results/mine --out results/both"),
    ],
    "the dynamic level's curriculum, training seed 6, in the suite (docs/training_results.md)": [
        Run(
            "python -m train.residual_ppo --scenario random_dynamic_train --residual-base c1_escape "
            "--observe-dynamics --curriculum medium --curriculum-steps 2000000 --total-timesteps 6000000 "
            "--seed 6 --out runs/dynamic_cur_s6"
        ),
        Run(
            "python -m baselines.suite --no-defaults --policy c1_escape --model runs/dynamic_cur_s6/model.zip "
            "--levels dynamic --out results/dynamic_cur"
        ),
    ],
    "an evaluation's replay page (docs/replay.md)": [
        Run("python -m baselines.evaluate --scenario paper_set2 --policy c1 --policy c1_escape --out results/set2"),
        Run("python -m vs_formation_env.replay results/set2 --out set2.html"),
    ],
}


def documented() -> dict[str, list[str]]:
    """``{command line: ["page:line", ...]}`` of every documented command but the synopses."""
    found: dict[str, list[str]] = {}
    for page, line, _, tool, argv, synopsis in documented_commands():
        if not synopsis:
            found.setdefault(Command(tool, tuple(argv)).line, []).append(f"{page}:{line}")
    return found


def plans() -> list[tuple[str, list]]:
    """``(name, steps)`` of every test: each sequence, then each other documented command that is not
    exempt, once per cheap form (the name is the first such command)."""
    out = list(SEQUENCES.items())
    runs = [step for steps in SEQUENCES.values() for step in steps if isinstance(step, Run)]
    done, ran = {step.line for step in runs}, {step.command for step in runs}
    for line in DOCS:
        if line not in EXEMPT and line not in done and Run(line).command not in ran:
            ran.add(Run(line).command)
            out.append((line, [Run(line)]))
    return out


DOCS = documented()
PLANS = plans()


def coverage_problems(docs, plans, exempt) -> list[str]:
    """What is wrong with the tables against the documented commands ``docs``: a step of ``plans``
    or an exemption that is no documented command (a table gone stale), a command both exempt and
    run, and a documented command neither run (alone, in a sequence, or as another's cheap form)
    nor exempt."""
    steps = [step for _, plan in plans for step in plan if isinstance(step, Run)]
    done, ran = {s.line for s in steps}, {s.command for s in steps}
    return (
        [f"a step that is no documented command: {s.line}" for s in steps if s.line not in docs]
        + [f"an exemption that is no documented command: {line}" for line in exempt if line not in docs]
        + [f"exempt and run: {s.line}" for s in steps if s.line in exempt]
        + [f"neither run nor exempt: {c}" for c in docs if c not in done | set(exempt) and Run(c).command not in ran]
    )


def test_every_documented_command_runs_or_is_exempt():
    assert len(DOCS) >= 60, "the finder no longer finds the documented commands"
    assert coverage_problems(DOCS, PLANS, EXEMPT) == []


def test_the_coverage_check_sees_stale_tables_and_a_new_command():
    docs = ["python -m train.curve runs/a", "python -m baselines.evaluate --out results/b"]
    plans = [("a", [Run("python -m train.curve runs/a"), Run("python -m train.curve runs/gone")])]
    assert coverage_problems(docs, plans, {"python -m train.rllib_ppo --out runs/gone": "why"}) == [
        "a step that is no documented command: python -m train.curve runs/gone",
        "an exemption that is no documented command: python -m train.rllib_ppo --out runs/gone",
        "neither run nor exempt: python -m baselines.evaluate --out results/b",
    ]
    assert coverage_problems(docs, plans[:0], dict.fromkeys(docs, "why")) == []


def test_each_cheap_rule_is_for_a_documented_tool():
    tools = {Command.parse(line).tool for line in DOCS}
    keys = [key[0] if isinstance(key, tuple) else key for key in [*CHEAP, *NO_FLAG]]
    assert not [key for key in keys if key not in tools | {"*"}]


def test_placeholders_and_cheap_flags_are_filled_in():
    command = Command.parse("python -m train.residual_ppo --seed K --out runs/medium_sK").filled({"K": "3"})
    assert command.argv == ("--seed", "3", "--out", "runs/medium_s3")
    cheap = Command.parse("python -m baselines.evaluate --paper --out results/paper  # a comment").cheap()
    assert cheap.argv == ("--paper", "--out", "results/paper", *CHEAP["baselines.evaluate", "--paper"])
    assert Command.parse("python benchmarks/run.py --readme") == Command("benchmarks/run.py", ("--readme",))
    line = "python -m baselines.evaluate --scenario paper_set1 --policy c1 --set 'failures=[[0, 20.0]]'"
    assert Command.parse(line).line == line


# ---- running them --------------------------------------------------------------------------------------
#: What a command could overwrite in the repository if it ran there: its inputs (:data:`INPUTS`; an
#: export lands beside its model), the committed files a command names (``docs/env.gif``) and those
#: a tool writes beside itself (``benchmarks/run.py``'s ``docs/scaling.png``, ``tests.golden``'s
#: ``tests/data/``). New outputs at relative paths are checked by name instead.
PROTECTED = (*INPUTS, "docs/env.gif", "docs/scaling.png", "tests/data")


def _stamps() -> dict:
    """``{path: (mtime, size)}`` of every file of :data:`PROTECTED` but Python source, which other work
    may be editing while this runs (and no command writes) and ``__pycache__``."""
    files = []
    for item in PROTECTED:
        for parent, dirs, names in os.walk(ROOT / item):
            dirs[:] = [d for d in dirs if d != "__pycache__"]
            files += [pathlib.Path(parent, n) for n in names if not n.endswith(".py")]
        if (ROOT / item).is_file():
            files.append(ROOT / item)
    return {str(p.relative_to(ROOT)): (s.st_mtime_ns, s.st_size) for p in files for s in [p.stat()]}


@pytest.fixture
def repository_untouched():
    """Fails the test if a file of :data:`PROTECTED` changed, appeared or went while it ran."""
    before = _stamps()
    yield
    after = _stamps()
    assert after == before, f"changed: {sorted(p for p in {*before, *after} if before.get(p) != after.get(p))}"


@pytest.fixture
def short_episodes(monkeypatch):
    """Every scenario's time limit in force is at most :data:`EPISODE_S`, in every tool: what ``--set
    time_limit=EPISODE_S`` does in ``baselines.evaluate`` (``Scenario.episode_time_limit`` decides the
    limit in force; the episode clock and ``rollout`` read it)."""
    from vs_formation_env.config import Scenario

    limit = Scenario.episode_time_limit
    monkeypatch.setattr(Scenario, "episode_time_limit", property(lambda sc: min(limit.fget(sc), EPISODE_S)))


def run(command: Command, cwd: pathlib.Path, monkeypatch) -> int:
    """Run ``command`` in this process, in ``cwd``, as ``python`` would there: its exit code."""
    loaded = set(sys.modules)
    with monkeypatch.context() as m:
        m.chdir(cwd)
        for name, value in {**NO_FLAG["*"], **NO_FLAG.get(command.tool, {})}.items():
            if name.startswith("sys.modules."):  # an import fails, and importlib.util.find_spec says None
                m.setitem(sys.modules, name.removeprefix("sys.modules."), value)
            else:
                m.setattr(name, value)
        try:
            if command.tool.endswith(".py"):
                m.setattr(sys, "argv", [command.tool, *command.argv])
                m.syspath_prepend(str((cwd / command.tool).parent))
                runpy.run_path(command.tool, run_name="__main__")
                return 0
            m.setattr(sys, "argv", [command.tool, *command.argv])
            m.syspath_prepend(str(cwd))
            return clis.load(command.tool).main(list(command.argv)) or 0
        except SystemExit as exc:
            return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        finally:  # what was imported from the working folder (a script's siblings, mypkg) goes with it
            for name in set(sys.modules) - loaded:
                if str(getattr(sys.modules[name], "__file__", None) or "").startswith(str(cwd)):
                    del sys.modules[name]


@pytest.mark.parametrize("name, steps", PLANS, ids=[name for name, _ in PLANS])
def test_documented_command_runs(name, steps, tmp_path, monkeypatch, capsys, short_episodes, repository_untouched):
    for item in INPUTS:
        (tmp_path / item).parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / item).is_dir():
            shutil.copytree(ROOT / item, tmp_path / item, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / item, tmp_path / item)
    # the paths the commands name, and the default output folders: what is not in the repository now
    # must not be after
    named = {w for step in steps if isinstance(step, Run) for w in step.command.argv if not w.startswith("-")}
    absent = [ROOT / w for w in named | {"results", "runs"} if not (ROOT / w).exists()]
    for step in steps:
        if not isinstance(step, Run):
            step(tmp_path)
            continue
        code = run(step.command, tmp_path, monkeypatch)
        out = capsys.readouterr()
        same = [step.line] + [line for line in DOCS if line != step.line and Run(line).command == step.command]
        where = ", ".join(place for line in same for place in DOCS[line])
        assert code == 0, f"{where}: {step.line}\nran as {step.command.line}: exit code {code}\n{out.out}{out.err}"
    assert not [str(p) for p in absent if p.exists()], "a command wrote into the repository"
