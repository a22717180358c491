"""``nfair/Ownship-v0``: one learning ownship among resolver-flown traffic, a single-agent Gymnasium env.

>>> import gymnasium as gym, nfair_env
>>> env = gym.make("nfair/Ownship-v0", traffic_policy="mvp")          # scenario "ownship_encounters"
>>> obs, info = env.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ..config import EnvConfig
from ..scenarios import Scenario
from ..sim.view import CopyView
from .core import OwnshipCore

#: The default scenario family: k intruders on collision courses with slot 0.
DEFAULT_SCENARIO = "ownship_encounters"


def split_env_kwargs(config: EnvConfig | None, kwargs: dict[str, Any]) -> tuple[EnvConfig, dict[str, Any]]:
    """(EnvConfig, scenario options) from ``config`` or EnvConfig fields among ``kwargs``."""
    from ..config import split_kwargs

    cfg_kw, options = split_kwargs(kwargs)
    if config is not None and cfg_kw:
        raise ValueError(f"give either config or its fields {sorted(cfg_kw)}, not both")
    return config if config is not None else EnvConfig(**cfg_kw), options


class _History(CopyView):
    """Copy 0 seen as one env, with its recorded history (the trails of :func:`render_frame`)."""

    @property
    def history(self) -> dict[str, np.ndarray]:
        return self.sim.history(self.b)


class OwnshipEnv(gymnasium.Env):
    """One learning ownship among traffic flown by a reference resolver (BlueSky-Gym style), version 0.

    A view of :class:`~nfair_env.ownship.core.OwnshipCore` with B = 1 (the batched simulator).

    * **Traffic**: every other slot flies ``traffic_policy`` (``"mvp"``: BlueSky's MVP;
      ``"nf-aircraft"``: the navigation function for aircraft; ``"direct"``: straight to its
      goal, no avoidance), one batched call per step. By default the traffic does not see
      the ownship (it resolves among itself only; avoiding it is the ownship's job):
      ``traffic_sees_ownship=True`` lets it see and avoid the ownship too.
    * **Observation**: ``Box(-obs_clip, obs_clip, (obs_dim,), float32)``, the ownship's row of
      the simulator's observations (own state and goal, then the ``n_neighbours`` nearest
      aircraft; layout: :mod:`nfair_env.observations`); ``obs_dim = 13 + 8 n_neighbours``
      with the default config.
    * **Action**: ``Box(-1, 1, (3,), float32)`` = [speed, flight-path angle, turn rate] through
      the env's action map (0 = desired speed, level, straight; finite values outside the
      box are clipped). NaN/inf or a wrong shape raise ``InputError`` (a ``ValueError``).
    * **Reward**: the ownship's reward of the multi-agent env (:mod:`nfair_env.rewards`:
      progress, detour, time, control effort, LoS, arrival, collision, leaving the workspace).
    * **Termination**: the ownship arrives, collides or leaves the workspace; **truncation**:
      the scenario's step limit (``max_steps``). The traffic's own arrivals end nothing.
    * **Info**: ``outcome`` (int: 0 flying, else :data:`nfair_env.sim.OUTCOME_NAMES`) and
      ``los`` (bool: the ownship was in loss of separation during this step).
    * **Seeding**: ``reset(seed=s)`` draws exactly the scenario of ``parallel_env(...).reset(seed=s)``;
      ``np_random`` is the simulator's generator.

    Args:
        scenario: a registered name (default ``"ownship_encounters"``), a JSON path or a Scenario.
        traffic_policy: ``"mvp"`` (default), ``"nf-aircraft"``, ``"direct"``, another batched
            name of ``baselines.registry``, or a batched policy object.
        ownship: the learning slot (default 0: the ownship of ``ownship_encounters``).
        traffic_sees_ownship: whether the traffic policy sees (and avoids) the ownship (default False).
        render_mode: None or ``"rgb_array"`` (an HxWx3 uint8 top/side view).
        config: an :class:`EnvConfig`, or give its fields as keyword arguments.
        kwargs: EnvConfig fields (``substeps``, ``n_neighbours``, ``max_steps``, ...) and
            scenario options (``n_intruders``, ``tcpa_min``, ...; ``n_aircraft`` for ``random_atc``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str | Scenario = DEFAULT_SCENARIO, traffic_policy: Any = "mvp", ownship: int = 0,
                 traffic_sees_ownship: bool = False, render_mode: str | None = None, config: EnvConfig | None = None,
                 **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        cfg, options = split_env_kwargs(config, kwargs)
        self.core = OwnshipCore(scenario, 1, traffic_policy, ownship, cfg, options, autoreset=False,
                                traffic_sees_ownship=traffic_sees_ownship)
        self.render_mode = render_mode
        if render_mode is not None:
            self.core.sim.enable_history()
        self._view = _History(self.core.sim, 0)
        clip = float(self.core.sim.config.obs_clip)
        self.observation_space = spaces.Box(-clip, clip, (self.core.obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    @property
    def sim(self):
        """The underlying :class:`~nfair_env.sim.Simulator` (B = 1); read it, do not write it."""
        return self.core.sim

    @property
    def traffic_policy(self) -> Any:
        return self.core.policy

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode -> (obs (obs_dim,) float32, info {})."""
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        super().reset(seed=seed)
        obs = self.core.reset(seed=seed)
        self._np_random = self.core.sim.np_random[0]
        return obs[0], {}

    def step(self, action: Any):
        """Fly one step -> (obs, reward, terminated, truncated, info); see the class docstring."""
        a = np.asarray(action) if not isinstance(action, np.ndarray) else action
        if a.shape != (3,):
            from ..validation import InputError

            raise InputError("action", f"action must have shape (3,) ([speed, climb, turn] in [-1, 1]), got shape "
                                       f"{a.shape}")
        out = self.core.step(a[None])
        info = {"outcome": int(out.outcome[0]), "los": bool(out.los[0])}
        return out.obs[0], float(out.reward[0]), bool(out.terminated[0]), bool(out.truncated[0]), info

    def render(self):
        """The current frame as (H, W, 3) uint8 (``render_mode="rgb_array"``), else None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from ..render import render_frame

        self.core.sim.require_reset()
        return render_frame(self._view)
