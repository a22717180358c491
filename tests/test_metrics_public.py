"""Scores with known answers, through the public API only (``env.step``,
``env.episode_metrics()``, ``env.conflicts()``, ``env.respawn``): constructed encounters
whose LoS time, worst intrusion and effort integrals are computed by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import nfair_env
from nfair_env.dynamics import actions_to_controls
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace

UD = 5e-4  # desired speed of the normalised frame (per time unit, dt = 1)


def _scenario(start, goal, heading, *, radius=0.01, sep=0.05, lookahead=120.0, max_steps=2000, arrival=0.01):
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    n = len(start)
    lim = AircraftLimits.broadcast(n, u_min=-4 * UD, u_max=4 * UD, u_desired=UD, omega_max=0.05,
                                   climb_limit=math.radians(15), descent_limit=math.radians(-20), radius=radius)
    return Scenario(
        name="hand", start_pos=start, start_heading=np.asarray(heading, float), goal_pos=goal,
        goal_heading=np.asarray(heading, float), limits=lim, sep_h=sep, sep_v=sep, lookahead=lookahead,
        workspace=Workspace("sphere", (0, 0, 0), 1.0), dt=1.0, max_steps=max_steps, target_radius=0.01,
        arrival_radius=arrival, arrival_heading_tol=0.2, sensing_radius=0.3, units="normalised",
    )


def _fly(env, action, steps):
    """Hold ``action`` (3,) for every live aircraft for at most ``steps`` env steps."""
    a = np.asarray(action, np.float32)
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        env.step({ag: a for ag in env.agents})


# the two aircraft of the head-on pass: lateral offset 0.03, closing at 2 u_d = 1e-3 per step,
# horizontal distance dx(t) = 0.6005 - 1e-3 t
OFFSET, DX0 = 0.03, 0.6005


def _head_on_pass():
    start = [[-DX0 / 2, 0.0, 0.0], [DX0 / 2, OFFSET, 0.0]]
    goal = [[0.9, 0.0, 0.0], [-0.9, OFFSET, 0.0]]
    return _scenario(start, goal, [0.0, math.pi])


def test_los_seconds_count_and_worst_intrusion_of_a_straight_pass():
    env = nfair_env.parallel_env(_head_on_pass())
    env.reset(seed=0)
    _fly(env, [0, 0, 0], 700)  # straight at u_d: the pass is over by t = 640
    m = env.episode_metrics()
    # LoS while sqrt(dx^2 + 0.03^2) < 0.05, i.e. |dx| < 0.04: t in (560.5, 640.5), sampled at
    # every substep end t = 1, 2, ...: t = 561 ... 640, 80 substeps of dt = 1
    assert m.los_count == 1
    assert m.los_seconds == pytest.approx(80.0)
    # closest sample t = 600: dx = 5e-4
    s_min = math.hypot(5e-4, OFFSET) / 0.05
    assert m.min_separation == pytest.approx(s_min, rel=1e-9)
    assert m.worst_intrusion == pytest.approx(1.0 - s_min, rel=1e-9)
    assert m.collisions == 0 and m.limit_violations == 0
    assert m.steps == 700 and m.sim_time == pytest.approx(700.0)


def test_two_separate_los_events_are_counted_twice():
    env = nfair_env.parallel_env(_head_on_pass())
    env.reset(seed=0)
    _fly(env, [0, 0, 0], 600)  # in LoS since t = 561; dx = 5e-4 now
    # reverse both at u_d (a0 = -0.4: u = u_d - 0.4 (u_d - u_min) = -u_d) out of LoS ...
    _fly(env, [-0.4, 0, 0], 100)  # dx back to 0.1005: LoS ended at dx = 0.04
    m = env.episode_metrics()
    assert m.los_count == 1 and m.los_seconds == pytest.approx(40 + 39, abs=1e-6)  # 561..600, then 39 back
    _fly(env, [0, 0, 0], 80)  # forward again: dx 0.1005 -> 0.0205, a second entry at dx < 0.04 (t = 61 ... 80)
    m = env.episode_metrics()
    assert m.los_count == 2 and m.collisions == 0
    assert m.los_seconds == pytest.approx(79 + 20, abs=1e-6)


def test_effort_integrals_and_level_fraction():
    sc = _scenario([[0.0, 0.0, 0.0]], [[0.5, 0.0, 0.0]], [0.0])
    env = nfair_env.parallel_env(sc)
    env.reset(seed=0)
    action = np.array([1.0, 0.5, 0.5])  # u = u_max, half the climb angle, half the turn rate
    u, w, om = actions_to_controls(action[None, :], sc.limits)
    assert u[0] == pytest.approx(4 * UD) and om[0] == pytest.approx(0.025)
    steps = 10
    _fly(env, action, steps)
    m = env.episode_metrics()
    assert m.control_effort_omega[0] == pytest.approx(0.025 * steps, rel=1e-9)  # integral |omega| dt (rad)
    assert m.control_effort_w[0] == pytest.approx(abs(w[0]) * steps, rel=1e-9)  # integral |w| dt (length)
    assert m.control_effort_u[0] == pytest.approx(3 * UD * steps, rel=1e-9)  # integral |u - u_d| dt
    assert m.level_flight_fraction[0] == pytest.approx(0.0)
    # level, straight, at u_d: no effort at all, all of it level flight
    env.reset(seed=0)
    _fly(env, [0, 0, 0], steps)
    m = env.episode_metrics()
    assert m.control_effort_omega == [0.0] and m.control_effort_w == [0.0] and m.control_effort_u == [0.0]
    assert m.level_flight_fraction == [1.0]


def test_effort_with_substeps_integrates_each_substep():
    sc = _scenario([[0.0, 0.0, 0.0]], [[0.5, 0.0, 0.0]], [0.0])
    env = nfair_env.parallel_env(sc, substeps=5)
    env.reset(seed=0)
    _fly(env, [0.0, 0.0, -1.0], 3)  # 15 substeps at omega = -omega_max
    m = env.episode_metrics()
    assert m.control_effort_omega[0] == pytest.approx(0.05 * 15, rel=1e-9) and m.sim_time == pytest.approx(15.0)


def test_conflicts_reports_the_predicted_pair_with_its_times():
    env = nfair_env.parallel_env(_head_on_pass())
    env.reset(seed=0)
    res, slots = env.conflicts()
    assert res.n_conflicts == 0 and res.n_los == 0 and list(slots) == [0, 1]  # LoS is 560 s away, lookahead 120
    _fly(env, [0, 0, 0], 500)  # dx = 0.1005: entry at t_in = (0.1005 - 0.04) / 1e-3 = 60.5 s
    res, slots = env.conflicts()
    assert res.conflict_pairs.tolist() == [[0, 1]] and res.n_los == 0
    assert res.t_in[0] == pytest.approx(60.5, rel=1e-6)
    assert res.tcpa[0] == pytest.approx(100.5, rel=1e-6) and res.dcpa[0] == pytest.approx(OFFSET, rel=1e-6)
    _fly(env, [0, 0, 0], 100)  # t = 600: in LoS now
    res, _ = env.conflicts()
    assert res.los_pairs.tolist() == [[0, 1]] and res.t_in[0] <= 0


def test_conflicts_skip_finished_aircraft():
    # aircraft 0 arrives quickly (0.05 ahead at u_max), aircraft 1 and 2 are in conflict
    start = [[0.0, -0.5, 0.0], [-0.3, 0.3, 0.0], [0.3, 0.33, 0.0]]
    goal = [[0.05, -0.5, 0.0], [0.9, 0.3, 0.0], [-0.9, 0.33, 0.0]]
    env = nfair_env.parallel_env(_scenario(start, goal, [0.0, 0.0, math.pi], lookahead=1000.0))
    env.reset(seed=0)
    _fly(env, [1.0, 0, 0], 30)
    assert env.agents == ["aircraft_1", "aircraft_2"]
    res, slots = env.conflicts()
    assert list(slots) == [1, 2]
    assert res.conflict_pairs.tolist() == [[0, 1]]  # indices into ``slots``


def _finish_slot0(env, steps=40):
    """Fly aircraft 0 at u_max to its goal 0.05 ahead; the others hold u = 0 (a0 = -0.2)."""
    for _ in range(steps):  # bounded
        if "aircraft_0" not in env.agents:
            return
        env.step({a: np.array([1.0 if a == "aircraft_0" else -0.2, 0, 0], np.float32) for a in env.agents})
    raise AssertionError("aircraft 0 did not arrive")


def test_respawn_places_a_rotated_copy_of_the_route():
    start = [[0.5, 0.0, 0.1], [-0.6, -0.6, -0.2]]
    goal = [[0.55, 0.0, 0.1], [0.6, 0.6, -0.2]]
    env = nfair_env.parallel_env(_scenario(start, goal, [0.0, math.pi / 4]))
    env.reset(seed=3)
    _finish_slot0(env)
    placed = env.respawn(np.array([0]))
    assert placed.tolist() == [True] and "aircraft_0" in env.agents
    t = env.traffic  # a batch of one
    sc = env.scenario
    # rotated about the vertical axis through the centre: radius, altitude, route length kept
    assert np.hypot(*t.pos[0, 0, :2]) == pytest.approx(0.5) and t.pos[0, 0, 2] == pytest.approx(0.1)
    assert np.linalg.norm(t.goal[0, 0] - t.pos[0, 0]) == pytest.approx(0.05)
    ang = math.atan2(t.pos[0, 0, 1], t.pos[0, 0, 0])
    assert math.remainder(t.heading[0, 0] - (sc.start_heading[0] + ang), 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert t.u[0, 0] == pytest.approx(UD) and t.w[0, 0] == 0 and t.omega[0, 0] == 0
    d = t.pos[0, 0] - t.pos[0, 1]
    assert max(np.hypot(d[0], d[1]) / 0.05, abs(d[2]) / 0.05) >= 2.0
    with pytest.raises(ValueError, match="still active"):
        env.respawn(np.array([0]))


def test_respawn_failure_leaves_the_slot_empty():
    # slot 0's route starts at the centre: every rotation starts there, next to aircraft 1
    start = [[0.0, 0.0, 0.0], [0.0, 0.06, 0.0]]
    goal = [[0.05, 0.0, 0.0], [0.0, 0.9, 0.0]]
    env = nfair_env.parallel_env(_scenario(start, goal, [0.0, math.pi / 2]))
    env.reset(seed=0)
    _finish_slot0(env)
    placed = env.respawn(np.array([0]), max_tries=7)
    assert placed.tolist() == [False]
    assert env.agents == ["aircraft_1"] and not env.traffic.active[0, 0]
