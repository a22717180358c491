"""Adapters for RL libraries (each module imports its library; this package imports none).

* :mod:`nfair_env.wrappers.rllib`: an RLlib ``MultiAgentEnv`` and a shared-policy PPO config
  (needs ``pip install -e ".[rllib]"``, which pins gymnasium 1.2.x through Ray).
* :mod:`nfair_env.wrappers.torchrl`: the TorchRL ``PettingZooWrapper`` recipe that works
  with aircraft leaving the episode, and a native TorchRL env over the array step
  (``pip install -e ".[torchrl]"``).
"""
