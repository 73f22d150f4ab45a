"""``python -m vs_formation_env.replay RESULTS_DIR --out replay.html``: an evaluation as one HTML page.

    python -m baselines.evaluate --scenario paper_set2 --policy c1 --policy c1_escape --out results/set2
    python -m vs_formation_env.replay results/set2 --out set2.html     # (evaluate also writes replay.html)

The page replays the runs an evaluation recorded (each job's first seed; every seed with
``--figures all``): the centre path, the virtual structure (its centre and the place-holders), the
robots with their bodies, headings and trails, the obstacles with both radii (moving ones move),
collisions, trapped spells and failures with their times; below, F_obj (eq. 39) with its two terms
and ``s`` and ``s'`` over time under a cursor that follows the time slider; a picker of the setting,
seed and policy, two policies side by side on one clock, and each shown run's metrics from
``results.json``. It is one file: the script, the style and the data are inline, and it loads
nothing (no network, no other file).

Records: ``baselines.evaluate`` writes what it recorded beside ``results.json``, as
``records.npz`` (plain arrays, read with ``allow_pickle=False``; run ``k``'s column ``c`` is the
array ``r<k>.<c>``, columns :data:`COLUMNS`) and ``records.json`` (the index: format, version and
one entry per run naming its cell, seed and key). The replay reads only these and ``results.json``
(no second simulation).

Decimation (the page's size cap): the page shows one frame every :data:`FRAME_PERIOD` s of
simulated time (each run's every ``round(FRAME_PERIOD / dt)``-th step, and its last), and the
period grows, the same for every run, so that no run has more than :data:`MAX_FRAMES` frames and
the whole page at most :data:`PAGE_ITEM_FRAMES` item-frames (robots plus moving obstacles, times
frames, summed over the runs): about 60 bytes each, so the data of a page stays under about 4 MB.
Coordinates and angles are rounded to :data:`DECIMALS` decimals (0.1 mm), other quantities to
:data:`DIGITS` significant digits; the curves are sampled at the frames (the PNG figures have every
step), while the events (collisions, trapped spells, failures) are found on every recorded step.

Bad input (a folder without ``results.json`` or records, a ``results.json`` of another schema,
records of another version or inconsistent arrays, an ``--out`` that cannot be written): one line
naming it, exit code 2, nothing written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from importlib import resources

import numpy as np

from .checks import check_int, check_number, shown
from .io import atomic_path, write_json, write_text

#: The ``results.json`` schemas this replay reads: their runs' cells, seeds and metrics (it needs
#: nothing else). ``baselines.evaluate.SCHEMA_VERSION`` must be one of them (a test: the package
#: never imports the tools built on it).
RESULTS_VERSIONS = (4,)
#: The format of ``records.json`` / ``records.npz``.
RECORDS_FORMAT = "vs-formation-records"
RECORDS_VERSION = 1
RECORDS_INDEX, RECORDS_ARRAYS = "records.json", "records.npz"
#: The page's data format (``replay_template.html`` reads it).
PAGE_FORMAT, PAGE_VERSION = "vs-formation-replay", 1

#: Simulated seconds between two frames of the page (20 frames per simulated second).
FRAME_PERIOD = 0.05
#: At most this many frames per run (the frame period grows beyond).
MAX_FRAMES = 2000
#: At most this many item-frames in a page, an item a robot or a moving obstacle.
PAGE_ITEM_FRAMES = 60_000
#: Decimals of the page's positions (m) and angles (rad), and significant digits of the rest.
DECIMALS, DIGITS = 4, 5
#: Points of each centre path in the records.
PATH_POINTS = 400

#: The recorded columns per run: name -> (shape after the time axis T, meaning). N robots, M obstacles.
COLUMNS = {
    "t": ((), "time, s"),
    "pose": (("N", 3), "robot pose (x, y, th), m and rad"),
    "desired_pose": (("N", 3), "place-holder pose (x_di, y_di, th_di), eqs. 3-4"),
    "centre": ((3,), "the virtual structure's centre pose (x0, y0, th0)"),
    "obstacles": (("M", 4), "obstacle (x, y, r, R), m: centre, singular and detection radius"),
    "f_obj": ((), "F_obj (eq. 39), unclipped"),
    "gamma": ((), "F = sum_i Gamma_i, the potential term of F_obj"),
    "tracking": (("N",), "e_i, robot i's tracking term of F_obj"),
    "s": ((), "path parameter s, s"),
    "sdot": ((), "s' of the path law"),
    "collided": (("N",), "robot i in collision during the step"),
    "trapped": (("N",), "robot i trapped (the metrics' test)"),
    "failed": (("N",), "robot i has failed"),
}
_BOOL_COLUMNS = ("collided", "trapped", "failed")


class ReplayError(ValueError):
    """A results folder the replay cannot read, or an output it cannot write (one line)."""


# ---- events ----------------------------------------------------------------------------------
def spells(flags: np.ndarray) -> list[tuple[int, int, int | None]]:
    """``(robot, on, off)`` for every spell of a ``(T, N)`` flag, ordered by ``on`` then robot: the
    step it turns on and the step it turns off again (None: still on at the last step)."""
    flags = np.asarray(flags, dtype=bool)
    before = np.vstack([np.zeros((1, flags.shape[1]), dtype=bool), flags[:-1]])
    out = []
    for k, i in zip(*np.nonzero(flags & ~before), strict=True):
        rest = np.flatnonzero(~flags[k:, i])
        out.append((int(i), int(k), int(k + rest[0]) if rest.size else None))
    return out


# ---- records -----------------------------------------------------------------------------------
def write_records(trajectories: dict, folder: str, results: list[dict] | None = None) -> list[str]:
    """Write ``records.npz`` and ``records.json`` into ``folder`` for ``{(scenario, policy, law, dt,
    perturb): (trajectory arrays, sim, seeds)}`` (what ``baselines.evaluate`` recorded: the arrays of
    :meth:`vs_formation_env.rollout.Trajectory.arrays` with ``envs``); returns the two paths.

    :param results: the runs of ``results.json``: each recorded run is cut at its episode's end (its
        ``duration``; a batch runs on until its last env ends), else every recorded step is kept."""
    durations = {}
    for r in results or []:
        durations[(r["scenario"], r["policy"], r["law"], r["dt"], r["perturb"], r["seed"])] = r["metrics"]["duration"]
    arrays, runs = {}, []
    for (scenario, policy, law, dt, perturb), (traj, sim, seeds) in trajectories.items():
        counts = np.asarray(sim.obstacle_table[1])
        for q, seed in enumerate(seeds):
            env = int(traj["envs"][q])
            sc = sim.scenarios[env]
            key = f"r{len(runs)}"
            t = traj["t"][:, q]
            duration = durations.get((scenario, policy, law, dt, perturb, seed))
            steps = len(t) if duration is None else max(1, int(np.searchsorted(t, duration + 0.5 * dt, side="right")))
            for name in COLUMNS:
                column = traj[name][:steps, q]
                if name == "obstacles":
                    column = column[:, : int(counts[env])]
                arrays[f"{key}.{name}"] = np.ascontiguousarray(column, dtype=bool if name in _BOOL_COLUMNS else float)
            arrays[f"{key}.path"] = np.asarray(sc.path.points(PATH_POINTS), dtype=float)
            runs.append(
                dict(
                    key=key,
                    scenario=scenario,
                    policy=policy,
                    law=law,
                    dt=dt,
                    perturb=perturb,
                    seed=int(seed),
                    n_robots=int(traj["pose"].shape[2]),
                    steps=steps,
                    body_radius=float(sc.body_radius),
                    s_end=float(sc.path.s_end),
                )
            )
    npz, index = os.path.join(folder, RECORDS_ARRAYS), os.path.join(folder, RECORDS_INDEX)
    with atomic_path(npz) as tmp, open(tmp, "wb") as fh:  # whole or not at all, as every output here
        np.savez_compressed(fh, **arrays)
    columns = {name: {"shape": ["T", *shape], "meaning": meaning} for name, (shape, meaning) in COLUMNS.items()}
    columns["path"] = {"shape": [PATH_POINTS, 2], "meaning": "the centre path R0(s) from s = 0 to s_end, m"}
    write_json(index, {"format": RECORDS_FORMAT, "version": RECORDS_VERSION, "columns": columns, "runs": runs})
    return [npz, index]


def read_records(folder: str) -> tuple[list[dict], dict[str, dict[str, np.ndarray]]]:
    """The index entries and ``{key: {column: array}}`` of a results folder's records, checked:
    a ReplayError naming the file and what is wrong."""
    index_path, npz_path = os.path.join(folder, RECORDS_INDEX), os.path.join(folder, RECORDS_ARRAYS)
    if not os.path.isfile(index_path):
        raise ReplayError(
            f"{folder!r} holds no records ({RECORDS_INDEX}): run baselines.evaluate with its figures or --html"
        )
    index = _read_json(index_path)
    if not isinstance(index, dict) or index.get("format") != RECORDS_FORMAT:
        raise ReplayError(f"{index_path}: not a records index (format {RECORDS_FORMAT!r})")
    if index.get("version") != RECORDS_VERSION:
        raise ReplayError(
            f"{index_path}: records version {index.get('version')!r}; this replay reads version {RECORDS_VERSION}"
        )
    runs = index.get("runs")
    if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) for r in runs):
        raise ReplayError(f"{index_path}: 'runs' must be a non-empty list of run entries")
    out = {}
    try:
        with np.load(npz_path, allow_pickle=False) as data:
            for r in runs:
                key = r.get("key")
                out[key] = {c: data[f"{key}.{c}"] for c in (*COLUMNS, "path")}
    except (OSError, KeyError, ValueError) as exc:
        raise ReplayError(f"{npz_path}: not the arrays {RECORDS_INDEX} names ({exc})") from None
    for r in runs:
        _check_run(index_path, npz_path, r, out[r["key"]])
    return runs, out


def _check_run(index_path: str, path: str, entry: dict, a: dict[str, np.ndarray]) -> None:
    """One run's entry of the index (``index_path``) is well formed, and the shapes of its columns
    (in ``path``) agree with each other and with it."""
    key = entry["key"]
    try:
        for name in ("scenario", "policy", "law"):
            if not isinstance(entry.get(name), str):
                raise ValueError(f"{name} must be a string, got {shown(entry.get(name))}")
        check_number("dt", entry.get("dt"), low=0.0, low_open=True)
        for name in ("perturb", "body_radius", "s_end"):
            check_number(name, entry.get(name), low=0.0)
        check_int("seed", entry.get("seed"), low=0)
        steps, n = check_int("steps", entry.get("steps"), low=1), check_int("n_robots", entry.get("n_robots"), low=1)
    except ValueError as exc:
        raise ReplayError(f"{index_path}: run {key}: {exc}") from None
    sizes = {"N": n, "M": a["obstacles"].shape[1] if a["obstacles"].ndim == 3 else -1}
    for name, (shape, _) in COLUMNS.items():
        want = (steps, *(sizes.get(d, d) for d in shape))
        if a[name].shape != want:
            raise ReplayError(f"{path}: {key}.{name} has shape {a[name].shape}, its index says {want}")
        if name not in (*_BOOL_COLUMNS, "f_obj", "gamma") and not np.isfinite(a[name]).all():
            raise ReplayError(f"{path}: {key}.{name} holds a value that is not finite")
    if a["path"].ndim != 2 or a["path"].shape[1] != 2 or not np.isfinite(a["path"]).all():
        raise ReplayError(f"{path}: {key}.path must be finite (K, 2) points")
    if np.any(np.diff(a["t"]) <= 0):
        raise ReplayError(f"{path}: {key}.t must be increasing times")


def _read_json(path: str):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError) as exc:
        raise ReplayError(f"{path}: not readable JSON ({type(exc).__name__})") from None


def read_results(folder: str) -> dict:
    """``results.json`` of ``folder``, of a schema in :data:`RESULTS_VERSIONS` (else a ReplayError)."""
    if not os.path.isdir(folder):
        raise ReplayError(f"results folder {folder!r} does not exist")
    path = os.path.join(folder, "results.json")
    if not os.path.isfile(path):
        raise ReplayError(f"{folder!r} holds no results.json: not an evaluation's results folder")
    data = _read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise ReplayError(f"{path}: not an evaluation's results (no 'runs')")
    if data.get("version") not in RESULTS_VERSIONS:
        raise ReplayError(
            f"{path}: results schema version {data.get('version')!r}; this replay reads versions "
            + ", ".join(map(str, RESULTS_VERSIONS))
        )
    return data


# ---- the page --------------------------------------------------------------------------------
def frame_period(runs: list[tuple[float, float, int]]) -> float:
    """The page's frame period, s, for runs of ``(duration s, dt s, items)`` (items: robots plus
    moving obstacles): :data:`FRAME_PERIOD`, or longer so that no run has more than
    :data:`MAX_FRAMES` frames and the page at most :data:`PAGE_ITEM_FRAMES` item-frames."""
    longest = max(d for d, _, _ in runs)
    total = sum(d * items for d, _, items in runs)
    return max(FRAME_PERIOD, longest / MAX_FRAMES, total / PAGE_ITEM_FRAMES)


def frame_steps(n_steps: int, dt: float, period: float) -> np.ndarray:
    """The steps a run of ``n_steps`` steps of ``dt`` shows at ``period``: every
    ``round(period / dt)``-th (at least 1) from step 0, and its last."""
    stride = max(1, round(period / dt))
    steps = np.arange(0, n_steps, stride)
    return steps if steps[-1] == n_steps - 1 else np.append(steps, n_steps - 1)


def _coords(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), DECIMALS).ravel().tolist()


def _values(a: np.ndarray) -> list:
    return [float(f"{v:.{DIGITS}g}") if math.isfinite(v) else None for v in np.asarray(a, dtype=float).ravel()]


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def page_data(folder: str, name: str | None = None) -> dict:
    """What the page shows of ``folder``'s records and results (see the module docstring); ``name``:
    the folder's name in the page (default: its own)."""
    results = read_results(folder)
    entries, arrays = read_records(folder)
    metrics_of = {}
    for r in results["runs"]:
        if isinstance(r, dict):
            key = (r.get("scenario"), r.get("policy"), r.get("law"), r.get("dt"), r.get("perturb"), r.get("seed"))
            metrics_of[key] = r.get("metrics")
    shown = []  # (entry, arrays, metrics, last step, moving obstacles)
    for e in entries:
        cell = (e["scenario"], e["policy"], e["law"], e["dt"], e["perturb"], e["seed"])
        m = metrics_of.get(cell)
        if not isinstance(m, dict):
            raise ReplayError(
                f"{os.path.join(folder, 'results.json')}: no run of {e['policy']} on {e['scenario']} seed "
                f"{e['seed']} (dt {e['dt']:g}), which {RECORDS_INDEX} records"
            )
        a = arrays[e["key"]]
        last = len(a["t"]) - 1
        xy = a["obstacles"][:, :, :2]
        moving = np.flatnonzero(np.ptp(xy, axis=0).max(axis=1) > 0) if xy.shape[1] else np.zeros(0, dtype=int)
        shown.append((e, a, m, last, moving))
    period = frame_period([(float(a["t"][last]), e["dt"], e["n_robots"] + len(mv)) for e, a, _, last, mv in shown])
    fields: list[dict] = []
    paths: list[np.ndarray] = []
    runs = []
    for e, a, m, last, moving in shown:
        k = frame_steps(last + 1, e["dt"], period)
        field = next((n for n, p in enumerate(paths) if np.array_equal(p, a["path"])), None)  # runs share a field
        if field is None:
            field = len(paths)
            paths.append(a["path"])
            fields.append({"path": _coords(a["path"]), "extent": None})
        _grow_extent(fields[field], a["path"], a)
        t = a["t"]
        static = [n for n in range(a["obstacles"].shape[1]) if n not in set(moving.tolist())]
        events = {}
        for flag in _BOOL_COLUMNS:
            events[flag] = [
                {
                    "robot": i,
                    "t": round(float(t[on]), DECIMALS),
                    "t_end": None if off is None else round(float(t[off]), DECIMALS),
                    "x": round(float(a["pose"][on, i, 0]), DECIMALS),
                    "y": round(float(a["pose"][on, i, 1]), DECIMALS),
                }
                for i, on, off in spells(a[flag])
            ]
        runs.append(
            {
                "scenario": e["scenario"],
                "policy": e["policy"],
                "law": e["law"],
                "dt": e["dt"],
                "perturb": e["perturb"],
                "seed": e["seed"],
                "field": field,
                "n": e["n_robots"],
                "body_radius": e["body_radius"],
                "s_end": e["s_end"],
                "steps": [int(v) for v in k],
                "t": _coords(t[k]),
                "pose": _coords(a["pose"][k]),
                "place": _coords(a["desired_pose"][k]),
                "centre": _coords(a["centre"][k]),
                "obstacles": [_coords(a["obstacles"][0, n]) for n in static],
                "moving": [
                    {"r": float(o[0, 2]), "R": float(o[0, 3]), "xy": _coords(o[k, :2])}
                    for o in (a["obstacles"][:, n] for n in moving)
                ],
                "f_obj": _values(a["f_obj"][k]),
                "gamma": _values(a["gamma"][k]),
                "tracking": _values(a["tracking"][k].sum(axis=1)),
                "s": _values(a["s"][k]),
                "sdot": _values(a["sdot"][k]),
                "events": events,
                "metrics": {key: _json_value(v) for key, v in m.items()},
            }
        )
    return {
        "format": PAGE_FORMAT,
        "version": PAGE_VERSION,
        "folder": name if name is not None else os.path.basename(os.path.abspath(folder)),
        "frame_period": period,
        "decimals": DECIMALS,
        "config": results.get("config", {}),
        "fields": fields,
        "runs": runs,
    }


def _grow_extent(field: dict, path: np.ndarray, a: dict) -> None:
    """The field's drawing extent ``[xmin, xmax, ymin, ymax]``: its path, the obstacles' detection
    discs, the robots and place-holders of every run on it, with a margin of a body and 0.2 m."""
    pts = [path, a["pose"][..., :2].reshape(-1, 2), a["desired_pose"][..., :2].reshape(-1, 2)]
    obst = a["obstacles"].reshape(-1, 4)
    lo = np.min([p.min(axis=0) for p in pts], axis=0)
    hi = np.max([p.max(axis=0) for p in pts], axis=0)
    if len(obst):
        lo = np.minimum(lo, (obst[:, :2] - obst[:, 3:4]).min(axis=0))
        hi = np.maximum(hi, (obst[:, :2] + obst[:, 3:4]).max(axis=0))
    lo, hi = lo - 0.4, hi + 0.4
    if field["extent"] is not None:
        old = field["extent"]
        lo, hi = np.minimum(lo, [old[0], old[2]]), np.maximum(hi, [old[1], old[3]])
    field["extent"] = [round(float(lo[0]), 3), round(float(hi[0]), 3), round(float(lo[1]), 3), round(float(hi[1]), 3)]


#: Where the template takes the data (inside a ``<script type="application/json">``).
DATA_MARK = "__REPLAY_DATA__"


def build_page(folder: str, name: str | None = None) -> str:
    """The replay page of ``folder`` as HTML text (the template with the data inline); ``name`` as
    for :func:`page_data`."""
    data = json.dumps(page_data(folder, name), separators=(",", ":"), allow_nan=False)
    template = resources.files(__package__).joinpath("replay_template.html").read_text(encoding="utf-8")
    # "<" escaped as JSON's \u003c: no text of the data can close the script element
    return template.replace(DATA_MARK, data.replace("<", "\\u003c"), 1)


def write_replay(folder: str, out: str, name: str | None = None) -> int:
    """Write the replay page of ``folder`` to ``out`` (atomically); returns its size, bytes. ``name``
    as for :func:`page_data` (an evaluation writes the page in a temporary folder it then renames)."""
    page = build_page(folder, name)
    write_text(out, page)
    return len(page.encode("utf-8"))


def check_out(out: str) -> None:
    """``--out`` can be written: not a folder, and its folder exists and is writable."""
    if os.path.isdir(out):
        raise ReplayError(f"--out {out!r} is a folder; name the page's file, e.g. {os.path.join(out, 'replay.html')}")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK | os.X_OK):
        raise ReplayError(f"--out {out!r}: its folder {parent!r} does not exist or is not writable")


def main(argv=None) -> int:
    """The CLI: exit code 0, or 2 with one line for bad input (nothing written)."""
    ap = argparse.ArgumentParser(
        prog="python -m vs_formation_env.replay",
        description="An evaluation's recorded runs as one self-contained HTML page.",
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("results", metavar="RESULTS_DIR", help="a baselines.evaluate (or train.evaluate) output folder")
    ap.add_argument("--out", help="the page to write (default: RESULTS_DIR/replay.html)")
    args = ap.parse_args(argv)
    out = args.out if args.out is not None else os.path.join(args.results, "replay.html")
    try:
        page = build_page(args.results)  # every check of the folder first: nothing is written on bad input
        check_out(out)
        write_text(out, page)
    except ReplayError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({len(page.encode('utf-8')) / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
