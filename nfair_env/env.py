"""The PettingZoo parallel environment (the only PettingZoo-aware module)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .config import EnvConfig
from .dynamics import actions_to_controls, limit_violations, step_dynamics, wrap_angle
from .global_state import global_state, state_space
from .metrics import SEPARATION_CAP, EpisodeMetrics, MetricsAccumulator
from .observations import build_observations, observation_size
from .rewards import RewardAccumulator
from .scenarios import Scenario, make_scenario
from .state import TrafficState

#: Above this many aircraft, pairwise work uses the spatial-index routines of ``conflicts``.
DENSE_MAX_N = 64


class NfairParallelEnv(ParallelEnv):
    """Aircraft in 3D under model (1) of the seed paper, as a PettingZoo ``ParallelEnv``.

    **Agents**: ``aircraft_0 ... aircraft_{N-1}``, one per scenario aircraft; an aircraft
    leaves ``env.agents`` when it terminates or is truncated.

    **Dynamics**: model (1) (``x' = u cos phi, y' = u sin phi, z' = w, phi' = omega``),
    integrated exactly over each substep ``scenario.dt`` with the controls held; one env step
    is ``config.substeps`` substeps. Limits hold for every action: u in [u_min, u_max],
    |omega| <= omega_max, flight-path angle atan(w/|u|) in [alpha_D, alpha_C].

    **Action space** (per agent): ``Box(-1, 1, (3,), float32)``, mapped onto the feasible
    controls by :func:`nfair_env.dynamics.actions_to_controls` (a0 -> u through u_d at 0,
    a1 -> flight-path angle, level at 0, a2 -> omega / omega_max). Finite values outside
    the box are clipped to it. ``step`` needs an action for every flying agent; entries
    for agents that have already finished are **ignored** (their values are not looked
    at), as TorchRL, RLlib and AgileRL send actions for every possible agent. Unknown
    agent names, a missing flying agent, wrong shapes, NaN or inf raise ``ValueError``.
    ``EnvConfig(strict_actions=True)`` also rejects entries for finished agents (the
    dict keys must be exactly ``env.agents``).

    **Fixed agent count** (``EnvConfig(keep_finished_agents=True)``): finished aircraft
    stay in ``env.agents`` until every aircraft has ended; each is frozen where it ended,
    gets the observation of its last step, reward 0, its termination/truncation flag
    stays True, and ``infos[agent]["active"]`` is False (True while it flies). This leaves
    PettingZoo's contract (finished agents leave ``agents``), so it is off by default.

    **Global state** (for centralised critics): :meth:`state` and :attr:`state_space`,
    ``(N * 13,)`` float32, layout and normalisation in :mod:`nfair_env.global_state`.

    **Observation space** (per agent): ``Box(-obs_clip, obs_clip, (13 + 8K,), float32)``;
    layout in :mod:`nfair_env.observations` (own state relative to the goal in the heading
    frame, speeds, limits, K nearest neighbours within the sensing radius with a mask).

    **Reward**: weighted sum of the named terms of :mod:`nfair_env.rewards` (progress,
    los, collision, arrival, control_effort, time, left_workspace, detour), summed over substeps.

    **Termination** (per aircraft): arrival (within ``scenario.arrival_radius`` of the goal,
    heading within ``scenario.arrival_heading_tol``), collision (3D distance < r_i + r_j;
    both aircraft), or leaving the workspace. **Truncation**: all remaining aircraft at
    ``max_steps`` env steps (``config.max_steps`` or ``ceil(scenario.max_steps / substeps)``).

    **Infos**: per agent ``{}`` while flying; on its last step ``outcome`` ("arrived",
    "collision", "left_workspace", "truncated"), ``reward_terms`` and, when the episode
    ends, ``episode_metrics`` (the dict of :meth:`episode_metrics`).

    **Scoring**: :meth:`episode_metrics` (an :class:`~nfair_env.metrics.EpisodeMetrics`),
    computed at every substep from the trajectories.

    **Rendering**: ``render_mode="rgb_array"`` returns an HxWx3 uint8 frame (top and side
    views), ``"human"`` shows it in a matplotlib window.

    Version: ``nfair_v0``.
    """

    metadata = {"name": "nfair_v0", "render_modes": ["human", "rgb_array"], "render_fps": 10, "is_parallelizable": True}

    def __init__(
        self,
        scenario: str | Scenario = "paper5",
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        scenario_options: dict[str, Any] | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.config = config if config is not None else EnvConfig()
        if not isinstance(self.config, EnvConfig):
            raise ValueError(f"config must be an EnvConfig, got {type(self.config).__name__}")
        self.render_mode = render_mode
        self.scenario_spec = scenario
        self.scenario_options = dict(scenario_options or {})
        self.np_random, _ = seeding.np_random(0)
        self._seeded = False
        self.scenario: Scenario = make_scenario(scenario, self.np_random, **self.scenario_options)
        n = self.scenario.n_aircraft
        self.possible_agents = [f"aircraft_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        k = self.config.n_neighbours
        clip = float(self.config.obs_clip)
        # One space instance per agent, so seeding one agent's space does not seed another's.
        self.observation_spaces = {
            a: spaces.Box(-clip, clip, (observation_size(k),), np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (3,), np.float32) for a in self.possible_agents}
        self.state_space = state_space(n)
        self._record = self.config.record_history or render_mode is not None
        self.agents: list[str] = []
        self._state: TrafficState | None = None
        self._fig = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def agent_index(self, agent: str) -> int:
        """Slot index of ``agent`` (raises ValueError for an unknown name)."""
        try:
            return self._index[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are aircraft_0 ... aircraft_{len(self._index) - 1}") from None

    # ------------------------------------------------------------------ state
    @property
    def traffic(self) -> TrafficState:
        """A read-only copy of the current traffic (positions, headings, controls, goals, active)."""
        self._require_reset()
        return self._state.read_only()

    @property
    def n_slots(self) -> int:
        return len(self.possible_agents)

    @property
    def history(self) -> dict[str, np.ndarray]:
        """Recorded trajectory (``record_history`` or a render mode): arrays stacked over substeps.

        Keys: t (T,), pos (T, N, 3), heading (T, N), u, w, omega (T, N) (controls applied
        over the substep ending at t), active (T, N). Row 0 is the initial state.
        """
        if not self._record:
            raise ValueError("history is only recorded with EnvConfig(record_history=True) or a render mode")
        self._require_reset()
        return {k: np.asarray(v) for k, v in self._hist.items()}

    def _require_reset(self) -> None:
        if self._state is None:
            raise RuntimeError("call reset() before using the environment")

    def state(self) -> np.ndarray:
        """Global state ``(N * 13,)`` float32 for centralised critics (see :mod:`nfair_env.global_state`)."""
        self._require_reset()
        st, sc = self._state, self.scenario
        ws = sc.workspace
        cyl = ws.shape == "cylinder"
        return global_state(
            st.pos[None], st.heading[None], st.u[None], st.w[None], st.goal[None], st.goal_heading[None],
            st.active[None], sc.limits.u_desired[None], np.asarray(ws.center, float)[None],
            np.array([ws.radius], float), np.array([not cyl]), np.array([ws.z_min if cyl else -np.inf]),
            np.array([ws.z_max if cyl else np.inf]),
        )[0]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or not self._seeded:
            self.np_random, _ = seeding.np_random(seed)
            self._seeded = True
        sc = make_scenario(self.scenario_spec, self.np_random, **self.scenario_options)
        if sc.n_aircraft != self.n_slots:
            raise ValueError(f"scenario changed its number of aircraft from {self.n_slots} to {sc.n_aircraft}")
        self.scenario = sc
        self._setup_constants(sc)
        n = sc.n_aircraft
        self._state = TrafficState(
            pos=sc.start_pos.copy(), heading=wrap_angle(sc.start_heading.copy()), u=sc.limits.u_desired.copy(),
            w=np.zeros(n), omega=np.zeros(n), active=np.ones(n, bool), goal=sc.goal_pos.copy(),
            goal_heading=sc.goal_heading.copy(), time=0.0,
        )
        self._dist = np.linalg.norm(sc.goal_pos - sc.start_pos, axis=1)
        self._metrics = MetricsAccumulator(sc.start_pos, sc.goal_pos, sc.limits.u_desired)
        self._rewards = RewardAccumulator(n, self.config.weights)
        self._steps = 0
        self.agents = list(self.possible_agents)
        if self._record:
            self._hist = {k: [] for k in ("t", "pos", "heading", "u", "w", "omega", "active")}
            self._record_row()
        obs = self._observe()
        # keep_finished_agents: how each slot ended (sticky flags) and its last observation.
        self._ended_term = np.zeros(n, bool)
        self._ended_trunc = np.zeros(n, bool)
        self._frozen_obs = obs.copy()
        infos = {a: {"active": True} if self.config.keep_finished_agents else {} for a in self.agents}
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _setup_constants(self, sc: Scenario) -> None:
        lim = sc.limits
        n = sc.n_aircraft
        self._max_steps = self.config.max_steps or math.ceil(sc.max_steps / self.config.substeps)
        self._sensing = float(self.config.sensing_radius or sc.sensing_radius)
        self._v_scale = float(np.max(sc.sep_h) / np.max(sc.sep_v))
        self._goal_scale = float(sc.workspace.horizontal_radius)
        ud = lim.u_desired
        self._static_own = np.stack(
            [lim.u_min / ud, lim.u_max / ud, np.tan(lim.climb_limit), np.tan(lim.descent_limit),
             lim.omega_max * self._sensing / ud], axis=-1,
        )
        self._effort_norm = (lim.omega_max, np.maximum(lim.climb_limit, -lim.descent_limit), lim.u_max - lim.u_min)
        self._level_tol = 1e-9 * float(np.max(ud))
        ws = sc.workspace
        self._ws_center = np.asarray(ws.center)
        self._ws_sphere = ws.shape == "sphere"
        self._ws_r2 = float(ws.radius) ** 2
        self._ws_z = (ws.z_min, ws.z_max)
        iu, ju = np.triu_indices(n, 1)
        self._pair_i, self._pair_j = iu, ju
        self._pair_sh = np.maximum(sc.sep_h[iu], sc.sep_h[ju])
        self._pair_sv = np.maximum(sc.sep_v[iu], sc.sep_v[ju])
        self._pair_contact = lim.radius[iu] + lim.radius[ju]

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[str, Any]):
        self._require_reset()
        if not self.agents:
            raise RuntimeError("the episode is over (env.agents is empty): call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        listed = self.agents
        live = [self.possible_agents[i] for i in np.flatnonzero(self._state.active)]  # flying agents
        if self.config.strict_actions:
            if len(actions) != len(listed) or any(a not in actions for a in listed):
                raise ValueError(self._key_error(actions, listed))
        elif any(a not in self._index for a in actions) or any(a not in actions for a in live):
            raise ValueError(self._key_error(actions, live, finished_ok=True))
        arr = np.zeros((self.n_slots, 3))
        idx = [self._index[a] for a in live]
        try:
            stacked = np.asarray([actions[a] for a in live], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"every action must be a numeric array of shape (3,): {exc}") from None
        if stacked.shape != (len(live), 3):
            bad = next(a for a in live if np.shape(actions[a]) != (3,))
            raise ValueError(f"action of {bad} must have shape (3,), got {np.shape(actions[bad])}")
        if not np.isfinite(stacked).all():
            bad = next(a for a in live if not np.all(np.isfinite(np.asarray(actions[a], dtype=float))))
            raise ValueError(f"action of {bad} must be finite (no NaN or inf), got {actions[bad]!r}")
        arr[idx] = stacked
        obs, rew, term, trunc, info_slots = self._step_slots(arr)
        if self.config.keep_finished_agents:
            return self._fixed_count_dicts(listed, obs, rew, term, trunc, info_slots)
        observations = {a: obs[i] for a, i in zip(live, idx)}
        rewards = {a: float(rew[i]) for a, i in zip(live, idx)}
        terminations = {a: bool(term[i]) for a, i in zip(live, idx)}
        truncations = {a: bool(trunc[i]) for a, i in zip(live, idx)}
        infos = {a: info_slots.get(i, {}) for a, i in zip(live, idx)}
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _fixed_count_dicts(self, listed, obs, rew, term, trunc, info_slots):
        """Per-agent dicts over every listed agent (``keep_finished_agents``); see the class docstring."""
        was = ~(self._ended_term | self._ended_trunc)  # slots flying before this step
        self._ended_term |= term
        self._ended_trunc |= trunc
        self._frozen_obs[was] = obs[was]
        fobs = self._frozen_obs
        active = self._state.active
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for a in listed:  # the per-agent dicts themselves (PettingZoo's API)
            i = self._index[a]
            observations[a] = fobs[i].copy()
            rewards[a] = float(rew[i]) if was[i] else 0.0
            terminations[a] = bool(self._ended_term[i])
            truncations[a] = bool(self._ended_trunc[i])
            infos[a] = {**info_slots.get(i, {}), "active": bool(active[i])}
        self.agents = list(listed) if active.any() else []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _key_error(self, actions: dict, live: list[str], finished_ok: bool = False) -> str:
        """Message for an action dict whose keys do not match ``live``.

        Args:
            actions: the action dict given to ``step``.
            live: the agents that must have an entry.
            finished_ok: entries for finished agents are allowed (only unknown names and
                missing live agents are reported).
        """
        extra = sorted(set(actions) - set(live), key=str)
        parts = [f"missing {sorted(set(live) - set(actions))}"] if set(live) - set(actions) else []
        finished = [a for a in extra if a in self._index]
        unknown = [a for a in extra if a not in self._index]
        parts += [f"finished agents {finished}"] if finished and not finished_ok else []
        parts += [f"unknown agents {unknown}"] if unknown else []
        if finished_ok:
            return "actions must have one entry per flying agent and no unknown names: " + "; ".join(parts)
        return "actions must have exactly one entry per live agent in env.agents: " + "; ".join(parts)

    def step_slots(self, actions: np.ndarray):
        """Vectorised step over all slots (for adapters and benchmarks).

        Args:
            actions: (N_slots, 3) actions; rows of finished slots are ignored.

        Returns:
            obs (N, obs_dim) float32, rewards (N,), terminated (N,) bool, truncated (N,) bool
            (True only on the step a slot ends), infos {slot: dict} for slots that ended.
        """
        self._require_reset()
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n_slots, 3):
            raise ValueError(f"actions must have shape ({self.n_slots}, 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite (no NaN or inf)")
        if not self._state.active.any():
            raise RuntimeError("the episode is over: call reset()")
        out = self._step_slots(a)
        if self.config.keep_finished_agents:
            self._ended_term |= out[2]
            self._ended_trunc |= out[3]
            self.agents = list(self.possible_agents) if self._state.active.any() else []
        else:
            self.agents = [self.possible_agents[i] for i in np.flatnonzero(self._state.active)]
        return out

    def _step_slots(self, actions: np.ndarray):
        st, sc, cfg = self._state, self.scenario, self.config
        lim = sc.limits
        was_active = st.active.copy()
        all_active = bool(was_active.all())
        u, w, om = actions_to_controls(actions, lim)
        if not all_active:
            u, w, om = u * was_active, w * was_active, om * was_active
        st.u, st.w, st.omega = u, w, om
        rw, mt = self._rewards, self._metrics
        rw.clear()
        dt = sc.dt
        outcome = np.zeros(self.n_slots, dtype=np.int8)  # 1 arrived, 2 collision, 3 left
        speed3 = np.hypot(u, w) * dt
        en = self._effort_norm
        effort = (np.abs(om) / en[0] + np.abs(np.arctan2(w, np.abs(u))) / en[1] + np.abs(u - lim.u_desired) / en[2]) / 3.0
        viol = int(np.count_nonzero(limit_violations(u, w, om, lim) & was_active))
        inv_step = 1.0 / (lim.u_desired * dt)
        for _ in range(cfg.substeps):
            fly = st.active
            if all_active:
                ffly = 1.0
                st.pos, st.heading = step_dynamics(st.pos, st.heading, u, w, om, dt)
            else:
                if not fly.any():
                    break
                ffly = fly.astype(float)
                new_pos, new_head = step_dynamics(st.pos, st.heading, u, w, om, dt)
                st.pos = np.where(fly[:, None], new_pos, st.pos)
                st.heading = np.where(fly, new_head, st.heading)
            st.time += dt
            g = st.goal - st.pos
            d_now = np.sqrt(np.einsum("ij,ij->i", g, g))
            closed = (self._dist - d_now) * inv_step
            rw.add("progress", closed * ffly)
            rw.add("detour", (speed3 * inv_step - closed) * ffly)
            self._dist = d_now
            rw.add("time", ffly)
            rw.add("control_effort", effort * ffly)
            mt.add_motion(speed3, fly, u, w, om, dt, self._level_tol)
            mt.limit_violations += viol
            mt.steps += 1
            mt.time = st.time
            pi, pj, s, coll_pairs = self._proximity(st.pos, fly)
            mt.add_separation(pi, pj, s, dt)
            los = s < 1.0
            in_los = np.zeros(self.n_slots)
            in_los[pi[los]] = 1.0
            in_los[pj[los]] = 1.0
            rw.add("los", in_los)
            collided = np.zeros(self.n_slots, bool)
            if coll_pairs.size:
                collided[coll_pairs.ravel()] = True
                mt.collisions += coll_pairs.shape[0]
            herr = np.abs(wrap_angle(st.heading - st.goal_heading))
            arrived = fly & ~collided & (d_now <= sc.arrival_radius) & (herr <= sc.arrival_heading_tol)
            left = fly & ~collided & ~arrived & ~self._inside(st.pos)
            ended = collided | arrived | left
            if ended.any():
                outcome[arrived] = 1
                outcome[collided] = 2
                outcome[left] = 3
                rw.add("arrival", arrived.astype(float))
                rw.add("collision", collided.astype(float))
                rw.add("left_workspace", left.astype(float))
                mt.arrived |= arrived
                mt.collided |= collided
                mt.left |= left
                mt.arrival_time[arrived] = st.time
                mt.arrival_pos[arrived] = st.pos[arrived]
                st.active = fly & ~ended
                all_active = False
            if self._record:
                self._record_row()
        self._steps += 1
        terminated = was_active & ~st.active
        truncated = np.zeros(self.n_slots, bool)
        if self._steps >= self._max_steps and st.active.any():
            truncated = st.active.copy()
            st.active = np.zeros(self.n_slots, bool)
        rewards = rw.total() * was_active
        obs = self._observe()
        infos: dict[int, dict] = {}
        done_now = terminated | truncated
        if done_now.any():
            ended = np.flatnonzero(done_now)
            names = {1: "arrived", 2: "collision", 3: "left_workspace"}
            for i in ended:  # only the slots that end this step
                infos[int(i)] = {"outcome": names.get(int(outcome[i]), "truncated"), "reward_terms": rw.breakdown(int(i))}
            if not st.active.any():
                em = self.episode_metrics().to_dict()
                for i in ended:
                    infos[int(i)]["episode_metrics"] = em
        return obs, rewards, terminated, truncated, infos

    def _proximity(self, pos: np.ndarray, fly: np.ndarray):
        """Pairs of flying aircraft with s < SEPARATION_CAP: (i, j, s) and collision pairs (K, 2)."""
        if self.n_slots <= DENSE_MAX_N:
            i, j = self._pair_i, self._pair_j
            sh, sv, contact = self._pair_sh, self._pair_sv, self._pair_contact
            if not fly.all():
                keep = fly[i] & fly[j]
                i, j, sh, sv, contact = i[keep], j[keep], sh[keep], sv[keep], contact[keep]
            d = pos[j] - pos[i]
            dh = np.hypot(d[:, 0], d[:, 1])
            s = np.maximum(dh / sh, np.abs(d[:, 2]) / sv)
            coll = np.hypot(dh, d[:, 2]) < contact
            near = s < SEPARATION_CAP
            return i[near], j[near], s[near], np.stack([i[coll], j[coll]], axis=-1)
        from .conflicts import collisions, pair_separation

        act = np.flatnonzero(fly)
        sc = self.scenario
        sep = pair_separation(pos[act], sc.sep_h[act], sc.sep_v[act], SEPARATION_CAP)
        coll = collisions(pos[act], sc.limits.radius[act])
        return act[sep.pairs[:, 0]], act[sep.pairs[:, 1]], sep.norm_sep, act[coll]

    def _inside(self, pos: np.ndarray) -> np.ndarray:
        """(N,) bool: positions inside the workspace (Workspace.contains, inlined for speed)."""
        d = pos - self._ws_center
        if self._ws_sphere:
            return d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2 <= self._ws_r2
        return (d[:, 0] ** 2 + d[:, 1] ** 2 <= self._ws_r2) & (pos[:, 2] >= self._ws_z[0]) & (pos[:, 2] <= self._ws_z[1])

    def _observe(self) -> np.ndarray:
        st, sc = self._state, self.scenario
        return build_observations(
            st.pos, st.heading, st.vel, st.u, st.w, st.goal, st.goal_heading, st.active, self._static_own,
            sc.limits.u_desired, sc.sep_h, sc.sep_v, self._v_scale, self._goal_scale, self._sensing,
            self.config.n_neighbours, float(self.config.obs_clip),
        )

    def _record_row(self) -> None:
        st, h = self._state, self._hist
        h["t"].append(st.time)
        h["pos"].append(st.pos.copy())
        h["heading"].append(st.heading.copy())
        h["u"].append(st.u.copy())
        h["w"].append(st.w.copy())
        h["omega"].append(st.omega.copy())
        h["active"].append(st.active.copy())

    # ------------------------------------------------------------------ training support
    def respawn(self, slots: np.ndarray, max_tries: int = 50) -> np.ndarray:
        """Put new aircraft into finished ``slots`` (continuous traffic for training).

        Each new aircraft flies its slot's original route rotated about the workspace's
        vertical axis by a random angle (so it stays inside a sphere/cylinder workspace),
        drawn until it starts with normalised separation >= 2 from every flying aircraft
        (at most ``max_tries`` draws; otherwise the slot stays empty).
        ``episode_metrics()`` is not meaningful once aircraft have been respawned.

        Returns:
            (len(slots),) bool, True where an aircraft was placed.
        """
        self._require_reset()
        st, sc = self._state, self.scenario
        centre = np.asarray(sc.workspace.center)
        placed = np.zeros(len(slots), bool)
        for n_done, i in enumerate(np.asarray(slots, dtype=int)):  # per finished slot, not per step
            if st.active[i]:
                raise ValueError(f"slot {i} is still active")
            others = st.active.copy()
            for _ in range(max_tries):
                ang = self.np_random.uniform(-np.pi, np.pi)
                c, s = np.cos(ang), np.sin(ang)
                rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                start = centre + (sc.start_pos[i] - centre) @ rot.T
                goal = centre + (sc.goal_pos[i] - centre) @ rot.T
                d = st.pos[others] - start
                sh = np.maximum(sc.sep_h[i], sc.sep_h[others])
                sv = np.maximum(sc.sep_v[i], sc.sep_v[others])
                sep = np.maximum(np.hypot(d[:, 0], d[:, 1]) / sh, np.abs(d[:, 2]) / sv)
                if np.all(sep >= 2.0) and sc.workspace.contains(start) and sc.workspace.contains(goal):
                    break
            else:
                continue
            st.pos[i], st.goal[i] = start, goal
            st.heading[i] = wrap_angle(sc.start_heading[i] + ang)
            st.goal_heading[i] = wrap_angle(sc.goal_heading[i] + ang)
            st.u[i], st.w[i], st.omega[i] = sc.limits.u_desired[i], 0.0, 0.0
            st.active[i] = True
            self._dist[i] = np.linalg.norm(goal - start)
            self._metrics.start[i] = start
            self._ended_term[i] = self._ended_trunc[i] = False
            placed[n_done] = True
        if self.config.keep_finished_agents:
            self.agents = list(self.possible_agents) if st.active.any() else []
        else:
            self.agents = [self.possible_agents[i] for i in np.flatnonzero(st.active)]
        return placed

    def observe_slots(self) -> np.ndarray:
        """(N_slots, obs_dim) float32 observations of the current state."""
        self._require_reset()
        return self._observe()

    @property
    def max_steps(self) -> int:
        """Env steps before truncation (set at reset from the config or the scenario)."""
        self._require_reset()
        return self._max_steps

    def set_max_steps(self, max_steps: int) -> None:
        """Override the truncation horizon (env steps) of the current and later episodes."""
        if not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self._max_steps = int(max_steps)

    # ------------------------------------------------------------------ scoring
    def episode_metrics(self) -> EpisodeMetrics:
        """Scores of the episode so far (final once ``env.agents`` is empty)."""
        self._require_reset()
        return self._metrics.finish()

    def conflicts(self):
        """Predicted conflicts and LoS of the flying aircraft now (``conflicts.detect``), slot indices."""
        from .conflicts import detect

        self._require_reset()
        st, sc = self._state, self.scenario
        act = np.flatnonzero(st.active)
        res = detect(st.pos[act], st.vel[act], sc.sep_h[act], sc.sep_v[act], sc.lookahead)
        return res, act

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        self._require_reset()
        from . import render as _render

        frame = _render.render_frame(self)
        if self.render_mode == "rgb_array":
            return frame
        self._fig = _render.show_frame(frame, self._fig)
        return None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
