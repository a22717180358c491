"""Live frames of the env (its ``render_mode``): :func:`render_frame`, :func:`show_frame`.

See :mod:`nfair_env.render` for what they draw and what they cost.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from .common import (
    TRAIL_ROWS,
    _CIRCLE,
    _GREY,
    _MAX_LABELS,
    _MAX_TRAIL_SEGMENTS,
    _RED,
    _RED_FILL,
    _recent_history,
    _slot_colours,
    _slot_zones,
    _trail_polylines,
    _triangles,
    _view_limits,
    _workspace_outlines,
    display_units,
    los_flags,
)


# ---------------------------------------------------------------------------------- live frames
class _FrameCache:
    """A Figure and its updatable artists for one env (see :func:`render_frame`)."""

    def __init__(self, env: Any) -> None:
        sc = env.scenario
        h, w = env.config.render_size
        self.key = (h, w, sc.n_slots, sc.workspace, sc.units)
        self.du = du = display_units(sc.units)
        n = sc.n_slots
        dpi = 100.0
        self.size = (h, w)
        fs = max(5.0, 8.0 * min(h / 480.0, w / 640.0))
        self.fig = fig = Figure(figsize=((w + 0.25) / dpi, (h + 0.25) / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.colours = _slot_colours(n)
        xlim, ylim, zlim = _view_limits(sc.workspace, du)
        self.span = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
        self.marker = 0.035 * self.span * min(1.0, math.sqrt(10.0 / max(n, 1)))
        top_out, side_out = _workspace_outlines(sc.workspace, du)

        # top view (left), square in data units; side view (right)
        self.ax_top = ax = fig.add_axes((0.095, 0.09, 0.56, 0.80))
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.plot(top_out[:, 0], top_out[:, 1], color="0.35", lw=0.9, ls="--")
        ax.set_xlabel(f"x [{du.length_label}]", fontsize=fs)
        ax.set_ylabel(f"y [{du.length_label}]", fontsize=fs)
        ax.set_title("top view", fontsize=fs)
        ax.tick_params(labelsize=fs * 0.85)
        self.trails = LineCollection([], linewidths=1.0, zorder=1)
        ax.add_collection(self.trails)
        self.zones = PolyCollection([], linewidths=0.6, zorder=2)
        ax.add_collection(self.zones)
        self.goal_arrows = LineCollection([], linewidths=1.0, zorder=3)
        ax.add_collection(self.goal_arrows)
        self.goals = ax.scatter(
            np.zeros(n), np.zeros(n), marker="x", s=(fs * 3.5), c=self.colours, linewidths=1.2, zorder=3
        )
        self.planes = PolyCollection([], linewidths=0.5, zorder=4)
        ax.add_collection(self.planes)
        self.labels = [
            ax.text(0, 0, str(i + 1), fontsize=fs * 0.85, zorder=5, clip_on=True)
            for i in range(n if n <= _MAX_LABELS else 0)
        ]

        self.ax_side = axs = fig.add_axes((0.745, 0.09, 0.235, 0.80))
        axs.set_xlim(*xlim)
        axs.set_ylim(*zlim)
        axs.plot(side_out[:, 0], side_out[:, 1], color="0.35", lw=0.9, ls="--")
        axs.set_xlabel(f"x [{du.length_label}]", fontsize=fs)
        axs.set_ylabel(f"z [{du.alt_label}]", fontsize=fs)
        axs.set_title("side view (x-z)", fontsize=fs)
        axs.tick_params(labelsize=fs * 0.85)
        self.side_trails = LineCollection([], linewidths=1.0, zorder=1)
        axs.add_collection(self.side_trails)
        self.side_zones = PolyCollection([], linewidths=0.6, zorder=2)
        axs.add_collection(self.side_zones)
        self.side_goals = axs.scatter(
            np.zeros(n), np.zeros(n), marker="x", s=(fs * 3.0), c=self.colours, linewidths=1.0, zorder=3
        )
        self.side_planes = axs.scatter(np.zeros(n), np.zeros(n), s=fs * 2.5, zorder=4, linewidths=0.5)
        self.title = fig.suptitle("", fontsize=fs * 1.05, y=0.985)
        self.dynamic = [
            (ax, [self.trails, self.zones, self.goal_arrows, self.goals, self.planes, *self.labels]),
            (axs, [self.side_trails, self.side_zones, self.side_goals, self.side_planes]),
            (fig, [self.title]),
        ]
        for _, arts in self.dynamic:
            for a in arts:
                a.set_animated(True)
        self.background = None

    def update(self, env: Any) -> None:
        sc, du = env.scenario, self.du
        st = env.traffic  # a batch of one: row 0
        n = sc.n_slots
        zones = _slot_zones(env)
        act = np.asarray(st.active[0], bool)
        lpos = np.asarray(st.pos[0], dtype=float)
        xy = lpos[:, :2] / du.length
        xz = np.stack([lpos[:, 0] / du.length, lpos[:, 2] / du.alt], axis=-1)
        los, n_pairs = los_flags(lpos, zones[0], zones[1], act)
        col = self.colours.copy()
        col[~act] = _GREY

        # protected zones (active aircraft only), red when in LoS
        a_idx = np.flatnonzero(act)
        rh = np.asarray(zones[0])[a_idx][:, None, None] / du.length
        self.zones.set_verts(xy[a_idx][:, None, :] + rh * _CIRCLE[None, :, :])
        face = col[a_idx].copy()
        face[:, 3] = 0.10
        edge = col[a_idx].copy()
        edge[:, 3] = 0.7
        face[los[a_idx]] = _RED_FILL
        edge[los[a_idx]] = _RED
        self.zones.set_facecolor(face)
        self.zones.set_edgecolor(edge)
        half = np.stack([np.asarray(zones[0])[a_idx] / du.length, np.asarray(zones[1])[a_idx] / du.alt], axis=-1)
        box = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
        self.side_zones.set_verts(xz[a_idx][:, None, :] + half[:, None, :] * box[None, :, :])
        self.side_zones.set_facecolor(face)
        self.side_zones.set_edgecolor(edge)

        # aircraft markers
        size = self.marker
        self.planes.set_verts(_triangles(xy, np.asarray(st.heading[0], float), size))
        self.planes.set_facecolor(col)
        pedge = np.zeros((n, 4))
        pedge[:, 3] = 0.8
        pedge[los] = _RED
        self.planes.set_edgecolor(pedge)
        self.planes.set_linewidth(np.where(los, 1.5, 0.5))
        self.side_planes.set_offsets(xz)
        self.side_planes.set_facecolor(col)
        self.side_planes.set_edgecolor(pedge)
        for i, t in enumerate(self.labels):
            t.set_position((xy[i, 0] + 0.6 * size, xy[i, 1] + 0.6 * size))
            t.set_color("0.5" if not act[i] else ("red" if los[i] else "black"))

        # goals and goal-heading arrows
        g = np.asarray(st.goal[0], dtype=float)
        gxy = g[:, :2] / du.length
        gh = np.asarray(st.goal_heading[0], dtype=float)
        tip = gxy + 1.6 * size * np.stack([np.cos(gh), np.sin(gh)], axis=-1)
        back = 0.45 * size * np.stack([np.cos(gh + 2.6), np.sin(gh + 2.6)], axis=-1)
        back2 = 0.45 * size * np.stack([np.cos(gh - 2.6), np.sin(gh - 2.6)], axis=-1)
        arrows = np.concatenate(
            [np.stack([gxy, tip], axis=1), np.stack([tip, tip + back], axis=1), np.stack([tip, tip + back2], axis=1)]
        )
        self.goal_arrows.set_segments(arrows)
        self.goal_arrows.set_color(np.tile(self.colours, (3, 1)))
        self.goals.set_offsets(gxy)
        self.side_goals.set_offsets(np.stack([g[:, 0] / du.length, g[:, 2] / du.alt], axis=-1))

        # trails from the recorded history
        rec = _recent_history(env, TRAIL_ROWS)
        if rec is not None and rec[0].shape[0] >= 2 and rec[0].shape[1] == n:
            lines, slot, age = _trail_polylines(rec[0], rec[1].astype(bool), _MAX_TRAIL_SEGMENTS)
            tc = self.colours[slot].copy()
            tc[:, 3] = 0.85 - 0.65 * age
            tc[~act[slot], 3] *= 0.5
            scale = np.array([du.length, du.length, du.alt])
            self.trails.set_segments([ln[:, :2] / du.length for ln in lines])
            self.trails.set_color(tc)
            self.side_trails.set_segments([ln[:, ::2] / scale[::2] for ln in lines])
            self.side_trails.set_color(tc)
        else:
            self.trails.set_segments([])
            self.side_trails.set_segments([])

        # title
        parts = [f"{sc.name}   t = {st.time[0]:.6g} {du.time_label}", f"flying {int(act.sum())}/{n}"]
        mt = getattr(env, "_metrics", None)
        if mt is not None and hasattr(mt, "arrived") and hasattr(mt, "collided"):
            parts.append(f"arrived {int(np.count_nonzero(mt.arrived))}")
            parts.append(f"collided {int(np.count_nonzero(mt.collided))}")
        parts.append(f"LoS pairs {n_pairs}")
        self.title.set_text("   ".join(parts))
        self.title.set_color("red" if n_pairs else "black")

    def draw(self) -> np.ndarray:
        """Blit: the static figure (axes, ticks, outlines) is drawn once and restored; only the
        animated artists are drawn per frame."""
        if self.background is None:
            self.canvas.draw()
            self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        else:
            self.canvas.restore_region(self.background)
        for ax, arts in self.dynamic:
            for a in arts:
                ax.draw_artist(a)
        buf = np.asarray(self.canvas.buffer_rgba())
        h, w = self.size
        out = np.full((h, w, 3), 255, np.uint8)
        hh, ww = min(h, buf.shape[0]), min(w, buf.shape[1])
        out[:hh, :ww] = buf[:hh, :ww, :3]
        return out


_CACHE: "weakref.WeakKeyDictionary[Any, _FrameCache]" = weakref.WeakKeyDictionary()


def render_frame(env: Any) -> np.ndarray:
    """Draw the env's current traffic; returns an ``(H, W, 3)`` uint8 RGB frame.

    ``(H, W)`` is ``env.config.render_size``. Top view (x-y) and side view (x-z); see the
    module docstring for what is drawn. The Figure is cached per env and rebuilt only when
    the frame size, number of aircraft, workspace or units change. Measured: ~15 ms per
    640x480 frame for ``paper5`` with full trails, ~26 ms with 40 aircraft (2-core CPU,
    matplotlib 3.11, Agg; see the module docstring).
    """
    cache = _CACHE.get(env)
    sc = env.scenario
    key = (*env.config.render_size, sc.n_slots, sc.workspace, sc.units)
    if cache is None or cache.key != key:
        cache = _FrameCache(env)
        _CACHE[env] = cache
    cache.update(env)
    return cache.draw()


def show_frame(frame: np.ndarray, fig: Any = None) -> Any:
    """Show ``frame`` in a pyplot window (``render_mode="human"``); returns the figure.

    Creates the figure on the first call (or when its window was closed), then only updates
    the image. Under a non-interactive backend (Agg, headless runs) the figure is drawn and
    nothing is shown, so this never fails for lack of a display. The global backend is never
    changed.
    """
    import matplotlib.pyplot as plt

    frame = np.asarray(frame)
    if fig is None or not plt.fignum_exists(fig.number):
        h, w = frame.shape[:2]
        fig = plt.figure(figsize=(w / 100.0, h / 100.0), dpi=100)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        ax.imshow(frame, interpolation="nearest")
    else:
        ims = fig.axes[0].images if fig.axes else []
        if ims:
            ims[0].set_data(frame)
        else:
            fig.clf()
            ax = fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            ax.imshow(frame, interpolation="nearest")
    if getattr(type(fig.canvas), "required_interactive_framework", None) is None:
        fig.canvas.draw()  # non-interactive (Agg): nothing to show
    else:
        plt.pause(0.001)
    return fig
