"""Action repeat (``decision_every``): one decision held over K env steps, Gymnasium's frame skip.

The PettingZoo counterpart of the SB3 adapter's ``decision_every`` (:mod:`training.vec_env`): one
step of the wrapped env is up to K steps of the env underneath with the same actions, the rewards
summed, so a policy decides every K steps while the dynamics (and the env's scoring) run at every step.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from ..validation import require_int

#: Most env steps one decision may hold (the SB3 adapter's bound on ``decision_every``).
MAX_REPEAT = 10_000


class ActionRepeat(BaseParallelWrapper):
    """A parallel env whose ``step`` holds the actions over ``repeat`` steps of the env underneath.

    One step returns, per agent that flew in it: its latest observation (for an agent that ended:
    its last one), the sum of its rewards over the inner steps, its termination / truncation flag
    (True if it ended in one of them) and its infos merged over them (later keys win; an ending
    agent's ``outcome``, ``reward_terms`` and ``episode_metrics`` are kept). An agent that ends at
    inner step k < K is not stepped again. The decision ends early when the episode is over or when
    an agent enters (flows: a new flight needs its own first action); it is then in the returned
    dicts as the env gave it (reward 0, flags False, ``entered``).

    Args:
        env: a PettingZoo parallel env (an nfair env or a wrapper of one).
        repeat: K >= 1, env steps per decision (1: the env as it is).

    Raises:
        InputError: ``repeat`` not an integer in [1, 10000].
    """

    def __init__(self, env: ParallelEnv, repeat: int) -> None:
        super().__init__(env)
        k = require_int("repeat", repeat, min_value=1, max_value=MAX_REPEAT)
        assert k is not None  # (allow_none is off)
        self.repeat: int = k

    def step(self, actions: dict[str, Any]):
        obs, rew, term, trunc, infos = self.env.step(actions)
        obs, rew, term, trunc, infos = dict(obs), dict(rew), dict(term), dict(trunc), dict(infos)
        for _ in range(self.repeat - 1):  # bounded: K - 1 more env steps
            live = self.env.agents
            if self.env.unwrapped.episode_over or any(a not in actions for a in live):
                break
            o, r, te, tr, inf = self.env.step({a: actions[a] for a in live})
            obs.update(o)
            for a, v in r.items():
                rew[a] = rew[a] + v if a in rew else v
            for a in te:
                term[a] = bool(term.get(a, False) or te[a])
                trunc[a] = bool(trunc.get(a, False) or tr[a])
                infos[a] = {**infos.get(a, {}), **inf[a]}
        return obs, rew, term, trunc, infos
