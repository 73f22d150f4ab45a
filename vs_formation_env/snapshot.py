"""Snapshots: one env's whole state (simulator, C1's replanning memory, the episode clock), to
start an env of any core there (``FormationCore.snapshot`` / ``restore``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sim import EnvState, check_state


def fit_of(sc) -> tuple[float, float, float]:
    """What a scenario must share with an env's spaces and clock for a snapshot of it to start
    there: ``(v_max, w_max, dt)`` (the action and observation bounds, the control period)."""
    return (sc.v_max, sc.w_max, sc.dt)


def check_snapshot(x, n_robots: int, fit: tuple | None = None) -> None:
    """A ValueError naming the first part of ``x`` that is not a :class:`Snapshot` of ``n_robots``
    robots as :meth:`FormationCore.snapshot` makes one (the simulator's part: ``sim.check_state``);
    with ``fit``, also unless its scenario has that :func:`fit_of` (an env's spaces and clock)."""
    if not isinstance(x, Snapshot):
        raise ValueError(f"a snapshot must be a Snapshot (FormationCore.snapshot), got {type(x).__name__}")
    check_state(x.sim, n_robots)
    shapes = ((n_robots, 3), (n_robots,), (n_robots, 2), (n_robots, 5))  # R_a, active, action, reference
    c1 = x.c1
    if not isinstance(c1, tuple) or len(c1) != 4 or not all(isinstance(v, np.ndarray) for v in c1):
        raise ValueError("snapshot.c1 must be C1's (R_a, active, action, reference) arrays (C1Policy.state)")
    for name, v, shape in zip(("R_a", "active", "action", "reference"), c1, shapes, strict=True):
        kind = "b" if name == "active" else "f"
        if v.shape != shape or v.dtype.kind != kind or (kind == "f" and not np.isfinite(v).all()):
            what = "a bool" if kind == "b" else "a finite float"
            raise ValueError(f"snapshot.c1 {name} must be {what} array of shape {shape}")
    r = x.reached_at
    if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not r >= 0.0:  # inf: not yet
        raise ValueError(f"snapshot.reached_at must be a number >= 0 (inf: not yet), got {r!r}")
    if fit is not None and fit_of(x.sim.scenario) != tuple(fit):
        raise ValueError(
            f"its scenario's (v_max, w_max, dt) must be the env's {tuple(fit)}, got {fit_of(x.sim.scenario)}"
        )


@dataclass(frozen=True, eq=False)
class Snapshot:
    """One env's whole state for :meth:`FormationCore.restore`: the simulator's
    :class:`~vs_formation_env.sim.EnvState`, C1's replanning memory with its latest action and
    reference, and the time ``s`` first reached the path's end (``inf``: not yet)."""

    sim: EnvState
    c1: tuple
    reached_at: float
