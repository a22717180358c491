"""RLlib (Ray >= 2.50, new API stack) adapter: :class:`NfairMultiAgentEnv` and a shared-policy PPO config.

Why a module of the env package (``nfair_env.wrappers``) and not ``training/``: it adapts the
*environment* to a client's API, as a user of RLlib needs it without nfair's own SB3
training code; ``training/`` is nfair's trainer. Only this module imports Ray.

RLlib's own ``ParallelPettingZooEnv`` sets ``__all__`` to ``all(terminateds.values())`` and
``all(truncateds.values())`` over the agents of *this* step. When one aircraft terminates
(arrives, collides) on the step the others are truncated, neither is all-True, RLlib keeps
the episode open and steps an env with no agents left. Here ``__all__`` comes from the live
agents: the episode is over exactly when ``env.episode_over`` (every aircraft has ended;
for flows, the horizon or every flight entered and ended: ``env.agents`` may be empty for a
while between flights), and it is reported as truncated if any agent was truncated on that
step (RLlib then bootstraps those agents' values), else as terminated. Per-agent flags are
passed through unchanged.

Flows (timed scenarios, e.g. ``{"scenario": "flow", ...}``): agents are flights
(``flight_{f}``), entering on the step their first observation arrives and leaving on their
last; RLlib's multi-agent episodes take agents that join late. The step between flights
returns empty dicts and takes an empty action dict.

Example (one machine, 2 env runners)::

    import ray
    from nfair_env.wrappers.rllib import shared_policy_ppo_config
    ray.init(num_cpus=3, include_dashboard=False)
    algo = shared_policy_ppo_config({"scenario": "paper5", "max_cycles": 200}, num_env_runners=2).build_algo()
    result = algo.train()

RLlib's vectorised ``MultiAgentEnvRunner`` (``num_envs_per_env_runner``) cannot use nfair's
batched API: it always builds RLlib's ``SyncVectorMultiAgentEnv`` from one env per copy and
loops over them with per-agent dicts (only ``gym_env_vectorize_mode="sync"`` is implemented
for multi-agent envs), and there is no hook to hand it a ready batched env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from ray.rllib.env.multi_agent_env import MultiAgentEnv

import nfair_env

#: The policy id every aircraft maps to in :func:`shared_policy_ppo_config`.
SHARED_POLICY = "shared"


class NfairMultiAgentEnv(MultiAgentEnv):
    """An nfair parallel env as an RLlib ``MultiAgentEnv``.

    Args:
        config: RLlib's ``env_config`` (a dict or an ``EnvContext``): keyword arguments of
            :func:`nfair_env.parallel_env` (``scenario`` a registered name or a JSON path,
            ``max_cycles``, EnvConfig fields, scenario options).

    Attributes:
        par_env: the wrapped :class:`~nfair_env.NfairParallelEnv`.
        possible_agents: as in PettingZoo.
        agents: the agents of the last ``reset``/``step`` dicts, including those that ended
            on that step (RLlib's env checker wants every returned id in ``agents``).
        live_agents: the agents still flying (``par_env.agents``).
        observation_spaces, action_spaces: per-agent Boxes (obs ``(13 + 8K,)``, actions ``(3,)``).
    """

    def __init__(self, config: dict | None = None) -> None:
        super().__init__()
        kwargs = dict(config or {})
        self.par_env = nfair_env.parallel_env(**kwargs)
        self.possible_agents = list(self.par_env.possible_agents)
        self.agents = list(self.possible_agents)
        self.observation_spaces = {a: self.par_env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        # Old-API-stack attributes (a Dict over all agents), for tools that still read them.
        self.observation_space = gym.spaces.Dict(self.observation_spaces)
        self.action_space = gym.spaces.Dict(self.action_spaces)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self.agents = list(self.par_env.agents)
        return obs, infos

    def step(self, action_dict: dict[str, Any]):
        """Step with ``{agent: (3,) action}`` for the agents that got an observation last step.

        Returns:
            obs, rewards, terminateds, truncateds, infos (dicts over the agents of this step;
            ``terminateds`` and ``truncateds`` with ``"__all__"``, see the module docstring).
        """
        obs, rew, term, trunc, infos = self.par_env.step(action_dict)
        self.agents = list(obs)
        over = self.par_env.episode_over
        any_trunc = any(trunc.values())
        term["__all__"] = over and not any_trunc
        trunc["__all__"] = over and any_trunc
        return obs, rew, term, trunc, infos

    @property
    def live_agents(self) -> list[str]:
        """The agents still flying (they need an action next step)."""
        return list(self.par_env.agents)

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()


def shared_policy_ppo_config(
    env_config: dict,
    num_env_runners: int = 0,
    train_batch_size: int = 2000,
    minibatch_size: int = 500,
    num_epochs: int = 5,
    lr: float = 3e-4,
    hidden: tuple[int, ...] = (64, 64),
    seed: int | None = 0,
):
    """A PPO config where every aircraft uses one shared policy (``SHARED_POLICY``).

    Args:
        env_config: kwargs of :func:`nfair_env.parallel_env` (see :class:`NfairMultiAgentEnv`).
        num_env_runners: remote sampling workers (0: sample in the driver process).
        train_batch_size: agent steps per training iteration (per learner).
        minibatch_size, num_epochs, lr: PPO's SGD settings.
        hidden: MLP layer widths of the policy and value networks.
        seed: RLlib's seed (None: unseeded).

    Returns:
        a ``PPOConfig``; ``.build_algo()`` makes the algorithm.
    """
    from nfair_env.validation import require_seed

    seed = require_seed(seed)  # before ray is needed: the same error as every other bad seed

    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    if not isinstance(num_env_runners, int) or num_env_runners < 0:
        raise ValueError(f"num_env_runners must be an integer >= 0, got {num_env_runners!r}")
    if minibatch_size > train_batch_size:
        raise ValueError(f"minibatch_size must be <= train_batch_size, got {minibatch_size} > {train_batch_size}")
    config = (
        PPOConfig()
        .environment(NfairMultiAgentEnv, env_config=dict(env_config))
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1, rollout_fragment_length="auto")
        .multi_agent(policies={SHARED_POLICY}, policy_mapping_fn=lambda agent_id, episode, **kw: SHARED_POLICY)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    SHARED_POLICY: RLModuleSpec(model_config=DefaultModelConfig(fcnet_hiddens=list(hidden)))
                }
            )
        )
        .training(train_batch_size_per_learner=train_batch_size, minibatch_size=minibatch_size,
                  num_epochs=num_epochs, lr=lr)
    )
    if seed is not None:
        config = config.debugging(seed=seed)
    return config
