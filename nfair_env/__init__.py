"""nfair_env: aircraft in 3D under the seed paper's model (1), as a PettingZoo parallel env.

>>> import nfair_env
>>> env = nfair_env.parallel_env(scenario="paper5")
>>> obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from .config import EnvConfig
from .env import NfairParallelEnv
from .scenarios import Scenario, list_scenarios, load_scenario, make_scenario

__version__ = "0.1.0"

raw_env = NfairParallelEnv
_CONFIG_FIELDS = {f.name for f in fields(EnvConfig)}


def parallel_env(
    scenario: str | Scenario = "paper5", render_mode: str | None = None, config: EnvConfig | None = None, **kwargs: Any
) -> NfairParallelEnv:
    """Make the parallel env.

    Args:
        scenario: a registered name (``list_scenarios()``), a JSON file path, or a Scenario.
        render_mode: None, "rgb_array" or "human".
        config: an :class:`EnvConfig`; or give its fields as keyword arguments.
        kwargs: EnvConfig fields (substeps, n_neighbours, ...) and scenario options
            (e.g. ``n_aircraft`` for "circle"/"random"). ``max_cycles`` (PettingZoo's name
            for the step limit) is accepted as an alias of ``max_steps``.
    """
    if "max_cycles" in kwargs:
        if "max_steps" in kwargs:
            raise ValueError("give either max_cycles or max_steps (the same limit), not both")
        kwargs["max_steps"] = kwargs.pop("max_cycles")
    cfg_kw = {k: kwargs.pop(k) for k in list(kwargs) if k in _CONFIG_FIELDS}
    if config is not None and cfg_kw:
        raise ValueError(f"give either config or its fields {sorted(cfg_kw)}, not both")
    return NfairParallelEnv(scenario, config or EnvConfig(**cfg_kw), render_mode, scenario_options=kwargs)


def env(**kwargs: Any):
    """The AEC version (PettingZoo's parallel-to-AEC conversion)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["EnvConfig", "NfairParallelEnv", "Scenario", "env", "list_scenarios", "load_scenario", "make_scenario",
           "parallel_env", "raw_env", "__version__"]
