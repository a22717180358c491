"""MVP: BlueSky 1.1.1 reference cases, analytic geometry, and the batched MVPPolicy."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import nfair_env
from baselines.direct import direct_guidance
from baselines.mvp import HEAD_ON_DCPA_M, MVPOptions, MVPPolicy, mvp_pair_dv, resolve
from nfair_env.conflicts import detect
from nfair_env.dynamics import limit_violations, step_dynamics, wrap_angle
from nfair_env.scenarios import make_scenario
from nfair_env.sim.state import ScenarioBatch, Traffic
from batch_traffic import advance, start_traffic

DATA = json.loads((Path(__file__).parent / "data" / "bluesky_mvp_cases.json").read_text())
CASES = DATA["cases"]
R, H, T = 9260.0, 304.8, 300.0


def _case_id(c):
    return f"{c['name']}-{c['setting']}"


def _run_case(c):
    i = c["inputs"]
    method = "horizontal" if c["setting"] == "default" else "3d"
    s = i["settings"]
    return resolve(i["pos_m"], i["vel_mps"], np.array(i["rpz_m"]), np.array(i["hpz_m"]), i["tlook_s"][0],
                   method=method, margin_h=s["resofach"], margin_v=s["resofacv"])


# ------------------------------------------------------------------------------ reference data
@pytest.mark.parametrize("case", CASES, ids=_case_id)
def test_bluesky_cases(case):
    """Pairs identical; dv and commanded velocity within 1e-3 of the case's largest |dv|."""
    o = case["outputs"]
    r = _run_case(case)
    assert r.conflict_pairs.tolist() == o["conflict_pairs_unique"]
    tol = 1e-3 * o["max_abs_dv_mps"]
    np.testing.assert_allclose(r.dv, np.array(o["dv_mps"]), rtol=0, atol=tol)
    np.testing.assert_allclose(r.vel, np.array(o["new_vel_mps"]), rtol=0, atol=tol)
    np.testing.assert_array_equal(r.in_conflict, np.array(o["in_conf"]))
    # commanded track and speed, as BlueSky reports them (track clockwise from north)
    conf = r.in_conflict
    gs = np.hypot(r.vel[:, 0], r.vel[:, 1])
    np.testing.assert_allclose(gs[conf], np.array(o["new_gs_mps"])[conf], rtol=0, atol=tol)
    np.testing.assert_allclose(r.vel[:, 2], np.array(o["new_vs_mps"]), rtol=0, atol=tol)


@pytest.mark.parametrize("case", [c for c in CASES if c["setting"] == "default"], ids=_case_id)
def test_bluesky_pair_vectors(case):
    """Each pair's MVP vector and vertical solve time, seen from i < j, as BlueSky's MVP.MVP."""
    r = _run_case(case)
    ref = {(p["i"], p["j"]): p for p in case["outputs"]["pairs"] if p["i"] < p["j"]}
    tol = 1e-3 * case["outputs"]["max_abs_dv_mps"]
    for k, (i, j) in enumerate(r.conflict_pairs.tolist()):  # bounded: M <= 7 pairs
        np.testing.assert_allclose(r.pair_dv[k], ref[(i, j)]["dv_pair_mps"], rtol=0, atol=tol)
        assert r.pair_t_solve_v[k] == pytest.approx(ref[(i, j)]["tsolv_s"], rel=1e-3)


def test_reference_cases_cover_the_special_cases():
    names = {c["name"] for c in CASES}
    assert {"a_head_on", "d_vertical_closure", "f_random_30_zones"} <= names
    f = next(c for c in CASES if c["name"] == "f_random_30_zones")
    assert len(set(f["inputs"]["rpz_m"])) == 2  # per-aircraft zones
    assert f["outputs"]["los_pairs_unique"]  # a pair already in LoS


# ------------------------------------------------------------------------------ analytic
def test_head_on_exception():
    """Exact head-on, same level: dv perpendicular to the line of sight, BlueSky's magnitude."""
    L, V, z = 40_000.0, 230.0, 9000.0
    pos = np.array([[-L, 0.0, z], [L, 0.0, z]])
    vel = np.array([[V, 0.0, 0.0], [-V, 0.0, 0.0]])
    r = resolve(pos, vel, R, H, T)
    assert r.conflict_pairs.tolist() == [[0, 1]]
    tcpa = L / V
    rm, hm = 1.05 * R, 1.05 * H
    dist = 2 * L
    err = math.cos(math.asin(rm / dist) - math.asin(HEAD_ON_DCPA_M / dist))
    mag = (rm / err - HEAD_ON_DCPA_M) / tcpa
    # ownship 0 sees d = (+2L, 0): CPA vector 10 m * (0, -1); it subtracts the pair vector
    np.testing.assert_allclose(r.dv[0, :2], [0.0, mag], rtol=1e-12)
    np.testing.assert_allclose(r.dv[1, :2], [0.0, -mag], rtol=1e-12)
    # level pair: both get the same vertical dv, -(H' / tLOS) / 2 (BlueSky's quirk)
    tlos = (dist - R) / (2 * V)
    np.testing.assert_allclose(r.dv[:, 2], [-0.5 * hm / tlos] * 2, rtol=1e-12)
    # horizontal method keeps the vertical speed; 3d applies it
    np.testing.assert_array_equal(r.vel[:, 2], [0.0, 0.0])
    r3 = resolve(pos, vel, R, H, T, method="3d")
    np.testing.assert_allclose(r3.vel[:, 2], r.dv[:, 2], rtol=1e-12)


def test_crossing_is_resolved_in_one_step():
    """90 deg crossing with the CPA inside the zone: v + dv has its CPA outside the zone."""
    V = 230.0
    pos = np.array([[-60_000.0, 0.0, 9000.0], [2000.0, -60_000.0, 9000.0]])
    vel = np.array([[V, 0.0, 0.0], [0.0, V, 0.0]])
    r = resolve(pos, vel, R, H, T)
    assert r.conflict_pairs.tolist() == [[0, 1]]
    np.testing.assert_allclose(r.dv[0, :2], -r.dv[1, :2], rtol=1e-12)  # horizontal: not halved, opposite
    # the resolution vector is along the CPA vector (pushes the CPA apart)
    det = r.detection
    d = pos[1] - pos[0]
    c = d[:2] + (vel[1, :2] - vel[0, :2]) * det.tcpa[0]
    pv = r.pair_dv[0, :2]
    assert abs(c[0] * pv[1] - c[1] * pv[0]) < 1e-9 * np.linalg.norm(c) * np.linalg.norm(r.pair_dv[0, :2])
    after = detect(pos, r.vel, R, H, T)
    assert after.n_conflicts == 0
    new_dcpa = np.hypot(*(d[:2] + (r.vel[1, :2] - r.vel[0, :2]) * det.tcpa[0]))
    assert new_dcpa > R


def test_no_conflict_gives_zero_dv():
    pos = np.array([[0.0, 0.0, 9000.0], [0.0, 50_000.0, 9000.0], [100_000.0, 0.0, 9000.0]])
    vel = np.array([[230.0, 0.0, 0.0], [230.0, 0.0, 0.0], [230.0, 0.0, 0.0]])
    for method in ("horizontal", "3d"):
        r = resolve(pos, vel, R, H, T, method=method)
        assert r.n_conflicts == 0
        assert not r.in_conflict.any()
        np.testing.assert_array_equal(r.dv, 0.0)
        np.testing.assert_array_equal(r.vel, vel)
        assert np.isinf(r.t_solve_v).all()


def test_vertical_closure_sign():
    """A climbing aircraft under a level one: the higher climb rate is reduced, shared half-half."""
    pos = np.array([[0.0, 0.0, 9000.0], [0.0, 5000.0, 9600.0]])
    vel = np.array([[230.0, 0.0, 10.0], [230.0, 0.0, 0.0]])
    r = resolve(pos, vel, R, H, T, method="3d")
    assert r.conflict_pairs.tolist() == [[0, 1]]
    # ownship 0: v_rel,z = -10 < 0, t_V = |dz / v_rel,z| = 60 s, i_V = H' -> dv_z = +H'/60
    hm = 1.05 * H
    assert r.pair_t_solve_v[0] == pytest.approx(60.0)
    assert r.pair_dv[0, 2] == pytest.approx(hm / 60.0)
    assert r.dv[0, 2] == pytest.approx(-0.5 * hm / 60.0)  # the climber climbs less
    assert r.dv[1, 2] == pytest.approx(+0.5 * hm / 60.0)  # the level one climbs
    assert r.t_solve_v.tolist() == pytest.approx([60.0, 60.0])


def test_pairs_summed_like_a_loop_over_ordered_pairs():
    """Random 40 aircraft, per-aircraft zones: the vectorised sum equals BlueSky's loop."""
    rng = np.random.default_rng(3)
    n = 40
    pos = np.column_stack([rng.uniform(-80e3, 80e3, (n, 2)), rng.uniform(8800, 9400, n)])
    hd = rng.uniform(-np.pi, np.pi, n)
    vel = np.column_stack([230 * np.cos(hd), 230 * np.sin(hd), rng.choice([0.0, 0.0, 8.0, -8.0], n)])
    sh = rng.choice([5556.0, 9260.0], n)
    r = resolve(pos, vel, sh, H, T)
    assert r.n_conflicts >= 3
    det = r.detection
    dv = np.zeros((n, 3))
    for k, (i, j) in enumerate(det.conflict_pairs.tolist()):  # bounded by M
        for own, intr in ((i, j), (j, i)):
            pv, _ = mvp_pair_dv((pos[intr] - pos[own])[None], (vel[intr] - vel[own])[None], det.tcpa[k:k + 1],
                                det.t_in[k:k + 1], 1.05 * max(sh[i], sh[j]), 1.05 * H, T)
            pv[0, 2] *= 0.5
            dv[own] -= pv[0]
    np.testing.assert_allclose(r.dv, dv, rtol=1e-9, atol=1e-9)


def test_large_n_uses_pruned_detection():
    rng = np.random.default_rng(0)
    n = 1000
    pos = np.column_stack([rng.uniform(-1e6, 1e6, (n, 2)), rng.uniform(8000, 12000, n)])
    hd = rng.uniform(-np.pi, np.pi, n)
    vel = np.column_stack([230 * np.cos(hd), 230 * np.sin(hd), np.zeros(n)])
    r = resolve(pos, vel, R, H, T)
    assert r.detection.n_candidates < n * (n - 1) // 20  # the k-d tree pruned
    assert r.dv.shape == (n, 3) and np.isfinite(r.dv).all()
    assert (np.any(r.dv != 0, axis=1) == r.in_conflict).all()


@pytest.mark.parametrize("kw, field", [({"method": "vertical"}, "method"), ({"margin_h": 0.0}, "margin_h"),
                                       ({"margin_v": -1.0}, "margin_v")])
def test_resolve_rejects_bad_arguments(kw, field):
    with pytest.raises(ValueError, match=field):
        resolve(np.zeros((2, 3)), np.zeros((2, 3)), R, H, T, **kw)


@pytest.mark.parametrize("kw, field", [({"method": "vertical"}, "method"), ({"margin_h": 0.5}, "margin_h"),
                                       ({"margin_v": 4.0}, "margin_v"), ({"lookahead": 0.0}, "lookahead"),
                                       ({"lookahead": math.inf}, "lookahead"),
                                       ({"sensing_range": -1.0}, "sensing_range")])
def test_options_validation(kw, field):
    with pytest.raises(ValueError, match=field):
        MVPOptions(**kw)


# ------------------------------------------------------------------------------ the policy
def _traffic(scenarios: list, sb: ScenarioBatch) -> Traffic:
    """A Traffic of B copies at their scenarios' starts (cruise speed, level)."""
    return start_traffic(sb)


_advance = advance


def _atc_scenarios(seeds, n=5):
    return [make_scenario("random_atc", np.random.default_rng(s), n_aircraft=n) for s in seeds]


@pytest.mark.parametrize("method", ["horizontal", "3d"])
def test_batched_equals_per_copy(method):
    """B copies in one call give each copy's controls alone (pairs only within a copy), over 60 steps."""
    scs = _atc_scenarios([1, 2, 3])
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs, sb)
    pol = MVPPolicy(MVPOptions(method=method))
    singles = [(MVPPolicy(MVPOptions(method=method)), ScenarioBatch.from_scenarios([s])) for s in scs]
    trs = [_traffic([s], sbi) for s, (_, sbi) in zip(scs, singles)]
    saw_resolution = False
    for _ in range(60):  # bounded
        c = pol.controls(tr, sb)
        for b, ((p1, sb1), t1) in enumerate(zip(singles, trs)):
            c1 = p1.controls(t1, sb1)
            np.testing.assert_allclose(c[b], c1[0], rtol=1e-9, atol=1e-9)
            _advance(t1, c1, sb.dt)
        saw_resolution |= pol.stats.resolution_aircraft_steps > 0
        _advance(tr, c, sb.dt)
    assert saw_resolution


def test_controls_within_limits_and_direct_without_traffic():
    scs = _atc_scenarios([5])
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs, sb)
    pol = MVPPolicy()
    for _ in range(40):  # bounded
        c = pol.controls(tr, sb)
        assert not limit_violations(c[0, :, 0], c[0, :, 1], c[0, :, 2], scs[0].limits).any()
        _advance(tr, c, sb.dt)
    # one aircraft alone (others inactive): exactly the direct guidance
    tr.active[:] = False
    tr.active[0, 0] = True
    c = pol.controls(tr, sb)
    r_al = max(scs[0].target_radius, 2 * scs[0].arrival_radius)
    u, w, om = direct_guidance(tr.pos[0], tr.heading[0], tr.goal[0], tr.goal_heading[0], r_al, scs[0].limits, sb.dt,
                               approach=pol.options.approach)
    np.testing.assert_allclose(c[0, 0], [u[0], w[0], om[0]])
    np.testing.assert_array_equal(c[0, 1:], 0.0)


def test_resumes_direct_navigation_after_cpa():
    """Head-on encounter: under resolution until past CPA, then the direct guidance again."""
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    tr = _traffic([sc], sb)
    pol = MVPPolicy()
    phases = []
    for _ in range(int(sc.max_steps)):  # bounded by the scenario
        c = pol.controls(tr, sb)
        reso = pol._mem.pairs.shape[0] > 0
        d = tr.pos[0, 1, :2] - tr.pos[0, 0, :2]
        vr = tr.vel[0, 1, :2] - tr.vel[0, 0, :2]
        phases.append((reso, float(d @ vr) > 0, float(np.hypot(*d))))
        _advance(tr, c, sb.dt)
        if phases[-1][0] is False and len(phases) > 1 and phases[-2][0]:
            break
    reso = [p[0] for p in phases]
    assert any(reso), "the head-on pair was never resolved"
    first_off = reso.index(False, reso.index(True))
    assert phases[first_off][1] and phases[first_off][2] >= sc.sep_h[0]  # past CPA, out of the zone
    assert all(p[2] >= sc.sep_h[0] for p in phases)  # never in LoS
    # from now on, the direct guidance
    c = pol.controls(tr, sb)
    r_al = max(sc.target_radius, 2 * sc.arrival_radius)
    u, w, om = direct_guidance(tr.pos[0], tr.heading[0], tr.goal[0], tr.goal_heading[0], r_al, sc.limits, sb.dt,
                               approach=pol.options.approach)
    np.testing.assert_allclose(c[0], np.stack([u, w, om], -1))


def test_age_zero_clears_memory():
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    tr = _traffic([sc], sb)
    pol = MVPPolicy()
    for _ in range(200):  # bounded
        pol.controls(tr, sb)
        if pol._mem.pairs.shape[0]:
            break
        _advance(tr, pol.controls(tr, sb), sb.dt)
    assert pol._mem.pairs.shape[0] == 1
    tr.age[0, 1] = 0  # slot 1 respawned
    tr.active[0, 1] = False  # and not sensed this call
    pol.controls(tr, sb)
    assert pol._mem.pairs.shape[0] == 0


def test_sensing_range_limits_what_is_resolved():
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    tr = _traffic([sc], sb)
    d0 = float(np.linalg.norm(tr.pos[0, 1] - tr.pos[0, 0]))
    blind = MVPPolicy(MVPOptions(sensing_range=0.5 * d0, lookahead=2000.0))
    sees = MVPPolicy(MVPOptions(sensing_range=math.inf, lookahead=2000.0))
    blind.controls(tr, sb)
    sees.controls(tr, sb)
    assert blind.stats.conflict_pair_steps == 0
    assert sees.stats.conflict_pair_steps == 1


@pytest.mark.parametrize("spec", ["mvp", "mvp-3d"])
def test_evaluate_encounters_and_atc5(spec):
    from training.evaluate import evaluate_suite, make_policy

    pol = make_policy(spec)
    assert isinstance(pol, MVPPolicy) and pol.name == spec
    for suite, n in (("encounters-atc", None), ("atc5", 3)):
        res = evaluate_suite(spec, suite, progress=False, max_episodes=n)
        s = res["summary"]
        assert s["collisions"]["mean"] == 0
        assert s["arrival_rate"]["mean"] == 1.0
        assert s["mean_path_efficiency"]["mean"] > 0.98
        if suite == "encounters-atc":
            assert s["los_count"]["mean"] == 0
        else:
            # atc5 seed 10002: two level aircraft 1000 ft apart minus rounding (FL290 / FL300 in
            # metres) cross horizontally; MVP rightly leaves them alone (docs/mvp.md), and the
            # simulator's strict s < 1 counts a "LoS" of 2e-15 (8e-11 for mvp-3d)
            assert s["worst_intrusion"]["mean"] < 1e-9


def test_single_env_act():
    env = nfair_env.parallel_env(scenario="random_atc", n_aircraft=5)
    pol = MVPPolicy()
    env.reset(seed=7)
    pol.reset(env)
    for _ in range(5):  # bounded
        acts = pol.act(env)
        assert set(acts) == set(env.agents)
        assert all(a.shape == (3,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1) for a in acts.values())
        env.step(acts)


# ------------------------------------------------------------------------------ approach guidance
def _fly_to_goal(start_xy, heading_deg, approach, steps=1500):
    """One ATC aircraft flown by direct_guidance towards a goal at the origin with goal heading
    33 deg; returns the step it arrives (2.5 NM, heading within 15 deg) or None, and the path."""
    sc = make_scenario("random_atc", np.random.default_rng(0), n_aircraft=5)
    lim = _lim(sc, 1)
    gh = np.radians(33.0)
    pos = np.array([[start_xy[0], start_xy[1], 9000.0]])
    hd = np.array([np.radians(heading_deg)])
    goal = np.array([[0.0, 0.0, 9000.0]])
    r_al = max(sc.target_radius, 2 * sc.arrival_radius)
    length = 0.0
    for t in range(steps):  # bounded
        u, w, om = direct_guidance(pos, hd, goal, np.array([gh]), r_al, lim, 1.0, approach=approach)
        new, hd = step_dynamics(pos, hd, u, w, om, 1.0)
        length += float(np.linalg.norm(new - pos))
        pos = new
        if np.linalg.norm(pos - goal) <= sc.arrival_radius and abs(wrap_angle(hd[0] - gh)) <= sc.arrival_heading_tol:
            return t, length
    return None, length


def test_line_approach_arrives_where_direct_circles():
    """Released 5.3 NM before the goal, 3.1 NM off the approach line (atc5-val seed 20018's case)."""
    nm = 1852.0
    gh = np.radians(33.0)
    t_hat, n_hat = np.array([np.cos(gh), np.sin(gh)]), np.array([-np.sin(gh), np.cos(gh)])
    start = -5.3 * nm * t_hat - 3.1 * nm * n_hat
    t_direct, _ = _fly_to_goal(start, 30.0, "direct")
    t_line, length = _fly_to_goal(start, 30.0, "line")
    assert t_direct is None  # circles the goal
    assert t_line is not None and length < 40 * nm


def test_line_approach_equals_direct_on_the_line_and_far_away():
    sc = make_scenario("random_atc", np.random.default_rng(0), n_aircraft=5)
    gh = np.full(3, np.radians(33.0))
    t_hat = np.array([np.cos(gh[0]), np.sin(gh[0]), 0.0])
    pos = np.stack([-30e3 * t_hat, -60e3 * t_hat + [0.0, 20e3, 0.0], -200e3 * t_hat + [50e3, 0.0, 0.0]])
    hd = np.array([gh[0], 0.3, -1.0])
    r_al = max(sc.target_radius, 2 * sc.arrival_radius)
    a = direct_guidance(pos, hd, np.zeros((3, 3)), gh, r_al, _lim(sc, 3), 1.0)
    b = direct_guidance(pos, hd, np.zeros((3, 3)), gh, r_al, _lim(sc, 3), 1.0, approach="line")
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="approach"):
        direct_guidance(pos, hd, np.zeros((3, 3)), gh, r_al, _lim(sc, 3), 1.0, approach="dubins")


def _lim(sc, n):
    from nfair_env.scenarios.base import AircraftLimits

    return AircraftLimits.broadcast(n, **{k: getattr(sc.limits, k)[0] for k in
                                          ("u_min", "u_max", "u_desired", "omega_max", "climb_limit",
                                           "descent_limit", "radius")})


def test_compare_with_bluesky_script(capsys):
    """The per-seed comparison reads the committed atc5 results and prints the paired table."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("compare_bluesky_mvp", root / "benchmarks" / "compare_bluesky_mvp.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ours = {1: {"x": 1.0}, 2: {"x": 0.5}, 3: {"x": 0.2}, 4: {"x": None}}
    theirs = {1: {"x": 0.5}, 2: {"x": 0.5}, 3: {"x": 0.4}, 4: {"x": 1.0}}
    r = mod.paired(ours, theirs, "x", True, 0.0)
    assert (r["n"], r["win"], r["tie"], r["loss"]) == (3, 1, 1, 1)
    assert r["mean_diff"] == pytest.approx((0.5 + 0.0 - 0.2) / 3)
    assert mod.main(["--results", str(root / "models" / "scoreboard" / "atc5" / "mvp" / "results.json")]) == 0
    out = capsys.readouterr().out
    assert "| LoS events |" in out and "| arrival |" in out


def test_dv_scale_scales_each_aircrafts_resolution():
    """dv_scale f_i: aircraft i's commanded velocity is v_i + f_i dv_i (1 = BlueSky's MVP, bit for bit)."""
    scs = _atc_scenarios(range(6))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs, sb)
    ref = MVPPolicy()
    for _ in range(400):  # bounded: advance until some copy first has a conflict pair
        c = ref.controls(tr, sb)
        if ref.stats.conflict_pair_steps:
            break
        _advance(tr, c, sb.dt)
    assert ref.stats.conflict_pair_steps, "no conflict in 400 s"
    rng = np.random.default_rng(1)
    f = rng.choice([0.0, 0.5, 1.0, 1.5], size=tr.active.shape)
    ones = MVPPolicy().controls(tr, sb, dv_scale=np.ones(tr.active.shape))
    np.testing.assert_array_equal(ones, MVPPolicy().controls(tr, sb))
    a, b1 = MVPPolicy(), MVPPolicy()
    a.controls(tr, sb, dv_scale=f)
    b1.controls(tr, sb)
    v = tr.vel.reshape(-1, 3)[:, :2]
    new1 = b1._mem.gs[:, None] * np.stack([np.cos(b1._mem.trk), np.sin(b1._mem.trk)], -1)
    newf = a._mem.gs[:, None] * np.stack([np.cos(a._mem.trk), np.sin(a._mem.trk)], -1)
    upd = b1._mem.gs > 0  # the aircraft of copies with a conflict got a command (v + dv) this step
    assert upd.any() and (np.abs(new1 - v)[upd].sum(1) > 1e-6).any()
    np.testing.assert_allclose((newf - v)[upd], f.reshape(-1, 1)[upd] * (new1 - v)[upd], atol=1e-6)
    with pytest.raises(ValueError, match="dv_scale"):
        MVPPolicy().controls(tr, sb, dv_scale=-f)


# ------------------------------------------------------------------------------ policy-layer fixes (docs/mvp.md)
FT_M = 0.3048


def _pair_traffic(z, heading, dist_nm=30.0, u=230.0, goal_nm=60.0):
    """Two level aircraft converging head-on-ish (12 deg off), at altitudes ``z`` (m)."""
    from nfair_env.units import NM

    n = len(z)
    pos = np.zeros((1, n, 3))
    pos[0, :, 2] = z
    pos[0, 1, 0] = dist_nm * NM
    pos[0, 1, 1] = 0.3 * NM
    hd = np.array(heading, dtype=float)
    goal = pos.copy()
    goal[0, :, 0] += goal_nm * NM * np.cos(hd)
    goal[0, :, 1] += goal_nm * NM * np.sin(hd)
    return pos, hd, goal


def _fly_pair(pol, z, heading, steps, u=230.0):
    """Fly two aircraft (SI, 1 s steps) under ``pol``; returns (positions (steps, 2, 3), goals, reso steps)."""
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    pos, hd, goal = _pair_traffic(z, heading)
    sb.start_pos[...] = pos
    sb.goal_pos[...] = goal
    sb.goal_pos[..., 2] = pos[..., 2]
    sb.start_heading[...] = hd
    sb.goal_heading[...] = hd
    tr = _traffic([sc], sb)
    track, reso = [], 0
    for _ in range(steps):  # bounded
        c = pol.controls(tr, sb)
        reso += pol.stats.resolution_aircraft_steps > 0 and pol._mem.pairs.shape[0] > 0
        _advance(tr, c, sb.dt)
        track.append(tr.pos[0].copy())
    return np.array(track), sb.goal_pos[0], reso


def test_level_pair_one_minimum_apart_is_no_conflict():
    """FL290 / FL300 in metres are 1 ulp inside 1000 ft: no conflict, no manoeuvre, straight flight.

    With BlueSky's quirk (``bluesky_compat``) the pair is resolved horizontally and held in
    resolution until CPA, flying off its line.
    """
    z = np.array([29000 * FT_M, 30000 * FT_M])
    assert z[1] - z[0] < 1000 * FT_M  # the rounding that made the false conflict
    heading = [math.radians(6.0), math.pi + math.radians(6.0)]
    fixed = MVPPolicy()
    tr_f, goal, reso_f = _fly_pair(fixed, z, heading, 300)
    assert fixed.stats.conflict_pair_steps == 0 and reso_f == 0
    # straight lines: every point on the start-goal line
    start = tr_f[0]
    for a in range(2):
        d = goal[a, :2] - start[a, :2]
        e = d / np.linalg.norm(d)
        rel = tr_f[:, a, :2] - start[a, :2]
        off = np.abs(e[0] * rel[:, 1] - e[1] * rel[:, 0])
        assert off.max() < 1.0  # metres
    old = MVPPolicy(MVPOptions(bluesky_compat=True))
    _, _, reso_o = _fly_pair(old, z, heading, 300)
    assert old.stats.conflict_pair_steps > 0 and reso_o > 30
    # a pair truly inside the zone (900 ft) is still a conflict, resolved either way
    inside = MVPPolicy()
    _fly_pair(inside, np.array([29000 * FT_M, 29900 * FT_M]), heading, 60)
    assert inside.stats.conflict_pair_steps > 0


def test_on_vertical_boundary_rule():
    from baselines.mvp import on_vertical_boundary

    H = 1000 * FT_M
    dz = np.array([H, -H, 30000 * FT_M - 29000 * FT_M, 0.999 * H, H, H * 1.5])
    dvs = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(on_vertical_boundary(dz, dvs, H, 300.0), [True, True, True, False, False, True])
    # tol = 0: exact detection's own boundary (|dz| >= H)
    np.testing.assert_array_equal(on_vertical_boundary(dz, dvs, H, 300.0, tol=0.0),
                                  [True, True, False, False, False, True])


def test_route_factor_bounded_on_random_atc():
    """The failing episode (random_atc, N = 20, density 40, seed 6): aircraft 7 flew 2.2x its
    route under BlueSky's boundary conflicts; with the fix every aircraft stays below 1.1x."""
    from training.evaluate import run_batch

    opts = {"n_aircraft": 20, "density": 40.0}
    (ep,), _ = run_batch(MVPPolicy(), "random_atc", [6], opts)
    eff = np.array(ep["metrics"]["path_efficiency"], dtype=float)
    assert np.all(1.0 / eff < 1.1), 1.0 / eff.min()
    assert ep["metrics"]["arrival_rate"] == 1.0
    assert ep["metrics"]["worst_intrusion"] < 1e-9
    (old,), _ = run_batch(MVPPolicy(MVPOptions(bluesky_compat=True)), "random_atc", [6], opts)
    assert 1.0 / min(old["metrics"]["path_efficiency"]) > 1.7


def test_level_pair_splits_vertically_3d():
    """#661: a level pair in conflict: the upper aircraft climbs, the lower descends (3D).

    BlueSky (compat) gives both the same vertical change, i_V / t_V / 2 each.
    """
    z = np.array([29000 * FT_M, 29500 * FT_M])  # 500 ft apart: a true conflict
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    pos, hd, goal = _pair_traffic(z, [0.0, math.pi], dist_nm=20.0)
    tr = _traffic([sc], sb)
    tr.pos[...], tr.heading[...], tr.goal[...] = pos, hd, goal
    tr.u[...] = 230.0
    res = resolve(tr.pos[0], tr.vel[0], R, H, T, method="3d")
    assert res.n_conflicts == 1
    same = res.dv[:, 2]
    assert same[0] == same[1] != 0.0  # BlueSky's resolve: both the same way
    for compat, want in ((False, [-1.0, 1.0]), (True, [np.sign(same[0])] * 2)):
        pol = MVPPolicy(MVPOptions(method="3d", bluesky_compat=compat))
        c = pol.controls(tr, sb)
        np.testing.assert_array_equal(np.sign(c[0, :, 1]), want)
        if not compat:  # the same magnitude as BlueSky's, split
            np.testing.assert_allclose(np.abs(pol._mem.vs), abs(same[0]))
    # equal altitudes: the higher slot index climbs
    tr.pos[0, :, 2] = z[0]
    c = MVPPolicy(MVPOptions(method="3d")).controls(tr, sb)
    np.testing.assert_array_equal(np.sign(c[0, :, 1]), [-1.0, 1.0])


def test_split_level_pairs_rule():
    from baselines.mvp import split_level_pairs

    v = np.array([2.0, -2.0, 2.0, 2.0])
    dz = np.array([100.0, 100.0, -100.0, 0.0])
    np.testing.assert_array_equal(split_level_pairs(v, dz, np.array([0, 0, 0, 0]), np.array([1, 1, 1, 1])),
                                  [2.0, 2.0, -2.0, 2.0])
    # seen from the other aircraft (ordered pairs): the opposite half
    np.testing.assert_array_equal(split_level_pairs(v, -dz, np.array([1, 1, 1, 1]), np.array([0, 0, 0, 0])),
                                  [-2.0, -2.0, 2.0, -2.0])


def test_asas_altitude_no_conflict_keeps_selected_altitude():
    """#660: an aircraft without a conflict pair (t_V = inf) climbing at the autopilot's rate.

    Default: its target is the selected altitude. BlueSky: z + 1e9 vs (climbs on past it).
    """
    from baselines.mvp import asas_altitude

    z, vs, sel = np.array([9000.0]), np.array([10.0]), np.array([9600.0])
    inf, zero = np.array([np.inf]), np.array([0.0])
    np.testing.assert_allclose(asas_altitude(z, vs, inf, zero, sel, vs, 300.0), sel)
    np.testing.assert_allclose(asas_altitude(z, vs, inf, zero, sel, vs, 300.0, bluesky_compat=True), 9000.0 + 1e10)
    # a level aircraft without conflict holds (both)
    for compat in (False, True):
        np.testing.assert_allclose(asas_altitude(z, zero, inf, zero, z, zero, 300.0, compat), z)
    # with a vertical solution: z + vs t_V (both); a pair in LoS (t_V < 0): |t_V| by default
    tv, dvz = np.array([40.0]), np.array([2.0])
    for compat in (False, True):
        np.testing.assert_allclose(asas_altitude(z, vs, tv, dvz, sel, vs, 300.0, compat), 9400.0)
    np.testing.assert_allclose(asas_altitude(z, vs, -tv, dvz, sel, vs, 300.0), 9400.0)
    np.testing.assert_allclose(asas_altitude(z, vs, -tv, dvz, sel, vs, 300.0, bluesky_compat=True), 8600.0)


def test_bluesky_compat_options_and_registry():
    from baselines.registry import make_reference_policy

    for name, method, compat in (("mvp", "horizontal", False), ("mvp-3d", "3d", False),
                                 ("mvp-bluesky", "horizontal", True), ("mvp-3d-bluesky", "3d", True)):
        pol = make_reference_policy(name)
        assert pol.name == name and pol.options.method == method and pol.options.bluesky_compat is compat
    for kw, field in (({"bluesky_compat": 1}, "bluesky_compat"), ({"boundary_tol": -1e-9}, "boundary_tol"),
                      ({"boundary_tol": 0.1}, "boundary_tol")):
        with pytest.raises(ValueError, match=field):
            MVPOptions(**kw)


def test_replaced_slot_starts_with_clean_memory():
    """A slot whose aircraft is replaced mid-episode (simulator respawn sets age = 0) starts with
    clean controller memory: MVP remembers no pair of the old flight and gives the new one the
    controls a fresh policy gives it; NF's Phi history there is the fresh one too."""
    from baselines.nf import NFPolicy
    from nfair_env.config import EnvConfig
    from nfair_env.dynamics import controls_to_actions
    from nfair_env.sim import Simulator

    sim = Simulator("head_on_atc", 1, EnvConfig(), autoreset_mode="disabled")
    sim.reset(seed=[0])
    pol, nf = MVPPolicy(), NFPolicy()
    n = sim.n_aircraft
    for _ in range(400):  # bounded: until MVP remembers the head-on pair
        c = pol.controls(sim.traffic, sim.scenarios)
        nf.controls(sim.traffic, sim.scenarios)
        if pol._mem.pairs.shape[0]:
            break
        sim.step(controls_to_actions(c[..., 0], c[..., 1], c[..., 2], sim.scenarios.limits))
    assert pol._mem.pairs.shape[0] == 1 and np.isfinite(nf._prev_phi[0]).all()
    old_phi = nf._prev_phi[0, 1]
    sim.traffic.active[0, 1] = False  # the flight in slot 1 leaves ...
    mask = np.zeros((1, n), bool)
    mask[0, 1] = True
    assert sim.respawn(mask)[0, 1]  # ... and a new one takes the slot
    assert sim.traffic.age[0, 1] == 0 and sim.traffic.active[0, 1]
    c = pol.controls(sim.traffic, sim.scenarios)
    fresh = MVPPolicy()
    c_fresh = fresh.controls(sim.traffic, sim.scenarios)

    def with_slot(keys):
        return sorted(int(k) for k in keys if k // n == 1 or k % n == 1)

    assert with_slot(pol._mem.pairs) == with_slot(fresh._mem.pairs)
    np.testing.assert_allclose(c[0, 1], c_fresh[0, 1])
    nf.controls(sim.traffic, sim.scenarios)
    nf_fresh = NFPolicy()
    nf_fresh.controls(sim.traffic, sim.scenarios)
    assert nf._prev_phi[0, 1] == nf_fresh._prev_phi[0, 1] != old_phi


def test_batched_controls_equal_each_copy_alone_bit_for_bit():
    """Few slots per copy: the pairs within each copy are tested directly, so copy b of a
    batch gets exactly the controls it gets alone (no offsets, no rounding difference)."""
    from nfair_env.sim import Simulator

    sim = Simulator("ownship_encounters", 4, None, {"n_intruders": 4})
    sim.reset(seed=0)
    pol = MVPPolicy()
    alone = [MVPPolicy() for _ in range(4)]
    singles = [Simulator("ownship_encounters", 1, None, {"n_intruders": 4}) for _ in range(4)]
    for b, s in enumerate(singles):
        s.reset(seed=b)
    from nfair_env.dynamics import controls_to_actions

    for _ in range(60):
        c = pol.controls(sim.traffic, sim.scenarios)
        for b, s in enumerate(singles):
            np.testing.assert_array_equal(c[b], alone[b].controls(s.traffic, s.scenarios)[0])
            s.step(controls_to_actions(c[b:b + 1, :, 0], c[b:b + 1, :, 1], c[b:b + 1, :, 2], s.scenarios.limits))
        sim.step(controls_to_actions(c[..., 0], c[..., 1], c[..., 2], sim.scenarios.limits))
    assert pol.stats.conflict_pair_steps > 0
