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

WORKSPACE_SHAPES = ("sphere", "cylinder")
UNIT_SYSTEMS = ("normalised", "si")


def _as_array(name: str, value: Any, n: int, dims: int | None = None) -> np.ndarray:
    """Broadcast ``value`` to shape (n,) or (n, dims) float64, rejecting NaN/inf and bad shapes."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    shape = (n,) if dims is None else (n, dims)
    if arr.ndim == 0 or (dims is not None and arr.shape == (dims,)):
        arr = np.broadcast_to(arr, shape)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (or be a scalar), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    out = np.array(arr, dtype=np.float64)
    out.setflags(write=False)
    return out


#: Above this many aircraft the start-collision check uses a k-d tree instead of all pairs.
_DENSE_PAIRS_MAX_N = 256


def _close_start_pairs(pos: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, ...]:
    """Candidate start pairs i < j (row-major order) with their distance and r_i + r_j.

    All pairs for small N; for large N only the pairs within max(2 r) (k-d tree), so a
    10,000-aircraft scenario validates in O(N log N) memory and time. Either way every pair
    with distance <= r_i + r_j is among the candidates, and in the same order.
    """
    n = pos.shape[0]
    if n <= _DENSE_PAIRS_MAX_N:
        ii, jj = np.triu_indices(n, 1)
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(pos).query_pairs(r=2.0 * float(radius.max()), output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if pairs.size else pairs.reshape(0, 2)
        ii, jj = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(pos[ii] - pos[jj], axis=-1)
    return ii, jj, dist, radius[ii] + radius[jj]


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
        if self.shape not in WORKSPACE_SHAPES:
            raise ValueError(f"workspace.shape must be one of {WORKSPACE_SHAPES}, got {self.shape!r}")
        c = np.asarray(self.center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"workspace.center must be 3 finite numbers, got {self.center!r}")
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"workspace.radius must be finite and > 0, got {self.radius!r}")
        if self.shape == "cylinder":
            if not (math.isfinite(self.z_min) and math.isfinite(self.z_max) and self.z_min < self.z_max):
                raise ValueError(
                    f"workspace.z_min/z_max must be finite with z_min < z_max for a cylinder, "
                    f"got {self.z_min!r}, {self.z_max!r}"
                )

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
            if not (isinstance(v, np.ndarray) and v.ndim == 1 and v.shape[0] == n):
                raise ValueError(f"limits.{f.name} must be an (N,) array; use AircraftLimits.broadcast")
        if np.any(self.u_desired <= 0):
            raise ValueError("limits.u_desired must be > 0")
        if np.any(self.u_min >= self.u_desired) or np.any(self.u_desired > self.u_max):
            raise ValueError("limits must satisfy u_min < u_desired <= u_max for every aircraft")
        if np.any(self.u_max <= 0):
            raise ValueError("limits.u_max must be > 0")
        if np.any(self.omega_max <= 0):
            raise ValueError("limits.omega_max must be > 0 (rad/time)")
        if np.any(self.climb_limit <= 0) or np.any(self.climb_limit >= math.pi / 2):
            raise ValueError("limits.climb_limit (alpha_C) must be in (0, pi/2) rad")
        if np.any(self.descent_limit >= 0) or np.any(self.descent_limit <= -math.pi / 2):
            raise ValueError("limits.descent_limit (alpha_D) must be in (-pi/2, 0) rad")
        if np.any(self.radius <= 0):
            raise ValueError("limits.radius must be > 0")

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

    def __post_init__(self) -> None:
        start = np.asarray(self.start_pos, dtype=float)
        if start.ndim != 2 or start.shape[1] != 3 or start.shape[0] < 1:
            raise ValueError(f"start_pos must have shape (N, 3) with N >= 1, got {start.shape}")
        n = start.shape[0]
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("start_pos", _as_array("start_pos", start, n, 3))
        set_("goal_pos", _as_array("goal_pos", self.goal_pos, n, 3))
        set_("start_heading", _as_array("start_heading", self.start_heading, n))
        set_("goal_heading", _as_array("goal_heading", self.goal_heading, n))
        set_("sep_h", _as_array("sep_h", self.sep_h, n))
        set_("sep_v", _as_array("sep_v", self.sep_v, n))
        if not isinstance(self.limits, AircraftLimits) or self.limits.n != n:
            raise ValueError(f"limits must be AircraftLimits for N = {n} aircraft")
        if not isinstance(self.workspace, Workspace):
            raise ValueError("workspace must be a Workspace")
        if self.units not in UNIT_SYSTEMS:
            raise ValueError(f"units must be one of {UNIT_SYSTEMS}, got {self.units!r}")
        from ..aircraft import normalise_types

        set_("aircraft_type", normalise_types(self.aircraft_type, n))
        if self.aircraft_type is not None and self.units != "si":
            raise ValueError("aircraft_type needs units 'si' (types are defined in ATC units)")
        for name in ("lookahead", "dt", "target_radius", "arrival_radius", "sensing_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
            set_(name, float(v))
        if not (math.isfinite(self.arrival_heading_tol) and 0 < self.arrival_heading_tol <= math.pi):
            raise ValueError(f"arrival_heading_tol must be in (0, pi] rad, got {self.arrival_heading_tol!r}")
        if not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if np.any(self.sep_h <= 0) or np.any(self.sep_v <= 0):
            raise ValueError("sep_h and sep_v must be > 0")
        inside = self.workspace.contains(self.start_pos)
        if not np.all(inside):
            raise ValueError(f"start_pos of aircraft {np.flatnonzero(~inside).tolist()} is outside the workspace")
        inside = self.workspace.contains(self.goal_pos)
        if not np.all(inside):
            raise ValueError(f"goal_pos of aircraft {np.flatnonzero(~inside).tolist()} is outside the workspace")
        if n > 1:
            ii, jj, dist, contact = _close_start_pairs(self.start_pos, self.limits.radius)
            bad = dist <= contact
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"start_pos: aircraft {ii[k]} and {jj[k]} start in collision "
                    f"(distance {dist[k]:.6g} <= r_i + r_j = {contact[k]:.6g})"
                )

    @property
    def n_aircraft(self) -> int:
        return int(self.start_pos.shape[0])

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
            else:
                out[f.name] = v
        return out
