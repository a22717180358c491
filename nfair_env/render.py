"""Rendering: live frames of the env and episode figures (matplotlib, Agg, no pyplot state).

Live frames (what ``env.render()`` uses)
    :func:`render_frame` draws the current traffic into an ``(H, W, 3)`` uint8 array of
    ``env.config.render_size`` = (H, W): a **top view** (x-y) with the workspace outline,
    heading-oriented aircraft triangles coloured per slot (numbered 1..N for N <= 12), goals
    as crosses with goal-heading arrows, recent trails (from the recorded history, which the
    env keeps whenever a render mode is set), protected-zone circles of radius ``sep_h``, and
    a **side view** (x-z) with the protected zones as 2 sep_h x 2 sep_v rectangles. Aircraft
    in loss of separation (horizontal distance < max(sep_h) of the pair *and* |dz| < max(sep_v))
    are drawn with a red zone; finished aircraft are greyed and lose their zone. The title
    gives the scenario, time, flying/arrived/collided counts and the number of LoS pairs.

    It draws with :class:`matplotlib.figure.Figure` + ``FigureCanvasAgg`` directly (never
    pyplot, never touching the global backend). One Figure per env is built on the first
    call and cached (a :class:`weakref.WeakKeyDictionary` keyed by the env); it is drawn in
    full once, and later frames restore that background and redraw only the moving artists
    (blitting). Trails are a few NaN-broken polylines per aircraft (fading in 5 age bands).
    Measured (2-core CPU shared with other jobs, 640x480, matplotlib 3.11, after 500 steps so
    the 400-row trails are full): ``paper5`` (5 aircraft) ~14-16 ms per frame, ``head_on_atc``
    ~11-12 ms, ``random`` with 40 aircraft ~25-27 ms. The first frame of an env builds the
    figure (~0.1-0.15 s; ~0.5 s for the first one in a process: imports and font cache).

    :func:`show_frame` shows such a frame in a pyplot window (``render_mode="human"``); under a
    non-interactive backend (Agg, headless) it only draws the figure.

Episode figures
    :func:`plot_episode` writes the three figures of the seed paper's figures 5-7 (3D paths;
    u and omega vs t; w vs t) from ``env.history``; :func:`plot_top_view` writes a 2D top view
    of a whole episode. Both write PNGs atomically (temporary file in the target folder, then
    :func:`os.replace`).

Units
    Everything is drawn in display units chosen from ``scenario.units``
    (:func:`display_units`): "normalised" keeps the paper's frame ("length units",
    "time units"); "si" shows x/y in NM, z in flight levels (FL, 100 ft), t in s, u in kt,
    w in fpm and omega in deg/s. Conversion is for display only.
"""

from __future__ import annotations

import math
import os
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .sim.kernels import horizontal_distance, in_los, normalised_separation, pair_zone
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from .units import DEG, FL, FPM, KT, NM

__all__ = [
    "DisplayUnits", "display_units", "render_frame", "show_frame", "plot_episode", "plot_top_view",
    "los_flags", "TRAIL_ROWS",
]

#: Rows of the recorded history (substeps) shown as trails in live frames.
TRAIL_ROWS = 400
#: At most this many trail segments per frame (the trail is subsampled beyond it).
_MAX_TRAIL_SEGMENTS = 20000
#: Trails fade in this many steps (one polyline per aircraft and band).
_TRAIL_BANDS = 5
#: Aircraft numbers are written next to the markers up to this many aircraft.
_MAX_LABELS = 12
#: Rows per chunk when checking loss of separation over a whole episode.
_LOS_CHUNK_PAIRS = 2_000_000

_GREY = (0.6, 0.6, 0.6, 0.5)
_RED = (0.85, 0.05, 0.05, 1.0)
_RED_FILL = (1.0, 0.2, 0.2, 0.28)
_CIRCLE = np.stack([np.cos(np.linspace(0, 2 * np.pi, 41)), np.sin(np.linspace(0, 2 * np.pi, 41))], axis=-1)
_OUTLINE = np.stack([np.cos(np.linspace(0, 2 * np.pi, 181)), np.sin(np.linspace(0, 2 * np.pi, 181))], axis=-1)


# ---------------------------------------------------------------------------------- units
@dataclass(frozen=True)
class DisplayUnits:
    """Display-unit factors: a value shown = value in the scenario's units / factor."""

    length: float
    length_label: str
    alt: float
    alt_label: str
    time: float
    time_label: str
    speed: float
    speed_label: str
    vspeed: float
    vspeed_label: str
    rate: float
    rate_label: str


_NORMALISED_UNITS = DisplayUnits(
    1.0, "length units", 1.0, "length units", 1.0, "time units",
    1.0, "length units / time unit", 1.0, "length units / time unit", 1.0, "rad / time unit",
)
_SI_UNITS = DisplayUnits(NM, "NM", FL, "FL", 1.0, "s", KT, "kt", FPM, "fpm", DEG, "deg/s")


def display_units(units: str) -> DisplayUnits:
    """The :class:`DisplayUnits` for a scenario's ``units`` ("normalised" or "si")."""
    if units == "normalised":
        return _NORMALISED_UNITS
    if units == "si":
        return _SI_UNITS
    raise ValueError(f"units must be 'normalised' or 'si', got {units!r}")


def _slot_zones(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """(N,) horizontal and vertical zones per slot: the scenario's, or for timed traffic (flows,
    whose scenario lists flights) the live slot rows of the env's simulator (copy ``env.b`` of a
    :class:`~nfair_env.sim.view.CopyView`, else copy 0)."""
    sc = env.scenario
    sim = getattr(env, "sim", None)
    if sc.is_timed and sim is not None:
        b = int(getattr(env, "b", 0))
        return sim.scenarios.sep_h[b], sim.scenarios.sep_v[b]
    return np.asarray(sc.sep_h), np.asarray(sc.sep_v)


def _slot_colours(n: int) -> np.ndarray:
    """(n, 4) RGBA, one colour per slot (tab10, then evenly spaced hues beyond 10)."""
    from matplotlib import colormaps

    if n <= 10:
        return colormaps["tab10"](np.arange(n))
    return colormaps["hsv"](np.linspace(0.0, 1.0, n, endpoint=False))


# ---------------------------------------------------------------------------------- geometry
def los_flags(pos: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, int]:
    """Loss of separation among the ``active`` aircraft.

    A pair is in LoS iff its horizontal distance < max(sep_h_i, sep_h_j) and
    |dz| < max(sep_v_i, sep_v_j).

    Returns:
        (N,) bool, aircraft in LoS with at least one other; and the number of LoS pairs.
    """
    pos = np.asarray(pos, dtype=float)
    n = pos.shape[0]
    flags = np.zeros(n, bool)
    act = np.flatnonzero(active)
    if act.size < 2:
        return flags, 0
    p, sh, sv = pos[act], np.asarray(sep_h)[act], np.asarray(sep_v)[act]
    m = act.size
    rows = max(1, _LOS_CHUNK_PAIRS // m)
    pairs = 0
    for a in range(0, m, rows):  # bounded: ceil(m / rows) chunks
        b = min(m, a + rows)
        d = p[None, :, :] - p[a:b, None, :]
        zone_h, zone_v = pair_zone(sh[a:b, None], sh[None, :]), pair_zone(sv[a:b, None], sv[None, :])
        los = in_los(normalised_separation(horizontal_distance(d[..., 0], d[..., 1]), d[..., 2], zone_h, zone_v))
        los &= np.arange(a, b)[:, None] < np.arange(m)[None, :]  # i < j, each pair once
        pairs += int(np.count_nonzero(los))
        flags[act[a:b]] |= los.any(axis=1)
        flags[act] |= los.any(axis=0)
    return flags, pairs


def _triangles(xy: np.ndarray, heading: np.ndarray, size: float) -> np.ndarray:
    """(N, 4, 2) heading-oriented aircraft markers (nose at +size along the heading)."""
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    local = np.array([[1.0, 0.0], [-0.6, 0.5], [-0.3, 0.0], [-0.6, -0.5]]) * size
    x = local[None, :, 0] * c - local[None, :, 1] * s
    y = local[None, :, 0] * s + local[None, :, 1] * c
    return np.stack([x, y], axis=-1) + xy[:, None, :]


def _workspace_outlines(ws, du: DisplayUnits) -> tuple[np.ndarray, np.ndarray]:
    """Top-view and x-z side-view outlines of the workspace, display units, (K, 2) each."""
    cx, cy, cz = ws.center
    r = ws.radius
    top = np.stack([cx + r * _OUTLINE[:, 0], cy + r * _OUTLINE[:, 1]], axis=-1) / du.length
    if ws.shape == "sphere":
        side = np.stack([(cx + r * _OUTLINE[:, 0]) / du.length, (cz + r * _OUTLINE[:, 1]) / du.alt], axis=-1)
    else:
        side = np.array([[cx - r, ws.z_min], [cx + r, ws.z_min], [cx + r, ws.z_max], [cx - r, ws.z_max],
                         [cx - r, ws.z_min]]) / np.array([du.length, du.alt])
    return top, side


def _view_limits(ws, du: DisplayUnits) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """x, y, z display limits covering the workspace with a margin."""
    cx, cy, cz = ws.center
    r = ws.radius * 1.08
    if ws.shape == "sphere":
        zlo, zhi = cz - r, cz + r
    else:
        pad = 0.08 * (ws.z_max - ws.z_min)
        zlo, zhi = ws.z_min - pad, ws.z_max + pad
    return ((cx - r) / du.length, (cx + r) / du.length), ((cy - r) / du.length, (cy + r) / du.length), \
        (zlo / du.alt, zhi / du.alt)


def _recent_history(env: Any, rows: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(pos (K, N, 3), active (K, N)) of the last ``rows`` recorded rows, or None."""
    hist = getattr(env, "_hist", None)
    if isinstance(hist, Mapping) and getattr(env, "_record", False):
        pos_rows, act_rows = hist.get("pos"), hist.get("active")
        if not pos_rows or act_rows is None or len(act_rows) != len(pos_rows):
            return None
        return np.asarray(pos_rows[-rows:]), np.asarray(act_rows[-rows:])
    try:
        h = env.history
    except (ValueError, RuntimeError, AttributeError):
        return None
    return np.asarray(h["pos"])[-rows:], np.asarray(h["active"])[-rows:]


def _trail_polylines(pos: np.ndarray, active: np.ndarray, max_segments: int,
                     bands: int = _TRAIL_BANDS) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Trails as a few NaN-broken polylines: one per (aircraft, age band).

    The rows are subsampled to at most ~``max_segments`` segments in all. A segment joins
    sampled rows a < b of one aircraft iff it was active in every row of [a, b), so finished
    aircraft stop and respawned ones do not jump (invalid segments become NaN breaks).

    Returns:
        lines: list of (L, 3) vertex arrays; slot (len(lines),) the aircraft of each;
        age (len(lines),) in [0, 1] (0 = newest band).
    """
    k, n = active.shape
    if k < 2:
        return [], np.zeros(0, int), np.zeros(0)
    stride = max(1, math.ceil((k - 1) * n / max_segments))
    idx = np.arange(k - 1, -1, -stride)[::-1]
    if idx.size < 2:
        idx = np.array([0, k - 1])
    gaps = np.concatenate([np.zeros((1, n), int), np.cumsum(~active, axis=0)])  # inactive rows before r
    a, b = idx[:-1], idx[1:]
    valid = (gaps[b] - gaps[a]) == 0  # (M, N): flew over every substep of [a, b)
    seg = np.stack([pos[a], pos[b]], axis=1)  # (M, 2, N, 3)
    seg = np.where(valid[:, None, :, None], seg, np.nan)
    m = a.size
    nb = max(1, min(bands, m))
    edges = np.linspace(0, m, nb + 1).astype(int)
    lines, slot, age = [], [], []
    for j in range(nb):  # bounded: nb <= bands
        lo, hi = edges[j], edges[j + 1]
        if hi <= lo:
            continue
        part = valid[lo:hi]
        chunk = seg[lo:hi]  # (S, 2, N, 3)
        for i in np.flatnonzero(part.any(axis=0)):  # bounded: N
            lines.append(chunk[:, :, i, :].reshape(-1, 3))
            slot.append(i)
            age.append((nb - 1 - j) / max(1, nb - 1))
    return lines, np.asarray(slot, int), np.asarray(age, float)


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
        self.goals = ax.scatter(np.zeros(n), np.zeros(n), marker="x", s=(fs * 3.5), c=self.colours, linewidths=1.2,
                                zorder=3)
        self.planes = PolyCollection([], linewidths=0.5, zorder=4)
        ax.add_collection(self.planes)
        self.labels = [ax.text(0, 0, str(i + 1), fontsize=fs * 0.85, zorder=5, clip_on=True)
                       for i in range(n if n <= _MAX_LABELS else 0)]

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
        self.side_goals = axs.scatter(np.zeros(n), np.zeros(n), marker="x", s=(fs * 3.0), c=self.colours,
                                      linewidths=1.0, zorder=3)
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
        arrows = np.concatenate([np.stack([gxy, tip], axis=1), np.stack([tip, tip + back], axis=1),
                                 np.stack([tip, tip + back2], axis=1)])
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


# ---------------------------------------------------------------------------------- episode figures
def _check_history(history: Mapping[str, Any], n: int) -> dict[str, np.ndarray]:
    need = ("t", "pos", "u", "w", "omega", "active")
    missing = [k for k in need if k not in history]
    if missing:
        raise ValueError(f"history is missing keys {missing}; pass env.history")
    h = {k: np.asarray(history[k]) for k in history}
    t = h["t"]
    if t.ndim != 1 or t.shape[0] < 1:
        raise ValueError(f"history['t'] must have shape (T,) with T >= 1, got {t.shape}")
    tt = t.shape[0]
    if h["pos"].shape != (tt, n, 3):
        raise ValueError(f"history['pos'] must have shape ({tt}, {n}, 3) for this scenario, got {h['pos'].shape}")
    for k in ("u", "w", "omega", "active"):
        if h[k].shape != (tt, n):
            raise ValueError(f"history[{k!r}] must have shape ({tt}, {n}), got {h[k].shape}")
    h["active"] = h["active"].astype(bool)
    return h


def _runs(active: np.ndarray) -> list[slice]:
    """Row ranges over which one aircraft is plotted: while active, plus its last active sample.

    Row r is kept iff active[r] or active[r-1]; a new run starts where an aircraft becomes
    active again (a respawn), so no line joins two flights.
    """
    a = np.asarray(active, bool)
    prev = np.concatenate([[False], a[:-1]])
    keep = a | prev
    start = a & ~prev
    runs = []
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return runs
    cut = np.flatnonzero(start[idx[1:]] | (np.diff(idx) > 1)) + 1  # bounded by T
    for part in np.split(idx, cut):
        runs.append(slice(int(part[0]), int(part[-1]) + 1))
    return runs


def _output_paths(path: str | os.PathLike, suffixes: tuple[str, ...], default_stem: str) -> list[Path]:
    p = Path(path)
    if p.is_dir() or str(path).endswith(("/", os.sep)):
        folder, stem = p, default_stem
    else:
        folder, stem = p.parent, (p.stem if p.suffix.lower() == ".png" else p.name)
    folder.mkdir(parents=True, exist_ok=True)
    return [folder / f"{stem}{s}.png" for s in suffixes]


def _save_atomic(fig: Figure, path: Path, dpi: float) -> Path:
    """Write ``fig`` as a PNG at ``path`` via a temporary file in the same folder + os.replace."""
    from .fileio import atomic_path

    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


def _legend(ax, n: int, fs: float, **kw) -> None:
    if n <= _MAX_LABELS:
        ax.legend(fontsize=fs, **kw)


def plot_episode(
    history: Mapping[str, Any], scenario: Any, path: str | os.PathLike, title: str | None = None, dpi: float = 120.0,
) -> list[Path]:
    """Draw an episode like the seed paper's figures 5-7 and write three PNGs.

    Args:
        history: ``env.history`` (keys t (T,), pos (T, N, 3), u, w, omega, active (T, N);
            controls at row r were applied over the substep ending at t[r]; row 0 is the
            initial state). Each aircraft is drawn only while active, plus its last active
            sample; controls are drawn as steps held over their substep.
        scenario: the episode's :class:`~nfair_env.scenarios.Scenario` (``env.scenario``):
            goals, u_d, omega_max, workspace, units and name.
        path: either a file path whose stem prefixes the outputs
            (``out/ep.png`` or ``out/ep`` -> ``out/ep_paths.png``, ``out/ep_speeds.png``,
            ``out/ep_vertical.png``), or an existing directory (or one ending in "/"), in
            which case the stem is ``episode``. Missing folders are created.
        title: figure title prefix (default: the scenario's name).
        dpi: resolution of the PNGs.

    Returns:
        The three paths [paths, speeds, vertical]: (1) 3D paths with start markers (o),
        goals (x) and labels "aircraft 1..N"; (2) horizontal speed u and turn rate omega vs t
        (stacked, dashed line at u_d, dotted at +-omega_max); (3) vertical speed w vs t.
        Each file is written atomically.
    """
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

    n = scenario.n_aircraft
    h = _check_history(history, n)
    du = display_units(scenario.units)
    out = _output_paths(path, ("_paths", "_speeds", "_vertical"), "episode")
    name = title if title is not None else scenario.name
    col = _slot_colours(n)
    t = h["t"] / du.time
    pos = h["pos"]
    runs = [_runs(h["active"][:, i]) for i in range(n)]
    fs = 8.0

    # (1) 3D paths
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    x, y, z = pos[..., 0] / du.length, pos[..., 1] / du.length, pos[..., 2] / du.alt
    for i in range(n):
        for k, r in enumerate(runs[i]):
            ax.plot(x[r, i], y[r, i], z[r, i], color=col[i], lw=1.4, label=f"aircraft {i + 1}" if k == 0 else None)
        ax.scatter([x[0, i]], [y[0, i]], [z[0, i]], color=col[i], marker="o", s=22, depthshade=False)
    g = np.asarray(scenario.goal_pos)
    ax.scatter(g[:, 0] / du.length, g[:, 1] / du.length, g[:, 2] / du.alt, c=col, marker="x", s=40,
               depthshade=False, linewidths=1.5)
    ax.scatter([], [], [], color="0.3", marker="o", s=22, label="start")
    ax.scatter([], [], [], color="0.3", marker="x", s=40, label="goal")
    ax.set_xlabel(f"x [{du.length_label}]", fontsize=fs)
    ax.set_ylabel(f"y [{du.length_label}]", fontsize=fs)
    ax.set_zlabel(f"z [{du.alt_label}]", fontsize=fs)
    ax.tick_params(labelsize=fs * 0.85)
    # limits: data + goals, each axis at least a fraction of the horizontal extent (a flat or
    # straight episode must not blow round-off up into a visible spread)
    lims = [(float(min(np.nanmin(v), gv.min())), float(max(np.nanmax(v), gv.max()))) for v, gv in
            ((x, g[:, 0] / du.length), (y, g[:, 1] / du.length), (z, g[:, 2] / du.alt))]
    hspan = max(lims[0][1] - lims[0][0], lims[1][1] - lims[1][0], 1e-9)
    if scenario.units == "normalised":
        zmin_span = 0.25 * hspan
    else:
        zmin_span = 4.0 * float(np.max(scenario.sep_v)) / du.alt
    spans = []
    for k, (lo, hi) in enumerate(lims):
        span = max(hi - lo, 0.5 * hspan if k < 2 else zmin_span) * 1.06
        mid = 0.5 * (lo + hi)
        (ax.set_xlim, ax.set_ylim, ax.set_zlim)[k](mid - span / 2, mid + span / 2)
        spans.append(span)
    if scenario.units == "normalised":  # same units on all axes: true proportions
        ax.set_box_aspect(tuple(spans))
    else:  # NM vs FL: a flattened box
        ax.set_box_aspect((spans[0] / max(spans[:2]), spans[1] / max(spans[:2]), 0.6))
    ax.set_title(f"{name}: paths", fontsize=fs * 1.2)
    _legend(ax, n, fs * 0.85, loc="upper left")
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.05, top=0.93)
    _save_atomic(fig, out[0], dpi)

    # (2) u and omega vs t
    fig = Figure(figsize=(6.4, 5.2))
    ax_u, ax_w = fig.subplots(2, 1, sharex=True)
    u, om = h["u"] / du.speed, h["omega"] / du.rate
    for i in range(n):
        for k, r in enumerate(runs[i]):
            lab = f"aircraft {i + 1}" if k == 0 else None
            ax_u.plot(t[r], u[r, i], color=col[i], lw=1.1, drawstyle="steps-pre", label=lab)
            ax_w.plot(t[r], om[r, i], color=col[i], lw=1.1, drawstyle="steps-pre")
    for k, ud in enumerate(np.unique(np.asarray(scenario.limits.u_desired))):
        ax_u.axhline(ud / du.speed, color="k", ls="--", lw=0.9, label="$u_d$" if k == 0 else None)
    for k, wm in enumerate(np.unique(np.asarray(scenario.limits.omega_max))):
        for sgn in (1, -1):
            ax_w.axhline(sgn * wm / du.rate, color="0.4", ls=":", lw=0.8,
                         label=r"$\pm\omega_{max}$" if (k == 0 and sgn == 1) else None)
    ax_u.set_ylabel(f"u [{du.speed_label}]", fontsize=fs)
    ax_w.set_ylabel(f"$\\omega$ [{du.rate_label}]", fontsize=fs)
    ax_w.set_xlabel(f"t [{du.time_label}]", fontsize=fs)
    ax_u.set_title(f"{name}: horizontal speed and turn rate", fontsize=fs * 1.2)
    for a in (ax_u, ax_w):
        a.grid(alpha=0.3)
        a.tick_params(labelsize=fs * 0.85)
    _legend(ax_u, n, fs * 0.8, loc="best", ncol=2)
    if n <= _MAX_LABELS:
        ax_w.legend(fontsize=fs * 0.8, loc="best")
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.1, top=0.93, hspace=0.12)
    _save_atomic(fig, out[1], dpi)

    # (3) w vs t
    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.add_subplot()
    w = h["w"] / du.vspeed
    for i in range(n):
        for k, r in enumerate(runs[i]):
            ax.plot(t[r], w[r, i], color=col[i], lw=1.1, drawstyle="steps-pre",
                    label=f"aircraft {i + 1}" if k == 0 else None)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel(f"t [{du.time_label}]", fontsize=fs)
    ax.set_ylabel(f"w [{du.vspeed_label}]", fontsize=fs)
    ax.set_title(f"{name}: vertical speed", fontsize=fs * 1.2)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=fs * 0.85)
    _legend(ax, n, fs * 0.8, loc="best", ncol=2)
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.14, top=0.9)
    _save_atomic(fig, out[2], dpi)
    return out


def _episode_los_points(pos: np.ndarray, active: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray,
                        max_points: int = 3000) -> np.ndarray:
    """(K, 2) row/slot indices of samples in LoS (subsampled to at most ``max_points``)."""
    tt, n = active.shape
    if n < 2:
        return np.zeros((0, 2), int)
    iu, ju = np.triu_indices(n, 1)
    shp = pair_zone(sep_h[iu], sep_h[ju])
    svp = pair_zone(sep_v[iu], sep_v[ju])
    rows = max(1, _LOS_CHUNK_PAIRS // iu.size)
    hits = []
    for a in range(0, tt, rows):  # bounded: ceil(T / rows) chunks
        p = pos[a:a + rows]
        act = active[a:a + rows]
        d = p[:, ju] - p[:, iu]
        los = in_los(normalised_separation(horizontal_distance(d[..., 0], d[..., 1]), d[..., 2], shp, svp))
        los &= act[:, iu] & act[:, ju]
        r, k = np.nonzero(los)
        if r.size:
            hits.append(np.stack([np.concatenate([r, r]) + a, np.concatenate([iu[k], ju[k]])], axis=-1))
    if not hits:
        return np.zeros((0, 2), int)
    pts = np.unique(np.concatenate(hits), axis=0)
    if pts.shape[0] > max_points:
        pts = pts[np.linspace(0, pts.shape[0] - 1, max_points).astype(int)]
    return pts


def plot_top_view(
    history: Mapping[str, Any], scenario: Any, path: str | os.PathLike, title: str | None = None, dpi: float = 120.0,
) -> Path:
    """Write a 2D top view (x-y) of a whole episode as a PNG; returns its path.

    Shows the workspace outline, each aircraft's path while active (colour per slot,
    "aircraft 1..N"), start markers (o), goals (x) with goal-heading arrows, final positions
    as heading-oriented triangles, and samples in loss of separation as red dots.

    Args:
        history: ``env.history`` (see :func:`plot_episode`). scenario: ``env.scenario``.
        path: the PNG file (".png" is appended if missing), or an existing directory (or one
            ending in "/") -> ``<dir>/episode_top.png``. Written atomically.
        title: title prefix (default: the scenario's name). dpi: resolution.
    """
    n = scenario.n_aircraft
    h = _check_history(history, n)
    du = display_units(scenario.units)
    p = Path(path)
    if p.is_dir() or str(path).endswith(("/", os.sep)):
        p.mkdir(parents=True, exist_ok=True)
        out = p / "episode_top.png"
    else:
        out = p if p.suffix.lower() == ".png" else p.with_name(p.name + ".png")
        out.parent.mkdir(parents=True, exist_ok=True)
    col = _slot_colours(n)
    pos = h["pos"]
    act = h["active"]
    xy = pos[..., :2] / du.length
    fs = 8.0
    fig = Figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot()
    top_out, _ = _workspace_outlines(scenario.workspace, du)
    ax.plot(top_out[:, 0], top_out[:, 1], color="0.35", lw=0.9, ls="--", label="workspace")
    xlim, ylim, _ = _view_limits(scenario.workspace, du)
    span = max(xlim[1] - xlim[0], ylim[1] - ylim[0])
    size = 0.02 * span * min(1.0, math.sqrt(10.0 / max(n, 1)))
    last = np.zeros(n, int)
    for i in range(n):
        for k, r in enumerate(_runs(act[:, i])):
            ax.plot(xy[r, i, 0], xy[r, i, 1], color=col[i], lw=1.3, label=f"aircraft {i + 1}" if k == 0 else None)
            last[i] = r.stop - 1
        ax.plot([xy[0, i, 0]], [xy[0, i, 1]], "o", color=col[i], ms=4.5)
    g = np.asarray(scenario.goal_pos)[:, :2] / du.length
    gh = np.asarray(scenario.goal_heading)
    ax.scatter(g[:, 0], g[:, 1], c=col, marker="x", s=40, linewidths=1.5, zorder=6)
    ax.quiver(g[:, 0], g[:, 1], np.cos(gh) * 2.5 * size, np.sin(gh) * 2.5 * size, color=col, angles="xy",
              scale_units="xy", scale=1.0, width=0.004, zorder=3)
    if "heading" in h and h["heading"].shape == act.shape:
        tri = _triangles(xy[last, np.arange(n)], h["heading"][last, np.arange(n)], size)
        ax.add_collection(PolyCollection(tri, facecolors=col, edgecolors="k", linewidths=0.4, alpha=0.85, zorder=4))
    pts = _episode_los_points(pos, act, np.asarray(scenario.sep_h), np.asarray(scenario.sep_v))
    if pts.shape[0]:
        ax.scatter(xy[pts[:, 0], pts[:, 1], 0], xy[pts[:, 0], pts[:, 1], 1], s=6, color="red", zorder=5,
                   label="loss of separation")
    ax.scatter([], [], color="0.3", marker="o", s=20, label="start")
    ax.scatter([], [], color="0.3", marker="x", s=40, label="goal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"x [{du.length_label}]", fontsize=fs)
    ax.set_ylabel(f"y [{du.length_label}]", fontsize=fs)
    ax.tick_params(labelsize=fs * 0.85)
    ax.grid(alpha=0.25)
    t_end = float(h["t"][-1]) / du.time
    ax.set_title(f"{title if title is not None else scenario.name}: top view, t = 0 ... {t_end:.6g} {du.time_label}",
                 fontsize=fs * 1.2)
    _legend(ax, n, fs * 0.8, loc="upper right", ncol=2)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.93)
    return _save_atomic(fig, out, dpi)
