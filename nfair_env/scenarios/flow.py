"""``flow``: continuous traffic through a disc at a set density (the field's protocol), seeded.

Flights cross a circular airspace of radius R on isotropic random lines: a direction
theta ~ U(0, 2 pi) and an offset p ~ U(-R, R) (the line ``p n + s d`` with d = (cos theta,
sin theta), n = (-sin theta, cos theta)). Such lines are stationary: density and headings are
uniform inside the disc, the mean chord is pi R / 2, and the entry rate that holds the
instantaneous density rho is lambda = 2 rho R / E[1/V] (= 2 rho R V at one speed V).
(Two uniform points on the boundary are not isotropic: they crowd the middle.)

Entries are a Poisson stream at that rate. By default the episode starts in steady state:
the stream is started one longest crossing before t = 0, and the flights it would have
airborne at t = 0 are placed where it would have put them (start_time 0), so the warm-up
can be short. Each flight enters on the boundary (or at its t = 0 position), flies to its
exit point on the boundary (its goal) and leaves there. ``climb_share`` of the flights
change level en route, to another of the ``flight_levels`` their chord allows at half the
climb/descent gradient limit. The demand (entry times, lines, levels, types, speeds) is a
function of the generator alone: every policy flying a seed meets the same flights.

The scenario is timed (``Scenario.start_time``) with ``slots`` simultaneous aircraft (the
mean airborne count + 6 standard deviations + 10: running out is counted, never silent),
and carries a :class:`~nfair_env.scenarios.base.FlowSpec`: metrics count after ``warmup``
inside the logging disc of ``logging_fraction`` R.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..aircraft import Fleet
from ..units import FL, FT, NM
from ..validation import InputError, describe, require_choice, require_int, require_real
from .base import FlowSpec, Scenario, Workspace
from .builder import build_scenario, check_overrides
from .defaults import frame_defaults

#: Area unit of densities: 10,000 NM^2 in m^2.
DENSITY_AREA = 10_000 * NM * NM
#: Default flight levels: FL250 to FL450 every 10.
DEFAULT_LEVELS = tuple(range(250, 451, 10))
#: Shortest chord flown (m): lines closer to the boundary are redrawn (0.1% of lines at R = 100 NM).
MIN_CHORD = 10 * NM
LAYOUTS = ("isotropic",)
#: Most flights one episode's demand may hold.
MAX_FLIGHTS = 200_000


def entry_rate(density: float, radius: float, speed: float | np.ndarray) -> float:
    """Entries per second that hold ``density`` (aircraft per 10,000 NM^2) in a disc of ``radius`` m.

    lambda = 2 rho R / E[1/V]: ``speed`` is the speed (m/s) or a sample of the speeds.
    """
    rho = density / DENSITY_AREA
    inv_v = float(np.mean(1.0 / np.asarray(speed, dtype=np.float64)))
    return 2.0 * rho * radius / inv_v


def _levels(flight_levels: Any) -> np.ndarray:
    if flight_levels is None:
        return np.asarray(DEFAULT_LEVELS, dtype=np.float64)
    if isinstance(flight_levels, (int, float)) and not isinstance(flight_levels, bool):
        flight_levels = [flight_levels]
    try:
        lv = np.asarray(list(flight_levels), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("flight_levels", f"flight_levels must be a list of flight levels (e.g. [300, 310]), "
                                          f"got {describe(flight_levels)}") from None
    if lv.ndim != 1 or lv.size == 0 or not np.all(np.isfinite(lv)) or np.any(lv < 0) or np.any(lv > 600):
        raise InputError("flight_levels", f"flight_levels must be a non-empty list of flight levels in [0, 600], "
                                          f"got {describe(flight_levels)}")
    return np.unique(lv)


def flow(
    rng: np.random.Generator,
    density: float = 10.0,
    radius: float = 100 * NM,
    duration: float = 7200.0,
    warmup: float = 1800.0,
    flight_levels: Any = None,
    climb_share: float = 0.0,
    fleet: Any = None,
    speed_spread: float = 0.0,
    layout: str = "isotropic",
    steady_state: bool = True,
    logging_fraction: float = 0.8,
    slots: int | None = None,
    units: str = "si",
    **overrides: Any,
) -> Scenario:
    """Continuous traffic at ``density`` through a disc (module docstring).

    Args:
        rng: the copy's generator (the demand is a function of it alone).
        density: target instantaneous density, aircraft per 10,000 NM^2, in (0, 1000].
        radius: the airspace's radius R, m.
        duration: the episode, s (its horizon: ``max_steps = duration / dt``).
        warmup: s before metrics count, in [0, duration).
        flight_levels: the levels flown (FL numbers), default FL250-FL450 every 10.
        climb_share: share of flights that change level en route, in [0, 1].
        fleet: None (the frame's generic aircraft), or a type string / ``{type: weight}``
            mapping (:class:`nfair_env.aircraft.Fleet`; limits from OpenAP, the
            ``aircraft`` extra). Each flight flies at its type's cruise speed.
        speed_spread: each flight's desired speed is u_d (1 + speed_spread U(-1, 1)),
            clipped to its speed range; in [0, 0.5]. Default 0: one speed.
        layout: "isotropic" (isotropic random lines).
        steady_state: place the flights airborne at t = 0 (default) or start empty.
        logging_fraction: the logging disc's radius as a share of R, in (0, 1].
        slots: simultaneous aircraft (the simulator's capacity), default the mean airborne
            count + 6 standard deviations + 10. Fewer slots waste fewer rows of an RL batch
            (an empty slot is a dead row); a flight that finds none waits and is counted
            (``capacity_waits``).
        units: "si" only (the flow family is in ATC units).
        overrides: Scenario fields (sep_h, sep_v, lookahead, dt, arrival_radius, ...).

    Raises:
        ValueError (InputError): a bad option, naming it and the allowed range.
    """
    check_overrides("flow", overrides)
    if units != "si":
        raise InputError("units", f"the flow family is in ATC units ('si'), got {units!r}")
    density = require_real("density", density, min_value=0.0, min_open=True, max_value=1000.0)
    radius = require_real("radius", radius, min_value=20 * NM, max_value=5000 * NM)
    duration = require_real("duration", duration, min_value=1.0, max_value=30 * 86400.0)
    warmup = require_real("warmup", warmup, min_value=0.0)
    if warmup >= duration:
        raise InputError("warmup", f"warmup must be < duration ({duration:g} s), got {warmup!r}")
    climb_share = require_real("climb_share", climb_share, min_value=0.0, max_value=1.0)
    speed_spread = require_real("speed_spread", speed_spread, min_value=0.0, max_value=0.5)
    logging_fraction = require_real("logging_fraction", logging_fraction, min_value=0.0, min_open=True,
                                    max_value=1.0)
    require_choice("layout", layout, LAYOUTS)
    if not isinstance(steady_state, bool):
        raise InputError("steady_state", f"steady_state must be true or false, got {describe(steady_state)}")
    levels = _levels(flight_levels) * FL
    fleet = None if fleet is None else Fleet.parse(fleet)
    d = frame_defaults("si")
    lim = d["limits"]
    dt = float(overrides.get("dt", d["dt"]))
    u_d, u_lo, u_hi = float(lim["u_desired"]), float(lim["u_min"]), float(lim["u_max"])
    grad = 0.5 * math.tan(min(float(lim["climb_limit"]), -float(lim["descent_limit"])))

    # ---- the demand: a Poisson stream of lines (drawn in one go, in a fixed order)
    v_cruise = u_d  # flights cross at their desired speed; types and spread scale it below
    t_pre = (2.0 * radius / (u_lo if speed_spread or fleet is not None else v_cruise)) if steady_state else 0.0
    # the rate at the generic speed; the spread's E[1/V] is exact for U(-s, s)
    if speed_spread > 0:
        lo, hi = max(u_lo, u_d * (1 - speed_spread)), min(u_hi, u_d * (1 + speed_spread))
        inv_v = math.log(hi / lo) / (hi - lo)
        lam = 2.0 * (density / DENSITY_AREA) * radius / inv_v
    else:
        lam = entry_rate(density, radius, u_d)
    span = duration + t_pre
    n_total = int(rng.poisson(lam * span))
    # the most flights any seed draws (a function of the options: names the PettingZoo env's
    # possible agents); a Poisson draw beyond mu + 10 sqrt(mu) + 10 has probability < 1e-20
    mu = lam * span
    max_flights = int(math.ceil(mu + 10.0 * math.sqrt(mu) + 10.0))
    if n_total > max_flights:  # pragma: no cover - probability < 1e-20
        raise InputError("density", f"this demand drew {n_total} flights, more than its bound {max_flights}")
    if n_total > MAX_FLIGHTS:
        raise InputError("density", f"this demand holds {n_total} flights, more than the {MAX_FLIGHTS} allowed; "
                                    "lower density, radius or duration")
    t_entry = np.sort(rng.uniform(-t_pre, duration, n_total))
    theta = rng.uniform(0.0, 2.0 * np.pi, n_total)
    p = rng.uniform(-radius, radius, n_total)
    max_p = math.sqrt(radius**2 - (0.5 * MIN_CHORD) ** 2)
    short = np.abs(p) > max_p
    for _ in range(100):  # redraw the few lines that graze the boundary (bounded)
        if not short.any():
            break
        p[short] = rng.uniform(-radius, radius, int(short.sum()))
        short = np.abs(p) > max_p
    p = np.clip(p, -max_p, max_p)
    lvl_in = rng.integers(0, levels.size, n_total)
    change = rng.uniform(size=n_total) < climb_share
    lvl_pick = rng.uniform(size=n_total)
    spread_u = rng.uniform(-1.0, 1.0, n_total) if speed_spread > 0 else np.zeros(n_total)
    types = fleet.draw(n_total, rng) if fleet is not None else None

    dirx, diry = np.cos(theta), np.sin(theta)
    half = np.sqrt(radius**2 - p**2)
    # entry a hair inside the boundary (the boundary belongs to the workspace)
    inset = half * (1.0 - 1e-9)
    ex = -p * diry - inset * dirx
    ey = p * dirx - inset * diry
    gx = -p * diry + half * dirx
    gy = p * dirx + half * diry
    chord = 2.0 * half
    z_in = levels[lvl_in]
    z_out = z_in.copy()
    if change.any() and levels.size > 1:
        reach = grad * chord  # the level change this chord allows
        ok = (np.abs(levels[None, :] - z_in[:, None]) <= reach[:, None]) & (levels[None, :] != z_in[:, None])
        n_ok = ok.sum(axis=1)
        can = change & (n_ok > 0)
        k = np.minimum((lvl_pick * np.maximum(n_ok, 1)).astype(np.int64), np.maximum(n_ok - 1, 0))
        cum = np.cumsum(ok, axis=1)
        pick = np.argmax(cum > k[:, None], axis=1)
        z_out = np.where(can, levels[pick], z_in)
    speed = np.full(n_total, u_d)
    if speed_spread > 0:
        speed = np.clip(u_d * (1.0 + speed_spread * spread_u), u_lo, u_hi)

    # ---- steady state: flights airborne at t = 0 start where the stream put them
    t_cross = chord / speed
    keep = t_entry + t_cross > 0.0
    start_time = np.maximum(t_entry, 0.0)
    flown = np.clip(-t_entry, 0.0, None) * speed  # horizontal distance flown before t = 0
    frac = np.where(chord > 0, flown / chord, 0.0)
    sx = ex + flown * dirx
    sy = ey + flown * diry
    sz = z_in + (z_out - z_in) * np.clip(frac, 0.0, 1.0)
    # a flight placed at t = 0 must still be more than an arrival sphere from its exit
    arrival = float(overrides.get("arrival_radius", d["arrival_radius"]))
    keep &= (chord - flown) > arrival + 2.0 * u_hi * dt + 1.0
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        raise InputError("density", f"the demand holds no flight (density {density:g}, duration {duration:g} s); "
                                    "raise density or duration")
    start = np.stack([sx, sy, sz], axis=-1)[idx]
    goal = np.stack([gx, gy, z_out], axis=-1)[idx]
    heading = theta[idx]
    t0 = start_time[idx]
    # flights at t = 0 placed inside another's protected zone (a Poisson draw allows it) are
    # dropped, in entry order, so the episode starts without LoS (rare: ~3% of neighbours at 40/10^4 NM^2)
    sh = float(np.max(overrides.get("sep_h", d["sep_h"])))
    sv = float(np.max(overrides.get("sep_v", d["sep_v"])))
    first = np.flatnonzero(t0 == 0.0)
    drop = _overlapping(start[first], sh, sv)
    if drop.size:
        keep2 = np.ones(idx.size, bool)
        keep2[first[drop]] = False
        idx, start, goal, heading, t0 = idx[keep2], start[keep2], goal[keep2], heading[keep2], t0[keep2]

    mean_air = density / DENSITY_AREA * math.pi * radius**2
    if slots is None:
        slots = int(math.ceil(mean_air + 6.0 * math.sqrt(mean_air) + 10.0))  # from the options alone
    else:
        slots = require_int("slots", slots, min_value=1, max_value=100_000)
    z_lo, z_hi = float(levels.min()) - 3000 * FT, float(levels.max()) + 3000 * FT
    ws = Workspace("cylinder", (0.0, 0.0, 0.0), radius + 10 * NM, max(z_lo, 0.0), z_hi)
    spec = FlowSpec(warmup=warmup, logging_radius=logging_fraction * radius, center=(0.0, 0.0), density=density,
                    entry_rate=lam * 3600.0, layout=layout, max_flights=max_flights)
    limits = dict(overrides.pop("limits", None) or {})
    if speed_spread > 0 and "u_desired" not in limits:
        limits["u_desired"] = speed[idx]
    overrides.setdefault("arrival_heading_tol", math.pi)
    overrides.setdefault("description", f"flow: {density:g} aircraft / 10,000 NM^2 through a {radius / NM:g} NM "
                                        f"disc, {duration:g} s ({warmup:g} s warm-up), {layout} lines")
    steps = int(math.ceil(duration / dt))
    try:
        return build_scenario("flow", start, goal, "si", ws, steps, start_heading=heading, goal_heading=heading,
                              limits=limits or None, aircraft_type=None if types is None else [types[i] for i in idx],
                              start_time=t0, slots=slots, flow=spec, **overrides)
    except InputError as exc:
        if exc.field == "aircraft_type" and "altitude" in str(exc):
            raise InputError("flight_levels", f"flight_levels: {exc}; give a fleet's types flight levels within "
                                              "their ceilings (e.g. flight_levels=[250, 260, ..., 370])") from None
        raise


def _overlapping(pos: np.ndarray, sh: float, sv: float) -> np.ndarray:
    """Indices (into ``pos``) to drop so no two remaining points are within one zone (s < 1), in order."""
    if pos.shape[0] < 2:
        return np.zeros(0, np.int64)
    from scipy.spatial import cKDTree

    scaled = pos * np.array([1.0 / sh, 1.0 / sh, 1.0 / sv])
    pairs = cKDTree(scaled).query_pairs(math.sqrt(2.0), output_type="ndarray")  # superset of s < 1
    if pairs.shape[0] == 0:
        return np.zeros(0, np.int64)
    d = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    close = (np.hypot(d[:, 0], d[:, 1]) < sh) & (np.abs(d[:, 2]) < sv)
    dropped: set[int] = set()
    for i, j in sorted(map(tuple, pairs[close].tolist())):  # few pairs (setup only)
        if i not in dropped and j not in dropped:
            dropped.add(max(i, j))
    return np.asarray(sorted(dropped), np.int64)
