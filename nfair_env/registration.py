"""Gymnasium ids of nfair's envs, registered on ``import nfair_env`` (entry-point strings: nothing heavy is imported).

>>> import gymnasium as gym, nfair_env
>>> env = gym.make("nfair/Ownship-v0", traffic_policy="mvp")
>>> envs = gym.make_vec("nfair/Ownship-v0", num_envs=64, vectorization_mode="vector_entry_point")

Without importing nfair_env first, Gymnasium's module prefix imports it:
``gym.make("nfair_env:nfair/Ownship-v0")``. (Gymnasium 1.x has no ``gymnasium.envs``
entry-point plugin loading any more: 1.0 removed it, so an installed package cannot
register ids without being imported.)
"""

from __future__ import annotations

#: id -> (entry point, vector entry point)
GYMNASIUM_IDS: dict[str, tuple[str, str]] = {
    "nfair/Ownship-v0": ("nfair_env.ownship.env:OwnshipEnv", "nfair_env.ownship.vector:OwnshipVectorEnv"),
}


def register_envs() -> None:
    """Register :data:`GYMNASIUM_IDS` with Gymnasium (idempotent: ids already there are kept)."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry, vector_entry) in GYMNASIUM_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry, vector_entry_point=vector_entry)


__all__ = ["GYMNASIUM_IDS", "register_envs"]
