"""What RL libraries expect of the env: lenient actions, state(), max_cycles, per-agent
spaces, a fixed agent count, and PettingZoo's whole test set on every scenario."""

import dataclasses
import types

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import nfair_env
from nfair_env import EnvConfig
from nfair_env.global_state import STATE_CLIP, STATE_FEATURES, global_state, global_state_from, state_space
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace, list_scenarios, make_scenario
from nfair_env.sim.state import ScenarioBatch, Traffic


def two_aircraft(goal_dist=0.02, max_steps=500) -> Scenario:
    """Aircraft 0 flies east to a goal ``goal_dist`` ahead (arrives early); aircraft 1 is far away."""
    lim = AircraftLimits.broadcast(2, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    return Scenario(
        name="two", start_pos=np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]), start_heading=np.array([0.0, np.pi]),
        goal_pos=np.array([[goal_dist, 0.0, 0.0], [-0.6, 0.0, 0.0]]), goal_heading=np.array([0.0, np.pi]),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=max_steps, target_radius=0.01, arrival_radius=0.01,
        arrival_heading_tol=np.deg2rad(10), sensing_radius=0.3,
    )


def run_until_first_arrival(env, limit=100):
    for _ in range(limit):  # bounded
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
        if "aircraft_0" not in env.agents:
            return
    raise AssertionError("aircraft_0 did not arrive")


# ---------------------------------------------------------------- actions for finished agents
def test_actions_for_finished_agents_are_ignored():
    a = nfair_env.parallel_env(scenario=two_aircraft())
    b = nfair_env.parallel_env(scenario=two_aircraft())
    a.reset(seed=0), b.reset(seed=0)
    run_until_first_arrival(a)
    run_until_first_arrival(b)
    assert a.agents == ["aircraft_1"]
    # a gets junk (even NaN) for the finished aircraft, b only the live one: same outcome.
    out_a = a.step({"aircraft_0": np.array([np.nan, 5.0, 1.0]), "aircraft_1": np.full(3, 0.3)})
    out_b = b.step({"aircraft_1": np.full(3, 0.3)})
    assert set(out_a[0]) == {"aircraft_1"}
    np.testing.assert_array_equal(out_a[0]["aircraft_1"], out_b[0]["aircraft_1"])
    assert out_a[1] == out_b[1]
    np.testing.assert_array_equal(a.traffic.pos, b.traffic.pos)


@pytest.mark.parametrize(
    "actions, match",
    [
        ({"aircraft_0": np.zeros(3), "aircraft_7": np.zeros(3)}, "unknown"),
        ({"aircraft_0": np.zeros(3)}, "missing"),
        ({"aircraft_0": np.zeros(3), "aircraft_1": np.zeros(4)}, "shape"),
        ({"aircraft_0": np.zeros(3), "aircraft_1": np.array([0, np.inf, 0])}, "finite"),
    ],
)
def test_lenient_actions_still_reject_bad_input_after_an_arrival(actions, match):
    env = nfair_env.parallel_env(scenario=two_aircraft())
    env.reset(seed=0)
    run_until_first_arrival(env)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


@pytest.mark.parametrize("field", ["strict_actions", "keep_finished_agents"])
def test_bool_options_validated(field):
    with pytest.raises(ValueError, match=field):
        EnvConfig(**{field: 1})


# ---------------------------------------------------------------- state
def test_state_at_reset_analytic():
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.1))
    env.reset(seed=0)
    s = env.state()
    assert s.dtype == np.float32 and s.shape == (2 * STATE_FEATURES,) == env.state_space.shape
    assert env.state_space.contains(s)
    s0, s1 = s.reshape(2, STATE_FEATURES)
    np.testing.assert_allclose(s0, [0, 0, 0, 0, 1, 1, 0, 0.1, 0, 0, 0, 1, 1], atol=1e-7)
    np.testing.assert_allclose(s1, [0.5, 0, 0, 0, -1, 1, 0, -0.6, 0, 0, 0, -1, 1], atol=1e-7)


def test_state_zeroes_finished_slots_and_tracks_motion():
    env = nfair_env.parallel_env(scenario=two_aircraft())
    env.reset(seed=0)
    run_until_first_arrival(env)
    s = env.state().reshape(2, STATE_FEATURES)
    np.testing.assert_array_equal(s[0], 0.0)
    st = env.traffic
    np.testing.assert_allclose(s[1, :3], st.pos[0, 1], atol=1e-6)  # unit sphere at the origin
    assert s[1, 12] == 1.0


def test_state_cylinder_normalisation():
    """ATC cylinder: x, y by the radius, z by the band's middle and half height."""
    pos = np.array([[[111120.0, 0.0, 13716.0], [0.0, -55560.0, 3048.0]]])
    out = global_state(pos, np.zeros((1, 2)), np.full((1, 2), 200.0), np.full((1, 2), -10.0), pos * 0,
                       np.zeros((1, 2)), np.ones((1, 2), bool), np.full((1, 2), 200.0), np.zeros((1, 3)),
                       np.array([111120.0]), np.array([False]), np.array([3048.0]), np.array([13716.0]))
    s = out.reshape(2, STATE_FEATURES)
    np.testing.assert_allclose(s[:, :3], [[1, 0, 1], [0, -0.5, -1]], atol=1e-6)
    np.testing.assert_allclose(s[:, 5:7], [[1, -0.05], [1, -0.05]], atol=1e-6)
    np.testing.assert_allclose(s[:, 7:10], [[0, 0, -(3048 + 13716) / (13716 - 3048)]] * 2, atol=1e-6)


def test_global_state_clipped_into_space():
    pos = np.array([[[50.0, 0.0, 0.0]]])
    out = global_state(pos, np.zeros((1, 1)), np.full((1, 1), 100.0), np.zeros((1, 1)), pos, np.zeros((1, 1)),
                       np.ones((1, 1), bool), np.ones((1, 1)), np.zeros((1, 3)), np.ones(1), np.ones(1, bool),
                       np.full(1, -np.inf), np.full(1, np.inf))
    assert out[0, 0] == STATE_CLIP and out[0, 5] == STATE_CLIP
    assert state_space(1).contains(out[0])


def test_global_state_batched_equals_per_copy():
    rng = np.random.default_rng(3)
    sphere = make_scenario("random", rng, n_aircraft=4)
    cyl = dataclasses.replace(make_scenario("random", rng, n_aircraft=4),
                              workspace=Workspace("cylinder", (0.1, 0.0, 0.2), 1.5, z_min=-0.3, z_max=0.9))
    scs = [sphere, cyl]
    batch = ScenarioBatch.from_scenarios(scs)
    b, n = 2, 4
    traffic = Traffic(
        pos=batch.start_pos + rng.normal(0, 1e-3, (b, n, 3)), heading=rng.uniform(-np.pi, np.pi, (b, n)),
        u=batch.limits.u_desired * rng.uniform(0.5, 1.5, (b, n)), w=np.zeros((b, n)), omega=np.zeros((b, n)),
        active=rng.random((b, n)) < 0.7, goal=batch.goal_pos.copy(), goal_heading=batch.goal_heading.copy(),
        time=np.zeros(b), steps=np.zeros(b, np.int64), age=np.zeros((b, n), np.int64),
    )
    full = global_state_from(traffic, batch)
    assert full.shape == (b, n * STATE_FEATURES) and full.dtype == np.float32
    for k in range(b):  # B = 2 copies
        one = traffic.take(k)  # copy k as a batch of one
        np.testing.assert_array_equal(full[k], global_state_from(one, ScenarioBatch.from_scenarios([scs[k]]))[0])
        assert state_space(n).contains(full[k])
        inactive = ~traffic.active[k]
        np.testing.assert_array_equal(full[k].reshape(n, STATE_FEATURES)[inactive], 0.0)


def test_env_state_matches_batched_function():
    env = nfair_env.parallel_env(scenario="random_atc")
    env.reset(seed=2)
    env.step({a: np.full(3, 0.5, np.float32) for a in env.agents})
    traffic, sc = env.traffic, env.scenario  # the env's traffic is a batch of one
    np.testing.assert_array_equal(env.state(), global_state_from(traffic, ScenarioBatch.from_scenarios([sc]))[0])


# ---------------------------------------------------------------- max_cycles, spaces
def test_max_cycles_alias():
    env = nfair_env.parallel_env(scenario="paper5", max_cycles=7)
    env.reset(seed=0)
    assert env.max_steps == 7
    with pytest.raises(ValueError, match="max_cycles"):
        nfair_env.parallel_env(max_cycles=3, max_steps=4)


def test_each_agent_has_its_own_space_instance():
    env = nfair_env.parallel_env(scenario="paper5")
    a0, a1 = env.possible_agents[:2]
    assert env.observation_space(a0) is env.observation_space(a0)
    assert env.action_space(a0) is env.action_space(a0)
    assert env.observation_space(a0) is not env.observation_space(a1)
    assert env.action_space(a0) is not env.action_space(a1)
    env.action_space(a0).seed(1)
    env.action_space(a1).seed(2)
    assert not np.array_equal(env.action_space(a0).sample(), env.action_space(a1).sample())


# ---------------------------------------------------------------- fixed agent count
def test_keep_finished_agents_freezes_and_masks():
    env = nfair_env.parallel_env(scenario=two_aircraft(max_steps=60), keep_finished_agents=True)
    _, infos = env.reset(seed=0)
    assert infos["aircraft_0"]["active"] is True
    last = None
    for _ in range(100):  # bounded
        out = env.step({a: np.zeros(3, np.float32) for a in env.agents})
        if out[2]["aircraft_0"]:
            last = out
            break
        assert env.agents == env.possible_agents
    assert last is not None and last[4]["aircraft_0"]["active"] is False
    assert last[4]["aircraft_0"]["outcome"] == "arrived"
    frozen_obs, frozen_pos = last[0]["aircraft_0"], env.traffic.pos[0, 0].copy()
    n_after = 0
    while env.agents:  # ends at max_steps = 60
        assert env.agents == env.possible_agents
        # actions for the frozen agent are ignored (even NaN)
        obs, rew, term, trunc, info = env.step({"aircraft_0": np.full(3, np.nan), "aircraft_1": np.zeros(3)})
        n_after += 1
        assert rew["aircraft_0"] == 0.0 and term["aircraft_0"] and not trunc["aircraft_0"]
        assert info["aircraft_0"] == {"active": False}
        np.testing.assert_array_equal(obs["aircraft_0"], frozen_obs)
        np.testing.assert_array_equal(env.traffic.pos[0, 0], frozen_pos)
        assert n_after <= 60
    assert trunc["aircraft_1"] and not term["aircraft_1"] and info["aircraft_1"]["outcome"] == "truncated"
    assert "episode_metrics" in info["aircraft_1"]


# ---------------------------------------------------------------- PettingZoo's test set
def scenario_module(name: str, max_cycles: int = 40):
    """A module-like object (``parallel_env``, ``env``) for PettingZoo tests that take a module."""

    def par(**kw):
        kw.setdefault("max_cycles", max_cycles)
        return nfair_env.parallel_env(scenario=name, **kw)

    def aec(**kw):
        kw.setdefault("max_cycles", max_cycles)
        return nfair_env.env(scenario=name, **kw)

    return types.SimpleNamespace(parallel_env=par, env=aec)


@pytest.mark.parametrize("name", list_scenarios())
def test_pettingzoo_test_set(name):
    mod = scenario_module(name)
    parallel_api_test(mod.parallel_env(), num_cycles=60)
    api_test(mod.env(), num_cycles=20)
    seed_test(mod.env, num_cycles=20)
    parallel_seed_test(mod.parallel_env, num_cycles=30)
    if mod.parallel_env().timed:
        # flows: most possible agents (flights) are not airborne, which max_cycles_test assumes;
        # check its first half (the episode ends at max_cycles) directly
        env = mod.parallel_env(max_cycles=4)
        env.reset(seed=0)
        steps = 0
        while not env.episode_over and steps < 14:  # bounded
            env.step({a: env.action_space(a).sample() for a in env.agents})
            steps += 1
        assert steps == 4 and not env.agents
    else:
        max_cycles_test(mod)
    state_test(mod.env(), mod.parallel_env(), num_cycles=20)


@pytest.mark.parametrize("name", list_scenarios())
def test_pettingzoo_render_test(name):
    render_test(lambda render_mode=None: nfair_env.env(scenario=name, max_cycles=10, render_mode=render_mode,
                                                       render_size=(64, 96)))


def test_keep_finished_agents_is_outside_pettingzoos_contract():
    """Aircraft 0 starts 0.0125 from its goal (the closest a valid scenario allows: arrival radius
    0.01 + one substep at u_max): it arrives within 5 steps at u_d and stays listed, frozen.
    Seeding still holds; PettingZoo's API test rejects a finished agent left in ``agents``
    (the mode is opt-in, for libraries that need a fixed agent count)."""
    make = lambda: nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.0125, max_steps=80),  # noqa: E731
                                          keep_finished_agents=True)
    parallel_seed_test(make, num_cycles=100)
    env = make()
    env.reset(seed=0)
    for _ in range(10):  # bounded: arrival after (0.0125 - 0.01) / 5e-4 = 5 steps at zero action
        _, _, term, _, info = env.step({a: np.zeros(3, np.float32) for a in env.agents})
        if term["aircraft_0"]:
            break
    assert term["aircraft_0"] and info["aircraft_0"]["outcome"] == "arrived" and env.agents == env.possible_agents
    with pytest.raises(AssertionError, match="aircraft_0"):
        parallel_api_test(make(), num_cycles=100)
