"""``random``: N aircraft, separated at t = 0 but with conflicts ahead, seeded."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..sim.kernels import horizontal_distance, normalised_separation
from ..aircraft import Fleet
from .base import Scenario, Workspace
from .builder import build_scenario
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, FT, NM, frame_defaults

#: Bound on rejection-sampling attempts (per aircraft, and for the whole draw).
MAX_TRIES = 200


def _normalised_sep(a: np.ndarray, b: np.ndarray, sh: float, sv: float) -> np.ndarray:
    d = b - a
    return normalised_separation(horizontal_distance(d[..., 0], d[..., 1]), d[..., 2], sh, sv)


def _has_conflict_ahead(start: np.ndarray, goal: np.ndarray, speed: float, sh: float, sv: float) -> bool:
    """True if straight flight at ``speed`` from start to goal loses separation for some pair."""
    from ..conflicts import detect

    d = goal - start
    dur = np.linalg.norm(d[:, :2], axis=1) / speed
    vel = d / dur[:, None]
    res = detect(start, vel, sh, sv, float(dur.max()))
    return res.conflict_pairs.shape[0] > 0


def random_traffic(
    rng: np.random.Generator,
    n_aircraft: int = 5,
    units: str = "normalised",
    density: float | None = None,
    min_start_sep: float = 2.0,
    fleet: Any = None,
    **overrides: Any,
) -> Scenario:
    """Random traffic with conflicts ahead.

    Normalised frame: starts on a ring of radius 0.5-0.7, z in [-0.3, 0.3], goals roughly
    opposite (as NF_SPEC §9's random batches), goals at least ``sensing_radius / 2`` apart.
    ``density`` is unused there.

    ATC units: a square box of side sqrt(N / density) NM (``density`` in aircraft per
    10,000 NM^2, default 10), random tracks, routes of max(40 NM, 0.8 side), altitudes
    FL280-FL320, 30% with a +/-2000 ft level change.

    ``fleet`` (ATC units only): a type string, ``{type: weight}`` mapping or (type, weight)
    pairs (:class:`nfair_env.aircraft.Fleet`); each aircraft's type is drawn i.i.d. from
    ``rng`` after the geometry, and its limits come from OpenAP (the ``aircraft`` extra).
    Without ``fleet`` no extra random numbers are drawn (seeded scenarios are unchanged).
    The conflict-ahead check flies every aircraft at the generic speed.

    Every start pair has normalised separation >= ``min_start_sep`` (so no LoS at t = 0),
    and the draw is repeated (at most MAX_TRIES times) until straight flight has a conflict.

    Raises:
        ValueError: bad arguments, or no valid draw within MAX_TRIES attempts.
    """
    if not isinstance(n_aircraft, (int, np.integer)) or n_aircraft < 2:
        raise ValueError(f"n_aircraft must be an integer >= 2, got {n_aircraft!r}")
    if not min_start_sep >= 1.0:
        raise ValueError(f"min_start_sep must be >= 1 (no LoS at t = 0), got {min_start_sep!r}")
    fleet = None if fleet is None else Fleet.parse(fleet)
    if fleet is not None and units != "si":
        raise ValueError("fleet needs units 'si' (random_atc); aircraft types are defined in ATC units")
    d = frame_defaults(units)
    sh, sv = float(overrides.get("sep_h", d["sep_h"])), float(overrides.get("sep_v", d["sep_v"]))
    speed = float(d["limits"]["u_desired"])
    if units == "normalised":
        ws = Workspace("sphere", (0, 0, 0), 1.0)
        min_goal_gap = float(overrides.get("sensing_radius", d["sensing_radius"])) / 2
        steps = 10000
    else:
        density = 10.0 if density is None else float(density)
        if not density > 0:
            raise ValueError(f"density must be > 0 (aircraft per 10,000 NM^2), got {density!r}")
        side = np.sqrt(n_aircraft / density) * 100 * NM
        route = max(40 * NM, 0.8 * side)
        ws = Workspace("cylinder", (0, 0, 0), side / np.sqrt(2) + route + 10 * NM, ATC_Z_MIN, ATC_Z_MAX)
        min_goal_gap = 5 * NM
        steps = int(2 * route / speed) + 600
    for _ in range(MAX_TRIES):
        start = np.zeros((n_aircraft, 3))
        goal = np.zeros((n_aircraft, 3))
        for i in range(n_aircraft):  # sequential rejection sampling of a small set (setup only)
            for _ in range(MAX_TRIES):
                if units == "normalised":
                    a = rng.uniform(0, 2 * np.pi)
                    s = np.array([*(rng.uniform(0.5, 0.7) * np.array([np.cos(a), np.sin(a)])), rng.uniform(-0.3, 0.3)])
                    b = a + np.pi + rng.uniform(-0.5, 0.5)
                    g = np.array([*(rng.uniform(0.5, 0.7) * np.array([np.cos(b), np.sin(b)])), rng.uniform(-0.3, 0.3)])
                else:
                    s = np.array([*rng.uniform(-side / 2, side / 2, 2), ATC_CRUISE_Z + 1000 * FT * rng.integers(-2, 3)])
                    trk = rng.uniform(0, 2 * np.pi)
                    dz = 2000 * FT * rng.choice([-1, 1]) if rng.uniform() < 0.3 else 0.0
                    g = s + np.array([route * np.cos(trk), route * np.sin(trk), dz])
                ok_s = i == 0 or np.all(_normalised_sep(start[:i], s, sh, sv) >= min_start_sep)
                ok_g = i == 0 or np.all(np.linalg.norm(goal[:i] - g, axis=1) >= min_goal_gap)
                if ok_s and ok_g:
                    start[i], goal[i] = s, g
                    break
            else:
                raise ValueError(
                    f"could not place {n_aircraft} separated aircraft in {MAX_TRIES} tries; lower n_aircraft or density"
                )
        if _has_conflict_ahead(start, goal, speed, sh, sv):
            name = "random" if units == "normalised" else "random_atc"
            if fleet is not None:
                overrides["aircraft_type"] = fleet.draw(n_aircraft, rng)
            return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)
    raise ValueError(f"no draw with a conflict ahead in {MAX_TRIES} tries; raise n_aircraft or density")
