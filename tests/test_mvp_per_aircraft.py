"""MVP with per-aircraft parameters (baselines/mvp.py ``controls(lookahead=, three_d=)``): a
constant choice is the plain resolver bit for bit; a mixed one resolves per ownship."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.mvp import MVPOptions, MVPPolicy
from nfair_env.scenarios import make_scenario
from nfair_env.sim.state import ScenarioBatch
from batch_traffic import advance, start_traffic
from nfair_env.units import NM


_traffic = start_traffic
_advance = advance


def _batch(seeds=(1, 2, 3), n=8, density=30.0):
    scs = [make_scenario("random_atc", np.random.default_rng(s), n_aircraft=n, density=density) for s in seeds]
    return ScenarioBatch.from_scenarios(scs)


def _fly_both(pol_a, kw_a, pol_b, kw_b, steps=300):
    """Fly the same traffic under two policies (driven by a's controls); every step's controls equal."""
    sb = _batch()
    tr = _traffic(sb)
    conflicts = 0
    for _ in range(steps):  # bounded
        ca = pol_a.controls(tr, sb, **kw_a(tr))
        cb = pol_b.controls(tr, sb, **kw_b(tr))
        np.testing.assert_array_equal(ca, cb)
        conflicts = pol_a.stats.conflict_pair_steps
        _advance(tr, ca, sb.dt)
    assert conflicts > 0, "the test traffic must have conflicts"


@pytest.mark.parametrize("factor", [0.5, 1.0, 1.5])
def test_constant_lookahead_is_the_plain_resolver(factor):
    """Every aircraft at one lookahead flies exactly MVP with that lookahead (300 steps, 3 copies)."""
    sb = _batch()
    look = float(sb.lookahead[0]) * factor
    ref = MVPPolicy(MVPOptions(lookahead=look)) if factor != 1.0 else MVPPolicy()
    _fly_both(MVPPolicy(), lambda tr: {"lookahead": np.full(tr.active.shape, look)}, ref, lambda tr: {})


@pytest.mark.parametrize("method", ["horizontal", "3d"])
def test_constant_three_d_mask_is_the_method(method):
    """three_d all True on the horizontal policy is ``mvp-3d``, all False is ``mvp`` (bit for bit)."""
    _fly_both(MVPPolicy(), lambda tr: {"three_d": np.full(tr.active.shape, method == "3d")},
              MVPPolicy(MVPOptions(method=method)), lambda tr: {})


def test_mixed_three_d_mask_picks_each_aircrafts_command():
    """On one step from fresh memory each aircraft's control is its own method's (3D where True)."""
    sb = _batch()
    tr = _traffic(sb)
    probe = MVPPolicy(MVPOptions(method="3d"))
    for _ in range(400):  # bounded: advance until a conflict with a vertical component
        c = probe.controls(tr, sb)
        if probe.stats.conflict_pair_steps and np.abs(probe.last_dv[..., 2]).max() > 0:
            break
        _advance(tr, c, sb.dt)
    mask = np.random.default_rng(0).random(tr.active.shape) < 0.5
    mixed = MVPPolicy().controls(tr, sb, three_d=mask)
    hor = MVPPolicy().controls(tr, sb)
    three = MVPPolicy(MVPOptions(method="3d")).controls(tr, sb)
    np.testing.assert_array_equal(mixed, np.where(mask[..., None], three, hor))
    assert np.any(hor != three), "the step must tell the methods apart"


_GLOBAL = MVPOptions(sensing_range=np.inf)  # everyone in range (the test geometry starts far apart)


def _crossing(t_los_s: float):
    """Two level aircraft at 230 m/s converging at 90 deg, loss of separation in ~t_los_s."""
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    sb = ScenarioBatch.from_scenarios([sc])
    u = 230.0
    # aircraft 0 eastbound through the origin, 1 northbound: they meet at the origin at t_meet
    t_meet = t_los_s + 5.0 * NM / (u * np.sqrt(2.0))
    sb.start_pos[0, 0] = (-u * t_meet, 0.0, 10000.0)
    sb.start_pos[0, 1] = (0.0, -u * t_meet, 10000.0)
    sb.start_heading[0] = (0.0, np.pi / 2)
    sb.goal_pos[0, 0] = (200 * NM, 0.0, 10000.0)
    sb.goal_pos[0, 1] = (0.0, 200 * NM, 10000.0)
    sb.goal_heading[0] = (0.0, np.pi / 2)
    tr = _traffic(sb)
    tr.u = np.full((1, 2), u)
    return tr, sb


def test_per_aircraft_lookahead_resolves_per_ownship():
    """LoS in ~220 s: an aircraft looking 300 s ahead resolves, one looking 150 s ahead flies
    straight on (no dv, not under resolution); the resolving one's dv is plain MVP's."""
    tr, sb = _crossing(220.0)
    assert float(sb.lookahead[0]) == 300.0
    plain = MVPPolicy(_GLOBAL)
    plain.controls(tr, sb)
    assert plain.stats.conflict_pair_steps == 1
    pol = MVPPolicy(_GLOBAL)
    pol.controls(tr, sb, lookahead=np.array([[300.0, 150.0]]))
    np.testing.assert_allclose(pol.last_dv[0, 0], plain.last_dv[0, 0], rtol=1e-12, atol=1e-12)
    assert np.all(pol.last_dv[0, 1] == 0.0) and np.any(plain.last_dv[0, 1] != 0.0)
    assert pol.stats.resolution_aircraft_steps == 1 and plain.stats.resolution_aircraft_steps == 2
    short = MVPPolicy(_GLOBAL)  # both short: nobody sees it
    short.controls(tr, sb, lookahead=np.array([[150.0, 150.0]]))
    assert short.stats.conflict_pair_steps == 0


def test_switching_between_uniform_and_mixed_lookaheads_keeps_the_pairs():
    """A pair found with a common lookahead stays under resolution for both aircraft when the
    lookaheads then differ (the memory turns per ownship)."""
    tr, sb = _crossing(100.0)
    pol = MVPPolicy(_GLOBAL)
    pol.controls(tr, sb)
    assert pol.stats.resolution_aircraft_steps == 2
    tr.age += 1  # the same flights (age 0 would clear their memory)
    pol.controls(tr, sb, lookahead=np.array([[300.0, 50.0]]))
    assert pol.stats.resolution_aircraft_steps == 4  # both still resolving (memory), one with a current pair


@pytest.mark.parametrize("kw,match", [({"lookahead": np.zeros((1, 2))}, "lookahead"),
                                      ({"lookahead": np.ones((2, 2))}, "lookahead"),
                                      ({"three_d": np.ones((1, 2))}, "three_d")])
def test_bad_per_aircraft_inputs(kw, match):
    tr, sb = _crossing(100.0)
    with pytest.raises(ValueError, match=match):
        MVPPolicy().controls(tr, sb, **kw)
