"""``random``: N aircraft, separated at t = 0 but with conflicts ahead, seeded."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..aircraft import Fleet
from ..sim.kernels import offset_separation
from ..validation import InputError, describe, require_array, require_int, require_positive, require_real
from .base import MAX_AIRCRAFT, Scenario, Workspace
from .builder import build_scenario, check_overrides
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, FT, NM, frame_defaults

#: Bound on rejection-sampling attempts (per aircraft, and for the whole draw).
MAX_TRIES = 200


def _normalised_sep(a: np.ndarray, b: np.ndarray, sh: float, sv: float) -> np.ndarray:
    return offset_separation(b - a, sh, sv)


#: _has_conflict_ahead first looks among this many aircraft (a conflict there is one of all).
CONFLICT_PROBE = 256


def _has_conflict_ahead(start: np.ndarray, goal: np.ndarray, speed: float, sh: float, sv: float) -> bool:
    """True if straight flight at ``speed`` from start to goal loses separation for some pair.

    Exact: the first CONFLICT_PROBE aircraft are checked first (a pair in conflict there is
    a pair in conflict in the whole set), and only without one the whole set, so large N
    rarely pay for a full detection over the whole flight time.
    """
    from ..conflicts import detect

    d = goal - start
    dur = np.linalg.norm(d[:, :2], axis=1) / speed
    vel = d / dur[:, None]
    horizon = float(dur.max())
    n = start.shape[0]
    if n > CONFLICT_PROBE:
        k = CONFLICT_PROBE
        if detect(start[:k], vel[:k], sh, sv, horizon).conflict_pairs.shape[0] > 0:
            return True
    return detect(start, vel, sh, sv, horizon).conflict_pairs.shape[0] > 0


class _PlaneGrid:
    """Horizontal hash grid of placed points: the candidates within one cell of a point.

    Points outside the 3 x 3 cells around ``p`` are more than ``cell`` away horizontally,
    so a test "no placed point closer than ``cell``" needs only :meth:`near`'s indices.
    """

    def __init__(self, cell: float) -> None:
        self.cell = float(cell)
        self.cells: dict[tuple[int, int], list[int]] = {}

    def _key(self, p: np.ndarray) -> tuple[int, int]:
        return int(np.floor(p[0] / self.cell)), int(np.floor(p[1] / self.cell))

    def add(self, i: int, p: np.ndarray) -> None:
        self.cells.setdefault(self._key(p), []).append(i)

    def near(self, p: np.ndarray) -> np.ndarray:
        kx, ky = self._key(p)
        out: list[int] = []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                out.extend(self.cells.get((kx + dx, ky + dy), ()))
        return np.asarray(out, dtype=np.intp)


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
    opposite (as docs/design/nf.md §9's random batches), goals at least ``sensing_radius / 2`` apart.
    ``density`` applies to ATC units only (an error in the normalised frame).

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
    check_overrides("random_traffic", overrides)
    n_aircraft = require_int("n_aircraft", n_aircraft, min_value=2, max_value=MAX_AIRCRAFT)
    min_start_sep = require_real("min_start_sep", min_start_sep, min_value=1.0, max_value=100.0)
    fleet = None if fleet is None else Fleet.parse(fleet)
    if fleet is not None and units != "si":
        raise InputError("fleet", "fleet needs units 'si' (random_atc); aircraft types are defined in ATC units")
    d = frame_defaults(units)
    # the draw uses one (the largest) protected zone; per-aircraft values are checked by Scenario.
    # A zone below 1e-6 of the frame's default is meaningless (and would underflow the
    # conflict test's relative floors).
    sh = float(np.max(require_array("sep_h", overrides.get("sep_h", d["sep_h"]), (n_aircraft,),
                                    min_value=1e-6 * float(d["sep_h"]))))
    sv = float(np.max(require_array("sep_v", overrides.get("sep_v", d["sep_v"]), (n_aircraft,),
                                    min_value=1e-6 * float(d["sep_v"]))))
    speed = float(d["limits"]["u_desired"])
    if units == "normalised":
        if density is not None:
            raise InputError("density", f"density applies to units 'si' only, got {describe(density)}")
        ws = Workspace("sphere", (0, 0, 0), 1.0)
        min_goal_gap = require_positive("sensing_radius", overrides.get("sensing_radius", d["sensing_radius"])) / 2
        steps = 10000
    else:
        density = require_positive("density", 10.0 if density is None else density, max_value=1e6)
        side = np.sqrt(n_aircraft / density) * 100 * NM
        route = max(40 * NM, 0.8 * side)
        ws = Workspace("cylinder", (0, 0, 0), side / np.sqrt(2) + route + 10 * NM, ATC_Z_MIN, ATC_Z_MAX)
        min_goal_gap = 5 * NM
        steps = int(2 * route / speed) + 600
    for _ in range(MAX_TRIES):
        start = np.zeros((n_aircraft, 3))
        goal = np.zeros((n_aircraft, 3))
        # a start pair can only be too close if its horizontal distance is < min_start_sep * sh,
        # a goal pair if its distance is < min_goal_gap: the grids give exactly those candidates
        # (the same accept/reject decisions as checking every placed aircraft, in O(N))
        starts, goals = _PlaneGrid(min_start_sep * sh), _PlaneGrid(min_goal_gap)
        for i in range(n_aircraft):  # sequential rejection sampling (setup only)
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
                near_s, near_g = starts.near(s), goals.near(g)
                ok_s = np.all(_normalised_sep(start[near_s], s, sh, sv) >= min_start_sep)
                ok_g = np.all(np.linalg.norm(goal[near_g] - g, axis=1) >= min_goal_gap)
                if ok_s and ok_g:
                    start[i], goal[i] = s, g
                    starts.add(i, s)
                    goals.add(i, g)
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
