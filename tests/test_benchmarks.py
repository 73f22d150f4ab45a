"""``benchmarks/run.py``: the pairing arithmetic, and the speed table of docs/speed.md is its output."""

from __future__ import annotations

import json
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import run as module

    return module


def test_paired_blocks_give_medians_and_the_ratio_range(run):
    ours, theirs = iter([10.0, 30.0, 20.0]), iter([5.0, 10.0, 20.0])
    row = run.paired(lambda: next(ours), lambda: next(theirs), 3)
    assert row["ours"] == 20.0 and row["peer"] == 10.0
    assert row["ratio"] == 2.0 and row["ratio_range"] == [1.0, 3.0] and row["blocks"] == 3


def test_the_speed_page_s_table_is_the_rendering_of_results_json(run):
    results = json.loads((ROOT / "benchmarks" / "results.json").read_text())
    page = (ROOT / "docs" / "speed.md").read_text()
    block = page.split(run.START, 1)[1].split(run.END, 1)[0]
    assert block == "\n" + run.render(results)
    assert {row["what"] for row in results["figures"]} >= {"one ParallelEnv (N = 3, 3 obstacles)"}


def test_a_missing_peer_is_a_skipped_row_not_a_number(run):
    results = {
        "date": "2026-01-01",
        "quick": True,
        "machine": {"cpus": 2, "platform": "x86_64", "python": "3.11", "numba": "0.68"},
        "figures": [{"what": "one ParallelEnv", "skipped": "mpe2 not installed"}],
    }
    text = run.render(results)
    assert "--quick" in text and "| one ParallelEnv | skipped: mpe2 not installed | | |" in text


def test_only_a_full_run_with_every_peer_replaces_the_committed_results(run):
    measured, skipped = {"what": "a", "ours": 1.0}, {"what": "b", "skipped": "vmas not installed"}
    assert run.results_path(False, [measured]) == run.RESULTS == ROOT / "benchmarks" / "results.json"
    assert run.results_path(True, [measured]) == run.SCRATCH  # --quick
    assert run.results_path(False, [measured, skipped]) == run.SCRATCH  # a peer missing
    ignored = (ROOT / ".gitignore").read_text().splitlines()
    assert str(run.SCRATCH.relative_to(ROOT)) in ignored
