"""detect_batch: B copies in one call, each bit-identical to detect on its copy alone.

Also the ownship/intruder split (ordered pairs, intruder states as broadcast, an ownship mask),
the per-ownship lookahead and the LoS-only mode, dense and k-d tree candidates alike.
"""

from __future__ import annotations

import numpy as np
import pytest

from nfair_env.conflicts import detect, detect_batch


def _traffic(rng, b, n):
    pos = rng.uniform(-5e4, 5e4, (b, n, 3))
    pos[..., 2] = rng.uniform(8000.0, 9000.0, (b, n))
    vel = rng.normal(0.0, 200.0, (b, n, 3))
    vel[..., 2] = rng.normal(0.0, 5.0, (b, n)) * (rng.random((b, n)) < 0.5)
    return pos, vel, rng.uniform(8000.0, 10000.0, (b, n)), rng.random((b, n)) < 0.8


def _per_copy(pos, vel, sh, sv, look, act):
    """detect on each copy's active slots alone, mapped to flat slot indices."""
    b, n = act.shape
    conf, los, tcpa, tin = [np.zeros((0, 2), np.int64)], [np.zeros((0, 2), np.int64)], [np.zeros(0)], [np.zeros(0)]
    for c in range(b):  # bounded: b copies
        idx = np.flatnonzero(act[c])
        if idx.size < 2:
            continue
        d = detect(pos[c, idx], vel[c, idx], sh[c, idx], sv, look, dv2_floor=1e-6, dvs_floor=1e-6)
        conf.append(c * n + idx[d.conflict_pairs])
        los.append(c * n + idx[d.los_pairs])
        tcpa.append(d.tcpa)
        tin.append(d.t_in)
    return tuple(np.concatenate(x) for x in (conf, los, tcpa, tin))


@pytest.mark.parametrize("method", ["dense", "tree", "auto"])
@pytest.mark.parametrize("seed", range(4))
def test_each_copy_is_bit_identical_to_detect_alone(method, seed):
    rng = np.random.default_rng(seed)
    b, n = int(rng.integers(1, 6)), int(rng.integers(2, 140))
    pos, vel, sh, act = _traffic(rng, b, n)
    r = detect_batch(pos, vel, sh, 304.8, 300.0, active=act, method=method, dv2_floor=1e-6, dvs_floor=1e-6)
    conf, los, tcpa, tin = _per_copy(pos, vel, sh, 304.8, 300.0, act)
    assert not r.ordered
    np.testing.assert_array_equal(r.conflict_pairs, conf)
    np.testing.assert_array_equal(r.los_pairs, los)
    np.testing.assert_array_equal(r.tcpa, tcpa)  # bit for bit
    np.testing.assert_array_equal(r.t_in, tin)
    np.testing.assert_array_equal(r.conflict_copy, conf[:, 0] // n)
    lo = detect_batch(pos, None, sh, 304.8, active=act, method=method)  # LoS only
    np.testing.assert_array_equal(lo.los_pairs, los)
    assert lo.n_conflicts == 0


@pytest.mark.parametrize("method", ["dense", "tree"])
def test_ordered_pairs_are_both_sides_of_the_unordered_ones(method):
    rng = np.random.default_rng(7)
    pos, vel, sh, act = _traffic(rng, 3, 60)
    u = detect_batch(pos, vel, sh, 304.8, 300.0, active=act, method=method)
    o = detect_batch(pos, vel, sh, 304.8, 300.0, active=act, method=method, ordered=True)
    s = {tuple(p) for p in u.conflict_pairs}
    assert {tuple(p) for p in o.conflict_pairs} == s | {(j, i) for i, j in s}
    assert o.ordered and np.all(np.diff(o.conflict_pairs[:, 0] * 180 + o.conflict_pairs[:, 1]) > 0)  # sorted


def test_intruder_states_per_ownship_lookahead_and_ownship_mask():
    rng = np.random.default_rng(3)
    b, n = 3, 120
    pos, vel, sh, act = _traffic(rng, b, n)
    npos = pos + rng.normal(0.0, 100.0, pos.shape)
    nvel = vel + rng.normal(0.0, 2.0, vel.shape)
    look = rng.choice([150.0, 300.0], (b, n))
    kw = dict(active=act, intruder_pos=npos, intruder_vel=nvel, dv2_floor=1e-6, dvs_floor=1e-6)
    dense = detect_batch(pos, vel, sh, 304.8, look, method="dense", **kw)
    tree = detect_batch(pos, vel, sh, 304.8, look, method="tree", **kw)
    np.testing.assert_array_equal(dense.conflict_pairs, tree.conflict_pairs)
    np.testing.assert_array_equal(dense.tcpa, tree.tcpa)
    # the geometry is the ownship's true state against the intruder as seen
    i, j = dense.conflict_pairs[:, 0], dense.conflict_pairs[:, 1]
    assert np.all(i != j) and np.all(i // n == j // n)
    d = npos.reshape(-1, 3)[j] - pos.reshape(-1, 3)[i]
    dv = nvel.reshape(-1, 3)[j] - vel.reshape(-1, 3)[i]
    dv2 = np.maximum(dv[:, 0] ** 2 + dv[:, 1] ** 2, 1e-6)
    np.testing.assert_array_equal(dense.tcpa, -(d[:, 0] * dv[:, 0] + d[:, 1] * dv[:, 1]) / dv2)
    # per-ownship lookahead = detection at the longest, kept where t_in < the ownship's
    big = detect_batch(pos, vel, sh, 304.8, np.full(b, 300.0), method="dense", **kw)
    keep = big.t_in < look.reshape(-1)[big.conflict_pairs[:, 0]]
    np.testing.assert_array_equal(dense.conflict_pairs, big.conflict_pairs[keep])
    np.testing.assert_array_equal(dense.t_in, big.t_in[keep])
    # an ownship mask keeps the pairs of those ownships only
    own = rng.random((b, n)) < 0.5
    m = detect_batch(pos, vel, sh, 304.8, look, method="tree", ownship=own, **kw)
    sel = own.reshape(-1)[dense.conflict_pairs[:, 0]]
    np.testing.assert_array_equal(m.conflict_pairs, dense.conflict_pairs[sel])


def test_bad_inputs_name_the_field():
    pos = np.zeros((2, 3, 3))
    with pytest.raises(ValueError, match="pos"):
        detect_batch(np.zeros((3, 3)), None, 1.0, 1.0)
    with pytest.raises(ValueError, match="lookahead"):
        detect_batch(pos, pos, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="lookahead"):
        detect_batch(pos, pos, 1.0, 1.0, np.ones(3))
    with pytest.raises(ValueError, match="ordered=False"):
        detect_batch(pos, pos, 1.0, 1.0, 1.0, intruder_pos=pos, intruder_vel=pos, ordered=False)
    with pytest.raises(ValueError, match="together"):
        detect_batch(pos, pos, 1.0, 1.0, 1.0, intruder_pos=pos)
    with pytest.raises(ValueError, match="active"):
        detect_batch(pos, pos, 1.0, 1.0, 1.0, active=np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="sep_h"):
        detect_batch(pos, pos, -1.0, 1.0, 1.0)
