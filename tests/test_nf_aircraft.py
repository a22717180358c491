"""The "aircraft" NF law: the faithful law plus the turn-to-descend rule (u_min > 0)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.nf import NFOptions, NFParams, NFPolicy, nf_controls
from nfair_env.dynamics import wrap_angle
from nfair_env.scenarios.base import AircraftLimits, Scenario, Workspace
from nfair_env.sim.state import ScenarioBatch, Traffic

from batch_traffic import one_traffic

OMEGA = math.radians(3.0)


def _scenario(n: int = 1, u_min: float = 180.0) -> Scenario:
    lim = AircraftLimits.broadcast(n, u_min=u_min, u_max=260.0, u_desired=230.0, omega_max=OMEGA,
                                   climb_limit=math.radians(3), descent_limit=math.radians(-4), radius=76.0)
    start = np.array([[-70000.0, 0.0, 9000.0], [70000.0, 500.0, 9000.0]])[:n]
    return Scenario(
        name="si", start_pos=start, start_heading=np.array([0.0, math.pi])[:n], goal_pos=np.array([[70000.0, 500.0, 9300.0], [-70000.0, 0.0, 9300.0]])[:n],
        goal_heading=np.array([0.0, math.pi])[:n], limits=lim, sep_h=9260.0, sep_v=304.8, lookahead=300.0,
        workspace=Workspace("cylinder", (0.0, 0.0, 0.0), 111000.0, 3048.0, 13716.0), dt=1.0, max_steps=100,
        target_radius=4630.0, arrival_radius=1852.0, arrival_heading_tol=0.26, sensing_radius=74000.0, units="si",
    )


def _traffic(sc: Scenario, heading: float) -> Traffic:
    """One env's traffic (a batch of one) at the scenario's start, every aircraft heading ``heading``."""
    n = sc.n_aircraft
    return one_traffic(pos=sc.start_pos.copy(), heading=np.full(n, heading), u=np.full(n, 230.0), w=np.zeros(n),
                       omega=np.zeros(n), active=np.ones(n, bool), goal=sc.goal_pos.copy(),
                       goal_heading=sc.goal_heading.copy())


@pytest.mark.parametrize("heading, side", [(math.pi - 0.3, -1.0), (-math.pi + 0.3, 1.0), (2.0, -1.0)])
def test_facing_away_turns_at_the_limit_towards_the_descent_direction(heading, side):
    # the goal lies ahead along +x; facing away, the faithful law asks for u < 0
    sc = _scenario()
    sb = ScenarioBatch.from_scenarios([sc])
    tr = _traffic(sc, heading)
    faithful = NFPolicy()
    cf = faithful.controls(tr, sb)[0]
    assert faithful.stats.reverse_clipped == 1 and cf[0, 0] == pytest.approx(180.0)
    pol = NFPolicy(NFOptions(law="aircraft"))
    c = pol.controls(tr, sb)[0]
    assert pol.name == "nf_aircraft"
    assert c[0, 0] == pytest.approx(180.0)  # u_min
    assert c[0, 2] == pytest.approx(side * OMEGA)  # the turn-rate limit, the shorter way to -grad_h Phi
    g = pol.last.grad[0, 0]
    psi = math.atan2(-g[1], -g[0])
    assert np.sign(wrap_angle(np.array([psi - heading]))[0]) == side
    assert pol.stats.turn_to_descend == 1 and pol.stats.reverse_clipped == 0 and pol.stats.reversing == 1
    assert bool(pol.last.turning[0, 0])


def test_equals_the_faithful_law_where_it_flies_forward():
    sc = _scenario(n=2)
    sb = ScenarioBatch.from_scenarios([sc])
    tr = _traffic(sc, 0.0)
    tr.heading[0, 1] = math.pi  # both head towards their goals
    a = NFPolicy().controls(tr, sb)
    pol = NFPolicy(NFOptions(law="aircraft"))
    b = pol.controls(tr, sb)
    np.testing.assert_array_equal(a, b)
    assert pol.stats.turn_to_descend == 0


def test_aircraft_that_can_reverse_fly_the_faithful_law():
    import nfair_env

    for seed in (0,):  # paper5 has u_min < 0: the rule never applies
        env = nfair_env.parallel_env(scenario="paper5")
        env.reset(seed=seed)
        f, a = NFPolicy(), NFPolicy(NFOptions(law="aircraft"))
        f.reset(env)
        a.reset(env)
        for _ in range(60):  # bounded
            np.testing.assert_array_equal(f.controls(env.traffic, env.scenarios), a.controls(env.traffic, env.scenarios))
            env.step(f.act(env))
        assert a.stats.turn_to_descend == 0


def test_law_needs_the_minimum_speed_and_turn_limit():
    pos = np.array([[0.2, 0.0, 0.0]])
    with pytest.raises(ValueError, match="aircraft"):
        nf_controls(pos, np.array([0.0]), np.zeros((1, 3)), np.zeros((1, 3)), np.array([0.0]), 0.02, 5e-4,
                    0.2, -0.2, NFParams(), NFOptions(law="aircraft"), can_reverse=False)


def test_seed_10002_aircraft_0_arrives():
    # the example: the faithful law passes 0.03 NM from the goal 29 deg off and recedes
    import nfair_env

    env = nfair_env.parallel_env(scenario="random_atc", n_aircraft=5)
    out = {}
    for law in ("faithful", "aircraft"):
        env.reset(seed=10002)
        pol = NFPolicy(NFOptions(law=law))
        pol.reset(env)
        for _ in range(env.scenario.max_steps + 1):  # bounded; the env truncates
            if not env.agents:
                break
            env.step(pol.act(env))
        out[law] = env.episode_metrics()
    assert not out["faithful"].arrived[0]
    assert out["aircraft"].arrived[0] and out["aircraft"].arrival_rate == 1.0
    assert out["aircraft"].los_count == 0 and out["aircraft"].collisions == 0


def test_atc_preset_uses_its_own_sensing_radius():
    import nfair_env
    from baselines.nf import ATC_PRESET_SENSING_RADIUS, nf_aircraft_atc
    from training.evaluate import make_policy

    pol = make_policy("nf-aircraft-atc")
    assert pol.options.law == "aircraft" and pol.name == "nf_aircraft_atc"
    assert ATC_PRESET_SENSING_RADIUS == pytest.approx(20 * 1852.0)
    env = nfair_env.parallel_env(scenario="random_atc", n_aircraft=5)
    env.reset(seed=20000)
    pol.reset(env)
    assert pol.params.sensing_radius == pytest.approx(pol.frame.length_to(ATC_PRESET_SENSING_RADIUS))
    # the same as the aircraft law run in an env whose sensing radius is 20 NM
    env2 = nfair_env.parallel_env(scenario="random_atc", n_aircraft=5, sensing_radius=ATC_PRESET_SENSING_RADIUS)
    env2.reset(seed=20000)
    ref = NFPolicy(NFOptions(law="aircraft"))
    ref.reset(env2)
    np.testing.assert_array_equal(pol.controls(env.traffic, env.scenarios), ref.controls(env2.traffic, env2.scenarios))
    assert nf_aircraft_atc().sensing_radius == ATC_PRESET_SENSING_RADIUS
    with pytest.raises(ValueError, match="sensing_radius"):
        NFPolicy(sensing_radius=-1.0)
