"""Wrappers of the PettingZoo env (view options) and adapters for RL libraries.

View options, one concern each, composable around ``nfair_env.parallel_env`` (PettingZoo's
``BaseParallelWrapper``; attributes such as ``env.sim`` and ``env.traffic`` pass through):

* :class:`~nfair_env.wrappers.fixed_agents.FixedAgents`: a fixed agent list (finished aircraft stay,
  frozen), for libraries that need one (AgileRL).
* :class:`~nfair_env.wrappers.strict_actions.StrictActions`: the action dict's keys must be exactly
  ``env.agents`` (outermost when combined with ``FixedAgents``).
* :class:`~nfair_env.wrappers.action_repeat.ActionRepeat`: one decision held over K env steps.

Adapters (each module imports its library; this package imports none of them):

* :mod:`nfair_env.wrappers.rllib`: an RLlib ``MultiAgentEnv`` and a shared-policy PPO config
  (needs ``pip install -e ".[rllib]"``, which pins gymnasium 1.2.x through Ray).
* :mod:`nfair_env.wrappers.torchrl`: the TorchRL ``PettingZooWrapper`` recipe that works
  with aircraft leaving the episode, and a native TorchRL env over the array step
  (``pip install -e ".[torchrl]"``).
"""

from __future__ import annotations

from .action_repeat import ActionRepeat
from .fixed_agents import FixedAgents
from .strict_actions import StrictActions

__all__ = ["ActionRepeat", "FixedAgents", "StrictActions"]
