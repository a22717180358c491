"""The one adapter that flies a batched policy (:mod:`baselines.base`) in any face of the simulator.

* :func:`policy_actions`: (B, N, 3) env actions of a policy from a batch's traffic and scenarios:
  the evaluator (``sim.traffic``, ``sim.scenarios``, ``sim.observe``), the vector env
  (``venv.traffic``, ``venv.scenarios``, ``venv.sim.observe``), the residual and ownship hooks.
* :func:`act`: ``{agent: action}`` for the live agents of one PettingZoo env (its traffic is a
  batch of one); ``policy.act(env)`` of every policy is this call.

A :class:`~baselines.base.Policy`'s controls go through the env's action map
(:func:`nfair_env.dynamics.flying_actions`, per-slot limits of the batch); an
:class:`~baselines.base.ObservingPolicy` returns actions itself. Inactive slots get zeros.

>>> import nfair_env
>>> from baselines import NFPolicy
>>> from baselines.adapter import act
>>> env = nfair_env.parallel_env("paper5")
>>> _ = env.reset(seed=0)
>>> nf = NFPolicy()
>>> _ = env.step(act(nf, env))  # the same as env.step(nf.act(env))
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from nfair_env.dynamics import flying_actions

from .base import ObservingPolicy

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.sim.state import ScenarioBatch, Traffic

    from .base import EnvView


def policy_actions(
    policy: Any, traffic: Traffic, scenarios: ScenarioBatch, observe: Callable[[], np.ndarray] | None = None
) -> np.ndarray:
    """(B, N, 3) float32 env actions in [-1, 1] of a batched policy (zeros where inactive).

    Args:
        policy: a :class:`~baselines.base.Policy` (``controls``) or an
            :class:`~baselines.base.ObservingPolicy` (``actions``).
        traffic: the :class:`~nfair_env.sim.state.Traffic` of B copies.
        scenarios: their :class:`~nfair_env.sim.state.ScenarioBatch`.
        observe: ``() -> (B, N, obs_dim)`` observations of this state; needed by an
            observing policy only.

    Raises:
        ValueError: an observing policy without ``observe``.
    """
    if not isinstance(policy, ObservingPolicy):
        return flying_actions(policy.controls(traffic, scenarios), scenarios.limits, traffic.active)
    if observe is None:
        raise ValueError(f"policy {getattr(policy, 'name', policy)!r} reads the env's observations: pass observe=")
    a = np.array(policy.actions(traffic, scenarios, observe), dtype=np.float32)
    a[~np.asarray(traffic.active, dtype=bool)] = 0.0
    return a


def act(policy: Any, env: EnvView) -> dict[str, np.ndarray]:
    """``{agent: (3,) float32 action}`` of a batched policy for the live agents of one env.

    Args:
        policy: as :func:`policy_actions`.
        env: an :class:`~baselines.base.EnvView` (the PettingZoo env).
    """
    a = policy_actions(policy, env.traffic, env.scenarios, lambda: env.observe_slots()[None])[0]
    return {agent: a[env.agent_index(agent)] for agent in env.agents}


__all__ = ["act", "policy_actions"]
