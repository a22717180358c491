"""Episode figures: the paper's figures 5-7 (:func:`plot_episode`) and a top view (:func:`plot_top_view`).

See :mod:`nfair_env.render` for what they draw.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from .common import (
    _MAX_LABELS,
    _los_pairs,
    _slot_colours,
    _triangles,
    _view_limits,
    _workspace_outlines,
    display_units,
)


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
    runs: list[slice] = []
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
    from ..fileio import atomic_path

    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return path


def _legend(ax, n: int, fs: float, **kw) -> None:
    if n <= _MAX_LABELS:
        ax.legend(fontsize=fs, **kw)


def plot_episode(
    history: Mapping[str, Any],
    scenario: Any,
    path: str | os.PathLike,
    title: str | None = None,
    dpi: float = 120.0,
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
    ax.scatter(
        g[:, 0] / du.length,
        g[:, 1] / du.length,
        g[:, 2] / du.alt,
        c=col,
        marker="x",
        s=40,
        depthshade=False,
        linewidths=1.5,
    )
    ax.scatter([], [], [], color="0.3", marker="o", s=22, label="start")
    ax.scatter([], [], [], color="0.3", marker="x", s=40, label="goal")
    ax.set_xlabel(f"x [{du.length_label}]", fontsize=fs)
    ax.set_ylabel(f"y [{du.length_label}]", fontsize=fs)
    ax.set_zlabel(f"z [{du.alt_label}]", fontsize=fs)
    ax.tick_params(labelsize=fs * 0.85)
    # limits: data + goals, each axis at least a fraction of the horizontal extent (a flat or
    # straight episode must not blow round-off up into a visible spread)
    lims = [
        (float(min(np.nanmin(v), gv.min())), float(max(np.nanmax(v), gv.max())))
        for v, gv in ((x, g[:, 0] / du.length), (y, g[:, 1] / du.length), (z, g[:, 2] / du.alt))
    ]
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
            ax_w.axhline(
                sgn * wm / du.rate,
                color="0.4",
                ls=":",
                lw=0.8,
                label=r"$\pm\omega_{max}$" if (k == 0 and sgn == 1) else None,
            )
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
            ax.plot(
                t[r],
                w[r, i],
                color=col[i],
                lw=1.1,
                drawstyle="steps-pre",
                label=f"aircraft {i + 1}" if k == 0 else None,
            )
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


def _episode_los_points(
    pos: np.ndarray, active: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray, max_points: int = 3000
) -> np.ndarray:
    """(K, 2) row/slot indices of samples in LoS (subsampled to at most ``max_points``)."""
    tt, n = active.shape
    if n < 2:
        return np.zeros((0, 2), int)
    pairs = _los_pairs(pos, sep_h, sep_v, active).ravel()
    if pairs.size == 0:
        return np.zeros((0, 2), int)
    pts = np.unique(np.stack([pairs // n, pairs % n], axis=-1), axis=0)
    if pts.shape[0] > max_points:
        pts = pts[np.linspace(0, pts.shape[0] - 1, max_points).astype(int)]
    return pts


def plot_top_view(
    history: Mapping[str, Any],
    scenario: Any,
    path: str | os.PathLike,
    title: str | None = None,
    dpi: float = 120.0,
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
    ax.quiver(
        g[:, 0],
        g[:, 1],
        np.cos(gh) * 2.5 * size,
        np.sin(gh) * 2.5 * size,
        color=col,
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.004,
        zorder=3,
    )
    if "heading" in h and h["heading"].shape == act.shape:
        tri = _triangles(xy[last, np.arange(n)], h["heading"][last, np.arange(n)], size)
        ax.add_collection(PolyCollection(tri, facecolors=col, edgecolors="k", linewidths=0.4, alpha=0.85, zorder=4))
    pts = _episode_los_points(pos, act, np.asarray(scenario.sep_h), np.asarray(scenario.sep_v))
    if pts.shape[0]:
        ax.scatter(
            xy[pts[:, 0], pts[:, 1], 0],
            xy[pts[:, 0], pts[:, 1], 1],
            s=6,
            color="red",
            zorder=5,
            label="loss of separation",
        )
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
    ax.set_title(
        f"{title if title is not None else scenario.name}: top view, t = 0 ... {t_end:.6g} {du.time_label}",
        fontsize=fs * 1.2,
    )
    _legend(ax, n, fs * 0.8, loc="upper right", ncol=2)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.93)
    return _save_atomic(fig, out, dpi)
