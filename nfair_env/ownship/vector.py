"""The native vector version of ``nfair/Ownship-v0``: B copies in one batched simulator.

>>> import gymnasium as gym, nfair_env
>>> envs = gym.make_vec("nfair/Ownship-v0", num_envs=64, vectorization_mode="vector_entry_point")
>>> obs, infos = envs.reset(seed=0)                          # (64, obs_dim) float32
>>> obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

It behaves as ``gym.make_vec("nfair/Ownship-v0", num_envs=B, vectorization_mode="sync")``
(a :class:`gymnasium.vector.SyncVectorEnv` of B :class:`~nfair_env.ownship.env.OwnshipEnv`)
does, step for step with the same seeds and actions (a test), but steps all copies in one
call of the simulator and one call of the traffic policy.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..config import EnvConfig
from ..scenarios import Scenario
from .core import OwnshipCore
from .env import DEFAULT_SCENARIO, split_env_kwargs


class OwnshipVectorEnv(VectorEnv):
    """B copies of :class:`~nfair_env.ownship.env.OwnshipEnv` stepped together (Gymnasium ``VectorEnv``).

    Spaces: ``single_observation_space`` / ``single_action_space`` are the single env's;
    ``observation_space`` is ``Box(B, obs_dim)``, ``action_space`` ``Box(-1, 1, (B, 3))``.
    ``step`` returns ``obs (B, obs_dim) float32, rewards (B,) float64, terminations (B,) bool,
    truncations (B,) bool, infos``. Autoreset: ``AutoresetMode.NEXT_STEP`` (the step after a
    copy's ownship ended resets that copy, ignores its action and returns its new first
    observation, reward 0, no termination). ``infos``: ``outcome`` (B,) int64 and ``los``
    (B,) bool, with the masks ``_outcome`` / ``_los`` (False for copies reset on this step;
    no keys when every copy was), as :class:`gymnasium.vector.SyncVectorEnv` gathers the
    single env's infos.

    Seeding: ``reset(seed=s)`` seeds copy b with ``s + b`` (``reset(seed=[s_0, ...])``: ``s_b``),
    so copy b is the single env reset with that seed.

    Args:
        num_envs: B >= 1.
        scenario, traffic_policy, ownship, traffic_sees_ownship, config, kwargs: as :class:`OwnshipEnv`.
        render_mode: None (no rendering in the vector version).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: str | Scenario = DEFAULT_SCENARIO, traffic_policy: Any = "mvp",
                 ownship: int = 0, traffic_sees_ownship: bool = False, config: EnvConfig | None = None,
                 render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"the vector ownship env does not render; render_mode must be None, got {render_mode!r}")
        cfg, options = split_env_kwargs(config, kwargs)
        self.core = OwnshipCore(scenario, num_envs, traffic_policy, ownship, cfg, options, autoreset=True,
                                traffic_sees_ownship=traffic_sees_ownship)
        self.num_envs = self.core.num_envs
        clip = float(self.core.sim.config.obs_clip)
        self.single_observation_space = spaces.Box(-clip, clip, (self.core.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    @property
    def sim(self):
        """The underlying :class:`~nfair_env.sim.Simulator` (B copies); read it, do not write it."""
        return self.core.sim

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        """Reset every copy -> (obs (B, obs_dim) float32, infos {})."""
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        return self.core.reset(seed=seed), {}

    def step(self, actions: Any):
        """Step every copy -> (obs, rewards, terminations, truncations, infos); see the class docstring."""
        out = self.core.step(actions)
        shown = ~out.reset_now
        infos: dict[str, np.ndarray] = {}
        if np.count_nonzero(shown):  # SyncVectorEnv's layout: no key when every copy was reset
            infos = {"outcome": out.outcome.astype(np.int64), "_outcome": shown, "los": out.los, "_los": shown.copy()}
        return out.obs, out.reward, out.terminated, out.truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""
