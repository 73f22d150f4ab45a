"""Snapshots: one env's whole state (simulator, C1's replanning memory, the episode clock), to
start an env of any core there (``FormationCore.snapshot`` / ``restore``).

A snapshot is checked before it starts an env (:func:`check_snapshot`): its shapes and finiteness
(``sim.check_state``), then every number against the physical ranges that scenarios are checked
against (``config``), because a snapshot may come from a pickle that anyone can edit: its scenario
passes the scenario's own validation again, the poses and C1's memory lie within the bound of
positions, ``s`` on the path, ``t`` and the step count within the episode, the commands within the
robots' limits, and each obstacle of the table obeys ``Obstacle``'s rule for its radii.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .config import MAX_COORD, MAX_OBSTACLE_SPEED, MAX_OFFSET, SCENARIO_RANGES, Obstacle
from .record import O_BIG_R, O_R, O_VX, O_VY, O_X, O_Y, REF_TH, REF_X, REF_Y
from .sim import EnvState, check_state

#: The format of the snapshots this version makes and reads. Format 1 numbered them; the snapshots
#: before it (without the obstacle table, for one) carry no number and read as format 0.
SNAPSHOT_FORMAT = 1

#: The largest speed of anything in a scenario, m/s: a robot's ``v_max`` and an obstacle's drift.
_MAX_SPEED = max(SCENARIO_RANGES["v_max"][1], MAX_OBSTACLE_SPEED)
#: Relative round-off allowed on ``t``, the sum of one ``dt`` per step.
_T_ROUND_OFF = 1e-4


def fit_of(sc) -> tuple[float, float, float]:
    """What a scenario must share with an env's spaces and clock for a snapshot of it to start
    there: ``(v_max, w_max, dt)`` (the action and observation bounds, the control period)."""
    return (sc.v_max, sc.w_max, sc.dt)


def position_bound(t: float) -> float:
    """How far from the origin, in x or in y, anything of a scenario can be at time ``t``, m: the
    bound of the positions scenarios are checked against (``config.MAX_COORD``: the path, the
    obstacle centres, the workspace), widened by a formation's offsets and an obstacle's swing
    (twice ``config.MAX_OFFSET``) and by the way the fastest thing covers by ``t``."""
    return MAX_COORD + 2.0 * MAX_OFFSET + _MAX_SPEED * t


def check_snapshot(x, n_robots: int, fit: tuple | None = None, *, clock) -> None:
    """A one-line ValueError naming the first part of ``x`` that is not a :class:`Snapshot` of
    ``n_robots`` robots as :meth:`FormationCore.snapshot` makes one (see the module's docstring),
    or that lies outside the physical ranges; nothing is changed. With ``fit``, also unless its
    scenario has that :func:`fit_of` (an env's spaces and clock).

    :param clock: the :class:`~vs_formation_env.clock.EpisodeClock` of the env the snapshot is to
        start: its step limit (``max_steps``, or the scenario's time limit) bounds ``t`` and the
        step count."""
    if not isinstance(x, Snapshot):
        raise ValueError(f"a snapshot must be a Snapshot (FormationCore.snapshot), got {type(x).__name__}")
    version = x.__dict__.get("version", 0)  # an older pickle has no number (the class's default is no answer)
    if version != SNAPSHOT_FORMAT:
        raise ValueError(
            f"snapshot format {version!r}; this version reads {SNAPSHOT_FORMAT}: take the snapshot again with it"
        )
    check_state(x.sim, n_robots)
    shapes = ((n_robots, 3), (n_robots,), (n_robots, 2), (n_robots, 5))  # R_a, active, action, reference
    c1 = x.c1
    if not isinstance(c1, tuple) or len(c1) not in (4, 5) or not all(isinstance(v, np.ndarray) for v in c1):
        raise ValueError(
            "snapshot.c1 must be C1's (R_a, active, action, reference) arrays (C1Policy.state), and the "
            "detour sides after them for c1_escape (C1EscapePolicy.state)"
        )
    for name, v, shape in zip(("R_a", "active", "action", "reference"), c1[:4], shapes, strict=True):
        kind = "b" if name == "active" else "f"
        if v.shape != shape or v.dtype.kind != kind or (kind == "f" and not np.isfinite(v).all()):
            what = "a bool" if kind == "b" else "a finite float"
            raise ValueError(f"snapshot.c1 {name} must be {what} array of shape {shape}")
    if len(c1) == 5 and (c1[4].shape != (n_robots,) or c1[4].dtype.kind != "i" or not np.isin(c1[4], (-1, 0, 1)).all()):
        raise ValueError(
            f"snapshot.c1 side (c1_escape's detour sides) must be an int array of shape ({n_robots},) in {{-1, 0, 1}}"
        )
    r = x.reached_at
    if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not r >= 0.0:  # inf: not yet
        raise ValueError(f"snapshot.reached_at must be a number >= 0 (inf: not yet), got {r!r}")
    _check_physics(x, clock)
    if fit is not None and fit_of(x.sim.scenario) != tuple(fit):
        raise ValueError(
            f"its scenario's (v_max, w_max, dt) must be the env's {tuple(fit)}, got {fit_of(x.sim.scenario)}"
        )


def _check_physics(x: Snapshot, clock) -> None:
    """The ranges part of :func:`check_snapshot`, for a snapshot of the right shapes."""
    state = x.sim
    try:  # the scenario's own validation, again: a pickle skips it (Obstacle's too)
        obstacles = tuple(dataclasses.replace(o) if isinstance(o, Obstacle) else o for o in state.scenario.obstacles)
        sc = dataclasses.replace(state.scenario, obstacles=obstacles)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"snapshot.sim.scenario: {exc}") from None
    s_end = sc.path.s_end
    if not state.s <= s_end:
        raise ValueError(f"snapshot.sim.s must be in [0, {s_end:g}] (the path's s_end), got {state.s!r}")
    steps = clock.step_limit_for(sc)
    if not state.steps <= steps:
        raise ValueError(f"snapshot.sim.steps must be in [0, {steps}] (the episode's step limit), got {state.steps!r}")
    t_max = steps * sc.dt
    if not state.t <= t_max * (1.0 + _T_ROUND_OFF):
        raise ValueError(
            f"snapshot.sim.t must be in [0, {t_max:g}] s (the episode's {steps} steps of {sc.dt:g} s), got {state.t!r}"
        )
    if not (x.reached_at == math.inf or x.reached_at <= state.t):
        raise ValueError(
            f"snapshot.reached_at must be inf (not yet) or in [0, t = {state.t:g}] s, got {x.reached_at!r}"
        )
    reach = position_bound(state.t)
    ra, _, c1_action, reference = x.c1[:4]
    _check_poses("snapshot.sim.pose", state.pose, reach)
    _check_poses("snapshot.c1 R_a", ra, reach)
    _check_poses("snapshot.c1 reference", reference[:, [REF_X, REF_Y, REF_TH]], reach)
    limits = np.array([sc.v_max, sc.w_max])
    for name, v in (
        ("snapshot.sim.last_action", state.last_action),
        ("snapshot.sim.queue", state.queue),
        ("snapshot.sim.action", state.action),
        ("snapshot.c1 action", c1_action),
    ):
        if not (np.abs(v) <= limits).all():  # every command is saturated to the limits
            raise ValueError(f"{name} must hold (v, w) within (v_max, w_max) = ({sc.v_max:g}, {sc.w_max:g})")
    for m, (row, o) in enumerate(zip(state.obstacles, sc.obstacles, strict=True)):
        where = f"snapshot.sim.obstacles[{m}]"
        try:  # the scenario's obstacle with the table's radii: Obstacle's own rule and words
            dataclasses.replace(o, r=float(row[O_R]), R=float(row[O_BIG_R]))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if not (np.abs(row[[O_X, O_Y]]) <= reach).all():
            raise ValueError(f"{where} centre must be within {reach:g} m of the origin in x and y (at t)")
        if not (np.abs(row[[O_VX, O_VY]]) <= 2.0 * MAX_OBSTACLE_SPEED).all():  # a drift plus a swing
            raise ValueError(f"{where} velocity must be within {2.0 * MAX_OBSTACLE_SPEED:g} m/s in x and y")


def _check_poses(name: str, poses: np.ndarray, reach: float) -> None:
    """Rows ``(x, y, theta)``: positions within ``reach`` m of the origin, headings in [-pi, pi]."""
    if not (np.abs(poses[:, :2]) <= reach).all():
        worst = float(np.abs(poses[:, :2]).max())
        raise ValueError(
            f"{name} x, y must be within {reach:g} m of the origin (the scenarios' bound of positions "
            f"and the way covered by t), got {worst:g}"
        )
    if not (np.abs(poses[:, 2]) <= math.pi).all():
        worst = float(np.abs(poses[:, 2]).max())
        raise ValueError(f"{name} headings must be in [-pi, pi], got {worst:g}")


@dataclass(frozen=True, eq=False)
class Snapshot:
    """One env's whole state for :meth:`FormationCore.restore`: the simulator's
    :class:`~vs_formation_env.sim.EnvState`, C1's replanning memory with its latest action and
    reference, the time ``s`` first reached the path's end (``inf``: not yet), and the format it
    was made in (:data:`SNAPSHOT_FORMAT`; :func:`check_snapshot` reads that format only)."""

    sim: EnvState
    c1: tuple
    reached_at: float
    version: int = SNAPSHOT_FORMAT
