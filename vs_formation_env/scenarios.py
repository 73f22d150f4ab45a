"""Named scenarios (the paper's sets 1-3), TOML files, and seeded random obstacle fields.

``get_scenario(name, **overrides)`` is the one entry point: a registered name
(:data:`SCENARIOS`), a path to a ``.toml`` file, or a random-field name
``random_<level>_<split>_<seed>`` such as ``random_medium_test_1000003``.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import fields, paths, streams
from .checks import shown
from .config import Obstacle, Scenario, check_choice, check_int, check_number

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


# ---- formations ---------------------------------------------------------------------------
def line_formation(n: int, spacing: float = 1.2) -> tuple:
    """``n`` robots side by side across the path, centred, ``spacing`` apart (m)."""
    n = check_int("n_robots", n, low=1)
    return tuple((0.0, spacing * ((n - 1) / 2 - i)) for i in range(n))


def polygon_formation(n: int, radius: float = 0.6) -> tuple:
    """``n`` robots on a circle of ``radius`` (m), the first one ahead of the centre."""
    n = check_int("n_robots", n, low=1)
    if n == 1:
        return ((0.0, 0.0),)
    return tuple((radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n)) for i in range(n))


#: The paper's set 1 triangle [choice, signs lost]: two robots beside the centre, one behind.
TRIANGLE = ((0.0, 0.6), (0.0, -0.6), (-0.6, 0.0))
#: Set 3's four-robot formation [choice]: a diamond.
DIAMOND = ((0.6, 0.0), (0.0, 0.6), (-0.6, 0.0), (0.0, -0.6))
#: Set 3's two-robot formation [choice]: side by side.
PAIR = ((0.0, 0.6), (0.0, -0.6))


def team_offsets(n: int) -> tuple:
    """The formation offsets ``(x_i, y_i)`` of a team of ``n`` robots (the virtual structure's
    place-holders, eq. 3): set 3's pair (2), triangle (3) and diamond (4), and beyond those
    :func:`polygon_formation` of the same 0.6 m radius. The random fields and set 3 use it."""
    n = check_int("n_robots", n, low=1)
    return {2: PAIR, 3: TRIANGLE, 4: DIAMOND}.get(n) or polygon_formation(n, 0.6)


SMALL = dict(r=0.2, R=0.3)
LARGE = dict(r=0.5, R=0.8)


def _overridable(build: Callable[..., Scenario]) -> Callable[..., Scenario]:
    """Let a scenario builder take any :class:`Scenario` field as a keyword override.

    Keywords that are the builder's own parameters go to it; the rest are applied
    once, here, to what it built (``Scenario.replace`` rejects unknown names).
    """
    own = set(inspect.signature(build).parameters)

    @functools.wraps(build)
    def with_overrides(*args, **kwargs) -> Scenario:
        mine = {k: kwargs.pop(k) for k in list(kwargs) if k in own}
        sc = build(*args, **mine)
        return sc.replace(**kwargs) if kwargs else sc

    with_overrides.__doc__ = (build.__doc__ or "") + "\n\n    Any other keyword is a Scenario field override."
    return with_overrides


# ---- the paper's scenarios ----------------------------------------------------------------
@_overridable
def paper_set1() -> Scenario:
    """Set 1: three robots in a triangle along the line-arc-arc-line path, two small
    obstacles, law P1 with alpha = 1 (the paper's C1 setting). 4 m x 4 m."""
    return Scenario(
        name="paper_set1",
        path=paths.paper_set1(),
        offsets=TRIANGLE,
        obstacles=(Obstacle(-1.0, 0.2, **SMALL), Obstacle(1.0, -1.9, **SMALL)),
        path_law="P1",
        alpha=1.0,
        workspace=(-2.5, 2.5, -2.5, 2.5),
        description="Paper set 1 (Figs. 7-11): C1 vs C2 on the line-arc-arc-line path.",
    )


@_overridable
def paper_set2(path_law: str = "P2") -> Scenario:
    """Set 2: set 1 plus a large obstacle on the path at (1, -1) that leaves a narrow
    gap to (1, -1.9). ``path_law`` P1 or P2 (default P2, with k = 1 unless overridden)."""
    check_choice("path_law", path_law, ("P1", "P2"))
    base = paper_set1()
    return base.replace(
        name="paper_set2",
        path_law=path_law,
        obstacles=base.obstacles + (Obstacle(1.0, -1.0, **LARGE),),
        description="Paper set 2 (Figs. 12-14): C1-P1 vs C1-P2 at a large obstacle.",
    )


@_overridable
def paper_set3(n_robots: int = 3) -> Scenario:
    """Set 3: the S-shaped path (10 m x 10 m), four obstacles, law P2; ``n_robots``
    2 (side by side), 3 (triangle) or 4 (diamond)."""
    n_robots = check_choice("n_robots", n_robots, (2, 3, 4))
    offsets = team_offsets(n_robots)
    return Scenario(
        name=f"paper_set3_n{n_robots}",
        path=paths.paper_set3(),
        offsets=offsets,
        obstacles=(
            Obstacle(4.0, -3.5, **SMALL),
            Obstacle(1.7, 0.5, **SMALL),
            Obstacle(2.0, 0.5, **SMALL),
            Obstacle(-2.0, 3.0, **LARGE),
        ),
        path_law="P2",
        workspace=(-5.0, 5.0, -5.0, 5.0),
        description=f"Paper set 3 (Figs. 15-17): C1-P2 with {n_robots} robots on the S path.",
    )


# ---- random obstacle fields ---------------------------------------------------------------
@dataclass(frozen=True)
class Level:
    """A difficulty level of the random-field suite."""

    n_robots: int
    n_obstacles: int
    n_moves: int
    large_fraction: float
    gap: tuple  # range of obstacle-centre distance from the path, m
    #: share of the obstacles that swing across the path (beyond the paper)
    moving_fraction: float = 0.0
    #: scenario fields beyond the paper that the level sets (sensing, actuation)
    world: tuple = ()


#: The world of the ``dynamic`` level: sensing with range and noise, which C1 senses too, and a
#: slow, noisy actuator.
DYNAMIC_WORLD = (
    ("sensing_range", 2.0),
    ("sensing_noise", 0.02),
    ("c1_sensing", "sensed"),
    ("actuation_delay", 2),
    ("actuation_noise_mul", 0.05),
)
#: Swing of a moving obstacle of the random fields: amplitude across the path (m), period (s).
SWING_AMPLITUDE, SWING_PERIOD = (0.3, 0.8), (6.0, 15.0)

LEVELS = {
    "easy": Level(n_robots=3, n_obstacles=3, n_moves=3, large_fraction=0.0, gap=(0.5, 1.2)),
    "medium": Level(n_robots=3, n_obstacles=6, n_moves=4, large_fraction=0.25, gap=(0.3, 1.0)),
    "hard": Level(n_robots=4, n_obstacles=10, n_moves=5, large_fraction=0.3, gap=(0.0, 0.9)),
    "dynamic": Level(
        n_robots=3,
        n_obstacles=6,
        n_moves=4,
        large_fraction=0.25,
        gap=(0.3, 1.0),
        moving_fraction=0.5,
        world=DYNAMIC_WORLD,
    ),
}

#: The largest team a random field takes (``n_robots``): on the 0.6 m circle of :func:`team_offsets`
#: eight robots stand 0.46 m from their neighbours, outside each other's detection radius (0.3 m),
#: and the field's start clearance (1.5 m beyond an obstacle's R) still holds the team.
MAX_TEAM = 8

#: Seeds of the random-field suite: training [0, 1e6), testing [1e6, 2e6), validation [2e6, 3e6); disjoint.
SPLITS = {"train": (0, 1_000_000), "test": (1_000_000, 2_000_000), "val": (2_000_000, 3_000_000)}
#: The documented test seeds learned policies are compared on (per level).
TEST_SEEDS = tuple(range(1_000_000, 1_000_100))
#: The validation seeds (per level): for tuning and checkpoint selection, never for the reported result.
VALIDATION_SEEDS = tuple(range(2_000_000, 2_000_100))


@_overridable
def random_field(level: str = "medium", seed: int = 0, split: str = "train", n_robots: int | None = None) -> Scenario:
    """A seeded random task: a random line/arc path, random obstacles beside it.

    The same ``(level, seed)`` always gives the same scenario; ``seed`` must lie
    in the ``split``'s range (:data:`SPLITS`), so train and test never overlap.
    Obstacles never cover the robots' start or the first two seconds of path.
    In the ``dynamic`` level a share of the obstacles swing across the path
    (amplitude :data:`SWING_AMPLITUDE`, period :data:`SWING_PERIOD`, random phase),
    and the level's :data:`DYNAMIC_WORLD` options are on.

    ``n_robots`` (default: the level's) sets the team size, in the formation of
    :func:`team_offsets`; the field is the same for any team size (the draws do not depend on it),
    so a policy can be tested on teams it was not trained with on the same fields.
    """
    check_choice("level", level, tuple(LEVELS))
    team = LEVELS[level].n_robots if n_robots is None else check_int("n_robots", n_robots, low=1, high=MAX_TEAM)
    check_choice("split", split, tuple(SPLITS))
    lo, hi = SPLITS[split]
    seed = check_int("seed", seed, low=lo, high=hi - 1)
    path, obstacles = _draw(level, seed)
    offsets = team_offsets(team)
    return Scenario(
        name=f"random_{level}_{split}_{seed}",
        path=path,
        offsets=offsets,
        obstacles=tuple(obstacles),
        path_law="P2",
        description=f"Random field, level {level}, {split} seed {seed}.",
        meta=dict(suite="random", level=level, split=split, seed=seed),
        **dict(LEVELS[level].world),
    )


def level_row(level: str) -> np.ndarray:
    """The numbers of level ``level`` as :func:`.fields.draw_field` takes them."""
    lv = LEVELS[level]
    return np.array(
        [lv.n_moves, lv.n_obstacles, lv.large_fraction, *lv.gap, lv.moving_fraction, *SWING_AMPLITUDE, *SWING_PERIOD],
        dtype=np.float64,
    )


def _draw(level: str, seed: int) -> tuple[paths.Path, list[Obstacle]]:
    """The path and obstacles of field ``seed`` of ``level`` (:mod:`.fields` draws them)."""
    lv = LEVELS[level]
    st = np.empty(streams.N_WORDS, dtype=np.uint64)
    streams.seed_pair(seed, list(LEVELS).index(level), st)
    kinds, sizes, angles = (np.zeros(lv.n_moves + 1, dtype) for dtype in (np.int64, np.float64, np.float64))
    table = np.zeros((lv.n_moves + 1, paths.ROW))
    rows = np.zeros((lv.n_obstacles, fields.N_FIELD_COLS))
    _, kept = fields.draw_field(st, level_row(level), kinds, sizes, angles, table, rows)
    moves = [
        ("line", float(sizes[m])) if kinds[m] == paths.LINE else ("arc", float(sizes[m]), float(angles[m]))
        for m in range(lv.n_moves + 1)
    ]
    path = paths.piecewise((0.0, 0.0), 0.0, moves, fields.FIELD_SPEED)
    obstacles = [  # a static obstacle's row has zeros in the swing's columns, the Obstacle defaults
        Obstacle(
            *(float(v) for v in row[: fields.F_BIG_R + 1]),
            ax=float(row[fields.F_AX]),
            ay=float(row[fields.F_AY]),
            period=float(row[fields.F_PERIOD]),
            phase=float(row[fields.F_PHASE]),
        )
        for row in rows[:kept]
    ]
    return path, obstacles


def swinging(o: Obstacle, path: paths.Path, amplitude: float, period: float, phase: float) -> Obstacle:
    """``o`` swinging across ``path`` at the path's point nearest to it: amplitude ``amplitude`` m
    along the line from that point through ``o``'s centre (the path's normal where ``o`` lies on
    the path), period ``period`` s, phase ``phase`` rad (the dynamic level's moving obstacles, and
    the task suite's obstacle-speed axis)."""
    ux, uy = fields.across_path(path.table, path.n_segments, path.s_end, o.x, o.y)
    across = np.array([ux, uy])
    return Obstacle(
        o.x,
        o.y,
        o.r,
        o.R,
        ax=float(across[0] * amplitude),
        ay=float(across[1] * amplitude),
        period=float(period),
        phase=float(phase),
    )


def check_team_sizes(team_sizes) -> tuple[int, ...]:
    """``team_sizes`` as a tuple of distinct team sizes in ``[1, MAX_TEAM]``, or a ValueError."""
    if isinstance(team_sizes, (str, bytes)) or not hasattr(team_sizes, "__iter__"):
        raise ValueError(f"team_sizes must be a list of team sizes, e.g. (2, 3, 4), got {shown(team_sizes)}")
    sizes = tuple(check_int("team_sizes", k, low=1, high=MAX_TEAM) for k in team_sizes)
    if not sizes or len(set(sizes)) != len(sizes):
        raise ValueError(f"team_sizes must be distinct team sizes, at least one, got {shown(team_sizes)}")
    return sizes


#: The parts of a random field's Scenario that differ from seed to seed and that an override may replace.
FIELD_PARTS = frozenset({"path", "obstacles", "offsets"})


class FieldDraws(NamedTuple):
    """What the simulator's compiled reset needs to draw a :class:`RandomFieldSampler`'s fields."""

    level_index: int  #: the level's place in :data:`LEVELS` (the second word of a field's seed)
    level: np.ndarray  #: :func:`level_row`
    lo: int  #: the split's seeds are ``[lo, hi)``
    hi: int
    #: a field of the sampler: every setting of its Scenario but the path, its end ``s_end``, the
    #: obstacles and whether one moves is the same for every field
    template: Scenario


class RandomFieldSampler:
    """A ``rng -> Scenario`` callable for :class:`FormationSim`: each reset draws a seed of the
    split from the env's generator and builds that random field. A plain class, so envs over a
    random suite pickle (for subprocess vector envs and Ray workers)."""

    def __init__(self, level: str = "medium", split: str = "train", **overrides):
        check_choice("level", level, tuple(LEVELS))
        self.lo, self.hi = SPLITS[check_choice("split", split, tuple(SPLITS))]
        self.level, self.split, self.overrides = level, split, dict(overrides)
        template = random_field(level, self.lo, split, **overrides)  # validates the overrides up front
        mine = type(self).__call__ is RandomFieldSampler.__call__ and type(self).scenario is RandomFieldSampler.scenario
        self._draws = (
            None
            if FIELD_PARTS & set(self.overrides) or not mine
            else FieldDraws(list(LEVELS).index(level), level_row(level), self.lo, self.hi, template)
        )

    def __call__(self, rng: np.random.Generator) -> Scenario:
        return self.scenario(int(rng.integers(self.lo, self.hi)))

    def scenario(self, seed: int) -> Scenario:
        """The field of seed ``seed`` (what a reset that drew ``seed`` loads)."""
        return random_field(self.level, seed, self.split, **self.overrides)

    def compiled_fields(self) -> FieldDraws | None:
        """How the simulator draws this sampler's fields in compiled code (:mod:`.fields`), for a
        batch at once and without a ``Scenario`` per env; None when an override replaces a part of
        the field (its path, obstacles or offsets), which only :meth:`scenario` builds, or when a
        subclass draws its own way (its ``__call__`` or ``scenario``)."""
        return self._draws

    def __repr__(self) -> str:
        return f"RandomFieldSampler({self.level!r}, {self.split!r}, **{self.overrides!r})"


class FieldMixture:
    """A ``rng -> Scenario`` callable that draws each reset's field from one of several random-field
    pools, picked by weight: for oversampling the fields where a controller struggles, and for a
    curriculum over levels (change :attr:`weights` as training goes on; the next resets follow).

    :param pools: ``(level, seeds)`` pairs of one split; ``seeds`` None is the whole split, else a
        list of its seeds (e.g. the training fields where C1 left a robot trapped).
    :param weights: one non-negative weight per pool, not all zero (relative: they need not sum to 1).

    Every level must have the same number of robots (a simulator's N is fixed). A plain class, so
    envs over it pickle.
    """

    def __init__(self, pools, weights, split: str = "train", **overrides):
        self.split = check_choice("split", split, tuple(SPLITS))
        self.lo, self.hi = SPLITS[split]
        if not isinstance(pools, (list, tuple)) or not pools:
            raise ValueError("pools must be a non-empty list of (level, seeds) pairs")
        self.pools = []
        for pool in pools:
            if not isinstance(pool, (list, tuple)) or len(pool) != 2:
                raise ValueError(f"each pool must be a (level, seeds) pair, got {pool!r}")
            level, seeds = pool
            check_choice("level", level, tuple(LEVELS))
            if seeds is not None:
                if not isinstance(seeds, (list, tuple, range, np.ndarray)):
                    raise ValueError(f"the seeds of pool {level!r} must be a list of seeds or None, got {seeds!r}")
                seeds = tuple(check_int("seeds", v, low=self.lo, high=self.hi - 1) for v in seeds)
                if not seeds:
                    raise ValueError(f"the seeds of pool {level!r} must not be empty (None is the whole split)")
            self.pools.append((level, seeds))
        robots = {LEVELS[level].n_robots for level, _ in self.pools}
        if len(robots) > 1:
            raise ValueError(f"every level of a mixture must have the same number of robots, got {sorted(robots)}")
        self.overrides = dict(overrides)
        for level, _ in self.pools:
            random_field(level, self.lo, split, **overrides)  # validate the overrides once, up front
        self.weights = weights

    @property
    def weights(self) -> tuple[float, ...]:
        """The pools' weights (settable: the next resets draw by the new ones)."""
        return self._weights

    @weights.setter
    def weights(self, weights) -> None:
        if not isinstance(weights, (list, tuple, np.ndarray)):
            raise ValueError(f"weights must be a list of {len(self.pools)} non-negative numbers, got {weights!r}")
        w = tuple(check_number("weights", v, low=0.0) for v in weights)
        if len(w) != len(self.pools) or not any(w):
            raise ValueError(f"weights must be {len(self.pools)} non-negative numbers, not all zero; got {w}")
        top = max(w)
        scaled = [v / top for v in w]  # scaled first, so that no sum overflows
        self._weights = w
        self._cumulative = np.cumsum(scaled) / sum(scaled)

    def __call__(self, rng: np.random.Generator) -> Scenario:
        k = min(int(np.searchsorted(self._cumulative, rng.random(), side="right")), len(self.pools) - 1)
        level, seeds = self.pools[k]
        seed = int(rng.integers(self.lo, self.hi)) if seeds is None else seeds[int(rng.integers(len(seeds)))]
        return random_field(level, seed, self.split, **self.overrides)

    def __repr__(self) -> str:
        pools = [(level, None if seeds is None else f"{len(seeds)} seeds") for level, seeds in self.pools]
        return f"FieldMixture({pools}, weights={self.weights}, split={self.split!r})"


def random_field_sampler(level: str = "medium", split: str = "train", **overrides) -> RandomFieldSampler:
    """The sampler of ``random_<level>_<split>``: see :class:`RandomFieldSampler`."""
    return RandomFieldSampler(level, split, **overrides)


# ---- lookup -------------------------------------------------------------------------------
def _paper_set2_under(law: str) -> Callable[..., Scenario]:
    """``paper_set2_p1`` or ``_p2``: set 2 under ``law`` by name, so a ``path_law`` given must be
    that law (a ValueError otherwise: a run labelled P1 never runs P2; name ``paper_set2`` for it)."""
    name = f"paper_set2_{law.lower()}"

    def build(**kw) -> Scenario:
        given = kw.pop("path_law", law)
        if given != law:
            raise ValueError(
                f"scenario {name!r} fixes path_law {law!r} (its name says so), got path_law {given!r}; "
                f"for another law name paper_set2 (--scenario paper_set2 --law {given})"
            )
        return paper_set2(law, **{"name": name, **kw})

    return build


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper_set1": paper_set1,
    "paper_set2": paper_set2,
    # the two laws of set 2 under names of their own, so that they can be compared in one run
    "paper_set2_p1": _paper_set2_under("P1"),
    "paper_set2_p2": _paper_set2_under("P2"),
    # set 2 under P2 with the path-law gain k = 10 (default 1): the row of the paper-claims report
    "paper_set2_k10": lambda **kw: paper_set2(**{"name": "paper_set2_k10", "k": 10.0, **kw}),
    "paper_set3": paper_set3,
    "paper_set3_n2": lambda **kw: paper_set3(2, **kw),
    "paper_set3_n3": lambda **kw: paper_set3(3, **kw),
    "paper_set3_n4": lambda **kw: paper_set3(4, **kw),
}


#: The largest scenario file read, bytes (a spline of some 40,000 waypoints).
MAX_TOML_BYTES = 1 << 20


def load_toml(path: str | os.PathLike, **overrides) -> Scenario:
    """A scenario from a TOML file (parsed with the standard safe loader).

    The file holds :class:`Scenario` fields at top level, ``[path]`` as a path
    spec table (see :func:`vs_formation_env.paths.make_path`) and
    ``[[obstacles]]`` tables of ``x, y, r, R``.
    """
    where = f"scenario file {os.fspath(path)!r}"
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{where} is not a regular file")
        if info.st_size > MAX_TOML_BYTES:
            raise ValueError(f"{where} is {info.st_size} bytes; scenario files may hold at most {MAX_TOML_BYTES}")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_TOML_BYTES + 1)
        if len(raw) > MAX_TOML_BYTES:  # it grew since the stat
            raise ValueError(f"{where} holds more than {MAX_TOML_BYTES} bytes")
        data = tomllib.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise ValueError(f"{where} cannot be read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{where} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where} is not valid TOML: {exc}") from None
    except RecursionError:  # the parser recurses into each nested array or inline table
        raise ValueError(f"{where} nests arrays or tables too deeply to read") from None
    data.setdefault("name", os.path.splitext(os.path.basename(os.fspath(path)))[0])
    try:
        sc = Scenario.from_dict(data)
    except ValueError as exc:  # the field's own message, with the file it came from
        raise ValueError(f"{where}: {exc}") from None
    return sc.replace(**overrides) if overrides else sc


class RandomName(NamedTuple):
    """A parsed random-field name: ``random_<level>_<split>`` (a suite: ``seed`` is None) or
    ``random_<level>_<split>_<seed>`` (one field)."""

    level: str
    split: str
    seed: int | None


def parse_random_name(name) -> RandomName | None:
    """The parts of a random-field name, or None when ``name`` is not of that form (the one parser of
    such names).

    :raises ValueError: for a ``random_...`` name whose level or split is unknown, with the closest
        known name."""
    if not isinstance(name, str):
        return None
    parts = name.split("_")
    if len(parts) not in (3, 4) or parts[0] != "random":
        return None
    if parts[1] not in LEVELS or parts[2] not in SPLITS:
        raise _bad_random_name(name, parts)
    if len(parts) == 3:
        return RandomName(parts[1], parts[2], None)
    return RandomName(parts[1], parts[2], int(parts[3])) if parts[3].isdigit() else None


def _bad_random_name(name: str, parts: list[str]) -> ValueError:
    """The error for ``random_<level>_<split>[_<seed>]`` with an unknown level or split, with the
    name spelt right when each bad part is close to a known one."""
    problems, fixed = [], list(parts)
    for q, (what, known) in ((1, ("level", LEVELS)), (2, ("split", SPLITS))):
        if parts[q] not in known:
            problems.append(f"{what} must be one of {', '.join(known)}; got {parts[q]!r}")
            close = difflib.get_close_matches(parts[q], list(known), n=1)
            fixed[q] = close[0] if close else None
    hint = f" (did you mean {'_'.join(fixed)!r}?)" if None not in fixed else ""
    return ValueError(f"unknown scenario {name!r}: {'; '.join(problems)}{hint}")


def _named() -> list[str]:
    """The registered names and the random-field suite names."""
    return list(SCENARIOS) + [f"random_{lv}_{sp}" for lv in LEVELS for sp in SPLITS]


def known_names() -> list[str]:
    """Every name form :func:`get_scenario_source` accepts, for error messages."""
    return _named() + [f"random_<{'|'.join(LEVELS)}>_<{'|'.join(SPLITS)}>_<seed>", "<file>.toml"]


def _unknown(name: str) -> ValueError:
    close = difflib.get_close_matches(name, _named(), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"unknown scenario {name!r}{hint}; known: {', '.join(known_names())}")


def _canonical(name):
    """A scenario name in any case (``Paper_Set1``) as the registered one; files keep their case."""
    if isinstance(name, str) and not name.endswith(".toml") and name != name.lower():
        low = name.lower()
        if low in SCENARIOS or low.startswith("random_"):
            return low
    return name


def get_scenario(name: str | Scenario, **overrides) -> Scenario:
    """A scenario by registered name (in any case), TOML file path, or ``random_<level>_<split>_<seed>``."""
    name = _canonical(name)
    if isinstance(name, Scenario):
        return name.replace(**overrides) if overrides else name
    if not isinstance(name, str):
        raise ValueError(f"scenario must be a name or a Scenario, got {name!r}")
    if name in SCENARIOS:
        return SCENARIOS[name](**overrides)
    if name.endswith(".toml"):
        return load_toml(name, **overrides)
    parsed = parse_random_name(name)
    if parsed is not None and parsed.seed is not None:
        return random_field(parsed.level, parsed.seed, parsed.split, **overrides)
    if parsed is not None:
        raise ValueError(
            f"scenario {name!r} is a suite (a new field per reset); give one field as "
            f"{name}_<seed>, or use get_scenario_source"
        )
    raise _unknown(name)


def get_scenario_source(name, **overrides):
    """A :class:`Scenario`, or for ``random_<level>_<split>`` a sampler drawing a new field per reset."""
    name = _canonical(name)
    parsed = parse_random_name(name)
    if parsed is not None and parsed.seed is None:
        return random_field_sampler(parsed.level, parsed.split, **overrides)
    if callable(name) and not isinstance(name, Scenario):
        return name
    return get_scenario(name, **overrides)
