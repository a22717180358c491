"""Every view on flows (timed traffic): flights enter and leave over one episode.

Two kinds of traffic: a hand-made timed scenario whose flights end on a known step (the
second takes the first one's slot on the step it ends, or after a gap with no aircraft), and
a short ``flow`` (25 NM, 40 aircraft / 10,000 NM^2, 300 s) for the API test sets."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import nfair_env
from nfair_env.checks import check_env
from nfair_env.units import NM

from early_finisher import ARRIVE, two_flights

FLOW = dict(density=40.0, radius=25 * NM, duration=300.0, warmup=0.0)


def zeros(env):
    return {a: np.zeros(3, np.float32) for a in env.agents}


# ---------------------------------------------------------------- PettingZoo env: analytic
def test_flight_takes_the_slot_its_predecessor_freed_on_the_same_step():
    reuse = nfair_env.parallel_env(scenario=two_flights(ARRIVE))  # flight 1 is due when flight 0 ends
    later = nfair_env.parallel_env(scenario=two_flights(ARRIVE + 4))
    assert reuse.possible_agents == ["flight_0", "flight_1"] and reuse.n_slots == 1
    for env in (reuse, later):
        _, infos = env.reset(seed=0)
        assert env.agents == ["flight_0"] and infos == {"flight_0": {"flight": 0, "slot": 0}}
    for _ in range(ARRIVE - 1):
        reuse.step(zeros(reuse))
        later.step(zeros(later))
    obs, rew, term, trunc, infos = reuse.step(zeros(reuse))
    obs_l, _, term_l, _, _ = later.step(zeros(later))
    assert term == {"flight_0": True, "flight_1": False} and trunc == {"flight_0": False, "flight_1": False}
    assert infos["flight_0"]["outcome"] == "arrived" and infos["flight_0"]["slot"] == 0
    assert infos["flight_1"] == {"flight": 1, "slot": 0, "entered": True} and rew["flight_1"] == 0.0
    assert reuse.agents == ["flight_1"] and not reuse.episode_over
    # flight 0's last observation is its own, not the first one of flight 1 now in its slot
    np.testing.assert_array_equal(obs["flight_0"], obs_l["flight_0"])
    np.testing.assert_array_equal(obs["flight_1"], reuse.observe_slots()[0])
    assert not np.array_equal(obs["flight_0"], obs["flight_1"])
    assert reuse.agent_index("flight_1") == 0
    for _ in range(ARRIVE - 1):
        reuse.step(zeros(reuse))
    _, _, term, _, _ = reuse.step(zeros(reuse))
    assert term == {"flight_1": True} and reuse.episode_over and reuse.agents == []
    with pytest.raises(RuntimeError, match="episode is over"):
        reuse.step({})
    fl = reuse.episode_metrics().flow
    assert fl["flights"] == 2 and [r["reason"] for r in fl["flight_records"]] == ["arrived", "arrived"]


def test_empty_sky_between_flights_is_not_the_episode_end():
    env = nfair_env.parallel_env(scenario=two_flights(ARRIVE + 4))
    env.reset(seed=0)
    for _ in range(ARRIVE):
        env.step(zeros(env))
    assert env.agents == [] and not env.episode_over
    for k in range(3):  # steps 7, 8, 9: nobody flies, time runs
        assert env.step({}) == ({}, {}, {}, {}, {})
        assert env.traffic.time[0] == ARRIVE + 1 + k
    obs, _, _, _, infos = env.step({})  # step 10: flight 1 enters
    assert list(obs) == ["flight_1"] and infos["flight_1"]["entered"] and env.agents == ["flight_1"]
    with pytest.raises(ValueError, match="missing"):
        env.step({})
    with pytest.raises(ValueError, match="unknown"):
        env.step({"flight_1": np.zeros(3), "aircraft_0": np.zeros(3)})


def test_sequential_evaluator_crosses_the_gap():
    from baselines.direct import DirectPolicy
    from training.evaluate import run_episode

    env = nfair_env.parallel_env(scenario=two_flights(ARRIVE + 4))
    rec = run_episode(env, DirectPolicy(), seed=0)
    assert env.episode_over and env.traffic.time[0] == 2 * ARRIVE + 4
    assert rec["metrics"]["flights"] == 2 and rec["metrics"]["arrival_share"] == 1.0


def test_flows_refuse_keep_finished_agents():
    with pytest.raises(ValueError, match="keep_finished_agents"):
        nfair_env.parallel_env(scenario=two_flights(ARRIVE), keep_finished_agents=True)


# ---------------------------------------------------------------- vector_env and SB3: analytic
def test_vector_env_reports_slot_episodes():
    venv = nfair_env.vector_env(two_flights(ARRIVE), num_envs=1, autoreset_mode="disabled")
    ref = nfair_env.parallel_env(scenario=two_flights(ARRIVE + 4))
    venv.reset(seed=0)
    ref.reset(seed=0)
    for _ in range(ARRIVE - 1):
        _, _, _, _, info = venv.step(np.zeros((1, 1, 3)))
        ref.step(zeros(ref))
        assert "slot_final_obs" not in info and info["flight"].tolist() == [[0]]
    obs, _, term, trunc, info = venv.step(np.zeros((1, 1, 3)))
    obs_ref, *_ = ref.step(zeros(ref))
    assert term.tolist() == [[True]] and not trunc.any()
    assert info["ended_flight"].tolist() == [[0]] and info["flight"].tolist() == [[1]]
    assert info["entered"].tolist() == [[True]] and info["_slot_final_obs"].tolist() == [[True]]
    np.testing.assert_array_equal(info["slot_final_obs"][0, 0], obs_ref["flight_0"])
    assert not np.array_equal(obs[0, 0], info["slot_final_obs"][0, 0])


def test_sb3_vec_env_per_flight_episodes():
    from training.vec_env import NfairVecEnv

    venv = NfairVecEnv(two_flights(ARRIVE), n_envs=1, seed=0)
    assert venv.flows and not venv.respawn and venv.num_envs == 1
    venv.reset()
    for _ in range(ARRIVE - 1):
        _, _, done, _ = venv.step(np.zeros((1, 3), np.float32))
        assert not done.any()
    obs, rew, done, infos = venv.step(np.zeros((1, 3), np.float32))
    assert done.tolist() == [True]
    info = infos[0]
    assert info["flight"] == 1 and info["entered"] and info["outcome"] == "arrived"
    assert info["episode"]["l"] == ARRIVE and info["TimeLimit.truncated"] is False
    assert not np.array_equal(info["terminal_observation"], obs[0])
    total = 0.0
    for _ in range(ARRIVE):  # flight 1's slot-episode; then the copy's episode ends and resets
        obs, rew, done, infos = venv.step(np.zeros((1, 3), np.float32))
        total += float(rew[0])
    assert done.tolist() == [True] and infos[0]["episode"]["flight"] == 1
    assert infos[0]["episode"]["l"] == ARRIVE and infos[0]["episode"]["r"] == pytest.approx(total, rel=1e-6)
    assert "episode_metrics" in infos[0]


def test_sb3_respawn_with_flows_is_an_error():
    from training.vec_env import NfairVecEnv

    with pytest.raises(ValueError, match="respawn=True does not apply to flows"):
        NfairVecEnv("flow", n_envs=1, env_kwargs=FLOW, respawn=True)


# ---------------------------------------------------------------- the flow family
def make_flow(**kw):
    return nfair_env.parallel_env(scenario="flow", **{**FLOW, **kw})


def test_pettingzoo_test_set_on_flows():
    with warnings.catch_warnings():
        # flights that never enter are never terminated: PettingZoo warns at the episode's end
        warnings.filterwarnings("ignore", message="No agents present but not all possible_agents")
        parallel_api_test(make_flow(), num_cycles=300)
        parallel_seed_test(make_flow, num_cycles=100)
        check_env(make_flow, seed=3, max_steps=300, api_cycles=300)


def test_possible_agents_cover_every_seed_and_spaces_hold():
    env = make_flow()
    m = len(env.possible_agents)
    assert env.possible_agents == [f"flight_{f}" for f in range(m)]
    assert env.sim.template.flow.max_flights == m
    for seed in range(5):
        env.reset(seed=seed)
        assert env.scenario.n_aircraft <= m and env.possible_agents == [f"flight_{f}" for f in range(m)]
    last = env.possible_agents[-1]
    assert env.observation_space(last) is env.observation_space(last)
    assert env.observation_space(last) is not env.observation_space("flight_0")
    assert len(env.observation_spaces) == m and set(env.action_spaces) == set(env.possible_agents)


def test_agents_follow_the_flight_log():
    """Each flight is an agent exactly while the simulator flies it: it joins on the step its
    record says it entered, leaves on the step it ended, with unique ids and its slot in infos."""
    env = make_flow()
    _, infos = env.reset(seed=1)
    log = env.sim.flight_log.copies[0]
    seen: dict[str, list[int]] = {a: [0] for a in env.agents}
    ended: dict[str, int] = {}
    rng = np.random.default_rng(0)
    step = 0
    for step in range(1, env.max_steps + 1):  # bounded by the horizon
        if env.episode_over:
            break
        before = list(env.agents)
        obs, rew, term, trunc, infos = env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
        flights = [i["flight"] for i in infos.values()]
        assert len(set(flights)) == len(flights)  # flight ids unique in infos
        assert set(obs) == set(before) | set(env.agents)
        sf = env.sim.flight_log.slot_flights(0)
        for a in env.agents:
            f, slot = infos[a]["flight"], infos[a]["slot"]
            assert a == f"flight_{f}" and sf[slot] == f and env.agent_index(a) == slot
            assert env.sim.traffic.active[0, slot]
            seen.setdefault(a, []).append(step)
        for a in before:
            if term[a] or trunc[a]:
                assert a not in env.agents and a not in ended
                ended[a] = step
    assert env.episode_over and not env.agents
    hold = env.sim.scenarios.hold_time
    for a, steps in seen.items():
        f = int(a.split("_")[1])
        assert steps == list(range(steps[0], steps[-1] + 1))  # one contiguous stay
        assert log.entry[f] == steps[0] * hold and log.exit[f] == ended[a] * hold
    assert set(seen) == {f"flight_{f}" for f in np.flatnonzero(log.entered)}
    em = env.episode_metrics()
    assert em.flow["flights"] > 0 and len(em.flow["flight_records"]) == env.scenario.n_aircraft


def test_vector_env_on_flows_is_the_single_env_per_seed():
    venv = nfair_env.vector_env("flow", num_envs=2, autoreset_mode="disabled", **FLOW)
    envs = [make_flow(), make_flow()]
    venv.reset(seed=[5, 6])
    for b, e in enumerate(envs):
        e.reset(seed=5 + b)
    rng = np.random.default_rng(0)
    for _ in range(120):  # bounded
        a = rng.uniform(-1, 1, (2, venv.n_aircraft, 3))
        obs, rew, term, trunc, info = venv.step(a)
        for b, e in enumerate(envs):
            o, r, _, _, inf = e.step({x: a[b, e.agent_index(x)] for x in e.agents})
            np.testing.assert_array_equal(venv.traffic.pos[b], e.traffic.pos[0])
            for x, i in inf.items():
                assert info["flight"][b, i["slot"]] == (i["flight"] if x in e.agents else -1) or term[b, i["slot"]] \
                    or trunc[b, i["slot"]]
                if x in e.agents:
                    np.testing.assert_array_equal(obs[b, i["slot"]], o[x])
                    assert rew[b, i["slot"]] == np.float32(r[x])
    assert info["flight"].max() >= 0


def test_sb3_vec_env_runs_flows_and_ppo_learns():
    import torch
    from stable_baselines3 import PPO

    from training.vec_env import NfairVecEnv

    torch.set_num_threads(1)
    kw = {**FLOW, "slots": 12}
    venv = NfairVecEnv("flow", n_envs=2, env_kwargs=kw, seed=0)
    twin = NfairVecEnv("flow", n_envs=2, env_kwargs=kw, seed=0)
    assert venv.num_envs == 24
    obs, obs2 = venv.reset(), twin.reset()
    np.testing.assert_array_equal(obs, obs2)
    rng = np.random.default_rng(0)
    eps, entered = [], 0
    for _ in range(400):  # more than the 300-step horizon: the copies reset with new demands
        a = rng.uniform(-1, 1, (24, 3)).astype(np.float32)
        obs, rew, done, infos = venv.step(a)
        obs2, rew2, done2, _ = twin.step(a)
        np.testing.assert_array_equal(obs, obs2)  # seeded: identical runs
        np.testing.assert_array_equal(rew, rew2)
        assert np.isfinite(obs).all() and venv.observation_space.contains(obs[0])
        for k in np.flatnonzero(done).tolist():
            ep = infos[k]["episode"]
            assert ep["l"] >= 1 and isinstance(ep["flight"], int) and "terminal_observation" in infos[k]
            eps.append(ep)
        dead = np.array([i.get("dead", False) for i in infos])
        assert (obs[dead] == 0).all() and (rew[dead] == 0).all() and not done[dead].any()
        entered += sum(bool(i.get("entered")) for i in infos)
    assert len(eps) >= 5 and entered >= 5
    model = PPO("MlpPolicy", NfairVecEnv("flow", n_envs=1, env_kwargs=kw, seed=0), n_steps=16, batch_size=64,
                n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


def test_sequential_evaluator_equals_batched_on_flows():
    """MVP through its single-env act (the PettingZoo env, flights as agents) flies the same
    flights as its batched controls (one copy per seed)."""
    from training.evaluate import evaluate_seeds

    for seed in (3, 4):
        b, _ = evaluate_seeds("mvp", "flow", [seed], scenario_options=FLOW, mode="batched")
        s, _ = evaluate_seeds("mvp", "flow", [seed], scenario_options=FLOW, mode="sequential")
        mb, ms = b[0]["metrics"], s[0]["metrics"]
        assert mb["flights"] > 0
        for k in ("flights", "conflicts", "los", "flight_records", "min_separation", "mean_extra_distance"):
            assert mb[k] == ms[k], k
