"""The decentralised dipolar navigation function Phi_i of the seed paper, eq. (2), and its gradients.

Implements docs/design/nf.md §2 and §3:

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
at the origin, vertical axis already scaled by kappa): Phi is not unit-invariant (docs/design/nf.md §6.2).
:class:`baselines.nf.frame.NFFrame` maps scenario coordinates into that frame.

Two neighbour layouts share one copy of the algebra (:func:`assemble`):

* **dense blocks**: B independent copies of N slots, every pair within a copy a candidate
  ((..., B, N, N) arrays, the diagonal and inactive slots masked out through the pair
  geometry), no neighbour search; the fastest for small N (``DENSE_EVAL_MAX_N``);
* **sparse pairs**: a flat ordered pair list (sorted by i), found with a dense distance
  matrix for small N or a k-d tree (``scipy.spatial.cKDTree.query_pairs``) for large N, and
  padded (N, K) per-aircraft arrays, K = max neighbour count, so N = 1000+ costs what the
  neighbours cost.

Both compute G_i and grad_i G_i their own way and hand them to :func:`assemble`. There are no
Python loops over aircraft or pairs (the RVF form loops over its <= 8 relation levels only).

Internal API (used by :mod:`baselines.nf.law`; documented and stable within the package,
not a user interface): :class:`Neighbourhood` (``dense`` / ``sparse`` constructors,
``evaluate``, ``dphidt``, ``stacked``, ``pairs``), its result :class:`Evaluation`, and
:func:`assemble`. The public functions :func:`potential`, :func:`potential_time_derivative`,
:func:`neighbour_pairs` and :func:`goal_axes` are built on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations
from typing import NamedTuple

import numpy as np

from .options import FORMS, NFParams

#: Up to this many aircraft the neighbour pairs come from a dense distance matrix, above it
#: from a k-d tree (they cost about the same at N ~ 10-20).
DENSE_PAIRS_MAX_N = 16

#: Up to this many aircraft per copy (product form) the potential is evaluated over all N x N
#: pairs of each copy with no neighbour search (measured crossover with the sparse path: N ~ 15).
DENSE_EVAL_MAX_N = 12

#: The relation-verification form enumerates 2^K - 1 relations over all K = N - 1 others.
RVF_MAX_OTHERS = 8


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

    Uses a padded (N, K) array (pad 1) and prefix/suffix cumulative products (docs/design/nf.md §4.12).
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
    """RVF collision function (docs/design/nf.md §2.4b) on a dense (N, K) bhat array.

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
# axis moves (np.moveaxis costs ~10 us of Python per call; these are plain transposes)
# --------------------------------------------------------------------------------------


#: Up to this many position components (3 x aircraft), :func:`assemble` works on (..., 3)
#: arrays (fewer numpy calls), above it per component (no 3-long inner loops).
_SMALL = 192


@lru_cache(maxsize=None)
def _perm_front(nd: int, keep: int) -> tuple[int, ...]:
    k = nd - 1 - keep
    return (k,) + tuple(range(k)) + tuple(range(k + 1, nd))


@lru_cache(maxsize=None)
def _perm_back(nd: int, first: int) -> tuple[int, ...]:
    return tuple(range(first)) + tuple(range(first + 1, nd)) + (first,)


def _front(a: np.ndarray, keep: int = 0) -> np.ndarray:
    """View of ``a`` with axis ``-1 - keep`` (the last one by default) moved to the front."""
    return a if a.ndim - keep < 2 else a.transpose(_perm_front(a.ndim, keep))


def _back(a: np.ndarray, first: int = 0) -> np.ndarray:
    """View of ``a`` with axis ``first`` moved to the end."""
    return a if a.ndim - first < 2 else a.transpose(_perm_back(a.ndim, first))


# --------------------------------------------------------------------------------------
# the algebra (one copy, both layouts)
# --------------------------------------------------------------------------------------


def _quotient(N: np.ndarray, B: np.ndarray, collided: np.ndarray, k: float):
    """Phi = N / (N^k + B)^(1/k) and c = (N^k + B)^(-1/k-1) (docs/design/nf.md §3.1), with N = B = 1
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


def assemble(
    q: np.ndarray,
    goals: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    rw: np.ndarray,
    G: np.ndarray,
    grad_G: np.ndarray,
    contact: np.ndarray,
    params: NFParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Phi_i and grad_i Phi_i from G_i and grad_i G_i: the algebra of docs/design/nf.md §2.8 and §3.1-§3.3.

    The one place the goal, workspace, dipole and cooperation terms and the quotient rule are
    written; both neighbour layouts of :class:`Neighbourhood` call it. Any aircraft shape A is
    allowed; all arrays broadcast against each other. Written per component (no (..., 3)
    broadcasts, whose 3-long inner loops dominate numpy's cost at large batches).

    Args:
        q: A + (3,) positions q_i, length. goals: A + (3,) destinations q_id, length.
        jx, jy: A cos and sin of the goal headings phi_id.
        rw: A R_w - r_i, length (R_w: the workspace ball's radius).
        G: A the collision function G_i. grad_G: (3,) + A grad_i G_i (component first), 1/length.
        contact: A bool, some bhat_ij <= 0 (contact or overlap).
        params: :class:`NFParams` (k, eps_nh, X, Y).

    Returns:
        (phi A, grad A + (3,), cgp A, collided A): grad_j Phi_i = cgp_i w_ij, where
        w_ij = (dG_i/dbhat_ij) grad_i bhat_ij is the layout's pair vector; collided =
        contact or outside the workspace ball (beta0 <= 0), where phi = 1 and grad = cgp = 0.
    """
    k = params.k
    small = q.size <= _SMALL  # few aircraft: fewer, (..., 3)-wide numpy calls (same arithmetic)
    if small:
        e = q - goals
        ex, ey = e[..., 0], e[..., 1]
        gamma = np.add.reduce(e * e, -1)
        q2 = np.add.reduce(q * q, -1)
    else:
        qc = (q[..., 0], q[..., 1], q[..., 2])
        ec = tuple(qc[i] - goals[..., i] for i in range(3))
        ex, ey, ez = ec
        gamma = ex * ex + ey * ey + ez * ez  # the order of np.add.reduce over the last axis
        q2 = qc[0] * qc[0] + qc[1] * qc[1] + qc[2] * qc[2]
    p = ex * jx + ey * jy
    H = params.eps_nh + p * p
    beta0 = rw * rw - q2
    collided = (beta0 <= 0.0) | contact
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
    a = 2.0 * p * GB * nkc  # coefficient of Jhat_d in (N/k) grad B c
    hb = H * beta0 * nkc
    cg = -hb if fp is None else B * c * fp - hb  # coefficient of grad G
    # grad = 2 B c e - a Jhat_d + 2 H G nkc q + cg grad G
    c2 = 2.0 * B * c
    hq = 2.0 * H * G * nkc
    if small:
        grad = c2[..., None] * e + hq[..., None] * q + cg[..., None] * _back(grad_G)
        grad[..., 0] -= a * jx
        grad[..., 1] -= a * jy
    else:
        grad = np.empty(phi.shape + (3,))
        for i, jc in enumerate((jx, jy, None)):  # the three components
            t = c2 * ec[i]
            t += hq * qc[i]
            t += cg * grad_G[i]
            if jc is not None:
                t -= a * jc
            grad[..., i] = t
    cgp = -cg
    if anyc:
        phi[collided] = 1.0
        grad[collided] = 0.0
        cgp[collided] = 0.0
    return phi, grad, cgp, collided


class Evaluation(NamedTuple):
    """Result of :meth:`Neighbourhood.evaluate` (frame units).

    Shapes: ``A`` is the neighbourhood's aircraft shape (``Neighbourhood.shape``), with the
    leading stack axis S of a stacked evaluation in front when there is one.

    Attributes:
        phi: A, Phi_i. grad: A + (3,), grad_i Phi_i, 1/length.
        collided: A bool. G: A, the collision function.
        cgp: A, coefficient of the pair gradients: grad_j Phi_i = cgp_i w_ij (0 where collided).
        w: the pair vectors w_ij = (dG_i/dbhat_ij) grad_i bhat_ij: dense layout
            (3, N_j, N_i) + L (component, neighbour slot j, own slot i, then the leading axes L
            of A = L + (N,)), sparse layout (M, 3) over the pair list; None when not asked for.
        x: dense layout only: (N_j, N_i) + L normalised pair distances (>= 2 on the diagonal
            and for inactive slots); None otherwise.
    """

    phi: np.ndarray
    grad: np.ndarray
    collided: np.ndarray
    G: np.ndarray
    cgp: np.ndarray
    w: np.ndarray | None
    x: np.ndarray | None


@lru_cache(maxsize=64)
def _off_diagonal(n: int, nblk: int) -> np.ndarray:
    """(N, N) + (1,) * nblk bool, False on the diagonal (read-only, cached)."""
    m = ~np.eye(n, dtype=bool).reshape((n, n) + (1,) * nblk)
    m.setflags(write=False)
    return m


class Neighbourhood:
    """Which aircraft each aircraft sees, and the potential evaluated over them (internal API).

    Two layouts (build with :meth:`dense` or :meth:`sparse`):

    * dense: aircraft shape ``(..., N)`` (e.g. (N,) or (B, N)): every slot of the same block
      (copy) is a candidate neighbour; a pair geometry (r_i + r_j)^2, d_s^2 - (r_i + r_j)^2
      with the diagonal and the inactive slots set to (-2, 1), so their x = |d|^2 + 2 >= 2
      (bhat = 1, zero gradient: exactly no contribution). Product form only. Pair arrays
      are laid out (N_j, N_i) + blocks, neighbour slot first: the products and sums over j
      are then elementwise operations over long contiguous rows, in slot order.
    * sparse: aircraft shape ``(n,)``, an ordered pair list (i, j) sorted by i; ``nb`` slots
      per independent block (the RVF's fixed list of the nb - 1 others is per block).

    Attributes:
        layout: "dense" or "sparse". shape: the aircraft shape.
        pi, pj, rank, kmax, rs2, bs: sparse pair bookkeeping ((M,) arrays; rank: position of the
            pair within i's segment, kmax: the largest segment).
        nb: sparse slots per block.
    """

    __slots__ = ("layout", "shape", "rs2", "bs", "pi", "pj", "rank", "kmax", "nb", "_stacked")

    @classmethod
    def dense(cls, radii: np.ndarray, sensing_radius: np.ndarray | float,
              valid: np.ndarray | None = None) -> "Neighbourhood":
        """Dense blocks.

        Args:
            radii: (..., N) sphere radii r_i, length.
            sensing_radius: d_s, length: a scalar, an array broadcastable to the block shape
                ``(...)`` (one d_s per copy), or ``(..., N)`` (one per aircraft: pair (i, j)
                uses i's, so Phi_i sees the neighbours within its own d_s).
            valid: (..., N) bool, the slots that are aircraft (None: all).

        Raises:
            ValueError: d_s <= r_i + r_j for a valid pair.
        """
        out = object.__new__(cls)
        out.layout = "dense"
        out.shape = radii.shape
        n = radii.shape[-1]
        blk = radii.shape[:-1]
        ds = np.asarray(sensing_radius, dtype=np.float64)
        rT = _front(radii)  # (N,) + blocks
        rs = rT[None] + rT[:, None]  # [j, i] = r_j + r_i
        rs2 = rs * rs
        if ds.ndim and ds.shape == radii.shape:  # per aircraft: [j, i] uses d_s of i
            ds = _front(ds)[None]
        bs = ds**2 - rs2
        off = _off_diagonal(n, len(blk))
        if valid is not None:
            off = off & _front(np.asarray(valid, dtype=bool))[:, None]
        if n > 1 and np.any((bs <= 0.0) & off):
            raise ValueError("NFParams.sensing_radius must exceed r_i + r_j for every pair")
        out.rs2 = np.where(off, rs2, -2.0)
        out.bs = np.where(off, bs, 1.0)
        out.pi = out.pj = out.rank = None
        out.kmax = 0
        out.nb = n
        out._stacked = None
        return out

    @classmethod
    def sparse(cls, pairs: np.ndarray, radii: np.ndarray, sensing_radius: np.ndarray | float,
               nb: int | None = None) -> "Neighbourhood":
        """A flat ordered pair list.

        Args:
            pairs: (M, 2) int ordered pairs (i, j), sorted by i.
            radii: (n,) sphere radii, length.
            sensing_radius: d_s, scalar or (n,) per aircraft (a pair uses i's), length.
            nb: slots per independent block (default n).

        Raises:
            ValueError: d_s <= r_i + r_j for a pair.
        """
        out = object.__new__(cls)
        out.layout = "sparse"
        n = radii.shape[0]
        out.shape = (n,)
        out.nb = n if nb is None else int(nb)
        out.pi = np.ascontiguousarray(pairs[:, 0])
        out.pj = np.ascontiguousarray(pairs[:, 1])
        out.rank, out.kmax = _segments(out.pi, n)
        rs = radii.take(out.pi) + radii.take(out.pj)
        out.rs2 = rs * rs
        ds = np.asarray(sensing_radius, dtype=np.float64)
        if ds.ndim:
            ds = ds.take(out.pi)
        out.bs = ds**2 - out.rs2
        if out.bs.shape[0] and out.bs.min() <= 0:
            raise ValueError("NFParams.sensing_radius must exceed r_i + r_j for every pair")
        out._stacked = None
        return out

    @property
    def n(self) -> int:
        """Aircraft (product of the aircraft shape)."""
        return int(np.prod(self.shape))

    def stacked(self, s: int) -> "Neighbourhood":
        """Sparse layout: the same pairs for an evaluation of ``s`` stacked copies (s n aircraft,
        copy c offset by c n). Dense layouts stack along a leading axis without this."""
        if self._stacked is not None and self._stacked[0] == s:
            return self._stacked[1]
        out = object.__new__(Neighbourhood)
        n = self.shape[0]
        out.layout, out.shape, out.nb, out.kmax = "sparse", (s * n,), self.nb, self.kmax
        off = np.repeat(np.arange(s) * n, self.pi.shape[0])
        out.pi = np.tile(self.pi, s) + off
        out.pj = np.tile(self.pj, s) + off
        out.rank = np.tile(self.rank, s)
        out.rs2 = np.tile(self.rs2, s)
        out.bs = np.tile(self.bs, s)
        out._stacked = None
        self._stacked = (s, out)
        return out

    def evaluate(
        self,
        self_pos: np.ndarray,
        nbr_pos: np.ndarray,
        goals: np.ndarray,
        jx: np.ndarray,
        jy: np.ndarray,
        rw: np.ndarray,
        params: NFParams,
        need_pairs: bool = True,
    ) -> Evaluation:
        """Phi and its gradients. Aircraft i sits at ``self_pos[i]``; as a neighbour, j sits at
        ``nbr_pos[j]`` (the control law's phi_nh stencil moves i by its own new velocity and its
        neighbours by their broadcast velocities in one call; ``nbr_pos is self_pos`` is the
        ordinary potential).

        Args:
            self_pos, nbr_pos: A + (3,) or, stacked, (S,) + A + (3,) positions, length.
            goals: A + (3,). jx, jy: A, cos and sin of the goal headings.
            rw: A, R_w - r_i (R_w the workspace ball's radius), length.
            params: :class:`NFParams`.
            need_pairs: also return the pair vectors ``w``.

        Returns:
            :class:`Evaluation`, leading shape that of ``self_pos[..., 0]``.
        """
        if self.layout == "dense":
            return self._evaluate_dense(self_pos, nbr_pos, goals, jx, jy, rw, params, need_pairs)
        if self_pos.ndim == 3:  # stacked: flatten S copies onto the aircraft axis
            s, n = self_pos.shape[:2]
            t = (s, 1)
            ev = self.stacked(s)._evaluate_sparse(
                self_pos.reshape(s * n, 3), nbr_pos.reshape(s * n, 3), np.tile(goals, t), np.tile(jx, s),
                np.tile(jy, s), np.tile(rw, s), params, need_pairs,
            )
            return Evaluation(ev.phi.reshape(s, n), ev.grad.reshape(s, n, 3), ev.collided.reshape(s, n),
                              ev.G.reshape(s, n), ev.cgp.reshape(s, n), ev.w, None)
        return self._evaluate_sparse(self_pos, nbr_pos, goals, jx, jy, rw, params, need_pairs)

    def _geometry(self, ndim_lead: int) -> tuple[np.ndarray, np.ndarray]:
        """rs2, bs reshaped to broadcast against (N_j, N_i) + L, L with ``ndim_lead`` axes."""
        extra = ndim_lead - (len(self.shape) - 1)
        if extra == 0:
            return self.rs2, self.bs
        shp = self.rs2.shape[:2] + (1,) * extra + self.rs2.shape[2:]
        return self.rs2.reshape(shp), self.bs.reshape(shp)

    def _evaluate_dense(self, self_pos, nbr_pos, goals, jx, jy, rw, params, need_pairs) -> Evaluation:
        if params.form != "product":
            raise ValueError("the dense layout supports only NFParams.form 'product'")
        rs2, bs = self._geometry(self_pos.ndim - 2)
        # pair differences [j, i, ...] = q_i - q_j: few aircraft as one (N_j, N_i) + L + (3,)
        # array (fewer numpy calls), many per component ((N_j, N_i) + L each: long inner loops);
        # the same arithmetic either way
        small = self_pos.size <= _SMALL
        if small:
            d3 = _front(self_pos, 1)[None] - _front(nbr_pos, 1)[:, None]
            x = (np.add.reduce(d3 * d3, -1) - rs2) / bs  # diagonal and inactive: >= 2
        else:
            d = [_front(self_pos[..., c])[None] - _front(nbr_pos[..., c])[:, None] for c in range(3)]
            x = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] - rs2) / bs
        if x.min() <= 0.0:
            contact = _back(np.minimum.reduce(x, 0) <= 0.0)
        else:
            contact = np.zeros(self_pos.shape[:-1], dtype=bool)
        # x < 0 only on rows of collided aircraft, which are overwritten: clip at 1 only
        om = 1.0 - np.minimum(x, 1.0)
        om2 = om * om
        bh = 1.0 - om2 * om  # S(x)
        spd = 6.0 * om2 / bs  # S'(x) * 2 / bs
        # leave-one-out products along j (division-free prefix/suffix products, in slot order)
        nn = bh.shape[0]
        pre = np.empty((nn + 1,) + bh.shape[1:])
        pre[0] = 1.0
        np.multiply.accumulate(bh, 0, out=pre[1:])
        suf = np.empty(bh.shape)
        suf[-1] = 1.0
        if nn > 1:
            np.multiply.accumulate(bh[:0:-1], 0, out=suf[-2::-1])
        G = _back(pre[-1]).copy()
        wl = pre[:-1] * suf * spd  # (dG_i/dbhat_ij) S'(x_ij) 2 / bs
        if small:
            w3v = wl[..., None] * d3  # (dG_i/dbhat_ij) grad_i bhat_ij
            gG = _front(np.add.reduce(w3v, 0))  # sum over j, in slot order; (3, N_i) + L
            w3 = _front(w3v)
        else:
            w3 = np.empty((3,) + wl.shape)
            gG = np.empty((3,) + wl.shape[1:])
            for c in range(3):  # the three components
                np.multiply(wl, d[c], out=w3[c])  # (dG_i/dbhat_ij) grad_i bhat_ij
                np.add.reduce(w3[c], 0, out=gG[c])  # sum over j, in slot order
        grad_G = _back(gG, 1)  # (3,) + A
        phi, grad, cgp, col = assemble(self_pos, goals, jx, jy, rw, G, grad_G, contact, params)
        return Evaluation(phi, grad, col, G, cgp, w3 if need_pairs else None, x)

    def _evaluate_sparse(self, self_pos, nbr_pos, goals, jx, jy, rw, params, need_pairs) -> Evaluation:
        n = self_pos.shape[0]
        m = self.pi.shape[0]
        if not m:
            grad_G = np.zeros((3, n))
            phi, grad, cgp, col = assemble(self_pos, goals, jx, jy, rw, np.ones(n), grad_G, np.zeros(n, dtype=bool),
                                           params)
            return Evaluation(phi, grad, col, np.ones(n), cgp, np.zeros((0, 3)) if need_pairs else None, None)
        pi = self.pi
        d = self_pos.take(pi, 0) - nbr_pos.take(self.pj, 0)
        x = (np.add.reduce(d * d, -1) - self.rs2) / self.bs
        contact = np.zeros(n, dtype=bool)
        if x.min() <= 0.0:
            contact[pi[x <= 0.0]] = True
        om = 1.0 - np.minimum(np.maximum(x, 0.0), 1.0)
        om2 = om * om
        bh = 1.0 - om2 * om  # S(x)
        sp = 6.0 * om2 / self.bs  # S'(x) * 2 / bs: grad_i bhat_ij = sp * delta
        if params.form == "product":
            G, loo = _product_G(bh, pi, self.rank, self.kmax, n)
        else:
            nb = self.nb
            if nb - 1 > RVF_MAX_OTHERS:
                raise ValueError(
                    f"NFParams.form 'rvf' supports at most {RVF_MAX_OTHERS + 1} aircraft (2^(N-1) relations), got {nb}"
                )
            pjb, pib = self.pj % nb, pi % nb  # slot of j in i's fixed list of the nb - 1 others
            Bd = np.ones((n, max(nb - 1, 0)))
            col = pjb - (pjb > pib)
            Bd[pi, col] = np.where(contact.take(pi), 1.0, bh)  # contact rows are overwritten later
            G, dGd = _rvf_dense(Bd, params.lam, params.h)
            loo = dGd[pi, col]
        w = (loo * sp)[:, None] * d  # (dG_i/dbhat_ij) grad_i bhat_ij
        grad_G = np.empty((3, n))
        for c in range(3):  # the three components (bincount is 1-D)
            grad_G[c] = np.bincount(pi, w[:, c], n)
        phi, grad, cgp, col = assemble(self_pos, goals, jx, jy, rw, G, grad_G, contact, params)
        return Evaluation(phi, grad, col, G, cgp, w if need_pairs else None, None)

    def grad_pairs(self, ev: Evaluation) -> np.ndarray:
        """Sparse layout: (M, 3) grad_j Phi_i of every pair (i, j)."""
        return ev.cgp.take(self.pi)[:, None] * ev.w

    def dphidt(self, ev: Evaluation, vel: np.ndarray) -> np.ndarray:
        """dPhi_i/dt due to the others, sum_j grad_j Phi_i . v_j (docs/design/nf.md §3.4).

        Args:
            ev: an unstacked :class:`Evaluation` with ``w``. vel: A + (3,) neighbour velocities.

        Returns:
            A, 1/time.
        """
        if self.layout == "dense":  # sum over j in slot order of w_ij . v_j
            w = ev.w
            t = w[0] * _front(vel[..., 0])[:, None]
            t += w[1] * _front(vel[..., 1])[:, None]
            t += w[2] * _front(vel[..., 2])[:, None]
            return ev.cgp * _back(np.add.reduce(t, 0))
        n = self.shape[0]
        if not self.pi.shape[0]:
            return np.zeros(n)
        return np.bincount(self.pi, np.add.reduce(self.grad_pairs(ev) * vel.take(self.pj, 0), 1), n)

    def pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat candidate pairs over the raveled aircraft and their (r_i + r_j)^2.

        Returns:
            ((M, 2) int64 (i, j): dense layout every valid off-diagonal pair of each block,
            sorted by i then j; sparse layout the list as given), (M,) (r_i + r_j)^2.
        """
        if self.layout == "sparse":
            return np.stack([self.pi, self.pj], axis=1), self.rs2
        n = self.shape[-1]
        rs2 = np.moveaxis(self.rs2.reshape(n, n, -1), -1, 0)  # (blocks, j, i)
        k, j, i = np.nonzero(rs2 != -2.0)  # the mask value (a real (r_i + r_j)^2 is > 0)
        order = np.lexsort((j, i, k))  # by block, then i, then j
        k, j, i = k[order], j[order], i[order]
        return np.stack([k * n + i, k * n + j], axis=1).astype(np.int64), rs2[k, j, i]


def block_pairs(pos: np.ndarray, radius: np.ndarray | float, valid: np.ndarray | None = None) -> np.ndarray:
    """Ordered neighbour pairs within each block (copy), over the raveled slots.

    Args:
        pos: (B, N, 3) positions, length. radius: scalar or (B,) search radius per block.
        valid: (B, N) bool, the slots that are aircraft (None: all).

    Returns:
        (M, 2) int64 flat pairs (b N + i, b N + j), i != j, |q_i - q_j| <= radius_b, both
        valid, sorted by i then j.
    """
    b, n = pos.shape[:2]
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (b,))
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if n <= 4 * DENSE_PAIRS_MAX_N:
        d = pos[:, :, None, :] - pos[:, None, :, :]
        d2 = np.einsum("bijk,bijk->bij", d, d)
        ok = d2 <= (r * r)[:, None, None]
        ok &= ~np.eye(n, dtype=bool)
        if valid is not None:
            ok &= valid[:, :, None] & valid[:, None, :]
        k, i, j = np.nonzero(ok)
        return np.stack([k * n + i, k * n + j], axis=1).astype(np.int64)
    from scipy.spatial import cKDTree

    flat = pos.reshape(b * n, 3).copy()
    if valid is not None:
        keep = np.flatnonzero(valid.ravel())
    else:
        keep = np.arange(b * n)
    span = 2.0 * (np.abs(flat[keep]).max() if keep.size else 0.0) + 4.0 * float(r.max()) + 1.0
    shifted = flat[keep]
    shifted[:, 0] += (keep // n) * span  # blocks far apart: no pair across copies
    up = cKDTree(shifted).query_pairs(float(r.max()) * (1.0 + 1e-9), output_type="ndarray")
    if up.shape[0] == 0:
        return np.zeros((0, 2), dtype=np.int64)
    both = keep[np.concatenate([up, up[:, ::-1]], axis=0)]
    dd = flat[both[:, 0]] - flat[both[:, 1]]
    rb = r[both[:, 0] // n]
    both = both[np.einsum("ij,ij->i", dd, dd) <= rb * rb]
    return both[np.lexsort((both[:, 1], both[:, 0]))].astype(np.int64)


# --------------------------------------------------------------------------------------
# the public functions
# --------------------------------------------------------------------------------------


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
    """Evaluate Phi_i, grad_i Phi_i and grad_j Phi_i for all aircraft (docs/design/nf.md §2–§3).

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
    radii = np.ascontiguousarray(np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,)))
    gh = np.broadcast_to(np.asarray(goal_headings, dtype=np.float64), (n,))
    jx, jy = np.cos(gh), np.sin(gh)
    rw = params.workspace_radius - radii
    dense = method == "dense" or (method == "auto" and pairs is None and n <= DENSE_EVAL_MAX_N)
    if dense and params.form != "product":
        if method == "dense":
            raise ValueError("method 'dense' supports only NFParams.form 'product'")
        dense = False
    if dense:
        nh = Neighbourhood.dense(radii, params.sensing_radius)
        ev = nh.evaluate(pos, pos, goals, jx, jy, rw, params)
        j, i = np.nonzero(ev.x < 1.0)
        order = np.lexsort((j, i))
        i, j = i[order], j[order]
        gp = ev.cgp.take(i)[:, None] * ev.w[:, j, i].T
        pairs = np.stack([i, j], axis=1).astype(np.int64)
        return Potential(phi=ev.phi, grad_self=ev.grad, pairs=pairs, grad_pairs=gp, collided=ev.collided, G=ev.G)
    if pairs is None:
        pairs = neighbour_pairs(pos, params.sensing_radius)
    else:
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if pairs.shape[0] and np.any(np.diff(pairs[:, 0]) < 0):
            pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
    nh = Neighbourhood.sparse(pairs, radii, params.sensing_radius)
    ev = nh.evaluate(pos, pos, goals, jx, jy, rw, params)
    return Potential(phi=ev.phi, grad_self=ev.grad, pairs=pairs, grad_pairs=nh.grad_pairs(ev), collided=ev.collided,
                     G=ev.G)


def potential_time_derivative(pot: Potential, velocities: np.ndarray) -> np.ndarray:
    """dPhi_i/dt due to the others, sum_j grad_j Phi_i . qdot_j (docs/design/nf.md §3.4).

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
