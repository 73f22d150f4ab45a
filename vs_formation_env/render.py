"""Drawing with matplotlib (imported only here, only when rendering); reads a snapshot, never changes state.

A fixed camera over the scenario's workspace: the centre path (the part
travelled darker), obstacles where they are now with their detection rings
(a moving one with its trail over the last :data:`TRAIL_SECONDS`), the robots
with heading, body radius and id (a red rim while colliding; grey with a cross
once failed), their place-holders, the formation polygon and the C1 reference
points, a scale bar in metres and a legend.
"""

from __future__ import annotations

import math

import numpy as np

from .disturbances import obstacle_state

#: A moving obstacle's trail in a frame covers the last this many seconds.
TRAIL_SECONDS = 5.0
#: Points per oscillation period in :func:`obstacle_trail`.
TRAIL_POINTS_PER_PERIOD = 48
#: The body colour of a failed robot.
FAILED_GREY = "0.55"


def obstacle_trail(o, t0: float, t1: float) -> np.ndarray:
    """Centre of obstacle ``o`` (an :class:`~vs_formation_env.Obstacle`) at evenly spaced times from
    ``t0`` to ``t1``, both included: ``(K, 2)``, m, from the closed form
    :func:`~vs_formation_env.disturbances.obstacle_state`. ``K`` is 2 without an oscillation, else
    ``1 + ceil(TRAIL_POINTS_PER_PERIOD (t1 - t0) / period)`` (at least 2)."""
    k = 2
    if o.omega > 0.0:
        k = max(2, 1 + math.ceil(TRAIL_POINTS_PER_PERIOD * (t1 - t0) / o.period))
    times = np.linspace(t0, t1, k)
    return np.array([obstacle_state(o.x, o.y, o.vx, o.vy, o.ax, o.ay, o.omega, o.phase, t)[:2] for t in times])


def _require_matplotlib() -> None:
    """Check that matplotlib is installed (imported only here, only when rendering)."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ImportError('rendering needs matplotlib: pip install -e ".[plot]"') from None


def _pyplot():
    _require_matplotlib()
    import matplotlib.pyplot as plt

    return plt


class Renderer:
    """Draws env ``b`` of a simulator; ``mode`` is ``"rgb_array"`` or ``"human"``. The camera is fixed
    on each scenario's ``bounds``.

    An ``rgb_array`` renderer draws on a figure of its own with the Agg canvas, outside pyplot: it
    neither switches the user's matplotlib backend nor stays in pyplot's list of open figures (so a
    dropped env's figure is freed with it). ``human`` draws in a pyplot window."""

    def __init__(self, mode: str = "rgb_array", size_px: int = 480):
        self.mode = mode
        dpi = 80
        size = (size_px / dpi, size_px / dpi)
        if mode == "human":
            self.plt = _pyplot()
            self.fig = self.plt.figure(figsize=size, dpi=dpi)
        else:
            _require_matplotlib()
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.plt = None
            self.fig = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0.0, 0.0, 1.0, 1.0])
        self._scenario = None  # the scenario whose path points and bounds are cached below

    def _geometry(self, sc):
        """Path points and camera bounds of ``sc``, computed once per scenario (random sources change it)."""
        if sc is not self._scenario:
            self._scenario, self._pts, self._bounds = sc, sc.path.points(400), sc.bounds
        return self._pts, self._bounds

    def draw(self, sim, reference: np.ndarray, b: int = 0):
        from matplotlib.patches import Circle, Polygon

        ax, sc = self.ax, sim.scenarios[b]
        pts, (x0, x1, y0, y1) = self._geometry(sc)
        ax.clear()
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.plot(pts[:, 0], pts[:, 1], color="0.75", lw=1.5)
        done = pts[: int(399 * min(sim.s[b] / sc.path.s_end, 1.0)) + 1]
        ax.plot(done[:, 0], done[:, 1], color="0.35", lw=2.0)
        rec = sim.record
        t_now = float(rec.t[b])
        moving = [o for o in sc.obstacles if o.moving]
        if t_now > 0.0:
            for o in moving:
                trail = obstacle_trail(o, max(0.0, t_now - TRAIL_SECONDS), t_now)
                ax.plot(trail[:, 0], trail[:, 1], color="tab:red", lw=1.2, alpha=0.45, solid_capstyle="round")
        for x, y, r, R in sim.obstacles(b):
            ax.add_patch(Circle((x, y), R, fill=False, ls="--", color="tab:red", alpha=0.6))
            ax.add_patch(Circle((x, y), r, color="tab:red", alpha=0.8))
        desired = rec.desired_pose[b]
        if len(desired) >= 3:
            ax.add_patch(Polygon(desired[:, :2], closed=True, fill=False, color="tab:green", alpha=0.5))
        ax.scatter(desired[:, 0], desired[:, 1], marker="x", color="tab:green", s=40, zorder=3)
        ax.scatter(reference[b, :, 0], reference[b, :, 1], marker="+", color="tab:orange", s=40, zorder=3)
        hit, failed = rec.collided[b], rec.failed[b]
        body = sc.body_radius
        for i, (x, y, th) in enumerate(rec.pose[b]):
            edge = dict(ec="red", lw=2.5) if hit[i] else dict(ec="none")
            fill = FAILED_GREY if failed[i] else "tab:blue"
            ax.add_patch(Circle((x, y), body, fc=fill, alpha=0.6, zorder=4, **edge))
            ax.plot(
                [x, x + 1.3 * body * np.cos(th)],
                [y, y + 1.3 * body * np.sin(th)],
                color="0.3" if failed[i] else "k",
                lw=2,
                zorder=5,
            )
            if failed[i]:  # a cross over the body
                c = 0.7 * body
                ax.plot(
                    [x - c, x + c, np.nan, x - c, x + c], [y - c, y + c, np.nan, y + c, y - c], "k-", lw=1.5, zorder=6
                )
            label = f"{i} failed" if failed[i] else str(i)
            ax.text(x, y - 1.6 * body, label, ha="center", va="top", fontsize=8, zorder=6)
        self._scale_bar(ax, x0, x1, y0, y1)
        handles = self._legend()
        if moving:
            handles = handles + [self._extra("trail")]
        if failed.any():
            handles = handles + [self._extra("failed")]
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)
        status = "   COLLISION" if hit.any() else ""
        ax.text(
            0.02,
            0.97,
            f"t = {rec.t[b]:.2f} s   s = {rec.s[b]:.2f} / {sc.path.s_end:.2f}{status}",
            transform=ax.transAxes,
            va="top",
            color="red" if hit.any() else "k",
        )
        self.fig.canvas.draw()
        if self.mode == "human":
            self.plt.pause(0.001)
            return None
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return buf[:, :, :3].copy()

    @staticmethod
    def _scale_bar(ax, x0, x1, y0, y1) -> None:
        """A bar of a round length near 1/5 of the view, bottom left, labelled in metres."""
        span = (x1 - x0) / 5
        length = min((1, 2, 5, 10, 20, 50), key=lambda m: abs(m - span)) if span >= 0.75 else 0.5
        bx, by = x0 + 0.04 * (x1 - x0), y0 + 0.05 * (y1 - y0)
        ax.plot([bx, bx + length], [by, by], color="k", lw=3, solid_capstyle="butt")
        ax.text(bx + length / 2, by + 0.015 * (y1 - y0), f"{length:g} m", ha="center", va="bottom", fontsize=8)

    def _legend(self) -> list:
        if getattr(self, "_handles", None) is None:
            from matplotlib.lines import Line2D
            from matplotlib.patches import Patch

            self._handles = [
                Patch(fc="tab:blue", alpha=0.6, label="robot body (id), heading"),
                Line2D([], [], marker="x", color="tab:green", ls="", label="place-holder"),
                Line2D([], [], marker="+", color="tab:orange", ls="", label="C1 reference"),
                Patch(color="tab:red", alpha=0.8, label="obstacle r"),
                Line2D([], [], color="tab:red", ls="--", alpha=0.6, label="detection R"),
                Line2D([], [], color="0.35", lw=2, label="path travelled"),
            ]
        return self._handles

    @staticmethod
    def _extra(what: str):
        """The legend entry of a moving obstacle's trail or of a failed robot."""
        from matplotlib.lines import Line2D

        if what == "trail":
            return Line2D(
                [], [], color="tab:red", lw=1.2, alpha=0.45, label=f"obstacle trail, last {TRAIL_SECONDS:g} s"
            )
        return Line2D(
            [], [], marker="X", ms=8, mfc=FAILED_GREY, mec="k", ls="", alpha=0.8, label="failed robot (stands still)"
        )

    def close(self):
        if self.plt is not None:
            self.plt.close(self.fig)


class DrawsFrames:
    """What every face that renders shares: a :class:`Renderer` made on the first frame (so that
    matplotlib loads only then), closed by :meth:`close_renderer`, and left out of pickles (a copy
    draws with its own). The face sets ``render_mode`` and holds ``core`` (a ``FormationCore``)."""

    _renderer = None

    def frames(self, envs) -> list:
        """Frames of the envs ``envs`` of the core's simulator; a RuntimeError before the first reset
        (there is no state to draw yet)."""
        if self.core.sim.record is None:
            raise RuntimeError("render() called before reset(): reset the env first, there is nothing to draw yet")
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode)
        return [self._renderer.draw(self.core.sim, self.core.c1.reference, b) for b in envs]

    def close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_renderer", None)
        return state


def save_animation(frames, path: str, fps: int = 20) -> None:
    """Write rgb frames to a GIF or MP4 (by extension), via a temporary file and a rename."""
    import os

    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ImportError('writing animations needs imageio: pip install -e ".[plot]"') from None
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"animation path must end in .gif or .mp4, got {path!r}")
    if ext == ".mp4":
        import importlib.util

        if importlib.util.find_spec("imageio_ffmpeg") is None:
            raise ImportError('writing MP4 needs ffmpeg (imageio-ffmpeg): pip install -e ".[video]", or write a .gif')
    from .io import atomic_path

    with atomic_path(path) as tmp:
        if ext == ".gif":  # Pillow's GIF writer takes the frame duration in milliseconds
            import imageio.v3 as iio

            iio.imwrite(tmp, np.stack(list(frames)), extension=".gif", duration=round(1000 / fps), loop=0)
        else:
            imageio.mimsave(tmp, list(frames), fps=fps)


def record_episode(
    env, policy, path: str, seed: int | None = 0, every: int = 10, fps: int = 20, max_steps: int | None = None
) -> int:
    """Run ``policy`` (``act(observations) -> actions``) on a ParallelEnv made with
    ``render_mode="rgb_array"`` and write every ``every``-th frame to ``path`` (.gif or .mp4).

    :returns: the number of frames written.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episode needs an env made with render_mode='rgb_array'")
    obs, _ = env.reset(seed=seed)
    frames, step = [env.render()], 0
    while env.agents and (max_steps is None or step < max_steps):
        obs, *_ = env.step(policy.act(obs))
        step += 1
        if step % every == 0:
            frames.append(env.render())
    save_animation(frames, path, fps)
    return len(frames)
