"""Tests of nfair_env.conflicts: analytic geometry, BlueSky reference data, pruned == dense,
and agreement with sampled straight-line motion."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from nfair_env.conflicts import (
    BLUESKY_DV2_FLOOR,
    BLUESKY_DVS_FLOOR,
    DENSE_MAX_N,
    ConflictResult,
    SeparationResult,
    collisions,
    detect,
    min_normalised_separation,
    normalised_separation,
    pair_separation,
)

NM = 1852.0
FT = 0.3048
KT = NM / 3600.0
SH = 5.0 * NM  # 9260 m
SV = 1000.0 * FT  # 304.8 m
T = 300.0
DATA = Path(__file__).resolve().parent / "data" / "bluesky_cd_cases.json"
BLUESKY = dict(dv2_floor=BLUESKY_DV2_FLOOR, dvs_floor=BLUESKY_DVS_FLOOR)


def pairs_of(res_pairs: np.ndarray) -> list[tuple[int, int]]:
    return [tuple(map(int, p)) for p in res_pairs]


def only_conflict(res: ConflictResult, i: int = 0, j: int = 1) -> int:
    assert pairs_of(res.conflict_pairs) == [(i, j)]
    return 0


# ----------------------------------------------------------------------------------------
# Dense brute-force references (independent of the module's code paths)
# ----------------------------------------------------------------------------------------
def dense_detect(pos, vel, sh, sv, T, dv2_floor, dvs_floor, pairs=None):
    """BlueSky-style brute-force state-based detection over ``pairs`` (default: all i < j).

    Returns ({(i, j): (tcpa, dcpa, t_in, t_out)} of conflicts, {(i, j)} of LoS pairs).
    """
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    n = len(pos)
    sh = np.broadcast_to(np.asarray(sh, float), (n,))
    sv = np.broadcast_to(np.asarray(sv, float), (n,))
    i, j = np.triu_indices(n, 1) if pairs is None else np.asarray(pairs).T
    R = np.maximum(sh[i], sh[j])
    H = np.maximum(sv[i], sv[j])
    # this reference uses the opposite sign convention (i relative to j)
    d = pos[i] - pos[j]
    dv = vel[i] - vel[j]
    dv2 = np.maximum(dv[:, 0] ** 2 + dv[:, 1] ** 2, dv2_floor)
    tcpa = -(d[:, 0] * dv[:, 0] + d[:, 1] * dv[:, 1]) / dv2
    dist = np.hypot(d[:, 0], d[:, 1])
    dcpa2 = np.abs(dist**2 - tcpa**2 * dv2)
    hconf = dcpa2 < R * R
    dth = np.sqrt(np.maximum(R * R - dcpa2, 0.0) / dv2)
    dz, dvs = d[:, 2], dv[:, 2]
    level = np.abs(dvs) < dvs_floor
    safe = np.where(level, 1.0, dvs)
    t1, t2 = (-H - dz) / safe, (H - dz) / safe
    inside = np.abs(dz) < H
    tin_v = np.where(level, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    tout_v = np.where(level, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_in = np.maximum(tcpa - dth, tin_v)
    t_out = np.minimum(tcpa + dth, tout_v)
    conf = hconf & (t_in <= t_out) & (t_out > 0) & (t_in < T)
    los = (dist < R) & inside
    out = {
        (int(i[k]), int(j[k])): (tcpa[k], np.sqrt(dcpa2[k]), t_in[k], t_out[k]) for k in np.flatnonzero(conf)
    }
    return out, {(int(i[k]), int(j[k])) for k in np.flatnonzero(los)}


def dense_collisions(pos, r):
    n = len(pos)
    r = np.broadcast_to(np.asarray(r, float), (n,))
    dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    m = (dist < r[:, None] + r[None, :]) & np.triu(np.ones((n, n), bool), 1)
    return np.argwhere(m)


def dense_norm_sep(pos, sh, sv):
    n = len(pos)
    sh = np.broadcast_to(np.asarray(sh, float), (n,))
    sv = np.broadcast_to(np.asarray(sv, float), (n,))
    i, j = np.triu_indices(n, 1)
    dh = np.hypot(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1])
    s = np.maximum(dh / np.maximum(sh[i], sh[j]), np.abs(pos[j, 2] - pos[i, 2]) / np.maximum(sv[i], sv[j]))
    return i, j, s


def random_traffic(rng, n, side_nm, climb_frac=0.3, per_ac_sep=False):
    """Random en-route traffic in a square box (m, m/s), with some per-aircraft zones."""
    side = side_nm * NM
    pos = np.column_stack(
        [rng.uniform(0, side, n), rng.uniform(0, side, n), rng.uniform(6000.0, 9000.0, n)]
    )
    gs = rng.uniform(220, 280, n) * KT
    trk = rng.uniform(0, 2 * np.pi, n)
    vs = np.where(rng.uniform(size=n) < climb_frac, rng.uniform(-12, 12, n), 0.0)
    vel = np.column_stack([gs * np.sin(trk), gs * np.cos(trk), vs])
    if per_ac_sep:
        sh = rng.choice([3.0 * NM, 5.0 * NM], n)
        sv = rng.choice([500 * FT, 1000 * FT], n)
    else:
        sh, sv = SH, SV
    return pos, vel, sh, sv


# ----------------------------------------------------------------------------------------
# Analytic geometry
# ----------------------------------------------------------------------------------------
def test_head_on_level():
    pos = [[-50_000.0, 0.0, 6000.0], [50_000.0, 0.0, 6000.0]]
    vel = [[250.0, 0.0, 0.0], [-250.0, 0.0, 0.0]]
    res = detect(pos, vel, SH, SV, T)
    k = only_conflict(res)
    assert res.tcpa[k] == pytest.approx(200.0)
    assert res.dcpa[k] == pytest.approx(0.0, abs=1e-6)
    assert res.t_in[k] == pytest.approx(200.0 - 9260.0 / 500.0)
    assert res.t_out[k] == pytest.approx(200.0 + 9260.0 / 500.0)
    assert res.n_los == 0 and res.los_pairs.shape == (0, 2)


def test_crossing_90_deg_with_offset():
    # A flies east, B north; B passes 3000 m behind the crossing point: dcpa = 3000 / sqrt(2)
    pos = [[-50_000.0, 0.0, 6000.0], [3000.0, -50_000.0, 6000.0]]
    vel = [[250.0, 0.0, 0.0], [0.0, 250.0, 0.0]]
    res = detect(pos, vel, SH, SV, T)
    k = only_conflict(res)
    vrel = 250.0 * np.sqrt(2.0)
    dcpa = 3000.0 / np.sqrt(2.0)
    tcpa = (53_000.0 * 250.0 + 50_000.0 * 250.0) / vrel**2
    half = np.sqrt(SH**2 - dcpa**2) / vrel
    assert res.tcpa[k] == pytest.approx(tcpa)
    assert res.dcpa[k] == pytest.approx(dcpa)
    assert res.t_in[k] == pytest.approx(tcpa - half)
    assert res.t_out[k] == pytest.approx(tcpa + half)
    # with an offset larger than R * sqrt(2) the pair misses
    pos[1][0] = 1.01 * SH * np.sqrt(2.0)
    assert detect(pos, vel, SH, SV, T).n_conflicts == 0


def test_parallel_same_speed():
    vel = [[200.0, 100.0, 0.0], [200.0, 100.0, 0.0]]
    far = [[0.0, 0.0, 6000.0], [20_000.0, 0.0, 6000.0]]
    res = detect(far, vel, SH, SV, T)
    assert res.n_conflicts == 0 and res.n_los == 0
    near = [[0.0, 0.0, 6000.0], [5000.0, 0.0, 6100.0]]
    for floors in ({}, BLUESKY):
        res = detect(near, vel, SH, SV, T, **floors)
        assert pairs_of(res.los_pairs) == [(0, 1)]
        k = only_conflict(res)
        assert res.tcpa[k] == 0.0
        assert res.dcpa[k] == pytest.approx(5000.0)
        assert res.t_in[k] < -1e6 and res.t_out[k] > 1e6  # "forever"
    # same, but vertically separated and level: never a conflict
    res = detect([[0.0, 0.0, 6000.0], [5000.0, 0.0, 7000.0]], vel, SH, SV, T)
    assert res.n_conflicts == 0 and res.n_los == 0


def test_vertical_only():
    # same horizontal state; j 1000 m above i descending at 5 m/s
    pos = [[0.0, 0.0, 6000.0], [0.0, 0.0, 7000.0]]
    vel = [[230.0, 0.0, 0.0], [230.0, 0.0, -5.0]]
    res = detect(pos, vel, SH, SV, T)
    k = only_conflict(res)
    assert res.t_in[k] == pytest.approx((1000.0 - SV) / 5.0)
    assert res.t_out[k] == pytest.approx((1000.0 + SV) / 5.0)
    assert res.dcpa[k] == 0.0 and res.n_los == 0
    # swapping the order (i above, j below) gives the same times
    res2 = detect(pos[::-1], vel[::-1], SH, SV, T)
    assert res2.t_in[0] == pytest.approx(res.t_in[k]) and res2.t_out[0] == pytest.approx(res.t_out[k])
    # a short lookahead ends before the vertical entry
    assert detect(pos, vel, SH, SV, 100.0).n_conflicts == 0
    # climbing away: no conflict
    vel[1][2] = 5.0
    assert detect(pos, vel, SH, SV, T).n_conflicts == 0


def test_diverging_pair():
    pos = [[-15_000.0, 0.0, 6000.0], [15_000.0, 0.0, 6000.0]]
    vel = [[-250.0, 0.0, 0.0], [250.0, 0.0, 0.0]]
    res = detect(pos, vel, SH, SV, T)
    assert res.n_conflicts == 0 and res.n_los == 0
    # diverging but still inside the zone: LoS and a conflict that has started (t_in < 0)
    pos = [[-2000.0, 0.0, 6000.0], [2000.0, 0.0, 6000.0]]
    res = detect(pos, vel, SH, SV, T)
    assert res.n_los == 1
    k = only_conflict(res)
    assert res.tcpa[k] < 0 and res.t_in[k] < 0 < res.t_out[k]
    assert res.t_out[k] == pytest.approx((SH - 4000.0) / 500.0)


def test_conflict_beyond_lookahead():
    pos = [[-100_000.0, 0.0, 6000.0], [100_000.0, 0.0, 6000.0]]
    vel = [[250.0, 0.0, 0.0], [-250.0, 0.0, 0.0]]
    t_in = 400.0 - SH / 500.0  # 381.48 s
    assert detect(pos, vel, SH, SV, T).n_conflicts == 0
    assert detect(pos, vel, SH, SV, t_in - 1e-3).n_conflicts == 0
    res = detect(pos, vel, SH, SV, t_in + 1e-3)
    only_conflict(res)
    assert res.t_in[0] == pytest.approx(t_in)


def test_los_boundaries_strict():
    sv = 300.0  # exactly representable, as is 9260
    vel = np.zeros((2, 3))
    at_h = [[0.0, 0.0, 1000.0], [SH, 0.0, 1000.0]]
    at_v = [[0.0, 0.0, 1000.0], [0.0, 0.0, 1300.0]]
    assert detect(at_h, vel, SH, sv, T).n_los == 0
    assert detect(at_v, vel, SH, sv, T).n_los == 0
    assert detect([[0.0, 0.0, 1000.0], [np.nextafter(SH, 0), 0.0, 1000.0]], vel, SH, sv, T).n_los == 1
    assert detect([[0.0, 0.0, 1000.0], [0.0, 0.0, np.nextafter(1300.0, 0)]], vel, SH, sv, T).n_los == 1
    # same boundary for the normalised separation
    assert normalised_separation(np.array(at_h[0]), np.array(at_h[1]), SH, sv) == 1.0
    assert normalised_separation(np.array(at_v[0]), np.array(at_v[1]), SH, sv) == 1.0
    assert pair_separation(at_h, SH, sv, 1.0).n_pairs == 0
    assert pair_separation(at_v, SH, sv, 1.0).n_pairs == 0
    # a level pair exactly at |dz| = H is never in the zone (BlueSky's floor says otherwise
    # for dz = -H; see the module docstring)
    for pos in (at_v, at_v[::-1]):
        assert detect(pos, vel, SH, sv, T).n_conflicts == 0
        assert detect(pos, vel, SH, sv, T, **BLUESKY).n_conflicts == 0


def test_per_aircraft_zones_use_larger():
    pos = [[0.0, 0.0, 6000.0], [7000.0, 0.0, 6000.0 + 200.0]]
    vel = np.zeros((2, 3))
    assert detect(pos, vel, [5556.0, 9260.0], [152.4, 304.8], T).n_los == 1
    assert detect(pos, vel, [9260.0, 5556.0], [304.8, 152.4], T).n_los == 1
    assert detect(pos, vel, [5556.0, 5556.0], [304.8, 304.8], T).n_los == 0
    assert detect(pos, vel, [9260.0, 9260.0], [152.4, 152.4], T).n_los == 0
    # timing uses the larger radius
    pos = [[-50_000.0, 0.0, 6000.0], [50_000.0, 0.0, 6000.0]]
    vel = [[250.0, 0.0, 0.0], [-250.0, 0.0, 0.0]]
    res = detect(pos, vel, [5556.0, 9260.0], SV, T)
    assert res.t_in[0] == pytest.approx(200.0 - 9260.0 / 500.0)
    s = pair_separation([[0.0, 0.0, 0.0], [7000.0, 0.0, 200.0]], [5556.0, 9260.0], [152.4, 304.8], 10.0)
    assert s.norm_sep[0] == pytest.approx(max(7000.0 / 9260.0, 200.0 / 304.8))


def test_sorted_pairs_i_lt_j():
    rng = np.random.default_rng(3)
    pos, vel, sh, sv = random_traffic(rng, 400, 60.0)
    for method in ("dense", "tree"):
        res = detect(pos, vel, sh, sv, T, method=method)
        for pairs in (res.los_pairs, res.conflict_pairs):
            assert pairs.dtype == np.int64 and pairs.ndim == 2 and pairs.shape[1] == 2
            assert np.all(pairs[:, 0] < pairs[:, 1])
            order = np.lexsort((pairs[:, 1], pairs[:, 0]))
            assert np.array_equal(order, np.arange(len(pairs)))
        assert res.n_los > 0 and res.n_conflicts > res.n_los
        assert res.tcpa.shape == res.dcpa.shape == res.t_in.shape == res.t_out.shape == (res.n_conflicts,)
    c = collisions(pos, 2000.0)
    s = pair_separation(pos, sh, sv, 2.0)
    for pairs in (c, s.pairs):
        assert len(pairs) > 0 and np.all(pairs[:, 0] < pairs[:, 1])
        assert np.array_equal(np.lexsort((pairs[:, 1], pairs[:, 0])), np.arange(len(pairs)))


@pytest.mark.parametrize("n", [0, 1])
def test_empty_inputs(n):
    pos, vel = np.zeros((n, 3)), np.zeros((n, 3))
    for method in ("auto", "dense", "tree"):
        res = detect(pos, vel, SH, SV, T, method=method)
        assert res.los_pairs.shape == (0, 2) and res.conflict_pairs.shape == (0, 2)
        for a in (res.tcpa, res.dcpa, res.t_in, res.t_out):
            assert a.shape == (0,)
        assert res.n_los == 0 and res.n_conflicts == 0
    assert detect(np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, SH), np.full(n, SV), T).n_los == 0
    assert collisions(pos, 1.0).shape == (0, 2)
    s = pair_separation(pos, SH, SV, 5.0)
    assert s.pairs.shape == (0, 2) and s.norm_sep.shape == (0,)
    assert min_normalised_separation(pos, SH, SV, 3.0) == 3.0


def test_no_conflict_gives_typed_empty_arrays():
    pos = [[0.0, 0.0, 0.0], [1e6, 0.0, 0.0]]
    res = detect(pos, np.zeros((2, 3)), SH, SV, T)
    assert res.conflict_pairs.shape == (0, 2) and res.conflict_pairs.dtype == np.int64
    assert res.tcpa.shape == (0,) and res.tcpa.dtype == np.float64


def test_results_frozen_and_read_only():
    pos = [[-50_000.0, 0.0, 6000.0], [50_000.0, 0.0, 6000.0], [0.0, 0.0, 6000.0]]
    vel = [[250.0, 0.0, 0.0], [-250.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    res = detect(pos, vel, SH, SV, T)
    assert isinstance(res, ConflictResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.tcpa = None  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.tcpa[0] = 1.0
    s = pair_separation(pos, SH, SV, 100.0)
    assert isinstance(s, SeparationResult)
    with pytest.raises(ValueError):
        s.norm_sep[0] = 1.0


def test_input_validation():
    pos, vel = np.zeros((3, 3)), np.zeros((3, 3))
    with pytest.raises(ValueError):
        detect(np.zeros((3, 2)), vel, SH, SV, T)
    with pytest.raises(ValueError):
        detect(pos, np.zeros((2, 3)), SH, SV, T)
    with pytest.raises(ValueError):
        detect(pos, vel, [SH, SH], SV, T)
    with pytest.raises(ValueError):
        detect(pos, vel, SH, 0.0, T)
    for bad_t in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError):
            detect(pos, vel, SH, SV, bad_t)
    with pytest.raises(ValueError):
        detect(np.full((3, 3), np.nan), vel, SH, SV, T)
    with pytest.raises(ValueError):
        detect(pos, vel, SH, SV, T, method="fast")
    with pytest.raises(ValueError):
        collisions(pos, -1.0)
    with pytest.raises(ValueError):
        min_normalised_separation(pos, SH, SV, 0.0)


def test_normalised_frame_not_distorted_by_floor():
    # the paper's frame: speeds ~5e-4 per time unit, zone 0.05. A shallow overtake has
    # |dv|^2 = 1e-8, far below BlueSky's absolute 1e-6 floor, which would shrink tcpa 100x.
    pos = [[0.0, 0.0, 0.0], [0.2, 0.01, 0.0]]
    vel = [[6e-4, 0.0, 0.0], [5e-4, 0.0, 0.0]]  # i catches j at 1e-4 per time unit
    res = detect(pos, vel, 0.05, 0.05, 5000.0)
    k = only_conflict(res)
    assert res.tcpa[k] == pytest.approx(2000.0)
    assert res.dcpa[k] == pytest.approx(0.01)
    assert res.t_in[k] == pytest.approx(2000.0 - np.sqrt(0.05**2 - 0.01**2) / 1e-4)
    blue = detect(pos, vel, 0.05, 0.05, 5000.0, **BLUESKY)
    assert blue.n_conflicts == 0  # floored |dv|^2: tcpa 20, dcpa 0.199 > 0.05, missed


# ----------------------------------------------------------------------------------------
# BlueSky reference data
# ----------------------------------------------------------------------------------------
with DATA.open() as _f:
    _BLUESKY = json.load(_f)


@pytest.mark.parametrize("case", _BLUESKY["cases"], ids=[c["name"] for c in _BLUESKY["cases"]])
@pytest.mark.parametrize("floors", ["default", "bluesky"])
@pytest.mark.parametrize("method", ["dense", "tree"])
def test_agrees_with_bluesky(case, floors, method):
    kw = BLUESKY if floors == "bluesky" else {}
    res = detect(
        case["pos_m"], case["vel_mps"], case["sep_h_m"], case["sep_v_m"], case["lookahead_s"],
        method=method, **kw,
    )
    ref = {(c["i"], c["j"]): c for c in case["conflicts"]}
    got = pairs_of(res.conflict_pairs)
    assert set(got) == set(ref)
    assert pairs_of(res.los_pairs) == sorted(tuple(p) for p in case["los_pairs"])
    assert len(ref) > 0
    for k, key in enumerate(got):
        c = ref[key]
        assert res.tcpa[k] == pytest.approx(c["tcpa"], abs=0.1)
        assert res.dcpa[k] == pytest.approx(c["dcpa"], abs=5.0)
        assert res.t_in[k] == pytest.approx(c["t_los"], abs=0.1)
        assert res.t_out[k] > 0 and res.t_in[k] <= res.t_out[k]


# ----------------------------------------------------------------------------------------
# Pruned paths == dense brute force
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "seed,n,side_nm,per_ac",
    [(0, 60, 40.0, False), (1, 250, 80.0, True), (2, 700, 150.0, False), (3, 900, 60.0, True)],
)
def test_detect_matches_dense_reference(seed, n, side_nm, per_ac):
    rng = np.random.default_rng(seed)
    pos, vel, sh, sv = random_traffic(rng, n, side_nm, per_ac_sep=per_ac)
    vel[: n // 10] = vel[n // 10 : 2 * (n // 10)]  # some equal velocities (|dv| = 0)
    fl = dict(dv2_floor=1e-6, dvs_floor=1e-6)
    ref, ref_los = dense_detect(pos, vel, sh, sv, T, **fl)
    results = [detect(pos, vel, sh, sv, T, method=m, **fl) for m in ("dense", "tree", "auto")]
    assert n <= DENSE_MAX_N or results[2].n_candidates < n * (n - 1) // 2  # auto pruned
    assert len(ref) > 0 and len(ref_los) > 0
    for res in results:
        assert set(pairs_of(res.conflict_pairs)) == set(ref)
        assert set(pairs_of(res.los_pairs)) == ref_los
        exp = np.array([ref[p] for p in pairs_of(res.conflict_pairs)])
        got = np.column_stack([res.tcpa, res.dcpa, res.t_in, res.t_out])
        np.testing.assert_allclose(got, exp, rtol=1e-9, atol=1e-6)
    # the tree and dense paths give bit-identical results
    a, b = results[0], results[1]
    for f in ("los_pairs", "conflict_pairs", "tcpa", "dcpa", "t_in", "t_out"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    # default floors: identical pair sets here (no |dv| between the two floors)
    d = detect(pos, vel, sh, sv, T)
    assert np.array_equal(d.conflict_pairs, a.conflict_pairs) and np.array_equal(d.los_pairs, a.los_pairs)


def test_tree_pruning_is_tight_but_conservative():
    # Head-on pairs at the fleet's top speed whose conflict starts just inside the lookahead
    # (or LoS pairs diverging at top speed): their midpoints are ~R + v_max T apart, the
    # pruning radius. Pairs are 1000 km apart from one another.
    v, k = 250.0, 150
    base = np.repeat(np.arange(k) * 1e6, 2)
    rng = np.random.default_rng(7)
    ang = rng.uniform(0, 2 * np.pi, k)
    t_in = T * (1.0 - rng.uniform(0, 1e-6, k))
    half = (SH + 2 * v * t_in) / 2  # each is this far from the pair's centre
    e = np.column_stack([np.cos(ang), np.sin(ang)])
    pos = np.zeros((2 * k, 3))
    pos[0::2, :2] = -half[:, None] * e
    pos[1::2, :2] = half[:, None] * e
    pos[:, 0] += base
    vel = np.zeros((2 * k, 3))
    vel[0::2, :2] = v * e
    vel[1::2, :2] = -v * e
    diverge = np.arange(k) % 3 == 0  # a third: in LoS now, flying apart
    d = np.flatnonzero(diverge)
    for s_, row in ((-1.0, 2 * d), (1.0, 2 * d + 1)):
        pos[row, :2] = s_ * 0.49 * SH * e[d]
        pos[row, 0] += base[row]
        vel[row, :2] = s_ * v * e[d]
    tree = detect(pos, vel, SH, SV, T, method="tree")
    dense = detect(pos, vel, SH, SV, T, method="dense")
    expect = [(2 * q, 2 * q + 1) for q in range(k)]
    assert pairs_of(tree.conflict_pairs) == pairs_of(dense.conflict_pairs) == expect
    assert pairs_of(tree.los_pairs) == [expect[q] for q in np.flatnonzero(diverge)]
    assert tree.n_candidates == k


def test_tree_pruning_with_a_large_speed_floor():
    # Isolated slow pairs (|v| = 1) with a floor above every |dv|^2 (fictitious relative
    # speed 2.5): the floored formulas must still only report pairs within the pruning
    # radius. Offsets are drawn in the band where the floored model's reach lies.
    rng = np.random.default_rng(11)
    k, vmax = 3000, 1.0
    fl = dict(dv2_floor=2.5**2, dvs_floor=1e-6)
    ang = rng.uniform(0, 2 * np.pi, (3, k))
    dist = SH + rng.uniform(-50.0, 2.5 * T, k)
    pos = np.zeros((2 * k, 3))
    pos[0::2, 0] = np.arange(k) * 1e6
    pos[1::2, 0] = pos[0::2, 0] + dist * np.cos(ang[0])
    pos[1::2, 1] = dist * np.sin(ang[0])
    vel = np.zeros((2 * k, 3))
    vel[0::2, :2] = vmax * np.column_stack([np.cos(ang[1]), np.sin(ang[1])])
    vel[1::2, :2] = vmax * np.column_stack([np.cos(ang[2]), np.sin(ang[2])])
    own = np.column_stack([np.arange(0, 2 * k, 2), np.arange(1, 2 * k, 2)])
    ref, ref_los = dense_detect(pos, vel, SH, SV, T, **fl, pairs=own)
    tree = detect(pos, vel, SH, SV, T, method="tree", **fl)
    assert pairs_of(tree.conflict_pairs) == sorted(ref)
    assert set(pairs_of(tree.los_pairs)) == ref_los
    # the sample reaches the edge: some reported pairs have midpoints ~R + v_max T apart
    p = np.array(sorted(ref))
    mid = pos[:, :2] + vel[:, :2] * T / 2
    sep = np.linalg.norm(mid[p[:, 1]] - mid[p[:, 0]], axis=1)
    assert len(ref) > 100 and sep.max() > SH + 0.8 * vmax * T
    assert np.all(sep <= SH + vmax * T)


@pytest.mark.parametrize("seed,n", [(0, 50), (1, 400), (2, 1500)])
def test_collisions_match_dense(seed, n):
    rng = np.random.default_rng(seed)
    side = 20_000.0 * np.sqrt(n / 1500)
    pos = rng.uniform(0, 1, (n, 3)) * [side, side, 500.0]
    r = rng.uniform(50.0, 300.0, n)
    for radius in (r, 150.0):
        ref = dense_collisions(pos, radius)
        got = collisions(pos, radius)
        assert len(ref) > 0
        assert np.array_equal(got, ref)
    assert collisions(pos, 0.0).shape == (0, 2)


@pytest.mark.parametrize("seed,n,cap", [(0, 40, 3.0), (1, 400, 1.0), (2, 1500, 2.5), (3, 300, np.inf)])
def test_pair_separation_matches_dense(seed, n, cap):
    rng = np.random.default_rng(seed)
    pos, _, sh, sv = random_traffic(rng, n, 30.0 * np.sqrt(n / 100), per_ac_sep=seed % 2 == 1)
    i, j, s = dense_norm_sep(pos, sh, sv)
    m = s < cap
    res = pair_separation(pos, sh, sv, cap)
    assert np.array_equal(res.pairs, np.column_stack([i[m], j[m]]))
    np.testing.assert_allclose(res.norm_sep, s[m], rtol=1e-12)
    expect_min = min(float(s.min()), cap)
    assert min_normalised_separation(pos, sh, sv, cap if np.isfinite(cap) else 1e300) == pytest.approx(
        expect_min
    )
    # consistent with detect's LoS (strict < 1)
    los = pair_separation(pos, sh, sv, 1.0)
    det = detect(pos, np.zeros_like(pos), sh, sv, T)
    assert np.array_equal(los.pairs, det.los_pairs)
    assert np.all(los.norm_sep < 1.0)


def test_los_consistent_at_the_last_bit():
    # isolated pairs whose horizontal distance or |dz| is within a few ulp of the minimum:
    # detect's LoS and pair_separation(..., 1) must agree exactly, pair by pair
    rng = np.random.default_rng(5)
    k = 2000
    ang = rng.uniform(0, 2 * np.pi, k)
    nudge = rng.integers(-3, 4, k) * np.spacing(SH)
    a = np.zeros((k, 3))
    a[:, 0] = np.arange(k) * 1e5
    b = a.copy()
    vertical = np.arange(k) % 2 == 0
    b[~vertical, 0] += (SH + nudge[~vertical]) * np.cos(ang[~vertical])
    b[~vertical, 1] += (SH + nudge[~vertical]) * np.sin(ang[~vertical])
    b[vertical, 2] += SV + rng.integers(-3, 4, vertical.sum()) * np.spacing(SV)
    b[vertical, 0] += rng.uniform(0, SH / 2, vertical.sum())
    pos = np.empty((2 * k, 3))
    pos[0::2], pos[1::2] = a, b
    det = detect(pos, np.zeros_like(pos), SH, SV, T)
    sep = pair_separation(pos, SH, SV, 1.0)
    assert 0 < det.n_los < k
    assert np.array_equal(det.los_pairs, sep.pairs)
    s = normalised_separation(a, b, SH, SV)
    assert np.array_equal(np.flatnonzero(s < 1.0) * 2, det.los_pairs[:, 0])


def test_min_normalised_separation_cap():
    pos = [[0.0, 0.0, 0.0], [10 * SH, 0.0, 0.0], [0.0, 0.0, 5 * SV]]
    assert min_normalised_separation(pos, SH, SV, 2.0) == 2.0
    assert min_normalised_separation(pos, SH, SV, 6.0) == pytest.approx(5.0)
    assert pair_separation(pos, SH, SV, 0.0).n_pairs == 0


def test_normalised_separation_broadcasts():
    a = np.zeros((4, 3))
    b = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -2.0], [6.0, 8.0, 1.0], [0.0, 0.0, 0.0]])
    s = normalised_separation(a, b, 5.0, np.array([1.0, 1.0, 4.0, 1.0]))
    np.testing.assert_allclose(s, [1.0, 2.0, 2.0, 0.0])
    assert normalised_separation(a[0], b[2], 10.0, 1.0).shape == ()


# ----------------------------------------------------------------------------------------
# Property: detect == sampled straight-line motion
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_detect_matches_sampled_motion(seed):
    rng = np.random.default_rng(seed)
    n, dt = 30, 0.1
    pos, vel, sh, sv = random_traffic(rng, n, 25.0, climb_frac=0.5, per_ac_sep=True)
    pos[:, 2] = rng.uniform(6000.0, 7500.0, n)
    res = detect(pos, vel, sh, sv, T)
    i, j = np.triu_indices(n, 1)
    R = np.maximum(sh[i], sh[j])
    H = np.maximum(sv[i], sv[j])
    t = np.arange(0.0, T + dt / 2, dt)  # 3001 samples
    inside = np.zeros((len(i), len(t)), bool)
    for lo in range(0, len(t), 500):  # bounded: 7 chunks
        tt = t[lo : lo + 500]
        rel = (pos[j] - pos[i])[:, None, :] + (vel[j] - vel[i])[:, None, :] * tt[None, :, None]
        inside[:, lo : lo + 500] = (np.hypot(rel[..., 0], rel[..., 1]) < R[:, None]) & (
            np.abs(rel[..., 2]) < H[:, None]
        )
    sampled = {(int(a), int(b)) for a, b in zip(i[inside.any(1)], j[inside.any(1)])}
    detected = pairs_of(res.conflict_pairs)
    assert len(sampled) >= 5
    assert sampled <= set(detected)
    first = {(int(a), int(b)): t[np.argmax(row)] for a, b, row in zip(i, j, inside) if row.any()}
    for k, p in enumerate(detected):
        lo, hi = max(res.t_in[k], 0.0), min(res.t_out[k], T)
        if p not in sampled:  # grazing: shorter than the sampling step
            assert hi - lo < 2 * dt
        else:
            assert first[p] == pytest.approx(lo, abs=dt + 1e-9)


def test_detect_on_candidate_pairs_equals_detect_per_group():
    """``candidates`` = the pairs within each of two groups of points: the results are the
    per-group detections' (bit for bit), in global indices, whatever lies between the groups."""
    from nfair_env.conflicts import detect

    rng = np.random.default_rng(3)
    pos = rng.uniform(-20000, 20000, (10, 3)) * np.array([1, 1, 0.02])
    vel = rng.uniform(-250, 250, (10, 3)) * np.array([1, 1, 0.01])
    groups = [np.arange(0, 6), np.arange(6, 10)]
    ii, jj = zip(*[np.triu_indices(g.size, 1) for g in groups])
    cand = (np.concatenate([g[i] for g, i in zip(groups, ii)]), np.concatenate([g[j] for g, j in zip(groups, jj)]))
    got = detect(pos, vel, 9260.0, 304.8, 300.0, candidates=cand)
    want_pairs, want_tcpa = [], []
    for g in groups:
        r = detect(pos[g], vel[g], 9260.0, 304.8, 300.0)
        want_pairs.append(g[r.conflict_pairs])
        want_tcpa.append(r.tcpa)
    assert got.n_conflicts > 0
    np.testing.assert_array_equal(got.conflict_pairs, np.concatenate(want_pairs))
    np.testing.assert_array_equal(got.tcpa, np.concatenate(want_tcpa))
    with pytest.raises(ValueError, match="candidates"):
        detect(pos, vel, 9260.0, 304.8, 300.0, candidates=(np.array([2]), np.array([1])))
