import json

import numpy as np
import pytest

import nfair_env
from nfair_env.checks import check_env
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace, list_scenarios


@pytest.mark.parametrize("name", list_scenarios())
def test_check_env_every_scenario(name):
    check_env(lambda: nfair_env.parallel_env(scenario=name), max_steps=150, api_cycles=100)


def test_check_env_with_substeps_and_no_neighbours():
    check_env(lambda: nfair_env.parallel_env(scenario="random", n_aircraft=4, substeps=5, n_neighbours=0), max_steps=100)


def two_aircraft(start2=(0.5, 0.0, 0.0), goal_dist=0.1, max_steps=500, **kw) -> Scenario:
    """Aircraft 0 flies east from the origin to a goal ``goal_dist`` ahead; aircraft 1 sits far away."""
    lim = AircraftLimits.broadcast(2, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    return Scenario(
        name="two", start_pos=np.array([[0.0, 0.0, 0.0], start2]), start_heading=np.array([0.0, np.pi]),
        goal_pos=np.array([[goal_dist, 0.0, 0.0], [-0.6, 0.0, 0.0]]), goal_heading=np.array([0.0, np.pi]),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=max_steps, target_radius=0.01, arrival_radius=kw.get("arrival_radius", 0.01),
        arrival_heading_tol=np.deg2rad(10), sensing_radius=0.3,
    )


def zero(env):
    return {a: np.zeros(3, np.float32) for a in env.agents}


def test_straight_flight_arrives_with_efficiency_one():
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.1))
    env.reset(seed=0)
    infos = None
    for _ in range(400):  # bounded: arrival after (0.1 - 0.01) / 5e-4 = 180 steps
        obs, rew, term, trunc, infos = env.step(zero(env))
        if term.get("aircraft_0"):
            break
    assert term["aircraft_0"] and not trunc["aircraft_0"]
    assert infos["aircraft_0"]["outcome"] == "arrived"
    assert "aircraft_0" not in env.agents and "aircraft_1" in env.agents
    m = env.episode_metrics()
    assert m.arrived[0] and m.time_to_goal[0] == pytest.approx(180.0)
    # flown 0.09 in a straight line to the point of arrival
    assert m.path_efficiency[0] == pytest.approx(1.0, rel=1e-9)
    assert m.level_flight_fraction[0] == pytest.approx(1.0)
    assert m.limit_violations == 0


def test_truncation_and_final_infos():
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.5), max_steps=20)
    env.reset(seed=0)
    for t in range(20):  # bounded
        obs, rew, term, trunc, infos = env.step(zero(env))
    assert all(trunc.values()) and not any(term.values())
    assert env.agents == []
    em = infos["aircraft_0"]["episode_metrics"]
    json.dumps(em)  # JSON-able
    assert em["steps"] == 20 and em["arrival_rate"] == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_collision_terminates_both_and_counts_los():
    # aircraft 1 starts 0.2 ahead, flying west at aircraft 0: closing at 1e-3 per step
    env = nfair_env.parallel_env(scenario=two_aircraft(start2=(0.2, 0.0, 0.0), goal_dist=0.5))
    env.reset(seed=0)
    for _ in range(300):  # bounded
        obs, rew, term, trunc, infos = env.step(zero(env))
        if not env.agents:
            break
    assert infos["aircraft_0"]["outcome"] == "collision" and infos["aircraft_1"]["outcome"] == "collision"
    m = env.episode_metrics()
    assert m.collisions == 1 and m.los_count == 1
    # LoS starts when the gap < 0.05, collision when the gap < 0.05 too (r_i + r_j): gap 0.2 - 1e-3 t
    assert m.min_separation < 1.0
    assert rew["aircraft_0"] < -50  # collision penalty


def test_leaving_workspace_terminates():
    env = nfair_env.parallel_env(scenario=two_aircraft(start2=(0.9, 0.0, 0.0), goal_dist=0.5))
    env.reset(seed=0)
    # aircraft 1 heads west (pi) at 0.9: flying backwards at full reverse speed leaves the unit ball
    for _ in range(200):  # bounded: 0.1 / 2e-3 = 50 steps
        acts = zero(env)
        if "aircraft_1" in acts:
            acts["aircraft_1"] = np.array([-1, 0, 0], np.float32)
        obs, rew, term, trunc, infos = env.step(acts)
        if "aircraft_1" in infos and infos["aircraft_1"]:
            break
    assert infos["aircraft_1"]["outcome"] == "left_workspace"
    assert env.episode_metrics().left_workspace[1]


@pytest.mark.parametrize(
    "actions, match",
    [
        ({"aircraft_0": np.zeros(3)}, "missing"),
        ({"aircraft_0": np.zeros(3), "aircraft_1": np.zeros(3), "aircraft_9": np.zeros(3)}, "unknown"),
        ({"aircraft_0": np.zeros(2), "aircraft_1": np.zeros(3)}, "shape"),
        ({"aircraft_0": np.array([0, np.nan, 0]), "aircraft_1": np.zeros(3)}, "finite"),
        ({"aircraft_0": np.array([0, np.inf, 0]), "aircraft_1": np.zeros(3)}, "finite"),
        ({"aircraft_0": "abc", "aircraft_1": np.zeros(3)}, "real numbers"),
    ],
)
def test_bad_actions_raise(actions, match):
    env = nfair_env.parallel_env(scenario="head_on")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_finished_agent_action_rejected_when_strict():
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.02), strict_actions=True)
    env.reset(seed=0)
    for _ in range(100):  # bounded
        env.step(zero(env))
        if "aircraft_0" not in env.agents:
            break
    with pytest.raises(ValueError, match="finished"):
        env.step({"aircraft_0": np.zeros(3), "aircraft_1": np.zeros(3)})


def test_out_of_box_actions_are_clipped():
    a = nfair_env.parallel_env(scenario="head_on")
    b = nfair_env.parallel_env(scenario="head_on")
    a.reset(seed=0), b.reset(seed=0)
    a.step({"aircraft_0": np.array([5, -7, 3.0]), "aircraft_1": np.zeros(3)})
    b.step({"aircraft_0": np.array([1, -1, 1.0]), "aircraft_1": np.zeros(3)})
    np.testing.assert_array_equal(a.traffic.pos, b.traffic.pos)


def test_traffic_is_read_only_copy():
    env = nfair_env.parallel_env(scenario="paper5")
    env.reset(seed=0)
    tr = env.traffic
    assert tr.pos.shape == (1, 5, 3) and tr.vel.shape == (1, 5, 3) and tr.active.all()  # a batch of one
    with pytest.raises(ValueError):
        tr.pos[0, 0, 0] = 1.0


def test_substeps_equal_repeated_single_steps():
    a = nfair_env.parallel_env(scenario="paper5", substeps=4)
    b = nfair_env.parallel_env(scenario="paper5", substeps=1)
    a.reset(seed=0), b.reset(seed=0)
    act = {ag: np.array([0.3, 0.5, -0.2], np.float32) for ag in a.agents}
    ra = a.step(act)[1]
    rb = {ag: 0.0 for ag in act}
    for _ in range(4):
        r = b.step(act)[1]
        for ag in r:
            rb[ag] += r[ag]
    np.testing.assert_allclose(a.traffic.pos, b.traffic.pos, rtol=0, atol=1e-15)
    for ag in act:
        assert ra[ag] == pytest.approx(rb[ag])
    assert a.episode_metrics().steps == 4


def test_detour_reward_zero_straight_positive_when_turning():
    w = {k: 0.0 for k in ("progress", "time", "control_effort")} | {"detour": -1.0}
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.5), reward_weights=w)
    env.reset(seed=0)
    _, rew, *_ = env.step(zero(env))
    assert rew["aircraft_0"] == pytest.approx(0.0, abs=1e-9)
    total = 0.0
    for _ in range(20):  # bounded: a hard turn away from the goal
        _, rew, *_ = env.step({a: np.array([0, 0, 1], np.float32) for a in env.agents})
        total += rew["aircraft_0"]
    assert total < -1.0


def test_progress_reward_is_one_per_substep_straight_at_goal():
    env = nfair_env.parallel_env(scenario=two_aircraft(goal_dist=0.5), reward_weights={"time": 0.0, "control_effort": 0.0})
    env.reset(seed=0)
    _, rew, *_ = env.step(zero(env))
    assert rew["aircraft_0"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"substeps": 0}, "substeps"), ({"n_neighbours": -1}, "n_neighbours"), ({"reward_weights": {"speed": 1}}, "unknown"),
     ({"max_steps": 0}, "max_steps"), ({"sensing_radius": -1.0}, "sensing_radius")],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        nfair_env.parallel_env(scenario="paper5", **kwargs)


def test_large_n_uses_sparse_paths_and_agrees_with_dense():
    """Above DENSE_MAX_N the env uses kd-tree pair routines; metrics must agree with a dense recomputation."""
    import importlib
    env_mod = importlib.import_module("nfair_env.env")
    env = nfair_env.parallel_env(scenario="random_atc", n_aircraft=110, density=40.0, record_history=True)
    env.reset(seed=1)
    assert env.n_slots > env_mod.DENSE_MAX_N
    rng = np.random.default_rng(0)
    for _ in range(30):  # bounded
        if not env.agents:
            break
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    h = env.history
    sc = env.scenario
    best = np.inf
    for pos, act in zip(h["pos"][1:], h["active"][:-1]):  # pairs flying during each substep
        idx = np.flatnonzero(act)
        p = pos[idx]
        d = p[:, None] - p[None]
        s = np.maximum(np.hypot(d[..., 0], d[..., 1]) / sc.sep_h[0], np.abs(d[..., 2]) / sc.sep_v[0])
        s[np.diag_indices(len(idx))] = np.inf
        best = min(best, s.min())
    assert env.episode_metrics().min_separation == pytest.approx(min(best, 10.0))


@pytest.mark.parametrize("name", ["random", "random_atc"])
def test_limits_hold_for_thousands_of_random_steps(name):
    """3000 env steps of random (and extreme) actions: every applied control within limits, no NaN."""
    from nfair_env.dynamics import flight_path_angle

    env = nfair_env.parallel_env(scenario=name, n_aircraft=6)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    lim = env.scenario.limits
    checked = 0
    for t in range(3000):  # bounded
        if not env.agents:
            assert env.episode_metrics().limit_violations == 0
            env.reset()
            lim = env.scenario.limits
        acts = {a: rng.uniform(-1.5, 1.5, 3).astype(np.float32) for a in env.agents}
        idx = np.array([env.agent_index(a) for a in acts])
        env.step(acts)
        st = env.traffic
        u, w, om = st.u[0, idx], st.w[0, idx], st.omega[0, idx]
        assert np.all(np.isfinite(st.pos)) and np.all(np.isfinite(st.heading))
        assert np.all((u >= lim.u_min[idx]) & (u <= lim.u_max[idx]))
        assert np.all(np.abs(om) <= lim.omega_max[idx])
        alpha = flight_path_angle(u, w)
        assert np.all(alpha <= lim.climb_limit[idx] + 1e-12) and np.all(alpha >= lim.descent_limit[idx] - 1e-12)
        checked += idx.size
    assert checked > 3000
