"""Frozen, validated configuration dataclasses.

Every invalid value raises ``ValueError`` naming the field and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

#: Reward terms understood by :mod:`nfair_env.rewards`, with their default weights.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "progress": 1.0,
    "los": -1.0,
    "collision": -100.0,
    "arrival": 50.0,
    "control_effort": -0.05,
    "time": -0.01,
    "left_workspace": -100.0,
    "detour": 0.0,
}


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    _check_finite(name, value)
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Run-time settings of the environment that are not part of a scenario.

    Attributes:
        substeps: integration substeps per env step (>= 1). One env step holds the action
            for ``substeps * scenario.dt`` time; dynamics, conflict detection and scoring run
            at every substep.
        max_steps: env steps before truncation; ``None`` uses the scenario's value.
        n_neighbours: K, the number of nearest neighbours in each observation (>= 0).
        sensing_radius: radius (scenario length units) within which neighbours are observed;
            ``None`` uses the scenario's value.
        reward_weights: weight per named reward term (see :mod:`nfair_env.rewards`); names
            not given keep their defaults, unknown names are an error.
        render_size: (height, width) of ``rgb_array`` frames in pixels.
        record_history: keep every substep's positions and controls (needed by
            :func:`nfair_env.render.plot_episode`; on by default when a render mode is set).
        obs_clip: observations are clipped to [-obs_clip, obs_clip] (the Box bounds).
        strict_actions: if True, ``step`` requires exactly one action per live agent and
            rejects actions for finished agents (nfair 0.1 behaviour); if False (the
            default) actions for finished agents are ignored, as TorchRL, RLlib and AgileRL
            send them.
        keep_finished_agents: if True, a finished aircraft stays in ``env.agents`` until the
            whole episode ends (for libraries that need a fixed agent count, e.g. AgileRL):
            it is frozen where it ended, its observation is the one of its last step, its
            reward is 0, its termination/truncation flag stays True, and its info carries
            ``active=False``. ``env.agents`` empties when every aircraft has ended. This is
            outside PettingZoo's contract (a finished agent stays in ``agents``), hence opt-in.
    """

    substeps: int = 1
    max_steps: int | None = None
    n_neighbours: int = 4
    sensing_radius: float | None = None
    reward_weights: Mapping[str, float] = field(default_factory=dict)
    render_size: tuple[int, int] = (480, 640)
    record_history: bool = False
    obs_clip: float = 10.0
    strict_actions: bool = False
    keep_finished_agents: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
        if self.max_steps is not None and (not isinstance(self.max_steps, int) or self.max_steps < 1):
            raise ValueError(f"max_steps must be None or an integer >= 1, got {self.max_steps!r}")
        if not isinstance(self.n_neighbours, int) or self.n_neighbours < 0:
            raise ValueError(f"n_neighbours must be an integer >= 0, got {self.n_neighbours!r}")
        if self.sensing_radius is not None:
            _check_positive("sensing_radius", self.sensing_radius)
        unknown = set(self.reward_weights) - set(DEFAULT_REWARD_WEIGHTS)
        if unknown:
            raise ValueError(
                f"reward_weights has unknown terms {sorted(unknown)}; allowed: {sorted(DEFAULT_REWARD_WEIGHTS)}"
            )
        for name, value in self.reward_weights.items():
            _check_finite(f"reward_weights[{name!r}]", value)
        h, w = self.render_size
        if not (isinstance(h, int) and isinstance(w, int) and 32 <= h <= 4096 and 32 <= w <= 4096):
            raise ValueError(f"render_size must be two integers in [32, 4096], got {self.render_size!r}")

        if not (math.isfinite(self.obs_clip) and self.obs_clip > 0):
            raise ValueError(f"obs_clip must be finite and > 0, got {self.obs_clip!r}")
        for name in ("strict_actions", "keep_finished_agents"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")

    @property
    def weights(self) -> dict[str, float]:
        """All reward weights: the defaults updated with ``reward_weights``."""
        return {**DEFAULT_REWARD_WEIGHTS, **{k: float(v) for k, v in self.reward_weights.items()}}
