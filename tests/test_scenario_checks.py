"""The k-d tree contact checks of Scenario (no N x N work) and construction at large N."""

from __future__ import annotations

import time

import numpy as np
import pytest

from nfair_env.scenarios import Workspace, make_scenario
from nfair_env.scenarios.base import first_contact
from nfair_env.scenarios.builder import build_scenario
from nfair_env.units import FL, NM
from nfair_env.validation import InputError


def _dense(pos, radius):
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    c = radius[:, None] + radius[None]
    iu = np.triu_indices(len(pos), 1)
    bad = d[iu] <= c[iu]
    return (int(iu[0][bad][0]), int(iu[1][bad][0])) if bad.any() else None


@pytest.mark.parametrize("equal", [True, False])
def test_first_contact_agrees_with_the_dense_test(equal):
    rng = np.random.default_rng(1)
    hits = 0
    for trial in range(300):  # bounded
        n = int(rng.integers(2, 40))
        pos = rng.uniform(-1, 1, (n, 3))
        radius = np.full(n, rng.uniform(0.01, 0.2)) if equal else rng.uniform(0.005, 0.3, n)
        want = _dense(pos, radius)
        got = first_contact(pos, radius)
        assert (got is None) == (want is None), (trial, got, want)
        if got is not None:
            hits += 1
            i, j, d, c = got
            assert i < j and d <= c and np.isclose(d, np.linalg.norm(pos[i] - pos[j]))
    assert 50 < hits < 290  # both outcomes were exercised


def test_touching_spheres_count_as_contact():
    pos = np.array([[0.0, 0, 0], [0.5, 0, 0]])
    assert first_contact(pos, np.array([0.25, 0.25])) is not None
    assert first_contact(pos, np.array([0.25, 0.2499])) is None


def _grid(n):
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.divmod(np.arange(n), side), axis=-1).astype(float)
    start = np.column_stack([(ij - side / 2) * 12 * NM, np.full(n, 300 * FL)])
    ws = Workspace("cylinder", (0.0, 0.0, 0.0), side * 12 * NM, 100 * FL, 450 * FL)
    return start, start + np.array([6 * NM, 6 * NM, 0.0]), ws


def test_ten_thousand_aircraft_build_fast_and_a_late_contact_is_found():
    start, goal, ws = _grid(10_000)
    t0 = time.perf_counter()
    sc = build_scenario("big", start, goal, "si", ws, 1000)
    elapsed = time.perf_counter() - t0
    assert sc.n_aircraft == 10_000 and elapsed < 1.0, elapsed  # measured ~0.03 s
    bad = start.copy()
    bad[9_999] = bad[5_000] + np.array([100.0, 0, 0])  # 100 m apart: r_i + r_j = 500 ft
    with pytest.raises(InputError, match="aircraft 5000 and 9999 start in collision"):
        build_scenario("big", bad, goal, "si", ws, 1000)
    close_goals = goal.copy()
    close_goals[7] = close_goals[3]
    with pytest.raises(InputError, match="aircraft 3 and 7 have goals closer"):
        build_scenario("big", start, close_goals, "si", ws, 1000)


def test_random_atc_at_ten_thousand_aircraft():
    t0 = time.perf_counter()
    sc = make_scenario("random_atc", np.random.default_rng(0), n_aircraft=10_000)
    assert sc.n_aircraft == 10_000 and time.perf_counter() - t0 < 20  # measured ~0.7 s (draw + checks)
    # the draw's guarantee: every start pair has normalised separation >= 2
    from scipy.spatial import cKDTree

    pairs = cKDTree(sc.start_pos[:, :2]).query_pairs(2 * float(sc.sep_h[0]), output_type="ndarray")
    d = sc.start_pos[pairs[:, 0]] - sc.start_pos[pairs[:, 1]]
    s = np.maximum(np.hypot(d[:, 0], d[:, 1]) / sc.sep_h[0], np.abs(d[:, 2]) / sc.sep_v[0])
    assert s.size == 0 or s.min() >= 2.0


# (seed, n, units, last start, first goal) drawn by the N x N version of random_traffic
RECORDED = [
    (10000, 5, "si", [-54113.5380054656, 20409.231681686368, 9448.8], [-127151.48977259672, -71829.61732354382, 9753.6]),
    (20003, 10, "si", [32852.35490442926, 5872.618751478949, 8534.4], [44438.337048220485, -59144.30717230149, 9753.6]),
    (10000, 5, "normalised", [-0.22189109322222875, 0.5755793011468506, -0.07370100756171227],
     [0.35932835462864937, 0.5380648815292145, -0.1430603088158146]),
]


@pytest.mark.parametrize("seed, n, units, last_start, first_goal", RECORDED)
def test_seeded_draws_unchanged_by_the_grid_index(seed, n, units, last_start, first_goal):
    """The suites' scenarios stay the same: the grid gives the same accept/reject decisions."""
    from nfair_env.scenarios.random_traffic import random_traffic

    sc = random_traffic(np.random.default_rng(seed), n_aircraft=n, units=units)
    np.testing.assert_array_equal(sc.start_pos[-1], last_start)
    np.testing.assert_array_equal(sc.goal_pos[0], first_goal)
