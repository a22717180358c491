"""Single-agent Gymnasium views: one learning ownship among resolver-flown traffic.

* :class:`OwnshipEnv` (``gymnasium.make("nfair/Ownship-v0", ...)``): a ``gymnasium.Env``, B = 1.
* :class:`OwnshipVectorEnv` (``gymnasium.make_vec("nfair/Ownship-v0", num_envs=B)``): a native
  ``gymnasium.vector.VectorEnv``, B copies in one batched simulator.
* :class:`OwnshipCore`: what both are, over :class:`nfair_env.sim.Simulator`.
"""

from __future__ import annotations

from .core import TRAFFIC_POLICIES, OwnshipCore, OwnshipStep, make_traffic_policy
from .env import DEFAULT_SCENARIO, OwnshipEnv
from .vector import OwnshipVectorEnv

__all__ = ["DEFAULT_SCENARIO", "TRAFFIC_POLICIES", "OwnshipCore", "OwnshipEnv", "OwnshipStep", "OwnshipVectorEnv",
           "make_traffic_policy"]
