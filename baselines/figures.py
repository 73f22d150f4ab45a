"""The evaluation figures (PNG), drawn from recorded trajectories of each job's first seed (every seed
with ``--figures all``).

* ``traj_<scenario>_<policy>_<law>.png``: robot paths, the centre path, obstacles with both radii
  (a moving one at the end, faint at the start, and its trail), the formation polygon and the
  robots' bodies every ``POLYGON_EVERY`` seconds (like the paper's Figs. 7-8, 12-13, 15-17), start,
  end and place-holder poses with headings, collisions, trapped robots and failed robots marked
  with their times;
* ``errors_<...>.png``: each robot's position and heading error to its place-holder over time (Figs. 9-10);
* ``fobj_<scenario>.png``: F_obj over time for every compared policy and law (Figs. 11, 14).
"""

from __future__ import annotations

import os

import numpy as np

from vs_formation_env.io import atomic_path
from vs_formation_env.render import obstacle_trail
from vs_formation_env.replay import spells

POLYGON_EVERY = 4.0  # s
LABEL_BOX = dict(boxstyle="round,pad=0.15", fc="white", ec="0.6", lw=0.5, alpha=0.85)  # event times
SIZE = (8.0, 6.0)
DPI = 100


def _plt():
    try:
        import matplotlib
    except ImportError:
        raise ImportError('figures need matplotlib: pip install -e ".[plot]" (or pass --no-figures)') from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI)


def _slug(*parts) -> str:
    return "_".join(str(p) for p in parts).replace("/", "-").replace(" ", "")


def _events(flags: np.ndarray) -> list[tuple[int, int]]:
    """``(step, robot)`` where a ``(T, N)`` flag turns on (a collision, a robot getting trapped): the
    starts of the replay's spells, ordered by step then robot."""
    return [(on, i) for i, on, _ in spells(flags)]


def trajectory_figure(traj: dict, sim, title: str, path: str, column: int = 0, bodies: bool = True) -> None:
    """Robot paths of recorded env ``column`` (``traj["envs"][column]`` of ``sim``).

    Drawn: the centre path; each obstacle's singular disc r (filled) and detection ring R (dotted)
    where it is at the end (``sim.obstacles``), and for a moving one its disc r faint at ``t = 0`` and
    its trail (dashed) from ``t = 0`` to the column's last time; each robot's path with its start
    (dot and heading), its end (arrow) and its place-holder at the end (square and heading); the
    formation polygon and, with ``bodies``, each robot's body disc every ``POLYGON_EVERY`` s; a cross
    where a robot collides, a diamond where it gets trapped and a black square where it fails (the
    first state ``traj["failed"]`` flags; from there it stands still), with the time.
    """
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon

    env = int(traj["envs"][column]) if "envs" in traj else column
    sc = sim.scenarios[env]
    fig, ax = plt.subplots(figsize=(SIZE[0] + 2.2, SIZE[1]))
    pts = sc.path.points(500)
    ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=1.2, ls="--", label="centre path R0(s)")
    pose, des, t = traj["pose"][:, column], traj["desired_pose"][:, column], traj["t"][:, column]
    moving = [o for o in sc.obstacles if o.moving]
    for o in moving:
        ax.add_patch(Circle((o.x, o.y), o.r, color="tab:red", alpha=0.15, lw=0))
        trail = obstacle_trail(o, 0.0, float(t[-1]))
        ax.plot(trail[:, 0], trail[:, 1], color="tab:red", lw=0.8, ls="--", alpha=0.7)
    for x, y, r, R in sim.obstacles(env):
        ax.add_patch(Circle((x, y), R, fill=False, ls=":", color="tab:red"))
        ax.add_patch(Circle((x, y), r, color="tab:red", alpha=0.7))
    n = pose.shape[1]
    colours = [f"C{i % 10}" for i in range(n)]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    stride = max(1, int(round(POLYGON_EVERY / dt)))
    for k in range(0, len(t), stride):
        if n >= 2:
            ax.add_patch(Polygon(pose[k, :, :2], closed=True, fill=False, color="k", alpha=0.35, lw=0.8))
        if bodies:
            for i in range(n):
                ax.add_patch(Circle(pose[k, i, :2], sc.body_radius, color=colours[i], alpha=0.15, lw=0))
    arrow = 0.25  # m, heading arrows
    for i in range(n):
        c = colours[i]
        ax.plot(pose[:, i, 0], pose[:, i, 1], lw=1.5, color=c, label=f"robot_{i}")
        (x0, y0, h0), (x1, y1, h1), (xg, yg, hg) = pose[0, i], pose[-1, i], des[-1, i]
        ax.plot(x0, y0, "o", color=c, ms=5)
        ax.annotate(
            "",
            (x0 + arrow * np.cos(h0), y0 + arrow * np.sin(h0)),
            (x0, y0),
            arrowprops=dict(arrowstyle="-", color=c, lw=1.5),
        )
        ax.annotate(
            "",
            (x1 + arrow * np.cos(h1), y1 + arrow * np.sin(h1)),
            (x1, y1),
            arrowprops=dict(arrowstyle="-|>", color=c, lw=1.5),
        )
        ax.plot(xg, yg, "s", mfc="none", mec=c, ms=7)
        ax.annotate(
            "",
            (xg + arrow * np.cos(hg), yg + arrow * np.sin(hg)),
            (xg, yg),
            arrowprops=dict(arrowstyle="-", color=c, lw=1, ls="--"),
        )
    marks = []
    if "collided" in traj:
        for k, i in _events(traj["collided"][:, column]):
            ax.plot(*pose[k, i, :2], "X", color="red", mec="k", ms=11, zorder=5)
            ax.annotate(
                f"t={t[k]:.1f} s", pose[k, i, :2], (7, 5), textcoords="offset points", fontsize=7, bbox=LABEL_BOX
            )
            marks.append("collision")
    if "trapped" in traj:
        for k, i in _events(traj["trapped"][:, column]):
            ax.plot(*pose[k, i, :2], "D", color="orange", mec="k", ms=8, zorder=5)
            ax.annotate(
                f"t={t[k]:.1f} s", pose[k, i, :2], (7, -11), textcoords="offset points", fontsize=7, bbox=LABEL_BOX
            )
            marks.append("trapped")
    if "failed" in traj:
        for k, i in _events(traj["failed"][:, column]):
            ax.plot(*pose[k, i, :2], "s", color="k", ms=8, zorder=6)
            ax.annotate(
                f"failed t={t[k]:.1f} s",
                pose[k, i, :2],
                (7, 17),
                textcoords="offset points",
                fontsize=7,
                bbox=LABEL_BOX,
            )
            marks.append("failed")
    handles, labels = ax.get_legend_handles_labels()
    extra = [
        (Patch(color="tab:red", alpha=0.7), "obstacle: singular radius r"),
        (Line2D([], [], color="tab:red", ls=":"), "obstacle: detection radius R"),
        (Line2D([], [], color="k", alpha=0.35), f"formation every {POLYGON_EVERY:g} s"),
        (Line2D([], [], marker="o", color="0.3", ls=""), "start (and heading)"),
        (Line2D([], [], marker=">", color="0.3", ls=""), "end heading"),
        (Line2D([], [], marker="s", mfc="none", mec="0.3", ls=""), "place-holder at the end"),
    ]
    if moving:
        extra[2:2] = [
            (Line2D([], [], color="tab:red", lw=0.8, ls="--", alpha=0.7), "moving obstacle (trail)"),
            (Patch(color="tab:red", alpha=0.15, lw=0), "moving obstacle at t = 0"),
        ]
    if bodies:
        extra.append((Patch(color="0.3", alpha=0.15), f"body, radius {sc.body_radius:g} m"))
    if "collision" in marks:
        extra.append((Line2D([], [], marker="X", color="red", mec="k", ls="", ms=9), "collision (time)"))
    if "trapped" in marks:
        extra.append((Line2D([], [], marker="D", color="orange", mec="k", ls=""), "robot trapped (time)"))
    if "failed" in marks:
        extra.append((Line2D([], [], marker="s", color="k", ls=""), "robot failed (time)"))
    ax.legend(
        handles + [h for h, _ in extra],
        labels + [lab for _, lab in extra],
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize=8,
        frameon=False,
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def error_figure(traj: dict, title: str, path: str, column: int = 0) -> None:
    plt = _plt()
    pose, des, t = traj["pose"][:, column], traj["desired_pose"][:, column], traj["t"][:, column]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=SIZE, sharex=True)
    for i in range(pose.shape[1]):
        a1.plot(t, np.hypot(*(des[:, i, :2] - pose[:, i, :2]).T), label=f"robot_{i}")
        a2.plot(t, np.angle(np.exp(1j * (des[:, i, 2] - pose[:, i, 2]))), label=f"robot_{i}")
    a1.set_ylabel("|p_d - p| (m)")
    a2.set_ylabel("th_d - th (rad)")
    a2.set_xlabel("t (s)")
    a1.set_title(title)
    a1.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def fobj_figure(curves: list, title: str, path: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=SIZE)
    for label, t, f in curves:
        ax.semilogy(t, np.maximum(f, 1e-6), label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("F_obj (eq. 39)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def write_all(trajectories: dict, out: str, bodies: bool = True) -> list[str]:
    """Every figure for ``{(scenario, policy, law, dt, perturb): (trajectory arrays, sim, seeds)}``, one
    set per recorded seed; returns the paths. File names carry the dt and the perturbation only when
    the set holds more than one of them, and the seed when a job recorded more than one."""
    keys = list(trajectories)
    several_dt = len({k[3] for k in keys}) > 1
    several_perturb = len({k[4] for k in keys}) > 1
    written, by_cell = [], {}
    for (scenario, policy, law, dt, perturb), (traj, sim, seeds) in trajectories.items():
        setting = (f"dt{dt:g}",) if several_dt else ()
        setting += (f"p{perturb:g}",) if several_perturb else ()
        for q, seed in enumerate(seeds):
            per_seed = (f"seed{seed}",) if len(seeds) > 1 else ()
            name = _slug(scenario, policy, law, *setting, *per_seed)
            title = f"{scenario}: {policy} ({law}), seed {seed}, dt = {dt:g} s" + (
                f", start noise {perturb:g}" if perturb else ""
            )
            p = os.path.join(out, f"traj_{name}.png")
            trajectory_figure(traj, sim, title, p, column=q, bodies=bodies)
            e = os.path.join(out, f"errors_{name}.png")
            error_figure(traj, title, e, column=q)
            written += [p, e]
            cell = (scenario, *setting, *per_seed)
            curve = (f"{policy} ({law})", traj["t"][:, q], traj["f_obj"][:, q])
            by_cell.setdefault(cell, (seed, dt, perturb, []))[3].append(curve)
    for cell, (seed, dt, perturb, curves) in by_cell.items():
        p = os.path.join(out, f"fobj_{_slug(*cell)}.png")
        noise = f", start noise {perturb:g}" if perturb else ""
        fobj_figure(curves, f"{cell[0]}: F_obj, seed {seed}, dt = {dt:g} s{noise}", p)
        written.append(p)
    return written
