"""nfair_env: aircraft in 3D under the seed paper's model (1), as a PettingZoo parallel env.

>>> import nfair_env
>>> env = nfair_env.parallel_env(scenario="paper5")
>>> obs, infos = env.reset(seed=0)
>>> venv = nfair_env.vector_env("random_atc", num_envs=1024, n_aircraft=5)   # batched: (B, N, ...) arrays

Versioned (PettingZoo's convention): ``from nfair_env import nfair_v0; nfair_v0.parallel_env(...)``.
Single-agent Gymnasium ids, registered on import (:mod:`nfair_env.registration`):
``gymnasium.make("nfair/Ownship-v0")``, ``gymnasium.make_vec("nfair/Ownship-v0", num_envs=64)``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import fields
from typing import Any

from .config import DEPRECATED_VIEW_FLAGS, EnvConfig, split_kwargs
from .env import NfairParallelEnv
from .scenarios import Scenario, list_scenarios, load_scenario, make_scenario
from .sim import Simulator
from .registration import register_envs
from .vector import NfairVectorEnv
from .validation import require_bool
from .wrappers import FixedAgents, StrictActions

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
    # the deprecated view flags become the wrappers that replace them (EnvConfig.strict_actions)
    flags = {k: require_bool(k, cfg_kw.pop(k)) for k in DEPRECATED_VIEW_FLAGS if k in cfg_kw}
    for k, v in flags.items():
        if v:
            warnings.warn(f"parallel_env({k}=True) is deprecated and goes in the next release: wrap the env in "
                          f"nfair_env.wrappers.{DEPRECATED_VIEW_FLAGS[k]} instead", DeprecationWarning, stacklevel=2)
    cfg = config or EnvConfig(**cfg_kw)
    strict = flags.get("strict_actions", cfg.strict_actions)
    keep = flags.get("keep_finished_agents", cfg.keep_finished_agents)
    if cfg.strict_actions or cfg.keep_finished_agents:
        cfg = dataclasses.replace(cfg, strict_actions=False, keep_finished_agents=False)
    env: Any = NfairParallelEnv(scenario, cfg, render_mode, scenario_options=kwargs)
    if keep:
        env = FixedAgents(env)
    if strict:
        env = StrictActions(env)
    return env  # wrapped only under the deprecated flags (the wrappers pass attributes through)


def vector_env(
    scenario: str | Scenario = "paper5", num_envs: int = 1, config: EnvConfig | None = None,
    autoreset_mode: str = "next_step", **kwargs: Any
) -> NfairVectorEnv:
    """Make the batched env: ``num_envs`` copies, arrays (B, N, ...) in and out.

    Args:
        scenario: a registered name, a JSON file path, or a Scenario.
        num_envs: B, the number of copies (>= 1).
        config: an :class:`EnvConfig`; or give its fields as keyword arguments.
        autoreset_mode: "next_step" (Gymnasium's default), "same_step" or "disabled".
        kwargs: EnvConfig fields and scenario options (e.g. ``n_aircraft``); ``max_cycles``
            is accepted as PettingZoo's name for ``max_steps``.
    """
    cfg_kw, options = split_kwargs(kwargs)
    if config is not None and cfg_kw:
        raise ValueError(f"give either config or its fields {sorted(cfg_kw)}, not both")
    return NfairVectorEnv(scenario, num_envs, config or EnvConfig(**cfg_kw), autoreset_mode, options)


def env(**kwargs: Any):
    """The AEC version (PettingZoo's parallel-to-AEC conversion)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))


register_envs()  # Gymnasium ids with entry-point strings (nothing heavy is imported)

__all__ = ["EnvConfig", "NfairParallelEnv", "NfairVectorEnv", "Scenario", "Simulator", "env", "list_scenarios",
           "load_scenario", "make_scenario", "parallel_env", "raw_env", "vector_env", "__version__"]


def __getattr__(name: str) -> Any:
    """Lazy submodules: ``nfair_env.replay`` works after a plain ``import nfair_env``."""
    if name == "replay":
        import importlib

        return importlib.import_module(".replay", __name__)
    raise AttributeError(f"module 'nfair_env' has no attribute {name!r}")
