"""Read-only per-copy views of a :class:`~nfair_env.sim.batch.Simulator`.

A :class:`CopyView` looks like the PettingZoo env to a single-env policy (``traffic`` as a
batch of one, ``scenario``, ``config``, ``agents``, ``agent_index``, ``n_slots``,
``observe_slots()``), so a user's ``policy.act(view)`` runs on copy b of a batch without a copy
of the state. (Batched policies take the whole batch: :mod:`baselines.adapter`.)
"""

from __future__ import annotations

import numpy as np

from ..metrics import EpisodeMetrics
from ..scenarios import Scenario
from .state import Traffic


class CopyView:
    """Copy ``b`` of ``sim``, seen as one env (read-only).

    Args:
        sim: the :class:`~nfair_env.sim.batch.Simulator`.
        b: copy index in [0, B).
    """

    def __init__(self, sim, b: int) -> None:
        if not 0 <= int(b) < sim.num_envs:
            raise ValueError(f"copy index must lie in [0, {sim.num_envs}), got {b!r}")
        self.sim = sim
        self.b = int(b)
        self.possible_agents = [f"aircraft_{i}" for i in range(sim.n_aircraft)]

    @property
    def config(self):
        return self.sim.config

    @property
    def scenario(self) -> Scenario:
        sc = self.sim.scenarios.scenarios[self.b]
        return self.sim.template if sc is None else sc

    @property
    def n_slots(self) -> int:
        return self.sim.n_aircraft

    @property
    def traffic(self) -> Traffic:
        """Copy b's traffic as a read-only batch of one, (1, N, ...) (views, no copy)."""
        return self.sim.traffic.take(self.b).read_only(copy=False)

    @property
    def agents(self) -> list[str]:
        """Names of copy b's flying aircraft."""
        return [self.possible_agents[i] for i in np.flatnonzero(self.sim.traffic.active[self.b])]

    def agent_index(self, agent: str) -> int:
        try:
            i = int(str(agent).rsplit("_", 1)[1])
        except (IndexError, ValueError):
            i = -1
        if not (str(agent).startswith("aircraft_") and 0 <= i < self.n_slots):
            raise ValueError(f"unknown agent {agent!r}; agents are aircraft_0 ... aircraft_{self.n_slots - 1}")
        return i

    @property
    def history(self) -> dict[str, np.ndarray]:
        """Copy b's recorded trajectory (:meth:`Simulator.history`; raises ValueError unless recorded)."""
        return self.sim.history(self.b)

    def observe_slots(self) -> np.ndarray:
        """(N, obs_dim) float32 observations of copy b now."""
        return self.sim.observe()[self.b]

    def episode_metrics(self) -> EpisodeMetrics:
        return self.sim.episode_metrics(self.b)
