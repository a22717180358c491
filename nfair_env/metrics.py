"""Per-episode scoring: separation, path efficiency, arrival, effort, limit violations.

All numbers are computed by the env at every integration substep, from the trajectories,
never by a policy. :class:`EpisodeMetrics` is a typed, JSON-serialisable record.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

#: Normalised separations at or above this are not tracked (reported min is capped here).
SEPARATION_CAP = 10.0


def _mean(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def _list(x: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(x, dtype=float)]


@dataclass(frozen=True)
class EpisodeMetrics:
    """Scores of one episode.

    Separation (pairs of aircraft both flying):
        min_separation: min normalised separation s_ij = max(d_h/S_h, |dz|/S_v) over the
            episode (capped at SEPARATION_CAP); < 1 means a loss of separation.
        los_count: LoS events (a pair entering LoS). los_seconds: pair-time in LoS (time units).
        worst_intrusion: max over LoS of 1 - s_ij (0 when no LoS).
        collisions: collision events (3D distance < r_i + r_j).
    Outcomes (per aircraft lists, index = slot; None where undefined):
        arrival_rate: fraction of aircraft that arrived. arrived / collided / left_workspace.
        path_efficiency: straight 3D distance from the start to the point of arrival / flown
            3D length, for arrived aircraft (1 for a straight flight; the point of arrival lies
            within ``arrival_radius`` of the goal, so this is the start-goal ratio without the
            bias an arrival sphere would add).
        time_to_goal: arrival time (time units) of arrived aircraft.
        level_flight_fraction: fraction of each aircraft's flown time with w = 0.
        limit_violations: substeps in which applied controls broke a limit (must be 0).
        control_effort_*: integrated |omega| (rad), |w| (length), |u - u_d| (length).
    """

    n_aircraft: int
    steps: int
    sim_time: float
    min_separation: float
    los_count: int
    los_seconds: float
    worst_intrusion: float
    collisions: int
    arrival_rate: float
    arrived: list[bool]
    collided: list[bool]
    left_workspace: list[bool]
    path_efficiency: list[float | None]
    time_to_goal: list[float | None]
    level_flight_fraction: list[float | None]
    limit_violations: int
    control_effort_omega: list[float]
    control_effort_w: list[float]
    control_effort_u: list[float]
    mean_path_efficiency: float | None = field(default=None)
    mean_time_to_goal: float | None = field(default=None)
    mean_level_flight_fraction: float | None = field(default=None)

    def to_dict(self) -> dict:
        """Plain JSON-serialisable dict."""
        return asdict(self)

    def summary(self) -> dict[str, float | int | None]:
        """The scalar fields only (what tables and scoreboards show)."""
        return {k: v for k, v in self.to_dict().items() if not isinstance(v, list)}


class MetricsAccumulator:
    """Accumulates the episode's scores substep by substep, for N slots."""

    def __init__(self, start_pos: np.ndarray, goal_pos: np.ndarray, u_desired: np.ndarray) -> None:
        n = start_pos.shape[0]
        self.n = n
        self.start = np.array(start_pos, dtype=float)
        self.arrival_pos = np.full_like(self.start, np.nan)
        self.u_desired = u_desired
        self.path_length = np.zeros(n)
        self.time_flown = np.zeros(n)
        self.level_time = np.zeros(n)
        self.effort = np.zeros((n, 3))
        self.arrival_time = np.full(n, np.nan)
        self.arrived = np.zeros(n, bool)
        self.collided = np.zeros(n, bool)
        self.left = np.zeros(n, bool)
        self.min_sep = SEPARATION_CAP
        self.los_keys = np.zeros(0, dtype=np.int64)
        self.los_count = 0
        self.los_seconds = 0.0
        self.worst_intrusion = 0.0
        self.collisions = 0
        self.limit_violations = 0
        self.steps = 0
        self.time = 0.0

    def add_motion(self, moved: np.ndarray, flying: np.ndarray, u, w, omega, dt: float, level_tol: float) -> None:
        """Per-substep motion of the flying slots.

        Args:
            moved: (N,) 3D distance flown this substep. flying: (N,) bool.
            u, w, omega: (N,) applied controls. dt: substep. level_tol: |w| below this is level.
        """
        f = flying * dt
        self.path_length += moved * flying
        self.time_flown += f
        self.level_time += f * (np.abs(w) <= level_tol)
        e = self.effort
        e[:, 0] += np.abs(omega) * f
        e[:, 1] += np.abs(w) * f
        e[:, 2] += np.abs(u - self.u_desired) * f

    def add_separation(self, i: np.ndarray, j: np.ndarray, s: np.ndarray, dt: float) -> None:
        """Pairs (i < j) of flying aircraft with normalised separation s < SEPARATION_CAP."""
        if s.size:
            self.min_sep = min(self.min_sep, float(s.min()))
        los = s < 1.0
        keys = (i[los].astype(np.int64) * self.n + j[los]).astype(np.int64)
        if keys.size:
            self.los_count += int(np.count_nonzero(~np.isin(keys, self.los_keys, assume_unique=True)))
            self.los_seconds += dt * keys.size
            self.worst_intrusion = max(self.worst_intrusion, float(1.0 - s[los].min()))
        self.los_keys = keys

    def finish(self) -> EpisodeMetrics:
        """The episode's :class:`EpisodeMetrics`."""
        straight = np.linalg.norm(self.arrival_pos - self.start, axis=1)
        eff = np.where(self.arrived, straight / np.maximum(self.path_length, 1e-300), np.nan)
        ttg = np.where(self.arrived, self.arrival_time, np.nan)
        lvl = np.where(self.time_flown > 0, self.level_time / np.maximum(self.time_flown, 1e-300), np.nan)
        return EpisodeMetrics(
            n_aircraft=self.n,
            steps=self.steps,
            sim_time=float(self.time),
            min_separation=float(self.min_sep),
            los_count=int(self.los_count),
            los_seconds=float(self.los_seconds),
            worst_intrusion=float(self.worst_intrusion),
            collisions=int(self.collisions),
            arrival_rate=float(self.arrived.mean()),
            arrived=self.arrived.tolist(),
            collided=self.collided.tolist(),
            left_workspace=self.left.tolist(),
            path_efficiency=_list(eff),
            time_to_goal=_list(ttg),
            level_flight_fraction=_list(lvl),
            limit_violations=int(self.limit_violations),
            control_effort_omega=self.effort[:, 0].tolist(),
            control_effort_w=self.effort[:, 1].tolist(),
            control_effort_u=self.effort[:, 2].tolist(),
            mean_path_efficiency=_mean(eff),
            mean_time_to_goal=_mean(ttg),
            mean_level_flight_fraction=_mean(lvl),
        )
