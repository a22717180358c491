"""The policy protocols shared by every reference policy and learned-policy wrapper, and the view of
an env that :mod:`baselines.adapter` reads to fly one.

One batched protocol: a policy maps the traffic of B copies to (B, N, 3). A reference policy
returns physical controls (:class:`Policy`); a learned one, whose output is already in the env's
action box, also reads the env's observations and returns actions (:class:`ObservingPolicy`).
Both hold their controls for ``scenarios.hold_time`` (dt x the simulator's substeps).
:mod:`baselines.adapter` flies either in the PettingZoo env, the vector env and the evaluator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.sim.state import ScenarioBatch, Traffic


@runtime_checkable
class EnvView(Protocol):
    """What the adapter reads of one env: the PettingZoo env (:class:`nfair_env.env.NfairParallelEnv`)
    satisfies it. Baselines name this protocol, never the env class, so they do not depend on the
    PettingZoo view (an import contract checks it).

    Attributes:
        agents: the live agents. traffic: the env's :class:`~nfair_env.sim.state.Traffic` as a
            batch of one, (1, N, ...). scenarios: its (B = 1)
            :class:`~nfair_env.sim.state.ScenarioBatch` (per-slot limits and zones; for flows the
            live slot rows).
    """

    agents: list[str]

    @property
    def traffic(self) -> Traffic: ...

    @property
    def scenarios(self) -> ScenarioBatch: ...

    def agent_index(self, agent: str) -> int: ...

    def observe_slots(self) -> np.ndarray: ...


@runtime_checkable
class Policy(Protocol):
    """A batched reference policy: ``controls(traffic, scenarios) -> (B, N, 3)``.

    ``controls`` returns physical [u, w, omega] in the scenarios' units for every slot of B
    copies (zeros where inactive), held for ``scenarios.hold_time``. Memory, if any, follows
    ``traffic.age`` (0: a new aircraft in the slot) and ``scenarios.scenario_id`` (a new episode).
    An optional ``reset(env)`` forgets memory and counters.
    """

    name: str

    def controls(self, traffic: Traffic, scenarios: ScenarioBatch) -> np.ndarray: ...


@runtime_checkable
class ObservingPolicy(Protocol):
    """A batched policy that reads the env's observations (a learned one) and returns actions:
    ``actions(traffic, scenarios, observe) -> (B, N, 3)`` float32 in [-1, 1].

    ``observe`` is a callable giving the (B, N, obs_dim) float32 observations of this state (call
    it only when needed: a model that holds its decision for several steps need not observe).
    """

    name: str

    def actions(self, traffic: Traffic, scenarios: ScenarioBatch, observe: Callable[[], np.ndarray]) -> np.ndarray: ...
