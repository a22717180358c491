"""The policy interface shared by every reference policy and by learned-policy wrappers."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.config import EnvConfig
    from nfair_env.scenarios.base import Scenario
    from nfair_env.state import TrafficState


class EnvView(Protocol):
    """What a policy's single-env path reads of an env: the PettingZoo env
    (:class:`nfair_env.env.NfairParallelEnv`) satisfies it. Baselines name this protocol, never
    the env class, so they do not depend on the PettingZoo view (an import contract checks it).
    """

    agents: list[str]

    @property
    def scenario(self) -> Scenario: ...

    @property
    def traffic(self) -> TrafficState: ...

    @property
    def config(self) -> EnvConfig: ...

    def agent_index(self, agent: str) -> int: ...


def slot_limits(env: EnvView) -> Any:
    """The per-slot limits (N,) of a single env's flying aircraft: the scenario's, or for timed
    traffic (flows, whose scenario lists flights) the env's live slot rows (``env.slot_batch``)."""
    if env.scenario.is_timed:
        batch = getattr(env, "slot_batch", None)
        if batch is None:
            raise ValueError("flows (timed scenarios) need an env with slot_batch (the PettingZoo env)")
        return batch.limits.row(0)
    return env.scenario.limits


@runtime_checkable
class Policy(Protocol):
    """A policy acting in an :class:`nfair_env.env.NfairParallelEnv`.

    ``reset(env)`` is called after ``env.reset`` (it may read the scenario, e.g. goals and
    limits); ``act(env)`` returns ``{agent: action}`` for every agent in ``env.agents``, each
    action a (3,) float32 in [-1, 1] produced through the env's action map
    (:func:`nfair_env.dynamics.controls_to_actions`).
    """

    name: str

    def reset(self, env: "EnvView") -> None: ...

    def act(self, env: "EnvView") -> dict[str, np.ndarray]: ...


def actions_dict(env: "EnvView", actions: np.ndarray) -> dict[str, np.ndarray]:
    """(N_slots, 3) actions for all slots -> ``{agent: action}`` for the live agents."""
    return {a: actions[env.agent_index(a)] for a in env.agents}
