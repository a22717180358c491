"""The PettingZoo parallel environment: the batched :class:`~nfair_env.sim.Simulator` with B = 1 and dicts.

The only PettingZoo-aware module; it holds no physics, proximity, reward or metric code.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .config import DEPRECATED_VIEW_FLAGS, EnvConfig
from .metrics import EpisodeMetrics
from .scenarios import Scenario
from .sim.batch import OUTCOME_NAMES, Simulator, StepOutput
from .sim.state import ScenarioBatch, Traffic
from .sim.kernels import DENSE_MAX_N  # noqa: F401  (re-exported: the dense/sparse threshold)
from .global_state import global_state_from, state_space
from .validation import InputError, require_action_values, require_int

if TYPE_CHECKING:  # pragma: no cover
    from .sim.flights import _CopyLog


def max_flights(template: Scenario) -> int:
    """The most flights an episode of a timed scenario holds: ``FlowSpec.max_flights`` (a function
    of the family's options), else the scenario's own flight count (a fixed timed scenario)."""
    flow = template.flow
    if flow is not None and flow.max_flights is not None:
        return int(flow.max_flights)
    return int(template.n_aircraft)


def action_keys_message(actions: Mapping, required: list[str], known: Mapping | set | list, strict: bool) -> str:
    """Message for an action dict whose keys do not match ``required``.

    Args:
        actions: the action dict given to ``step``.
        required: the agents that must have an entry.
        known: every possible agent name.
        strict: also report entries for known agents that are not required (finished agents;
            :class:`~nfair_env.wrappers.StrictActions`); else only unknown names and missing ones.
    """
    extra = sorted(set(actions) - set(required), key=str)
    parts = [f"missing {sorted(set(required) - set(actions))}"] if set(required) - set(actions) else []
    finished = [a for a in extra if a in known]
    unknown = [a for a in extra if a not in known]
    parts += [f"finished agents {finished}"] if finished and strict else []
    parts += [f"unknown agents {unknown}"] if unknown else []
    if not strict:
        return "actions must have one entry per flying agent and no unknown names: " + "; ".join(parts)
    return "actions must have exactly one entry per live agent in env.agents: " + "; ".join(parts)


class _Spaces(Mapping[str, spaces.Box]):
    """{agent: space}, one instance per agent built on first use (flows have many possible agents).

    With ``seeded``, the space of the k-th possible agent is seeded k when built (flights join
    after the reset, when PettingZoo's seed tests seed the spaces of ``env.agents``; so equal
    envs sample equal actions for a flight that joins later).
    """

    def __init__(self, agents: list[str], make: Callable[[], spaces.Box], seeded: bool = False) -> None:
        self._agents = agents
        self._known = {a: k for k, a in enumerate(agents)}
        self._make = make
        self._seeded = seeded
        self._built: dict[str, spaces.Box] = {}

    def __getitem__(self, agent: str) -> spaces.Box:
        sp = self._built.get(agent)
        if sp is None:
            k = self._known.get(agent)
            if k is None:
                raise KeyError(agent)
            sp = self._built[agent] = self._make()
            if self._seeded:
                sp.seed(k)
        return sp

    def __iter__(self) -> Iterator[str]:
        return iter(self._agents)

    def __len__(self) -> int:
        return len(self._agents)


class NfairParallelEnv(ParallelEnv):
    """Aircraft in 3D under model (1) of the seed paper, as a PettingZoo ``ParallelEnv``.

    **Agents**: ``aircraft_0 ... aircraft_{N-1}``, one per scenario aircraft; an aircraft
    leaves ``env.agents`` when it terminates or is truncated.

    **Flows** (timed scenarios, e.g. ``scenario="flow"``): agents are *flights*, named
    ``flight_{f}`` by the flight's index f in the episode's demand (unique within an
    episode). A flight joins ``env.agents`` on the step it enters (it is in that step's
    returned dicts, reward 0, flags False, its first observation) and leaves on the step it
    ends. ``possible_agents`` is fixed at construction: ``flight_0 ... flight_{M-1}`` with M
    the most flights any episode of the scenario holds (``FlowSpec.max_flights``, a
    function of the options alone; a fixed timed scenario: its flight count), so every
    episode's flights are possible agents and ``observation_space(agent)`` /
    ``action_space(agent)`` hold for each (built on first use). Flights that never enter
    in an episode never appear (each flight's spaces are seeded with its index when first
    built, so equal envs sample equal actions for flights that join late). ``env.agents``
    can be empty for a while between flights: the episode is over when :attr:`episode_over`
    is True (the horizon, or every flight has entered and ended); ``step({})`` advances an
    empty sky. ``infos[agent]`` always holds
    ``flight`` (its index) and ``slot`` (the simulator slot it flies in); a flight's slot
    may be reused by a later flight. :meth:`agent_index` maps a flight to its slot;
    :meth:`state` and :meth:`observe_slots` stay per slot (N = the scenario's ``slots``).
    :class:`~nfair_env.wrappers.FixedAgents` does not apply to flows.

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
    :class:`~nfair_env.wrappers.StrictActions` also rejects entries for finished agents (the
    dict keys must be exactly ``env.agents``).

    **Fixed agent count**: :class:`~nfair_env.wrappers.FixedAgents` keeps finished aircraft
    in ``env.agents``, frozen, until every aircraft has ended (outside PettingZoo's contract,
    so opt-in). :class:`~nfair_env.wrappers.ActionRepeat` holds one decision over K steps.
    The deprecated ``EnvConfig(strict_actions=, keep_finished_agents=)`` flags are applied
    as these wrappers by :func:`nfair_env.parallel_env`; this class does not read them.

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
        for flag, wrapper in DEPRECATED_VIEW_FLAGS.items():
            if getattr(self.config, flag):
                raise ValueError(f"EnvConfig({flag}=True) is a deprecated view option that this class does not read: "
                                 f"wrap the env in nfair_env.wrappers.{wrapper} (nfair_env.parallel_env still "
                                 "applies it for one release)")
        if render_mode is not None:
            self.sim.enable_history()
        n = self.sim.n_aircraft
        #: timed traffic (flows): agents are flights entering and leaving (class docstring)
        self.timed = self.sim.timed
        if self.timed:
            self.possible_agents = [f"flight_{f}" for f in range(max_flights(self.sim.template))]
        else:
            self.possible_agents = [f"aircraft_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        clip = float(self.config.obs_clip)
        # One space instance per agent, so seeding one agent's space does not seed another's.
        obs_dim = self.sim.obs_dim
        self.observation_spaces = _Spaces(self.possible_agents,
                                          lambda: spaces.Box(-clip, clip, (obs_dim,), np.float32), self.timed)
        self.action_spaces = _Spaces(self.possible_agents, lambda: spaces.Box(-1.0, 1.0, (3,), np.float32),
                                     self.timed)
        self.state_space = state_space(n)
        self._over = True
        #: the :class:`~nfair_env.sim.batch.StepOutput` of the last :meth:`step_slots` (adapters read
        #: ``end_obs`` / ``flight`` from it)
        self.last_step: StepOutput | None = None
        self.agents: list[str] = []
        self._actions = np.zeros((1, n, 3))
        self._fig = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def agent_index(self, agent: str) -> int:
        """Slot index of ``agent`` (raises ValueError for an unknown name).

        Flows: the slot the flight flies in (or last flew in); ValueError for a flight that
        has not entered.
        """
        try:
            i = self._index[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents[0]} ... "
                             f"{self.possible_agents[-1]}") from None
        if not self.timed:
            return i
        self._require_reset()
        log = self._flights()
        slot = int(log.flight_slot[i]) if i < log.n_flights else -1
        if slot < 0:
            raise ValueError(f"flight {agent!r} has not entered this episode")
        return slot

    @property
    def episode_over(self) -> bool:
        """True once the episode has ended (before the first reset too): every aircraft has
        ended, or, for flows, the horizon is reached or every flight has entered and ended.
        ``env.agents`` is then empty; with flows it may also be empty while more flights are due."""
        return self._over

    @property
    def scenarios(self) -> ScenarioBatch:
        """The live (B = 1) :class:`~nfair_env.sim.state.ScenarioBatch`: per-slot limits and zones
        of the aircraft flying now (for flows they change as flights enter), and ``hold_time``.
        With :attr:`traffic`, what any batched policy takes: ``policy.controls(env.traffic,
        env.scenarios)``. Read it, do not write it."""
        return self.sim.scenarios

    @property
    def slot_batch(self) -> ScenarioBatch:
        """:attr:`scenarios` (its older name)."""
        return self.sim.scenarios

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
    def traffic(self) -> Traffic:
        """A read-only copy of the current traffic as a batch of one: the simulator's
        :class:`~nfair_env.sim.state.Traffic` with B = 1 (``pos (1, N, 3)``, ``heading (1, N)``,
        ..., ``time (1,)``, the surveillance ``picture`` or None), so any batched policy takes it."""
        self._require_reset()
        return self.sim.traffic.read_only()

    @property
    def n_slots(self) -> int:
        """N, the simulator's slots (the scenario's aircraft; flows: its ``slots``)."""
        return self.sim.n_aircraft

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
        self._over = False
        if self.timed:
            return self._reset_flights(obs)
        self.agents = list(self.possible_agents)
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[str, Any]):
        self._require_reset()
        if self._over:
            raise RuntimeError("the episode is over (env.episode_over): call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        live = self.agents
        if len(actions) != len(live) or any(a not in actions for a in live):
            # entries for finished agents are ignored; unknown names and missing flying agents are errors
            if any(a not in self._index for a in actions) or any(a not in actions for a in live):
                raise ValueError(action_keys_message(actions, live, self._index, strict=False))
        arr = self._actions
        arr.fill(0.0)
        idx = self._slots_of(live)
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
        elif idx:
            arr[0, idx] = stacked
        out = self.sim.step_validated(arr)
        self._over = bool(out.episode_over[0])
        if self.timed:
            return self._flight_dicts(live, idx, out)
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

    # ------------------------------------------------------------------ flows (timed traffic)
    def _flights(self) -> _CopyLog:
        """The flight log of the current episode (flows only)."""
        log = self.sim.flight_log
        c = None if log is None else log.copies[0]
        if c is None:
            raise RuntimeError("no flight log: the scenario is not timed, or reset() was not called")
        return c

    def _slots_of(self, agents: list[str]) -> list[int]:
        """Slot of each listed (flying) agent."""
        if not self.timed:
            return [self._index[a] for a in agents]
        fs = self._flights().flight_slot
        return [int(fs[self._index[a]]) for a in agents]

    def _flying_flights(self) -> list[str]:
        """Names of the flights flying now, in flight order."""
        sf = self._flights().slot_flight
        fl = np.sort(sf[np.flatnonzero(self.sim.traffic.active[0])])
        return [self.possible_agents[f] for f in fl.tolist()]

    def _reset_flights(self, obs: np.ndarray):
        n_f = self.scenario.n_aircraft
        if n_f > len(self.possible_agents):
            raise ValueError(f"this episode's demand holds {n_f} flights, more than the {len(self.possible_agents)} "
                             "possible agents of this env (FlowSpec.max_flights)")
        sf = self._flights().slot_flight
        self.agents = self._flying_flights()
        fs = self._flights().flight_slot
        observations, infos = {}, {}
        for a in self.agents:  # the flights airborne at t = 0
            f = self._index[a]
            slot = int(fs[f])
            observations[a] = obs[slot]
            infos[a] = {"flight": f, "slot": slot}
        assert all(sf[i["slot"]] == i["flight"] for i in infos.values())
        return observations, infos

    def _flight_dicts(self, live: list[str], idx: list[int], out):
        """Per-flight dicts of one step of flows: the flights flying before it (those that ended
        with their last observation and end infos) and the flights that entered on it."""
        obs, last = out.obs[0], out.last_obs()[0]
        rew, term, trunc, outcome = out.rewards[0].tolist(), out.terminated[0], out.truncated[0], out.outcome[0]
        slot_infos = self._slot_infos(out) if np.count_nonzero(outcome) else {}
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for a, i in zip(live, idx):  # the flights that flew this step
            ended = bool(outcome[i])
            observations[a] = last[i] if ended else obs[i]
            rewards[a] = rew[i]
            terminations[a] = bool(term[i])
            truncations[a] = bool(trunc[i])
            infos[a] = {"flight": self._index[a], "slot": i, **slot_infos.get(i, {})}
        tr = self.sim.traffic
        new = np.flatnonzero(tr.active[0] & (tr.age[0] == 0))
        sf = self._flights().slot_flight
        order = np.argsort(sf[new], kind="stable")
        entered = []
        for i in new[order].tolist():  # the flights that entered this step
            a = self.possible_agents[int(sf[i])]
            entered.append(a)
            observations[a] = obs[i]
            rewards[a] = 0.0
            terminations[a] = False
            truncations[a] = False
            infos[a] = {"flight": int(sf[i]), "slot": i, "entered": True}
        self.agents = [a for a, i in zip(live, idx) if not outcome[i]] + entered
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
        if self._over:
            raise RuntimeError("the episode is over: call reset()")
        out = self.sim.step_validated(a[None])
        self._over = bool(out.episode_over[0])
        infos = self._slot_infos(out) if np.count_nonzero(out.outcome) else {}
        self._update_agents()
        self.last_step = out
        return out.obs[0], out.rewards[0], out.terminated[0], out.truncated[0], infos

    def _update_agents(self) -> None:
        """``self.agents`` from the flying slots."""
        active = self.sim.traffic.active[0]
        if self.timed:
            self.agents = self._flying_flights()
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
        if placed.any():
            self._over = False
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
        self.sim.set_max_steps(require_int("max_steps", max_steps, min_value=1))

    # ------------------------------------------------------------------ scoring
    def episode_metrics(self) -> EpisodeMetrics:
        """Scores of the episode so far (final once ``env.agents`` is empty)."""
        return self.sim.episode_metrics(0)

    def conflicts(self):
        """Predicted conflicts and LoS of the flying aircraft now (``conflicts.detect``), slot indices."""
        from .conflicts import detect

        self._require_reset()
        st, sb = self.sim.traffic, self.sim.scenarios
        act = np.flatnonzero(st.active[0])
        res = detect(st.pos[0, act], st.vel[0, act], sb.sep_h[0, act], sb.sep_v[0, act], float(sb.lookahead[0]))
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
