"""The project's command-line tools, and each one's argparse parser, got without running the tool.

One implementation for two users: ``docs/conf.py``'s ``cli-help`` directive prints each tool's
``--help`` into the command-line reference (so the page is the parser), and ``tests/test_docs.py``
parses every documented command line with its tool's parser (so a command whose flags no longer
exist fails a test).

A tool is named as a command names it: a module (``baselines.evaluate`` for ``python -m
baselines.evaluate``; a package runs its ``__main__``) or a script path from the repository's root
(``benchmarks/run.py`` for ``python benchmarks/run.py``).
"""

from __future__ import annotations

import argparse
import importlib
import pathlib
import sys
import types

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: ``python -m`` modules the docs run that are not ours (their flags are their own project's).
THIRD_PARTY = frozenset({"pytest", "pip", "venv", "sphinx"})


class _Built(Exception):
    """Raised by the patched ``parse_args``: it carries the parser ``main`` built, and stops ``main``."""

    def __init__(self, parser: argparse.ArgumentParser):
        super().__init__(parser.prog)
        self.parser = parser


def load(tool: str) -> types.ModuleType:
    """The module behind ``tool``: imported by name (a package's ``__main__``), or a script by its
    file, with its folder on ``sys.path`` as when it runs (``benchmarks/`` scripts import their
    siblings by name)."""
    if not tool.endswith(".py"):
        module = importlib.import_module(tool)
        return importlib.import_module(f"{tool}.__main__") if hasattr(module, "__path__") else module
    path = ROOT / tool
    if not path.is_file():
        raise ModuleNotFoundError(f"no script {tool} in the repository")
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    return importlib.import_module(path.stem)


def parser_of(tool: str) -> argparse.ArgumentParser:
    """The argparse parser of ``tool``: its module's ``build_parser()`` where it has one, else the
    parser its ``main`` builds, caught at ``parse_args`` before anything is parsed or run."""
    module = load(tool)
    build = getattr(module, "build_parser", None)
    if build is not None:
        return build()
    original = argparse.ArgumentParser.parse_args

    def caught(self, *args, **kwargs):
        raise _Built(self)

    argparse.ArgumentParser.parse_args = caught
    try:
        module.main([])
    except _Built as built:
        built.parser.prog = f"python {tool}" if tool.endswith(".py") else f"python -m {tool}"
        return built.parser
    finally:
        argparse.ArgumentParser.parse_args = original
    raise RuntimeError(f"{tool}: main() returned without calling parse_args")
