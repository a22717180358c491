"""The multi-agent env under PettingZoo's versioned-module convention (as ``pettingzoo.mpe.simple_spread_v3``).

>>> from nfair_env import nfair_v0
>>> env = nfair_v0.parallel_env(scenario="random_atc", n_aircraft=5)    # PettingZoo ParallelEnv
>>> aec = nfair_v0.env(scenario="paper5")                                # the AEC conversion
>>> venv = nfair_v0.vector_env("random_atc", num_envs=64, n_aircraft=5)  # batched arrays

Version 0 is the env as :class:`nfair_env.env.NfairParallelEnv` documents it (its
``metadata["name"]`` is ``"nfair_v0"``); a change to its spaces, rewards or dynamics that
alters results gets a new module (``nfair_v1``) and leaves this one as it is.
"""

from __future__ import annotations

from . import env, parallel_env, raw_env, vector_env

__all__ = ["env", "parallel_env", "raw_env", "vector_env"]
