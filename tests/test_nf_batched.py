"""The batched NF and direct policies: copy b of a batch equals the single-env policy on copy b.

Tolerance: none. The batched law runs the same elementwise operations on every slot, and its
per-copy reductions (the dense (B, N, N) blocks of the potential) run over the same N slots
in the same order as the single-env call (the same code with B = 1: one env is a batch of
one), so the controls are compared bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.direct import DirectPolicy
from baselines.nf import NFFrame, NFOptions, NFPolicy
from nfair_env.dynamics import step_dynamics
from nfair_env.scenarios import make_scenario
from nfair_env.sim.state import ScenarioBatch, Traffic

B = 7
SCENARIOS = [
    ("paper5", {}),
    ("random", {"n_aircraft": 5}),
    ("random_atc", {"n_aircraft": 5}),
    ("circle_atc", {}),
    ("head_on_atc", {}),
]


def _scenarios(name: str, kw: dict, seeds) -> list:
    return [make_scenario(name, np.random.default_rng(s), **kw) for s in seeds]


def _traffic(scs) -> Traffic:
    """The batch's traffic at the scenarios' starts (every slot just spawned)."""
    b, n = len(scs), scs[0].n_aircraft
    st = lambda f: np.stack([f(sc) for sc in scs])  # noqa: E731
    return Traffic(
        pos=st(lambda s: s.start_pos), heading=st(lambda s: s.start_heading), u=st(lambda s: s.limits.u_desired),
        w=np.zeros((b, n)), omega=np.zeros((b, n)), active=np.ones((b, n), bool), goal=st(lambda s: s.goal_pos),
        goal_heading=st(lambda s: s.goal_heading), time=np.zeros(b), steps=np.zeros(b, np.int64),
        age=np.zeros((b, n), np.int64),
    )


def _row(tr: Traffic, b: int) -> Traffic:
    """Copy b as one env's traffic: a batch of one (a copy)."""
    return tr.take(b).copy()


_ONE: dict[int, tuple] = {}


def _one(sc) -> ScenarioBatch:
    """One env's (B = 1) ScenarioBatch of ``sc``, the same object for the same scenario (as an env's)."""
    return _ONE.setdefault(id(sc), (sc, ScenarioBatch.from_scenarios([sc])))[1]


def _advance(tr: Traffic, ctrl: np.ndarray, dt: float) -> None:
    """One step of model (1) for the whole batch, in place (inactive slots frozen)."""
    act = tr.active
    pos, hd = step_dynamics(tr.pos, tr.heading, ctrl[..., 0], ctrl[..., 1], ctrl[..., 2], dt)
    tr.pos = np.where(act[..., None], pos, tr.pos)
    tr.heading = np.where(act, hd, tr.heading)
    tr.u, tr.w, tr.omega = ctrl[..., 0].copy(), ctrl[..., 1].copy(), ctrl[..., 2].copy()
    tr.age = tr.age + 1
    tr.steps = tr.steps + 1
    tr.time = tr.time + dt


@pytest.mark.parametrize("name, kw", SCENARIOS)
@pytest.mark.parametrize("law", ["faithful", "forward", "aircraft"])
def test_batched_nf_equals_single_along_a_trajectory(name, kw, law):
    scs = _scenarios(name, kw, range(100, 100 + B))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    n = sb.n_aircraft
    batched = NFPolicy(NFOptions(law=law))
    singles = [NFPolicy(NFOptions(law=law)) for _ in range(B)]
    for t in range(12):  # bounded: 12 steps
        if t == 4:  # copies in different states: copy b loses aircraft b % n (copy 0 keeps all)
            for b in range(1, B):
                tr.active[b, b % n] = False
        if t == 8:
            tr.active[2, :] = False  # a copy with no aircraft left
        out = batched.controls(tr, sb)
        assert out.shape == (B, n, 3)
        assert np.all(out[~tr.active] == 0.0)
        for b in range(B):  # bounded: B copies
            ref = singles[b].controls(_row(tr, b), _one(scs[b]))[0]
            np.testing.assert_array_equal(out[b], ref, err_msg=f"copy {b} step {t}")
        _advance(tr, out, sb.dt * 10)
    # the statistics are the copies' sums
    assert batched.stats.agent_steps == sum(s.stats.agent_steps for s in singles)
    assert batched.stats.reversing == sum(s.stats.reversing for s in singles)
    np.testing.assert_array_equal(batched.stats.per_aircraft_reversing,
                                  np.concatenate([s.stats.per_aircraft_reversing for s in singles]))


def test_batched_nf_rebuilds_copies_whose_scenario_changed():
    scs = _scenarios("random_atc", {"n_aircraft": 5}, range(10, 10 + B))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    pol = NFPolicy()
    pol.controls(tr, sb)
    new = make_scenario("random_atc", np.random.default_rng(999), n_aircraft=5)
    sb.set_copy(3, new)  # autoreset of copy 3: new scenario, scenario_id bumps
    tr3 = _traffic([new])
    for f in ("pos", "heading", "u", "goal", "goal_heading", "age"):
        getattr(tr, f)[3] = getattr(tr3, f)[0]
    out = pol.controls(tr, sb)
    np.testing.assert_array_equal(out[3], NFPolicy().controls(_row(tr, 3), _one(new))[0])
    assert pol.frames.frames[3] == NFFrame.from_scenario(new) and pol.frames.L[3] == NFFrame.from_scenario(new).L
    np.testing.assert_array_equal(out[0], NFPolicy().controls(_row(tr, 0), _one(scs[0]))[0])


def test_memory_cleared_where_age_is_zero():
    scs = _scenarios("random", {"n_aircraft": 5}, range(3))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    pol = NFPolicy()
    pol.controls(tr, sb)
    assert np.all(np.isfinite(pol._prev_phi))
    tr.age = np.ones_like(tr.age)
    tr.age[1, 2] = 0  # a respawned slot
    pol._prev_phi[:] = -1.0  # any finite value: only the respawned slot is cleared before use
    pol.controls(tr, sb)
    # the respawned slot did not count a rise against its predecessor's Phi (-1 -> Phi > 0 would)
    assert pol.stats.per_aircraft_phi_rise[1, 2] == 0
    assert pol.stats.per_aircraft_phi_rise[0, 0] == 1  # a slot that kept its memory did count it
    assert pol.stats.phi_rise == 3 * 5 - 1


@pytest.mark.parametrize("name, kw", SCENARIOS)
def test_batched_direct_equals_single(name, kw):
    scs = _scenarios(name, kw, range(200, 200 + B))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    tr.active[4, 1] = False
    pol = DirectPolicy()
    out = pol.controls(tr, sb)
    assert out.shape == (B, sb.n_aircraft, 3) and np.all(out[4, 1] == 0.0)
    for b in range(B):  # bounded
        np.testing.assert_array_equal(out[b], pol.controls(_row(tr, b), _one(scs[b]))[0])


def test_sparse_layout_batched_equals_single():
    # N = 14 > DENSE_EVAL_MAX_N: the within-copy pair list over the flattened B x N slots
    scs = _scenarios("random", {"n_aircraft": 14}, range(3))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    tr.active[1, 5] = False
    out = NFPolicy().controls(tr, sb)
    for b in range(3):  # bounded
        np.testing.assert_array_equal(out[b], NFPolicy().controls(_row(tr, b), _one(scs[b]))[0])


@pytest.mark.parametrize("name, kw", [("random_atc", {"n_aircraft": 5}), ("paper5", {}), ("head_on_atc", {})])
def test_batched_nf_on_the_vector_env_equals_single_envs(name, kw):
    """On the simulator itself: copy b of ``nfair_env.vector_env`` (seeded s_b) flown by one
    batched NFPolicy gets the controls the single env seeded s_b gets from its own NFPolicy."""
    import nfair_env
    from nfair_env.dynamics import controls_to_actions

    seeds = list(range(10000, 10000 + B))
    venv = nfair_env.vector_env(name, num_envs=B, **kw)
    venv.reset(seed=seeds)
    batched = NFPolicy(NFOptions(law="aircraft"))
    envs, singles = [], []
    for s in seeds:  # bounded: B single envs
        env = nfair_env.parallel_env(scenario=name, **kw)
        env.reset(seed=s)
        pol = NFPolicy(NFOptions(law="aircraft"))
        pol.reset(env)
        envs.append(env)
        singles.append(pol)
    for t in range(40):  # bounded
        tr, sb = venv.traffic, venv.scenarios
        out = batched.controls(tr, sb)
        for b in range(B):  # bounded
            np.testing.assert_array_equal(out[b], singles[b].controls(envs[b].traffic, envs[b].scenarios)[0],
                                          err_msg=f"copy {b} step {t}")
            envs[b].step(singles[b].act(envs[b]))
        venv.step(controls_to_actions(out[..., 0], out[..., 1], out[..., 2], sb.limits) * tr.active[..., None])


def test_large_batch_equals_single():
    # B = 64: the potential's assembly switches to per-component arrays above a size; the
    # arithmetic is the same, so copy b still equals the single-copy call bit for bit
    scs = _scenarios("random_atc", {"n_aircraft": 5}, range(300, 364))
    sb = ScenarioBatch.from_scenarios(scs)
    tr = _traffic(scs)
    tr.active[::5, 3] = False
    out = NFPolicy(NFOptions(law="aircraft")).controls(tr, sb)
    for b in range(0, 64, 9):  # bounded: 8 of the copies
        np.testing.assert_array_equal(out[b], NFPolicy(NFOptions(law="aircraft")).controls(_row(tr, b), _one(scs[b]))[0])


@pytest.mark.parametrize("n_aircraft", [5, 20])  # dense (N <= 12) and sparse layouts
def test_per_aircraft_sensing_radius_is_each_aircrafts_own(n_aircraft):
    """With a d_s per aircraft (a learned schedule), aircraft i flies exactly as it would if
    every aircraft used i's d_s: Phi_i only counts the neighbours within its own radius."""
    scs = _scenarios("random_atc", {"n_aircraft": n_aircraft, "density": 20.0}, range(3))
    tr = _traffic(scs)
    sb = ScenarioBatch.from_scenarios(scs)
    choices = np.array([10.0, 20.0, 40.0]) * 1852.0
    rng = np.random.default_rng(0)
    ds = choices[rng.integers(0, 3, size=tr.active.shape)]
    pol = NFPolicy(NFOptions(law="aircraft"))
    for _ in range(40):  # bounded: 40 steps of 10 s, every aircraft still flying
        mixed = pol.controls(tr, sb, record=False, sensing_radius=ds)
        for r in choices:
            uniform = NFPolicy(NFOptions(law="aircraft"), sensing_radius=float(r)).controls(tr, sb, record=False)
            mine = ds == r
            np.testing.assert_allclose(mixed[mine], uniform[mine], rtol=1e-12, atol=1e-12)
        _advance(tr, mixed, 10.0)
    same = pol.controls(tr, sb, record=False, sensing_radius=np.full(tr.active.shape, 20 * 1852.0))
    np.testing.assert_array_equal(same, NFPolicy(NFOptions(law="aircraft"), sensing_radius=20 * 1852.0)
                                  .controls(tr, sb, record=False))


def test_per_aircraft_sensing_radius_bad_shape_is_an_error():
    scs = _scenarios("random_atc", {"n_aircraft": 5}, range(2))
    with pytest.raises(ValueError, match="sensing_radius"):
        NFPolicy().controls(_traffic(scs), ScenarioBatch.from_scenarios(scs), sensing_radius=np.ones(3))
