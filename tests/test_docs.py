"""The documentation is true of the code: the `>>>` examples in the env docstrings, every Python
snippet of the README and the site (each run alone), every documented command line (parsed by its
tool's own parser), every relative link and anchor, every file a text cites, every page in the
site's toctree, and the README a short door."""

from __future__ import annotations

import argparse
import contextlib
import doctest
import importlib
import io
import pathlib
import re
import shlex
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import clis  # noqa: E402 - docs/_ext/clis.py: the tools' parsers, as the site's CLI reference prints them


def pages() -> list[pathlib.Path]:
    """The Markdown a reader is sent to: the README, CONTRIBUTING and every page of the site."""
    return [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted(DOCS.glob("*.md"))]


def name_of(path: pathlib.Path) -> str:
    return str(path.relative_to(ROOT))


FENCE = re.compile(r"^(```+|~~~+)[ \t]*([^\n`]*)\n(.*?)^\1[ \t]*$", re.M | re.S)


def fenced_blocks(text: str):
    """``(language, body, line)`` of every fenced code block."""
    for m in FENCE.finditer(text):
        yield m.group(2).strip().lower(), m.group(3), text.count("\n", 0, m.start()) + 2


def prose(text: str) -> str:
    """The text without its fenced code blocks (their lines kept blank, so line numbers hold)."""
    return FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)


# ---- the docstrings ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["vs_formation_env.env", "vs_formation_env.gym_env"])
def test_docstring_examples(name):
    # by dotted path: the package's ``env`` attribute is the AEC factory, not the module
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


# ---- the Python snippets ---------------------------------------------------------------------------
#: the same code on a smaller batch where a snippet's full size is long
CHEAP = {"n_envs=1024": "n_envs=4"}


def python_snippets() -> list[tuple[str, int, str]]:
    """``(page, line, code)`` of every ``python`` block of :func:`pages`, except the ones under a
    ``<!-- stack: NAME -->`` marker (tests/test_stacks.py and tests_rllib/ run those, in the
    environment of their stack)."""
    out = []
    for path in pages():
        text = path.read_text()
        for lang, body, line in fenced_blocks(text):
            before = text.split("\n")[: line - 2]
            if lang == "python" and not (before and before[-1].startswith("<!-- stack:")):
                out.append((name_of(path), line, body))
    return out


@pytest.mark.parametrize("page, line, code", python_snippets(), ids=lambda v: v if isinstance(v, str) else "")
def test_python_snippet_runs_alone(page, line, code, monkeypatch):
    """Pasted alone into a fresh interpreter, in the repository's root, each snippet runs."""
    for full, small in CHEAP.items():
        code = code.replace(full, small)
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(code, f"{page}:{line}", "exec"), namespace)  # noqa: S102 - our own docs
    if "metrics" in namespace:  # the batched rollout: one metrics dict per env of the (small) batch
        assert len(namespace["metrics"]) == 4


def test_the_snippets_are_found():
    found = {(page, code.split("\n", 1)[0]) for page, _, code in python_snippets()}
    assert ("README.md", "import vs_formation_env as vfe") in found
    assert ("docs/getting_started.md", "import vs_formation_env as vfe") in found
    assert not any(page == "docs/stacks.md" for page, _ in found)  # test_stacks.py's


# ---- the command lines -----------------------------------------------------------------------------
#: the documentation's placeholders, as values the flags take
PLACEHOLDERS = {
    "K": "1",
    "P": "0.3",
    "SIGMA": "0.01",
    "S": "paper_set1",
    "L": "P2",
    "LEVEL": "easy",
    "A": "auto",
    "REV": "HEAD",
    "DIR": "out/dir",
    "PATH": "out/model.zip",
    "RUN": "runs/x",
    "RUN_FOLDER": "runs/x",
    "RESULTS_DIR": "results/x",
    "PAGE": "out/page.html",
    "PNG": "out/curve.png",
}
#: words a synopsis puts where flags go
NOT_FLAGS = {"--flags"}
SHELL_SPLIT = re.compile(r"&&|\|\||;|\|")


def _tool(words: list[str]) -> tuple[str, list[str]] | None:
    """``(tool, argv)`` of one simple command, or None if it is not a Python tool of ours."""
    while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", words[0]):  # VAR=value python ...
        words = words[1:]
    if len(words) < 2 or words[0] not in ("python", "python3"):
        return None
    if words[1] == "-m" and len(words) > 2:
        return None if words[2] in clis.THIRD_PARTY else (words[2], words[3:])
    return (words[1], words[2:]) if words[1].endswith(".py") else None


def commands(text: str) -> list[tuple[int, str, str, list[str], bool]]:
    """``(line, command, tool, argv, synopsis)`` of every Python command in ``text``: the lines of
    its shell blocks and its inline code spans. A span with ``[`` or ``...`` is a synopsis, whose
    ``--flags`` must exist, and a span of the tool alone names it (it must exist); any other command
    must parse as written."""
    found = []

    def add(line: int, command: str, synopsis: bool, inline: bool = False):
        for part in SHELL_SPLIT.split(command):
            try:
                words = shlex.split(part, comments=True)
            except ValueError:
                words = part.split()
            parsed = _tool(words)
            if parsed:
                found.append((line, part.strip(), *parsed, synopsis or (inline and not parsed[1])))

    for lang, body, start in fenced_blocks(text):
        if lang in ("", "bash", "sh", "shell", "console"):
            pending, first = "", start
            for k, line in enumerate(body.split("\n")):
                first = first if pending else start + k
                pending += line
                if pending.endswith("\\"):  # a continuation line: one command with the next
                    pending = pending[:-1] + " "
                    continue
                add(first, pending.removeprefix("$ "), synopsis=False)
                pending = ""
    rest = prose(text)
    for m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", rest):
        span = " ".join(m.group(1).split())  # a span may wrap across lines
        if span.startswith(("python ", "python3 ")):
            add(rest.count("\n", 0, m.start()) + 1, span, synopsis="[" in span or "..." in span, inline=True)
    return found


def documented_commands() -> list[tuple[str, int, str, str, list[str], bool]]:
    return [(name_of(p), *c) for p in pages() for c in commands(p.read_text())]


def check_command(tool: str, argv: list[str], synopsis: bool) -> str | None:
    """None if ``argv`` is one ``tool`` takes (a synopsis: if each of its ``--flags`` exists), else why not."""
    try:
        parser = clis.parser_of(tool)
    except (ImportError, AttributeError, RuntimeError) as exc:
        return f"no such tool: {exc}"
    if synopsis:
        flags = {w.split("=")[0].strip("[]") for w in argv if w.lstrip("[").startswith("--")}
        unknown = sorted(flags - NOT_FLAGS - set(parser._option_string_actions))
        return f"unknown flags {unknown}" if unknown else None
    if {"-h", "--help"} & set(argv):
        return None
    argv = [PLACEHOLDERS.get(w, w) for w in argv]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            parser.parse_args(argv)
    except SystemExit:
        return err.getvalue().strip().splitlines()[-1]
    return None


@pytest.mark.parametrize(
    "page, line, command, tool, argv, synopsis",
    documented_commands(),
    ids=lambda v: v if isinstance(v, str) and not v.startswith("python") else "",
)
def test_documented_command_parses(page, line, command, tool, argv, synopsis):
    """Every documented command line parses with its tool's argparse parser, without running."""
    why = check_command(tool, argv, synopsis)
    assert why is None, f"{page}:{line}: {command}\n{why}"


def test_the_command_check_fails_a_flag_that_does_not_exist():
    assert check_command("baselines.evaluate", ["--scenario", "paper_set1", "--policy", "c1"], False) is None
    assert "unrecognized arguments: --no-such-flag" in check_command("baselines.evaluate", ["--no-such-flag"], False)
    assert "invalid choice" in check_command("baselines.evaluate", ["--figures", "some"], False)
    assert check_command("train.residual_ppo", ["[--seed", "K]", "[--flags]"], True) is None
    assert check_command("train.residual_ppo", ["[--sed", "K]"], True) == "unknown flags ['--sed']"
    assert check_command("benchmarks/run.py", ["--quick"], False) is None
    assert check_command("benchmarks/no_such.py", [], False).startswith("no such tool")
    assert check_command("train.no_such_tool", [], False).startswith("no such tool")


def test_the_command_finder_sees_blocks_spans_and_synopses():
    text = (
        "```bash\npython -m baselines.evaluate --scenario paper_set1 \\\n    --policy c1   # C1\n"
        "pip install x && python benchmarks/run.py --quick\npython -m pytest -q\n```\n"
        "Run `python -m train.residual_ppo\n--seed K` or `python -m train.curve RUN [--out PNG]`.\n"
        "## `python -m train.evaluate`\n"
    )
    assert [(line, tool, argv, syn) for line, _, tool, argv, syn in commands(text)] == [
        (2, "baselines.evaluate", ["--scenario", "paper_set1", "--policy", "c1"], False),
        (4, "benchmarks/run.py", ["--quick"], False),
        (7, "train.residual_ppo", ["--seed", "K"], False),
        (8, "train.curve", ["RUN", "[--out", "PNG]"], True),
        (9, "train.evaluate", [], True),
    ]


def test_every_main_tool_is_documented_with_a_command():
    tools = {tool for *_, tool, _, _ in documented_commands()}
    assert tools >= {
        "baselines.evaluate",
        "train.residual_ppo",
        "train.evaluate",
        "train.rllib_ppo",
        "vs_formation_env",
    }


# ---- links and anchors ------------------------------------------------------------------------------
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|<img [^>]*src=\"([^\"]+)\"")
HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*#*\s*$", re.M)


def slug(title: str) -> str:
    """The anchor of a heading, as GitHub and MyST (``myst_heading_anchors``) make it."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", title).replace("`", "")
    return re.sub(r"[^\w\- ]", "", text.lower().replace(" ", "-"))


def anchors(path: pathlib.Path) -> set[str]:
    """The anchors of a Markdown file's headings down to level 3 (the site's ``myst_heading_anchors``)."""
    return {slug(m.group(2)) for m in HEADING.finditer(prose(path.read_text())) if len(m.group(1)) <= 3}


def links(path: pathlib.Path):
    """``(line, target)`` of every relative link and image of a Markdown file (code excluded)."""
    text = re.sub(r"`[^`\n]*`", "", prose(path.read_text()))
    for m in LINK.finditer(text):
        target = m.group(1) or m.group(2)
        if not re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            yield text.count("\n", 0, m.start()) + 1, target


def broken(source: pathlib.Path, target: str) -> str | None:
    """None if ``target`` (relative to ``source``) is a file of the repository and its ``#anchor`` one
    of that file's headings, else what is wrong."""
    file, _, anchor = target.partition("#")
    dest = (source.parent / file).resolve() if file else source
    if not dest.exists():
        return "no such file"
    if ROOT not in dest.parents and dest != ROOT:
        return "outside the repository"
    if anchor and (dest.suffix != ".md" or anchor not in anchors(dest)):
        return f"no heading #{anchor} in {dest.relative_to(ROOT)}"
    return None


def test_every_relative_link_and_anchor_resolves():
    bad = [
        f"{name_of(p)}:{n}: {target}: {why}"
        for p in pages()
        for n, target in links(p)
        if (why := broken(p, target)) is not None
    ]
    assert not bad, "\n".join(bad)


def test_the_link_check_sees_a_missing_file_and_anchor(tmp_path):
    assert slug("A stronger scripted baseline: `c1_escape`") == "a-stronger-scripted-baseline-c1_escape"
    assert slug("Reward, episode end, info") == "reward-episode-end-info"
    page = DOCS / "env.md"
    assert broken(page, "evaluation.md#how-to-trust-a-result-here") is None
    assert broken(page, "#action") is None
    assert broken(page, "evaluation.md#no-such-heading") == "no heading #no-such-heading in docs/evaluation.md"
    assert broken(page, "missing.md") == "no such file"
    fake = tmp_path / "x.md"
    fake.write_text('[a](b.md) `[c](d.md)` ![e](f.png) <img src="g.gif"> [h](https://example.org)\n')
    assert list(links(fake)) == [(1, "b.md"), (1, "f.png"), (1, "g.gif")]


# ---- the site's toctree ------------------------------------------------------------------------------
def test_every_page_of_the_site_is_reachable_from_the_index():
    """What ``sphinx -W`` checks in CI, without Sphinx: every page is in a toctree under the index."""
    seen, todo = set(), ["index"]
    while todo:
        name = todo.pop()
        if name in seen or not (DOCS / f"{name}.md").exists():
            continue
        seen.add(name)
        for lang, body, _ in fenced_blocks((DOCS / f"{name}.md").read_text()):
            if lang == "{toctree}":
                todo += [w for w in body.split("\n") if w.strip() and not w.startswith(":")]
    assert {p.stem for p in DOCS.glob("*.md")} == seen


# ---- the README is a door ------------------------------------------------------------------------------
README = ROOT / "README.md"


def test_the_readme_is_a_short_door():
    """At most 12 KB, and its first 60 lines hold the animation, the two set-up commands and the
    three jobs: make an env, evaluate the baselines, train and evaluate a policy (the shipped model
    first)."""
    assert len(README.read_bytes()) <= 12 * 1024
    head = "\n".join(README.read_text().split("\n")[:60])
    for needed in (
        "docs/env.gif",
        'pip install -e ".[plot]" && python -m baselines.evaluate',
        'pip install torch==2.13.0 && pip install -e ".[dev]" && python -m pytest -q -n auto --dist loadfile',
        'vfe.parallel_env("',
        "python -m baselines.evaluate --scenario random_medium_test",
        "python -m train.evaluate --model models/residual_medium.zip",
        "python -m train.residual_ppo",
    ):
        assert needed in head, needed
    assert head.index("models/residual_medium.zip") < head.index("python -m train.residual_ppo")


def test_the_readme_links_every_page_of_the_site():
    linked = {pathlib.Path(t.partition("#")[0]).stem for _, t in links(README) if t.startswith("docs/")}
    expected = {p.stem for p in DOCS.glob("*.md")} - {"index", "changelog", "contributing"}
    assert expected <= linked, f"not in the README's table: {sorted(expected - linked)}"


# ---- files the texts cite ------------------------------------------------------------------------------
#: files the tools write at run time (named in docs and help texts, never in the repository)
OUTPUT_NAMES = {
    "results.json",
    "benchmarks/results.json",
    "benchmarks/results-scratch.json",  # what a --quick benchmark writes (ignored by git)
    "benchmarks/scaling-scratch.png",  # and its scaling figure, with --scaling
    "results.csv",
    "summary.md",
    "paper_report.md",
    "config.json",
    "model.zip",
    "last.zip",
    "train_summary.json",
    "my_task.toml",
    "file.toml",
    "ep.gif",
    "results.png",
}
#: folders that hold run outputs, and placeholders
OUTPUT_PREFIXES = (
    "runs/",
    "results/",
    "path/to/",
    "DIR/",
    "RUN/",
    "<",
    "/tmp/",
    "$",
    "out/",
    "checkpoints/",
    "eval/",
    "eval_final/",
)
REFERENCE = re.compile(r"(?<![\w<>$*{])((?:[\w.-]+/)*[\w.-]*[A-Za-z_][\w-]*\.(?:md|py|toml|png|gif|json|cff|npz))\b")


def _references(path: pathlib.Path):
    for n, line in enumerate(path.read_text().splitlines(), 1):
        for ref in REFERENCE.findall(line):
            yield n, ref


def _sources():
    yield from pages()
    for folder in ("vs_formation_env", "baselines", "train", "benchmarks"):
        yield from (ROOT / folder).glob("*.py")


def _resolves(source: pathlib.Path, ref: str) -> bool:
    if ref in OUTPUT_NAMES or ref.startswith(OUTPUT_PREFIXES) or "*" in ref:
        return True
    if "/" not in ref:  # a bare name: a cited document must be in the repository; other names are outputs
        return not ref.endswith(".md") or any(ROOT.glob(f"**/{ref}"))
    return (ROOT / ref).exists() or (source.parent / ref).exists()


def test_every_file_reference_resolves_inside_the_repository():
    """Code, README, docs and the generated report's text cite only files a user has."""
    missing = [
        f"{src.relative_to(ROOT)}:{n}: {ref}"
        for src in _sources()
        for n, ref in _references(src)
        if not _resolves(src, ref)
    ]
    assert not missing, "\n".join(missing)


def test_the_reference_check_sees_a_missing_file(tmp_path):
    fake = tmp_path / "x.md"
    missing, absent = "notes/MISSING" + ".md", "ABSENT" + ".md"  # spelt apart: no real citation here
    fake.write_text(f"see `{missing}`, {absent} and docs/model.md\n")
    refs = [ref for _, ref in _references(fake)]
    assert refs == [missing, absent, "docs/model.md"]
    assert not _resolves(fake, missing) and not _resolves(fake, absent)
    assert _resolves(fake, "docs/model.md")


def test_the_cli_reference_prints_each_tool_s_own_parser():
    """docs/cli.md's ``{cli-help}`` blocks name tools that exist, and a tool's parser is got without
    running it (``main`` is stopped at ``parse_args``)."""
    text = (DOCS / "cli.md").read_text()
    tools = [body.strip() or lang.split(None, 1)[1] for lang, body, _ in fenced_blocks(text) if "{cli-help}" in lang]
    assert "baselines.evaluate" in tools and "benchmarks/run.py" in tools
    for tool in tools:
        assert isinstance(clis.parser_of(tool), argparse.ArgumentParser), tool
    assert clis.parser_of("train.curve").prog == "python -m train.curve"
    assert clis.parser_of("benchmarks/soak.py").prog == "python benchmarks/soak.py"
