"""Per-episode scoring: separation, path efficiency, arrival, effort, limit violations.

All numbers are computed by the env at every integration substep, from the trajectories,
never by a policy. :class:`EpisodeMetrics` is a typed, JSON-serialisable record.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .sim.kernels import in_los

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
    #: mean over all aircraft of path_efficiency, a non-arrived aircraft counting 0 (so arrival
    #: and straightness cannot be traded unseen; = mean_path_efficiency * arrival_rate)
    system_path_efficiency: float | None = field(default=None)
    #: timed traffic (flows) only: the flow metrics and per-flight records
    #: (:meth:`nfair_env.sim.flights.FlightLog.summary`); None otherwise
    flow: dict | None = field(default=None)

    def to_dict(self) -> dict:
        """Plain JSON-serialisable dict."""
        out = asdict(self)
        if out["flow"] is None:  # untimed traffic: the record as before flows existed
            del out["flow"]
        return out

    def summary(self) -> dict[str, float | int | None]:
        """The scalar fields only (what tables and scoreboards show)."""
        return {k: v for k, v in self.to_dict().items() if k != "flow" and not isinstance(v, list)}


class MetricsAccumulator:
    """Accumulates the episode scores of B copies x N slots, substep by substep.

    Every field has a leading batch axis; :meth:`reset_copies` starts new episodes in some
    copies, :meth:`finish` turns one copy's row into an :class:`EpisodeMetrics`.

    Attributes (B copies, N slots):
        start, arrival_pos: (B, N, 3). path_length, time_flown, level_time: (B, N).
        effort: (B, N, 3) integrated |u - u_d|, |w|, |omega| (in that order). arrival_time: (B, N).
        arrived, collided, left: (B, N) bool. min_sep, los_seconds, worst_intrusion, time: (B,).
        los_count, collisions, limit_violations, steps: (B,) int64.
        los_prev: (B, N, N) bool, pairs in LoS at the previous substep (dense path), or
            ``los_keys``: per copy, the sorted pair keys ``i * N + j`` (sparse path).
    """

    def __init__(self, n_envs: int, n_aircraft: int) -> None:
        b, n = int(n_envs), int(n_aircraft)
        self.n_envs, self.n = b, n
        self.start = np.zeros((b, n, 3))
        self.arrival_pos = np.full((b, n, 3), np.nan)
        self.u_desired = np.ones((b, n))
        #: (B, N, 6) packed motion integrals: path length, time flown, level time, effort (3);
        #: the four fields below are views of it.
        self.motion = np.zeros((b, n, 6))
        self.path_length = self.motion[..., 0]
        self.time_flown = self.motion[..., 1]
        self.level_time = self.motion[..., 2]
        self.effort = self.motion[..., 3:6]
        self.arrival_time = np.full((b, n), np.nan)
        self.arrived = np.zeros((b, n), bool)
        self.collided = np.zeros((b, n), bool)
        self.left = np.zeros((b, n), bool)
        self.min_sep = np.full(b, SEPARATION_CAP)
        self.los_count = np.zeros(b, np.int64)
        self.los_seconds = np.zeros(b)
        self.worst_intrusion = np.zeros(b)
        self.collisions = np.zeros(b, np.int64)
        self.limit_violations = np.zeros(b, np.int64)
        self.steps = np.zeros(b, np.int64)
        self.time = np.zeros(b)
        self.los_prev = np.zeros((b, n, n), bool)
        self._los_prev_any = False
        self.los_keys: list[np.ndarray] = [np.zeros(0, np.int64) for _ in range(b)]

    def reset_copies(self, copies: np.ndarray, start_pos: np.ndarray, u_desired: np.ndarray) -> None:
        """Start new episodes in ``copies`` (index array) from ``start_pos`` (k, N, 3)."""
        c = copies
        self.start[c] = start_pos
        self.u_desired[c] = u_desired
        self.arrival_pos[c] = np.nan
        self.arrival_time[c] = np.nan
        for a in (self.motion, self.los_seconds,
                  self.worst_intrusion, self.time, self.los_count, self.collisions, self.limit_violations,
                  self.steps, self.arrived, self.collided, self.left, self.los_prev):
            a[c] = 0
        self.min_sep[c] = SEPARATION_CAP
        for b in np.atleast_1d(c):
            self.los_keys[int(b)] = np.zeros(0, np.int64)

    def add_separation_dense(self, smin: np.ndarray, los: np.ndarray | None, dt: float) -> None:
        """One substep of the dense path.

        Args:
            smin: (B,) smallest normalised separation over the pairs of flying aircraft.
            los: (B, N, N) bool, the pairs in LoS (``s < 1``, symmetric), or None when no
                pair of any copy is in LoS.
        """
        np.minimum(self.min_sep, smin, out=self.min_sep)
        if los is not None:
            b = los.shape[0]
            n_los = np.add.reduce(los.reshape(b, -1), axis=1) // 2
            new = np.add.reduce((los & ~self.los_prev).reshape(b, -1), axis=1) // 2
            self.los_count += new
            self.los_seconds += dt * n_los
            np.maximum(self.worst_intrusion, np.where(n_los > 0, 1.0 - smin, 0.0), out=self.worst_intrusion)
            self.los_prev = los
        elif self._los_prev_any:
            self.los_prev = np.zeros_like(self.los_prev)
        self._los_prev_any = los is not None

    def add_separation_sparse(self, b: int, i: np.ndarray, j: np.ndarray, s: np.ndarray, dt: float) -> None:
        """One substep of copy ``b`` (sparse path): pairs (i < j) of flying aircraft with s < SEPARATION_CAP."""
        if s.size:
            self.min_sep[b] = min(self.min_sep[b], float(s.min()))
        los = in_los(s)
        keys = (i[los].astype(np.int64) * self.n + j[los]).astype(np.int64)
        if keys.size:
            self.los_count[b] += int(np.count_nonzero(~np.isin(keys, self.los_keys[b], assume_unique=True)))
            self.los_seconds[b] += dt * keys.size
            self.worst_intrusion[b] = max(self.worst_intrusion[b], float(1.0 - s[los].min()))
        self.los_keys[b] = keys

    def finish(self, b: int) -> EpisodeMetrics:
        """Copy ``b``'s :class:`EpisodeMetrics` (of the episode so far)."""
        arrived = self.arrived[b]
        straight = np.linalg.norm(self.arrival_pos[b] - self.start[b], axis=1)
        eff = np.where(arrived, straight / np.maximum(self.path_length[b], 1e-300), np.nan)
        ttg = np.where(arrived, self.arrival_time[b], np.nan)
        flown = self.time_flown[b]
        lvl = np.where(flown > 0, self.level_time[b] / np.maximum(flown, 1e-300), np.nan)
        return EpisodeMetrics(
            n_aircraft=self.n,
            steps=int(self.steps[b]),
            sim_time=float(self.time[b]),
            min_separation=float(self.min_sep[b]),
            los_count=int(self.los_count[b]),
            los_seconds=float(self.los_seconds[b]),
            worst_intrusion=float(self.worst_intrusion[b]),
            collisions=int(self.collisions[b]),
            arrival_rate=float(arrived.mean()),
            arrived=arrived.tolist(),
            collided=self.collided[b].tolist(),
            left_workspace=self.left[b].tolist(),
            path_efficiency=_list(eff),
            time_to_goal=_list(ttg),
            level_flight_fraction=_list(lvl),
            limit_violations=int(self.limit_violations[b]),
            control_effort_omega=self.effort[b, :, 2].tolist(),
            control_effort_w=self.effort[b, :, 1].tolist(),
            control_effort_u=self.effort[b, :, 0].tolist(),
            mean_path_efficiency=_mean(eff),
            mean_time_to_goal=_mean(ttg),
            mean_level_flight_fraction=_mean(lvl),
            system_path_efficiency=float(np.where(arrived, eff, 0.0).mean()) if self.n else None,
        )
