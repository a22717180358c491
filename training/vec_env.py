"""SB3 ``VecEnv`` adapter: one VecEnv slot per aircraft slot, over B copies of the batched simulator.

:class:`NfairVecEnv` is a reshape of one :class:`nfair_env.sim.Simulator` with ``n_envs``
copies (B) of ``scenario``: every aircraft slot of every copy is one SB3 environment, so one
policy is shared by all aircraft (parameter sharing). ``num_envs = n_envs * N``; slot
``k * N + i`` is aircraft ``i`` of copy ``k``. One step is one batched simulator step (no
loop over copies, no per-agent dicts); only the slots that end are handled one by one.

Per-aircraft episode semantics (what SB3's PPO/SAC buffers see):

* An aircraft that terminates (arrival, collision, leaving the workspace) or is truncated
  (the env's ``max_steps``) gives ``done = True`` on that step, with
  ``infos[k]["terminal_observation"]`` = the env's real observation of that aircraft at the
  end and ``infos[k]["TimeLimit.truncated"] = truncated and not terminated``. The env's own
  per-slot info (``outcome``, ``reward_terms``, ``episode_metrics``) is merged into the same
  dict. ``TimeLimit.truncated`` is present (False) in every info, as in ``DummyVecEnv``.
* ``respawn=True`` (training, the default): the finished slot is refilled at once by
  ``env.respawn([slot])`` (continuous traffic, fixed agent count); the observation returned
  for it is the new aircraft's first observation. If a respawn fails (no separated start
  found), the copy is reset and every other aircraft of that copy is cut with ``done = True``,
  ``TimeLimit.truncated = True`` and its current observation as terminal observation. When
  every aircraft of a copy has finished at once (e.g. the env's truncation at ``max_steps``),
  the copy is reset.
* ``respawn=False`` (evaluation, faithful episodes): a finished aircraft gives ``done = True``
  exactly once; until every aircraft of its copy has finished, its slot is *dead*: zero
  observation, reward 0, ``done = False``, ``infos[k]["dead"] = True``, and its actions are
  ignored. When the last aircraft of the copy finishes, the copy is reset and all its slots
  (dead ones included, without a second ``done``) continue with the new episode's first
  observations. SB3 cannot drop samples, so dead steps do enter the buffers, but they never
  contaminate the returns of real aircraft: each real trajectory ends at its own ``done``
  (GAE/n-step targets stop there), and a dead chain only bootstraps into *later* samples.
  Use ``respawn=True`` to train; dead steps are wasted samples.

Flows (timed scenarios, e.g. ``NfairVecEnv("flow", ...)``): continuous traffic comes from the
scenario's own demand, not from respawning (``respawn`` defaults to None: flows for a timed
scenario, respawning otherwise; ``respawn=True`` with a timed scenario is an error). Each
VecEnv index is a *slot*; each flight flown in it is one slot-episode:

* a slot whose flight ends gives ``done = True`` with ``terminal_observation`` (the flight's
  last observation, taken before a new flight may take the slot on the same step),
  ``TimeLimit.truncated``, ``outcome``, ``reward_terms``, ``flight`` (its index in the demand)
  and ``episode = {"r": return, "l": length (VecEnv steps), "flight": f}`` (SB3's Monitor keys,
  so ``ep_info_buffer`` logs per-flight returns; do not wrap in ``VecMonitor``, which would
  count the empty steps between flights);
* a new flight entering a slot starts its slot-episode with its first observation as that
  slot's row (``infos[k]["entered"] = True``, ``flight``); a :class:`SlotHook` gets it as
  ``on_respawn``, so per-slot controller memory starts clean;
* an empty slot (no flight) is *dead*: zero observation, reward 0, ``done = False``,
  ``infos[k]["dead"] = True``, actions ignored. The flow family's ``slots`` (its capacity)
  sets how many rows are dead on average (slots - mean airborne);
* when the copy's episode ends (its horizon, or every flight has entered and ended) the
  slots still flying are truncated (``done``, ``TimeLimit.truncated = True``) and the copy
  is reset with the next seed of its generator (a new demand).

Seeding: :meth:`seed` (called by ``PPO(..., seed=s)``) builds one ``numpy`` generator per copy
from ``SeedSequence(s)``; every reset of a copy (the first and the automatic ones) draws its
``reset(seed=...)`` from that copy's generator, so runs with the same seed are identical.

Hooks: ``action_transform(sim, actions (B, N, 3)) -> (B, N, 3)`` is applied to the batch's
actions before it is stepped; a :class:`SlotHook` (used by :mod:`training.residual` and
:mod:`training.schedule`) can also set the action space (e.g. a discrete choice), extend the
observation, reshape the reward and follow resets and respawns, on the whole batch at once.

Decisions held over several simulator steps (``decision_every = K > 1``): one VecEnv step is
K simulator steps with the policy's action held, while the hook's ``transform`` runs at every
simulator step (so a base controller inside the hook, the NF or MVP, still flies every step
on the current state). The reward of a slot is the sum over the K steps up to its end; a slot
that ends at inner step k < K reports ``done`` with its terminal observation at k, and the
aircraft respawned into it flies the remaining inner steps under the held action, uncredited
(its first transition starts from the observation returned at the end of the K steps). This
is how a decision interval of 10 s is trained while the dynamics and the base controller run
at 1 s (``substeps`` instead would hold the base controller's output too).
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from nfair_env.sim import OUTCOME_NAMES, CopyView, Simulator

ActionTransform = Callable[[Simulator, np.ndarray], np.ndarray]


#: Evaluation suites' held-out seeds lie in [HELD_OUT_MIN, HELD_OUT_MAX) (``training.suites``);
#: training reset seeds are drawn from [0, 2**31) and redrawn if they fall in that band.
HELD_OUT_MIN = 10_000
HELD_OUT_MAX = 2**20


class SlotHook:
    """Hook into :class:`NfairVecEnv`, called on the whole batch (no-op defaults; see :mod:`training.residual`).

    Call order per step: ``transform`` on the policy's actions; the simulator steps;
    ``terminal`` on the terminal observations of the slots that ended; then resets
    (``on_reset``) and respawns (``on_respawn``); then ``observe`` on the observations
    returned for the current state.
    """

    def observation_space(self, base: spaces.Box) -> spaces.Box:
        return base

    def action_space(self, base: spaces.Box) -> spaces.Space:
        """The per-slot action space the learner sees (default: the env's Box(-1, 1, (3,)))."""
        return base

    def reward(self, sim: Simulator, out: Any, rewards: np.ndarray) -> np.ndarray:
        """(B, N) env rewards of one simulator step (``out``: its StepOutput) -> rewards to learn from."""
        return rewards

    def setup(self, sim: Simulator) -> None:
        """Called once with the simulator before the first reset."""

    def on_reset(self, sim: Simulator, copies: np.ndarray) -> None:
        """The copies ``copies`` (index array) were reset."""

    def on_respawn(self, sim: Simulator, mask: np.ndarray) -> None:
        """New aircraft were placed into the (B, N) ``mask`` slots."""

    def observe(self, sim: Simulator, obs: np.ndarray) -> np.ndarray:
        """(B, N, obs_dim) observations of the current state -> returned observations (B, N, obs_dim')."""
        return obs

    def terminal(self, sim: Simulator, obs: np.ndarray, copies: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(M, obs_dim) terminal observations of the slots (copies[m], slots[m]) that just ended -> returned ones."""
        return obs

    def transform(self, sim: Simulator, actions: np.ndarray) -> np.ndarray:
        """(B, N, ...) policy actions (B, N, 3) for a Box, (B, N) ints for a Discrete space) ->
        (B, N, 3) env actions to step with. Called at every simulator step."""
        return actions


class NfairVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``n_envs`` copies of the batched simulator, one slot per aircraft.

    Args:
        scenario: scenario name, JSON path or :class:`nfair_env.Scenario` (as ``parallel_env``).
        n_envs: number of copies B (>= 1).
        env_kwargs: keyword arguments of ``nfair_env.parallel_env`` (EnvConfig fields such as
            ``substeps``/``max_steps`` and scenario options such as ``n_aircraft``).
        respawn: continuous traffic by respawning (True, training) or faithful episodes
            (False); None (default): flows for a timed scenario (its demand is the continuous
            traffic; ``True`` is then an error), else True. See the module docstring.
        action_transform: optional ``f(sim, actions (B, N, 3)) -> (B, N, 3)`` applied before
            stepping (after the hook's ``transform``).
        hook: optional :class:`SlotHook`.
        seed: optional seed (same as calling :meth:`seed` before the first reset).
        decision_every: simulator steps per VecEnv step, the policy's action held over them
            (>= 1; see the module docstring).

    Attributes:
        sim: the :class:`~nfair_env.sim.Simulator`. envs: one read-only
        :class:`~nfair_env.sim.CopyView` per copy. n_aircraft: N slots per copy.
        base_observation_space: the env's per-agent Box (``observation_space`` may be
        extended by the hook).
    """

    def __init__(
        self,
        scenario: Any = "random_atc",
        n_envs: int = 1,
        env_kwargs: dict[str, Any] | None = None,
        respawn: bool | None = None,
        action_transform: ActionTransform | None = None,
        hook: SlotHook | None = None,
        seed: int | None = None,
        decision_every: int = 1,
    ) -> None:
        from nfair_env.config import EnvConfig, split_kwargs
        from nfair_env.validation import require_int

        require_int("n_envs", n_envs, min_value=1)
        self.decision_every = require_int("decision_every", decision_every, min_value=1, max_value=10_000)
        self.env_kwargs = dict(env_kwargs or {})
        cfg_kw, options = split_kwargs(self.env_kwargs)
        self.sim = Simulator(scenario, int(n_envs), EnvConfig(**cfg_kw), options, autoreset_mode="disabled")
        self.n_copies = self.sim.num_envs
        self.n_aircraft = self.sim.n_aircraft
        self.envs = [CopyView(self.sim, k) for k in range(self.n_copies)]
        self.scenario = scenario
        #: flows: the scenario's demand enters and leaves (module docstring), no respawning
        self.flows = self.sim.timed
        if self.flows and respawn:
            raise ValueError("respawn=True does not apply to flows (a timed scenario such as 'flow'): its flights "
                             "enter and leave on the demand's schedule, which replaces respawning as the way to "
                             "train on continuous traffic; leave respawn=None")
        self.respawn = (not self.flows) if respawn is None else bool(respawn)
        self.action_transform = action_transform
        self.hook = hook if hook is not None else SlotHook()
        clip = float(self.sim.config.obs_clip)
        self.base_observation_space = spaces.Box(-clip, clip, (self.sim.obs_dim,), np.float32)
        obs_space = self.hook.observation_space(self.base_observation_space)
        act_space = self.hook.action_space(spaces.Box(-1.0, 1.0, (3,), np.float32))
        if not isinstance(act_space, (spaces.Box, spaces.Discrete)):
            raise ValueError(f"hook action space must be a Box or Discrete, got {act_space}")
        self.render_mode = None
        super().__init__(self.n_copies * self.n_aircraft, obs_space, act_space)
        self._obs_dim = int(np.prod(obs_space.shape))
        self._actions: np.ndarray | None = None
        self._rngs: list[np.random.Generator] | None = None
        self._seed_value: int | None = None
        self._dead = np.zeros((self.n_copies, self.n_aircraft), bool)
        self._ep_ret = np.zeros(self.num_envs)
        self._ep_len = np.zeros(self.num_envs, np.int64)
        self.hook.setup(self.sim)
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ seeding / reset
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the reset sequence of every copy (used from the next reset on).

        Returns ``[seed] * num_envs`` as SB3 expects one entry per slot (the copies draw
        their own reset seeds from ``SeedSequence(seed).spawn(n_envs)``).
        """
        from nfair_env.validation import require_seed

        seed = require_seed(seed)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seed_value = int(seed)
        children = np.random.SeedSequence(int(seed)).spawn(self.n_copies)
        self._rngs = [np.random.default_rng(c) for c in children]
        return [int(seed)] * self.num_envs

    def _next_seed(self, k: int) -> int:
        if self._rngs is None:
            self.seed(None)
        for _ in range(1000):  # bounded; P(in band) = 2**20 / 2**31 per draw
            s = int(self._rngs[k].integers(0, 2**31 - 1))
            if not HELD_OUT_MIN <= s < HELD_OUT_MAX:
                return s
        raise RuntimeError("could not draw a training seed outside the held-out band")

    def _reset_copies(self, copies: np.ndarray) -> None:
        """Reset the copies ``copies`` with seeds from their own generators."""
        self.sim.reset(seed=[self._next_seed(int(k)) for k in copies], copies=copies)
        self._dead[copies] = ~self.sim.traffic.active[copies] if self.flows else False
        self.hook.on_reset(self.sim, copies)

    def reset(self) -> VecEnvObs:
        self._reset_copies(np.arange(self.n_copies))
        self._ep_ret[:] = 0.0  # flows: per-flight returns (an automatic reset's rows are cleared by step)
        self._ep_len[:] = 0
        obs = self.hook.observe(self.sim, self.sim.observe())
        if self.flows:  # empty slots are dead (module docstring)
            obs = np.array(obs, copy=True)
            obs[self._dead] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs.reshape(self.num_envs, self._obs_dim).astype(np.float32, copy=True)

    # ------------------------------------------------------------------ step
    def step_async(self, actions: np.ndarray) -> None:
        from nfair_env.validation import InputError, require_action_values

        if isinstance(self.action_space, spaces.Discrete):
            a = np.asarray(actions)
            k = int(self.action_space.n)
            if a.size != self.num_envs or not np.issubdtype(a.dtype, np.integer) and not np.all(a == np.round(a)):
                raise InputError("actions", f"actions must be {self.num_envs} integers in [0, {k}), got shape "
                                            f"{a.shape} dtype {a.dtype}")
            a = a.reshape(self.n_copies, self.n_aircraft).astype(np.int64)
            if a.min() < 0 or a.max() >= k:
                raise InputError("actions", f"actions must be integers in [0, {k}), got values in "
                                            f"[{a.min()}, {a.max()}]")
            self._actions = a
            return
        a = require_action_values("actions", actions)
        if a.size != self.num_envs * 3:
            raise InputError("actions", f"actions must have {self.num_envs} rows of 3, got shape {a.shape}")
        if np.count_nonzero(np.isfinite(a)) != a.size:
            raise InputError("actions", "actions must be finite (no NaN or inf)")
        self._actions = np.minimum(np.maximum(a.reshape(self.n_copies, self.n_aircraft, 3), -1.0), 1.0)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        if self.flows:
            return self._step_flows()
        sim, hook = self.sim, self.hook
        held = self._actions
        self._actions = None
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        dones = np.zeros(self.num_envs, bool)
        total = None
        ended = np.zeros((self.n_copies, self.n_aircraft), bool)
        fresh_obs = False
        for _ in range(self.decision_every):  # bounded: K simulator steps per decision
            acts = hook.transform(sim, held)
            if self.action_transform is not None:
                acts = self.action_transform(sim, acts)
            out = sim.step_validated(np.asarray(acts, dtype=np.float64))
            r = hook.reward(sim, out, out.rewards).reshape(-1)
            if total is None:
                total = np.array(r, dtype=np.float64)
            else:  # slots that already ended in this decision are not credited (see the module docstring)
                total += np.where(dones, 0.0, r)
            step_ended = out.terminated | out.truncated
            fresh_obs = bool(step_ended.any())
            if fresh_obs:  # (an aircraft respawned and ended within one decision: its info wins; rare)
                ended |= step_ended
                new_dones = step_ended.reshape(-1).copy()
                self._handle_ended(out, step_ended, infos, new_dones)
                dones |= new_dones
        rewards = total.astype(np.float32)
        if fresh_obs:
            obs = hook.observe(sim, sim.observe())
        else:
            obs = hook.observe(sim, out.obs)
        if not self.respawn and self._dead.any():
            obs = np.array(obs, copy=True)
            obs[self._dead] = 0.0
            for k in np.flatnonzero((self._dead & ~ended).reshape(-1)).tolist():
                infos[k]["dead"] = True
        return obs.reshape(self.num_envs, self._obs_dim).astype(np.float32, copy=True), rewards, dones, infos

    def _handle_ended(self, out, ended: np.ndarray, infos: list[dict], dones: np.ndarray) -> None:
        """Infos of the slots that ended, then resets / respawns of their copies."""
        sim, n = self.sim, self.n_aircraft
        cb, sl = np.nonzero(ended)
        term_obs = self.hook.terminal(sim, out.obs[cb, sl], cb, sl)
        for m, (k, i) in enumerate(zip(cb.tolist(), sl.tolist())):  # only the slots that ended
            info = infos[k * n + i]
            info["outcome"] = OUTCOME_NAMES[int(out.outcome[k, i])]
            info["reward_terms"] = sim.reward_breakdown(k, i)
            if k in out.episode_metrics:
                info["episode_metrics"] = out.episode_metrics[k].to_dict()
            info["terminal_observation"] = np.asarray(term_obs[m], np.float32)
            info["TimeLimit.truncated"] = bool(out.truncated[k, i] and not out.terminated[k, i])
        over = out.episode_over.copy()
        if self.respawn:
            want = ended & ~over[:, None]
            if want.any():
                placed = sim.respawn(want)
                if placed.any():
                    self.hook.on_respawn(sim, placed)
                failed = np.flatnonzero((want & ~placed).any(axis=1))
                for k in failed.tolist():  # a respawn failed: cut the copy (others truncated as they are)
                    others = np.flatnonzero(sim.traffic.active[k] & ~want[k])
                    if others.size:
                        cut_obs = self.hook.terminal(sim, out.obs[k, others], np.full(others.size, k), others)
                        for m, i in enumerate(others.tolist()):
                            info = infos[k * n + i]
                            info.update({"outcome": "truncated", "respawn_failed": True})
                            info["terminal_observation"] = np.asarray(cut_obs[m], np.float32)
                            info["TimeLimit.truncated"] = True
                            dones[k * n + i] = True
                over[failed] = True
        else:
            self._dead |= ended & ~over[:, None]
        if over.any():
            self._reset_copies(np.flatnonzero(over))

    def _step_flows(self) -> VecEnvStepReturn:
        """One VecEnv step of flows (module docstring): K simulator steps, slots as slot-episodes."""
        sim, hook, n = self.sim, self.hook, self.n_aircraft
        held = self._actions
        self._actions = None
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        live0 = ~self._dead.reshape(-1)  # slots with a flight at the decision's start
        dones = np.zeros(self.num_envs, bool)
        total = np.zeros(self.num_envs)
        entered = np.zeros((self.n_copies, n), bool)
        for _ in range(self.decision_every):  # bounded: K simulator steps per decision
            acts = hook.transform(sim, held)
            if self.action_transform is not None:
                acts = self.action_transform(sim, acts)
            out = sim.step_validated(np.asarray(acts, dtype=np.float64))
            r = np.asarray(hook.reward(sim, out, out.rewards), dtype=np.float64).reshape(-1)
            total += np.where(live0 & ~dones, r, 0.0)  # credited to the flight that began the decision
            step_ended = out.terminated | out.truncated
            if step_ended.any():
                self._flows_ended(out, step_ended, infos, dones)
            tr = sim.traffic
            new = tr.active & (tr.age == 0) & ~out.reset_now[:, None]
            if new.any():
                hook.on_respawn(sim, new)
                entered |= new
            over = out.episode_over
            if over.any():
                self._reset_copies(np.flatnonzero(over))
                entered[over] = False
        tr = sim.traffic
        rewards = total.astype(np.float32)
        # per-flight returns: the decision's reward to the flights that flew it
        self._ep_ret += np.where(live0, total, 0.0)
        self._ep_len += live0
        for k in np.flatnonzero(dones).tolist():  # only the slots whose flight ended
            infos[k]["episode"] = {"r": float(self._ep_ret[k]), "l": int(self._ep_len[k]),
                                   "flight": infos[k].get("flight")}
        flying = tr.active.reshape(-1)
        self._ep_ret[dones | ~flying] = 0.0
        self._ep_len[dones | ~flying] = 0
        fresh = entered.reshape(-1)
        self._ep_ret[fresh] = 0.0
        self._ep_len[fresh] = 0
        now = np.stack([sim.flight_log.slot_flights(b) for b in range(self.n_copies)]).reshape(-1)
        for k in np.flatnonzero(fresh & flying).tolist():  # the slots a new flight entered
            infos[k]["entered"] = True
            infos[k]["flight"] = int(now[k])
        self._dead = ~tr.active
        obs = np.array(hook.observe(sim, sim.observe()), dtype=np.float32, copy=True)
        obs[self._dead] = 0.0
        for k in np.flatnonzero(self._dead.reshape(-1) & ~dones).tolist():
            infos[k]["dead"] = True
        return obs.reshape(self.num_envs, self._obs_dim), rewards, dones, infos

    def _flows_ended(self, out, ended: np.ndarray, infos: list[dict], dones: np.ndarray) -> None:
        """Infos of the slots whose flight ended on one simulator step (flows)."""
        sim, n = self.sim, self.n_aircraft
        cb, sl = np.nonzero(ended)
        term_obs = self.hook.terminal(sim, out.last_obs()[cb, sl], cb, sl)
        for m, (k, i) in enumerate(zip(cb.tolist(), sl.tolist())):  # only the slots that ended
            j = k * n + i
            if dones[j]:  # a flight that entered and ended within one decision: uncredited, skipped
                continue
            info = infos[j]
            info["outcome"] = OUTCOME_NAMES[int(out.outcome[k, i])]
            info["reward_terms"] = sim.reward_breakdown(k, i)
            info["flight"] = int(out.flight[k, i])
            if k in out.episode_metrics:
                info["episode_metrics"] = out.episode_metrics[k].to_dict()
            info["terminal_observation"] = np.asarray(term_obs[m], np.float32)
            info["TimeLimit.truncated"] = bool(out.truncated[k, i] and not out.terminated[k, i])
            dones[j] = True

    # ------------------------------------------------------------------ misc API
    def close(self) -> None:
        """Nothing to release."""

    def _copies(self, indices: VecEnvIndices) -> list[int]:
        """Copy index for each requested slot index."""
        if indices is None:
            idx: Iterable[int] = range(self.num_envs)
        elif isinstance(indices, (int, np.integer)):
            idx = [int(indices)]
        else:
            idx = [int(i) for i in indices]
        return [i // self.n_aircraft for i in idx]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the copy view of each requested slot (one entry per slot)."""
        return [getattr(self.envs[k], attr_name, None) if attr_name == "render_mode"
                else getattr(self.envs[k], attr_name) for k in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the copy views of the requested slots (once per copy)."""
        for k in sorted(set(self._copies(indices))):
            setattr(self.envs[k], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method once per distinct copy view; the result is repeated for each requested slot."""
        copies = self._copies(indices)
        results = {k: getattr(self.envs[k], method_name)(*method_args, **method_kwargs) for k in sorted(set(copies))}
        return [results[k] for k in copies]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._copies(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Rendering is not available on the batched adapter (render a PettingZoo env instead)."""
        return [None for _ in range(self.n_copies)]

    def copy_and_slot(self, index: int) -> tuple[int, int]:
        """(copy index, aircraft slot) of VecEnv slot ``index``."""
        return divmod(int(index), self.n_aircraft)
