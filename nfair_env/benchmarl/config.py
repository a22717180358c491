"""The settings of one nfair BenchMARL task (what a ``conf/task/nfair/<scenario>.yaml`` holds).

No BenchMARL import here: the config is validated without torch.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..scenarios import Scenario

#: The keys a task YAML (or a ``task.<key>=...`` hydra override) may set.
TASK_KEYS = ("scenario", "max_cycles", "scenario_options", "env_config")


@dataclass(frozen=True)
class NfairTaskConfig:
    """One BenchMARL task over :class:`nfair_env.wrappers.torchrl.NfairTorchRLVectorEnv`.

    Attributes:
        scenario: a registered scenario name (:func:`nfair_env.list_scenarios`), a path to a
            scenario ``.json`` file, or a :class:`~nfair_env.scenarios.Scenario` (Python API only).
        max_cycles: env steps per episode (>= 1), or None for the scenario's own limit. It is
            also BenchMARL's evaluation rollout length.
        scenario_options: scenario family options (e.g. ``{"n_aircraft": 8}``).
        env_config: :class:`nfair_env.EnvConfig` fields (e.g. ``{"substeps": 2}``).
    """

    scenario: str | Scenario
    max_cycles: int | None = None
    scenario_options: Mapping[str, Any] = field(default_factory=dict)
    env_config: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, (str, os.PathLike, Scenario)) or (isinstance(self.scenario, str)
                                                                            and not self.scenario):
            raise ValueError(f"scenario must be a registered name, a .json path or a Scenario, got {self.scenario!r}")
        if self.max_cycles is not None and (isinstance(self.max_cycles, bool) or not isinstance(self.max_cycles, int)
                                            or self.max_cycles < 1):
            raise ValueError(f"max_cycles must be an integer >= 1 or None, got {self.max_cycles!r}")
        for name in ("scenario_options", "env_config"):
            value = getattr(self, name)
            if value is None:
                object.__setattr__(self, name, {})
            elif not isinstance(value, Mapping):
                raise ValueError(f"{name} must be a mapping (a YAML dict), got {type(value).__name__}")
            else:
                object.__setattr__(self, name, dict(value))
        both = sorted(set(self.scenario_options) & set(self.env_config))
        if both:
            raise ValueError(f"keys {both} are given in both scenario_options and env_config")
        if "max_cycles" in self.env_config or "max_steps" in self.env_config:
            raise ValueError("set the episode length with max_cycles, not in env_config")

    @classmethod
    def from_dict(cls, config: Mapping[str, Any] | None) -> NfairTaskConfig:
        """From a task YAML's dict; unknown keys raise ValueError naming them and the allowed keys."""
        config = dict(config or {})
        unknown = sorted(set(config) - set(TASK_KEYS))
        if unknown:
            raise ValueError(f"unknown nfair task keys {unknown}; allowed: {list(TASK_KEYS)}")
        if "scenario" not in config:
            raise ValueError("an nfair task needs a 'scenario' (a registered name or a .json path)")
        return cls(**config)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``NfairTorchRLVectorEnv`` besides scenario, num_envs, seed, device."""
        kw: dict[str, Any] = {**self.scenario_options, **self.env_config}
        if self.max_cycles is not None:
            kw["max_cycles"] = self.max_cycles
        return kw
