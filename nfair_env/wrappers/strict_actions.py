"""Strict actions: ``step`` needs exactly one action per agent in ``env.agents`` (nfair 0.1's rule).

The env itself is lenient: it ignores entries for agents that have finished, as TorchRL, RLlib and
AgileRL send actions for every possible agent. :class:`StrictActions` rejects them (and, like the
env, missing and unknown names) before the env sees the dict.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from ..env import action_keys_message


class StrictActions(BaseParallelWrapper):
    """A parallel env whose ``step`` requires the action dict's keys to be exactly ``env.agents``.

    Entries for finished agents, missing agents and unknown names raise ``ValueError`` (the
    env underneath still checks the values: shape (3,), finite). Put it outermost when combined
    with :class:`~nfair_env.wrappers.fixed_agents.FixedAgents` (then ``env.agents`` is the fixed
    list, so frozen agents need an entry too): ``StrictActions(FixedAgents(env))``.

    Args:
        env: a PettingZoo parallel env (an nfair env or a wrapper of one).
    """

    def __init__(self, env: ParallelEnv) -> None:
        super().__init__(env)

    def step(self, actions: dict[str, Any]):
        # before a reset, after the episode and for a non-dict the env's own error comes first
        if isinstance(actions, dict) and not self.env.unwrapped.episode_over:
            listed = self.env.agents
            if len(actions) != len(listed) or any(a not in actions for a in listed):
                raise ValueError(action_keys_message(actions, listed, self.env.possible_agents, strict=True))
        return self.env.step(actions)
