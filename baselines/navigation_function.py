"""The decentralised dipolar navigation function Phi_i of the seed paper, eq. (2), and its gradients.

Implements NF_SPEC §2 and §3 (the spec lives in the design notes, not in this package):

    Phi_i = N_i / (N_i^k + B_i)^(1/k),   N_i = gamma_i + f(G_i),   B_i = H_i * G_i * beta0_i

with
    gamma_i = |q_i - q_id|^2                                   (goal function, §2.1)
    beta0_i = (R_w - r_i)^2 - |q_i|^2                          (ball workspace centred at 0, §2.2)
    bhat_ij = S(x_ij), x_ij = (|q_i - q_j|^2 - (r_i + r_j)^2) / (d_s^2 - (r_i + r_j)^2),
              S(x) = 1 - (1 - x)^3 on [0, 1), 1 beyond          (finite sensing, C^2 at d_s, §2.3)
    G_i     = prod_j bhat_ij (product form, §2.4a) or the relation-verification form (§2.4b)
    f(G)    = Y (1 - 3 g^2 + 2 g^3), g = G / X, for G <= X, else 0   (cooperation term, §2.5)
    H_i     = eps_nh + p_i^2, p_i = Jhat_id . (q_i - q_id)       (dipolar obstacle, §2.6)

Collision convention (§2.8): where any bhat_ij <= 0 (contact or overlap) or beta0_i <= 0,
Phi_i := 1, every gradient of Phi_i := 0 and ``collided[i]`` is set.

Everything is evaluated in the *normalised frame* (workspace ball of radius ``R_w`` ~ 1 centred
at the origin, vertical axis already scaled by kappa): Phi is not unit-invariant (NF_SPEC §6.2).
:class:`baselines.nf_controller.NFFrame` maps scenario coordinates into that frame.

Cost: neighbours are found with a k-d tree (``scipy.spatial.cKDTree.query_pairs``) for large
N, or by a dense distance matrix for small N; all further work is over the flat ordered pair
list (sorted by i) and padded (N, K) per-aircraft arrays, K = max neighbour count, so N = 1000+
costs what the neighbours cost. There are no Python loops over aircraft or pairs (the RVF
form loops over its <= 8 relation levels only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations

import numpy as np

FORMS = ("product", "rvf")

#: Up to this many aircraft the neighbour pairs come from a dense distance matrix, above it
#: from a k-d tree (they cost about the same at N ~ 10-20).
DENSE_PAIRS_MAX_N = 16

#: Up to this many aircraft (product form) the potential is evaluated over all N x N pairs
#: with no neighbour search (measured crossover with the sparse path: N ~ 15).
DENSE_EVAL_MAX_N = 12

#: The relation-verification form enumerates 2^K - 1 relations over all K = N - 1 others.
RVF_MAX_OTHERS = 8


@dataclass(frozen=True)
class NFParams:
    """Parameters of the navigation function (normalised frame, NF_SPEC §6.1 defaults).

    Attributes:
        k: exponent k of (2), >= 1 and <= 20 (larger overflows nothing but makes Phi flat).
        eps_nh: epsilon_nh > 0 of the dipolar obstacle H = eps_nh + p^2, length^2.
        X: threshold of the cooperation term f, 0 < X < 1 (f = 0 for G > X).
        Y: value f(0) = Y > 0 of the cooperation term, length^2 (like gamma).
        sensing_radius: d_s > 0, centre-to-centre sensing radius, length; it must exceed
            r_i + r_j of every pair (checked at evaluation time).
        workspace_radius: R_w > 0 of the workspace ball centred at the origin, length.
        kappa: vertical scale z_frame = kappa * z / L used when a scenario's coordinates are
            mapped into the frame (NF_SPEC §6.2); ``None`` = automatic (1 for normalised
            scenarios, S_h / S_v for SI ones); must be > 0 when given. :func:`potential` itself
            takes frame coordinates and does not use it.
        form: "product" (default, §2.4a) or "rvf" (relation verification functions, §2.4b).
        lam: lambda > 0 of the RVF (only for form "rvf").
        h: h > 0 of the RVF (only for form "rvf").
    """

    k: float = 4.0
    eps_nh: float = 1e-3
    X: float = 0.3
    Y: float = 0.02
    sensing_radius: float = 0.3
    workspace_radius: float = 1.0
    kappa: float | None = None
    form: str = "product"
    lam: float = 1.0
    h: float = 10.0

    def __post_init__(self) -> None:
        def num(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"NFParams.{name} must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"NFParams.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
            return v

        if not 1.0 <= num("k") <= 20.0:
            raise ValueError(f"NFParams.k must be in [1, 20], got {self.k!r}")
        for name in ("eps_nh", "Y", "sensing_radius", "workspace_radius", "lam", "h"):
            if not num(name) > 0:
                raise ValueError(f"NFParams.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 < num("X") < 1.0:
            raise ValueError(f"NFParams.X must be in (0, 1), got {self.X!r}")
        if self.kappa is not None and not num("kappa") > 0:
            raise ValueError(f"NFParams.kappa must be None or > 0, got {self.kappa!r}")
        if self.form not in FORMS:
            raise ValueError(f"NFParams.form must be one of {FORMS}, got {self.form!r}")


@dataclass(frozen=True)
class Potential:
    """Phi_i and its gradients for every aircraft (normalised frame).

    Attributes:
        phi: (N,) Phi_i in [0, 1] (exactly 1 where collided).
        grad_self: (N, 3) grad_i Phi_i (d Phi_i / d q_i), 1/length.
        pairs: (M, 2) int ordered neighbour pairs (i, j), sorted by i: j is a neighbour of i
            (both (i, j) and (j, i) appear). These are the candidate pairs evaluated; a pair
            given explicitly may lie outside d_s, where its term is exactly 1 with zero
            gradient.
        grad_pairs: (M, 3) grad_j Phi_i for each pair (i, j), 1/length (zero outside d_s).
        collided: (N,) bool, contact/overlap with a neighbour or outside the workspace ball.
        G: (N,) the collision function G_i (0 at contact, 1 with no neighbour in range).
    """

    phi: np.ndarray
    grad_self: np.ndarray
    pairs: np.ndarray
    grad_pairs: np.ndarray
    collided: np.ndarray
    G: np.ndarray


# --------------------------------------------------------------------------------------
# neighbours
# --------------------------------------------------------------------------------------


def neighbour_pairs(positions: np.ndarray, radius: float, method: str = "auto") -> np.ndarray:
    """Ordered pairs (i, j), i != j, with |q_i - q_j| <= radius, sorted by i.

    Args:
        positions: (N, 3) positions, length.
        radius: search radius, length.
        method: "dense" (distance matrix, O(N^2), fast for small N), "kdtree"
            (``cKDTree.query_pairs``), or "auto" (dense for N <= ``DENSE_PAIRS_MAX_N``).

    Returns:
        (M, 2) int64 array; each unordered neighbour pair appears twice. The dense path
        also sorts by j within each i; the k-d tree path does not.
    """
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    if method == "auto":
        method = "dense" if n <= DENSE_PAIRS_MAX_N else "kdtree"
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if method == "dense":
        d = pos[:, None, :] - pos[None, :, :]
        d2 = np.einsum("ijk,ijk->ij", d, d)
        np.fill_diagonal(d2, np.inf)
        i, j = np.nonzero(d2 <= radius * radius)
        return np.stack([i, j], axis=1).astype(np.int64)
    if method != "kdtree":
        raise ValueError(f"method must be 'auto', 'dense' or 'kdtree', got {method!r}")
    from scipy.spatial import cKDTree

    up = cKDTree(pos).query_pairs(radius, output_type="ndarray")
    if up.shape[0] == 0:
        return np.zeros((0, 2), dtype=np.int64)
    both = np.concatenate([up, up[:, ::-1]], axis=0).astype(np.int64)
    return both[np.argsort(both[:, 0], kind="stable")]


# --------------------------------------------------------------------------------------
# the collision function G and dG/dbhat
# --------------------------------------------------------------------------------------


def _segments(pi: np.ndarray, n: int) -> tuple[np.ndarray, int]:
    """Rank of each pair within its (sorted) segment of equal i, and the max segment size."""
    m = pi.shape[0]
    if m == 0:
        return np.zeros(0, dtype=np.int64), 0
    counts = np.bincount(pi, minlength=n)
    starts = np.cumsum(counts) - counts
    rank = np.arange(m) - starts[pi]
    return rank, int(counts.max())


def _product_G(bh: np.ndarray, pi: np.ndarray, rank: np.ndarray, kmax: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """G_i = prod_j bhat_ij and the leave-one-out products dG_i/dbhat_ij, division-free.

    Uses a padded (N, K) array (pad 1) and prefix/suffix cumulative products (NF_SPEC §4.12).
    """
    if kmax == 1:
        G = np.ones(n)
        G[pi] = bh
        return G, np.ones(bh.shape[0])
    pad = np.ones((n, kmax))
    pad[pi, rank] = bh
    pre = np.empty((n, kmax + 1))
    pre[:, 0] = 1.0
    np.multiply.accumulate(pad, 1, out=pre[:, 1:])
    suf = np.empty((n, kmax))
    suf[:, -1] = 1.0
    np.multiply.accumulate(pad[:, :0:-1], 1, out=suf[:, -2::-1])
    loo = pre[:, :-1] * suf
    return pre[:, -1].copy(), loo[pi, rank]


@lru_cache(maxsize=16)
def _relations(K: int) -> tuple[np.ndarray, tuple[tuple[int, int], ...]]:
    """Incidence matrix (R, K) of all nonempty subsets of K slots, sorted by level, and the
    (start, stop) slice of each level."""
    rows: list[np.ndarray] = []
    levels: list[tuple[int, int]] = []
    for lvl in range(1, K + 1):
        start = len(rows)
        for comb in combinations(range(K), lvl):
            r = np.zeros(K)
            r[list(comb)] = 1.0
            rows.append(r)
        levels.append((start, len(rows)))
    return np.array(rows), tuple(levels)


def _loo_prod(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """Leave-one-out products along ``axis`` (division-free prefix/suffix cumprod)."""
    a = np.moveaxis(a, axis, -1)
    pre = np.ones_like(a)
    suf = np.ones_like(a)
    if a.shape[-1] > 1:
        pre[..., 1:] = np.cumprod(a[..., :-1], axis=-1)
        suf[..., :-1] = np.cumprod(a[..., :0:-1], axis=-1)[..., ::-1]
    return np.moveaxis(pre * suf, -1, axis)


def _rvf_dense(B: np.ndarray, lam: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """RVF collision function (NF_SPEC §2.4b) on a dense (N, K) bhat array.

    Relations are all nonempty subsets of the K slots (a fixed list, so G is continuous as
    neighbours enter and leave range: far slots have bhat = 1). Normalised so that G = 1 when
    every bhat = 1. Requires every bhat > 0 (callers mask collided rows with 1).

    Returns:
        (G (N,), dG/dbhat (N, K)).
    """
    n, K = B.shape
    if K == 0:
        return np.ones(n), np.zeros((n, 0))
    A, levels = _relations(K)

    def evaluate(Bm: np.ndarray, need_grad: bool):
        b = Bm @ A.T  # (n, R) relation proximity functions
        Ch = np.empty_like(b)  # C_R^(1/h)
        dCh = np.zeros(b.shape + (K,)) if need_grad else None  # d C_R^(1/h) / d bhat_j
        inv_b = 1.0 / b
        for s, e in levels:
            C = _loo_prod(b[:, s:e], axis=1)
            Ch[:, s:e] = C ** (1.0 / h)
            if need_grad:
                # sum over R' in level, R' != R, j in R' of 1/b_R'
                tot = inv_b[:, s:e] @ A[s:e]  # (n, K)
                sl = tot[:, None, :] - A[None, s:e, :] * inv_b[:, s:e, None]
                dCh[:, s:e, :] = (Ch[:, s:e, None] / h) * sl
        D = b + Ch
        g = b + lam * b / D
        if not need_grad:
            return g
        dg = A[None] * (1.0 + lam / D)[..., None] - (lam * b / D**2)[..., None] * (A[None] + dCh)
        return g, dg

    g, dg = evaluate(B, True)
    g1 = evaluate(np.ones((1, K)), False)
    G1 = float(np.prod(g1))
    G = np.prod(g, axis=1) / G1
    loo = _loo_prod(g, axis=1)  # (n, R)
    dG = np.einsum("nr,nrk->nk", loo, dg) / G1
    return G, dG


# --------------------------------------------------------------------------------------
# the potential
# --------------------------------------------------------------------------------------


class _Pairs:
    """Per-call pair bookkeeping shared by the base evaluation and the stencil (internal).

    Attributes:
        pi, pj: (M,) int, i and j of each ordered pair, sorted by i.
        rank: (M,) position of the pair within i's segment. kmax: largest segment.
        n: aircraft. nb: aircraft per independent block (n, or n / 2 for the stacked stencil).
        rs2: (M,) (r_i + r_j)^2. bs: (M,) d_s^2 - (r_i + r_j)^2 (> 0).
    """

    __slots__ = ("pi", "pj", "rank", "kmax", "rs2", "bs", "n", "nb")

    def __init__(self, pairs: np.ndarray, radii: np.ndarray, params: NFParams, n: int) -> None:
        self.n = n
        self.nb = n  # aircraft per independent block (the RVF's fixed list has nb - 1 others)
        self.pi = np.ascontiguousarray(pairs[:, 0])
        self.pj = np.ascontiguousarray(pairs[:, 1])
        self.rank, self.kmax = _segments(self.pi, n)
        rs = radii.take(self.pi) + radii.take(self.pj)
        self.rs2 = rs * rs
        self.bs = params.sensing_radius**2 - self.rs2
        if self.bs.shape[0] and self.bs.min() <= 0:
            raise ValueError("NFParams.sensing_radius must exceed r_i + r_j for every pair")

    def doubled(self) -> "_Pairs":
        """The same pairs for a stacked (2N) evaluation: copies offset by N."""
        out = object.__new__(_Pairs)
        n = self.n
        out.n = 2 * n
        out.nb = self.nb
        out.pi = np.concatenate((self.pi, self.pi + n))
        out.pj = np.concatenate((self.pj, self.pj + n))
        out.rank = np.concatenate((self.rank, self.rank))
        out.kmax = self.kmax
        out.rs2 = np.concatenate((self.rs2, self.rs2))
        out.bs = np.concatenate((self.bs, self.bs))
        return out


def _quotient(N: np.ndarray, B: np.ndarray, collided: np.ndarray, k: float):
    """Phi = N / (N^k + B)^(1/k) and c = (N^k + B)^(-1/k-1) (NF_SPEC §3.1), with N = B = 1
    substituted on collided aircraft (their Phi is set to 1 by the caller).

    Returns (any collided, N, B, c, phi). base > 0 off collisions: N >= 0 and B > 0 there.
    """
    anyc = bool(collided.any())
    if anyc:
        ok = ~collided
        B = np.where(ok, B, 1.0)
        N = np.where(ok, N, 1.0)
    base = N**k + B
    c = base ** (-1.0 / k - 1.0)
    return anyc, N, B, c, N * base * c


def _evaluate(
    self_pos: np.ndarray,
    nbr_pos: np.ndarray,
    goals: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    radii: np.ndarray,
    params: NFParams,
    pr: _Pairs,
    need_pairs: bool = True,
):
    """Core evaluation. Agent i sits at ``self_pos[i]``; as a neighbour, j sits at ``nbr_pos[j]``.

    The split lets the controller's phi_nh stencil move i by its own new velocity and its
    neighbours by their broadcast velocities in a single call. With ``nbr_pos is self_pos``
    this is the ordinary potential. Written with 1-D component arrays and ufuncs only, since
    at small N the cost is numpy's per-call overhead.

    Args:
        self_pos, nbr_pos, goals: (N, 3). jx, jy: (N,) cos and sin of the goal headings.
        radii: (N,). pr: the candidate pairs.
        need_pairs: also return grad_j Phi_i of every pair.

    Returns:
        phi (N,), grad_self (N, 3), grad_pairs (M, 3) or None, collided (N,), G (N,).
    """
    n = self_pos.shape[0]
    k = params.k
    m = pr.pi.shape[0]

    # goal, workspace, dipolar obstacle
    ex, ey, ez = (self_pos - goals).T
    gamma = ex * ex + ey * ey + ez * ez
    p = ex * jx + ey * jy
    H = params.eps_nh + p * p
    qx, qy, qz = self_pos.T
    rw = params.workspace_radius - radii
    beta0 = rw * rw - (qx * qx + qy * qy + qz * qz)
    collided = beta0 <= 0.0

    if m:
        pi = pr.pi
        d = self_pos.take(pi, 0) - nbr_pos.take(pr.pj, 0)
        dx, dy, dz = d.T
        x = (dx * dx + dy * dy + dz * dz - pr.rs2) / pr.bs
        if x.min() <= 0.0:
            collided[pi[x <= 0.0]] = True
        om = 1.0 - np.minimum(np.maximum(x, 0.0), 1.0)
        om2 = om * om
        bh = 1.0 - om2 * om  # S(x)
        sp = 6.0 * om2 / pr.bs  # S'(x) * 2 / bs: grad_i bhat_ij = sp * delta
        if params.form == "product":
            G, loo = _product_G(bh, pi, pr.rank, pr.kmax, n)
        else:
            nb = pr.nb
            if nb - 1 > RVF_MAX_OTHERS:
                raise ValueError(
                    f"NFParams.form 'rvf' supports at most {RVF_MAX_OTHERS + 1} aircraft (2^(N-1) relations), got {nb}"
                )
            pjb, pib = pr.pj % nb, pi % nb  # slot of j in i's fixed list of the nb - 1 others
            Bd = np.ones((n, max(nb - 1, 0)))
            col = pjb - (pjb > pib)
            Bd[pi, col] = np.where(collided.take(pi), 1.0, bh)  # collided rows are overwritten below
            G, dGd = _rvf_dense(Bd, params.lam, params.h)
            loo = dGd[pi, col]
        wl = loo * sp  # (dG_i/dbhat_ij) * S' * 2/bs
        wx, wy, wz = wl * dx, wl * dy, wl * dz
        Gx = np.bincount(pi, wx, n)
        Gy = np.bincount(pi, wy, n)
        Gz = np.bincount(pi, wz, n)
        # cooperation term
        g = G / params.X
        act = G < params.X
        if act.any():
            f = np.where(act, params.Y * (1.0 - g * g * (3.0 - 2.0 * g)), 0.0)
            fp = np.where(act, (6.0 * params.Y / params.X) * g * (g - 1.0), 0.0)
        else:
            f = fp = None
    else:
        G = np.ones(n)
        f = fp = None

    N = gamma if f is None else gamma + f
    B = H * G * beta0
    anyc, N, B, c, phi = _quotient(N, B, collided, k)
    nk = N / k
    Bc = B * c
    nkc = nk * c
    hb0 = H * beta0
    a = 2.0 * p * G * beta0 * nkc  # coefficient of Jhat_d in (N/k) grad B c
    b = 2.0 * H * G * nkc  # coefficient of -q
    if m:
        cg = (Bc * fp - nkc * hb0) if fp is not None else -nkc * hb0  # coefficient of grad G
        gx = 2.0 * Bc * ex - a * jx + b * qx + cg * Gx
        gy = 2.0 * Bc * ey - a * jy + b * qy + cg * Gy
        gz = 2.0 * Bc * ez + b * qz + cg * Gz
    else:
        gx = 2.0 * Bc * ex - a * jx + b * qx
        gy = 2.0 * Bc * ey - a * jy + b * qy
        gz = 2.0 * Bc * ez + b * qz
    grad_self = np.empty((n, 3))
    grad_self[:, 0] = gx
    grad_self[:, 1] = gy
    grad_self[:, 2] = gz
    if anyc:
        phi[collided] = 1.0
        grad_self[collided] = 0.0

    grad_pairs = None
    if need_pairs:
        grad_pairs = np.empty((m, 3))
        if m:
            cgp = -cg.take(pi)
            if anyc:
                cgp[collided.take(pi)] = 0.0
            grad_pairs[:, 0] = cgp * wx
            grad_pairs[:, 1] = cgp * wy
            grad_pairs[:, 2] = cgp * wz
    return phi, grad_self, grad_pairs, collided, G


def _dense_geometry(radii: np.ndarray, params: NFParams) -> tuple[np.ndarray, np.ndarray]:
    """(N, N) (r_i + r_j)^2 and d_s^2 - (r_i + r_j)^2 for :func:`_evaluate_dense`, with the
    diagonal set to -2 and 1 so that the diagonal's x = (0 + 2) / 1 = 2 (not a neighbour)."""
    n = radii.shape[0]
    rs = radii[:, None] + radii[None, :]
    rs2 = rs * rs
    bs = params.sensing_radius**2 - rs2
    diag = np.arange(n)
    rs2[diag, diag] = -2.0
    bs[diag, diag] = 1.0
    if n > 1 and bs.min() <= 0:
        raise ValueError("NFParams.sensing_radius must exceed r_i + r_j for every pair")
    return rs2, bs


def _evaluate_dense(
    self_pos: np.ndarray,
    nbr_pos: np.ndarray,
    goals: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    radii: np.ndarray,
    params: NFParams,
    geometry: tuple[np.ndarray, np.ndarray] | None = None,
):
    """Product-form evaluation over all N x N pairs, for small N (internal).

    Equal to :func:`_evaluate` with every pair as a candidate: a pair beyond d_s has
    bhat = S(x >= 1) = 1 and zero gradient, so no neighbour search is needed. A leading
    batch axis B evaluates several configurations at once (the phi_nh stencil uses B = 2).

    Args:
        self_pos, nbr_pos: (B, N, 3). goals: (N, 3). jx, jy, radii: (N,).
        geometry: :func:`_dense_geometry` of ``radii`` (computed if None).

    Returns:
        phi (B, N), grad_self (B, N, 3), collided (B, N), G (B, N),
        x (B, N, N) normalised pair distances (diagonal 2), and the pair terms
        (cgp (B, N), w3 (B, N, N, 3)) with grad_j Phi_i = cgp[i] * w3[i, j].
    """
    k = params.k
    rs2, bs = _dense_geometry(radii, params) if geometry is None else geometry
    e = self_pos - goals  # (B, N, 3)
    ex, ey = e[..., 0], e[..., 1]
    gamma = np.add.reduce(e * e, 2)
    p = ex * jx + ey * jy
    H = params.eps_nh + p * p
    rw = params.workspace_radius - radii
    beta0 = rw * rw - np.add.reduce(self_pos * self_pos, 2)

    d = self_pos[:, :, None, :] - nbr_pos[:, None, :, :]  # (B, N, N, 3)
    x = (np.add.reduce(d * d, 3) - rs2) / bs  # diagonal: (0 + 2) / 1 = 2
    collided = (beta0 <= 0.0) | (np.minimum.reduce(x, 2) <= 0.0)
    # x < 0 only on rows of collided aircraft, which are overwritten below: clip at 1 only
    om = 1.0 - np.minimum(x, 1.0)
    om2 = om * om
    bh = 1.0 - om2 * om  # S(x)
    spd = 6.0 * om2 / bs  # S'(x) * 2 / bs
    # leave-one-out products along j (division-free prefix/suffix products)
    nn = bh.shape[2]
    pre = np.empty(bh.shape[:2] + (nn + 1,))
    pre[..., 0] = 1.0
    np.multiply.accumulate(bh, 2, out=pre[..., 1:])
    suf = np.empty(bh.shape)
    suf[..., -1] = 1.0
    if nn > 1:
        np.multiply.accumulate(bh[..., :0:-1], 2, out=suf[..., -2::-1])
    G = pre[..., -1]
    wl = pre[..., :-1] * suf * spd  # (dG_i/dbhat_ij) S'(x_ij) 2 / bs
    w3 = wl[..., None] * d  # (dG_i/dbhat_ij) grad_i bhat_ij, (B, N, N, 3)
    gradG = np.add.reduce(w3, 2)

    N = gamma
    fp = None
    act = G < params.X
    if act.any():
        g = G / params.X
        N = gamma + np.where(act, params.Y * (1.0 - g * g * (3.0 - 2.0 * g)), 0.0)
        fp = np.where(act, (6.0 * params.Y / params.X) * g * (g - 1.0), 0.0)
    GB = G * beta0
    B = H * GB
    anyc, N, B, c, phi = _quotient(N, B, collided, k)
    nkc = N * c / k
    a = 2.0 * p * GB * nkc
    hb = H * beta0 * nkc
    cg = -hb if fp is None else B * c * fp - hb
    # grad = 2 B c e - a Jhat_d + 2 H G nkc q + cg grad G
    grad = (2.0 * B * c)[..., None] * e + (2.0 * H * G * nkc)[..., None] * self_pos + cg[..., None] * gradG
    grad[..., 0] -= a * jx
    grad[..., 1] -= a * jy
    cgp = -cg
    if anyc:
        phi[collided] = 1.0
        grad[collided] = 0.0
        cgp[collided] = 0.0
    return phi, grad, collided, G, x, (cgp, w3)


def goal_axes(goal_headings: np.ndarray) -> np.ndarray:
    """(N,) goal headings (rad) -> (N, 3) horizontal unit vectors Jhat_id = [cos, sin, 0]."""
    gh = np.asarray(goal_headings, dtype=np.float64)
    return np.stack([np.cos(gh), np.sin(gh), np.zeros_like(gh)], axis=-1)


def potential(
    positions: np.ndarray,
    goals: np.ndarray,
    goal_headings: np.ndarray,
    radii: np.ndarray,
    params: NFParams,
    pairs: np.ndarray | None = None,
    method: str = "auto",
) -> Potential:
    """Evaluate Phi_i, grad_i Phi_i and grad_j Phi_i for all aircraft (NF_SPEC §2–§3).

    Args:
        positions: (N, 3) positions q_i in the normalised frame (workspace ball centred at the
            origin), length.
        goals: (N, 3) destinations q_id, length.
        goal_headings: (N,) target headings phi_id, rad.
        radii: (N,) or scalar sphere radii r_i, length.
        params: :class:`NFParams`.
        pairs: optional (M, 2) ordered candidate pairs (i, j) (any order; sorted here). Pairs
            outside d_s are harmless (their term is 1). ``None``: every pair within d_s.
        method: "sparse" (neighbour pairs, then flat pair lists), "dense" (all N x N pairs
            at once, product form only, ignores ``pairs``; no neighbour search) or "auto"
            (dense for the product form without ``pairs`` and N <= ``DENSE_EVAL_MAX_N``).
            Both give the same values up to rounding.

    Returns:
        :class:`Potential`.
    """
    if method not in ("auto", "dense", "sparse"):
        raise ValueError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
    n = pos.shape[0]
    goals = np.asarray(goals, dtype=np.float64).reshape(n, 3)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,))
    gh = np.broadcast_to(np.asarray(goal_headings, dtype=np.float64), (n,))
    jx, jy = np.cos(gh), np.sin(gh)
    dense = method == "dense" or (method == "auto" and pairs is None and n <= DENSE_EVAL_MAX_N)
    if dense and params.form != "product":
        if method == "dense":
            raise ValueError("method 'dense' supports only NFParams.form 'product'")
        dense = False
    if dense:
        phi, gs, col, G, x, (cgp, w3) = _evaluate_dense(pos[None], pos[None], goals, jx, jy, radii, params)
        i, j = np.nonzero(x[0] < 1.0)
        gp = cgp[0].take(i)[:, None] * w3[0, i, j]
        pairs = np.stack([i, j], axis=1).astype(np.int64)
        return Potential(phi=phi[0], grad_self=gs[0], pairs=pairs, grad_pairs=gp, collided=col[0], G=G[0])
    if pairs is None:
        pairs = neighbour_pairs(pos, params.sensing_radius)
    else:
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if pairs.shape[0] and np.any(np.diff(pairs[:, 0]) < 0):
            pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
    pr = _Pairs(pairs, radii, params, n)
    phi, gs, gp, col, G = _evaluate(pos, pos, goals, jx, jy, radii, params, pr)
    return Potential(phi=phi, grad_self=gs, pairs=pairs, grad_pairs=gp, collided=col, G=G)


def potential_time_derivative(pot: Potential, velocities: np.ndarray) -> np.ndarray:
    """dPhi_i/dt due to the others, sum_j grad_j Phi_i . qdot_j (NF_SPEC §3.4).

    Args:
        pot: a :class:`Potential`.
        velocities: (N, 3) velocity estimates of all aircraft (length/time).

    Returns:
        (N,) 1/time.
    """
    n = pot.phi.shape[0]
    if pot.pairs.shape[0] == 0:
        return np.zeros(n)
    v = np.asarray(velocities, dtype=np.float64)
    terms = np.einsum("ij,ij->i", pot.grad_pairs, v[pot.pairs[:, 1]])
    return np.bincount(pot.pairs[:, 0], weights=terms, minlength=n)


__all__ = [
    "NFParams",
    "Potential",
    "potential",
    "potential_time_derivative",
    "neighbour_pairs",
    "goal_axes",
    "FORMS",
    "DENSE_PAIRS_MAX_N",
    "DENSE_EVAL_MAX_N",
    "RVF_MAX_OTHERS",
]
