"""Fixed agent count: finished aircraft stay in ``env.agents`` until every aircraft has ended.

For libraries that need the same agents at every step (e.g. AgileRL). This leaves PettingZoo's
contract (a finished agent leaves ``agents``), hence a wrapper that one opts into.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper


class FixedAgents(BaseParallelWrapper):
    """A parallel env whose ``agents`` is every possible agent while any aircraft flies.

    A finished aircraft stays in ``env.agents`` until the whole episode ends: it is frozen where
    it ended, its observation is the one of its last step, its reward is 0, its termination /
    truncation flag stays True, and ``infos[agent]["active"]`` is False (True while it flies, and
    at reset). Actions for frozen agents are ignored (their values are not looked at).
    ``env.agents`` empties when every aircraft has ended. Not for flows (timed scenarios):
    flights enter and leave; use ``nfair_env.vector_env`` or ``NfairTorchRLEnv`` for a fixed
    slot axis there.

    Args:
        env: an nfair parallel env (:class:`~nfair_env.env.NfairParallelEnv`, or a wrapper of one
            that keeps its agents, e.g. :class:`~nfair_env.wrappers.action_repeat.ActionRepeat`).

    Raises:
        ValueError: for a timed scenario.
    """

    def __init__(self, env: ParallelEnv) -> None:
        super().__init__(env)
        if getattr(env.unwrapped, "timed", False):
            raise ValueError(
                "FixedAgents (keep_finished_agents) does not apply to flows (timed scenarios): flights "
                "enter and leave; use nfair_env.vector_env or NfairTorchRLEnv for a fixed slot axis"
            )
        self.agents: list[str] = []
        self._slot = {a: i for i, a in enumerate(env.possible_agents)}
        n = len(self._slot)
        self._ended_term = np.zeros(n, bool)
        self._ended_trunc = np.zeros(n, bool)
        self._frozen_obs = np.zeros((n, 0), np.float32)  # (N, obs_dim) from the first reset

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.possible_agents)
        self._ended_term[:] = False
        self._ended_trunc[:] = False
        self._frozen_obs = np.stack([obs[a] for a in self.agents])
        return obs, {a: {**infos.get(a, {}), "active": True} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        listed = self.agents
        obs, rew, term, trunc, inner_infos = self.env.step(actions)
        slot, fobs = self._slot, self._frozen_obs
        for a, o in obs.items():  # the agents that flew this step
            i = slot[a]
            fobs[i] = o
            self._ended_term[i] |= bool(term[a])
            self._ended_trunc[i] |= bool(trunc[a])
        flying = set(self.env.agents)
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for a in listed:  # the per-agent dicts themselves (PettingZoo's API)
            i = slot[a]
            observations[a] = fobs[i].copy()
            rewards[a] = float(rew[a]) if a in rew else 0.0
            terminations[a] = bool(self._ended_term[i])
            truncations[a] = bool(self._ended_trunc[i])
            infos[a] = {**inner_infos.get(a, {}), "active": a in flying}
        self.agents = list(listed) if flying else []
        return observations, rewards, terminations, truncations, infos

    def step_slots(self, actions: np.ndarray):
        """The env's vectorised step over all slots (``NfairParallelEnv.step_slots``), keeping the fixed list."""
        out = self.env.step_slots(actions)
        self._ended_term |= out[2]
        self._ended_trunc |= out[3]
        self.agents = list(self.env.possible_agents) if self.env.agents else []
        return out

    def respawn(self, slots: np.ndarray, max_tries: int = 50) -> np.ndarray:
        """The env's ``respawn``; a refilled slot flies (and is scored) again."""
        s = np.asarray(slots, dtype=int).reshape(-1)
        placed = self.env.respawn(s, max_tries)
        self._ended_term[s[placed]] = False
        self._ended_trunc[s[placed]] = False
        self.agents = list(self.env.possible_agents) if self.env.agents else []
        return placed
