"""The PettingZoo parallel environment: the batched :class:`~nfair_env.sim.Simulator` with B = 1 and dicts.

The only PettingZoo-aware module; it holds no physics, proximity, reward or metric code.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .config import EnvConfig
from .metrics import EpisodeMetrics
from .scenarios import Scenario
from .sim.batch import OUTCOME_NAMES, Simulator
from .sim.kernels import DENSE_MAX_N  # noqa: F401  (re-exported: the dense/sparse threshold)
from .global_state import global_state_from, state_space
from .state import TrafficState
from .validation import InputError, require_action_values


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
        self.render_mode = render_mode
        self.scenario_spec = scenario
        self.scenario_options = dict(scenario_options or {})
        self.sim = Simulator(scenario, 1, config, self.scenario_options, autoreset_mode="disabled")
        self.config = self.sim.config
        if render_mode is not None:
            self.sim.enable_history()
        n = self.sim.n_aircraft
        self.possible_agents = [f"aircraft_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        clip = float(self.config.obs_clip)
        # One space instance per agent, so seeding one agent's space does not seed another's.
        self.observation_spaces = {
            a: spaces.Box(-clip, clip, (self.sim.obs_dim,), np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (3,), np.float32) for a in self.possible_agents}
        self.state_space = state_space(n)
        self.agents: list[str] = []
        self._ended_term = np.zeros(n, bool)
        self._ended_trunc = np.zeros(n, bool)
        self._frozen_obs = np.zeros((n, self.sim.obs_dim), np.float32)
        self._actions = np.zeros((1, n, 3))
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
            last = len(self._index) - 1
            raise ValueError(f"unknown agent {agent!r}; agents are aircraft_0 ... aircraft_{last}") from None

    # ------------------------------------------------------------------ state
    @property
    def scenario(self) -> Scenario:
        """The current episode's :class:`Scenario` (before the first reset: the seed-0 draw)."""
        sc = self.sim.scenarios.scenarios[0]
        return self.sim.template if sc is None else sc

    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator (scenario draws and respawn angles); seeded by ``reset(seed=)``."""
        return self.sim.np_random[0]

    @property
    def traffic(self) -> TrafficState:
        """A read-only copy of the current traffic (positions, headings, controls, goals, active)."""
        self._require_reset()
        t = self.sim.traffic
        return TrafficState(
            pos=t.pos[0], heading=t.heading[0], u=t.u[0], w=t.w[0], omega=t.omega[0], active=t.active[0],
            goal=t.goal[0], goal_heading=t.goal_heading[0], time=float(t.time[0]),
        ).with_picture(None if t.picture_pos is None else t.picture_pos[0],
                       None if t.picture_vel is None else t.picture_vel[0]).read_only()

    @property
    def n_slots(self) -> int:
        return len(self.possible_agents)

    @property
    def history(self) -> dict[str, np.ndarray]:
        """Recorded trajectory (``record_history`` or a render mode): arrays stacked over substeps.

        Keys: t (T,), pos (T, N, 3), heading (T, N), u, w, omega (T, N) (controls applied
        over the substep ending at t), active (T, N). Row 0 is the initial state.
        """
        return self.sim.history(0)

    def _require_reset(self) -> None:
        self.sim.require_reset()

    def state(self) -> np.ndarray:
        """Global state ``(N * 13,)`` float32 for centralised critics (see :mod:`nfair_env.global_state`)."""
        self._require_reset()
        return global_state_from(self.sim.traffic, self.sim.scenarios)[0]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        obs = self.sim.reset(seed=None if seed is None else [seed])[0]
        self.agents = list(self.possible_agents)
        # keep_finished_agents: how each slot ended (sticky flags) and its last observation.
        self._ended_term[:] = False
        self._ended_trunc[:] = False
        self._frozen_obs[:] = obs
        infos = {a: {"active": True} if self.config.keep_finished_agents else {} for a in self.agents}
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[str, Any]):
        self._require_reset()
        if not self.agents:
            raise RuntimeError("the episode is over (env.agents is empty): call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        listed = self.agents
        keep = self.config.keep_finished_agents
        live = [self.possible_agents[i] for i in np.flatnonzero(self.sim.traffic.active[0])] if keep else listed
        if self.config.strict_actions:
            if len(actions) != len(listed) or any(a not in actions for a in listed):
                raise ValueError(self._key_error(actions, listed))
        elif len(actions) != len(live) or any(a not in actions for a in live):
            # entries for finished agents are ignored; unknown names and missing flying agents are errors
            if any(a not in self._index for a in actions) or any(a not in actions for a in live):
                raise ValueError(self._key_error(actions, live, finished_ok=True))
        arr = self._actions
        arr.fill(0.0)
        idx = [self._index[a] for a in live]
        vals = [actions[a] for a in live]
        if all(type(v) is np.ndarray and v.dtype.kind in "fiu" and v.shape == (3,) for v in vals):
            stacked = np.asarray(vals, dtype=np.float64)  # the common case: float arrays of shape (3,)
        else:
            rows = [require_action_values(f"action of {a}", v) for a, v in zip(live, vals)]
            bad = next((a for a, r in zip(live, rows) if r.shape != (3,)), None)
            if bad is not None:
                raise InputError(f"action of {bad}", f"action of {bad} must have shape (3,), "
                                                     f"got {np.shape(actions[bad])}")
            stacked = np.asarray(rows, dtype=np.float64).reshape(len(live), 3)
        if np.count_nonzero(np.isfinite(stacked)) != stacked.size:
            bad = next(a for a, r in zip(live, stacked) if not np.isfinite(r).all())
            msg = f"action of {bad} must be finite (no NaN or inf), got {actions[bad]!r}"
            raise InputError(f"action of {bad}", msg)
        if len(idx) == self.n_slots:
            arr[0] = stacked
        else:
            arr[0, idx] = stacked
        out = self.sim.step_validated(arr)
        if keep:
            return self._fixed_count_dicts(listed, out)
        obs, rew = out.obs[0], out.rewards[0].tolist()
        term, trunc = out.terminated[0], out.truncated[0]
        observations = {a: obs[i] for a, i in zip(live, idx)}
        rewards = {a: rew[i] for a, i in zip(live, idx)}
        if np.count_nonzero(out.outcome):
            ended = term | trunc
            tl, rl = term.tolist(), trunc.tolist()
            terminations = {a: tl[i] for a, i in zip(live, idx)}
            truncations = {a: rl[i] for a, i in zip(live, idx)}
            slot_infos = self._slot_infos(out)
            infos = {a: slot_infos.get(i, {}) for a, i in zip(live, idx)}
            self.agents = [a for a, i in zip(live, idx) if not ended[i]]
        else:
            terminations = dict.fromkeys(live, False)
            truncations = dict.fromkeys(live, False)
            infos = {a: {} for a in live}
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _slot_infos(self, out) -> dict[int, dict]:
        """Infos of the slots of copy 0 that ended on the step ``out``."""
        infos: dict[int, dict] = {}
        ended = np.flatnonzero(out.outcome[0])
        for i in ended.tolist():  # only the slots that end this step
            outcome = OUTCOME_NAMES[int(out.outcome[0, i])]
            infos[i] = {"outcome": outcome, "reward_terms": self.sim.reward_breakdown(0, i)}
        if 0 in out.episode_metrics:
            em = out.episode_metrics[0].to_dict()
            for i in ended.tolist():
                infos[i]["episode_metrics"] = em
        return infos

    def _fixed_count_dicts(self, listed, out):
        """Per-agent dicts over every listed agent (``keep_finished_agents``); see the class docstring."""
        obs, rew, term, trunc = out.obs[0], out.rewards[0], out.terminated[0], out.truncated[0]
        info_slots = self._slot_infos(out) if np.count_nonzero(out.outcome) else {}
        was = ~(self._ended_term | self._ended_trunc)  # slots flying before this step
        self._ended_term |= term
        self._ended_trunc |= trunc
        self._frozen_obs[was] = obs[was]
        fobs = self._frozen_obs
        active = self.sim.traffic.active[0]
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
        a = require_action_values("actions", actions)
        if a.shape != (self.n_slots, 3):
            raise ValueError(f"actions must have shape ({self.n_slots}, 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite (no NaN or inf)")
        if not self.sim.traffic.active[0].any():
            raise RuntimeError("the episode is over: call reset()")
        out = self.sim.step_validated(a[None])
        infos = self._slot_infos(out) if np.count_nonzero(out.outcome) else {}
        self._update_agents(out.terminated[0], out.truncated[0])
        return out.obs[0], out.rewards[0], out.terminated[0], out.truncated[0], infos

    def _update_agents(self, term: np.ndarray | None = None, trunc: np.ndarray | None = None) -> None:
        """``self.agents`` from the flying slots (all slots while any flies, with keep_finished_agents)."""
        active = self.sim.traffic.active[0]
        if self.config.keep_finished_agents:
            if term is not None:
                self._ended_term |= term
                self._ended_trunc |= trunc
            self.agents = list(self.possible_agents) if np.count_nonzero(active) else []
        else:
            self.agents = [self.possible_agents[i] for i in np.flatnonzero(active)]

    # ------------------------------------------------------------------ training support
    def respawn(self, slots: np.ndarray, max_tries: int = 50) -> np.ndarray:
        """Put new aircraft into finished ``slots`` (continuous traffic for training).

        See :meth:`nfair_env.sim.Simulator.respawn` (each new aircraft flies its slot's route
        rotated about the workspace's vertical axis, started at normalised separation >= 2
        from every flying aircraft; a slot where no rotation works stays empty).
        ``episode_metrics()`` is not meaningful once aircraft have been respawned.

        Returns:
            (len(slots),) bool, True where an aircraft was placed.
        """
        self._require_reset()
        slots = np.asarray(slots, dtype=int).reshape(-1)
        mask = np.zeros((1, self.n_slots), bool)
        mask[0, slots] = True
        placed = self.sim.respawn(mask, max_tries)[0]
        self._ended_term[placed] = False
        self._ended_trunc[placed] = False
        self._update_agents()
        return placed[slots]

    def observe_slots(self) -> np.ndarray:
        """(N_slots, obs_dim) float32 observations of the current state."""
        self._require_reset()
        return self.sim.observe()[0]

    @property
    def max_steps(self) -> int:
        """Env steps before truncation (set at reset from the config or the scenario)."""
        self._require_reset()
        return self.sim.max_steps_of(0)

    def set_max_steps(self, max_steps: int) -> None:
        """Override the truncation horizon (env steps) of the current and all later episodes."""
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.sim.set_max_steps(int(max_steps))

    # ------------------------------------------------------------------ scoring
    def episode_metrics(self) -> EpisodeMetrics:
        """Scores of the episode so far (final once ``env.agents`` is empty)."""
        return self.sim.episode_metrics(0)

    def conflicts(self):
        """Predicted conflicts and LoS of the flying aircraft now (``conflicts.detect``), slot indices."""
        from .conflicts import detect

        st, sc = self.traffic, self.scenario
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
