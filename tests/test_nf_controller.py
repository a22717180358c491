"""Tests of the NF control law, frames and the NF / direct policies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.base import Policy
from baselines.direct import DirectPolicy
from baselines.nf import FORWARD_OMEGA_MAX, NFFrame, NFOptions, NFParams, NFPolicy, nf_controls
from baselines.nf.potential import neighbour_pairs
from nfair_env.dynamics import actions_to_controls, step_dynamics, wrap_angle
from nfair_env.scenarios.base import AircraftLimits, Scenario, Workspace
from nfair_env.sim.state import ScenarioBatch
from batch_traffic import one_traffic

UD = 5e-4
A_C = math.radians(15.0)
A_D = math.radians(-20.0)


def _controls(pos, heading, vel, goals, gh, options=None, params=None, **kw):
    return nf_controls(pos, heading, vel, goals, gh, 0.025, UD, A_C, A_D, params or NFParams(), options, **kw)


def _finite(res) -> bool:
    arrays = [v for v in res.__dict__.values() if isinstance(v, np.ndarray)]
    return all(np.all(np.isfinite(a)) for a in arrays if a.dtype.kind == "f")


def _closed_loop(start, goal, options=None, max_steps=6000, tol=2e-3, tol_heading=math.radians(5), check=None):
    """Plain loop with step_dynamics; returns (converged step or None, min centre distance, final pos, heading)."""
    n = start.shape[0]
    gh = np.arctan2(goal[:, 1] - start[:, 1], goal[:, 0] - start[:, 0])
    pos, hd = start.copy(), gh.copy()
    vel = np.stack([UD * np.cos(hd), UD * np.sin(hd), np.zeros(n)], 1)
    min_d = np.inf
    for t in range(max_steps):  # bounded
        r = _controls(pos, hd, vel, goal, gh, options)
        if check is not None:
            check(r)
        pos, hd = step_dynamics(pos, hd, r.u, r.w, r.omega, 1.0)
        vel = np.stack([r.u * np.cos(hd), r.u * np.sin(hd), r.w], 1)
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + 9 * np.eye(n)
        min_d = min(min_d, d.min())
        if np.all(np.linalg.norm(pos - goal, axis=1) < tol) and np.all(np.abs(wrap_angle(hd - gh)) < tol_heading):
            return t + 1, min_d, pos, hd
    return None, min_d, pos, hd


def _fpa_check(r):
    alpha = np.arctan2(r.w, np.abs(r.u))
    assert np.all(alpha <= A_C + 1e-12) and np.all(alpha >= A_D - 1e-12)
    assert _finite(r)


# ----------------------------------------------------------------------------- options


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(law="backwards"), "law"),
        (dict(epsilon=0.0), "epsilon"),
        (dict(k_phi=-1.0), "k_phi"),
        (dict(eps_rho=0.0), "eps_rho"),
        (dict(theta0=0.3, theta_hat=0.2), "theta"),
        (dict(u_max_factor=0.5), "u_max_factor"),
        (dict(omega_max=0.0), "omega_max"),
        (dict(blend="spline"), "blend"),
        (dict(tau=0.0), "tau"),
        (dict(forward_fallback="x"), "forward_fallback"),
        (dict(collided_mode="x"), "collided_mode"),
    ],
)
def test_options_validation_names_field(kw, field):
    with pytest.raises(ValueError, match=field):
        NFOptions(**kw)


def test_forward_law_has_mandatory_omega_cap():
    assert NFOptions().law == "faithful" and NFOptions().omega_max is None
    assert NFOptions(law="forward").omega_max == FORWARD_OMEGA_MAX == 0.005
    assert NFOptions(law="forward", omega_max=0.01).omega_max == 0.01


# ----------------------------------------------------------------------------- degenerate cases


def test_no_nan_in_degenerate_cases():
    goals = np.array([[0.3, 0.0, 0.0], [-0.3, 0.2, 0.0]])
    gh = np.array([0.0, 0.5])
    vel = np.zeros((2, 3))
    cases = {
        # both at their goals (grad = 0, U = 0, rho = 0)
        "at_goal": (goals.copy(), gh.copy()),
        # heading perpendicular to a purely horizontal gradient (P = 0, Phi_z = 0)
        "P_zero": (np.array([[0.0, 0.0, 0.0], [-0.3, -0.4, 0.0]]), np.array([math.pi / 2, 0.0])),
        # neighbour exactly at the sensing boundary
        "boundary": (np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]), np.array([0.0, 1.0])),
        # in contact (collided)
        "contact": (np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]]), np.array([0.0, 1.0])),
        # outside the workspace ball
        "outside": (np.array([[0.0, 0.0, 0.99], [-0.3, -0.4, 0.0]]), np.array([0.0, 1.0])),
    }
    for law in ("faithful", "forward"):
        for blend in ("vector", "angle"):
            opt = NFOptions(law=law, blend=blend)
            for name, (pos, hd) in cases.items():
                r = _controls(pos, hd, vel, goals, gh, opt)
                assert _finite(r), name
                _fpa_check(r)
    # directly above the goal at the centre (rho = 0 exactly, alpha_nh = -90 deg)
    r = _controls(np.array([[0.0, 0.0, 0.2]]), np.array([1.0]), np.zeros((1, 3)), np.zeros((1, 3)), np.array([0.0]))
    assert _finite(r) and r.w[0] < 0 and r.alpha_nh[0] == pytest.approx(-math.pi / 2)
    # at the goal: no motion
    r = _controls(goals, gh, vel, goals, gh)
    np.testing.assert_array_equal(r.u, 0.0)
    np.testing.assert_array_equal(r.w, 0.0)
    np.testing.assert_array_equal(r.omega, 0.0)


def test_collided_aircraft_escape_or_hold():
    goals = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0]])
    gh = np.array([0.0, math.pi])
    pos = np.array([[0.0, 0.0, 0.0], [0.045, 0.0, 0.01]])
    hd = np.array([0.0, math.pi])
    r = _controls(pos, hd, np.zeros((2, 3)), goals, gh)
    assert r.collided.all()
    # each moves away from the other: aircraft 0 (at -x of 1) has dx/dt < 0
    vx = r.u * np.cos(hd)
    assert vx[0] < 0 and vx[1] > 0 and r.w[1] > 0 >= r.w[0]
    r = _controls(pos, hd, np.zeros((2, 3)), goals, gh, NFOptions(collided_mode="hold"))
    np.testing.assert_array_equal(r.as_array(), 0.0)


# ----------------------------------------------------------------------------- invariants


def test_flight_path_angle_within_limits_random_states():
    rng = np.random.default_rng(3)
    for _ in range(20):  # bounded
        n = 6
        pos = rng.uniform(-0.4, 0.4, (n, 3))
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(n)
        if d.min() < 0.06:
            continue
        goals = rng.uniform(-0.5, 0.5, (n, 3))
        gh = rng.uniform(-math.pi, math.pi, n)
        hd = rng.uniform(-math.pi, math.pi, n)
        vel = rng.normal(0, UD, (n, 3))
        for opt in (NFOptions(), NFOptions(law="forward"), NFOptions(epsilon=0.03, epsilon_schedule=True)):
            r = _controls(pos, hd, vel, goals, gh, opt)
            _fpa_check(r)
            assert np.all(np.abs(r.u) <= 4 * UD * (1 + 1e-12))
            # the law's own promise when no guard is active (docs/design/nf.md §4.7)
            free = ~r.u_capped & ~r.collided
            if opt.law == "faithful":
                assert np.all(r.phi_dot_estimate[free] <= -r.U[free] * opt.epsilon * (1 - 1e-9) + 1e-15)


def test_decentralised_far_aircraft_change_nothing():
    rng = np.random.default_rng(11)
    pos = np.array([[0.0, 0.0, 0.0], [0.12, 0.05, 0.0], [-0.05, 0.15, 0.02], [0.6, 0.0, 0.0], [0.0, -0.6, 0.1]])
    goals = rng.uniform(-0.5, 0.5, (5, 3))
    gh = rng.uniform(-math.pi, math.pi, 5)
    hd = rng.uniform(-math.pi, math.pi, 5)
    vel = rng.normal(0, UD, (5, 3))
    for pairs_method in (None, "sparse"):
        kw = {}
        if pairs_method == "sparse":
            kw_pairs = lambda p: dict(pairs=neighbour_pairs(p, 0.3))  # noqa: E731
        else:
            kw_pairs = lambda p: kw  # noqa: E731
        a = _controls(pos, hd, vel, goals, gh, **kw_pairs(pos))
        pos2 = pos.copy()
        pos2[3] = [0.45, -0.35, 0.3]  # aircraft 3 moves, still beyond d_s of 0, 1, 2
        vel2 = vel.copy()
        vel2[3] = [-UD, UD, 0.0]
        b = _controls(pos2, hd, vel2, goals, gh, **kw_pairs(pos2))
        for i in (0, 1, 2):
            assert np.linalg.norm(pos2[3] - pos[i]) > 0.3 and np.linalg.norm(pos[3] - pos[i]) > 0.3
        for name in ("u", "w", "omega", "phi", "dphidt", "phi_ref", "phi_ref_dot"):
            np.testing.assert_allclose(getattr(a, name)[:3], getattr(b, name)[:3], rtol=0, atol=1e-15, err_msg=name)


def test_dense_and_sparse_paths_agree():
    rng = np.random.default_rng(2)
    pos = np.array([[0.0, 0.0, 0.0], [0.12, 0.05, 0.0], [-0.05, 0.15, 0.02], [0.2, -0.1, -0.05]])
    goals = rng.uniform(-0.5, 0.5, (4, 3))
    gh = rng.uniform(-math.pi, math.pi, 4)
    hd = rng.uniform(-math.pi, math.pi, 4)
    vel = rng.normal(0, UD, (4, 3))
    for opt in (NFOptions(), NFOptions(law="forward")):
        a = _controls(pos, hd, vel, goals, gh, opt)
        b = _controls(pos, hd, vel, goals, gh, opt, pairs=neighbour_pairs(pos, 0.3, "kdtree"))
        for name in ("u", "w", "omega", "phi", "dphidt", "phi_ref_dot"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-14, err_msg=name)


# ----------------------------------------------------------------------------- closed loop


def test_head_on_same_altitude_separate_and_arrive():
    start = np.array([[-0.6, 0.01, 0.0], [0.6, -0.01, 0.0]])
    goal = np.array([[0.6, 0.01, 0.0], [-0.6, -0.01, 0.0]])
    t, min_d, pos, hd = _closed_loop(start, goal, max_steps=4000, check=_fpa_check)
    assert t is not None, "did not converge"
    assert min_d > 0.05 + 0.03  # never closer than contact plus a margin
    assert np.all(np.linalg.norm(pos - goal, axis=1) < 2e-3)
    gh = np.array([0.0, math.pi])
    assert np.all(np.abs(wrap_angle(hd - gh)) < math.radians(5))


def test_vertical_conflict_resolved_and_slopes_limited():
    # one aircraft must climb 0.2 over 1.0: steeper than nothing, shallower than alpha_C
    start = np.array([[-0.5, 0.0, -0.1], [0.5, 0.02, 0.1]])
    goal = np.array([[0.5, 0.0, 0.1], [-0.5, 0.02, -0.1]])
    t, min_d, _, _ = _closed_loop(start, goal, max_steps=5000, check=_fpa_check)
    assert t is not None and min_d > 0.05


@pytest.mark.slow
@pytest.mark.parametrize("law", ["faithful", "forward"])
def test_paper5_converges_without_collision(law):
    start = np.array([[-0.62, -0.30, -0.55], [-0.65, 0.35, 0.00], [-0.05, -0.30, 0.00], [0.25, -0.70, -0.30],
                      [0.62, 0.05, 0.45]])
    goal = np.array([[0.60, 0.25, -0.58], [0.55, 0.45, 0.00], [0.25, 0.75, 0.00], [-0.15, 0.35, 0.20],
                     [-0.60, 0.10, 0.10]])
    opt = NFOptions(law=law, omega_max=0.05 if law == "faithful" else None)
    t, min_d, _, _ = _closed_loop(start, goal, opt, max_steps=6000, check=_fpa_check)
    assert t is not None and 3700 < t < 4500  # aircraft 4's climb alone takes ~3730
    assert 0.10 < min_d < 0.14  # docs/design/nf.md §9: surface gap 0.06-0.076 (+ r_i + r_j = 0.05)


# ----------------------------------------------------------------------------- frames


def _si_scenario(n=2, u_min=180.0):
    lim = AircraftLimits.broadcast(n, u_min=u_min, u_max=260.0, u_desired=230.0, omega_max=math.radians(3),
                                   climb_limit=math.radians(3), descent_limit=math.radians(-4), radius=76.0)
    start = np.array([[-70000.0, 0.0, 9000.0], [70000.0, 500.0, 9000.0]])[:n]
    return Scenario(
        name="si2", start_pos=start, start_heading=np.array([0.0, math.pi])[:n], goal_pos=np.array([[70000.0, 500.0, 9300.0], [-70000.0, 0.0, 9300.0]])[:n],
        goal_heading=np.array([0.0, math.pi])[:n], limits=lim, sep_h=9260.0, sep_v=304.8, lookahead=300.0,
        workspace=Workspace("cylinder", (0.0, 0.0, 0.0), 111000.0, 3048.0, 13716.0), dt=1.0, max_steps=100,
        target_radius=4630.0, arrival_radius=1852.0, arrival_heading_tol=0.26, sensing_radius=74000.0, units="si",
    )


def test_frame_si_roundtrip_and_scaling():
    sc = _si_scenario()
    fr = NFFrame.from_scenario(sc)
    assert fr.kappa == pytest.approx(9260.0 / 304.8)
    assert fr.workspace_radius == 1.0
    # the scaled workspace cylinder fits in the unit ball: its rim corner is on the sphere
    corner = np.array([111000.0, 0.0, 13716.0])
    assert np.linalg.norm(fr.pos_to(corner)) == pytest.approx(1.0)
    q = np.array([[1234.0, -5678.0, 9000.0], [0.0, 0.0, 3048.0]])
    np.testing.assert_allclose(fr.pos_from(fr.pos_to(q)), q, rtol=1e-12)
    v = np.array([[200.0, -30.0, 5.0]])
    np.testing.assert_allclose(fr.vel_from(fr.vel_to(v)), v, rtol=1e-12)
    assert fr.speed_to(230.0) == pytest.approx(5e-4)  # the seed's tuning holds
    a = math.radians(3)
    assert math.tan(fr.angle_to(a)) == pytest.approx(fr.kappa * math.tan(a))
    assert fr.angle_from(fr.angle_to(a)) == pytest.approx(a)
    assert fr.vspeed_from(fr.vel_to(v)[0, 2]) == pytest.approx(5.0)
    assert fr.rate_from(fr.rate_to(0.05)) == pytest.approx(0.05)


def test_frame_normalised_is_identity():
    import nfair_env

    env = nfair_env.parallel_env(scenario="paper5")
    env.reset(seed=0)
    fr = NFFrame.from_scenario(env.scenario)
    assert (fr.L, fr.kappa, fr.T_s, fr.workspace_radius) == (1.0, 1.0, 1.0, 1.0)
    q = np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_array_equal(fr.pos_to(q), q)


# ----------------------------------------------------------------------------- policies


def _run_env(policy, scenario="paper5", steps=60, **kw):
    import nfair_env

    env = nfair_env.parallel_env(scenario=scenario, **kw)
    env.reset(seed=0)
    policy.reset(env)
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        traffic, sb = env.traffic, env.scenarios
        actions = policy.act(env)
        assert set(actions) == set(env.agents)
        arr = np.stack([actions[a] for a in env.agents])
        assert arr.dtype == np.float32 and np.all(np.abs(arr) <= 1.0)
        # the env's action map reproduces the policy's (clipped) controls
        idx = [env.agent_index(a) for a in env.agents]
        ctrl = policy.controls(traffic, sb, **({"record": False} if isinstance(policy, NFPolicy) else {}))[0]
        u, w, om = actions_to_controls(arr, env.scenario.limits.subset(np.array(idx)))
        scale = env.scenario.limits.u_max[idx]
        np.testing.assert_allclose(u, ctrl[idx, 0], atol=1e-6 * scale.max())
        np.testing.assert_allclose(w, ctrl[idx, 1], atol=1e-6 * scale.max())
        np.testing.assert_allclose(om, ctrl[idx, 2], atol=1e-6 * env.scenario.limits.omega_max.max())
        env.step(actions)
    return env


def test_nf_policy_protocol_and_stats():
    pol = NFPolicy()
    assert isinstance(pol, Policy) and pol.name == "nf_faithful"
    env = _run_env(pol, steps=40)
    st = pol.stats
    assert st.steps == 40 and st.agent_steps == 40 * env.scenario.n_aircraft
    assert st.collided == 0 and st.phi_rise == 0
    assert set(st.rates()) >= {"u_capped", "omega_capped", "reversing", "phi_rise"}
    assert pol.last is not None and _finite(pol.last)
    d = st.as_dict()
    assert isinstance(d["per_aircraft_phi_rise"], list)


def test_nf_policy_forward_on_aircraft_kinematics():
    pol = NFPolicy(NFOptions(law="forward"))
    env = _run_env(pol, scenario="head_on_atc", steps=30)
    assert pol.name == "nf_forward"
    assert pol.frame.kappa > 1 and pol.frame.L > 1e4
    tr = env.traffic
    assert np.all(tr.u[tr.active] >= env.scenario.limits.u_min[tr.active[0]] - 1e-9)


def test_faithful_policy_counts_clipped_reversing_with_u_min_positive():
    # an aircraft facing away from its goal: the faithful law asks for u < 0, u_min > 0 clips it
    sc = _si_scenario(n=1)
    tr = one_traffic(
        pos=sc.start_pos.copy(), heading=np.array([math.pi]), u=np.array([230.0]), w=np.zeros(1),
        omega=np.zeros(1), active=np.ones(1, bool), goal=sc.goal_pos.copy(), goal_heading=sc.goal_heading.copy(),
    )
    pol = NFPolicy()
    c = pol.controls(tr, ScenarioBatch.from_scenarios([sc]))[0]
    assert pol.stats.reversing == 1 and pol.stats.reverse_clipped == 1
    assert c[0, 0] == pytest.approx(180.0)


def test_inactive_slots_are_ignored():
    sc = _si_scenario(n=2)
    tr = one_traffic(
        pos=np.array([[0.0, 0.0, 9000.0], [3000.0, 0.0, 9000.0]]), heading=np.zeros(2), u=np.full(2, 230.0),
        w=np.zeros(2), omega=np.zeros(2), active=np.array([True, False]), goal=sc.goal_pos.copy(),
        goal_heading=sc.goal_heading.copy(),
    )
    pol = NFPolicy(NFOptions(law="forward"))
    c = pol.controls(tr, ScenarioBatch.from_scenarios([sc]))[0]
    np.testing.assert_array_equal(c[1], 0.0)
    assert not pol.last.collided[tr.active].any()  # the inactive aircraft (inside the NF sphere) is not a neighbour


def test_direct_policy_flies_to_goal():
    pol = DirectPolicy()
    assert isinstance(pol, Policy)
    env = _run_env(pol, steps=5)
    # a single aircraft in closed loop reaches its goal
    sc = env.scenario
    lim = sc.limits.subset(np.array([0]))
    tr = one_traffic(
        pos=np.array([[-0.5, 0.2, -0.1]]), heading=np.array([2.0]), u=np.array([UD]), w=np.zeros(1),
        omega=np.zeros(1), active=np.ones(1, bool), goal=np.array([[0.3, -0.1, 0.05]]), goal_heading=np.array([0.3]),
    )

    class _Sc:  # the fields DirectPolicy reads of a (B = 1) ScenarioBatch
        limits = lim
        hold_time = 1.0
        target_radius = np.array([sc.target_radius])
        arrival_radius = np.array([sc.arrival_radius])

    best = np.inf
    for _ in range(4000):  # bounded
        c = pol.controls(tr, _Sc)[0]
        alpha = np.arctan2(c[:, 1], np.abs(c[:, 0]))
        assert np.all(alpha <= A_C + 1e-12) and np.all(alpha >= A_D - 1e-12)
        pos, hd = step_dynamics(tr.pos[0], tr.heading[0], c[:, 0], c[:, 1], c[:, 2], 1.0)
        tr = one_traffic(pos=pos, heading=hd, u=c[:, 0], w=c[:, 1], omega=c[:, 2], active=tr.active[0],
                         goal=tr.goal[0], goal_heading=tr.goal_heading[0])
        best = min(best, float(np.linalg.norm(tr.pos - tr.goal)))
    assert best < sc.arrival_radius


def test_phi_ref_dot_is_the_directional_derivative():
    pos = np.array([[0.2, -0.3, 0.1]])
    goal = np.array([[-0.1, 0.2, 0.0]])
    gh = np.array([1.0])
    hd = np.array([0.4])
    opt = NFOptions()
    r = _controls(pos, hd, np.zeros((1, 3)), goal, gh, opt)
    v = np.array([[r.u[0] * math.cos(hd[0]), r.u[0] * math.sin(hd[0]), r.w[0]]])
    ref = [_controls(pos + s * opt.tau * v, hd, np.zeros((1, 3)), goal, gh, opt).phi_ref[0] for s in (1, -1)]
    assert r.phi_ref_dot[0] == pytest.approx((ref[0] - ref[1]) / (2 * opt.tau), rel=1e-9)
    assert r.phi_ref_dot[0] != 0.0


def test_rvf_form_runs_in_the_control_law():
    rng = np.random.default_rng(4)
    pos = np.array([[0.0, 0.0, 0.0], [0.1, 0.05, 0.0], [-0.05, 0.12, 0.02], [0.15, -0.1, -0.05], [0.6, 0.0, 0.0]])
    goals = rng.uniform(-0.5, 0.5, (5, 3))
    gh = rng.uniform(-math.pi, math.pi, 5)
    hd = rng.uniform(-math.pi, math.pi, 5)
    vel = rng.normal(0, UD, (5, 3))
    r = _controls(pos, hd, vel, goals, gh, params=NFParams(form="rvf"))
    assert _finite(r) and not r.collided.any()
    _fpa_check(r)
    # the far aircraft 4 has no neighbour: its controls equal the product form's
    q = _controls(pos, hd, vel, goals, gh)
    assert r.u[4] == pytest.approx(q.u[4]) and r.omega[4] == pytest.approx(q.omega[4])
