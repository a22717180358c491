"""The replay viewer: one recorded episode as one self-contained HTML page (works offline).

    >>> env = nfair_env.parallel_env("random_atc", n_aircraft=20, record_history=True)
    >>> ...  # fly an episode
    >>> nfair_env.replay.write_html(env.history, env.scenario, "replay.html")

The page (``nfair_env.replay_page``: inline JS and CSS, no CDN, no network) is a radar-style
top view with a side (x-altitude) strip: aircraft with labels, headings, speed vectors and
trails; protected zones (``scenario.sep_h`` / ``sep_v``); pairs in loss of separation in red,
predicted conflicts in amber; a time slider, play/pause and speed; click an aircraft for its
data (id, FL, speed, heading, vertical speed, distance to goal). An optional per-aircraft
overlay (MVP's resolution velocity, NF's field direction) is drawn in magenta.

What the page flags is computed here with the project's own kernels, so it shows exactly
what the metrics count:

* **LoS** (:func:`los_events`): at every recorded row (not only the frames kept), the pairs
  with normalised separation < 1 (:mod:`nfair_env.sim.kernels`; dense (T, N, N) chunks up to
  ``DENSE_MAX_N`` aircraft, :func:`nfair_env.conflicts.pair_separation` per row above), among
  the aircraft that flew the substep ending at that row (active at the row or the one
  before: the simulator tests proximity before it ends an aircraft). A kept frame shows its
  own LoS pairs in solid red and the pairs that were in LoS at a dropped row since the
  previous kept frame in dashed red, so decimation hides no LoS.
* **Predicted conflicts** (amber): :func:`nfair_env.conflicts.detect` at every kept frame on
  the flying aircraft, with the scenario's lookahead (what ``env.conflicts()`` reports),
  LoS pairs left out.

Data: the kept frames (every ``stride``-th row, the last one always; ``stride`` from
``frame_budget`` aircraft-frames) of x, y, z, heading, u, w, the goal and the overlay are
quantised to int16 (x/y on a common grid over the traffic's extent: error <= half a step,
stated in the page's metadata), laid out slot-major, delta-coded along time (exact, modulo
2^16), zlib-compressed and base64-encoded into the page; the browser inflates it with its
own ``DecompressionStream``. Empty slots (``active`` False; ``flight_id`` -1) are a sentinel.

Measured (``benchmarks/replay_scale.py``): see ``docs/replay.md``.
"""

from __future__ import annotations

import base64
import json
import math
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .conflicts import detect, pair_separation
from .fileio import write_text_atomic
from .sim.kernels import DENSE_MAX_N, in_los, offset_separation, pair_zone, velocity
from .units import DEG, FL, FPM, KT, NM

__all__ = [
    "DEFAULT_FRAME_BUDGET",
    "NOT_FLYING",
    "OVERLAY_KINDS",
    "build_html",
    "decode_array",
    "los_events",
    "replay_data",
    "select_rows",
    "write_html",
]

#: The int16 value of x in a slot that is not flying at a frame.
NOT_FLYING = -32768
#: Default aircraft-frames kept (kept frames x slots): 500 aircraft x 2 h at 1 s -> every 4th row.
DEFAULT_FRAME_BUDGET = 1_000_000
#: ``overlay_kind``: "velocity" (same units as the speed, drawn like the speed vector) or
#: "direction" (only the direction counts: drawn with a fixed length).
OVERLAY_KINDS = ("velocity", "direction")
#: Quantisation range of the int16 fields (|q| <= this; -32768 is the sentinel).
_QMAX = 32000
#: Pair-matrix entries per chunk of rows in the dense LoS pass.
_DENSE_CHUNK = 4_000_000
_REQUIRED = ("t", "pos", "heading", "u", "w", "active")


# ---------------------------------------------------------------------------------- checks
def _history_arrays(history: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The history's arrays, checked: t (T,), pos (T, N, 3), heading/u/w (T, N), active (T, N)."""
    if not isinstance(history, Mapping):
        raise ValueError(f"history must be a dict of arrays (env.history), got {type(history).__name__}")  # noqa: TRY004
    missing = [k for k in _REQUIRED if k not in history]
    if missing:
        raise ValueError(f"history lacks {missing}; it needs {list(_REQUIRED)} (env.history)")
    h = {k: np.asarray(history[k]) for k in _REQUIRED}
    pos = h["pos"]
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or pos.shape[1] < 1:
        raise ValueError(f"history['pos'] must have shape (T, N, 3) with T, N >= 1, got {pos.shape}")
    t_, n = pos.shape[:2]
    if h["t"].shape != (t_,):
        raise ValueError(f"history['t'] must have shape ({t_},), got {h['t'].shape}")
    for k in ("heading", "u", "w", "active"):
        if h[k].shape != (t_, n):
            raise ValueError(f"history[{k!r}] must have shape ({t_}, {n}), got {h[k].shape}")
    h["active"] = h["active"].astype(bool)
    for k in ("t", "pos", "heading", "u", "w"):
        h[k] = h[k].astype(np.float64)
        if not np.isfinite(h[k]).all():
            raise ValueError(f"history[{k!r}] must be finite")
    if t_ > 1 and not np.all(np.diff(h["t"]) >= 0):
        raise ValueError("history['t'] must be non-decreasing")
    return h


def _optional(name: str, value: Any, shape: tuple[int, ...], dtype) -> np.ndarray | None:
    if value is None:
        return None
    a = np.asarray(value)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    a = a.astype(dtype)
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


# ---------------------------------------------------------------------------------- frames
def select_rows(n_rows: int, n_slots: int, frame_budget: int = DEFAULT_FRAME_BUDGET,
                max_frames: int | None = None) -> np.ndarray:
    """The history rows kept as frames: every ``stride``-th row from 0, and the last row.

    ``stride`` is the smallest integer with ``frames * n_slots <= frame_budget`` (and
    ``frames <= max_frames``); at least 2 frames are kept when there are 2 rows.

    Returns:
        (F,) int64 increasing row indices, F >= 1, first 0, last ``n_rows - 1``.
    """
    if n_rows < 1:
        raise ValueError(f"n_rows must be >= 1, got {n_rows}")
    if not (isinstance(frame_budget, (int, np.integer)) and frame_budget >= 1):
        raise ValueError(f"frame_budget must be an integer >= 1 (aircraft-frames), got {frame_budget!r}")
    if max_frames is not None and not (isinstance(max_frames, (int, np.integer)) and max_frames >= 2):
        raise ValueError(f"max_frames must be None or an integer >= 2, got {max_frames!r}")
    cap = max(2, int(frame_budget) // max(1, n_slots))
    if max_frames is not None:
        cap = min(cap, int(max_frames))
    stride = max(1, math.ceil((n_rows - 1) / max(1, cap - 1)))
    rows = np.arange(0, n_rows, stride, dtype=np.int64)
    if rows[-1] != n_rows - 1:
        rows = np.append(rows, n_rows - 1)
    return rows


def flying_mask(active: np.ndarray) -> np.ndarray:
    """(T, N) bool: slots that flew the substep ending at each row (active there or one row
    before; row 0: active at row 0). An aircraft that ends on a substep is still tested for
    proximity on it, so its LoS counts there (as in :class:`~nfair_env.sim.Simulator`)."""
    fly = np.array(active, dtype=bool, copy=True)
    fly[1:] |= active[:-1]
    return fly


def los_events(pos: np.ndarray, fly: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray) -> np.ndarray:
    """Every (row, i, j), i < j, with both flying and normalised separation < 1 at the row.

    Args:
        pos: (T, N, 3) positions (length units). fly: (T, N) bool.
        sep_h, sep_v: (N,) or (T, N) (per row: the flight in each slot) protected-zone radius
            and half-height (a pair uses the larger).

    Returns:
        (K, 3) int64, sorted by row, then i, then j.
    """
    t_, n = fly.shape
    out = []
    if n < 2:
        return np.zeros((0, 3), np.int64)
    per_row = np.ndim(sep_h) == 2
    if n <= DENSE_MAX_N:  # dense (rows, N, N) chunks: the simulator's dense formula
        if not per_row:
            zh = pair_zone(sep_h[:, None], sep_h[None, :])
            zv = pair_zone(sep_v[:, None], sep_v[None, :])
        upper = np.triu(np.ones((n, n), bool), 1)
        rows = max(1, _DENSE_CHUNK // (n * n))
        for a in range(0, t_, rows):  # bounded: ceil(T / rows) chunks
            p = pos[a:a + rows]
            if per_row:
                sh, sv = sep_h[a:a + rows], sep_v[a:a + rows]
                zh = pair_zone(sh[:, :, None], sh[:, None, :])
                zv = pair_zone(sv[:, :, None], sv[:, None, :])
            d = p[:, None, :, :] - p[:, :, None, :]  # [r, i, j] = q_j - q_i
            s = offset_separation(d, zh, zv)
            f = fly[a:a + rows]
            los = in_los(s) & f[:, :, None] & f[:, None, :] & upper
            r, i, j = np.nonzero(los)
            out.append(np.stack([r + a, i, j], axis=-1))
    else:  # a spatial index per row (conflicts.pair_separation, the simulator's sparse path)
        for row in range(t_):  # one k-d tree query per recorded row
            act = np.flatnonzero(fly[row])
            if act.size < 2:
                continue
            sh, sv = (sep_h[row], sep_v[row]) if per_row else (sep_h, sep_v)
            sep = pair_separation(pos[row, act], sh[act], sv[act], 1.0)
            los = in_los(sep.norm_sep)  # s < 1 - BOUNDARY_TOL, as the simulator
            if np.any(los):
                pr = act[sep.pairs[los]]
                out.append(np.concatenate([np.full((pr.shape[0], 1), row), pr], axis=1))
    if not out:
        return np.zeros((0, 3), np.int64)
    return np.concatenate(out).astype(np.int64)


def _csr(frame: np.ndarray, pairs: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(F + 1,) int32 offsets and (K, 2) int32 pairs grouped by frame (input sorted by frame)."""
    off = np.zeros(n_frames + 1, np.int64)
    np.add.at(off, frame + 1, 1)
    return np.cumsum(off).astype(np.int32), pairs.astype(np.int32).reshape(-1, 2)


def _frame_flags(h: dict[str, np.ndarray], fly: np.ndarray, rows: np.ndarray, sep_h: np.ndarray,
                 sep_v: np.ndarray, lookahead: float) -> dict[str, Any]:
    """LoS (now / since the previous frame) and predicted conflicts of each kept frame."""
    n = fly.shape[1]
    f_ = rows.shape[0]
    ev = los_events(h["pos"], fly, sep_h, sep_v)
    k = np.searchsorted(rows, ev[:, 0], side="left")  # the first kept frame at or after the row
    now = rows[k] == ev[:, 0]
    key = (k * n + ev[:, 1]) * n + ev[:, 2]
    now_keys = key[now]
    recent = np.setdiff1d(np.unique(key[~now]), now_keys)
    rk, rem = np.divmod(recent, n * n)
    ri, rj = np.divmod(rem, n)
    los_off, los_pairs = _csr(k[now], ev[now, 1:], f_)
    rec_off, rec_pairs = _csr(rk, np.stack([ri, rj], axis=-1), f_)
    # predicted conflicts at the kept frames (env.conflicts(): detect on the flying aircraft)
    ck, cp = [], []
    for fi, r in enumerate(rows.tolist()):  # one detection per kept frame
        act = np.flatnonzero(fly[r])
        if act.size < 2:
            continue
        hd, u = h["heading"][r, act], h["u"][r, act]
        vel = velocity(u, hd, h["w"][r, act])
        sh, sv = (sep_h[r], sep_v[r]) if sep_h.ndim == 2 else (sep_h, sep_v)
        res = detect(h["pos"][r, act], vel, sh[act], sv[act], lookahead)
        if res.n_conflicts:
            pr = act[res.conflict_pairs]
            if res.n_los:
                lp = act[res.los_pairs]
                pr = pr[~np.isin(pr[:, 0] * n + pr[:, 1], lp[:, 0] * n + lp[:, 1])]
            ck.append(np.full(pr.shape[0], fi))
            cp.append(pr)
    ck_ = np.concatenate(ck) if ck else np.zeros(0, np.int64)
    cp_ = np.concatenate(cp) if cp else np.zeros((0, 2), np.int64)
    conf_off, conf_pairs = _csr(ck_, cp_, f_)
    pair_rows = ev[:, 0]
    return {
        "los_off": los_off, "los_pairs": los_pairs, "los_recent_off": rec_off, "los_recent_pairs": rec_pairs,
        "conf_off": conf_off, "conf_pairs": conf_pairs,
        "stats": {"los_pair_rows": int(ev.shape[0]), "los_rows": int(np.unique(pair_rows).shape[0]),
                  "conflict_pair_frames": int(cp_.shape[0])},
    }


# ---------------------------------------------------------------------------------- encoding
def _quantise(v: np.ndarray, offset: float, step: float) -> np.ndarray:
    return np.clip(np.rint((v - offset) / step), -_QMAX, _QMAX).astype(np.int16)


def _step(half_range: float) -> float:
    return half_range / _QMAX if half_range > 0 and math.isfinite(half_range) else 1.0


def _delta(a: np.ndarray) -> np.ndarray:
    """Delta along the last axis, wrapping in the array's integer type (exact modulo 2^bits)."""
    d = a.copy()
    d[..., 1:] = a[..., 1:] - a[..., :-1]
    return d


def _pack(arrays: list[tuple[str, np.ndarray, bool]], compress: bool) -> tuple[list[dict], str]:
    """Concatenate the arrays (4-byte aligned), optionally zlib them; base64. Returns (index, text)."""
    index, chunks, off = [], [], 0
    for name, a, delta in arrays:
        a = np.ascontiguousarray(a)
        raw = (_delta(a) if delta else a).astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        pad = (-len(raw)) % 4
        index.append({"name": name, "dtype": a.dtype.name, "shape": list(a.shape), "offset": off, "delta": delta})
        chunks.append(raw + b"\0" * pad)
        off += len(raw) + pad
    blob = b"".join(chunks)
    if compress:
        blob = zlib.compress(blob, 9)
    return index, base64.b64encode(blob).decode("ascii")


def decode_array(data: dict[str, Any], name: str) -> np.ndarray:
    """One array of a :func:`replay_data` result, decoded as the page decodes it (for tests)."""
    blob = base64.b64decode(data["blob"])
    if data["meta"]["compression"] == "deflate":
        blob = zlib.decompress(blob)
    ent = next((e for e in data["meta"]["arrays"] if e["name"] == name), None)
    if ent is None:
        raise ValueError(f"no array {name!r}; arrays: {[e['name'] for e in data['meta']['arrays']]}")
    dt = np.dtype(ent["dtype"]).newbyteorder("<")
    count = int(np.prod(ent["shape"]))
    a = np.frombuffer(blob, dtype=dt, count=count, offset=ent["offset"]).reshape(ent["shape"]).astype(ent["dtype"])
    if ent["delta"]:
        a = np.cumsum(a, axis=-1, dtype=a.dtype)  # wraps like the page's typed arrays
    return a


def _units(units: str) -> dict[str, Any]:
    """Display units: a value shown = value in the scenario's units / factor."""
    if units == "si":
        return {"length": NM, "length_label": "NM", "alt": FL, "alt_label": "FL", "speed": KT, "speed_label": "kt",
                "vspeed": FPM, "vspeed_label": "fpm", "time_label": "s", "angle": DEG, "si": True}
    return {"length": 1.0, "length_label": "", "alt": 1.0, "alt_label": "z", "speed": 1.0, "speed_label": "",
            "vspeed": 1.0, "vspeed_label": "", "time_label": "", "angle": DEG, "si": False}


def replay_data(
    history: Mapping[str, Any],
    scenario: Any,
    *,
    policy_overlay: np.ndarray | None = None,
    overlay_label: str = "resolution",
    overlay_kind: str = "velocity",
    flight_id: np.ndarray | None = None,
    goal: np.ndarray | None = None,
    title: str | None = None,
    frame_budget: int = DEFAULT_FRAME_BUDGET,
    max_frames: int | None = None,
    lookahead: float | None = None,
    labels: list[str] | None = None,
    compress: bool = True,
) -> dict[str, Any]:
    """The page's data: ``{"meta": JSON-able dict, "blob": base64 text}`` (see the module docstring).

    Args:
        history: ``env.history`` (:meth:`nfair_env.sim.Simulator.history`): t (T,), pos
            (T, N, 3), heading, u, w (T, N), active (T, N); other keys are ignored.
        scenario: the episode's :class:`~nfair_env.scenarios.Scenario` (sep_h, sep_v,
            lookahead, workspace, units, goal_pos; ``aircraft_type`` if set).
        policy_overlay: optional (T, N, 2) horizontal vector per row and slot (MVP's
            resolution velocity change, NF's field direction), 0 where there is none.
        overlay_label: its name in the page. overlay_kind: one of :data:`OVERLAY_KINDS`.
        flight_id: optional (T, N) int, the flight in each slot (-1: empty), for slots reused
            by continuous traffic; labels follow it. Default: ``history["flight"]`` (timed
            scenarios record it), else slot s is flight s throughout. For a timed scenario
            (``scenario.is_timed``, or per-aircraft arrays longer than the slots) the scenario's
            arrays are per flight: each slot takes its flight's zone, goal and type.
        goal: optional goals, (N, 3) or (T, N, 3) (length units); default ``scenario.goal_pos``
            (of each slot's flight for a timed scenario).
        title: page title (default: the scenario's name).
        frame_budget: aircraft-frames kept (frames x slots) (:func:`select_rows`).
        max_frames: optional cap on the frames kept.
        lookahead: conflict lookahead (time units); default ``scenario.lookahead``.
        labels: optional N slot labels (default ``"AC{slot}"``, or ``"F{flight}"`` with flight_id).
        compress: zlib the data (the page inflates it with ``DecompressionStream``).

    Returns:
        {"meta": dict, "blob": str}.

    Raises:
        ValueError: malformed history or options (the message names the field).
    """
    h = _history_arrays(history)
    t_, n = h["active"].shape
    look = float(scenario.lookahead if lookahead is None else lookahead)
    if not (math.isfinite(look) and look > 0):
        raise ValueError(f"lookahead must be finite and > 0, got {lookahead!r}")
    if overlay_kind not in OVERLAY_KINDS:
        raise ValueError(f"overlay_kind must be one of {OVERLAY_KINDS}, got {overlay_kind!r}")
    ov = _optional("policy_overlay", policy_overlay, (t_, n, 2), np.float64)
    if flight_id is None and "flight" in history:  # timed traffic: the simulator records the flights
        flight_id = history["flight"]
    fid = _optional("flight_id", flight_id, (t_, n), np.int64)
    sh_a = np.asarray(scenario.sep_h, float).reshape(-1)
    sv_a = np.asarray(scenario.sep_v, float).reshape(-1)
    # a timed scenario lists flights, not slots: each slot takes its flight's zone and goal
    per_flight = fid is not None and (bool(getattr(scenario, "is_timed", False)) or sh_a.shape[0] != n)
    if per_flight:
        assert fid is not None
        if fid.max(initial=-1) >= sh_a.shape[0]:
            raise ValueError(f"flight_id must be < the scenario's {sh_a.shape[0]} flights, got {int(fid.max())}")
        f0 = np.maximum(fid, 0)
        sep_h, sep_v = sh_a[f0], sv_a[f0]  # (T, N)
    else:
        if sh_a.shape[0] not in (1, n):
            raise ValueError(f"scenario.sep_h must have one value per slot ({n}), got {sh_a.shape[0]}")
        sep_h = np.broadcast_to(sh_a, (n,)).copy()
        sep_v = np.broadcast_to(sv_a, (n,)).copy()
    if goal is None:
        gp = np.asarray(scenario.goal_pos, float)
        g = gp[np.maximum(fid, 0)] if per_flight and fid is not None else np.broadcast_to(gp, (n, 3))
    else:
        g = np.asarray(goal, float)
        if g.shape not in ((n, 3), (t_, n, 3)) or not np.isfinite(g).all():
            raise ValueError(f"goal must be finite with shape ({n}, 3) or ({t_}, {n}, 3), got {g.shape}")
    if labels is not None and (len(labels) != n or not all(isinstance(s, str) for s in labels)):
        raise ValueError(f"labels must be {n} strings (one per slot)")
    rows = select_rows(t_, n, frame_budget, max_frames)
    fly = flying_mask(h["active"])
    if fid is not None:
        fly &= fid >= 0
    flags = _frame_flags(h, fly, rows, sep_h, sep_v, look)

    kf = fly[rows]  # (F, N)
    pos = h["pos"][rows]
    gk = g[rows] if g.ndim == 3 else np.broadcast_to(g, (rows.shape[0], n, 3))
    shown = pos[kf] if kf.any() else pos.reshape(-1, 3)
    gshown = gk[kf] if kf.any() else gk.reshape(-1, 3)
    both = np.concatenate([shown, gshown])
    lo, hi = both.min(axis=0), both.max(axis=0)
    cx, cy, cz = (lo + hi) / 2
    qxy = _step(float(max(hi[0] - lo[0], hi[1] - lo[1])) / 2)
    qz = _step(float(hi[2] - lo[2]) / 2)
    umax = float(np.max(np.abs(h["u"][rows][kf]))) if kf.any() else 0.0
    wmax = float(np.max(np.abs(h["w"][rows][kf]))) if kf.any() else 0.0
    qu, qw, qh = _step(umax), _step(wmax), math.pi / _QMAX

    def field(v: np.ndarray, off: float, q: float) -> np.ndarray:
        out = _quantise(v, off, q)
        out[~kf] = 0
        return out.T.copy()  # (N, F): slot-major, so the deltas run along time

    x = field(pos[..., 0], cx, qxy)
    x[~kf.T] = NOT_FLYING
    heading = np.angle(np.exp(1j * h["heading"][rows]))
    arrays = [("x", x, True), ("y", field(pos[..., 1], cy, qxy), True), ("z", field(pos[..., 2], cz, qz), True),
              ("heading", field(heading, 0.0, qh), True), ("u", field(h["u"][rows], 0.0, qu), True),
              ("w", field(h["w"][rows], 0.0, qw), True),
              ("gx", field(gk[..., 0], cx, qxy), True), ("gy", field(gk[..., 1], cy, qxy), True),
              ("gz", field(gk[..., 2], cz, qz), True)]
    qo = 1.0
    if ov is not None:
        ok = ov[rows]
        qo = _step(float(np.max(np.abs(ok[kf]))) if kf.any() else 0.0)
        arrays += [("ox", field(ok[..., 0], 0.0, qo), True), ("oy", field(ok[..., 1], 0.0, qo), True)]
    if fid is not None:
        fk = np.where(kf, fid[rows], -1).T.astype(np.int32)
        arrays.append(("flight", fk, True))
    for name in ("los_off", "los_pairs", "los_recent_off", "los_recent_pairs", "conf_off", "conf_pairs"):
        arrays.append((name, flags[name], False))
    index, blob = _pack(arrays, compress)

    ws = scenario.workspace
    types = getattr(scenario, "aircraft_type", None)
    n_flights = (sh_a.shape[0] if per_flight else int(fid.max()) + 1 if fid is not None and fid.max(initial=-1) >= 0
                 else n)
    meta = {
        "format": 1,
        "title": title or str(scenario.name),
        "scenario": str(scenario.name),
        "units": _units(scenario.units),
        "n_slots": n,
        "n_frames": int(rows.shape[0]),
        "n_rows": t_,
        "stride": int(rows[1] - rows[0]) if rows.shape[0] > 1 else 1,
        "rows": rows.tolist(),
        "times": [round(float(v), 6) for v in h["t"][rows]],
        "dt": float(h["t"][1] - h["t"][0]) if t_ > 1 else 1.0,
        "quant": {"cx": float(cx), "cy": float(cy), "cz": float(cz), "xy": qxy, "z": qz, "heading": qh, "u": qu,
                  "w": qw, "overlay": qo},
        "extent": {"lo": lo.tolist(), "hi": hi.tolist()},
        "sep_h": (sh_a if per_flight else sep_h).tolist(),
        "sep_v": (sv_a if per_flight else sep_v).tolist(),
        "per_flight": per_flight,
        "lookahead": look,
        "workspace": {"shape": ws.shape, "center": list(ws.center), "radius": float(ws.radius),
                      "z_min": float(ws.z_min) if math.isfinite(ws.z_min) else None,
                      "z_max": float(ws.z_max) if math.isfinite(ws.z_max) else None},
        "labels": labels,
        "aircraft_type": list(types) if types is not None and (per_flight or fid is None) else None,
        "has_flight_id": fid is not None,
        "n_flights": n_flights,
        "overlay": None if ov is None else {"label": str(overlay_label), "kind": overlay_kind},
        "compression": "deflate" if compress else "none",
        "arrays": index,
        "stats": flags["stats"],
    }
    return {"meta": meta, "blob": blob}


def build_html(data: dict[str, Any]) -> str:
    """The page for :func:`replay_data`'s result (one string, nothing loaded from elsewhere)."""
    from .replay_page import PAGE

    meta = json.dumps(data["meta"], separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = (data["meta"]["title"].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
    return (PAGE.replace("%%TITLE%%", title).replace("%%META%%", meta).replace("%%BLOB%%", data["blob"]))


def write_html(history: Mapping[str, Any], scenario: Any, path: str | Path, **kwargs: Any) -> Path:
    """Write one episode as a self-contained HTML replay (works offline; no CDN).

    Args:
        history: ``env.history`` of the PettingZoo env (``record_history=True``).
        scenario: ``env.scenario``.
        path: the ``.html`` file to write (atomically).
        kwargs: :func:`replay_data`'s options (``policy_overlay``, ``overlay_label``,
            ``overlay_kind``, ``flight_id``, ``goal``, ``title``, ``frame_budget``,
            ``max_frames``, ``lookahead``, ``labels``, ``compress``).

    Returns:
        The path written.
    """
    return write_text_atomic(path, build_html(replay_data(history, scenario, **kwargs)))
