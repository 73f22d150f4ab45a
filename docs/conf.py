"""Sphinx configuration of the documentation site.

The stack is Sphinx with MyST-Parser and the Furo theme: it is what Farama's projects
(Gymnasium, PettingZoo) use, our pages were Markdown already and stay so (MyST reads them as
they are, and GitHub still renders each one), and autodoc builds the API reference from the
docstrings. Build it with one command, warnings as errors (``pip install -e ".[docs]"`` first)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The internal link check is Sphinx's own: MyST gives every heading down to level 3 an anchor
(``myst_heading_anchors``), and a link to a missing page, file or anchor is a warning, so with
``-W`` a build fails on it. A page left out of every toctree is a warning too, so every page is
reachable from the index. ``tests/test_docs.py`` checks the same links and the README's without
Sphinx.
"""

from __future__ import annotations

import os
import pathlib
import re
import sys

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(HERE / "_ext")]  # the package, tests.golden and benchmarks/ (clis)

import clis  # noqa: E402

import vs_formation_env  # noqa: E402

project = "vs-formation-env"
author = "The vs-formation-env authors"
copyright = "2026, the vs-formation-env authors"
release = version = vs_formation_env.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "_ext"]
root_doc = "index"

myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]

# The API reference: members in source order, the signature's types in the description.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_inherit_docstrings = False  # our own docstrings only, never a base class's (Gymnasium's, SB3's)
# stable_baselines3 (the SB3 VecEnv's base) and torch are in the train extra, not the docs extra
autodoc_mock_imports = ["stable_baselines3", "torch"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = f"vs-formation-env {release}"

#: Pages other work is writing: the index's toctree lists them, and until a page exists its entry
#: is left out of the build (said once), so the site builds before and after it lands.
PLANNED = ("suite", "replay")


def _leave_out_unwritten(app, docname, source):
    if docname != "index":
        return
    for name in PLANNED:
        if not (HERE / f"{name}.md").exists():
            print(f"docs: {name}.md is not written yet; the index leaves it out")
            source[0] = source[0].replace(f"\n{name}\n", "\n", 1)


class CliHelp(SphinxDirective):
    """``{cli-help} TOOL``: the ``--help`` text of a command-line tool (a module, or a script's path
    from the repository's root; see ``clis.load``), from its own parser, 100 columns wide."""

    required_arguments = 1

    def run(self):
        os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal's width
        text = clis.parser_of(self.arguments[0]).format_help()
        return [nodes.literal_block(text, text, language="text")]


def _markdown_headings(app, what, name, obj, options, lines):
    """The env docstrings follow PettingZoo's convention of Markdown headings (``## Description``);
    reST shows each as a rubric, followed by a blank line."""
    out = []
    for line in lines:
        m = re.fullmatch(r"(\s*)#{1,6} (.+)", line)
        out += [f"{m.group(1)}.. rubric:: {m.group(2)}", ""] if m else [line]
    lines[:] = out


def setup(app):
    app.add_directive("cli-help", CliHelp)
    app.connect("source-read", _leave_out_unwritten)
    app.connect("autodoc-process-docstring", _markdown_headings)
    return {"parallel_read_safe": True}
