"""SB3 ``VecEnv`` adapter: one VecEnv slot per aircraft slot, over one or more env copies.

:class:`NfairVecEnv` runs ``n_envs`` copies of ``nfair_env.parallel_env(scenario, **env_kwargs)``
and exposes every aircraft slot of every copy as one SB3 environment, so that one policy is
shared by all aircraft (parameter sharing). ``num_envs = n_envs * N``; slot ``k * N + i`` is
aircraft ``i`` of copy ``k``. It steps the copies through their vectorised
``step_slots`` (no per-agent dicts).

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

Seeding: :meth:`seed` (called by ``PPO(..., seed=s)``) builds one ``numpy`` generator per copy
from ``SeedSequence(s)``; every reset of a copy (the first and the automatic ones) draws its
``reset(seed=...)`` from that copy's generator, so runs with the same seed are identical.

Hooks: ``action_transform(env_copy, actions (N, 3)) -> (N, 3)`` is applied to a copy's
actions before it is stepped; a :class:`SlotHook` (used by :mod:`training.residual`) can also
extend the observation and follow resets and respawns.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

ActionTransform = Callable[[Any, np.ndarray], np.ndarray]


#: Evaluation suites' held-out seeds lie in [HELD_OUT_MIN, HELD_OUT_MAX) (``training.suites``);
#: training reset seeds are drawn from [0, 2**31) and redrawn if they fall in that band.
HELD_OUT_MIN = 10_000
HELD_OUT_MAX = 2**20

class SlotHook:
    """Per-copy hook into :class:`NfairVecEnv` (no-op defaults; see :mod:`training.residual`).

    Methods get the copy index ``k`` and the copy's env. Call order per copy: ``on_reset``
    after each ``env.reset``; before a step ``transform``; after the step ``terminal`` for the
    slots that ended (their terminal observations), ``on_respawn`` after a successful respawn;
    then ``observe`` on the observations that are returned for the current state.
    """

    def observation_space(self, base: spaces.Box) -> spaces.Box:
        return base

    def setup(self, envs: Sequence[Any]) -> None:
        """Called once with the env copies before the first reset."""

    def on_reset(self, k: int, env: Any) -> None:
        """Copy ``k`` was reset."""

    def on_respawn(self, k: int, env: Any, slots: np.ndarray) -> None:
        """New aircraft were placed into ``slots`` of copy ``k``."""

    def observe(self, k: int, env: Any, obs: np.ndarray) -> np.ndarray:
        """(N, obs_dim) observations of the current state of copy ``k`` -> returned observations."""
        return obs

    def terminal(self, k: int, env: Any, obs: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(m, obs_dim) terminal observations of ``slots`` (that just ended) -> returned ones."""
        return obs

    def transform(self, k: int, env: Any, actions: np.ndarray) -> np.ndarray:
        """(N, 3) policy actions of copy ``k`` -> (N, 3) actions to step with."""
        return actions


class NfairVecEnv(VecEnv):
    """SB3 ``VecEnv`` over ``n_envs`` copies of an nfair parallel env, one slot per aircraft.

    Args:
        scenario: scenario name, JSON path or :class:`nfair_env.Scenario` (as ``parallel_env``).
        n_envs: number of env copies (>= 1).
        env_kwargs: keyword arguments of ``nfair_env.parallel_env`` (EnvConfig fields such as
            ``substeps``/``max_steps`` and scenario options such as ``n_aircraft``).
        respawn: continuous traffic (True, training) or faithful episodes (False); see the
            module docstring for the exact ``done`` semantics.
        action_transform: optional ``f(env_copy, actions (N, 3)) -> (N, 3)`` applied before
            stepping (after the hook's ``transform``).
        hook: optional :class:`SlotHook`.
        seed: optional seed (same as calling :meth:`seed` before the first reset).
        envs: ready-made env copies instead of building them (all must have the same N).

    Attributes:
        envs: the env copies. n_aircraft: N slots per copy. base_observation_space: the env's
        per-agent Box (``observation_space`` may be extended by the hook).
    """

    def __init__(
        self,
        scenario: Any = "random_atc",
        n_envs: int = 1,
        env_kwargs: dict[str, Any] | None = None,
        respawn: bool = True,
        action_transform: ActionTransform | None = None,
        hook: SlotHook | None = None,
        seed: int | None = None,
        envs: Sequence[Any] | None = None,
    ) -> None:
        if envs is None:
            import nfair_env

            if not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
                raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
            envs = [nfair_env.parallel_env(scenario, **dict(env_kwargs or {})) for _ in range(int(n_envs))]
        self.envs = list(envs)
        if not self.envs:
            raise ValueError("need at least one env copy")
        self.n_copies = len(self.envs)
        self.n_aircraft = int(self.envs[0].n_slots)
        if any(e.n_slots != self.n_aircraft for e in self.envs):
            raise ValueError("all env copies must have the same number of aircraft slots")
        self.scenario = scenario
        self.env_kwargs = dict(env_kwargs or {})
        self.respawn = bool(respawn)
        self.action_transform = action_transform
        self.hook = hook if hook is not None else SlotHook()
        self.base_observation_space = self.envs[0].observation_space(self.envs[0].possible_agents[0])
        obs_space = self.hook.observation_space(self.base_observation_space)
        act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.render_mode = getattr(self.envs[0], "render_mode", None)
        super().__init__(self.n_copies * self.n_aircraft, obs_space, act_space)
        self._obs_dim = int(np.prod(obs_space.shape))
        self._actions: np.ndarray | None = None
        self._rngs: list[np.random.Generator] | None = None
        self._seed_value: int | None = None
        self._dead = np.zeros((self.n_copies, self.n_aircraft), bool)
        self._obs = np.zeros((self.num_envs, self._obs_dim), np.float32)
        self.hook.setup(self.envs)
        if seed is not None:
            self.seed(seed)

    # ------------------------------------------------------------------ seeding / reset
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the reset sequence of every copy (used from the next reset on).

        Returns ``[seed] * num_envs`` as SB3 expects one entry per slot (the copies draw
        their own reset seeds from ``SeedSequence(seed).spawn(n_envs)``).
        """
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

    def _reset_copy(self, k: int) -> np.ndarray:
        env = self.envs[k]
        env.reset(seed=self._next_seed(k))
        self._dead[k] = False
        self.hook.on_reset(k, env)
        return self.hook.observe(k, env, env.observe_slots())

    def reset(self) -> VecEnvObs:
        n = self.n_aircraft
        for k in range(self.n_copies):
            self._obs[k * n:(k + 1) * n] = self._reset_copy(k)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    # ------------------------------------------------------------------ step
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        n = self.n_aircraft
        rewards = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, bool)
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        acts_all = np.clip(self._actions, -1.0, 1.0)
        self._actions = None
        for k, env in enumerate(self.envs):
            lo = k * n
            acts = self.hook.transform(k, env, acts_all[lo:lo + n])
            if self.action_transform is not None:
                acts = self.action_transform(env, acts)
            obs, rew, term, trunc, env_infos = env.step_slots(acts)
            obs = self.hook.observe(k, env, obs) if not (term | trunc).any() else obs
            rewards[lo:lo + n] = rew
            ended = np.flatnonzero(term | trunc)
            if ended.size:
                term_obs = self.hook.terminal(k, env, obs[ended], ended)
                for m, i in enumerate(ended):
                    info = infos[lo + i]
                    info.update(env_infos.get(int(i), {}))
                    info["terminal_observation"] = np.asarray(term_obs[m], np.float32)
                    info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                    dones[lo + i] = True
                obs = self._after_end(k, env, obs, ended, infos, dones)
            if not self.respawn and self._dead[k].any():
                obs = np.array(obs, copy=True)
                obs[self._dead[k]] = 0.0
                for i in np.flatnonzero(self._dead[k] & ~dones[lo:lo + n]):
                    infos[lo + i]["dead"] = True
            self._obs[lo:lo + n] = obs
        return self._obs.copy(), rewards, dones, infos

    def _after_end(self, k, env, obs, ended, infos, dones) -> np.ndarray:
        """Handle the slots of copy ``k`` that just ended; return the copy's next observations."""
        n, lo = self.n_aircraft, k * self.n_aircraft
        live = np.zeros(n, bool)
        live[[env.agent_index(a) for a in env.agents]] = True
        if not live.any():  # the whole copy is over
            return self._reset_copy(k)
        if not self.respawn:
            self._dead[k, ended] = True
            return self.hook.observe(k, env, obs)
        placed = env.respawn(ended)
        if placed.all():
            self.hook.on_respawn(k, env, ended)
            return self.hook.observe(k, env, env.observe_slots())
        # a respawn failed: cut the copy (others truncated with their current observation)
        others = np.flatnonzero(live & ~np.isin(np.arange(n), ended))
        if others.size:
            term_obs = self.hook.terminal(k, env, obs[others], others)
            for m, i in enumerate(others):
                info = infos[lo + i]
                info.update({"outcome": "truncated", "respawn_failed": True})
                info["terminal_observation"] = np.asarray(term_obs[m], np.float32)
                info["TimeLimit.truncated"] = True
                dones[lo + i] = True
        return self._reset_copy(k)

    # ------------------------------------------------------------------ misc API
    def close(self) -> None:
        for env in self.envs:
            env.close()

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
        """Attribute of the env copy of each requested slot (one entry per slot)."""
        return [getattr(self.envs[k], attr_name) for k in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the env copies of the requested slots (once per copy)."""
        for k in sorted(set(self._copies(indices))):
            setattr(self.envs[k], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method once per distinct copy; the result is repeated for each requested slot."""
        copies = self._copies(indices)
        results = {k: getattr(self.envs[k], method_name)(*method_args, **method_kwargs) for k in sorted(set(copies))}
        return [results[k] for k in copies]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._copies(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per env copy (not per slot); needs ``render_mode="rgb_array"``."""
        return [env.render() for env in self.envs]

    def copy_and_slot(self, index: int) -> tuple[int, int]:
        """(copy index, aircraft slot) of VecEnv slot ``index``."""
        return divmod(int(index), self.n_aircraft)
