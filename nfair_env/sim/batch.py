"""The batched simulator: B copies x N aircraft, one framework-free step.

:class:`Simulator` owns the state (:class:`~nfair_env.sim.state.Traffic`), the stacked
scenarios (:class:`~nfair_env.sim.state.ScenarioBatch`), the reward and metric accumulators,
and one random generator per copy. One :meth:`Simulator.step` maps actions (B, N, 3) onto
controls, integrates model (1) over the substeps, tests proximity (LoS, collisions), adds the
reward terms, ends aircraft (arrival, collision, leaving the workspace, truncation), updates
the episode metrics and observes. The PettingZoo env, ``nfair_env.vector_env`` and the SB3
VecEnv are views of it; none re-implements any of this.

Autoreset (``autoreset_mode``, Gymnasium's vector-env semantics, per copy; a copy's episode
ends when its last aircraft ends):

* ``"next_step"`` (Gymnasium's default): the step after a copy's episode ended resets that
  copy instead of stepping it (its actions are ignored; its rows return the new episode's
  first observation, reward 0, ``terminated = truncated = False``).
* ``"same_step"``: the copy is reset within the step that ended it; its rows return the new
  episode's first observation and the final observation is in ``StepOutput.final_obs``.
* ``"disabled"``: finished copies stay finished (all aircraft inactive) until
  :meth:`Simulator.reset` is called for them.

Seeds: copy b has its own ``numpy`` generator. ``reset(seed=s)`` seeds copy b with
``s + b`` (Gymnasium's convention for an int seed), ``reset(seed=[s_0, ..., s_{B-1}])`` with
``s_b``; a copy seeded ``s`` draws exactly the scenarios of ``parallel_env(...).reset(seed=s)``.
Later (automatic) resets continue the copy's generator, so a copy's episodes never depend
on B or on the other copies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..config import EnvConfig
from ..dynamics import (action_map_tables, advance_on_arc, apply_action_map, arc_chord, limit_mask, limit_tables,
                        wrap_angle)
from ..metrics import SEPARATION_CAP, EpisodeMetrics, MetricsAccumulator
from ..scenarios import Scenario, make_scenario
from .kernels import DENSE_MAX_N, in_collision, in_los, normalised_separation, offset_separation, pair_zone
from ..surveillance import BroadcastPicture
from ..validation import require_action_values, require_int
from .flights import FlightLog
from .observation_model import ObservationModel
from .reward_model import RewardModel
from .rng import make_rng
from .scratch import Scratch
from .state import Picture, ScenarioBatch, Traffic

AUTORESET_MODES = ("next_step", "same_step", "disabled")


class _LimitRows:
    """Slot rows ``slots`` of copy ``b`` of a :class:`BatchLimits`, duck-typed as AircraftLimits (K,)."""

    def __init__(self, lim: Any, b: int, slots: np.ndarray) -> None:
        for name in ("u_min", "u_max", "u_desired", "omega_max", "climb_limit", "descent_limit", "radius"):
            setattr(self, name, getattr(lim, name)[b, slots])

#: ``StepOutput.outcome`` codes of the slots that ended on a step (0: still flying or not ended now).
OUTCOME_NAMES = {1: "arrived", 2: "collision", 3: "left_workspace", 4: "truncated"}
ARRIVED, COLLISION, LEFT_WORKSPACE, TRUNCATED = 1, 2, 3, 4

_HISTORY_KEYS = ("t", "pos", "heading", "u", "w", "omega", "active")


@dataclass
class StepOutput:
    """What one :meth:`Simulator.step` returns (B copies, N slots).

    Attributes:
        obs: (B, N, obs_dim) float32 observations (after any autoreset: the new episode's).
        rewards: (B, N) float64, 0 for slots that were not flying.
        terminated: (B, N) bool, True only on the step a slot arrives, collides or leaves.
        truncated: (B, N) bool, True only on the step a slot is cut by the step limit.
        outcome: (B, N) int8, :data:`OUTCOME_NAMES` code of the slots that ended now, else 0.
        episode_over: (B,) bool, copies whose episode ended on this step.
        reset_now: (B,) bool, copies that were reset during this step (``next_step``: at its
            start, instead of stepping; ``same_step``: at its end).
        final_obs: (B, N, obs_dim) float32 or None: in ``same_step`` mode, the last
            observation of the copies that ended (rows of other copies are their current ones).
        episode_metrics: {copy index: EpisodeMetrics} of the copies whose episode ended now.
        end_obs: (B, N, obs_dim) float32 or None: timed traffic only, on a step where slots
            ended and new flights then entered: the observation before they entered, so the
            rows of the ended slots are their flights' last observations (a new flight may
            take a slot freed on the same step; ``obs`` then holds its first observation).
            None otherwise: the ended slots' last observations are their rows of ``obs``
            (of ``final_obs`` for copies reset by ``same_step``).
        flight: (B, N) int64 or None: timed traffic only, the flight flown in each slot during
            this step (-1: empty), so the flight of a slot that ended is ``flight[b, i]``.
    """

    obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    outcome: np.ndarray
    episode_over: np.ndarray
    reset_now: np.ndarray
    final_obs: np.ndarray | None
    episode_metrics: dict[int, EpisodeMetrics]
    end_obs: np.ndarray | None = None
    flight: np.ndarray | None = None

    def last_obs(self) -> np.ndarray:
        """(B, N, obs_dim): the rows of the slots that ended on this step are their last
        observations (``end_obs``, else ``final_obs``, else ``obs``); other rows are not meaningful."""
        if self.end_obs is not None:
            return self.end_obs
        return self.final_obs if self.final_obs is not None else self.obs


def _cnz(x: np.ndarray) -> int:
    """Number of True entries (``count_nonzero`` without an axis: much cheaper than ``any``/``all`` on small arrays)."""
    return np.count_nonzero(x)


def _norm3(v: np.ndarray) -> np.ndarray:
    """(...,) Euclidean norm of (..., 3) vectors: ``hypot(hypot(x, y), z)``, the step's own
    distance-to-goal formula (``hypot(|gxy - pxy|, gz - pz)``), so the first substep's
    progress is not off by rounding."""
    return np.hypot(np.hypot(v[..., 0], v[..., 1]), v[..., 2])


def _seed_list(seed: int | Sequence[int] | None, k: int) -> list[int | None]:
    """Per-copy seeds for ``k`` copies from None, an int (s + b) or a sequence of k ints."""
    from ..validation import SEED_RULE, InputError, require_seed

    if seed is None:
        return [None] * k
    if not isinstance(seed, (list, tuple, range, np.ndarray)) or (isinstance(seed, np.ndarray) and seed.ndim == 0):
        s = require_seed(seed.item() if isinstance(seed, np.ndarray) else seed)
        return [s + b for b in range(k)]
    seeds = list(seed)
    if len(seeds) != k:
        raise InputError("seed", f"seed must be {SEED_RULE}, got {len(seeds)} seeds for {k} copies")
    return [require_seed(s) for s in seeds]


class Simulator:
    """B copies of a scenario's traffic under model (1), stepped together.

    Args:
        scenario: a registered name, a JSON path or a :class:`Scenario` (every copy draws its
            own episodes from it with its own generator).
        num_envs: B >= 1.
        config: :class:`EnvConfig` (substeps, max_steps, observation and reward settings).
        scenario_options: family options (e.g. ``n_aircraft``).
        autoreset_mode: ``"next_step"``, ``"same_step"`` or ``"disabled"`` (module docstring).

    Attributes:
        traffic: the live :class:`Traffic` (B, N, ...): read it, do not write it.
        scenarios: the :class:`ScenarioBatch` of the current episodes.
        metrics: the :class:`~nfair_env.metrics.MetricsAccumulator` of the current episodes.
        rewards: the :class:`~nfair_env.sim.reward_model.RewardModel` (a
            :class:`~nfair_env.rewards.RewardAccumulator`): the reward terms of the last step.
        observation_model: the :class:`~nfair_env.sim.observation_model.ObservationModel`.
        np_random: list of the B generators.
        obs_dim: observation length.
        last_episode_metrics: list of the B last finished :class:`EpisodeMetrics` (None before one).
    """

    def __init__(
        self,
        scenario: str | Scenario = "paper5",
        num_envs: int = 1,
        config: EnvConfig | None = None,
        scenario_options: dict[str, Any] | None = None,
        autoreset_mode: str = "next_step",
    ) -> None:
        num_envs = require_int("num_envs", num_envs, min_value=1)
        if autoreset_mode not in AUTORESET_MODES:
            raise ValueError(f"autoreset_mode must be one of {AUTORESET_MODES}, got {autoreset_mode!r}")
        self.config = config if config is not None else EnvConfig()
        if not isinstance(self.config, EnvConfig):
            raise ValueError(f"config must be an EnvConfig, got {type(self.config).__name__}")
        self.num_envs = b = int(num_envs)
        self.autoreset_mode = autoreset_mode
        self.scenario_spec = scenario
        self.scenario_options = dict(scenario_options or {})
        template = make_scenario(scenario, make_rng(0), **self.scenario_options)
        self.template = template
        self.n_aircraft = n = template.n_slots
        #: timed traffic (flights enter at scheduled times into reused slots: flows)
        self.timed = template.is_timed
        self.flight_log: FlightLog | None = FlightLog(b, n) if self.timed else None
        self.dense = n <= DENSE_MAX_N
        self.np_random: list[np.random.Generator] = [make_rng(0) for _ in range(b)]
        self._seeded = np.zeros(b, bool)
        self.scenarios = ScenarioBatch(b, n, template.dt, template.units)
        self.scenarios.hold_time = float(template.dt) * self.config.substeps
        self.traffic = Traffic(
            pos=np.zeros((b, n, 3)), heading=np.zeros((b, n)), u=np.zeros((b, n)), w=np.zeros((b, n)),
            omega=np.zeros((b, n)), active=np.zeros((b, n), bool), goal=np.zeros((b, n, 3)),
            goal_heading=np.zeros((b, n)), time=np.zeros(b), steps=np.zeros(b, np.int64),
            age=np.zeros((b, n), np.int64),
        )
        self.metrics = MetricsAccumulator(b, n)
        self.rewards = RewardModel(b, n, self.config.weights)
        self.last_episode_metrics: list[EpisodeMetrics | None] = [None] * b
        self.max_steps_override: int | None = self.config.max_steps
        self._dist = np.zeros((b, n))
        self._pending_reset = np.zeros(b, bool)
        self._is_reset = False
        self._record = bool(self.config.record_history)
        self._history_keys = _HISTORY_KEYS + (("flight",) if self.timed else ())
        self._hist: list[dict[str, list]] = [{k: [] for k in self._history_keys} for _ in range(b)]
        # per-copy constants derived from the scenarios (filled by _install; the observation and
        # reward models hold their own)
        self._level_tol = np.zeros((b, n))
        self._act_base = np.zeros((b, n, 3))
        self._act_hi = np.zeros((b, n, 3))
        self._act_lo = np.zeros((b, n, 3))
        self._lim_lo = np.zeros((b, n, 3))
        self._lim_hi = np.zeros((b, n, 3))
        self._contact_in_zone = False
        self._contact_in_zone_b = np.zeros(b, bool)
        if self.dense:
            self._diag_inf = np.where(np.eye(n, dtype=bool), np.inf, 0.0)
            self._pair_sh = np.ones((b, n, n))
            self._pair_sv = np.ones((b, n, n))
            self._pair_contact = np.zeros((b, n, n))
            self._not_self = ~np.eye(n, dtype=bool)
        self._rel: tuple | None = None
        self._scratch = Scratch()
        # complex views of the (never reallocated) position and goal arrays
        self._pxy = self.traffic.pos[..., :2].view(np.complex128)[..., 0]
        self._pz = self.traffic.pos[..., 2]
        self._gxy = self.traffic.goal[..., :2].view(np.complex128)[..., 0]
        self._gz = self.traffic.goal[..., 2]
        self.observation_model = ObservationModel(
            b, n, self.config.n_neighbours, float(self.config.obs_clip), self.dense,
            self._pair_sh if self.dense else None, self._pair_sv if self.dense else None, self._pxy, self._gxy,
            self._scratch)
        self.obs_dim = self.observation_model.obs_dim
        # per-copy constants broadcast to (B, N): same-shape operands take numpy's fast path
        self._arr_r = np.zeros((b, n))
        self._head_tol = np.zeros((b, n))
        self._ws_cxy = np.zeros((b, n), np.complex128)
        self._ws_cz = np.zeros((b, n))
        self._ws_r = np.ones((b, n))
        self._ws_zlo = np.full((b, n), -np.inf)
        self._ws_zhi = np.full((b, n), np.inf)
        self._ones = np.ones((b, n))
        self._ws_all_sphere = True
        self._ws_all_cylinder = False
        # the broadcast picture (None under perfect surveillance: policies read the truth)
        surv = self.config.surveillance
        self.picture: BroadcastPicture | None = None
        if not surv.is_perfect:
            if surv.needs_si and template.units != "si":
                raise ValueError(f"surveillance preset {surv.name!r} is in metres and seconds; scenario "
                                 f"{template.name!r} uses {template.units!r} units: give a SurveillanceConfig "
                                 "in its units instead")
            self.picture = BroadcastPicture(surv, b, n, template.dt)
            self.traffic.picture = Picture(self.picture.seen_pos, self.picture.seen_vel)

    # ------------------------------------------------------------------ properties
    @property
    def is_reset(self) -> bool:
        """True once :meth:`reset` has been called for every copy."""
        return self._is_reset

    def require_reset(self) -> None:
        if not self._is_reset:
            raise RuntimeError("call reset() before using the environment")

    def max_steps_of(self, b: int) -> int:
        """Copy ``b``'s truncation horizon in env steps."""
        return int(self.scenarios.max_steps[b])

    def set_max_steps(self, max_steps: int | None) -> None:
        """Override the truncation horizon (env steps) of the current and all later episodes.

        ``None`` restores the config's / scenarios' horizon from the next reset on.
        """
        max_steps = require_int("max_steps", max_steps, min_value=1, allow_none=True)
        self.max_steps_override = None if max_steps is None else int(max_steps)
        if max_steps is not None:
            self.scenarios.max_steps[:] = int(max_steps)

    # ------------------------------------------------------------------ reset
    def reset(
        self, seed: int | Sequence[int] | None = None, copies: Sequence[int] | np.ndarray | None = None
    ) -> np.ndarray:
        """Start new episodes in ``copies`` (default: all) and return the observations of all copies.

        Args:
            seed: None (continue each copy's generator; fresh entropy for a never-seeded
                copy), an int (copy b gets ``seed + b``, counted within ``copies``) or one
                int per reset copy.
            copies: indices or a (B,) bool mask of the copies to reset.

        Returns:
            (B, N, obs_dim) float32 observations.
        """
        idx = self.copy_indices(copies)
        if not self._is_reset and idx.size != self.num_envs:
            raise RuntimeError("the first reset() must reset every copy")
        for b, s in zip(idx.tolist(), _seed_list(seed, idx.size)):
            if s is not None or not self._seeded[b]:
                self.np_random[b] = make_rng(s)
                self._seeded[b] = True
                if self.picture is not None:
                    self.picture.seed_copy(b, s)
            sc = make_scenario(self.scenario_spec, self.np_random[b], **self.scenario_options)
            self._install(b, sc)
        self._start_episodes(idx)
        self._is_reset = True
        return self.observe()

    def schedule_reset(self, copies: Sequence[int] | np.ndarray) -> None:
        """Reset ``copies`` at the start of the next :meth:`step` instead of stepping them.

        This is the ``"next_step"`` autoreset for episodes that a view ends itself (e.g. the
        single-agent ownship env ends a copy's episode when its ownship ends, while its
        traffic may still fly): the next step resets those copies (continuing their
        generators), ignores their actions, and returns their new episode's first
        observation with reward 0 and ``terminated = truncated = False``
        (``StepOutput.reset_now`` marks them).

        Args:
            copies: indices or a (B,) bool mask.
        """
        self.require_reset()
        self._pending_reset[self.copy_indices(copies)] = True

    def copy_indices(self, copies: Sequence[int] | np.ndarray | None) -> np.ndarray:
        """(K,) int64 copy indices from None (all), indices or a (B,) bool mask (ValueError when out of range)."""
        if copies is None:
            return np.arange(self.num_envs)
        c = np.asarray(copies)
        if c.dtype == bool:
            if c.shape != (self.num_envs,):
                raise ValueError(f"a copy mask must have shape ({self.num_envs},), got {c.shape}")
            return np.flatnonzero(c)
        c = c.astype(np.int64).reshape(-1)
        if c.size and (c.min() < 0 or c.max() >= self.num_envs):
            raise ValueError(f"copy indices must lie in [0, {self.num_envs}), got {c.tolist()}")
        return c

    def _install(self, b: int, sc: Scenario) -> None:
        """Make ``sc`` copy ``b``'s scenario and derive its constants."""
        cfg = self.config
        if sc.is_timed != self.timed:
            raise ValueError(f"every episode of a simulator must be timed or untimed alike; scenario {sc.name!r} "
                             f"{'is' if sc.is_timed else 'is not'} timed")
        max_steps = self.max_steps_override or math.ceil(sc.max_steps / cfg.substeps)
        self.scenarios.set_copy(b, sc, cfg.sensing_radius, max_steps)
        ud = sc.limits.u_desired
        self._level_tol[b] = 1e-9 * float(np.max(ud))  # |w| below this is level flight
        self.observation_model.install_copy(b, sc)
        ws = sc.workspace
        self._arr_r[b] = sc.arrival_radius
        self._head_tol[b] = sc.arrival_heading_tol
        self._ws_cxy[b] = complex(ws.center[0], ws.center[1])
        self._ws_cz[b] = ws.center[2]
        self._ws_r[b] = ws.radius
        self._ws_zlo[b] = ws.z_min if ws.shape == "cylinder" else -np.inf
        self._ws_zhi[b] = ws.z_max if ws.shape == "cylinder" else np.inf
        sph = self.scenarios.ws_sphere
        self._ws_all_sphere = bool(sph.all())
        self._ws_all_cylinder = bool(not sph.any())
        if self.timed:
            self.flight_log.install(b, sc)
        self._slot_constants(b, np.arange(self.n_aircraft))

    def _slot_constants(self, b: int, slots: np.ndarray) -> None:
        """Per-slot constants of copy ``b``'s slots ``slots`` from the batch's slot rows."""
        sb = self.scenarios
        lim = sb.limits
        # action map a -> [u, alpha, omega] = base + a * (hi if a >= 0 else lo)  (dynamics.action_map_tables)
        rows = _LimitRows(lim, b, slots)
        self._act_base[b, slots], self._act_hi[b, slots], self._act_lo[b, slots] = action_map_tables(rows)
        # the limit test on the applied [u, alpha, omega] (dynamics.limit_tables)
        self._lim_lo[b, slots], self._lim_hi[b, slots] = limit_tables(rows)
        self.rewards.install_slots(b, slots, rows, sb.dt)
        self.observation_model.install_slots(b, slots, rows, float(sb.sensing_radius[b]))
        if self.dense:
            sh, sv, r = sb.sep_h[b], sb.sep_v[b], lim.radius[b]
            self._pair_sh[b] = pair_zone(sh[:, None], sh[None, :])
            self._pair_sv[b] = pair_zone(sv[:, None], sv[None, :])
            self._pair_contact[b] = r[:, None] + r[None, :]
            zone = np.minimum(self._pair_sh[b], self._pair_sv[b])
            self._contact_in_zone_b[b] = bool(np.all(self._pair_contact[b] <= zone))
            self._contact_in_zone = bool(self._contact_in_zone_b.all())

    def _start_episodes(self, idx: np.ndarray) -> None:
        """Initial state of the copies ``idx`` from their installed scenarios (vectorised)."""
        tr, sb = self.traffic, self.scenarios
        tr.pos[idx] = sb.start_pos[idx]
        tr.heading[idx] = wrap_angle(sb.start_heading[idx])
        tr.u[idx] = sb.limits.u_desired[idx]
        tr.w[idx] = 0.0
        tr.omega[idx] = 0.0
        tr.active[idx] = True
        tr.goal[idx] = sb.goal_pos[idx]
        tr.goal_heading[idx] = sb.goal_heading[idx]
        tr.time[idx] = 0.0
        tr.steps[idx] = 0
        tr.age[idx] = 0
        self._dist[idx] = _norm3(sb.goal_pos[idx] - sb.start_pos[idx])
        self.metrics.reset_copies(idx, sb.start_pos[idx], sb.limits.u_desired[idx])
        self.rewards.terms[idx] = 0.0
        self._pending_reset[idx] = False
        self._rel = None
        if self.timed:
            tr.active[idx] = False
            for b in idx.tolist():
                self._spawn_due(b)
        if self.picture is not None:
            self.picture.start(idx, tr.pos, tr.vel, tr.time)
        if self._record:
            for b in idx.tolist():
                self._hist[b] = {k: [] for k in self._history_keys}
                self._record_row(b)

    # ------------------------------------------------------------------ observe
    def observe(self) -> np.ndarray:
        """(B, N, obs_dim) float32 observations of the current state (layout: :mod:`nfair_env.observations`)."""
        rel = self._rel
        self._rel = None
        return self.observation_model.observe(self.traffic, self.scenarios, rel, self.picture)

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> StepOutput:
        """Advance every copy by one env step (``config.substeps`` substeps).

        Args:
            actions: (B, N, 3) finite actions in the action box (finite values outside it are
                clipped to it); rows of slots that are not flying are ignored.

        Returns:
            A :class:`StepOutput`.

        Raises:
            ValueError: wrong shape or non-finite values (nothing is changed).
            RuntimeError: before the first reset.
        """
        self.require_reset()
        a = require_action_values("actions", actions)
        if a.shape != (self.num_envs, self.n_aircraft, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.n_aircraft}, 3), got {a.shape}")
        if _cnz(np.isfinite(a)) != a.size:
            raise ValueError("actions must be finite (no NaN or inf)")
        return self.step_validated(a)

    def step_validated(self, a: np.ndarray) -> StepOutput:
        """:meth:`step` for a view that has already checked its actions: (B, N, 3) float64,
        finite (the view's own checks name its own arguments). The core's one public step."""
        reset_now = self._pending_reset.copy()
        stepping = None
        if _cnz(reset_now):
            idx = np.flatnonzero(reset_now)
            self.reset(copies=idx)
            stepping = ~reset_now
        flight = np.stack([self.flight_log.slot_flights(b) for b in range(self.num_envs)]) if self.timed else None
        was_active, terminated, truncated, outcome = self._advance(a, stepping)
        rewards = self.rewards.total()
        rewards *= was_active
        finished: dict[int, EpisodeMetrics] = {}
        pre_obs, placed = None, False
        if self.timed:
            over, pre_obs, placed = self._timed_step(outcome, stepping)
            for b in np.flatnonzero(over).tolist():
                finished[b] = self.last_episode_metrics[b] = self.episode_metrics(b)
        elif _cnz(outcome):
            over = np.logical_or.reduce(outcome > 0, axis=1) & ~np.logical_or.reduce(self.traffic.active, axis=1)
            for b in np.flatnonzero(over).tolist():  # only the copies that end now
                finished[b] = self.last_episode_metrics[b] = self.metrics.finish(b)
        else:
            over = np.zeros(self.num_envs, bool)
        if pre_obs is not None and not placed:  # slots ended, no flight entered: nothing changed since
            obs, end_obs = pre_obs, None
        else:
            obs, end_obs = self.observe(), pre_obs
        final_obs = None
        if finished:
            if self.autoreset_mode == "next_step":
                self._pending_reset |= over
            elif self.autoreset_mode == "same_step":
                final_obs = obs
                obs = self.reset(copies=np.flatnonzero(over))
                reset_now = reset_now | over
        return StepOutput(obs, rewards, terminated, truncated, outcome, over, reset_now, final_obs, finished, end_obs,
                          flight)

    def _advance(self, actions: np.ndarray, stepping: np.ndarray | None):
        """Dynamics, proximity, rewards, terminations and metrics of one env step.

        Written for few, large numpy calls: the controls are held over the substeps, so
        everything that depends on them alone (chord length, climb, effort, limit checks,
        the motion integrals' rates) is computed once per step (:meth:`_hold_controls`), and
        the per-substep sums (distance closed, substeps flown) become reward terms
        (:class:`~nfair_env.sim.reward_model.RewardModel`) and metrics once at the end.
        Horizontal positions are handled as complex numbers ``x + iy`` (views of tr.pos).
        """
        tr, sb, mt, rw = self.traffic, self.scenarios, self.metrics, self.rewards
        fly = tr.active.copy() if stepping is None else tr.active & stepping[:, None]
        was_active = fly.copy()
        all_active = _cnz(fly) == fly.size
        b_, n = fly.shape
        dt = sb.dt
        u, w, effort, viol, rates, chord, half, dz = self._hold_controls(actions, fly, all_active, stepping)
        # ---- substeps
        rw.clear()
        outcome = np.zeros((b_, n), dtype=np.int8)
        closed_sum = np.zeros((b_, n))
        n_fly = None if all_active else np.zeros((b_, n))
        n_alive = np.zeros(b_, np.int64)
        k_done = 0
        pxy, pz, gxy, gz = self._pxy, self._pz, self._gxy, self._gz
        for _ in range(self.config.substeps):
            # model (1), exact: the chord of the arc along the mid-step heading (nfair_env.dynamics)
            if all_active:
                tr.heading = advance_on_arc(pxy, tr.heading, chord, half)
                pz += dz
                n_alive += 1
                k_done += 1
                tr.time += dt
            else:
                alive = np.logical_or.reduce(fly, axis=1)
                if not _cnz(alive):
                    break
                ffly = fly.astype(np.float64)
                new_heading = advance_on_arc(pxy, tr.heading, chord * ffly, half)
                pz += dz * ffly
                tr.heading = np.where(fly, new_heading, tr.heading)
                n_alive += alive
                n_fly += ffly
                tr.time += dt * alive
            d_now = np.hypot(np.abs(gxy - pxy), gz - pz)
            closed_sum += self._dist - d_now  # 0 for aircraft that did not move
            self._dist = d_now
            if self.dense:
                los_any, collided, n_coll = self._proximity_dense(fly, all_active, dt)
            else:
                los_any, collided, n_coll = self._proximity_sparse(fly, dt)
            if los_any is not None:
                rw.add_los(los_any)
            ended = self._end_substep(d_now, fly, collided, n_coll, outcome)
            if ended is not None:
                if all_active:  # from now on, count the substeps flown per slot
                    n_fly = np.full((b_, n), float(k_done))
                    all_active = False
                fly = fly & ~ended
                tr.active = tr.active & ~ended
            if self.picture is not None:
                self.picture.substep(tr.pos, tr.heading, u, w, tr.time, fly)
            if self._record:
                for b in np.flatnonzero(np.logical_or.reduce(was_active, axis=1)).tolist():
                    self._record_row(b)
        if self.picture is not None:
            self.picture.finish(tr.time)
        # ---- the step's sums -> reward terms and metrics
        if n_fly is None:
            n_fly = float(k_done) if stepping is None else float(k_done) * was_active
        rw.finish_step(closed_sum, rates[..., 0], n_fly, effort)
        mt.motion += rates * (n_fly[..., None] if isinstance(n_fly, np.ndarray) else n_fly)
        if viol is not None:
            mt.limit_violations += np.add.reduce(viol & was_active, axis=1) * n_alive
        mt.steps += n_alive
        mt.time[:] = tr.time
        truncated = self._count_step(fly, outcome, stepping)
        return was_active, was_active & ~fly, truncated, outcome

    def _hold_controls(self, actions: np.ndarray, fly: np.ndarray, all_active: bool, stepping: np.ndarray | None):
        """Map the actions onto the controls held over the step, and what they fix for the whole step.

        Sets ``traffic.u, w, omega``. Returns u, w (B, N); effort (B, N) per substep; viol (B, N)
        bool slots breaking a limit, or None; rates (B, N, 6) per substep flown: 3D path, time,
        level time, effort integrands |u - u_d|, |w|, |omega| (times dt); chord, half (B, N),
        the arc's chord and half turn per substep (:func:`~nfair_env.dynamics.arc_chord`); dz (B, N).
        """
        tr, dt = self.traffic, self.scenarios.dt
        # ---- action map (nfair_env.dynamics, on the packed (B, N, 3) array with the cached tables)
        phys = apply_action_map(actions, self._act_base, self._act_hi, self._act_lo)  # [u, alpha, omega]
        if not all_active:
            phys *= fly[..., None]
        u, alpha, om = phys[..., 0], phys[..., 1], phys[..., 2]
        w = np.tan(alpha)
        w *= np.abs(u)
        if stepping is not None:  # copies reset at the start of this step keep their initial controls
            held = ~stepping[:, None]
            u, w, om = np.where(held, tr.u, u), np.where(held, tr.w, w), np.where(held, tr.omega, om)
        tr.u, tr.w, tr.omega = u, w, om
        # ---- what the held controls fix for the whole step
        dev = np.abs(phys - self._act_base)  # |u - u_d|, |alpha|, |omega|
        effort = self.rewards.effort(dev)
        viol = limit_mask(phys, self._lim_lo, self._lim_hi)
        viol = np.logical_or.reduce(viol, axis=2) if _cnz(viol) else None  # None: no limit broken
        aw = np.abs(w)
        dev[..., 1] = aw  # now |u - u_d|, |w|, |omega|: the effort integrands
        rates = np.empty(fly.shape + (6,))  # per substep flown: path, time, level time, effort (3)
        speed3 = np.hypot(u, w, out=rates[..., 0])
        speed3 *= dt
        rates[..., 1] = dt
        np.multiply(aw <= self._level_tol, dt, out=rates[..., 2])
        np.multiply(dev, dt, out=rates[..., 3:6])
        chord, half = arc_chord(u, om, dt, self._ones)
        return u, w, effort, viol, rates, chord, half, w * dt

    def _end_substep(self, d_now: np.ndarray, fly: np.ndarray, collided: np.ndarray | None,
                     n_coll: np.ndarray | None, outcome: np.ndarray) -> np.ndarray | None:
        """The ends of one substep: arrivals, collisions, leaving the workspace.

        Writes their ``outcome`` codes, reward terms and metrics. Returns the (B, N) bool mask of
        the slots that ended, or None when none did.
        """
        tr, mt = self.traffic, self.metrics
        near = d_now <= self._arr_r
        if _cnz(near):
            herr = np.abs((tr.heading - tr.goal_heading + np.pi) % (2.0 * np.pi) - np.pi)
            arrived = near & (herr <= self._head_tol) & fly
        else:
            arrived = None
        out = self._outside()
        left = (out & fly) if _cnz(out) else None
        if collided is not None:
            mt.collisions += n_coll
            if arrived is not None:
                arrived &= ~collided
            if left is not None:
                left &= ~collided
        if left is not None and arrived is not None:
            left &= ~arrived
        if arrived is None and left is None and collided is None:
            return None
        self.rewards.add_ends(collided, arrived, left)
        ended = np.zeros(fly.shape, bool)
        if collided is not None:
            ended |= collided
            outcome[collided] = COLLISION
            mt.collided |= collided
        if arrived is not None:
            ended |= arrived
            outcome[arrived] = ARRIVED
            mt.arrived |= arrived
            mt.arrival_time[arrived] = np.broadcast_to(tr.time[:, None], arrived.shape)[arrived]
            mt.arrival_pos[arrived] = tr.pos[arrived]
        if left is not None:
            ended |= left
            outcome[left] = LEFT_WORKSPACE
            mt.left |= left
        return ended if _cnz(ended) else None

    def _count_step(self, fly: np.ndarray, outcome: np.ndarray, stepping: np.ndarray | None) -> np.ndarray:
        """Count the step (clock of steps, aircraft ages) and truncate the copies at their horizon.

        Returns the (B, N) bool mask of the slots truncated now (their ``outcome`` is set).
        """
        tr, sb = self.traffic, self.scenarios
        if stepping is None:
            tr.steps += 1
            tr.age += 1
        else:
            tr.steps += stepping
            tr.age += stepping[:, None]
        over = tr.steps >= sb.max_steps
        if _cnz(over):
            over &= np.logical_or.reduce(fly, axis=1)
            if stepping is not None:
                over &= stepping
        if not _cnz(over):
            return np.zeros(fly.shape, bool)
        truncated = fly & over[:, None]
        outcome[truncated] = TRUNCATED
        tr.active = tr.active & ~truncated
        return truncated

    def _proximity_dense(self, fly: np.ndarray, all_active: bool, dt: float):
        """One substep of pairwise work on (B, N, N) matrices: LoS, collisions, separation metrics.

        Horizontal relative positions are complex numbers ``(x_j - x_i) + i (y_j - y_i)``
        (``abs`` is ``hypot``), which halves the calls. Leaves the geometry in ``self._rel`` =
        (rxy complex, rz, dh, s), each (B, N, N), for the observations.
        """
        pos = self.traffic.pos
        pxy = pos[..., :2].view(np.complex128)[..., 0]
        pz = pos[..., 2]
        w = self._scratch
        shape = self._pair_sh.shape
        rxy = np.subtract(pxy[:, None, :], pxy[:, :, None], out=w.get("rxy", shape, np.complex128))  # q_j - q_i
        rz = np.subtract(pz[:, None, :], pz[:, :, None], out=w.get("rz", shape))
        dh = np.abs(rxy, out=w.get("dh", shape))
        s = normalised_separation(dh, rz, self._pair_sh, self._pair_sv, out=w.get("s", shape), work=w.get("sm", shape))
        b = shape[0]
        sm = w.get("sm", shape)
        if all_active:
            ok = None
            np.add(s, self._diag_inf, out=sm)
        else:
            ok = np.logical_and(fly[:, :, None], fly[:, None, :], out=w.get("ok", shape, bool))
            ok &= self._not_self
            sm.fill(np.inf)
            np.copyto(sm, s, where=ok)
        self._rel = (rxy, rz, dh, s)
        smin = np.minimum.reduce(sm.reshape(b, -1), axis=1)
        if _cnz(in_los(smin)):
            los = in_los(sm)
            self.metrics.add_separation_dense(smin, los, dt)
            los_any = np.logical_or.reduce(los, axis=2)
        else:
            self.metrics.add_separation_dense(smin, None, dt)
            los_any = None
        if self._contact_in_zone and los_any is None:
            return None, None, None  # a collision would be a LoS: none this substep
        coll = in_collision(dh, rz, self._pair_contact)
        coll &= self._not_self if ok is None else ok
        if not _cnz(coll):
            return los_any, None, None
        n_coll_b = np.add.reduce(coll.reshape(b, -1), axis=1) // 2
        return los_any, np.logical_or.reduce(coll, axis=2), n_coll_b

    def _proximity_sparse(self, fly: np.ndarray, dt: float):
        """One substep of pairwise work with a spatial index per copy (N > DENSE_MAX_N)."""
        from ..conflicts import collisions, pair_separation

        tr, sb, mt = self.traffic, self.scenarios, self.metrics
        b_, n = fly.shape
        in_los_any = np.zeros((b_, n), bool)
        collided = np.zeros((b_, n), bool)
        n_coll = np.zeros(b_, np.int64)
        for b in range(b_):  # per copy: one spatial index each
            act = np.flatnonzero(fly[b])
            if act.size == 0:
                continue
            pos = tr.pos[b, act]
            sep = pair_separation(pos, sb.sep_h[b, act], sb.sep_v[b, act], SEPARATION_CAP)
            pi, pj = act[sep.pairs[:, 0]], act[sep.pairs[:, 1]]
            mt.add_separation_sparse(b, pi, pj, sep.norm_sep, dt)
            los = in_los(sep.norm_sep)
            in_los_any[b, pi[los]] = True
            in_los_any[b, pj[los]] = True
            cp = act[collisions(pos, sb.limits.radius[b, act])]
            if cp.size:
                collided[b, cp.ravel()] = True
                n_coll[b] = cp.shape[0]
        if n_coll.any():
            return in_los_any, collided, n_coll
        return in_los_any, None, None

    # ------------------------------------------------------------------ timed traffic
    def _timed_step(self, outcome: np.ndarray, stepping: np.ndarray | None):
        """After a step of timed traffic: record ended flights, count pair events, let due
        flights enter.

        Returns:
            over: (B,) the copies whose episode is over (horizon reached, or every flight has
            entered and ended); pre_obs: the observation before any flight entered when slots
            ended and some copy had flights due (else None); placed: whether any flight entered.
        """
        tr, sb, mt, log = self.traffic, self.scenarios, self.metrics, self.flight_log
        hold = sb.hold_time
        step_b = np.ones(self.num_envs, bool) if stepping is None else stepping
        # the clock runs whether or not an aircraft flies
        tr.time[step_b] = tr.steps[step_b] * hold
        mt.time[:] = tr.time
        ended_b = np.flatnonzero(np.logical_or.reduce(outcome > 0, axis=1))
        for b in ended_b.tolist():
            slots = np.flatnonzero(outcome[b] > 0)
            end_pos = np.where((outcome[b, slots] == ARRIVED)[:, None], mt.arrival_pos[b, slots], tr.pos[b, slots])
            straight = _norm3(end_pos - mt.start[b, slots])
            log.ended(b, slots, outcome[b, slots], float(tr.time[b]), mt.path_length[b, slots].copy(), straight)
        vel = tr.vel
        horizon = tr.steps >= sb.max_steps
        spawn_b = []
        for b in np.flatnonzero(step_b).tolist():
            sc = sb.scenarios[b]
            act = np.flatnonzero(tr.active[b])
            log.record_pairs(b, float(tr.time[b]), hold, tr.pos[b], vel[b], act, sb.sep_h[b], sb.sep_v[b],
                             float(sb.lookahead[b]), sc.flow)
            if not horizon[b] and (log.next_due[b] <= tr.time[b] or log.copies[b].waiting):
                spawn_b.append(b)
        # the ended slots' last observations, taken before a new flight may reuse their slot
        pre_obs = self.observe() if ended_b.size and spawn_b else None
        placed = False
        for b in spawn_b:
            placed |= self._spawn_due(b)
        over = step_b & (horizon | np.array([not tr.active[b].any() and not log.copies[b].pending
                                             for b in range(self.num_envs)]))
        return over, pre_obs, placed

    def _spawn_due(self, b: int) -> bool:
        """Let copy ``b``'s due flights enter, in order, each into a free slot and only where its
        entry point is outside every airborne aircraft's protected zone (else it waits); True
        when a flight entered."""
        tr, sb, log = self.traffic, self.scenarios, self.flight_log
        t = float(tr.time[b])
        due = log.due(b, t)
        if not due:
            return False
        sc = sb.scenarios[b]
        clog = log.copies[b]
        placed_f: list[int] = []
        placed_s: list[int] = []
        free = np.flatnonzero(~tr.active[b]).tolist()
        busy = np.flatnonzero(tr.active[b])
        pos = tr.pos[b, busy]
        sh, sv = sb.sep_h[b, busy], sb.sep_v[b, busy]
        for f in list(due):
            p = sc.start_pos[f]
            if busy.size or placed_f:
                d = pos - p
                s = offset_separation(d, pair_zone(sh, sc.sep_h[f]), pair_zone(sv, sc.sep_v[f]))
                if s.size and in_los(float(s.min())):
                    continue  # its entry is inside a protected zone: it waits
            if not free:
                if not clog.capacity_waited[f]:
                    clog.capacity_waited[f] = True
                    clog.capacity_waits += 1
                continue
            slot = free.pop(0)
            placed_f.append(f)
            placed_s.append(slot)
            due.remove(f)
            pos = np.vstack([pos, p[None, :]])
            sh = np.append(sh, sc.sep_h[f])
            sv = np.append(sv, sc.sep_v[f])
        if placed_f:
            self._place(b, np.asarray(placed_s), np.asarray(placed_f), t)
        return bool(placed_f)

    def _place(self, b: int, slots: np.ndarray, flights: np.ndarray, t: float) -> None:
        """Put flights ``flights`` (K,) of copy ``b``'s timed scenario into ``slots`` (K,) at time ``t``."""
        tr, sb, mt = self.traffic, self.scenarios, self.metrics
        sc = sb.scenarios[b]
        changed = not (np.array_equal(sb.limits.u_desired[b, slots], sc.limits.u_desired[flights])
                       and all(np.array_equal(getattr(sb.limits, k)[b, slots], getattr(sc.limits, k)[flights])
                               for k in ("u_min", "u_max", "omega_max", "climb_limit", "descent_limit", "radius"))
                       and np.array_equal(sb.sep_h[b, slots], sc.sep_h[flights])
                       and np.array_equal(sb.sep_v[b, slots], sc.sep_v[flights]))
        sb.set_slots(b, slots, sc, flights)
        if changed:
            self._slot_constants(b, slots)
            sb.scenario_id[b] += 1  # per-slot limits changed: policies rebuild their copy constants
        start = sc.start_pos[flights]
        tr.pos[b, slots] = start
        tr.heading[b, slots] = wrap_angle(sc.start_heading[flights])
        tr.u[b, slots] = sc.limits.u_desired[flights]
        tr.w[b, slots] = 0.0
        tr.omega[b, slots] = 0.0
        tr.active[b, slots] = True
        tr.goal[b, slots] = sc.goal_pos[flights]
        tr.goal_heading[b, slots] = sc.goal_heading[flights]
        tr.age[b, slots] = 0
        self._dist[b, slots] = _norm3(sc.goal_pos[flights] - start)
        mt.start[b, slots] = start
        mt.u_desired[b, slots] = sc.limits.u_desired[flights]
        mt.motion[b, slots] = 0.0
        mt.arrival_pos[b, slots] = np.nan
        mt.arrival_time[b, slots] = np.nan
        for a in (mt.arrived, mt.collided, mt.left):
            a[b, slots] = False
        mt.los_prev[b, slots, :] = False
        mt.los_prev[b, :, slots] = False
        for f, slot in zip(flights.tolist(), slots.tolist()):
            self.flight_log.entered(b, f, slot, t, sb.hold_time)
        self._rel = None
        if self.picture is not None:
            m = np.zeros(tr.active.shape, bool)
            m[b, slots] = True
            self.picture.spawn(m, tr.pos, tr.vel, tr.time)

    def _outside(self) -> np.ndarray:
        """(B, N) bool: aircraft outside their copy's workspace (sphere or cylinder; boundary is inside)."""
        dh = np.abs(self._pxy - self._ws_cxy)
        if self._ws_all_sphere:
            return np.hypot(dh, self._pz - self._ws_cz) > self._ws_r
        if self._ws_all_cylinder:
            pz = self._pz
            return (dh > self._ws_r) | (pz < self._ws_zlo) | (pz > self._ws_zhi)
        sph = np.hypot(dh, self._pz - self._ws_cz) > self._ws_r
        cyl = (dh > self._ws_r) | (self._pz < self._ws_zlo) | (self._pz > self._ws_zhi)
        return np.where(self.scenarios.ws_sphere[:, None], sph, cyl)

    # ------------------------------------------------------------------ history
    def _record_row(self, b: int) -> None:
        tr, h = self.traffic, self._hist[b]
        h["t"].append(float(tr.time[b]))
        h["pos"].append(tr.pos[b].copy())
        h["heading"].append(tr.heading[b].copy())
        h["u"].append(tr.u[b].copy())
        h["w"].append(tr.w[b].copy())
        h["omega"].append(tr.omega[b].copy())
        h["active"].append(tr.active[b].copy())
        if self.timed:
            h["flight"].append(np.where(tr.active[b], self.flight_log.slot_flights(b), -1))

    def history(self, b: int = 0) -> dict[str, np.ndarray]:
        """Copy ``b``'s recorded trajectory of the current episode (``record_history``).

        Keys: t (T,), pos (T, N, 3), heading (T, N), u, w, omega (T, N) (controls applied over
        the substep ending at t), active (T, N); for timed traffic also flight (T, N) int64,
        the flight flying in each slot (-1: empty). Row 0 is the initial state.
        """
        if not self._record:
            raise ValueError("history is only recorded with EnvConfig(record_history=True) or a render mode")
        self.require_reset()
        return {k: np.asarray(v) for k, v in self._hist[b].items()}

    def enable_history(self) -> None:
        """Record trajectories from the next reset on (used by render modes)."""
        self._record = True

    # ------------------------------------------------------------------ scoring
    def episode_metrics(self, b: int = 0) -> EpisodeMetrics:
        """Copy ``b``'s scores of the current episode so far (final once its aircraft have all ended).

        For timed traffic the per-slot lists describe each slot's last flight, and
        ``EpisodeMetrics.flow`` holds the per-flight records and the flow metrics
        (:meth:`nfair_env.sim.flights.FlightLog.summary`).
        """
        self.require_reset()
        em = self.metrics.finish(int(b))
        if self.timed:
            sc = self.scenarios.scenarios[int(b)]
            em = dataclasses.replace(em, flow=self.flight_log.summary(int(b), sc, int(self.metrics.collisions[b])))
        return em

    def reward_breakdown(self, b: int, slot: int) -> dict[str, float]:
        """Unweighted reward terms of slot ``slot`` of copy ``b`` over the last step."""
        return self.rewards.breakdown(b, slot)

    # ------------------------------------------------------------------ respawn
    def respawn(self, mask: np.ndarray, max_tries: int = 50) -> np.ndarray:
        """Put new aircraft into finished slots (continuous traffic for training).

        Each new aircraft flies its slot's original route rotated about the workspace's
        vertical axis by a random angle (so it stays inside a sphere/cylinder workspace),
        the first of ``max_tries`` angles (drawn at once from the copy's generator) that
        starts it with normalised separation >= 2 from every flying aircraft of its copy;
        slots of one copy are filled in slot order, each seeing the ones placed before it.
        Where no angle works the slot stays empty. Episode metrics are not meaningful once
        aircraft have been respawned.

        Args:
            mask: (B, N) bool, the slots to fill (all must be inactive).

        Returns:
            (B, N) bool, True where an aircraft was placed.
        """
        self.require_reset()
        if self.timed:
            raise ValueError("respawn() does not apply to timed traffic (flows): its flights enter on their schedule")
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.num_envs, self.n_aircraft):
            raise ValueError(f"mask must have shape ({self.num_envs}, {self.n_aircraft}), got {m.shape}")
        tr, sb = self.traffic, self.scenarios
        if (m & tr.active).any():
            b, i = np.argwhere(m & tr.active)[0]
            raise ValueError(f"slot {i} of copy {b} is still active")
        placed = np.zeros_like(m)
        for b in np.flatnonzero(m.any(axis=1)).tolist():  # copies with slots to fill
            sc = sb.scenarios[b]
            centre = sb.ws_center[b]
            angles = self.np_random[b].uniform(-np.pi, np.pi, (int(m[b].sum()), max_tries))
            c, s = np.cos(angles), np.sin(angles)
            for row, i in enumerate(np.flatnonzero(m[b]).tolist()):  # the few slots that ended
                rs = sc.start_pos[i] - centre
                rg = sc.goal_pos[i] - centre
                cr, sr = c[row], s[row]
                start = centre + np.stack([cr * rs[0] - sr * rs[1], sr * rs[0] + cr * rs[1],
                                           np.full(max_tries, rs[2])], axis=-1)
                goal = centre + np.stack([cr * rg[0] - sr * rg[1], sr * rg[0] + cr * rg[1],
                                          np.full(max_tries, rg[2])], axis=-1)
                others = np.flatnonzero(tr.active[b])
                d = tr.pos[b, others][None, :, :] - start[:, None, :]
                sep = offset_separation(d, pair_zone(sc.sep_h[i], sc.sep_h[others]),
                                        pair_zone(sc.sep_v[i], sc.sep_v[others]))
                ok = (sep >= 2.0).all(axis=1) & sc.workspace.contains(start) & sc.workspace.contains(goal)
                if not ok.any():
                    continue
                k = int(np.argmax(ok))
                ang = float(angles[row, k])
                tr.pos[b, i], tr.goal[b, i] = start[k], goal[k]
                tr.heading[b, i] = wrap_angle(sc.start_heading[i] + ang)
                tr.goal_heading[b, i] = wrap_angle(sc.goal_heading[i] + ang)
                tr.u[b, i], tr.w[b, i], tr.omega[b, i] = sc.limits.u_desired[i], 0.0, 0.0
                tr.active[b, i] = True
                tr.age[b, i] = 0
                self._dist[b, i] = _norm3(goal[k] - start[k])
                self.metrics.start[b, i] = start[k]
                placed[b, i] = True
        self._rel = None
        if self.picture is not None and placed.any():
            self.picture.spawn(placed, tr.pos, tr.vel, tr.time)
        return placed
