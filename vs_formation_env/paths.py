"""Centre paths of the virtual structure, ``R0(s) = (x0(s), y0(s))`` (paper eq. 3).

The path parameter ``s`` is measured in seconds of *nominal* time: with the
``time`` law (``s' = 1``) the structure's centre moves along the path at the
path's design speed. The paper's own paths (sets 1-3) move at 0.2 m/s.

Every path, whatever its kind, is compiled into one numeric table of
*segments*. A segment covers ``s`` in ``[s0, s0 + duration)`` and, with the
local parameter ``u = s - s0``, each coordinate is

    q(u) = c0 + c1 u + c2 u^2 + c3 u^3 + sum_j a_j sin(w_j u + phi_j),  j = 1, 2

which holds lines, circular arcs, full circles, Gerono lemniscates and cubic
spline pieces exactly, with analytic first, second and third derivatives in
``s``. (The third derivative is needed for the desired angular velocity of an
offset place-holder, eq. 4.) A single kernel, :func:`path_eval`, evaluates
every kind, so there is one implementation of path geometry.

Before the first segment and after the last, the end segments' formulas are
extended; the simulator clamps ``s`` to ``[0, s_end]`` in any case.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ._jit import jit
from .checks import real, real_array, shown

# Column layout of a segment row.
S0, DURATION = 0, 1
X_POLY, Y_POLY = 2, 6  # four polynomial coefficients each
X_SIN, Y_SIN = 10, 16  # two (amplitude, frequency, phase) triples each
ROW = 22


@jit
def _coord(row, poly, sin0, u):
    """Value and first three u-derivatives of one coordinate of a segment."""
    c0, c1, c2, c3 = row[poly], row[poly + 1], row[poly + 2], row[poly + 3]
    q = c0 + u * (c1 + u * (c2 + u * c3))
    d1 = c1 + u * (2.0 * c2 + 3.0 * c3 * u)
    d2 = 2.0 * c2 + 6.0 * c3 * u
    d3 = 6.0 * c3
    for j in range(2):
        a = row[sin0 + 3 * j]
        if a != 0.0:
            w = row[sin0 + 3 * j + 1]
            arg = w * u + row[sin0 + 3 * j + 2]
            sn = math.sin(arg)
            cs = math.cos(arg)
            q += a * sn
            d1 += a * w * cs
            d2 -= a * w * w * sn
            d3 -= a * w * w * w * cs
    return q, d1, d2, d3


@jit
def find_segment(table, nseg, s):
    """Index of the segment holding ``s``: the last one with ``s0 <= s``."""
    lo, hi = 0, nseg - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if table[mid, S0] <= s:
            lo = mid
        else:
            hi = mid - 1
    return lo


@jit
def path_eval(table, nseg, s):
    """``R0(s)`` and its first three s-derivatives.

    Returns ``(x, y, x_s, y_s, x_ss, y_ss, x_sss, y_sss)``.
    """
    k = find_segment(table, nseg, s)
    row = table[k]
    u = s - row[S0]
    x, xs, xss, xsss = _coord(row, X_POLY, X_SIN, u)
    y, ys, yss, ysss = _coord(row, Y_POLY, Y_SIN, u)
    return x, y, xs, ys, xss, yss, xsss, ysss


@jit
def _eval_many(table, nseg, s, out):
    for n in range(s.shape[0]):
        r = path_eval(table, nseg, s[n])
        for c in range(8):
            out[n, c] = r[c]


@dataclass(frozen=True, eq=False)
class Path:
    """A centre path compiled to segments; build one with the functions below.

    :param table: ``(n_segments, ROW)`` segment table (see the module docstring).
    :param s_end: the value of ``s`` at the end of the path (its nominal duration, s).
    :param kind: a short name of how it was built, for reports.
    """

    table: np.ndarray
    s_end: float
    kind: str = "custom"
    spec: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        table = np.ascontiguousarray(self.table, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] != ROW or table.shape[0] < 1:
            raise ValueError(f"path table must have shape (n>=1, {ROW}), got {table.shape}")
        if not np.all(np.isfinite(table)):
            raise ValueError("path table holds a NaN or inf")
        if np.any(np.diff(table[:, S0]) <= 0):
            raise ValueError("path segments must start at strictly increasing s")
        if not (math.isfinite(self.s_end) and 0 < self.s_end <= MAX_DURATION):
            raise ValueError(
                f"path s_end (its nominal duration) must be a number in (0, {MAX_DURATION:g}] s, got {self.s_end}"
            )
        table.setflags(write=False)
        object.__setattr__(self, "table", table)
        probe = self.evaluate(np.linspace(0.0, self.s_end, 4 * self.n_segments + 1))
        if not np.all(np.abs(probe[:, 0]) <= MAX_EXTENT):
            raise ValueError(f"path must stay within {MAX_EXTENT:g} m of the origin in x and y")
        if not np.all(np.abs(probe[:, 1]) <= MAX_SPEED):
            raise ValueError(f"path speed |dR0/ds| must be at most {MAX_SPEED:g} m per unit of s")
        if not (np.all(np.abs(probe[:, 2]) <= MAX_SPEED**2 / MIN_RADIUS) and np.all(np.abs(probe[:, 3]) <= MAX_JERK)):
            raise ValueError(
                f"path bends too sharply: its turning radius must be at least {MIN_RADIUS:g} m at a speed of "
                f"{MAX_SPEED:g} (|d2R0/ds2| <= {MAX_SPEED**2 / MIN_RADIUS:g}, |d3R0/ds3| <= {MAX_JERK:g})"
            )

    @property
    def n_segments(self) -> int:
        return self.table.shape[0]

    def evaluate(self, s) -> np.ndarray:
        """``R0`` and its derivatives at ``s`` (any shape): array ``(..., 4, 2)``.

        ``out[..., k, :]`` is the k-th s-derivative of ``(x0, y0)``.
        """
        s = np.asarray(s, dtype=np.float64)
        flat = np.ascontiguousarray(s.reshape(-1))
        out = np.empty((flat.size, 8))
        _eval_many(self.table, self.n_segments, flat, out)
        return out.reshape(s.shape + (4, 2))

    def heading(self, s) -> np.ndarray:
        """Path heading ``th0(s) = atan2(y0_s, x0_s)`` (eq. 3)."""
        d = self.evaluate(s)[..., 1, :]
        return np.arctan2(d[..., 1], d[..., 0])

    def points(self, n: int = 400) -> np.ndarray:
        """``n`` points ``(n, 2)`` along the path from s = 0 to s_end, for drawing."""
        return self.evaluate(np.linspace(0.0, self.s_end, n))[:, 0, :]


#: Physical bounds of a path (they keep every kernel finite): its points within this many metres of
#: the origin, its nominal duration s_end, and its speed |dR0/ds| in m per unit of s.
MAX_EXTENT = 1e5
MAX_DURATION = 1e6
MAX_SPEED = 100.0
#: ... and its bending: |d2R0/ds2| at most MAX_SPEED^2 / MIN_RADIUS, |d3R0/ds3| at most MAX_JERK.
MIN_RADIUS = 1e-3
MAX_JERK = 1e12


def _row(s0, duration, x_poly=(0, 0, 0, 0), y_poly=(0, 0, 0, 0), x_sin=(), y_sin=()):
    row = np.zeros(ROW)
    row[S0], row[DURATION] = s0, duration
    row[X_POLY : X_POLY + 4] = x_poly
    row[Y_POLY : Y_POLY + 4] = y_poly
    for j, term in enumerate(x_sin):
        row[X_SIN + 3 * j : X_SIN + 3 * j + 3] = term
    for j, term in enumerate(y_sin):
        row[Y_SIN + 3 * j : Y_SIN + 3 * j + 3] = term
    return row


def _check_positive(name, value):
    v = real(value)
    if v is None or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {shown(value)}")
    return v


def _check_finite(name, value):
    v = real(value)
    if v is None or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {shown(value)}")
    return v


def _check_point(name, value):
    arr = real_array(name, value)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (x, y) pair, got {shown(value)}")
    return arr


#: Kinds of move of :func:`piecewise` in :func:`piecewise_table`.
LINE, ARC = 0, 1


@jit
def piecewise_table(x, y, heading, kinds, sizes, angles, speed, table):
    """The segment rows of a path of lines and arcs (:func:`piecewise`) into ``table`` (one row per
    move); returns the path's ``s_end``. Move ``n`` is a line of length ``sizes[n]`` (``kinds[n] ==
    LINE``) or an arc of radius ``sizes[n]`` through ``angles[n]`` degrees (``ARC``; positive: left).
    The one implementation of the geometry, for :func:`piecewise` and the compiled random fields."""
    th, s0 = heading, 0.0
    for n in range(kinds.shape[0]):
        row = table[n]
        row[:] = 0.0
        row[S0] = s0
        if kinds[n] == LINE:
            length = sizes[n]
            c, sn = math.cos(th), math.sin(th)
            duration = length / speed
            row[X_POLY], row[X_POLY + 1] = x, speed * c
            row[Y_POLY], row[Y_POLY + 1] = y, speed * sn
            x, y = x + length * c, y + length * sn
        else:
            radius = sizes[n]
            angle = angles[n] * (math.pi / 180.0)  # math.radians
            sigma = math.copysign(1.0, angle)
            cx = x + sigma * radius * -math.sin(th)
            cy = y + sigma * radius * math.cos(th)
            phi0 = th - sigma * math.pi / 2
            omega = sigma * speed / radius
            duration = radius * abs(angle) / speed
            row[X_POLY], row[Y_POLY] = cx, cy
            row[X_SIN], row[X_SIN + 1], row[X_SIN + 2] = radius, omega, phi0 + math.pi / 2
            row[Y_SIN], row[Y_SIN + 1], row[Y_SIN + 2] = radius, omega, phi0
            phi = phi0 + omega * duration
            x, y = cx + radius * math.cos(phi), cy + radius * math.sin(phi)
            th += angle
        row[DURATION] = duration
        s0 += duration
    return s0


def piecewise(start: Sequence[float], heading: float, moves: Sequence[Sequence], speed: float = 0.2) -> Path:
    """A path of straight lines and circular arcs driven at constant ``speed``.

    :param start: the start point (x, y), m.
    :param heading: the start heading, rad.
    :param moves: a list of ``("line", length_m)`` and
        ``("arc", radius_m, angle_deg)``; a positive angle turns left
        (counter-clockwise), a negative one right.
    :param speed: the design speed along the path, m/s (``|R0'(s)|``).
    """
    p = _check_point("start", start)
    th = _check_finite("heading", heading)
    _check_positive("speed", speed)
    if not isinstance(moves, (list, tuple)) or len(moves) == 0:
        raise ValueError("moves must be a list of at least one ('line', length) or ('arc', radius, angle_deg)")
    kinds, sizes, angles = np.zeros(len(moves), np.int64), np.zeros(len(moves)), np.zeros(len(moves))
    for n, move in enumerate(moves):
        if not isinstance(move, (list, tuple)):
            raise ValueError(f"moves[{n}] must be ('line', length) or ('arc', radius, angle_deg), got {shown(move)}")
        kind = move[0] if len(move) else None
        if kind == "line" and len(move) == 2:
            kinds[n], sizes[n] = LINE, _check_positive(f"moves[{n}] line length", move[1])
        elif kind == "arc" and len(move) == 3:
            kinds[n], sizes[n] = ARC, _check_positive(f"moves[{n}] arc radius", move[1])
            angle = real(move[2])
            if angle is None or not (math.isfinite(angle) and angle != 0.0):
                raise ValueError(f"moves[{n}] arc angle must be finite and non-zero, got {shown(move[2])}")
            angles[n] = angle
        else:
            raise ValueError(f"moves[{n}] must be ('line', length) or ('arc', radius, angle_deg), got {shown(move)}")
    table = np.zeros((len(moves), ROW))
    s0 = piecewise_table(float(p[0]), float(p[1]), th, kinds, sizes, angles, float(speed), table)
    spec = dict(
        kind="piecewise",
        start=[float(v) for v in start],
        heading=float(heading),
        moves=[list(m) for m in moves],
        speed=float(speed),
    )
    return Path(table, s0, "piecewise", spec)


def line(start: Sequence[float], end: Sequence[float], speed: float = 0.2) -> Path:
    """A straight line from ``start`` to ``end`` at constant ``speed``."""
    a, b = _check_point("start", start), _check_point("end", end)
    length = float(np.hypot(*(b - a)))
    if length <= 0:
        raise ValueError("line start and end must differ")
    path = piecewise(a, math.atan2(b[1] - a[1], b[0] - a[0]), [("line", length)], speed)
    return Path(
        path.table,
        path.s_end,
        "line",
        dict(kind="line", start=list(map(float, a)), end=list(map(float, b)), speed=float(speed)),
    )


def arc(center: Sequence[float], radius: float, start_angle: float, sweep: float, speed: float = 0.2) -> Path:
    """A circular arc about ``center`` from polar angle ``start_angle`` (rad)
    through ``sweep`` rad (positive: counter-clockwise) at constant ``speed``."""
    c = _check_point("center", center)
    _check_positive("radius", radius)
    start_angle = _check_finite("start_angle", start_angle)
    sweep_v = real(sweep)
    if sweep_v is None or not (math.isfinite(sweep_v) and sweep_v != 0):
        raise ValueError(f"sweep must be finite and non-zero, got {shown(sweep)}")
    sweep = sweep_v
    sigma = math.copysign(1.0, sweep)
    start = c + radius * np.array([math.cos(start_angle), math.sin(start_angle)])
    path = piecewise(start, start_angle + sigma * math.pi / 2, [("arc", radius, math.degrees(sweep))], speed)
    return Path(
        path.table,
        path.s_end,
        "arc",
        dict(
            kind="arc",
            center=list(map(float, c)),
            radius=float(radius),
            start_angle=float(start_angle),
            sweep=float(sweep),
            speed=float(speed),
        ),
    )


def circle(center: Sequence[float] = (0.0, 0.0), radius: float = 2.0, speed: float = 0.2, laps: float = 1.0) -> Path:
    """A counter-clockwise circle started at its lowest point, ``laps`` times round."""
    _check_positive("laps", laps)
    path = arc(center, radius, -math.pi / 2, 2 * math.pi * laps, speed)
    return Path(
        path.table,
        path.s_end,
        "circle",
        dict(
            kind="circle", center=list(map(float, center)), radius=float(radius), speed=float(speed), laps=float(laps)
        ),
    )


def lemniscate(center: Sequence[float] = (0.0, 0.0), a: float = 3.0, speed: float = 0.2, laps: float = 1.0) -> Path:
    """A figure-eight (lemniscate of Gerono): ``x = a sin(wt)``, ``y = (a/2) sin(2wt)``.

    ``w`` is chosen so one lap takes the lap length divided by ``speed``
    (the speed along it varies; ``speed`` is its mean).
    """
    c = _check_point("center", center)
    _check_positive("a", a)
    _check_positive("speed", speed)
    _check_positive("laps", laps)
    t = np.linspace(0.0, 2 * math.pi, 20001)
    dx, dy = a * np.cos(t), a * np.cos(2 * t)
    trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy >= 2 renamed it; the project admits 1.24
    lap_length = float(trapezoid(np.hypot(dx, dy), t))
    w = 2 * math.pi * speed / lap_length
    duration = laps * lap_length / speed
    row = _row(0.0, duration, (c[0], 0, 0, 0), (c[1], 0, 0, 0), x_sin=[(a, w, 0.0)], y_sin=[(a / 2, 2 * w, 0.0)])
    return Path(
        row[None, :],
        duration,
        "lemniscate",
        dict(kind="lemniscate", center=list(map(float, c)), a=float(a), speed=float(speed), laps=float(laps)),
    )


def spline(waypoints: Sequence[Sequence[float]], speed: float = 0.2) -> Path:
    """A natural cubic spline through ``waypoints`` (at least 2 distinct, consecutive
    points), with knots spaced by chord length / ``speed``."""
    pts = real_array("waypoints", waypoints)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"waypoints must be a finite (n >= 2, 2) array, got shape {pts.shape}")
    _check_positive("speed", speed)
    chords = np.hypot(*np.diff(pts, axis=0).T)
    if np.any(chords <= 1e-9):
        raise ValueError("consecutive waypoints must differ")
    h = chords / speed
    knots = np.concatenate([[0.0], np.cumsum(h)])
    second = np.zeros_like(pts)  # natural spline: zero second derivative at both ends
    n = len(pts)
    if n > 2:  # the tridiagonal system of the inner second derivatives, by the Thomas algorithm: O(n)
        slope = np.diff(pts, axis=0) / h[:, None]
        rhs = 6 * (slope[1:] - slope[:-1])
        diag = 2 * (h[:-1] + h[1:])
        off = h[1:-1]  # A[k, k+1] = A[k+1, k] = h[k+1]
        c, d = np.zeros(n - 2), np.zeros((n - 2, 2))
        c[0], d[0] = (off[0] / diag[0] if n > 3 else 0.0), rhs[0] / diag[0]
        for k in range(1, n - 2):
            denom = diag[k] - off[k - 1] * c[k - 1]
            c[k] = off[k] / denom if k < n - 3 else 0.0
            d[k] = (rhs[k] - off[k - 1] * d[k - 1]) / denom
        for k in range(n - 4, -1, -1):
            d[k] -= c[k] * d[k + 1]
        second[1:-1] = d
    rows = []
    for k in range(n - 1):
        hk, m0, m1 = h[k], second[k], second[k + 1]
        c1 = (pts[k + 1] - pts[k]) / hk - hk * (2 * m0 + m1) / 6
        coef = np.stack([pts[k], c1, m0 / 2, (m1 - m0) / (6 * hk)])
        rows.append(_row(knots[k], hk, coef[:, 0], coef[:, 1]))
    return Path(
        np.array(rows), float(knots[-1]), "spline", dict(kind="spline", waypoints=pts.tolist(), speed=float(speed))
    )


def paper_set1() -> Path:
    """The centre path of the paper's sets 1 and 2 (docs/model.md, "Readings and choices").

    ``T1 = 5``, ``T2 = 5 + 2.5 pi``, ``T3 = 5 + 5 pi``, ``T4 = 10 + 5 pi``; 0.2 m/s:
    a line from (-2, 1), a clockwise and a counter-clockwise quarter circle of
    radius 1, and a line ending at (2, -1).
    """
    path = piecewise((-2.0, 1.0), 0.0, [("line", 1.0), ("arc", 1.0, -90.0), ("arc", 1.0, 90.0), ("line", 1.0)], 0.2)
    return Path(path.table, path.s_end, "paper_set1", dict(kind="paper_set1"))


def paper_set3() -> Path:
    """The S-shaped centre path of the paper's set 3 (docs/model.md, "Readings and choices").

    ``T1 = 30``, ``T2 = 30 + 10 pi``, ``T3 = 50 + 10 pi``, ``T4 = 50 + 20 pi``;
    0.2 m/s, half circles of radius 2. The paper does not give the length of
    the final line **[choice]**: 30 s (6 m, as long as the first), ending at (4, 4).
    """
    moves = [("line", 6.0), ("arc", 2.0, 180.0), ("line", 4.0), ("arc", 2.0, -180.0), ("line", 6.0)]
    path = piecewise((-4.0, -4.0), 0.0, moves, 0.2)
    return Path(path.table, path.s_end, "paper_set3", dict(kind="paper_set3"))


_BUILDERS = {
    "piecewise": piecewise,
    "line": line,
    "arc": arc,
    "circle": circle,
    "lemniscate": lemniscate,
    "spline": spline,
    "paper_set1": paper_set1,
    "paper_set3": paper_set3,
}

PATH_KINDS = tuple(_BUILDERS)


def make_path(spec: dict) -> Path:
    """Build a path from a plain mapping such as a TOML table:
    ``{"kind": "circle", "radius": 2.0}``; ``kind`` is one of :data:`PATH_KINDS`
    and the other keys are the keyword arguments of that builder."""
    if not isinstance(spec, dict) or "kind" not in spec:
        raise ValueError(f"path spec must be a table with a 'kind' key (one of {', '.join(PATH_KINDS)})")
    kwargs = dict(spec)
    kind = kwargs.pop("kind")
    if not isinstance(kind, str) or kind not in _BUILDERS:
        raise ValueError(f"path kind {shown(kind)} is unknown; allowed: {', '.join(PATH_KINDS)}")
    import inspect

    params = inspect.signature(_BUILDERS[kind]).parameters
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise ValueError(f"path kind {kind!r} got unknown keys {unknown}; allowed: {sorted(params)}")
    try:
        return _BUILDERS[kind](**kwargs)
    except TypeError as exc:
        raise ValueError(f"path kind {kind!r}: {exc}") from None
