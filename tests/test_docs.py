"""The `>>>` examples in the env docstrings (their specification) and the README's quick start run."""

import doctest
import importlib
import pathlib
import re

import pytest


@pytest.mark.parametrize("name", ["vs_formation_env.env", "vs_formation_env.gym_env"])
def test_docstring_examples(name):
    # by dotted path: the package's ``env`` attribute is the AEC factory, not the module
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_readme_quick_start_runs():
    text = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = re.search(r"## Quick start\n\n```python\n(.*?)```", text, re.S).group(1)
    block = block.replace("n_envs=1024", "n_envs=4")  # same code, a smaller batch
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert len(namespace["metrics"]) == 4


ROOT = pathlib.Path(__file__).resolve().parents[1]
#: files the tools write at run time (named in docs and help texts, never in the repository)
OUTPUT_NAMES = {
    "results.json",
    "benchmarks/results.json",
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
OUTPUT_PREFIXES = ("runs/", "results/", "path/to/", "DIR/", "RUN/", "<", "/tmp/", "$", "out/", "checkpoints/", "eval/")
REFERENCE = re.compile(r"(?<![\w<>$*{])((?:[\w.-]+/)*[\w.-]*[A-Za-z_][\w-]*\.(?:md|py|toml|png|gif|json|cff|npz))\b")


def _references(path: pathlib.Path):
    for n, line in enumerate(path.read_text().splitlines(), 1):
        for ref in REFERENCE.findall(line):
            yield n, ref


def _sources():
    yield ROOT / "README.md"
    yield from (ROOT / "docs").glob("*.md")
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
