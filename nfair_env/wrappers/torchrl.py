"""TorchRL (>= 0.15) recipe: nfair through ``torchrl.envs.PettingZooWrapper``.

The settings that work with aircraft leaving the episode at different steps:

* ``use_mask=True``: TorchRL keeps a fixed ``(N,)`` agent axis and marks finished agents in
  ``("aircraft", "mask")``; it sends actions for every possible agent, which nfair ignores
  for finished ones (``EnvConfig(strict_actions=False)``, the default).
* ``done_on_any=False``: the root ``done`` is True only when every aircraft is done (the
  default ``True`` would reset the whole env at the first arrival).
* ``group_map={"aircraft": possible_agents}``: one group, so a shared policy sees a
  ``(..., N, obs_dim)`` tensor.
* ``return_state=True`` adds nfair's global state (``state``, ``(N * 13,)``) for centralised critics.

Do not combine with ``keep_finished_agents=True`` (TorchRL masks agents itself, and builds
its info spec from the reset infos).
"""

from __future__ import annotations

from typing import Any

import nfair_env

#: The TorchRL group holding every aircraft.
GROUP = "aircraft"


def make_torchrl_env(scenario: Any = "paper5", return_state: bool = True, device: str = "cpu", seed: int | None = None,
                     **kwargs: Any):
    """A TorchRL ``PettingZooWrapper`` around ``nfair_env.parallel_env(scenario, **kwargs)``.

    Args:
        scenario: registered name, JSON path or Scenario.
        return_state: add the global state under the root key ``"state"``.
        device: torch device of the tensordicts.
        seed: seed of the first reset (None: the env's default).
        kwargs: :func:`nfair_env.parallel_env` keyword arguments (``max_cycles``, EnvConfig
            fields, scenario options).

    Returns:
        the wrapper: keys ``("aircraft", "observation")`` (N, 13 + 8K), ``("aircraft", "action")``
        (N, 3), ``("aircraft", "reward" | "done" | "terminated" | "truncated" | "mask")`` (N, 1)
        or (N,), root ``done`` / ``terminated`` / ``truncated`` (1,), ``state`` (N * 13,).
    """
    from torchrl.envs import PettingZooWrapper

    if kwargs.get("keep_finished_agents"):
        raise ValueError("keep_finished_agents must be False with TorchRL (it masks finished agents itself)")
    env = nfair_env.parallel_env(scenario=scenario, **kwargs)
    return PettingZooWrapper(env, return_state=return_state, group_map={GROUP: list(env.possible_agents)},
                             use_mask=True, done_on_any=False, categorical_actions=False, seed=seed, device=device)
