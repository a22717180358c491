"""Timed traffic and the flow family: scheduled entries, reused slots, per-flight records and
flow metrics, checked by hand, plus the demand's invariants (same flights for every policy,
density held, the kinetic-gas rate of pair events without resolution)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nfair_env.scenarios import FlowSpec, make_scenario, scenario_from_dict
from nfair_env.scenarios.base import Workspace
from nfair_env.scenarios.builder import build_scenario
from nfair_env.scenarios.flow import DENSITY_AREA, entry_rate
from nfair_env.sim import Simulator
from nfair_env.sim.rng import make_rng
from nfair_env.units import FL, NM
from nfair_env.validation import InputError

Z = 300 * FL
KM = 1000.0


def _timed(start, goal, start_time, slots=None, warmup=0.0, logging_radius=400 * KM, max_steps=2000,
           center=(0.0, 0.0), **kw):
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    ws = Workspace("cylinder", (0, 0, 0), 200 * KM, 200 * FL, 400 * FL)
    return build_scenario("timed", start, goal, "si", ws, max_steps, start_time=start_time, slots=slots,
                          flow=FlowSpec(warmup=warmup, logging_radius=logging_radius, center=center), **kw)


def _fly_straight(sim, max_steps):
    """Step with zero actions (u_d, level, no turn) until every copy's episode is over (bounded)."""
    zero = np.zeros((sim.num_envs, sim.n_aircraft, 3))
    done = np.zeros(sim.num_envs, bool)
    for _ in range(max_steps):
        done |= sim.step(zero).episode_over
        if done.all():
            return
    raise AssertionError("episode did not end")


def _head_on_with_trailer():
    """Flight 0 east and flight 1 west, 2 km apart laterally (a LoS, no collision); flight 2 is
    due at t = 10 s at flight 0's entry point, inside flight 0's zone until t = 9260 / 230 s."""
    start = [[-50 * KM, 0, Z], [50 * KM, 2 * KM, Z], [-50 * KM, 0, Z]]
    goal = [[50 * KM, 0, Z], [-50 * KM, 2 * KM, Z], [50 * KM, 0, Z]]
    return _timed(start, goal, [0.0, 0.0, 10.0])


def test_hand_computed_flow_metrics():
    sc = _head_on_with_trailer()
    sim = Simulator(sc, 1, autoreset_mode="disabled")
    sim.reset(seed=0)
    _fly_straight(sim, 1000)
    fl = sim.last_episode_metrics[0].flow
    rec = {r["flight"]: r for r in fl["flight_records"]}
    u = 230.0
    arrival = 2.5 * NM
    # flight 2 waits until flight 0 is one zone (9260 m) ahead: t = 40.26 s -> it enters at the step ending at 41 s
    assert rec[2]["actual_entry_time"] == 41.0 and rec[2]["entry_time"] == 10.0
    assert fl["spawn_delays"] == 1 and fl["capacity_waits"] == 0 and fl["not_entered"] == 0
    # each flies 100 km at 230 m/s and arrives on the first step within 2.5 NM of its exit
    t_arr = math.ceil((100 * KM - arrival) / u)
    assert rec[0]["exit_time"] == rec[1]["exit_time"] == t_arr and rec[2]["exit_time"] == 41.0 + t_arr
    assert all(r["reason"] == "arrived" for r in rec.values())
    for r in rec.values():
        assert r["flown_length"] == pytest.approx(u * t_arr, rel=1e-12)
        assert abs(r["extra_distance"]) < 1e-9 and abs(r["extra_time"]) < 1e-9
    # pairs (0, 1) and (1, 2) conflict and lose separation once each; 0 and 2 fly in trail, 9.43 km apart
    assert fl["conflicts"] == 2 and fl["los"] == 2 and fl["nmac"] == 0 and fl["collisions"] == 0
    assert rec[1]["los_events"] == 2 and rec[0]["los_events"] == rec[2]["los_events"] == 1
    assert fl["ipr"] == 0.0
    # LoS of (0, 1): from sqrt(dx^2 + 2 km^2) < 9260 m, dx = 460 (T - t): 9041.5 m left to close
    dx_los = math.sqrt(9260.0**2 - (2 * KM) ** 2)
    t_in, t_out = (100 * KM - dx_los) / (2 * u), (100 * KM + dx_los) / (2 * u)
    assert rec[0]["los_seconds"] == pytest.approx(t_out - t_in, abs=1.01)
    # flight hours: each flight is airborne t_arr - 1 recorded step ends
    assert fl["flight_hours"] == pytest.approx(3 * (t_arr - 1) / 3600.0)
    assert fl["los_per_flight_hour"] == pytest.approx(2 / fl["flight_hours"])
    assert fl["flights"] == 3 and fl["arrival_share"] == 1.0


def test_warmup_and_logging_area_gate_the_counts():
    start = [[-50 * KM, 0, Z], [50 * KM, 2 * KM, Z]]
    goal = [[50 * KM, 0, Z], [-50 * KM, 2 * KM, Z]]
    # the LoS starts at 198 s: a warm-up of 250 s leaves it out, one of 100 s counts it
    for warmup, los in ((250.0, 0), (100.0, 1)):
        sim = Simulator(_timed(start, goal, [0.0, 0.0], warmup=warmup), 1, autoreset_mode="disabled")
        sim.reset(seed=0)
        _fly_straight(sim, 1000)
        assert sim.last_episode_metrics[0].flow["los"] == los
    # a logging disc of 30 km about (60 km, 0) does not hold the pair's midpoint (0, 1 km) at onset
    sim = Simulator(_timed(start, goal, [0.0, 0.0], logging_radius=30 * KM, center=(60 * KM, 0.0)), 1,
                    autoreset_mode="disabled")
    sim.reset(seed=0)
    _fly_straight(sim, 1000)
    fl = sim.last_episode_metrics[0].flow
    assert fl["los"] == 0 and fl["conflicts"] == 0
    # flight hours count the time inside that disc only (less than 20 km of flight each)
    assert 0 < fl["flight_hours"] < 2 * 20 * KM / 230.0 / 3600


def test_slots_are_reused_and_capacity_waits_counted():
    start = [[-50 * KM, 0, Z], [0, 50 * KM, Z]]
    goal = [[50 * KM, 0, Z], [0, -50 * KM, Z]]
    sc = _timed(start, goal, [0.0, 5.0], slots=1)
    sim = Simulator(sc, 1, autoreset_mode="disabled", config=None)
    assert sim.n_aircraft == 1
    sim.reset(seed=0)
    seen = set()
    zero = np.zeros((1, 1, 3))
    ages = []
    for _ in range(2000):
        out = sim.step(zero)
        f = int(sim.flight_log.slot_flights(0)[0])
        if sim.traffic.active[0, 0]:
            seen.add(f)
            ages.append((f, int(sim.traffic.age[0, 0])))
        if out.episode_over[0]:
            break
    assert seen == {0, 1}
    assert (1, 0) in ages  # the new flight starts with age 0 (clean controller memory)
    fl = sim.last_episode_metrics[0].flow
    rec = {r["flight"]: r for r in fl["flight_records"]}
    assert fl["capacity_waits"] == 1 and fl["spawn_delays"] == 1
    assert rec[1]["actual_entry_time"] == rec[0]["exit_time"] and rec[1]["slot"] == rec[0]["slot"] == 0
    assert rec[1]["reason"] == "arrived"


def test_clock_runs_with_no_aircraft_and_episode_ends_with_the_demand():
    sc = _timed([[-50 * KM, 0, Z]], [[50 * KM, 0, Z]], [100.0], max_steps=5000)
    sim = Simulator(sc, 1, autoreset_mode="disabled", config=None)
    sim.reset(seed=0)
    assert not sim.traffic.active.any()
    zero = np.zeros((1, 1, 3))
    for k in range(1, 100):
        sim.step(zero)
        assert sim.traffic.time[0] == k and not sim.traffic.active.any()
    sim.step(zero)
    assert sim.traffic.active[0, 0] and sim.traffic.time[0] == 100
    _fly_straight(sim, 1000)
    # over once its only flight has arrived, long before the 5000-step horizon
    assert sim.traffic.steps[0] < 600


def test_timed_fields_round_trip_through_json():
    sc = _head_on_with_trailer()
    back = scenario_from_dict(sc.to_dict())
    assert np.array_equal(back.start_time, sc.start_time) and back.slots == sc.slots and back.flow == sc.flow
    with pytest.raises(InputError, match="start_time"):
        _timed([[0, 0, Z]], [[50 * KM, 0, Z]], [-1.0])
    with pytest.raises(InputError, match="slots"):
        build_scenario("x", np.array([[0, 0, Z]]), np.array([[50 * KM, 0, Z]]), "si",
                       Workspace("cylinder", (0, 0, 0), 200 * KM, 0, 20000), 100, slots=2)


def test_flow_demand_is_a_function_of_the_seed():
    opts = dict(density=15, duration=900, warmup=100, climb_share=0.3)
    a, b = make_scenario("flow", make_rng(7), **opts), make_scenario("flow", make_rng(7), **opts)
    for k in ("start_pos", "goal_pos", "start_time", "start_heading"):
        assert np.array_equal(getattr(a, k), getattr(b, k))
    c = make_scenario("flow", make_rng(8), **opts)
    assert c.n_aircraft != a.n_aircraft or not np.array_equal(c.start_pos, a.start_pos)
    assert a.slots == c.slots  # fixed by the options, so copies of one simulator agree


def test_every_policy_meets_the_same_flights():
    from training.evaluate import run_batch
    from baselines.registry import make_reference_policy

    opts = dict(density=20, duration=400, warmup=50, radius=40 * NM)
    lists = {}
    for name in ("direct", "mvp"):
        eps, _ = run_batch(make_reference_policy(name), "flow", [3, 4], opts)
        lists[name] = [e["metrics"]["flights_list"] for e in eps]
    assert lists["direct"] == lists["mvp"] and len(lists["mvp"][0]) > 5


def test_isotropic_lines_hold_the_density():
    # entry rate of the field's formula: lambda = 2 rho R V
    assert entry_rate(10.0, 100 * NM, 230.0) * 3600 == pytest.approx(2 * 10 / 1e4 * 100 * 230 * 3600 / NM)
    opts = dict(density=20, duration=1200, warmup=200, radius=60 * NM)
    sim = Simulator("flow", 4, scenario_options=opts, autoreset_mode="disabled")
    sim.reset(seed=[11, 12, 13, 14])
    _fly_straight(sim, 1300)
    dens = [sim.last_episode_metrics[b].flow["mean_density"] for b in range(4)]
    assert abs(np.mean(dens) / 20 - 1) < 0.10, dens


@pytest.mark.slow
def test_kinetic_gas_rate_of_los_without_resolution():
    """One level, one speed, isotropic tracks, no resolution: new pair LoS per flight hour =
    rho S 4 V / pi at the achieved density (docs/design/peers.md: 2.85 at 10 per 10,000 NM^2, 5 NM, 447 kt)."""
    opts = dict(density=20, duration=2400, warmup=300, flight_levels=[300], radius=80 * NM)
    sim = Simulator("flow", 4, scenario_options=opts, autoreset_mode="disabled")
    sim.reset(seed=[21, 22, 23, 24])
    _fly_straight(sim, 2500)
    fl = [sim.last_episode_metrics[b].flow for b in range(4)]
    los = sum(f["los"] for f in fl)
    hours = sum(f["flight_hours"] for f in fl)
    rho = np.mean([f["mean_density"] for f in fl]) / DENSITY_AREA
    expected = rho * 5 * NM * 4 * 230.0 / math.pi * 3600
    assert los > 100
    assert abs(los / hours / expected - 1) < 0.15, (los / hours, expected)


@pytest.mark.parametrize("opt,val,field", [
    ({"density": 0}, None, "density"), ({"density": -5}, None, "density"),
    ({"warmup": 8000}, None, "warmup"), ({"flight_levels": []}, None, "flight_levels"),
    ({"flight_levels": ["x"]}, None, "flight_levels"), ({"climb_share": 1.5}, None, "climb_share"),
    ({"speed_spread": 0.9}, None, "speed_spread"), ({"layout": "grid"}, None, "layout"),
    ({"logging_fraction": 0}, None, "logging_fraction"), ({"units": "normalised"}, None, "units"),
    ({"radius": 1.0}, None, "radius"), ({"steady_state": "yes"}, None, "steady_state"),
])
def test_flow_options_errors_name_the_field(opt, val, field):
    with pytest.raises(InputError, match=field):
        make_scenario("flow", make_rng(0), **opt)


def test_flow_respawn_is_an_error():
    sim = Simulator("flow", 1, scenario_options=dict(density=5, duration=300, warmup=0, radius=40 * NM))
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="timed"):
        sim.respawn(np.zeros((1, sim.n_aircraft), bool))


def test_untimed_episode_metrics_unchanged_by_flows():
    sim = Simulator("random_atc", 1, scenario_options={"n_aircraft": 4})
    sim.reset(seed=0)
    em = sim.episode_metrics(0)
    assert em.flow is None and "flow" not in em.to_dict() and "flow" not in em.summary()


def test_a_conflict_counts_where_its_los_begins():
    """Detected at entry outside the logging disc, the LoS inside it: the conflict counts, so
    flying straight (no resolution) has IPR 0, never below."""
    start = [[-50 * KM, 0, Z], [50 * KM, 2 * KM, Z]]
    goal = [[50 * KM, 0, Z], [-50 * KM, 2 * KM, Z]]
    sim = Simulator(_timed(start, goal, [0.0, 0.0], logging_radius=20 * KM), 1, autoreset_mode="disabled")
    sim.reset(seed=0)
    _fly_straight(sim, 1000)
    fl = sim.last_episode_metrics[0].flow
    assert fl["conflicts"] == 1 and fl["los"] == 1 and fl["ipr"] == 0.0


@pytest.mark.slow
def test_flow_with_a_fleet_flies_each_type_within_its_limits():
    from baselines.registry import make_reference_policy
    from training.evaluate import run_batch

    pytest.importorskip("openap")
    opts = dict(density=20, duration=400, warmup=60, radius=40 * NM, fleet={"A320": 1, "E190": 1},
                flight_levels=list(range(250, 371, 10)))
    eps, _ = run_batch(make_reference_policy("mvp"), "flow", [1], opts)
    m = eps[0]["metrics"]
    assert m["limit_violations"] == 0 and m["flights"] > 3
    assert {f["type"] for f in m["flights_list"]} <= {"A320", "E190"}
    with pytest.raises(InputError, match="flight_levels"):  # FL450 is above an A320's ceiling
        make_scenario("flow", make_rng(0), fleet="A320", duration=300, warmup=0)
