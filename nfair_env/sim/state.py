"""Batched struct-of-arrays state of the simulator: B copies x N aircraft slots.

Two records, both with a leading batch axis (B = 1 is not a special case):

* :class:`Traffic`: what changes every step (positions, headings, applied controls, goals,
  the active mask, clocks).
* :class:`ScenarioBatch`: what is fixed within an episode of each copy (limits, zones,
  radii, workspace), stacked from one :class:`~nfair_env.scenarios.Scenario` per copy.
  Its arrays are updated **in place** when a copy starts a new episode (autoreset);
  ``scenario_id[b]`` is then incremented, so a consumer that caches per-copy values can
  tell which copies changed.

Policies read both (``controls(traffic, scenarios) -> (B, N, 3)``); neighbours are always
within one copy. All arrays are float64 unless stated.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Sequence

import numpy as np

from ..scenarios.base import AircraftLimits, Scenario
from .kernels import velocity


@dataclass(frozen=True)
class Picture:
    """The broadcast picture of B copies: what every other aircraft knows of slot j
    (:mod:`nfair_env.surveillance`). The simulator updates the arrays in place.

    Attributes:
        pos: (B, N, 3) broadcast positions (scenario length units).
        vel: (B, N, 3) broadcast velocities (length/time).
    """

    pos: np.ndarray
    vel: np.ndarray

    def take(self, copies: slice | np.ndarray) -> "Picture":
        """The rows ``copies`` (an index array; views for a slice)."""
        return Picture(self.pos[copies], self.vel[copies])


@dataclass
class Traffic:
    """The traffic of B copies at one instant (slot index = aircraft index of its scenario).

    Attributes:
        pos: (B, N, 3) positions x, y, z (scenario length units).
        heading: (B, N) heading phi, rad, wrapped to [-pi, pi).
        u: (B, N) horizontal speed applied over the last substep (length/time; < 0 reverse).
        w: (B, N) vertical speed applied over the last substep (length/time).
        omega: (B, N) turn rate applied over the last substep (rad/time).
        active: (B, N) bool, aircraft still flying (not arrived, collided, out or truncated).
        goal: (B, N, 3) destinations. goal_heading: (B, N) desired final headings, rad.
        time: (B,) simulated time since the copy's reset (time units).
        steps: (B,) int64, env steps since the copy's reset.
        age: (B, N) int64, env steps since the slot's aircraft appeared (0 right after a
            reset or a respawn: a policy with memory clears it where ``age == 0``).
        picture: the broadcast :class:`Picture` (what every other aircraft knows of slot j:
            :mod:`nfair_env.surveillance`), or None when the picture is the truth
            (``perfect`` surveillance). Read it through :attr:`seen_pos` and :attr:`seen_vel`.
            A policy uses the truth for its own aircraft and the picture for its neighbours.
    """

    pos: np.ndarray
    heading: np.ndarray
    u: np.ndarray
    w: np.ndarray
    omega: np.ndarray
    active: np.ndarray
    goal: np.ndarray
    goal_heading: np.ndarray
    time: np.ndarray
    steps: np.ndarray
    age: np.ndarray
    picture: Picture | None = None

    def with_picture(self, picture: Picture | None) -> "Traffic":
        """A shallow copy (the same arrays) whose picture is ``picture``."""
        return replace(self, picture=picture)

    @property
    def has_picture(self) -> bool:
        """True when neighbours are seen through a broadcast picture (not the truth)."""
        return self.picture is not None

    @property
    def seen_pos(self) -> np.ndarray:
        """(B, N, 3) neighbour positions as broadcast: the picture, or ``pos`` under perfect surveillance."""
        return self.pos if self.picture is None else self.picture.pos

    @property
    def seen_vel(self) -> np.ndarray:
        """(B, N, 3) neighbour velocities as broadcast: the picture, or :attr:`vel` under perfect surveillance."""
        return self.vel if self.picture is None else self.picture.vel

    @property
    def n_envs(self) -> int:
        return int(self.pos.shape[0])

    @property
    def n_aircraft(self) -> int:
        return int(self.pos.shape[1])

    @property
    def vel(self) -> np.ndarray:
        """(B, N, 3) velocity [u cos(phi), u sin(phi), w] (length/time)."""
        return velocity(self.u, self.heading, self.w, out=np.empty(self.pos.shape))

    def _arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "picture"}

    def take(self, copies: int | slice | np.ndarray) -> "Traffic":
        """The copies ``copies`` as a batch (an int gives a batch of one, (1, N, ...)); views
        for an int or a slice (no copy), copies for an index array."""
        if isinstance(copies, (int, np.integer)):
            copies = slice(int(copies), int(copies) + 1)
        pic = None if self.picture is None else self.picture.take(copies)
        return Traffic(**{k: a[copies] for k, a in self._arrays().items()}, picture=pic)

    def copy(self) -> "Traffic":
        pic = None if self.picture is None else Picture(self.picture.pos.copy(), self.picture.vel.copy())
        return Traffic(**{k: np.array(a, copy=True) for k, a in self._arrays().items()}, picture=pic)

    def read_only(self, copy: bool = True) -> "Traffic":
        """A record whose arrays cannot be written: a copy, or with ``copy=False`` read-only views
        of these arrays (no copy: they change as the simulator steps)."""
        c = self.copy() if copy else self.take(slice(None))
        arrays = list(c._arrays().values()) + ([] if c.picture is None else [c.picture.pos, c.picture.vel])
        for a in arrays:
            a.setflags(write=False)
        return c


_LIMIT_FIELDS = tuple(f.name for f in fields(AircraftLimits))


@dataclass(frozen=True)
class BatchLimits:
    """Per-aircraft limits of B copies, each field a (B, N) array (see :class:`AircraftLimits`).

    Attributes: u_min, u_max, u_desired (length/time), omega_max (rad/time), climb_limit,
    descent_limit (rad), radius (length), and the derived tan_climb, tan_descent.
    Duck-compatible with :class:`AircraftLimits` for the elementwise functions of
    :mod:`nfair_env.dynamics`.
    """

    u_min: np.ndarray
    u_max: np.ndarray
    u_desired: np.ndarray
    omega_max: np.ndarray
    climb_limit: np.ndarray
    descent_limit: np.ndarray
    radius: np.ndarray
    tan_climb: np.ndarray
    tan_descent: np.ndarray

    @classmethod
    def empty(cls, b: int, n: int) -> "BatchLimits":
        return cls(**{f.name: np.zeros((b, n)) for f in fields(cls)})

    def set_copy(self, b: int, limits: AircraftLimits) -> None:
        """Write one copy's limits (N,) into row ``b`` in place."""
        for name in _LIMIT_FIELDS:
            getattr(self, name)[b] = getattr(limits, name)
        self.tan_climb[b] = limits.tan_climb
        self.tan_descent[b] = limits.tan_descent

    def row(self, b: int) -> AircraftLimits:
        """Copy ``b``'s limits as an :class:`AircraftLimits` (N,)."""
        return AircraftLimits(**{name: getattr(self, name)[b].copy() for name in _LIMIT_FIELDS})

    @property
    def reverse_allowed(self) -> np.ndarray:
        """(B, N) bool: u_min < 0 ("paper" kinematics)."""
        return self.u_min < 0


class ScenarioBatch:
    """The scenarios of B copies, stacked (updated in place at each copy's reset).

    Attributes:
        scenarios: list of the B current :class:`Scenario` objects.
        limits: :class:`BatchLimits` (B, N).
        start_pos, goal_pos: (B, N, 3). start_heading, goal_heading: (B, N) rad.
        sep_h, sep_v: (B, N) protected-zone radius and half-height (a pair uses the larger).
        lookahead, target_radius, arrival_radius, arrival_heading_tol: (B,).
        sensing_radius: (B,) the radius in use (the env config's when set, else the scenario's).
        max_steps: (B,) int64, env steps before truncation.
        ws_center: (B, 3). ws_radius: (B,). ws_sphere: (B,) bool (False: cylinder).
        ws_z_min, ws_z_max: (B,) cylinder band (-inf/inf for spheres).
        dt: the substep (time units), the same for every copy. units: "normalised" or "si",
            the same for every copy.
        hold_time: how long one action is held (time units): ``dt`` times the simulator's
            substeps (``dt`` for a batch built outside a simulator). Dead-beat guidance divides by it.
        scenario_id: (B,) int64, incremented whenever copy b gets a new scenario.
    """

    lookahead: np.ndarray
    target_radius: np.ndarray
    arrival_radius: np.ndarray
    arrival_heading_tol: np.ndarray
    sensing_radius: np.ndarray
    ws_radius: np.ndarray

    def __init__(self, n_envs: int, n_aircraft: int, dt: float, units: str) -> None:
        b, n = int(n_envs), int(n_aircraft)
        self.n_envs, self.n_aircraft = b, n
        self.dt, self.units = float(dt), str(units)
        self.hold_time = float(dt)
        self.scenarios: list[Scenario | None] = [None] * b
        self.limits = BatchLimits.empty(b, n)
        self.start_pos = np.zeros((b, n, 3))
        self.goal_pos = np.zeros((b, n, 3))
        self.start_heading = np.zeros((b, n))
        self.goal_heading = np.zeros((b, n))
        self.sep_h = np.ones((b, n))
        self.sep_v = np.ones((b, n))
        for name in ("lookahead", "target_radius", "arrival_radius", "arrival_heading_tol", "sensing_radius",
                     "ws_radius"):
            setattr(self, name, np.ones(b))
        self.max_steps = np.ones(b, dtype=np.int64)
        self.ws_center = np.zeros((b, 3))
        self.ws_sphere = np.ones(b, dtype=bool)
        self.ws_z_min = np.full(b, -np.inf)
        self.ws_z_max = np.full(b, np.inf)
        self.scenario_id = np.zeros(b, dtype=np.int64)

    @classmethod
    def from_scenarios(cls, scenarios: Sequence[Scenario], sensing_radius: float | None = None,
                       max_steps: Sequence[int] | None = None) -> "ScenarioBatch":
        """Stack B scenarios (same N, dt and units)."""
        sc0 = scenarios[0]
        out = cls(len(scenarios), sc0.n_slots, sc0.dt, sc0.units)
        for b, sc in enumerate(scenarios):
            out.set_copy(b, sc, sensing_radius, None if max_steps is None else int(max_steps[b]))
        return out

    def set_copy(self, b: int, sc: Scenario, sensing_radius: float | None = None,
                 max_steps: int | None = None) -> None:
        """Install scenario ``sc`` as copy ``b``'s (in place; bumps ``scenario_id[b]``).

        A timed scenario (``sc.is_timed``) installs its copy-wide fields only; its slots get
        their flights' rows from :meth:`set_slots` as the flights enter.

        Raises:
            ValueError: ``sc`` has another number of aircraft (slots), dt or unit system than the batch.
        """
        if sc.n_slots != self.n_aircraft:
            what = "slots" if sc.is_timed else "aircraft"
            raise ValueError(f"scenario changed its number of {what} from {self.n_aircraft} to {sc.n_slots}")
        if sc.dt != self.dt:
            raise ValueError(f"every copy must use the same dt: {sc.dt!r} != {self.dt!r}")
        if sc.units != self.units:
            raise ValueError(f"every copy must use the same units: {sc.units!r} != {self.units!r}")
        self.scenarios[b] = sc
        if sc.is_timed:  # slots are written as flights enter; start them with the first flight's values
            self.set_slots(b, np.arange(self.n_aircraft), sc, np.zeros(self.n_aircraft, np.int64))
        else:
            self.limits.set_copy(b, sc.limits)
            self.start_pos[b] = sc.start_pos
            self.goal_pos[b] = sc.goal_pos
            self.start_heading[b] = sc.start_heading
            self.goal_heading[b] = sc.goal_heading
            self.sep_h[b] = sc.sep_h
            self.sep_v[b] = sc.sep_v
        self.lookahead[b] = sc.lookahead
        self.target_radius[b] = sc.target_radius
        self.arrival_radius[b] = sc.arrival_radius
        self.arrival_heading_tol[b] = sc.arrival_heading_tol
        self.sensing_radius[b] = sc.sensing_radius if sensing_radius is None else sensing_radius
        self.max_steps[b] = sc.max_steps if max_steps is None else max_steps
        ws = sc.workspace
        self.ws_center[b] = ws.center
        self.ws_radius[b] = ws.radius
        self.ws_sphere[b] = ws.shape == "sphere"
        self.ws_z_min[b] = ws.z_min if ws.shape == "cylinder" else -np.inf
        self.ws_z_max[b] = ws.z_max if ws.shape == "cylinder" else np.inf
        self.scenario_id[b] += 1

    def set_slots(self, b: int, slots: np.ndarray, sc: Scenario, flights: np.ndarray) -> None:
        """Write flights ``flights`` (K,) of timed scenario ``sc`` into slots ``slots`` (K,) of copy ``b``."""
        lim = sc.limits
        for name in _LIMIT_FIELDS:
            getattr(self.limits, name)[b, slots] = getattr(lim, name)[flights]
        self.limits.tan_climb[b, slots] = lim.tan_climb[flights]
        self.limits.tan_descent[b, slots] = lim.tan_descent[flights]
        self.start_pos[b, slots] = sc.start_pos[flights]
        self.goal_pos[b, slots] = sc.goal_pos[flights]
        self.start_heading[b, slots] = sc.start_heading[flights]
        self.goal_heading[b, slots] = sc.goal_heading[flights]
        self.sep_h[b, slots] = sc.sep_h[flights]
        self.sep_v[b, slots] = sc.sep_v[flights]
