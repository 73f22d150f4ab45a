"""Frozen, validated configuration: obstacles and the scenario (a task, as data).

A :class:`Scenario` is everything that defines a formation task: the centre
path, the formation offsets, the obstacles, the path-parameter law, the robot
limits and the simulation options. It is flat so any field can be overridden
by keyword (``scenario.replace(dt=0.05, path_law="P1")``). Validation lives
here, in one place (each value by the checks of :mod:`.checks`, named here too): a
bad value raises ``ValueError`` naming the field and what is allowed, and no
half-built object exists. A scenario whose robots would start in collision (two
place-holders within a robot's collision distance, or one within an obstacle's)
is refused: in the paper's model a collision is the failure itself, so such a
task has failed before its first step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .checks import (
    SMALL_ARRAY as SMALL_ARRAY,
)
from .checks import (
    all_finite as all_finite,
)
from .checks import (
    check_bool as check_bool,
)
from .checks import (
    check_choice,
    check_int,
    check_number,
    real_array,
    reject_unknown,
    shown,
)
from .disturbances import swing_omega
from .formation import LAW_CODES, centre_frame, place_holder
from .paths import Path, make_path
from .potential import in_singular_region

#: Names of the path-parameter laws (eqs. 14-20), from the kernels' one table.
PATH_LAWS = tuple(LAW_CODES)


def law_choice(text: str) -> str:
    """``text`` as the one of :data:`PATH_LAWS` it names ignoring case (``p2`` -> ``P2``), else
    ``text`` unchanged, for argparse's ``type=`` before its ``choices=`` check."""
    for law in PATH_LAWS:
        if text.lower() == law.lower():
            return law
    return text


LAW_FORMS = ("normalised", "literal")
COLLISION_MODELS = ("paper", "body")


#: Bounds of positions (offsets, obstacle centres and the workspace) and of obstacle radii, m.
MAX_COORD = 1e5
MAX_OFFSET = 1e3
MAX_RADIUS = 1e4
#: Bounds of an obstacle's motion (:mod:`.disturbances`): drift and oscillation speed, m/s; period, s.
MAX_OBSTACLE_SPEED = 100.0
MIN_PERIOD, MAX_PERIOD = 1e-3, 1e6
_OBSTACLE_KEYS = ("x", "y", "r", "R", "vx", "vy", "ax", "ay", "period", "phase")


@dataclass(frozen=True)
class Obstacle:
    """A round obstacle (eq. 5), static unless given a motion.

    :param x: centre x at ``t = 0``, m.
    :param y: centre y at ``t = 0``, m.
    :param r: singular radius ``r`` (Gamma is infinite at ``d = r``), m, > 0.
    :param R: detection radius ``R > r`` (Gamma = 0 beyond it), m.
    :param vx: drift velocity x, m/s (0: none).
    :param vy: drift velocity y, m/s.
    :param ax: oscillation amplitude along x, m (0: none).
    :param ay: oscillation amplitude along y, m.
    :param period: oscillation period ``T``, s (required with an amplitude; 0 without).
    :param phase: oscillation phase ``phi``, rad. The centre at time t is
        ``(x, y) + (vx, vy) t + (ax, ay) (sin(2 pi t / T + phi) - sin(phi))``.
    """

    x: float
    y: float
    r: float
    R: float
    vx: float = 0.0
    vy: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    period: float = 0.0
    phase: float = 0.0

    def __post_init__(self):
        def put(name, **bounds):
            object.__setattr__(self, name, check_number(f"obstacle.{name}", getattr(self, name), **bounds))

        for name in ("x", "y"):
            put(name, low=-MAX_COORD, high=MAX_COORD)
        put("r", low=1e-6, high=MAX_RADIUS)
        R = check_number("obstacle.R", self.R, low=1e-6, high=10 * MAX_RADIUS)
        if R <= self.r:
            raise ValueError(f"obstacle.R must be greater than obstacle.r = {self.r}, got {self.R!r}")
        object.__setattr__(self, "R", R)
        for name in ("vx", "vy"):
            put(name, low=-MAX_OBSTACLE_SPEED, high=MAX_OBSTACLE_SPEED)
        for name in ("ax", "ay"):
            put(name, low=-MAX_OFFSET, high=MAX_OFFSET)
        put("phase", low=-100.0, high=100.0)
        put("period", low=0.0, high=MAX_PERIOD)
        swing = math.hypot(self.ax, self.ay)
        if swing > 0.0:
            if self.period < MIN_PERIOD:
                raise ValueError(
                    f"obstacle.period must be in [{MIN_PERIOD}, {MAX_PERIOD}] s when the obstacle oscillates "
                    f"(ax, ay = {self.ax}, {self.ay}), got {self.period!r}"
                )
            if swing * self.omega > MAX_OBSTACLE_SPEED:
                raise ValueError(
                    f"obstacle.period must be at least {2 * math.pi * swing / MAX_OBSTACLE_SPEED:.3g} s for an "
                    f"amplitude of {swing:g} m (peak speed at most {MAX_OBSTACLE_SPEED:g} m/s), got {self.period!r}"
                )

    @property
    def omega(self) -> float:
        """Angular frequency ``2 pi / T`` of the oscillation, rad/s (0 without one)."""
        return float(swing_omega(self.ax, self.ay, self.period))

    @property
    def moving(self) -> bool:
        return bool(self.vx or self.vy or self.omega)

    def motion_row(self) -> tuple:
        """The row of the simulator's motion table (``M_*`` of :mod:`.record`)."""
        return (self.x, self.y, self.vx, self.vy, self.ax, self.ay, self.omega, self.phase)

    def to_dict(self) -> dict:
        """``{x, y, r, R}`` and the motion fields that are not zero."""
        out = dataclasses.asdict(self)
        return {k: v for k, v in out.items() if k in ("x", "y", "r", "R") or v != 0.0}

    @classmethod
    def from_value(cls, value: Any, where: str = "obstacle") -> Obstacle:
        """From an Obstacle, a mapping ``{x, y, r, R[, vx, vy, ax, ay, period, phase]}`` or a
        sequence ``(x, y, r, R)``."""
        if isinstance(value, Obstacle):
            return value
        if isinstance(value, Mapping):
            reject_unknown(where, value, _OBSTACLE_KEYS)
            missing = [k for k in ("x", "y", "r", "R") if k not in value]
            if missing:
                raise ValueError(f"{where}: missing key(s) {missing}")
            return cls(**value)
        if isinstance(value, (list, tuple)) and len(value) == 4:
            return cls(*value)
        raise ValueError(
            f"{where} must be (x, y, r, R) or a table with keys x, y, r, R (and optionally "
            f"vx, vy, ax, ay, period, phase); got {value!r}"
        )


#: The range of each numeric :class:`Scenario` field, ``name: (low, high, low excluded)``: physical
#: bounds that keep every kernel, observation bound and reward finite (docs/scenario_toml.md).
SCENARIO_RANGES = {
    "alpha": (0.0, 100.0, False),
    "k": (0.0, 1e4, True),
    "v_max": (0.0, 100.0, True),  # m/s
    "w_max": (0.0, 1000.0, True),  # rad/s
    "body_radius": (0.0, 100.0, True),  # m
    "robot_r": (1e-6, 100.0, False),  # m
    "robot_R": (1e-6, 1000.0, False),  # m
    "dt": (1e-5, 1.0, False),  # s
    "init_pos_noise": (0.0, 100.0, False),  # m
    "init_heading_noise": (0.0, 10.0, False),  # rad
    "settle_time": (0.0, 1e6, False),  # s
    "time_limit": (0.0, 1e6, True),  # s
    "actuation_noise_mul": (0.0, 1.0, False),  # std, relative
    "actuation_noise_add": (0.0, 1.0, False),  # std, fraction of (v_max, w_max)
    "sensing_range": (0.0, MAX_COORD, True),  # m
    "sensing_noise": (0.0, 10.0, False),  # m
}
#: Where C1's potential comes from: the true positions, or what the robot senses.
C1_SENSING = ("truth", "sensed")


def default_time_limit(s_end, settle_time):
    """The episode time limit without ``time_limit``: twice the path's nominal duration ``s_end``
    plus ``settle_time``, s (``s_end`` may be an array: the simulator's batched reset)."""
    return 2.0 * s_end + settle_time


@dataclass(frozen=True)
class Scenario:
    """A formation task. Defaults are the paper's set 1 settings where it gives them.

    Symbols follow ``docs/model.md``; the equation numbers are the paper's.
    """

    #: Name used in reports.
    name: str
    #: Centre path ``R0(s)`` (eq. 3): a :class:`~vs_formation_env.paths.Path` or a path spec table.
    path: Path
    #: Place-holder offsets ``L_i = (lx_i, ly_i)`` in the structure frame (eq. 3), m; N >= 1 rows.
    offsets: tuple
    #: Round static obstacles (eq. 5).
    obstacles: tuple = ()
    #: Path-parameter law: ``"time"`` (s' = 1), ``"P1"`` (eq. 17) or ``"P2"`` (eq. 20).
    path_law: str = "P1"
    #: ``alpha`` of P1 (eq. 17); the paper's C1 uses 1.
    alpha: float = 1.0
    #: ``k`` of P2 (eqs. 19-20); the paper gives no value [choice: 1.0].
    k: float = 1.0
    #: ``"normalised"``: s' = 1 - (.)(2/pi) atan(V), in (0, 1] [choice]; ``"literal"``: the printed 1 - (.) atan(V).
    law_form: str = "normalised"
    #: Largest linear speed ``|v|``, m/s (a small differential-drive robot).
    v_max: float = 0.7
    #: Largest angular speed ``|w|``, rad/s.
    w_max: float = 3.0
    #: Robot body radius, m (the paper's robot radius).
    body_radius: float = 0.175
    #: Singular radius ``r`` of another robot seen as an obstacle, m (paper: 0.175).
    robot_r: float = 0.175
    #: Detection radius ``R`` of another robot seen as an obstacle, m (paper: 0.3).
    robot_R: float = 0.3
    #: Control period, s: the policy acts once per ``dt``.
    dt: float = 0.01
    #: Integration substeps per control period (collisions and s' are checked at each).
    substeps: int = 1
    #: ``"paper"``: collision when a centre reaches a singular radius; ``"body"``: when bodies
    #: overlap, with every r and R inflated by ``body_radius`` (decision 4 of ``docs/design.md``).
    collision_model: str = "paper"
    #: Std of the initial position offset from the place-holder, m (0: start on it, the paper's case).
    init_pos_noise: float = 0.0
    #: Std of the initial heading offset, rad.
    init_heading_noise: float = 0.0
    #: Seconds simulated after ``s`` reaches the path's end before the episode is truncated.
    settle_time: float = 2.0
    #: Episode time limit, s; ``None``: twice the path's nominal duration plus ``settle_time``.
    time_limit: float | None = None
    #: Drawing bounds ``(xmin, xmax, ymin, ymax)``, m; ``None``: fitted to the path and obstacles.
    workspace: tuple | None = None
    #: Beyond the paper (``docs/beyond_the_paper.md``); every one is off by default.
    #: Control periods between a command and its application (a robot applies the command of
    #: ``actuation_delay`` steps ago, and stands still before the first arrives).
    actuation_delay: int = 0
    #: Std of the multiplicative noise on the applied (v, w): ``v (1 + sigma eps)``.
    actuation_noise_mul: float = 0.0
    #: Std of the additive noise on the applied (v, w), as a fraction of (v_max, w_max).
    actuation_noise_add: float = 0.0
    #: Sensing range, m (``None``: unlimited): obstacles and robots whose edge (centre distance minus
    #: their singular radius) is farther are masked out of the observation (and of C1's potential
    #: with ``c1_sensing = "sensed"``).
    sensing_range: float | None = None
    #: Std of the Gaussian noise on each sensed position (obstacle or robot centre), m.
    sensing_noise: float = 0.0
    #: ``"truth"``: C1's potential uses the true positions; ``"sensed"``: the same range-limited,
    #: noisy positions the observation holds. F_obj and the path law always use the truth.
    c1_sensing: str = "truth"
    #: Robot failures, ``(robot index, time s)`` pairs: from that time on the robot stands still,
    #: an obstacle for the others; its place-holder stays, and its terms leave V, F and F_obj.
    failures: tuple = ()
    #: Free-form description for reports.
    description: str = ""
    #: Extra data of a generated scenario (suite, level, seed), for reports.
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if not isinstance(self.name, str) or not self.name or not self.name.isprintable():
            raise ValueError(
                f"name must be a non-empty string of printable characters (no NUL, newline or other "
                f"control character), got {shown(self.name)}"
            )
        if not isinstance(self.description, str):
            raise ValueError(f"description must be a string, got {shown(self.description)}")
        if isinstance(self.path, Mapping):
            set_("path", make_path(dict(self.path)))
        if not isinstance(self.path, Path):
            raise ValueError(f"path must be a Path or a path spec table, got {type(self.path).__name__}")
        set_("offsets", _check_offsets(self.offsets))
        if not isinstance(self.obstacles, (list, tuple)):
            raise ValueError(f"obstacles must be a list of (x, y, r, R), got {self.obstacles!r}")
        set_("obstacles", tuple(Obstacle.from_value(o, f"obstacles[{n}]") for n, o in enumerate(self.obstacles)))
        check_choice("path_law", self.path_law, PATH_LAWS)
        check_choice("law_form", self.law_form, LAW_FORMS)
        check_choice("collision_model", self.collision_model, COLLISION_MODELS)
        check_choice("c1_sensing", self.c1_sensing, C1_SENSING)
        set_("actuation_delay", check_int("actuation_delay", self.actuation_delay, low=0, high=MAX_DELAY))
        set_("failures", _check_failures(self.failures, self.n_robots))
        for name, (low, high, low_open) in SCENARIO_RANGES.items():
            if name in NONE_DEFAULT and getattr(self, name) is None:
                continue
            set_(name, check_number(name, getattr(self, name), low=low, high=high, low_open=low_open))
        if self.robot_R <= self.robot_r:
            raise ValueError(f"robot_R must be greater than robot_r = {self.robot_r}, got {self.robot_R!r}")
        set_("substeps", check_int("substeps", self.substeps, low=1, high=1000))
        if self.workspace is not None:
            ws = tuple(
                check_number(f"workspace[{n}]", v, low=-MAX_COORD, high=MAX_COORD)
                for n, v in enumerate(_seq(self.workspace, "workspace", 4))
            )
            if not (ws[0] < ws[1] and ws[2] < ws[3]):
                raise ValueError(f"workspace must be (xmin, xmax, ymin, ymax) with min < max, got {ws}")
            set_("workspace", ws)
        if not isinstance(self.meta, Mapping):
            raise ValueError(f"meta must be a table, got {shown(self.meta)}")
        set_("meta", dict(self.meta))
        hit = start_collision(self, self.start_positions())
        if hit is not None:
            raise ValueError(f"the robots would start in collision, on their place-holders at s = 0: {hit}")

    # -- derived --------------------------------------------------------------------------
    @property
    def beyond_paper(self) -> tuple:
        """The names of the options beyond the paper that are on (empty: the paper's world)."""
        on = [name for name in BEYOND_PAPER if name != "c1_sensing" and getattr(self, name) != _DEFAULTS[name]]
        if any(o.moving for o in self.obstacles):
            on.insert(0, "moving_obstacles")
        return tuple(on)

    @property
    def n_robots(self) -> int:
        return len(self.offsets)

    def start_positions(self) -> np.ndarray:
        """``(N, 2)`` positions of the place-holders at ``s = 0``, m: where the robots start before
        the initial noise (eq. 3, by the kernels' own :func:`~vs_formation_env.formation.place_holder`)."""
        d = self.path.evaluate(0.0)
        (x0, y0), (xs, ys), (xss, yss), (xsss, ysss) = d.tolist()
        th0, th0_s, th0_ss = centre_frame(xs, ys, xss, yss, xsss, ysss)
        return np.array(
            [place_holder(x0, y0, xs, ys, xss, yss, th0, th0_s, th0_ss, lx, ly, 1.0)[:2] for lx, ly in self.offsets]
        )

    @property
    def episode_time_limit(self) -> float:
        """The time limit in force, s."""
        return default_time_limit(self.path.s_end, self.settle_time) if self.time_limit is None else self.time_limit

    @property
    def bounds(self) -> tuple:
        """Drawing bounds: ``workspace``, or the path and obstacles with a margin."""
        if self.workspace is not None:
            return self.workspace
        pts = self.path.points(400)
        reach = max((np.hypot(*o) for o in self.offsets), default=0.0) + self.body_radius
        lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
        for o in self.obstacles:
            lo = np.minimum(lo, [o.x - o.R, o.y - o.R])
            hi = np.maximum(hi, [o.x + o.R, o.y + o.R])
        span = float(max(hi - lo)) * 0.55 + 0.3
        mid = (lo + hi) / 2
        return (mid[0] - span, mid[0] + span, mid[1] - span, mid[1] + span)

    # -- construction ---------------------------------------------------------------------
    def replace(self, **changes) -> Scenario:
        """A copy with ``changes``; unknown names are rejected with the valid ones listed."""
        reject_unknown("Scenario", changes, FIELD_NAMES)
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping) -> Scenario:
        """From a plain mapping (e.g. a parsed TOML file); unknown keys are rejected."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a scenario must be a table, got {type(data).__name__}")
        reject_unknown("scenario", data, FIELD_NAMES)
        for required in ("name", "path", "offsets"):
            if required not in data:
                raise ValueError(f"scenario: missing required key {required!r}")
        return cls(**data)

    def to_dict(self) -> dict:
        """A plain mapping that :meth:`from_dict` turns back into an equal scenario."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["path"] = dict(self.path.spec) if self.path.spec else None
        out["offsets"] = [list(o) for o in self.offsets]
        out["obstacles"] = [o.to_dict() for o in self.obstacles]
        out["failures"] = [list(f) for f in self.failures]
        for name in BEYOND_PAPER:  # the paper's world reads as before
            if getattr(self, name) == _DEFAULTS[name]:
                del out[name]
        out["workspace"] = list(self.workspace) if self.workspace is not None else None
        return {k: v for k, v in out.items() if v is not None}


FIELD_NAMES = tuple(f.name for f in dataclasses.fields(Scenario))
#: The scenario fields beyond the paper (besides obstacle motion, a field of each obstacle).
BEYOND_PAPER = (
    "actuation_delay",
    "actuation_noise_mul",
    "actuation_noise_add",
    "sensing_range",
    "sensing_noise",
    "c1_sensing",
    "failures",
)
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Scenario)}
#: The fields whose default is None, "none given" (no time limit, unlimited sensing, fitted bounds).
NONE_DEFAULT = tuple(name for name, default in _DEFAULTS.items() if default is None)
#: Largest actuation delay, control periods.
MAX_DELAY = 100


def _check_failures(failures, n_robots: int) -> tuple:
    """``failures`` as a tuple of ``(robot, time)`` with distinct robots in ``[0, N)``, times in [0, 1e6] s."""
    if not isinstance(failures, (list, tuple)):
        raise ValueError(f"failures must be a list of (robot index, time) pairs, got {failures!r}")
    out = []
    for n, item in enumerate(failures):
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise ValueError(f"failures[{n}] must be a (robot index, time) pair, got {item!r}")
        robot = check_int(f"failures[{n}] robot index", item[0], low=0, high=n_robots - 1)
        time = check_number(f"failures[{n}] time", item[1], low=0.0, high=1e6)
        out.append((robot, time))
    robots = [r for r, _ in out]
    if len(set(robots)) != len(robots):
        raise ValueError(f"failures must name each robot at most once, got robots {robots}")
    return tuple(out)


def _seq(value, name, length=None):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ValueError(f"{name} must be a sequence, got {value!r}")
    if length is not None and len(value) != length:
        raise ValueError(f"{name} must have {length} entries, got {len(value)}")
    return value


def start_collision(sc: Scenario, positions, obstacles: bool = True) -> str | None:
    """What is in collision when the robots of ``sc`` stand at ``positions`` (``(N, 2)``, m) at
    ``t = 0``, under the scenario's collision model, in words; None when nothing is. The test is the
    simulator's own (:func:`~vs_formation_env.potential.in_singular_region`): two robots collide
    within ``robot_r`` of each other, a robot and an obstacle within the obstacle's ``r`` (each
    inflated by ``body_radius`` under ``collision_model="body"``). Obstacles stand at ``(x, y)`` at
    ``t = 0``, moving or not; ``obstacles`` False checks the robots against each other only."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    body = sc.collision_model == "body"
    infl = sc.body_radius if body else 0.0
    model = f"under collision_model {sc.collision_model!r}"
    rr = sc.robot_r + infl
    gap = pos[:, None, :] - pos[None, :, :]
    d2 = np.ascontiguousarray((gap**2).sum(axis=-1))
    hits = np.argwhere(np.triu(in_singular_region(d2, rr), k=1))
    if hits.size:
        i, j = hits[0].tolist()
        radius = "robot_r + body_radius" if body else "robot_r"
        return (
            f"robots {i} and {j} are {math.sqrt(d2[i, j]):.4g} m apart, within the collision "
            f"distance of two robots ({radius} = {rr:g} m {model})"
        )
    for m, o in enumerate(sc.obstacles if obstacles else ()):
        r = o.r + infl
        d2 = np.ascontiguousarray(((pos - (o.x, o.y)) ** 2).sum(axis=-1))
        inside = np.flatnonzero(in_singular_region(d2, r))
        if inside.size:
            i = int(inside[0])
            radius = "r + body_radius" if body else "r"
            return (
                f"robot {i} is {math.sqrt(d2[i]):.4g} m from the centre of obstacles[{m}], within "
                f"its collision distance ({radius} = {r:g} m {model})"
            )
    return None


def _check_offsets(offsets) -> tuple:
    arr = real_array("offsets", offsets)
    if arr.size == 0:
        raise ValueError("offsets must hold at least one (lx, ly) pair (an empty formation has no robots)")
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"offsets must be an (N, 2) list of (lx, ly) pairs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("offsets must be finite numbers (found NaN or inf)")
    if np.abs(arr).max() > MAX_OFFSET:
        raise ValueError(
            f"offsets must be within {MAX_OFFSET:g} m of the structure's centre, got {np.abs(arr).max():g}"
        )
    return tuple((float(a), float(b)) for a, b in arr)
