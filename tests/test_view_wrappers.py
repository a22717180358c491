"""The view options as wrappers (nfair_env.wrappers): FixedAgents, StrictActions, ActionRepeat.

The digests below were recorded with the ``EnvConfig(keep_finished_agents=, strict_actions=)`` flags
before they became wrappers (tests/view_cases.py); the wrapped env, spelled either way, reproduces
them step for step (observation bytes, rewards, flags, infos, agent lists).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import nfair_env
from nfair_env import EnvConfig
from nfair_env.wrappers import ActionRepeat, FixedAgents, StrictActions
from tests.view_cases import run_episode, staggered

#: name: (how to build the wrapped env, the deprecated flags, seed, steps, send_finished, noise, digest)
CASES = {
    "keep_staggered": (
        lambda: FixedAgents(nfair_env.parallel_env(scenario=staggered(), max_cycles=200)),
        {"keep_finished_agents": True},
        0,
        250,
        True,
        0.0,
        "adc7acbc662bc6e9",
    ),
    "keep_paper5": (
        lambda: FixedAgents(nfair_env.parallel_env(scenario="paper5", max_cycles=60)),
        {"keep_finished_agents": True},
        3,
        80,
        True,
        0.5,
        "7692d7690c66cb7d",
    ),
    "keep_circle_noisy": (
        lambda: FixedAgents(nfair_env.parallel_env(scenario="circle", n_aircraft=6, max_cycles=120)),
        {"keep_finished_agents": True},
        1,
        150,
        False,
        1.0,
        "2c1996af143d2f9c",
    ),
    "strict_staggered": (
        lambda: StrictActions(nfair_env.parallel_env(scenario=staggered(), max_cycles=200)),
        {"strict_actions": True},
        0,
        250,
        False,
        0.0,
        "1d6fddbbf51d3569",
    ),
    "strict_keep_staggered": (
        lambda: StrictActions(FixedAgents(nfair_env.parallel_env(scenario=staggered(), max_cycles=200))),
        {"strict_actions": True, "keep_finished_agents": True},
        2,
        250,
        False,
        0.1,
        "3835899a72d7ff0d",
    ),
}
#: per case scenario of the deprecated spelling (the wrapped builders above hold the same)
_SCENARIO = {
    "keep_staggered": dict(scenario=None, max_cycles=200),
    "keep_paper5": dict(scenario="paper5", max_cycles=60),
    "keep_circle_noisy": dict(scenario="circle", n_aircraft=6, max_cycles=120),
    "strict_staggered": dict(scenario=None, max_cycles=200),
    "strict_keep_staggered": dict(scenario=None, max_cycles=200),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_wrapped_env_reproduces_the_flags_digest(name):
    make, _, seed, steps, send_finished, noise, digest = CASES[name]
    assert run_episode(make(), seed, steps, send_finished, noise) == digest


@pytest.mark.parametrize("name", sorted(CASES))
def test_deprecated_flags_still_work_and_warn(name):
    _, flags, seed, steps, send_finished, noise, digest = CASES[name]
    kw = dict(_SCENARIO[name])
    kw["scenario"] = kw["scenario"] or staggered()
    with pytest.warns(DeprecationWarning, match="nfair_env.wrappers.") as rec:
        env = nfair_env.parallel_env(**kw, **flags)
    assert {str(w.message).split("wrappers.")[1].split()[0] for w in rec} == {
        {"strict_actions": "StrictActions", "keep_finished_agents": "FixedAgents"}[f] for f in flags
    }
    assert run_episode(env, seed, steps, send_finished, noise) == digest
    with pytest.warns(DeprecationWarning, match="EnvConfig"):
        cfg = EnvConfig(max_steps=kw.pop("max_cycles"), **flags)
    env = nfair_env.parallel_env(config=cfg, **kw)
    assert run_episode(env, seed, steps, send_finished, noise) == digest


def test_default_config_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        EnvConfig()
        nfair_env.parallel_env(scenario="paper5", strict_actions=False, keep_finished_agents=False)


def test_raw_class_refuses_the_deprecated_flags():
    with pytest.warns(DeprecationWarning):
        cfg = EnvConfig(keep_finished_agents=True)
    with pytest.raises(ValueError, match="FixedAgents"):
        nfair_env.NfairParallelEnv("paper5", cfg)


def _after_first_arrival(env):
    env.reset(seed=0)
    for _ in range(30):  # bounded: aircraft_0 arrives near step 20
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    return np.zeros(3, np.float32)


# the messages as the flags gave them (recorded before the wrappers)
STRICT = "actions must have exactly one entry per live agent in env.agents: "
LENIENT = "actions must have one entry per flying agent and no unknown names: "


@pytest.mark.parametrize(
    "wrap, key, message",
    [
        (StrictActions, "possible", STRICT + "finished agents ['aircraft_0']"),
        (StrictActions, "missing", STRICT + "missing ['aircraft_3']"),
        (StrictActions, "unknown", STRICT + "finished agents ['aircraft_0']; unknown agents ['aircraft_9']"),
        (FixedAgents, "possible", None),
        (FixedAgents, "missing", LENIENT + "missing ['aircraft_3']"),
        (FixedAgents, "unknown", LENIENT + "unknown agents ['aircraft_9']"),
        (lambda e: StrictActions(FixedAgents(e)), "possible", None),
        (lambda e: StrictActions(FixedAgents(e)), "missing", STRICT + "missing ['aircraft_0', 'aircraft_3']"),
        (lambda e: StrictActions(FixedAgents(e)), "unknown", STRICT + "unknown agents ['aircraft_9']"),
    ],
)
def test_action_key_errors_as_before(wrap, key, message):
    env = wrap(nfair_env.parallel_env(scenario=staggered(), max_cycles=200))
    z = _after_first_arrival(env)
    acts = {
        "possible": {a: z for a in env.possible_agents},
        "missing": {"aircraft_1": z, "aircraft_2": z},
        "unknown": {**{a: z for a in env.possible_agents}, "aircraft_9": z},
    }[key]
    if message is None:
        env.step(acts)
    else:
        with pytest.raises(ValueError) as err:
            env.step(acts)
        assert str(err.value) == message


def test_fixed_agents_refuses_flows():
    with pytest.raises(ValueError, match="FixedAgents"):
        FixedAgents(nfair_env.parallel_env(scenario="flow"))


def test_wrappers_pass_attributes_and_errors_through():
    env = StrictActions(FixedAgents(nfair_env.parallel_env(scenario="paper5")))
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    assert env.unwrapped.n_slots == 5 and env.traffic.pos.shape == (1, 5, 3) and env.state().shape == (65,)
    with pytest.raises(ValueError, match="dict"):
        env.step([0, 0, 0])


# ---------------------------------------------------------------- action repeat
@pytest.mark.parametrize("repeat", [0, 10_001, 2.5, True])
def test_action_repeat_validates(repeat):
    with pytest.raises(ValueError, match="repeat"):
        ActionRepeat(nfair_env.parallel_env(scenario="paper5"), repeat)


def test_action_repeat_one_is_the_env():
    assert run_episode(
        ActionRepeat(nfair_env.parallel_env(scenario="paper5", max_cycles=40), 1), 3, 50, False, 0.5
    ) == run_episode(nfair_env.parallel_env(scenario="paper5", max_cycles=40), 3, 50, False, 0.5)


def test_action_repeat_equals_k_held_steps():
    """One wrapped step = K env steps with the same actions: summed rewards, last observations, ended flags."""
    k = 7
    a = ActionRepeat(nfair_env.parallel_env(scenario=staggered(), max_cycles=200), k)
    b = nfair_env.parallel_env(scenario=staggered(), max_cycles=200)
    a.reset(seed=0), b.reset(seed=0)
    rng = np.random.default_rng(0)
    n_dec = 0
    while a.agents:  # 200 env steps: ceil(200 / 7) = 29 decisions
        acts = {x: (0.05 * rng.uniform(-1, 1, 3)).astype(np.float32) for x in a.agents}
        obs, rew, term, trunc, infos = a.step(acts)
        ro, rr, rt, ru, ri = {}, {}, {}, {}, {}
        for _ in range(k):  # bounded
            if not b.agents:
                break
            o, r, te, tr, inf = b.step({x: acts[x] for x in b.agents})
            ro.update(o), ri.update(inf)
            for x in r:
                rr[x] = rr.get(x, 0.0) + r[x]
                rt[x], ru[x] = te[x], tr[x]
        assert rew == rr and term == rt and trunc == ru and infos.keys() == ri.keys()
        for x in obs:
            np.testing.assert_array_equal(obs[x], ro[x])
            assert infos[x].get("outcome") == ri[x].get("outcome")
        n_dec += 1
        assert n_dec <= 29
    assert n_dec == 29 and not b.agents


def test_action_repeat_equals_the_sb3_adapters_decision_every():
    """Rewards and ends per decision equal training.vec_env's ``decision_every`` (faithful episodes)."""
    pytest.importorskip("stable_baselines3")
    from training.vec_env import NfairVecEnv

    k, n = 6, 4
    env = ActionRepeat(nfair_env.parallel_env(scenario=staggered(), max_cycles=100), k)
    venv = NfairVecEnv(staggered(), 1, {"max_cycles": 100}, respawn=False, seed=0, decision_every=k)
    obs0, _ = env.reset(seed=0)
    vobs = venv.reset()
    np.testing.assert_array_equal(np.stack([obs0[x] for x in env.possible_agents]), vobs)
    rng = np.random.default_rng(1)
    for _ in range(17):  # ceil(100 / 6) = 17 decisions: the episode's last one ends it at inner step 4
        assert env.agents
        acts = (0.05 * rng.uniform(-1, 1, (n, 3))).astype(np.float32)
        live = list(env.agents)
        obs, rew, term, trunc, _ = env.step({x: acts[env.unwrapped.agent_index(x)] for x in live})
        vobs_next, vrew, vdone, vinfos = venv.step(acts)
        for x in live:
            i = env.unwrapped.agent_index(x)
            assert np.float32(rew[x]) == vrew[i]
            assert (term[x] or trunc[x]) == vdone[i]
            last = vinfos[i]["terminal_observation"] if vdone[i] else vobs_next[i]
            np.testing.assert_array_equal(obs[x], last)
    assert not env.agents
