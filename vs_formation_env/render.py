"""Drawing with matplotlib (imported only here, only when rendering); reads a snapshot, never changes state.

A fixed camera over the scenario's workspace: the centre path (the part
travelled darker), obstacles with their detection rings, the robots with
heading, body radius and id (a red rim while colliding), their place-holders,
the formation polygon and the C1 reference points, a scale bar in metres and a
legend.
"""

from __future__ import annotations

import numpy as np


def _pyplot(backend: str | None = None):
    try:
        import matplotlib
    except ImportError:
        raise ImportError('rendering needs matplotlib: pip install -e ".[plot]"') from None
    if backend is not None:
        matplotlib.use(backend)
    import matplotlib.pyplot as plt

    return plt


class Renderer:
    """Draws env ``b`` of a simulator; ``mode`` is ``"rgb_array"`` or ``"human"``. The camera is fixed
    on each scenario's ``bounds``."""

    def __init__(self, mode: str = "rgb_array", size_px: int = 480):
        self.mode = mode
        plt = _pyplot(None if mode == "human" else "Agg")
        self.plt = plt
        dpi = 80
        self.fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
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
        for x, y, r, R in sim.obstacles(b):
            ax.add_patch(Circle((x, y), R, fill=False, ls="--", color="tab:red", alpha=0.6))
            ax.add_patch(Circle((x, y), r, color="tab:red", alpha=0.8))
        rec = sim.record
        desired = rec.desired_pose[b]
        if len(desired) >= 3:
            ax.add_patch(Polygon(desired[:, :2], closed=True, fill=False, color="tab:green", alpha=0.5))
        ax.scatter(desired[:, 0], desired[:, 1], marker="x", color="tab:green", s=40, zorder=3)
        ax.scatter(reference[b, :, 0], reference[b, :, 1], marker="+", color="tab:orange", s=40, zorder=3)
        hit = rec.collided[b]
        for i, (x, y, th) in enumerate(rec.pose[b]):
            edge = dict(ec="red", lw=2.5) if hit[i] else dict(ec="none")
            ax.add_patch(Circle((x, y), sc.body_radius, fc="tab:blue", alpha=0.6, zorder=4, **edge))
            ax.plot(
                [x, x + 1.3 * sc.body_radius * np.cos(th)],
                [y, y + 1.3 * sc.body_radius * np.sin(th)],
                color="k",
                lw=2,
                zorder=5,
            )
            ax.text(x, y - 1.6 * sc.body_radius, str(i), ha="center", va="top", fontsize=8, zorder=6)
        self._scale_bar(ax, x0, x1, y0, y1)
        ax.legend(handles=self._legend(), loc="upper right", fontsize=7, framealpha=0.8)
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

    def close(self):
        self.plt.close(self.fig)


class DrawsFrames:
    """What every face that renders shares: a :class:`Renderer` made on the first frame (so that
    matplotlib loads only then), closed by :meth:`close_renderer`, and left out of pickles (a copy
    draws with its own). The face sets ``render_mode`` and holds ``core`` (a ``FormationCore``)."""

    _renderer = None

    def frames(self, envs) -> list:
        """Frames of the envs ``envs`` of the core's simulator."""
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
