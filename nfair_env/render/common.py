"""What the live frames and the episode figures share: display units, colours and geometry.

Geometry: loss of separation (:func:`los_flags`), trails, workspace outlines, view limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..conflicts import detect_batch
from ..units import DEG, FL, FPM, KT, NM


#: Rows of the recorded history (substeps) shown as trails in live frames.
TRAIL_ROWS = 400
#: At most this many trail segments per frame (the trail is subsampled beyond it).
_MAX_TRAIL_SEGMENTS = 20000
#: Trails fade in this many steps (one polyline per aircraft and band).
_TRAIL_BANDS = 5
#: Aircraft numbers are written next to the markers up to this many aircraft.
_MAX_LABELS = 12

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
    1.0,
    "length units",
    1.0,
    "length units",
    1.0,
    "time units",
    1.0,
    "length units / time unit",
    1.0,
    "length units / time unit",
    1.0,
    "rad / time unit",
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
    |dz| < max(sep_v_i, sep_v_j) (:func:`nfair_env.conflicts.detect_batch`'s LoS test).

    Returns:
        (N,) bool, aircraft in LoS with at least one other; and the number of LoS pairs.
    """
    pos = np.asarray(pos, dtype=float)
    n = pos.shape[0]
    flags = np.zeros(n, bool)
    act = np.asarray(active, bool).reshape(n)
    if np.count_nonzero(act) < 2:
        return flags, 0
    pairs = _los_pairs(pos[None], sep_h, sep_v, act[None])
    flags[pairs.ravel()] = True
    return flags, int(pairs.shape[0])


def _los_pairs(pos: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(K, 2) flat slot indices (t N + i, t N + j) of the pairs in LoS of (T, N) snapshots.

    ``pos`` (T, N, 3), ``sep_h``/``sep_v`` (N,) or (T, N), ``active`` (T, N) bool; inactive
    slots take no part (their positions and zones may be anything). One batched call
    (:func:`~nfair_env.conflicts.detect_batch`, k-d tree over the snapshots): memory grows with
    the pairs near each other, not with N^2 T.
    """
    shape = active.shape
    zone = lambda z: np.where(active, np.broadcast_to(np.asarray(z, dtype=float), shape), 1.0)  # noqa: E731
    p = np.where(active[..., None], pos, 0.0)
    return detect_batch(p, None, zone(sep_h), zone(sep_v), active=active, method="tree").los_pairs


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
        side = np.array(
            [[cx - r, ws.z_min], [cx + r, ws.z_min], [cx + r, ws.z_max], [cx - r, ws.z_max], [cx - r, ws.z_min]]
        ) / np.array([du.length, du.alt])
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
    return (
        ((cx - r) / du.length, (cx + r) / du.length),
        ((cy - r) / du.length, (cy + r) / du.length),
        (zlo / du.alt, zhi / du.alt),
    )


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


def _trail_polylines(
    pos: np.ndarray, active: np.ndarray, max_segments: int, bands: int = _TRAIL_BANDS
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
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
