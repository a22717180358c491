"""The :class:`Scenario` record: initial traffic, goals, per-aircraft limits and the frame.

A scenario is a frozen, validated description of one episode's traffic. Families in this
package build scenarios (seeded by the env's ``np_random``); users can also write one as a
JSON file (see :func:`nfair_env.scenarios.load_scenario`). Validation rejects physically
impossible input with a ``ValueError`` that names the field.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..validation import (MAX_MAGNITUDE, InputError, describe, is_real_number, require_array, require_choice,
                          require_int, require_positive, require_real, require_str)

WORKSPACE_SHAPES = ("sphere", "cylinder")
UNIT_SYSTEMS = ("normalised", "si")
#: Most aircraft a scenario may hold (the env's arrays are (N, ...); beyond this, memory).
MAX_AIRCRAFT = 1_000_000
#: Smallest length (radii, separation minima, one substep of flight at u_desired) accepted,
#: as a fraction of the workspace radius: below it ratios of lengths overflow float64.
MIN_LENGTH_FRACTION = 1e-9
#: Largest |heading| accepted (rad); headings are wrapped, but huge ones lose all precision.
MAX_HEADING = 1000.0


def _as_array(name: str, value: Any, n: int, dims: int | None = None, **bounds: Any) -> np.ndarray:
    """Broadcast ``value`` to shape (n,) or (n, dims) float64 (read-only), rejecting
    non-numbers, NaN/inf, magnitudes above ``MAX_MAGNITUDE`` and bad shapes (InputError)."""
    return require_array(name, value, (n,) if dims is None else (n, dims), **bounds)


def _first_bad(name: str, bad: np.ndarray, values: np.ndarray, allowed: str) -> None:
    """Raise InputError for the first aircraft where ``bad`` holds (no-op if none)."""
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise InputError(name, f"{name} must be {allowed} for every aircraft; aircraft {k} has {float(values[k])!r}")


def first_contact(pos: np.ndarray, radius: np.ndarray) -> tuple[int, int, float, float] | None:
    """The first pair of spheres that touch or overlap, via a k-d tree (no N x N work).

    Args:
        pos: (N, 3) centres. radius: (N,) radii > 0.

    Returns:
        ``(i, j, distance, r_i + r_j)``, i < j, for one pair with ``distance <= r_i + r_j``
        (a nearest-neighbour pair when there is one, else the lowest pair), or None.

    Cost: a tree build and a 2-nearest query, O(N log N); with unequal radii also a
    ``query_pairs`` at twice the largest radius (pairs closer than that: few in any
    scenario that passes).
    """
    n = pos.shape[0]
    if n < 2:
        return None
    from scipy.spatial import cKDTree

    tree = cKDTree(pos)
    d, idx = tree.query(pos, k=2)
    own = np.arange(n)
    # with coincident points the query may list the point itself second
    nn = np.where(idx[:, 1] == own, idx[:, 0], idx[:, 1])
    nn_d = d[:, 1]
    hit = nn_d <= radius + radius[nn]
    if np.any(hit):
        i = int(np.flatnonzero(hit)[0])
        j = int(nn[i])
        i, j = min(i, j), max(i, j)
        return i, j, float(np.linalg.norm(pos[i] - pos[j])), float(radius[i] + radius[j])
    if float(radius.max()) == float(radius.min()):
        return None  # equal radii: the nearest neighbour decides
    pairs = tree.query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    if pairs.shape[0] == 0:
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(pos[i] - pos[j], axis=1)
    bad = dist <= radius[i] + radius[j]
    if not np.any(bad):
        return None
    k = np.flatnonzero(bad)
    k = k[np.lexsort((j[k], i[k]))][0]
    return int(i[k]), int(j[k]), float(dist[k]), float(radius[i[k]] + radius[j[k]])


@dataclass(frozen=True)
class Workspace:
    """Region the aircraft must stay in (leaving it terminates the aircraft).

    Attributes:
        shape: "sphere" (``|q - center| <= radius``) or "cylinder" (horizontal distance to
            ``center`` <= radius and ``z_min <= z <= z_max``).
        center: (3,) centre, length units.
        radius: sphere radius, or the cylinder's horizontal radius, length units.
        z_min, z_max: cylinder's altitude band (ignored for a sphere), length units.
    """

    shape: str = "sphere"
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 1.0
    z_min: float = -math.inf
    z_max: float = math.inf

    def __post_init__(self) -> None:
        require_choice("workspace.shape", self.shape, WORKSPACE_SHAPES)
        c = require_array("workspace.center", self.center, (3,), broadcast=False)
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "radius", require_positive("workspace.radius", self.radius))
        if self.shape == "cylinder":
            z0 = require_real("workspace.z_min", self.z_min)
            z1 = require_real("workspace.z_max", self.z_max)
            if not z0 < z1:
                raise InputError("workspace.z_max", f"workspace.z_min must be < workspace.z_max for a cylinder, "
                                                    f"got z_min={z0!r}, z_max={z1!r}")
            object.__setattr__(self, "z_min", z0)
            object.__setattr__(self, "z_max", z1)
        else:  # a sphere has no altitude band: only the defaults (or explicit infinities) are meaningful
            for k in ("z_min", "z_max"):
                v = getattr(self, k)
                if not (is_real_number(v) and math.isinf(v)):
                    raise InputError(f"workspace.{k}", f"workspace.{k} applies to a cylinder only; a sphere "
                                                       f"takes no {k}, got {describe(v)}")

    @property
    def height(self) -> float:
        """Vertical extent: the cylinder's z_max - z_min, or the sphere's diameter."""
        return float(self.z_max - self.z_min) if self.shape == "cylinder" else 2.0 * float(self.radius)

    def contains(self, pos: np.ndarray) -> np.ndarray:
        """(..., 3) positions -> (...,) bool, True inside (boundary included)."""
        d = np.asarray(pos) - np.asarray(self.center)
        if self.shape == "sphere":
            return np.einsum("...k,...k->...", d, d) <= self.radius**2
        dh2 = d[..., 0] ** 2 + d[..., 1] ** 2
        z = np.asarray(pos)[..., 2]
        return (dh2 <= self.radius**2) & (z >= self.z_min) & (z <= self.z_max)

    @property
    def horizontal_radius(self) -> float:
        return float(self.radius)


@dataclass(frozen=True)
class AircraftLimits:
    """Per-aircraft performance limits, each an (N,) float64 array (scalars broadcast).

    Attributes:
        u_min, u_max: horizontal speed range (u_min < 0 allows reversing, as model (1) does:
            "paper" kinematics; u_min > 0 is "aircraft" kinematics), length/time.
        u_desired: desired horizontal speed u_d, u_min < u_d <= u_max, > 0.
        omega_max: turn-rate limit |omega| <= omega_max, rad/time, > 0.
        climb_limit: alpha_C > 0, rad (< 90 deg). descent_limit: alpha_D < 0, rad (> -90 deg).
        radius: collision-sphere radius r_i > 0, length units.
    """

    u_min: np.ndarray
    u_max: np.ndarray
    u_desired: np.ndarray
    omega_max: np.ndarray
    climb_limit: np.ndarray
    descent_limit: np.ndarray
    radius: np.ndarray

    @classmethod
    def broadcast(cls, n: int, **values: Any) -> "AircraftLimits":
        """Build limits for ``n`` aircraft from scalars or (n,) sequences, validated."""
        names = [f.name for f in fields(cls)]
        missing = set(names) - set(values)
        if missing:
            raise ValueError(f"limits is missing fields {sorted(missing)}")
        extra = set(values) - set(names)
        if extra:
            raise ValueError(f"limits has unknown fields {sorted(extra)}; allowed: {names}")
        return cls(**{k: _as_array(f"limits.{k}", values[k], n) for k in names})

    def __post_init__(self) -> None:
        n = np.shape(self.u_min)[0] if np.ndim(self.u_min) == 1 else None
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, np.ndarray) and v.ndim == 1 and v.shape[0] == n and v.dtype.kind == "f"):
                raise InputError(f"limits.{f.name}", f"limits.{f.name} must be an (N,) float array; "
                                                     "use AircraftLimits.broadcast")
            if not np.all(np.isfinite(v)):
                _first_bad(f"limits.{f.name}", ~np.isfinite(v), v, "finite")
        _first_bad("limits.u_desired", self.u_desired <= 0, self.u_desired, "> 0")
        _first_bad("limits.u_max", self.u_max <= 0, self.u_max, "> 0")
        _first_bad("limits.u_min", self.u_min >= self.u_desired, self.u_min, "< u_desired")
        _first_bad("limits.u_desired", self.u_desired > self.u_max, self.u_desired, "<= u_max")
        _first_bad("limits.u_min", self.u_min < -self.u_max, self.u_min, ">= -u_max")
        _first_bad("limits.omega_max", self.omega_max <= 0, self.omega_max, "> 0 (rad/time)")
        _first_bad("limits.climb_limit", (self.climb_limit <= 0) | (self.climb_limit >= math.pi / 2),
                   self.climb_limit, "in (0, pi/2) rad")
        _first_bad("limits.descent_limit", (self.descent_limit >= 0) | (self.descent_limit <= -math.pi / 2),
                   self.descent_limit, "in (-pi/2, 0) rad")
        _first_bad("limits.radius", self.radius <= 0, self.radius, "> 0")

    @property
    def n(self) -> int:
        return int(self.u_min.shape[0])

    @functools.cached_property
    def tan_climb(self) -> np.ndarray:
        """(N,) tan(alpha_C)."""
        return np.tan(self.climb_limit)

    @functools.cached_property
    def tan_descent(self) -> np.ndarray:
        """(N,) tan(alpha_D) (negative)."""
        return np.tan(self.descent_limit)

    @property
    def reverse_allowed(self) -> np.ndarray:
        """(N,) bool: aircraft whose u_min < 0 ("paper" kinematics)."""
        return self.u_min < 0

    def subset(self, idx: np.ndarray) -> "AircraftLimits":
        """Limits of the aircraft ``idx`` (an index array or bool mask)."""
        return AircraftLimits(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


@dataclass(frozen=True)
class FlowSpec:
    """How a continuous-traffic (flow) scenario is scored: the field's logging area and warm-up.

    Pair events (conflict, LoS, NMAC onsets) and flight hours count from ``warmup`` on and
    inside the horizontal disc of ``logging_radius`` about ``center`` (a pair event counts
    where the midpoint of the pair lies inside it; a flight hour counts the time an aircraft
    flies inside it). ``density`` and ``entry_rate`` record what the demand was built for.

    Attributes:
        warmup: time units (s) before which nothing is counted, >= 0.
        logging_radius: length units (m), > 0.
        center: (2,) horizontal centre of the logging area, length units.
        density: target instantaneous density, aircraft per 10,000 NM^2 (a record), or None.
        entry_rate: mean entries per hour of the demand (a record), or None.
        layout: how the tracks were drawn (a record), e.g. "isotropic".
        max_flights: the most flights any episode of this scenario's family and options holds
            (a function of the options alone, as ``slots``), or None (the scenario's own
            flight count). The PettingZoo env names its possible agents by it.
    """

    warmup: float = 0.0
    logging_radius: float = 1.0
    center: tuple[float, float] = (0.0, 0.0)
    density: float | None = None
    entry_rate: float | None = None
    layout: str = "custom"
    max_flights: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "warmup", require_real("flow.warmup", self.warmup, min_value=0.0))
        object.__setattr__(self, "logging_radius", require_positive("flow.logging_radius", self.logging_radius))
        c = require_array("flow.center", self.center, (2,), broadcast=False)
        object.__setattr__(self, "center", (float(c[0]), float(c[1])))
        for k in ("density", "entry_rate"):
            v = getattr(self, k)
            if v is not None:
                object.__setattr__(self, k, require_positive(f"flow.{k}", v))
        object.__setattr__(self, "layout", require_str("flow.layout", self.layout, max_len=100))
        if self.max_flights is not None:
            object.__setattr__(self, "max_flights", require_int("flow.max_flights", self.max_flights, min_value=1))


@dataclass(frozen=True)
class Scenario:
    """One episode's traffic.

    Attributes:
        name: label.
        start_pos: (N, 3) initial positions x, y, z. start_heading: (N,) rad.
        goal_pos: (N, 3) destinations q_id. goal_heading: (N,) desired final heading phi_id, rad.
        limits: :class:`AircraftLimits`.
        sep_h, sep_v: (N,) protected-zone radius and half-height (a pair uses the larger).
        lookahead: conflict-detection lookahead (time units), > 0.
        workspace: :class:`Workspace`.
        dt: integration step (time units), > 0.
        max_steps: default number of integration steps before truncation (divided by the
            env's ``substeps``).
        target_radius: c_i, radius of the target sphere/cylinder of the NF law (length).
        arrival_radius: an aircraft arrives when within this 3D distance of its goal ...
        arrival_heading_tol: ... and its heading is within this of goal_heading (rad).
        sensing_radius: default radius for neighbour observations and the NF's d_s.
        units: "normalised" (the paper's frame) or "si" (m, s, rad).
        description: free text.
        aircraft_type: None (every aircraft is the frame's generic aircraft), or an N-tuple of
            ICAO type designators (upper case) or None per aircraft. A record of what the
            limits were derived from (:mod:`nfair_env.aircraft`, done by the builder); the
            limits themselves are in ``limits``.
        start_time: None (every aircraft flies from t = 0), or (N,) scheduled entry times
            (time units, >= 0): aircraft i enters at ``start_time[i]``, or later if its entry
            point is then inside another aircraft's protected zone (a counted spawn delay).
            Such a scenario is *timed*: its aircraft are flights, flown in ``slots``
            simulator slots, each slot reused once its flight has ended.
        slots: None (one slot per aircraft), or the number of simultaneous slots of a timed
            scenario (>= 1; a simulator's copies share it, so a family fixes it from its options,
            not from the draw); a due flight with no free slot waits (counted).
        flow: a :class:`FlowSpec` (the logging area and warm-up of continuous traffic), or
            None. Needs ``start_time``.
    """

    name: str
    start_pos: np.ndarray
    start_heading: np.ndarray
    goal_pos: np.ndarray
    goal_heading: np.ndarray
    limits: AircraftLimits
    sep_h: np.ndarray
    sep_v: np.ndarray
    lookahead: float
    workspace: Workspace
    dt: float
    max_steps: int
    target_radius: float
    arrival_radius: float
    arrival_heading_tol: float
    sensing_radius: float
    units: str = "normalised"
    description: str = ""
    aircraft_type: tuple[str | None, ...] | None = None
    start_time: np.ndarray | None = None
    slots: int | None = None
    flow: FlowSpec | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("name", require_str("name", self.name, max_len=200))
        set_("description", require_str("description", self.description))
        require_choice("units", self.units, UNIT_SYSTEMS)
        start = self.start_pos
        shape = np.shape(start) if isinstance(start, np.ndarray) else None
        if shape is None:
            try:
                shape = np.shape(np.asarray(start, dtype=object))
            except (TypeError, ValueError):
                shape = ()
        if len(shape) != 2 or shape[1] != 3 or shape[0] < 1 or shape[0] > MAX_AIRCRAFT:
            raise InputError("start_pos", f"start_pos must be a list of N positions [x, y, z] with "
                                          f"1 <= N <= {MAX_AIRCRAFT}, got shape {tuple(shape)}")
        n = shape[0]
        set_("start_pos", _as_array("start_pos", start, n, 3, broadcast=False))
        set_("goal_pos", _as_array("goal_pos", self.goal_pos, n, 3, broadcast=False))
        set_("start_heading", _as_array("start_heading", self.start_heading, n, max_magnitude=MAX_HEADING))
        set_("goal_heading", _as_array("goal_heading", self.goal_heading, n, max_magnitude=MAX_HEADING))
        set_("sep_h", _as_array("sep_h", self.sep_h, n, min_value=0.0, min_open=True))
        set_("sep_v", _as_array("sep_v", self.sep_v, n, min_value=0.0, min_open=True))
        if not isinstance(self.limits, AircraftLimits) or self.limits.n != n:
            raise InputError("limits", f"limits must be AircraftLimits for N = {n} aircraft")
        if not isinstance(self.workspace, Workspace):
            raise InputError("workspace", f"workspace must be a Workspace, got {describe(self.workspace)}")
        from ..aircraft import normalise_types

        set_("aircraft_type", normalise_types(self.aircraft_type, n))
        if self.aircraft_type is not None and self.units != "si":
            raise InputError("aircraft_type", "aircraft_type needs units 'si' (types are defined in ATC units)")
        for name in ("lookahead", "dt", "target_radius", "arrival_radius", "sensing_radius"):
            set_(name, require_positive(name, getattr(self, name)))
        set_("arrival_heading_tol", require_real("arrival_heading_tol", self.arrival_heading_tol, min_value=0.0,
                                                 min_open=True, max_value=math.pi))
        set_("max_steps", require_int("max_steps", self.max_steps, min_value=1))
        if self.start_time is not None:
            set_("start_time", _as_array("start_time", self.start_time, n, min_value=0.0))
        if self.slots is not None:
            if self.start_time is None:
                raise InputError("slots", "slots applies to a timed scenario only (give start_time)")
            set_("slots", require_int("slots", self.slots, min_value=1, max_value=MAX_AIRCRAFT))
        if self.flow is not None:
            if self.start_time is None:
                raise InputError("flow", "flow applies to a timed scenario only (give start_time)")
            if not isinstance(self.flow, FlowSpec):
                raise InputError("flow", f"flow must be a FlowSpec, got {describe(self.flow)}")
            if self.flow.max_flights is not None and n > self.flow.max_flights:
                raise InputError("flow.max_flights", f"the scenario holds {n} flights, more than its "
                                                     f"flow.max_flights = {self.flow.max_flights}")
        self._check_physics()

    def _check_physics(self) -> None:
        """Bounds that relate fields to each other and to the workspace (vectorised, no N x N)."""
        ws, lim, dt = self.workspace, self.limits, self.dt
        L, H = float(ws.radius), ws.height
        _first_bad("limits.radius", lim.radius >= min(L, H / 2), lim.radius,
                   f"smaller than the workspace (< {min(L, H / 2):g})")
        tiny = MIN_LENGTH_FRACTION * L
        for key, v in (("limits.radius", lim.radius), ("sep_h", self.sep_h), ("sep_v", self.sep_v)):
            _first_bad(key, v < tiny, v, f">= {MIN_LENGTH_FRACTION:g} x the workspace radius ({tiny:g})")
        for key in ("target_radius", "arrival_radius", "sensing_radius"):
            if getattr(self, key) < tiny:
                raise InputError(key, f"{key} must be >= {MIN_LENGTH_FRACTION:g} x the workspace radius ({tiny:g}), "
                                      f"got {getattr(self, key)!r}")
        crawl = lim.u_desired * dt
        _first_bad("limits.u_desired", crawl < tiny, lim.u_desired,
                   f"such that u_desired * dt >= {MIN_LENGTH_FRACTION:g} x the workspace radius "
                   f"({tiny:g}; dt = {dt:g})")
        if self.lookahead < dt:
            raise InputError("lookahead", f"lookahead must be >= dt ({dt:g}), got {self.lookahead!r}")
        _first_bad("sep_h", self.sep_h > 2 * L, self.sep_h, f"<= the workspace diameter {2 * L:g}")
        _first_bad("sep_v", self.sep_v > H, self.sep_v, f"<= the workspace height {H:g}")
        step = np.maximum(lim.u_max, np.abs(lim.u_min)) * dt
        if np.any(step > L):
            k = int(np.flatnonzero(step > L)[0])
            raise InputError("dt", f"dt * max(u_max, |u_min|) must be <= the workspace radius {L:g} (an aircraft "
                                   f"may not cross the workspace in one substep); aircraft {k} has dt = {dt:g}, "
                                   f"u_max = {lim.u_max[k]:g}, u_min = {lim.u_min[k]:g}")
        turn = lim.omega_max * dt
        if np.any(turn > math.pi):
            k = int(np.flatnonzero(turn > math.pi)[0])
            raise InputError("dt", f"dt * omega_max must be <= pi (half a turn per substep); aircraft {k} has "
                                   f"dt = {dt:g}, omega_max = {lim.omega_max[k]:g}")
        for name in ("target_radius", "arrival_radius"):
            if getattr(self, name) >= L:
                raise InputError(name, f"{name} must be < the workspace radius {L:g}, got {getattr(self, name)!r}")
        if self.lookahead * float(np.max(lim.u_max)) > MAX_MAGNITUDE:
            raise InputError("lookahead", f"lookahead * u_max must be <= {MAX_MAGNITUDE:g}, got lookahead = "
                                          f"{self.lookahead!r}")
        for key, pos in (("start_pos", self.start_pos), ("goal_pos", self.goal_pos)):
            inside = ws.contains(pos)
            if not np.all(inside):
                k = int(np.flatnonzero(~inside)[0])
                raise InputError(key, f"{key} of aircraft {k} ({pos[k].tolist()}) is outside the workspace "
                                      f"({ws.shape} of radius {L:g} about {list(ws.center)})")
        dist = np.linalg.norm(self.goal_pos - self.start_pos, axis=1)
        reach = self.arrival_radius + step
        if np.any(dist <= reach):
            k = int(np.flatnonzero(dist <= reach)[0])
            what = "equals its goal_pos" if dist[k] == 0 else f"is {dist[k]:.6g} from its goal"
            raise InputError("goal_pos", f"goal_pos: aircraft {k}'s start {what}; a goal must lie farther than "
                                         f"arrival_radius + one substep of flight ({reach[k]:.6g}) from the start, "
                                         "or the aircraft arrives at once")
        checks = [("start_pos", self.start_pos, lim.radius, "start in collision"),
                  ("goal_pos", self.goal_pos, lim.radius, "have goals closer than r_i + r_j (both cannot arrive)")]
        if self.start_time is not None:
            # flights enter and leave at different times: only those flying at t = 0 can touch
            first = np.flatnonzero(self.start_time == 0.0)
            checks = [("start_pos", self.start_pos[first], lim.radius[first], "start in collision")]
        for key, pos, radius, what in checks:
            hit = first_contact(pos, radius)
            if hit is not None and self.start_time is not None:
                hit = (int(first[hit[0]]), int(first[hit[1]])) + hit[2:]
            if hit is not None:
                i, j, d, c = hit
                raise InputError(key, f"{key}: aircraft {i} and {j} {what} (distance {d:.6g} <= r_i + r_j = {c:.6g})")

    @property
    def n_aircraft(self) -> int:
        """N: aircraft (flights, for a timed scenario)."""
        return int(self.start_pos.shape[0])

    @property
    def is_timed(self) -> bool:
        """True when aircraft enter at scheduled times (``start_time`` given)."""
        return self.start_time is not None

    @property
    def n_slots(self) -> int:
        """Simulator slots: ``slots`` of a timed scenario, else N."""
        return int(self.slots) if self.slots is not None else self.n_aircraft

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict, readable back by :func:`scenario_from_dict`."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                out[f.name] = v.tolist()
            elif isinstance(v, AircraftLimits):
                out[f.name] = {g.name: getattr(v, g.name).tolist() for g in fields(v)}
            elif isinstance(v, Workspace):
                out[f.name] = {g.name: getattr(v, g.name) for g in fields(v)}
                for k in ("z_min", "z_max"):
                    if not math.isfinite(out[f.name][k]):
                        out[f.name].pop(k)
                out[f.name]["center"] = list(v.center)
            elif f.name in ("aircraft_type", "start_time", "slots", "flow"):
                if v is None:  # omitted when unset (files reject nulls)
                    continue
                if isinstance(v, FlowSpec):
                    out[f.name] = {g.name: getattr(v, g.name) for g in fields(v) if getattr(v, g.name) is not None}
                    out[f.name]["center"] = list(v.center)
                else:
                    out[f.name] = list(v) if f.name == "aircraft_type" else v
            else:
                out[f.name] = v
        return out
