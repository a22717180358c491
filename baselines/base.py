"""The policy interface shared by every reference policy and by learned-policy wrappers."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.env import NfairParallelEnv


@runtime_checkable
class Policy(Protocol):
    """A policy acting in an :class:`nfair_env.env.NfairParallelEnv`.

    ``reset(env)`` is called after ``env.reset`` (it may read the scenario, e.g. goals and
    limits); ``act(env)`` returns ``{agent: action}`` for every agent in ``env.agents``, each
    action a (3,) float32 in [-1, 1] produced through the env's action map
    (:func:`nfair_env.dynamics.controls_to_actions`).
    """

    name: str

    def reset(self, env: "NfairParallelEnv") -> None: ...

    def act(self, env: "NfairParallelEnv") -> dict[str, np.ndarray]: ...


def actions_dict(env: "NfairParallelEnv", actions: np.ndarray) -> dict[str, np.ndarray]:
    """(N_slots, 3) actions for all slots -> ``{agent: action}`` for the live agents."""
    return {a: actions[env.agent_index(a)] for a in env.agents}
