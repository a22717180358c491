"""Tests of the dipolar navigation function (baselines/nf/potential.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.nf.options import NFParams
from baselines.nf.potential import (
    Potential,
    neighbour_pairs,
    potential,
    potential_time_derivative,
)


def _cluster(rng: np.random.Generator, n: int, spread: float = 0.12, min_gap: float = 0.06) -> np.ndarray:
    """n positions in a small cube, every pair farther apart than ``min_gap`` (bounded retries)."""
    for _ in range(1000):
        pos = rng.uniform(-spread, spread, (n, 3))
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(n)
        if d.min() > min_gap:
            return pos
    raise AssertionError("could not place the aircraft")


def _all_pairs(n: int) -> np.ndarray:
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    return np.stack([i, j], axis=1)


def _fd_jacobian(pos, goals, gh, radii, params, h=1e-6):
    """(N, N, 3) central differences d Phi_i / d q_j."""
    n = pos.shape[0]
    pairs = _all_pairs(n)
    fd = np.zeros((n, n, 3))
    for a in range(n):
        for c in range(3):
            pp = pos.copy()
            pp[a, c] += h
            pm = pos.copy()
            pm[a, c] -= h
            fp = potential(pp, goals, gh, radii, params, pairs=pairs).phi
            fm = potential(pm, goals, gh, radii, params, pairs=pairs).phi
            fd[:, a, c] = (fp - fm) / (2 * h)
    return fd


def _analytic_jacobian(pot: Potential, n: int) -> np.ndarray:
    an = np.zeros((n, n, 3))
    an[np.arange(n), np.arange(n)] = pot.grad_self
    an[pot.pairs[:, 0], pot.pairs[:, 1]] = pot.grad_pairs
    return an


# ----------------------------------------------------------------------------- params


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(k=0.5), "k"),
        (dict(eps_nh=0.0), "eps_nh"),
        (dict(X=1.0), "X"),
        (dict(X=0.0), "X"),
        (dict(Y=-1.0), "Y"),
        (dict(sensing_radius=0.0), "sensing_radius"),
        (dict(workspace_radius=-1.0), "workspace_radius"),
        (dict(kappa=0.0), "kappa"),
        (dict(form="sum"), "form"),
        (dict(lam=0.0), "lam"),
        (dict(h=float("nan")), "h"),
    ],
)
def test_params_validation_names_field(kw, field):
    with pytest.raises(ValueError, match=field):
        NFParams(**kw)


def test_params_defaults_match_spec():
    p = NFParams()
    assert (p.k, p.eps_nh, p.X, p.Y, p.sensing_radius, p.workspace_radius) == (4.0, 1e-3, 0.3, 0.02, 0.3, 1.0)
    assert p.form == "product"


# ----------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("form", ["product", "rvf"])
def test_gradients_match_finite_differences(form):
    rng = np.random.default_rng(12 if form == "product" else 13)
    params = NFParams(form=form)
    worst = 0.0
    n_f_active = 0
    for _ in range(8):
        n = 5
        pos = _cluster(rng, n)
        goals = rng.uniform(-0.5, 0.5, (n, 3))
        gh = rng.uniform(-math.pi, math.pi, n)
        radii = np.full(n, 0.025)
        pot = potential(pos, goals, gh, radii, params)
        assert not pot.collided.any()
        n_f_active += int((pot.G < params.X).sum())
        an = _analytic_jacobian(pot, n)
        fd = _fd_jacobian(pos, goals, gh, radii, params)
        worst = max(worst, np.abs(an - fd).max() / np.abs(fd).max())
    assert worst <= 1e-5
    assert n_f_active > 0  # the cooperation term f(G) was exercised


def test_gradients_heterogeneous_radii_and_large_k():
    rng = np.random.default_rng(5)
    params = NFParams(k=8.0, eps_nh=1e-2)
    pos = _cluster(rng, 4, spread=0.15, min_gap=0.09)
    goals = rng.uniform(-0.5, 0.5, (4, 3))
    gh = rng.uniform(-math.pi, math.pi, 4)
    radii = np.array([0.01, 0.02, 0.03, 0.04])
    pot = potential(pos, goals, gh, radii, params)
    an = _analytic_jacobian(pot, 4)
    fd = _fd_jacobian(pos, goals, gh, radii, params)
    assert np.abs(an - fd).max() / np.abs(fd).max() <= 1e-5


# ----------------------------------------------------------------------------- special points


def test_contact_gives_phi_one_and_collided():
    params = NFParams()
    goals = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    gh = np.array([0.0, math.pi])
    for gap in (0.05, 0.049, 0.0):  # exactly touching, overlapping, coincident
        pos = np.array([[0.0, 0.0, 0.0], [gap, 0.0, 0.0]])
        pot = potential(pos, goals, gh, 0.025, params)
        assert pot.collided.all()
        np.testing.assert_array_equal(pot.phi, 1.0)
        np.testing.assert_array_equal(pot.grad_self, 0.0)
        np.testing.assert_array_equal(pot.grad_pairs, 0.0)
    # just apart: not collided and Phi close to 1, gradient finite
    pos = np.array([[0.0, 0.0, 0.0], [0.0500001, 0.0, 0.0]])
    pot = potential(pos, goals, gh, 0.025, params)
    assert not pot.collided.any()
    assert np.all(pot.phi > 0.99) and np.all(np.isfinite(pot.grad_self))


def test_outside_workspace_is_collided():
    params = NFParams()
    pot = potential(np.array([[0.0, 0.0, 0.98]]), np.zeros((1, 3)), 0.0, 0.025, params)
    assert pot.collided[0] and pot.phi[0] == 1.0
    np.testing.assert_array_equal(pot.grad_self, 0.0)


def test_goal_is_the_minimum():
    params = NFParams()
    goal = np.array([[0.2, -0.1, 0.05]])
    pot = potential(goal, goal, 0.3, 0.025, params)
    assert pot.phi[0] == 0.0
    np.testing.assert_array_equal(pot.grad_self, 0.0)
    # Phi and |grad| shrink on the way in
    phis, grads = [], []
    for s in (1e-1, 1e-2, 1e-3, 1e-4):
        q = goal + s * np.array([[0.6, 0.3, -0.2]])
        p = potential(q, goal, 0.3, 0.025, params)
        phis.append(p.phi[0])
        grads.append(np.linalg.norm(p.grad_self[0]))
    assert np.all(np.diff(phis) < 0) and np.all(np.diff(grads) < 0)
    assert phis[-1] < 1e-3 and grads[-1] < 1e-2


def test_no_nan_in_degenerate_configurations():
    params = NFParams()
    ds = params.sensing_radius
    cases = [
        # at the goal with a neighbour in range (f active)
        (np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])),
        # directly above the goal (rho = 0, p = 0): goal at the workspace centre
        (np.array([[0.0, 0.0, 0.2]]), np.array([[0.0, 0.0, 0.0]])),
        # neighbour exactly at the sensing boundary
        (np.array([[0.0, 0.0, 0.0], [ds, 0.0, 0.0]]), np.array([[0.3, 0.3, 0.0], [-0.3, 0.3, 0.0]])),
        # two aircraft sharing a goal, one on it
        (np.array([[0.1, 0.1, 0.0], [0.3, 0.1, 0.0]]), np.array([[0.1, 0.1, 0.0], [0.1, 0.1, 0.0]])),
        # in contact with one and near another
        (np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.1, 0.0]]), np.zeros((3, 3)) + 0.4),
    ]
    for form in ("product", "rvf"):
        p = NFParams(form=form)
        for pos, goals in cases:
            n = pos.shape[0]
            pot = potential(pos, goals, np.zeros(n), 0.025, p)
            for arr in (pot.phi, pot.grad_self, pot.grad_pairs, pot.G):
                assert np.all(np.isfinite(arr))
            assert np.all((pot.phi >= 0) & (pot.phi <= 1))
    # at the boundary the pair term is exactly 1 with zero gradient
    pos, goals = cases[2]
    pot = potential(pos, goals, np.zeros(2), 0.025, params, pairs=_all_pairs(2))
    np.testing.assert_array_equal(pot.G, 1.0)
    np.testing.assert_array_equal(pot.grad_pairs, 0.0)


def test_sensing_boundary_is_smooth():
    params = NFParams()
    goals = np.array([[0.5, 0.2, 0.0], [-0.5, 0.0, 0.1]])
    gh = np.array([0.3, 2.0])
    ds = params.sensing_radius
    out = []
    for d in (ds - 1e-7, ds, ds + 1e-7):
        pos = np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
        out.append(potential(pos, goals, gh, 0.025, params, pairs=_all_pairs(2)))
    # aircraft 0 stays put while aircraft 1 crosses its sensing boundary: C^2, no jump
    assert abs(out[0].phi[0] - out[2].phi[0]) < 1e-12
    assert np.abs(out[0].grad_self[0] - out[2].grad_self[0]).max() < 1e-10
    assert np.abs(out[0].grad_pairs).max() < 1e-10


# ----------------------------------------------------------------------------- sparse = dense


def _reference_dense(pos, goals, gh, radii, params):
    """Independent (N, N) product-form implementation: Phi and d Phi_i / d q_j, (N, N, 3)."""
    n = pos.shape[0]
    k = params.k
    e = pos - goals
    J = np.stack([np.cos(gh), np.sin(gh), np.zeros(n)], 1)
    p = np.sum(e * J, 1)
    H = params.eps_nh + p**2
    gamma = np.sum(e * e, 1)
    beta0 = (params.workspace_radius - radii) ** 2 - np.sum(pos * pos, 1)
    delta = pos[:, None] - pos[None]
    rs2 = (radii[:, None] + radii[None]) ** 2
    x = (np.sum(delta**2, -1) - rs2) / (params.sensing_radius**2 - rs2)
    eye = np.eye(n, dtype=bool)
    x = np.where(eye, 2.0, x)
    bh = np.where(x >= 1, 1.0, 1 - (1 - np.clip(x, 0, 1)) ** 3)
    dS = np.where(x >= 1, 0.0, 3 * (1 - np.clip(x, 0, 1)) ** 2)
    dbh = (dS / (params.sensing_radius**2 - np.where(eye, 0, rs2)))[..., None] * 2 * delta  # grad_i bhat_ij
    G = np.prod(bh, 1)
    loo = np.empty((n, n))
    for j in range(n):  # bounded: n columns
        loo[:, j] = np.prod(np.where(np.arange(n)[None] == j, 1.0, bh), 1)
    gradG_i = np.sum(loo[..., None] * dbh, 1)
    gradG_j = -loo[..., None] * dbh
    g = G / params.X
    f = np.where(G < params.X, params.Y * (1 - 3 * g**2 + 2 * g**3), 0)
    fp = np.where(G < params.X, params.Y / params.X * (-6 * g + 6 * g**2), 0)
    N = gamma + f
    B = H * G * beta0
    c = (N**k + B) ** (-1 / k - 1)
    phi = N / (N**k + B) ** (1 / k)
    gN = 2 * e + fp[:, None] * gradG_i
    gB = (G * beta0 * 2 * p)[:, None] * J + (H * beta0)[:, None] * gradG_i - (2 * H * G)[:, None] * pos
    jac = (gradG_j * (B * fp - N / k * H * beta0)[:, None, None]) * c[:, None, None]
    jac[np.arange(n), np.arange(n)] = (B[:, None] * gN - (N / k)[:, None] * gB) * c[:, None]
    return phi, jac


@pytest.mark.parametrize("n", [8, 60, 250])
def test_sparse_neighbours_equal_dense_computation(n):
    rng = np.random.default_rng(n)
    # spread so that each aircraft has a few neighbours; resample touching ones (bounded)
    pos = rng.uniform(-0.55, 0.55, (n, 3))
    for _ in range(100):
        pr = neighbour_pairs(pos, 0.06)
        if pr.shape[0] == 0:
            break
        bad = np.unique(pr[:, 0])
        pos[bad] = rng.uniform(-0.55, 0.55, (bad.size, 3))
    assert neighbour_pairs(pos, 0.06).shape[0] == 0
    goals = rng.uniform(-0.6, 0.6, (n, 3))
    gh = rng.uniform(-math.pi, math.pi, n)
    radii = rng.uniform(0.01, 0.025, n)
    params = NFParams(sensing_radius=0.2)
    phi_ref, jac_ref = _reference_dense(pos, goals, gh, radii, params)
    for method in ("sparse", "dense", "auto"):
        pot = potential(pos, goals, gh, radii, params, method=method)
        np.testing.assert_allclose(pot.phi, phi_ref, rtol=1e-12, atol=1e-14)
        jac = _analytic_jacobian(pot, n)
        np.testing.assert_allclose(jac, jac_ref, rtol=1e-9, atol=1e-12)
        # the pair list is exactly the neighbours within d_s (ordered both ways, sorted by i)
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        expect = {(i, j) for i, j in zip(*np.nonzero((d < 0.2) & ~np.eye(n, dtype=bool)))}
        assert {tuple(p) for p in pot.pairs.tolist()} == expect
        assert np.all(np.diff(pot.pairs[:, 0]) >= 0)
    if n > 8:
        assert np.mean(np.bincount(pot.pairs[:, 0], minlength=n)) < 0.2 * n  # sparse indeed


def test_kdtree_and_dense_neighbour_search_agree():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-1, 1, (300, 3))
    a = neighbour_pairs(pos, 0.2, "dense")
    b = neighbour_pairs(pos, 0.2, "kdtree")
    assert {tuple(p) for p in a.tolist()} == {tuple(p) for p in b.tolist()}
    assert np.all(np.diff(b[:, 0]) >= 0)
    assert neighbour_pairs(pos[:1], 0.2).shape == (0, 2)


def test_far_aircraft_do_not_contribute():
    params = NFParams()
    pos = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.5, 0.0]])
    goals = np.array([[0.4, 0.0, 0.0], [-0.4, 0.0, 0.0], [0.0, -0.4, 0.0]])
    gh = np.array([0.0, math.pi, -1.0])
    a = potential(pos, goals, gh, 0.025, params)
    pos2 = pos.copy()
    pos2[2] = [0.4, 0.4, 0.3]  # still out of range of aircraft 0
    b = potential(pos2, goals, gh, 0.025, params)
    assert a.phi[0] == b.phi[0]
    np.testing.assert_array_equal(a.grad_self[0], b.grad_self[0])
    assert not np.any(a.pairs[:, 1][a.pairs[:, 0] == 0] == 2)


def test_time_derivative_matches_finite_difference():
    rng = np.random.default_rng(7)
    n = 4
    pos = _cluster(rng, n)
    goals = rng.uniform(-0.5, 0.5, (n, 3))
    gh = rng.uniform(-math.pi, math.pi, n)
    vel = rng.normal(0, 1e-3, (n, 3))
    params = NFParams()
    pot = potential(pos, goals, gh, 0.025, params)
    dt_an = potential_time_derivative(pot, vel)
    h = 1e-3
    # move only the others: Phi_i(t + h) - Phi_i(t - h) with q_i frozen
    fd = np.zeros(n)
    for i in range(n):  # bounded
        vo = vel.copy()
        vo[i] = 0
        fd[i] = (potential(pos + h * vo, goals, gh, 0.025, params).phi[i]
                 - potential(pos - h * vo, goals, gh, 0.025, params).phi[i]) / (2 * h)
    np.testing.assert_allclose(dt_an, fd, rtol=1e-5, atol=1e-12)


def test_rvf_rejects_too_many_aircraft():
    params = NFParams(form="rvf")
    rng = np.random.default_rng(0)
    pos = _cluster(rng, 10, spread=0.3)
    with pytest.raises(ValueError, match="rvf"):
        potential(pos, pos + 0.1, np.zeros(10), 0.025, params)


def test_sensing_radius_must_exceed_contact():
    with pytest.raises(ValueError, match="sensing_radius"):
        potential(np.zeros((2, 3)) + [[0, 0, 0], [0.05, 0, 0]], np.zeros((2, 3)), np.zeros(2), 0.2,
                  NFParams(sensing_radius=0.3))
