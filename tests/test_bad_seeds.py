"""Every bad seed gives the same clear ValueError, in every view that takes one."""

from __future__ import annotations

import numpy as np
import pytest

import nfair_env
from nfair_env.sim import Simulator
from nfair_env.validation import SEED_RULE, InputError, require_seed

BAD = [1.5, -1, True, "3", np.float64(2.0), np.int64(-4), [0], {"a": 1}]
MESSAGE = "seed must be None or an integer >= 0"


def _views():
    """(name, callable(seed)) for every reset that takes a seed."""
    kw = {"n_aircraft": 3}
    views = [
        ("parallel_env.reset", lambda s: nfair_env.parallel_env("random_atc", **kw).reset(seed=s)),
        ("vector_env.reset", lambda s: nfair_env.vector_env("random_atc", num_envs=2, **kw).reset(seed=s)),
        ("vector_env.reset(list)", lambda s: nfair_env.vector_env("random_atc", num_envs=2, **kw).reset(seed=[0, s])),
        ("Simulator.reset", lambda s: Simulator("random_atc", 2, scenario_options=kw).reset(seed=s)),
    ]
    try:
        from training.vec_env import NfairVecEnv

        views += [("NfairVecEnv.seed", lambda s: NfairVecEnv("random_atc", env_kwargs=kw).seed(s)),
                  ("NfairVecEnv(seed=)", lambda s: NfairVecEnv("random_atc", env_kwargs=kw, seed=s))]
    except ImportError:  # pragma: no cover - training extras absent
        pass
    try:
        from nfair_env.wrappers.torchrl import NfairTorchRLVectorEnv, NfairTorchRLEnv

        views += [("NfairTorchRLEnv(seed=)", lambda s: NfairTorchRLEnv("random_atc", seed=s, **kw)),
                  ("NfairTorchRLEnv.set_seed", lambda s: NfairTorchRLEnv("random_atc", **kw).set_seed(s)),
                  ("NfairTorchRLVectorEnv(seed=)",
                   lambda s: NfairTorchRLVectorEnv("random_atc", num_envs=2, seed=s, **kw))]
    except ImportError:  # pragma: no cover - torchrl absent
        pass
    try:
        from nfair_env.wrappers.rllib import NfairMultiAgentEnv, shared_policy_ppo_config

        views += [("NfairMultiAgentEnv.reset", lambda s: NfairMultiAgentEnv({"scenario": "random_atc", **kw}).reset(seed=s)),
                  ("shared_policy_ppo_config", lambda s: shared_policy_ppo_config({}, seed=s))]
    except ImportError:  # ray is not installed in the main environment
        pass
    return views


VIEWS = _views()


@pytest.mark.parametrize("name,reset", VIEWS, ids=[n for n, _ in VIEWS])
@pytest.mark.parametrize("seed", BAD, ids=[repr(s) for s in BAD])
def test_bad_seed_is_the_same_value_error(name, reset, seed):
    if isinstance(seed, list) and name.endswith("(list)"):
        seed = [seed]  # a nested list inside the per-copy sequence
    with pytest.raises(ValueError, match=MESSAGE) as err:
        reset(seed)
    assert isinstance(err.value, InputError) and err.value.field == "seed"


def test_good_seeds_pass_and_the_rule_is_stated():
    assert require_seed(None) is None and require_seed(np.int64(7)) == 7 and require_seed(2**40) == 2**40
    assert SEED_RULE.startswith("None or an integer >= 0")
    obs, _ = nfair_env.vector_env("random_atc", num_envs=2, n_aircraft=3).reset(seed=np.array([1, 2]))
    assert obs.shape[0] == 2
    with pytest.raises(ValueError, match=rf"{MESSAGE}.*got 3 seeds for 2 copies"):
        nfair_env.vector_env("random_atc", num_envs=2, n_aircraft=3).reset(seed=[1, 2, 3])
