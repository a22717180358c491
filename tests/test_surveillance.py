"""The broadcast picture (nfair_env.surveillance): presets, semantics, readers, scoring on the truth.

Statistical tests use large samples and tolerances of a few standard errors of the sample
size (a false alarm needs a > 5-sigma draw; the streams are seeded, so each test is
deterministic anyway). Every loop is bounded.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from nfair_env.config import EnvConfig
from nfair_env.dynamics import controls_to_actions
from nfair_env.observations import OWN_DIM
from nfair_env.sim import Picture, Simulator
from nfair_env.surveillance import PRESETS, RAYLEIGH_95, BroadcastPicture, SurveillanceConfig, make_surveillance
from nfair_env.validation import InputError

from surveillance_reference import CASES, digest

DATA = Path(__file__).parent / "data"
ATC5 = {"n_aircraft": 5}


def _sim(surv="perfect", b=2, scenario="random_atc", options=ATC5, seed=10000, **cfg) -> Simulator:
    sim = Simulator(scenario, b, EnvConfig(surveillance=surv, **cfg), options, autoreset_mode="disabled")
    sim.reset(seed=seed)
    return sim


def _force_picture(sim: Simulator, cfg: SurveillanceConfig) -> None:
    """Run the broadcast model with ``cfg`` even where the simulator would skip it (perfect)."""
    sim.picture = BroadcastPicture(cfg, sim.num_envs, sim.n_aircraft, sim.scenarios.dt)
    sim.traffic.picture = Picture(sim.picture.seen_pos, sim.picture.seen_vel)
    for b in range(sim.num_envs):
        sim.picture.seed_copy(b, b)
    sim.picture.start(np.arange(sim.num_envs), sim.traffic.pos, sim.traffic.vel, sim.traffic.time)


def _fly(sim: Simulator, policy, n_steps: int, record=None):
    for _ in range(n_steps):  # bounded
        tr, sb = sim.traffic, sim.scenarios
        c = policy.controls(tr, sb)
        a = controls_to_actions(c[..., 0], c[..., 1], c[..., 2], sb.limits)
        a[~tr.active] = 0.0
        out = sim.step(a)
        if record is not None:
            record.append((tr.pos.copy(), out.obs.copy()))
        if out.episode_over.all():
            break


def _turning_actions(sim: Simulator, k: int) -> np.ndarray:
    """Deterministic actions that turn and climb (so dead reckoning is not exact)."""
    b, n = sim.num_envs, sim.n_aircraft
    a = np.zeros((b, n, 3))
    a[..., 2] = np.sin(0.3 * k + np.arange(n))[None]
    a[..., 1] = 0.5 * np.cos(0.2 * k + np.arange(n))[None]
    return a


# ----------------------------------------------------------------------------- config


def test_presets_and_sigma_conversion():
    assert PRESETS["perfect"].is_perfect and EnvConfig().surveillance is PRESETS["perfect"]
    adsb = PRESETS["adsb"]
    assert RAYLEIGH_95 == pytest.approx(2.4477, abs=1e-4)
    # 95 % of a circular Gaussian's radii lie within the NACp 8 bound, 92.6 m
    assert 1 - math.exp(-(92.6 / adsb.sigma_h) ** 2 / 2) == pytest.approx(0.95)
    assert adsb.sigma_vel * RAYLEIGH_95 == pytest.approx(10.0)
    assert (adsb.update_interval, adsb.latency, adsb.dropout) == (0.5, 1, 0.05)
    deg = PRESETS["degraded"]
    for f in ("sigma_h", "sigma_v", "sigma_vel", "update_interval", "latency", "dropout"):
        assert getattr(deg, f) > getattr(adsb, f), f
    assert EnvConfig(surveillance="adsb").surveillance is adsb
    assert EnvConfig(surveillance=adsb).surveillance is adsb
    c = EnvConfig(surveillance={"preset": "perfect", "latency": 2}).surveillance
    assert (c.latency, c.sigma_h, c.name) == (2, 0.0, "custom")
    assert EnvConfig(surveillance={"sigma_h": 50.0}).surveillance.sigma_h == 50.0


@pytest.mark.parametrize("kwargs, field, words", [
    ({"sigma_h": -1.0}, "surveillance.sigma_h", ">= 0"),
    ({"sigma_v": float("nan")}, "surveillance.sigma_v", "finite"),
    ({"sigma_vel": "3"}, "surveillance.sigma_vel", "finite number"),
    ({"update_interval": -0.5}, "surveillance.update_interval", ">= 0"),
    ({"latency": 1.5}, "surveillance.latency", "integer"),
    ({"latency": -1}, "surveillance.latency", ">= 0"),
    ({"dropout": 1.0}, "surveillance.dropout", "< 1"),
    ({"dropout": -0.1}, "surveillance.dropout", ">= 0"),
])
def test_bad_values_name_field_and_range(kwargs, field, words):
    with pytest.raises(ValueError, match=words) as e:
        SurveillanceConfig(**kwargs)
    assert isinstance(e.value, InputError) and e.value.field == field and field in str(e.value)
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        EnvConfig(surveillance=kwargs)


def test_bad_surveillance_argument():
    with pytest.raises(ValueError, match=r"surveillance must be a preset name \(adsb, degraded, perfect\)"):
        EnvConfig(surveillance="ads-b")
    with pytest.raises(ValueError, match="unknown field.*'sigma'"):
        EnvConfig(surveillance={"sigma": 3.0})
    with pytest.raises(ValueError, match="surveillance must be"):
        EnvConfig(surveillance=3)
    with pytest.raises(ValueError, match=r"surveillance\.preset must be"):
        EnvConfig(surveillance={"preset": "nope"})
    # SI presets on a normalised scenario
    with pytest.raises(ValueError, match="preset 'adsb' is in metres and seconds"):
        Simulator("paper5", 1, EnvConfig(surveillance="adsb"))
    Simulator("paper5", 1, EnvConfig(surveillance={"sigma_h": 0.01}))  # a custom config: scenario units


# ----------------------------------------------------------------------------- perfect = today


def test_perfect_costs_nothing():
    sim = _sim("perfect")
    assert sim.picture is None and sim.traffic.picture is None
    assert sim.traffic.seen_pos is sim.traffic.pos


@pytest.mark.parametrize("case", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_perfect_is_bit_identical_to_before(case):
    """Digests of NF/MVP trajectories, observations, rewards and metrics recorded with the code
    before the broadcast model (tests/surveillance_reference.py at commit 63ea735)."""
    ref = json.loads((DATA / "surveillance_perfect_reference.json").read_text())
    p, s, o, seeds, n = case
    key = f"{p}|{s}|{json.dumps(o, sort_keys=True)}|{list(seeds)}|{n}"
    assert digest(p, s, o, seeds, n) == ref[key]
    assert digest(p, s, o, seeds, n, {"surveillance": "perfect"}) == ref[key]


@pytest.mark.parametrize("spec", ["nf", "nf-aircraft-atc"])
def test_model_path_with_perfect_values_is_the_truth(spec):
    """The broadcast machinery itself, run with zero errors, every substep, no latency and no
    dropout, reproduces the truth bit for bit (observations and NF trajectories)."""
    from training.evaluate import make_policy

    ref, test = _sim("perfect", 3), _sim("perfect", 3)
    _force_picture(test, PRESETS["perfect"])
    ra, rb = [], []
    _fly(ref, make_policy(spec), 60, ra)
    _fly(test, make_policy(spec), 60, rb)
    assert len(ra) == len(rb)
    for (pa, oa), (pb, ob) in zip(ra, rb):
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(test.picture.seen_pos, test.traffic.pos)


def test_mvp_ordered_pairs_with_a_true_picture_match_the_unordered_path():
    """MVP's picture path (each ownship sees its intruders' reports) with a picture equal to
    the truth gives the controls of the unordered path (up to the order of float sums)."""
    from baselines.mvp import MVPPolicy

    sim = _sim("perfect", 4, options={"n_aircraft": 10, "density": 15.0})
    pol_a, pol_b = MVPPolicy(), MVPPolicy()
    n_conf = 0
    for _ in range(150):  # bounded
        tr, sb = sim.traffic, sim.scenarios
        ca = pol_a.controls(tr, sb)
        seen = tr.with_picture(Picture(tr.pos.copy(), tr.vel.copy()))
        cb = pol_b.controls(seen, sb)
        np.testing.assert_allclose(ca, cb, rtol=1e-9, atol=1e-9)
        a = controls_to_actions(ca[..., 0], ca[..., 1], ca[..., 2], sb.limits)
        a[~tr.active] = 0.0
        sim.step(a)
    n_conf = pol_a.stats.conflict_pair_steps
    assert n_conf > 0  # conflicts were resolved on the way
    assert pol_b.stats.conflict_pair_steps == 2 * n_conf  # ordered: each pair once per ownship


# ----------------------------------------------------------------------------- statistics


def _static_picture(cfg: SurveillanceConfig, b=400, n=50, dt=1.0):
    rng = np.random.default_rng(0)
    pos = rng.uniform(-1e5, 1e5, (b, n, 3))
    heading = rng.uniform(-np.pi, np.pi, (b, n))
    u = rng.uniform(100, 250, (b, n))
    w = rng.uniform(-5, 5, (b, n))
    vel = np.stack([u * np.cos(heading), u * np.sin(heading), w], axis=-1)
    pic = BroadcastPicture(cfg, b, n, dt)
    for k in range(b):
        pic.seed_copy(k, 1000 + k)
    time = np.zeros(b)
    pic.start(np.arange(b), pos, vel, time)
    return pic, pos, heading, u, w, vel, time


def test_error_statistics_match_sigmas():
    cfg = SurveillanceConfig(sigma_h=40.0, sigma_v=12.0, sigma_vel=4.0)
    pic, pos, heading, u, w, vel, time = _static_picture(cfg)
    fly = np.ones(pos.shape[:2], bool)
    ep, ev = [], []
    for k in range(4):  # 4 reports per slot: 80,000 per component
        time = time + 1.0
        pic.substep(pos, heading, u, w, time, fly)
        ep.append(pic.rep_pos - pos)
        ev.append(pic.rep_vel - vel)
    ep = np.concatenate(ep).reshape(-1, 3)
    ev = np.concatenate(ev).reshape(-1, 3)
    m = ep.shape[0]
    se_rel = 1 / math.sqrt(2 * m)  # relative standard error of a sample sigma
    for e, sig in ((ep, [40.0, 40.0, 12.0]), (ev, [4.0] * 3)):
        np.testing.assert_allclose(e.std(axis=0), sig, rtol=6 * se_rel)
        assert np.all(np.abs(e.mean(axis=0)) < 6 * np.asarray(sig) / math.sqrt(m))
    corr = np.corrcoef(np.concatenate([ep, ev], axis=1).T)
    off = corr[~np.eye(6, dtype=bool)]
    assert np.max(np.abs(off)) < 6 / math.sqrt(m)  # components independent
    # successive reports of one slot independent (white errors): lag-1 correlation ~ 0
    e4 = np.concatenate([ep, ev], axis=1).reshape(4, -1, 6)
    lag = np.mean([np.corrcoef(e4[k, :, c], e4[k + 1, :, c])[0, 1] for k in range(3) for c in range(6)])
    assert abs(lag) < 6 / math.sqrt(m)
    # Gaussian shape: the fraction within 1 and 2 sigma, per component
    zz = np.concatenate([ep / [40.0, 40.0, 12.0], ev / 4.0], axis=1).ravel()
    for k, q in ((1, 0.682689), (2, 0.954500)):
        assert abs(np.mean(np.abs(zz) < k) - q) < 6 * math.sqrt(q * (1 - q) / zz.size)
    # the horizontal 95 % radius of the adsb preset is the NACp 8 bound (Rayleigh)
    adsb = PRESETS["adsb"]
    pic, pos, heading, u, w, vel, time = _static_picture(adsb, b=400, n=50)
    r = np.hypot(*(pic.rep_pos - pos)[..., :2].reshape(-1, 2).T)  # the acquisition reports
    frac = np.mean(r < 92.6)
    assert abs(frac - 0.95) < 6 * math.sqrt(0.95 * 0.05 / r.size)


def test_dropout_rate_matches():
    p = 0.3
    cfg = SurveillanceConfig(dropout=p)
    pic, pos, heading, u, w, vel, time = _static_picture(cfg, b=200, n=50)
    fly = np.ones(pos.shape[:2], bool)
    got = 0
    steps = 20
    for k in range(steps):  # bounded
        time = time + 1.0
        pic.substep(pos, heading, u, w, time, fly)
        got += np.count_nonzero(pic.rep_time == time[:, None])
    m = steps * pos.shape[0] * pos.shape[1]
    assert abs(got / m - (1 - p)) < 6 * math.sqrt(p * (1 - p) / m)


# ----------------------------------------------------------------------------- timing


@pytest.mark.parametrize("latency, substeps", [(0, 1), (3, 1), (2, 3)])
def test_latency_delays_the_picture_by_whole_substeps(latency, substeps):
    cfg = {"latency": latency, "update_interval": 0.5}  # a report every substep (0.5 s < dt)
    sim = _sim(cfg, b=1, substeps=substeps, record_history=True)
    for k in range(12):  # bounded
        sim.step(_turning_actions(sim, k))
    h = sim.history(0)
    t_now = float(sim.traffic.time[0])
    dt = sim.scenarios.dt
    lag_t = latency * dt
    rep_t = sim.picture.rep_time[0]
    np.testing.assert_allclose(rep_t, t_now - lag_t)
    row = int(np.flatnonzero(np.isclose(h["t"], t_now - lag_t))[0])
    np.testing.assert_array_equal(sim.picture.rep_pos[0], h["pos"][row])
    vel = np.stack([h["u"][row] * np.cos(h["heading"][row]), h["u"][row] * np.sin(h["heading"][row]),
                    h["w"][row]], axis=-1)
    np.testing.assert_allclose(sim.picture.rep_vel[0], vel, rtol=0, atol=1e-12)
    # dead reckoning of the delayed report
    np.testing.assert_allclose(sim.traffic.seen_pos[0], h["pos"][row] + vel * lag_t, rtol=0, atol=1e-6)
    if latency:
        assert np.max(np.abs(sim.traffic.seen_pos[0] - sim.traffic.pos[0])) > 1.0  # turning: DR is off


def test_update_interval_broadcasts_and_dead_reckoning():
    interval = 3.5
    sim = _sim({"update_interval": interval}, b=2)
    times, reps, seen, rep_pos, rep_vel, truth = [], [], [], [], [], []
    for k in range(36):  # bounded
        sim.step(_turning_actions(sim, k))
        times.append(float(sim.traffic.time[0]))
        reps.append(sim.picture.rep_time.copy())
        seen.append(sim.traffic.seen_pos.copy())
        rep_pos.append(sim.picture.rep_pos.copy())
        rep_vel.append(sim.picture.rep_vel.copy())
        truth.append(sim.traffic.pos.copy())
    reps = np.array(reps)  # (T, B, N)
    changed = np.diff(reps, axis=0) != 0  # a report arrived
    gaps = []
    for b in range(2):
        for i in range(sim.n_aircraft):
            at = np.flatnonzero(changed[:, b, i])
            gaps.extend(np.diff(at).tolist())
            # reports come at the phase plus multiples of 3.5 s, on the 1 s substep grid
            assert 9 <= at.size <= 11
    assert set(gaps) <= {3, 4} and abs(np.mean(gaps) - interval) < 0.2
    # at every step: the last report dead-reckoned with its velocity; the report is the truth
    # of its time (no errors), and the picture only jumps at broadcasts
    for k in range(len(times)):  # bounded
        age = times[k] - reps[k]
        assert np.all(age >= 0) and np.all(age < interval + 1e-9)
        np.testing.assert_allclose(seen[k], rep_pos[k] + rep_vel[k] * age[..., None], rtol=0, atol=1e-6)
        fresh = age == 0
        np.testing.assert_array_equal(rep_pos[k][fresh], truth[k][fresh])
        if k:
            same = ~changed[k - 1]
            np.testing.assert_array_equal(rep_pos[k][same], rep_pos[k - 1][same])
    assert np.max(np.abs(seen[-1] - truth[-1])) > 1.0  # turning aircraft: dead reckoning is off


# ----------------------------------------------------------------------------- seeds


def test_deterministic_and_independent_of_batch_size():
    def run(b, seeds):
        sim = Simulator("random_atc", b, EnvConfig(surveillance="degraded"), ATC5, autoreset_mode="next_step")
        sim.reset(seed=seeds)
        for k in range(30):  # bounded
            sim.step(_turning_actions(sim, k))
        return sim

    a = run(3, [5, 6, 7])
    b = run(3, [5, 6, 7])
    c = run(1, [6])
    np.testing.assert_array_equal(a.traffic.seen_pos, b.traffic.seen_pos)
    np.testing.assert_array_equal(a.traffic.seen_pos[1], c.traffic.seen_pos[0])
    np.testing.assert_array_equal(a.picture.rep_time[1], c.picture.rep_time[0])
    assert not np.array_equal(a.traffic.seen_pos[0], a.traffic.seen_pos[1])
    # the picture's stream does not change the traffic drawn
    p = Simulator("random_atc", 3, EnvConfig(), ATC5)
    p.reset(seed=[5, 6, 7])
    q = Simulator("random_atc", 3, EnvConfig(surveillance="degraded"), ATC5)
    q.reset(seed=[5, 6, 7])
    np.testing.assert_array_equal(p.traffic.pos, q.traffic.pos)
    np.testing.assert_array_equal(p.scenarios.goal_pos, q.scenarios.goal_pos)


def test_reset_and_respawn_reinitialise_the_track():
    sim = Simulator("random_atc", 2, EnvConfig(surveillance={"latency": 3, "update_interval": 2.0}), ATC5,
                    autoreset_mode="disabled")
    sim.reset(seed=[1, 2])
    first = sim.picture.seen_pos.copy()
    np.testing.assert_array_equal(first, sim.traffic.pos)  # acquisition, no noise here
    for k in range(5):  # bounded
        sim.step(_turning_actions(sim, k))
    sim.reset(seed=[1, 2])  # same seed: same picture again
    np.testing.assert_array_equal(sim.picture.seen_pos, first)
    assert np.all(sim.picture.rep_time == 0) and not sim.picture._ring_ok.any()
    # respawn: the new aircraft is acquired where it appears
    for k in range(3):  # bounded
        sim.step(_turning_actions(sim, k))
    sim.traffic.active[0, 1] = False  # end slot 1 of copy 0 (as an arrival would)
    mask = np.zeros((2, sim.n_aircraft), bool)
    mask[0, 1] = True
    placed = sim.respawn(mask)
    if placed[0, 1]:
        np.testing.assert_array_equal(sim.traffic.seen_pos[0, 1], sim.traffic.pos[0, 1])
        assert sim.picture.rep_time[0, 1] == sim.traffic.time[0]


# ----------------------------------------------------------------------------- truth vs picture


def test_scoring_uses_the_truth():
    """The same actions under a wildly wrong picture give the same trajectories, LoS and metrics."""
    wrong = {"sigma_h": 20_000.0, "sigma_v": 2_000.0, "sigma_vel": 100.0, "latency": 4, "dropout": 0.5}
    runs = {}
    for name, surv in (("perfect", "perfect"), ("wrong", wrong)):
        sim = Simulator("head_on_atc", 1, EnvConfig(surveillance=surv), {}, autoreset_mode="disabled")
        sim.reset(seed=[3])
        obs, rew = [], []
        for _ in range(int(sim.scenarios.max_steps[0]) + 1):  # bounded by truncation
            out = sim.step(np.zeros((1, sim.n_aircraft, 3)))  # straight ahead: head-on into LoS
            obs.append(out.obs)
            rew.append(out.rewards)
            if out.episode_over.all():
                break
        runs[name] = (sim.last_episode_metrics[0].to_dict(), np.array(obs), np.array(rew), sim)
    mp, mw = runs["perfect"][0], runs["wrong"][0]
    assert mp["los_count"] > 0
    assert mp == mw
    np.testing.assert_array_equal(runs["perfect"][2], runs["wrong"][2])
    # own features exact, neighbour features from the (wrong) picture
    op, ow = runs["perfect"][1], runs["wrong"][1]
    np.testing.assert_array_equal(op[..., :OWN_DIM], ow[..., :OWN_DIM])
    assert not np.array_equal(op[..., OWN_DIM:], ow[..., OWN_DIM:])


def test_observation_neighbour_features_read_the_picture():
    sim = _sim("degraded", b=2)
    for k in range(6):  # bounded
        out = sim.step(_turning_actions(sim, k))
    obs = sim.observe()
    # the step's observations (the truth's pair geometry turned into the picture's in place)
    # equal a fresh observation (the picture's geometry computed directly), up to rounding
    np.testing.assert_allclose(out.obs, obs, rtol=1e-5, atol=1e-5)
    tr, sb = sim.traffic, sim.scenarios
    sr = float(sb.sensing_radius[0])
    vs = float(sim.observation_model.v_scale[0])
    b, i = 0, 0
    # nearest neighbour by the picture, relative to i's true position
    rel = tr.seen_pos[b] - tr.pos[b, i]
    d = np.hypot(np.hypot(rel[:, 0], rel[:, 1]), rel[:, 2] * vs)
    d[i] = np.inf
    d[~tr.active[b]] = np.inf
    j = int(np.argmin(d))
    assert d[j] <= sr
    c, s = math.cos(tr.heading[b, i]), math.sin(tr.heading[b, i])
    f = obs[b, i, OWN_DIM:OWN_DIM + 8]
    np.testing.assert_allclose(f[0], (c * rel[j, 0] + s * rel[j, 1]) / sr, rtol=1e-5)
    np.testing.assert_allclose(f[2], rel[j, 2] * vs / sr, rtol=1e-5)
    dv = tr.seen_vel[b, j] - tr.vel[b, i]
    ud = sb.limits.u_desired[b, i]
    np.testing.assert_allclose(f[3], (c * dv[0] + s * dv[1]) / ud, rtol=1e-5, atol=1e-6)
    assert f[7] == 1.0


def test_sparse_observations_read_the_picture():
    """N > DENSE_MAX_N: the k-d tree path selects and describes neighbours by the picture."""
    from nfair_env.observations import build_observations

    sim = _sim("perfect", b=1, options={"n_aircraft": 120, "density": 30.0})
    tr, sb = sim.traffic, sim.scenarios
    rng = np.random.default_rng(1)
    seen = tr.pos + rng.normal(0, 3000.0, tr.pos.shape)
    seen_vel = tr.vel + rng.normal(0, 20.0, tr.pos.shape)
    args = (tr.pos, tr.heading, tr.vel, tr.u, tr.w, tr.goal, tr.goal_heading, tr.active, sim.observation_model.static_own,
            sb.limits.u_desired, sb.sep_h, sb.sep_v, sim.observation_model.v_scale, sim.observation_model.goal_scale, sb.sensing_radius, 4, 1e6)
    sparse = build_observations(*args, seen_pos=seen, seen_vel=seen_vel)
    # the dense path on the same inputs (the reference): force it through the private helper
    import nfair_env.observations as ob

    old = ob.DENSE_MAX_N
    try:
        ob.DENSE_MAX_N = 10_000
        dense = build_observations(*args, seen_pos=seen, seen_vel=seen_vel)
    finally:
        ob.DENSE_MAX_N = old
    np.testing.assert_allclose(sparse, dense, rtol=1e-5, atol=1e-5)
    truth = build_observations(*args)
    assert not np.allclose(sparse[..., OWN_DIM:], truth[..., OWN_DIM:])


def test_policies_read_the_picture_for_neighbours_only():
    """NF and MVP controls change with the neighbours' picture, not with the own picture entry."""
    from baselines.mvp import MVPPolicy
    from baselines.nf import NFPolicy

    sim = _sim("perfect", b=1, options={}, scenario="head_on_atc", seed=0)
    for _ in range(int(sim.scenarios.max_steps[0])):  # fly straight until the pair is close
        tr = sim.traffic
        if np.linalg.norm(tr.pos[0, 0] - tr.pos[0, 1]) < 60_000:
            break
        sim.step(np.zeros((1, 2, 3)))
    tr, sb = sim.traffic, sim.scenarios
    for make in (NFPolicy, MVPPolicy):
        base = make().controls(tr, sb)
        own_moved = tr.pos.copy()
        own_moved[0, 0] += [5000.0, -3000.0, 100.0]  # aircraft 0's report: only aircraft 1 reads it
        pic = tr.with_picture(Picture(own_moved, tr.vel.copy()))
        c = make().controls(pic, sb)
        np.testing.assert_allclose(c[0, 0], base[0, 0], rtol=1e-9, atol=1e-9)  # own state is exact
        assert not np.allclose(c[0, 1], base[0, 1], rtol=1e-6, atol=1e-9), make.__name__


# ----------------------------------------------------------------------------- property-based

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SETTINGS = dict(deadline=None, derandomize=os.environ.get("NFAIR_HYPOTHESIS_RANDOM", "0") != "1",
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**8), st.none(),
                    st.text(max_size=3), st.booleans())


@settings(max_examples=150, **SETTINGS)
@given(st.dictionaries(st.sampled_from(["sigma_h", "sigma_v", "sigma_vel", "update_interval", "latency",
                                        "dropout", "preset", "x"]), _values, max_size=4))
def test_any_surveillance_dict_gives_a_config_or_a_named_error(d):
    try:
        cfg = make_surveillance(d)
    except InputError as e:
        assert e.field.startswith("surveillance") and "surveillance" in str(e)
    else:
        assert isinstance(cfg, SurveillanceConfig)
        assert 0 <= cfg.dropout < 1 and cfg.latency >= 0 and min(cfg.sigma_h, cfg.sigma_v, cfg.sigma_vel) >= 0


@settings(max_examples=25, **SETTINGS)
@given(sigma_h=st.floats(0, 5000), sigma_v=st.floats(0, 500), sigma_vel=st.floats(0, 50),
       interval=st.floats(0, 6), latency=st.integers(0, 4), dropout=st.floats(0, 0.9), substeps=st.integers(1, 3))
def test_picture_invariants(sigma_h, sigma_v, sigma_vel, interval, latency, dropout, substeps):
    surv = dict(sigma_h=sigma_h, sigma_v=sigma_v, sigma_vel=sigma_vel, update_interval=interval, latency=latency,
                dropout=dropout)
    sim = Simulator("random_atc", 2, EnvConfig(surveillance=surv, substeps=substeps), {"n_aircraft": 3},
                    autoreset_mode="disabled")
    obs0 = sim.reset(seed=[4, 5])
    ref = Simulator("random_atc", 2, EnvConfig(substeps=substeps), {"n_aircraft": 3}, autoreset_mode="disabled")
    ref0 = ref.reset(seed=[4, 5])
    np.testing.assert_array_equal(obs0[..., :OWN_DIM], ref0[..., :OWN_DIM])
    if sim.picture is None:  # all zero: perfect, the truth itself
        assert make_surveillance(surv).is_perfect
        _force_picture(sim, make_surveillance(surv))
    dt = sim.scenarios.dt
    for k in range(5):  # bounded
        a = _turning_actions(sim, k)
        out, rout = sim.step(a), ref.step(a)
        np.testing.assert_array_equal(out.obs[..., :OWN_DIM], rout.obs[..., :OWN_DIM])  # own state exact
        np.testing.assert_array_equal(out.rewards, rout.rewards)  # scored on the truth
        assert np.all(np.isfinite(out.obs)) and np.all(np.isfinite(sim.traffic.seen_pos))
        t = sim.traffic.time[:, None]
        age = t - sim.picture.rep_time
        assert np.all(age >= -1e-9)
        # a report is the acquisition (t = 0) or at least `latency` substeps old
        assert np.all((sim.picture.rep_time == 0) | (age >= latency * dt - 1e-9))
        if sigma_h == sigma_v == sigma_vel == 0:
            # no errors: the report is the truth of its time; with no latency and no dropout
            # and a report every substep the picture is the truth
            if latency == 0 and dropout == 0 and interval <= dt:
                np.testing.assert_allclose(sim.traffic.seen_pos, sim.traffic.pos, rtol=0, atol=1e-6)


@pytest.mark.parametrize("spec", ["nf-aircraft-atc", "mvp"])
def test_single_env_path_reads_the_picture_like_the_batch(spec):
    """The one evaluator's two paths (batched Simulator; one PettingZoo env per seed, as a learned
    model is flown) see the same picture through env_kwargs and score the same episodes."""
    from training.evaluate import evaluate_seeds

    kw = {"surveillance": "degraded"}
    seeds = [10000, 10001]
    bat, _ = evaluate_seeds(spec, "random_atc", seeds, ATC5, kw, mode="batched")
    seq, _ = evaluate_seeds(spec, "random_atc", seeds, ATC5, kw, mode="sequential")
    per, _ = evaluate_seeds(spec, "random_atc", seeds, ATC5, {}, mode="sequential")
    for a, b in zip(bat, seq):
        # equal up to rounding: MVP detects on copies offset apart in the batch (the last bits
        # of tcpa then differ), the NF is bit-identical
        for k, va in a["metrics"].items():
            if va is None or b["metrics"][k] is None:
                assert va is b["metrics"][k] is None, k
                continue
            np.testing.assert_allclose(np.asarray(va, float), np.asarray(b["metrics"][k], float), rtol=1e-9,
                                       atol=1e-12, err_msg=k)
    assert any(a["metrics"] != c["metrics"] for a, c in zip(seq, per))  # the picture changed the flights
    import nfair_env

    env = nfair_env.parallel_env("random_atc", surveillance="adsb", n_aircraft=5)
    env.reset(seed=1)
    assert env.sim.picture is not None and env.traffic.picture is not None
