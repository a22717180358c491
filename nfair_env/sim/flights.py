"""Timed traffic: scheduled entries into reused slots, per-flight records and flow metrics.

A *timed* scenario (``Scenario.start_time`` given) lists flights, not aircraft: flight f
enters at ``start_time[f]`` into a free simulator slot, flies until it arrives at its exit
point (``goal_pos``), leaves the workspace, collides or the episode ends, and frees its slot.
:class:`FlightLog` keeps, per copy of a :class:`~nfair_env.sim.batch.Simulator`:

* the demand queue (flights sorted by scheduled entry) and the slot -> flight map;
* spawn delays: a due flight whose entry point lies inside an airborne aircraft's protected
  zone (normalised separation < 1), or that finds no free slot, waits and is counted;
* one record per flight (:class:`FlightRecord` fields, as arrays over the flights);
* pair events counted the field's way (TU Delft's BlueSky studies), each pair of flights once
  per onset: losses of separation (:func:`~nfair_env.sim.kernels.in_los`) and NMACs (500 ft
  horizontally and 100 ft vertically) from the scenario's :class:`FlowSpec` warm-up on, where
  the pair's midpoint lies inside the logging area; predicted conflicts (BlueSky's state-based
  detection within the scenario's lookahead, less level pairs one vertical minimum apart:
  :func:`~nfair_env.sim.kernels.on_vertical_boundary`) where and when their predicted LoS
  begins (the midpoint then inside the logging area, after the warm-up), so that a pair
  detected at entry, outside the logging disc, counts as the conflict of the LoS it has inside;
* flight hours inside the logging area.

Everything per step is vectorised over the airborne aircraft of a copy (a state-based
detection per copy); the per-flight bookkeeping runs only where flights enter or end.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..units import FT, NM
from .kernels import (horizontal_distance, in_los, normalised_separation, offset_separation, on_vertical_boundary,
                      pair_zone)

#: NMAC: horizontal and vertical distance below which a pair is a near mid-air collision (m).
NMAC_H = 500 * FT
NMAC_V = 100 * FT
#: Area unit of densities: 10,000 NM^2 in m^2.
DENSITY_AREA = 10_000 * NM * NM
#: Reason codes of a flight's end (the simulator's outcome codes, plus "not ended").
REASONS = {0: "airborne", 1: "arrived", 2: "collision", 3: "left_workspace", 4: "truncated"}


@dataclass(frozen=True)
class FlightRecord:
    """One flight's record (JSON-serialisable; lengths in m, times in s, shares in %).

    Attributes:
        flight: index of the flight in its scenario. slot: the simulator slot it flew in.
        entry_time: scheduled entry (the demand). actual_entry_time: when it entered
            (later by the spawn delay; None if it never entered).
        exit_time: when it ended (None while airborne or never entered).
        reason: "arrived", "left_workspace", "collision", "truncated", "airborne" or
            "not_entered".
        flown_length: 3D length flown. straight_length: 3D distance from the entry point to
            where it ended (its point of arrival, so the arrival sphere adds no bias).
        extra_distance: 100 (flown / straight - 1), for arrived flights, else None.
        extra_time: 100 (flight time / (straight / u_desired) - 1), arrived flights, else None.
        los_events, los_seconds: LoS onsets the flight was part of, and its time in LoS.
        worst_intrusion: max over its LoS of 1 - s (0 without LoS).
        conflicts: conflict onsets it was part of.
        counted: entered after the warm-up (the flights whose averages the metrics report).
    """

    flight: int
    slot: int | None
    entry_time: float
    actual_entry_time: float | None
    exit_time: float | None
    reason: str
    flown_length: float
    straight_length: float | None
    extra_distance: float | None
    extra_time: float | None
    los_events: int
    los_seconds: float
    worst_intrusion: float
    conflicts: int
    counted: bool


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class _CopyLog:
    """One copy's demand and records (arrays over its F flights)."""

    def __init__(self, sc: Any, n_slots: int) -> None:
        f = sc.n_aircraft
        self.n_flights = f
        self.start_time = np.asarray(sc.start_time, dtype=np.float64)
        self.order = np.argsort(self.start_time, kind="stable")
        self.next = 0  # position in ``order`` of the next flight not yet due
        self.waiting: list[int] = []  # due flights not yet entered, in order
        self.slot_flight = np.full(n_slots, -1, np.int64)
        self.flight_slot = np.full(f, -1, np.int64)
        self.entry = np.full(f, np.nan)
        self.exit = np.full(f, np.nan)
        self.reason = np.zeros(f, np.int8)
        self.entered = np.zeros(f, bool)
        self.flown = np.zeros(f)
        self.straight = np.full(f, np.nan)
        self.los_events = np.zeros(f, np.int64)
        self.los_seconds = np.zeros(f)
        self.worst = np.zeros(f)
        self.conflicts_f = np.zeros(f, np.int64)
        self.delayed = np.zeros(f, bool)
        self.capacity_waits = 0
        self.capacity_waited = np.zeros(f, bool)
        # pair keys (flight_i * F + flight_j, i < j) in conflict / LoS / NMAC at the last step
        self.prev = {"conflict": np.zeros(0, np.int64), "los": np.zeros(0, np.int64), "nmac": np.zeros(0, np.int64)}
        self.events = {"conflict": 0, "los": 0, "nmac": 0}
        self.flight_seconds = 0.0  # aircraft-seconds inside the logging area after warm-up
        self.counted_seconds = 0.0  # seconds after warm-up (for the mean density)

    @property
    def pending(self) -> bool:
        """True while flights are due later or waiting to enter."""
        return self.next < self.n_flights or bool(self.waiting)


class FlightLog:
    """The timed-traffic bookkeeping of B copies (see the module docstring).

    Args:
        n_envs: B. n_slots: N, the simulator's slots per copy.
    """

    def __init__(self, n_envs: int, n_slots: int) -> None:
        self.n_envs, self.n_slots = int(n_envs), int(n_slots)
        self.copies: list[_CopyLog | None] = [None] * self.n_envs
        self.next_due = np.full(self.n_envs, np.inf)  # (B,) earliest scheduled entry not yet due

    def install(self, b: int, sc: Any) -> None:
        """Start copy ``b``'s demand from timed scenario ``sc``."""
        log = _CopyLog(sc, self.n_slots)
        self.copies[b] = log
        self.next_due[b] = log.start_time[log.order[0]] if log.n_flights else np.inf

    def due(self, b: int, t: float) -> list[int]:
        """Flights of copy ``b`` that may enter at time ``t``: the waiting ones, then the newly due, in order."""
        log = self.copies[b]
        k = log.next
        end = int(np.searchsorted(log.start_time[log.order], t, side="right"))
        if end > k:
            log.waiting.extend(log.order[k:end].tolist())
            log.next = end
        self.next_due[b] = log.start_time[log.order[log.next]] if log.next < log.n_flights else np.inf
        return log.waiting

    def entered(self, b: int, flight: int, slot: int, t: float, hold: float) -> None:
        """Flight ``flight`` of copy ``b`` entered slot ``slot`` at ``t``; it was delayed when it
        entered a whole step (``hold``) or more after its scheduled time (the step's own
        rounding up to its end is no delay)."""
        log = self.copies[b]
        log.slot_flight[slot] = flight
        log.flight_slot[flight] = slot
        log.entry[flight] = t
        log.entered[flight] = True
        if t - log.start_time[flight] >= hold:
            log.delayed[flight] = True

    def ended(self, b: int, slots: np.ndarray, reasons: np.ndarray, t: float, flown: np.ndarray,
              straight: np.ndarray) -> None:
        """Flights in ``slots`` of copy ``b`` ended at ``t`` (reason codes, flown and straight 3D lengths)."""
        log = self.copies[b]
        f = log.slot_flight[slots]
        ok = f >= 0
        f, slots = f[ok], slots[ok]
        log.exit[f] = t
        log.reason[f] = reasons[ok]
        log.flown[f] = flown[ok]
        log.straight[f] = straight[ok]
        log.slot_flight[slots] = -1

    def slot_flights(self, b: int) -> np.ndarray:
        """(N,) flight index flown in each slot of copy ``b`` (-1: empty)."""
        return self.copies[b].slot_flight

    # ------------------------------------------------------------------ pair events
    def record_pairs(self, b: int, t: float, dt: float, pos: np.ndarray, vel: np.ndarray, act: np.ndarray,
                     sep_h: np.ndarray, sep_v: np.ndarray, lookahead: float, flow: Any) -> None:
        """One step of copy ``b``'s pair events and flight time.

        Args:
            t: time at the end of the step (s). dt: the step's length (s).
            pos, vel: (N, 3) slot positions and velocities. act: (K,) airborne slots.
            sep_h, sep_v: (N,) zones. lookahead: conflict lookahead (s).
            flow: the scenario's :class:`~nfair_env.scenarios.base.FlowSpec` or None (the
                whole workspace, from t = 0).
        """
        from ..conflicts import detect

        log = self.copies[b]
        warm = 0.0 if flow is None else flow.warmup
        counting = t >= warm
        fl = log.slot_flight[act]
        p = pos[act]
        if flow is not None:
            cx, cy = flow.center
            inside = horizontal_distance(p[:, 0] - cx, p[:, 1] - cy) <= flow.logging_radius
        else:
            inside = np.ones(act.size, bool)
        if counting:
            log.counted_seconds += dt
            log.flight_seconds += dt * int(np.count_nonzero(inside))
        if act.size < 2:
            for k in log.prev:
                log.prev[k] = np.zeros(0, np.int64)
            return
        v = vel[act]
        shl, svl = sep_h[act], sep_v[act]
        res = detect(p, v, shl, svl, lookahead)
        # level pairs one vertical minimum apart are separated (kernels.BOUNDARY_TOL)
        cp = res.conflict_pairs
        t_in = res.t_in
        if cp.shape[0]:
            off = on_vertical_boundary(p[cp[:, 1], 2] - p[cp[:, 0], 2], v[cp[:, 1], 2] - v[cp[:, 0], 2],
                                       pair_zone(svl[cp[:, 0]], svl[cp[:, 1]]), lookahead)
            cp, t_in = cp[~off], t_in[~off]
        lp = res.los_pairs
        if lp.shape[0]:
            d = p[lp[:, 1]] - p[lp[:, 0]]
            zone_h, zone_v = pair_zone(shl[lp[:, 0]], shl[lp[:, 1]]), pair_zone(svl[lp[:, 0]], svl[lp[:, 1]])
            s_l = offset_separation(d, zone_h, zone_v)
            lp = lp[in_los(s_l)]
        f_n = log.n_flights
        for kind, pairs in (("conflict", cp), ("los", lp)):
            keys, i, j = self._keys(pairs, fl, f_n)
            new = ~np.isin(keys, log.prev[kind], assume_unique=True)
            log.prev[kind] = np.sort(keys)
            if kind == "conflict":
                # a conflict counts where and when its predicted LoS begins (t + t_in, at the pair's
                # midpoint then), so a pair detected as it enters, outside the logging disc or
                # before the warm-up, and losing separation inside it after the warm-up counts
                # as the conflict of that LoS (without resolution every counted LoS has one)
                ahead = np.maximum(t_in, 0.0)
                mid_in = ((t + ahead >= warm) & self._mid_inside(p, pairs, flow, v, ahead)
                          if keys.size else None)
            else:
                mid_in = self._mid_inside(p, pairs, flow) if counting and keys.size else None
            if kind == "los" and keys.size:
                dh = horizontal_distance(p[pairs[:, 1], 0] - p[pairs[:, 0], 0], p[pairs[:, 1], 1] - p[pairs[:, 0], 1])
                dz = p[pairs[:, 1], 2] - p[pairs[:, 0], 2]
                s = normalised_separation(dh, dz, pair_zone(sep_h[act][pairs[:, 0]], sep_h[act][pairs[:, 1]]),
                                          pair_zone(sep_v[act][pairs[:, 0]], sep_v[act][pairs[:, 1]]))
                both = np.concatenate([i, j])
                np.add.at(log.los_seconds, both, dt)
                np.maximum.at(log.worst, both, np.concatenate([1.0 - s, 1.0 - s]))
                if new.any():
                    np.add.at(log.los_events, np.concatenate([i[new], j[new]]), 1)
                nm = (dh < NMAC_H) & (np.abs(dz) < NMAC_V)
                nkeys = keys[nm]
                nnew = ~np.isin(nkeys, log.prev["nmac"], assume_unique=True)
                log.prev["nmac"] = np.sort(nkeys)
                if counting and nkeys.size:
                    log.events["nmac"] += int(np.count_nonzero(nnew & mid_in[nm]))
            if kind == "conflict" and new.any():
                np.add.at(log.conflicts_f, np.concatenate([i[new], j[new]]), 1)
            if mid_in is not None:
                log.events[kind] += int(np.count_nonzero(new & mid_in))
        if not lp.shape[0]:
            log.prev["nmac"] = np.zeros(0, np.int64)

    @staticmethod
    def _keys(pairs: np.ndarray, fl: np.ndarray, f_n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pair keys min(f) * F + max(f) of local pairs (P, 2), and the two flights of each."""
        fi, fj = fl[pairs[:, 0]], fl[pairs[:, 1]]
        lo, hi = np.minimum(fi, fj), np.maximum(fi, fj)
        return lo * f_n + hi, fi, fj

    @staticmethod
    def _mid_inside(p: np.ndarray, pairs: np.ndarray, flow: Any, v: np.ndarray | None = None,
                    ahead: np.ndarray | None = None) -> np.ndarray:
        """(P,) bool: the pairs' midpoints (extrapolated ``ahead`` s along ``v`` if given) lie in the logging disc."""
        if flow is None:
            return np.ones(pairs.shape[0], bool)
        mid = 0.5 * (p[pairs[:, 0]] + p[pairs[:, 1]])
        if v is not None:
            mid = mid + 0.5 * (v[pairs[:, 0]] + v[pairs[:, 1]]) * ahead[:, None]
        cx, cy = flow.center
        return horizontal_distance(mid[:, 0] - cx, mid[:, 1] - cy) <= flow.logging_radius

    # ------------------------------------------------------------------ summaries
    def records(self, b: int, u_desired: np.ndarray, flow: Any) -> list[FlightRecord]:
        """Copy ``b``'s per-flight records; ``u_desired``: (F,) nominal speeds of the flights (m/s)."""
        log = self.copies[b]
        warm = 0.0 if flow is None else flow.warmup
        out = []
        for f in range(log.n_flights):
            entered = bool(log.entered[f])
            code = int(log.reason[f])
            reason = REASONS[code] if entered else "not_entered"
            arrived = code == 1
            straight = float(log.straight[f]) if entered and math.isfinite(log.straight[f]) else None
            dur = log.exit[f] - log.entry[f]
            ok = arrived and straight is not None and straight > 0
            out.append(FlightRecord(
                flight=f, slot=int(log.flight_slot[f]) if entered else None,
                entry_time=float(log.start_time[f]), actual_entry_time=_opt(log.entry[f]),
                exit_time=_opt(log.exit[f]), reason=reason, flown_length=float(log.flown[f]),
                straight_length=straight,
                extra_distance=100.0 * (log.flown[f] / straight - 1.0) if ok else None,
                extra_time=100.0 * (dur / (straight / float(u_desired[f])) - 1.0) if ok else None,
                los_events=int(log.los_events[f]), los_seconds=float(log.los_seconds[f]),
                worst_intrusion=float(log.worst[f]), conflicts=int(log.conflicts_f[f]),
                counted=entered and bool(log.entry[f] >= warm),
            ))
        return out

    def summary(self, b: int, sc: Any, collisions: int) -> dict[str, Any]:
        """Copy ``b``'s flow metrics (the keys of ``results.json``; see docs/flows.md).

        Args:
            sc: the copy's timed scenario. collisions: the episode's collision events.
        """
        log = self.copies[b]
        flow = sc.flow
        recs = self.records(b, sc.limits.u_desired, flow)
        counted = [r for r in recs if r.counted]
        ended = [r for r in counted if r.reason in ("arrived", "left_workspace", "collision")]
        arrived = [r for r in counted if r.reason == "arrived"]
        extra_d = np.array([r.extra_distance for r in arrived], dtype=float)
        extra_t = np.array([r.extra_time for r in arrived], dtype=float)
        hours = log.flight_seconds / 3600.0
        ev = log.events
        area = math.pi * (flow.logging_radius if flow is not None else sc.workspace.radius) ** 2 / DENSITY_AREA
        airborne_mean = log.flight_seconds / log.counted_seconds if log.counted_seconds > 0 else 0.0
        rate = lambda k: ev[k] / hours if hours > 0 else None  # noqa: E731
        delayed = log.delayed[log.entered]
        return {
            "flights": len(counted),
            "flight_hours": hours,
            "conflicts": ev["conflict"],
            "los": ev["los"],
            "nmac": ev["nmac"],
            "collisions": int(collisions),
            "conflicts_per_flight_hour": rate("conflict"),
            "los_per_flight_hour": rate("los"),
            "nmac_per_flight_hour": rate("nmac"),
            "ipr": (1.0 - ev["los"] / ev["conflict"]) if ev["conflict"] else None,
            "mean_extra_distance": float(extra_d.mean()) if extra_d.size else None,
            "p95_extra_distance": float(np.percentile(extra_d, 95)) if extra_d.size else None,
            "mean_extra_time": float(extra_t.mean()) if extra_t.size else None,
            "arrival_share": len(arrived) / len(ended) if ended else None,
            "mean_density": airborne_mean / area if area > 0 else None,
            "spawn_delays": int(np.count_nonzero(delayed)),
            "capacity_waits": int(log.capacity_waits),
            "not_entered": int(np.count_nonzero(~log.entered)),
            "flights_list": [
                {"flight": f, "entry_time": float(log.start_time[f]), "entry_pos": sc.start_pos[f].tolist(),
                 "exit_pos": sc.goal_pos[f].tolist(), "flight_level": round(float(sc.start_pos[f, 2]) / (100 * FT)),
                 "type": None if sc.aircraft_type is None else sc.aircraft_type[f]}
                for f in range(log.n_flights)],
            "flight_records": [asdict(r) for r in recs],
        }
