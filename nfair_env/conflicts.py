"""State-based conflict detection, loss of separation, collisions and normalised separation.

Pure numpy/scipy and vectorised: no Python loop runs over aircraft or pairs. All functions
are unit-agnostic; positions, velocities, separation minima and times must simply be stated
in one consistent system (e.g. m, m/s, s, or the paper's normalised frame).

Conflict detection follows BlueSky's ``StateBased`` detector
(``bluesky/traffic/asas/statebased.py``) in flat Cartesian coordinates. For a pair (i, j),
i < j, with relative horizontal position ``d = p_j - p_i``, relative horizontal velocity
``dv = v_j - v_i`` and the pair's zone ``R = max(sep_h_i, sep_h_j)``,
``H = max(sep_v_i, sep_v_j)``::

    |dv|^2   <- max(|dv|^2, dv2_floor)                  (BlueSky: 1e-6 m^2/s^2)
    tcpa     = -(d . dv) / |dv|^2
    dcpa^2   = | |d|^2 - tcpa^2 |dv|^2 |
    horizontal conflict  iff  dcpa^2 < R^2
    t_in_h, t_out_h = tcpa -/+ sqrt(R^2 - dcpa^2) / |dv|
    dz = z_j - z_i, dvs = vs_j - vs_i
    t_in_v, t_out_v = min, max of (-H - dz) / dvs and (H - dz) / dvs
        (|dvs| < dvs_floor: "level", inside forever iff |dz| < H, never otherwise)
    t_in  = max(t_in_h, t_in_v),  t_out = min(t_out_h, t_out_v)
    conflict  iff  horizontal conflict and t_in <= t_out and t_out > 0 and t_in < lookahead
    LoS       iff  d_h < R and |dz| < H  (strict; d_h = hypot(dx, dy) at t = 0)

A pair in LoS now with a zone it stays in is therefore also a conflict, with ``t_in <= 0``.

Only BlueSky's vertical floor is handled analytically rather than literally: BlueSky
replaces ``|dvs| < 1e-6`` by ``+1e-6`` (flipping the sign of tiny negative rates), which
turns a level pair at exactly ``dz = -H`` into a conflict from t = 0 and gives level pairs
within ``1e-6 * t`` of the zone's edge spurious crossings. Here a pair below the floor is
exactly level.

The floors default to values relative to the problem's own scale (see :func:`detect`), so
that the normalised frame (speeds ~5e-4 per time unit) is not distorted by BlueSky's
absolute ``1e-6``; pass ``dv2_floor=1e-6, dvs_floor=1e-6`` for BlueSky's floors in SI.

For large N nothing of size N x N is built: candidate pairs come from a k-d tree
(``scipy.spatial.cKDTree``) with a provably conservative radius, and the exact tests run on
the candidate pair arrays only.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from .sim.kernels import DENSE_MAX_N as _DENSE_MAX_N
from .sim.kernels import horizontal_cpa, horizontal_distance, in_collision
from .sim.kernels import offset_separation, pair_zone

__all__ = [
    "ConflictResult",
    "BatchConflictResult",
    "detect_batch",
    "COPY_DENSE_MAX_N",
    "SeparationResult",
    "detect",
    "collisions",
    "pair_separation",
    "normalised_separation",
    "min_normalised_separation",
    "BLUESKY_DV2_FLOOR",
    "BLUESKY_DVS_FLOOR",
    "DENSE_MAX_N",
]

#: BlueSky's absolute floor on |dv|^2 (m^2/s^2); only meaningful in SI units.
BLUESKY_DV2_FLOOR = 1e-6
#: BlueSky's absolute floor on |dvs| (m/s); only meaningful in SI units.
BLUESKY_DVS_FLOOR = 1e-6
#: Default relative floor: a relative speed below ``_REL_FLOOR * zone / lookahead`` moves the
#: pair by less than ``_REL_FLOOR`` of its zone over the whole lookahead.
_REL_FLOOR = 1e-7
#: ``method="auto"`` uses the dense upper-triangle path up to this N, the k-d tree above
#: (the package's one dense/sparse threshold, :data:`nfair_env.sim.kernels.DENSE_MAX_N`).
DENSE_MAX_N = _DENSE_MAX_N

# Relative slack added to k-d tree query radii, far above the rounding error of the exact
# tests (a few ulp) and far below anything that would matter for performance.
_RADIUS_SLACK = 1e-6
_EPS = float(np.finfo(np.float64).eps)

_EMPTY_PAIRS = np.zeros((0, 2), dtype=np.int64)
_EMPTY_PAIRS.setflags(write=False)
_EMPTY_F = np.zeros(0, dtype=np.float64)
_EMPTY_F.setflags(write=False)


# ----------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ConflictResult:
    """Output of :func:`detect`. All arrays are read-only.

    Attributes:
        los_pairs: (K, 2) int64, pairs (i, j) with i < j in loss of separation now, rows
            sorted lexicographically.
        conflict_pairs: (M, 2) int64, pairs in conflict within the lookahead (LoS pairs
            that stay in LoS included), i < j, rows sorted lexicographically.
        tcpa: (M,) float64, time to the horizontal closest point of approach (time units;
            negative when it lies in the past).
        dcpa: (M,) float64, horizontal distance at CPA (length units).
        t_in: (M,) float64, time the pair enters the protected zone (<= 0 when already in
            LoS; BlueSky's ``tLOS``).
        t_out: (M,) float64, time the pair leaves the zone (> 0; very large, up to
            ``R / sqrt(dv2_floor)``, when the relative motion never takes it out, e.g.
            equal velocities).
        n_candidates: number of pairs examined after spatial pruning (diagnostic).
    """

    los_pairs: np.ndarray
    conflict_pairs: np.ndarray
    tcpa: np.ndarray
    dcpa: np.ndarray
    t_in: np.ndarray
    t_out: np.ndarray
    n_candidates: int = 0

    @property
    def n_los(self) -> int:
        """Number of pairs in loss of separation."""
        return int(self.los_pairs.shape[0])

    @property
    def n_conflicts(self) -> int:
        """Number of pairs in conflict (LoS pairs included)."""
        return int(self.conflict_pairs.shape[0])


@dataclass(frozen=True, eq=False)
class SeparationResult:
    """Output of :func:`pair_separation`. Arrays are read-only.

    Attributes:
        pairs: (P, 2) int64, pairs (i, j), i < j, rows sorted lexicographically.
        norm_sep: (P,) float64, their normalised separation
            ``max(d_h / S_h, |dz| / S_v)`` (dimensionless; < 1 is a loss of separation).
    """

    pairs: np.ndarray
    norm_sep: np.ndarray

    @property
    def n_pairs(self) -> int:
        """Number of pairs returned."""
        return int(self.pairs.shape[0])


# ----------------------------------------------------------------------------------------
# Input handling
# ----------------------------------------------------------------------------------------
def _as_points(a: object, name: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have {n} rows, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _per_aircraft(value: object, n: int, name: str, allow_zero: bool = False) -> float | np.ndarray:
    """A scalar (returned as float) or an (n,) array (returned as float64 array)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        v = float(arr)
        ok = v >= 0.0 if allow_zero else v > 0.0
        if not (ok and np.isfinite(v)):
            raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {v!r}")
        return v
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    ok = arr >= 0.0 if allow_zero else arr > 0.0
    if n and not (ok.all() and np.isfinite(arr).all()):
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0")
    return arr


def _pair_max(v: float | np.ndarray, i: np.ndarray, j: np.ndarray) -> float | np.ndarray:
    """The pair's (larger) value of a per-aircraft quantity."""
    if isinstance(v, float):
        return v
    return pair_zone(v.take(i), v.take(j))


def _pair_max2(
    v_o: float | np.ndarray, v_n: float | np.ndarray, i: np.ndarray, j: np.ndarray
) -> float | np.ndarray:
    """The pair's (larger) value of a per-aircraft quantity, ownship i and intruder j."""
    if v_o is v_n:
        return _pair_max(v_o, i, j)
    if isinstance(v_o, float) and isinstance(v_n, float):
        return max(v_o, v_n)
    vo = v_o if isinstance(v_o, float) else v_o.take(i)
    vn = v_n if isinstance(v_n, float) else v_n.take(j)
    return np.maximum(vo, vn)


def _vmax(v: float | np.ndarray) -> float:
    return v if isinstance(v, float) else float(v.max())


def _vmin(v: float | np.ndarray) -> float:
    return v if isinstance(v, float) else float(v.min())


def _triu(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Upper-triangle pair indices (i < j), lexicographically sorted, read-only (cached for
    small n, where building them is a noticeable part of a call)."""
    return _triu_cached(n) if n <= 256 else _triu_build(n)


def _triu_build(n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(n, 1)
    i = i.astype(np.int64, copy=False)
    j = j.astype(np.int64, copy=False)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


_triu_cached = lru_cache(maxsize=32)(_triu_build)


def _tree_pairs(pts: np.ndarray, r: float, p: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """All pairs (i < j) of rows of ``pts`` within Minkowski-p distance ``r`` (inclusive)."""
    tree = cKDTree(pts, leafsize=16, compact_nodes=False, balanced_tree=False)
    pairs = tree.query_pairs(r, p=p, output_type="ndarray")
    if pairs.shape[0] == 0:
        return _EMPTY_PAIRS[:, 0], _EMPTY_PAIRS[:, 1]
    pairs = pairs.astype(np.int64, copy=False)
    return pairs[:, 0], pairs[:, 1]


def _sorted_pairs(i: np.ndarray, j: np.ndarray, n: int, presorted: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(K, 2) int64 pairs sorted lexicographically, and the permutation applied (or None)."""
    if i.shape[0] == 0:
        return _EMPTY_PAIRS, None
    order = None
    if not presorted:
        order = np.argsort(i * n + j, kind="stable")
        i = i.take(order)
        j = j.take(order)
    out = np.empty((i.shape[0], 2), dtype=np.int64)
    out[:, 0] = i
    out[:, 1] = j
    out.setflags(write=False)
    return out, order


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


#: ``np.hypot(dx, dy)`` (:func:`nfair_env.sim.kernels.horizontal_distance`): shared by the LoS
#: test of :func:`detect`, :func:`normalised_separation` and the simulator, so that they agree
#: bit for bit (``hypot`` rather than ``sqrt(dx^2 + dy^2)``, which differs in the last bit for
#: ~17% of inputs).
_horizontal_distance = horizontal_distance


# ----------------------------------------------------------------------------------------
# Conflict detection
# ----------------------------------------------------------------------------------------
def detect(
    pos: np.ndarray,
    vel: np.ndarray,
    sep_h: float | np.ndarray,
    sep_v: float | np.ndarray,
    lookahead: float,
    *,
    dv2_floor: float | None = None,
    dvs_floor: float | None = None,
    method: str = "auto",
    candidates: tuple[np.ndarray, np.ndarray] | None = None,
) -> ConflictResult:
    """State-based conflict and loss-of-separation detection (BlueSky ``StateBased``).

    Straight-line extrapolation of the current state; see the module docstring for the
    exact formulas. A pair uses the larger of its two aircraft's zones.

    Args:
        pos: (N, 3) positions x, y, z (length units, e.g. m).
        vel: (N, 3) velocities dx/dt, dy/dt, dz/dt (length / time units, e.g. m/s).
        sep_h: horizontal separation minimum (protected-zone radius), scalar or (N,), > 0.
        sep_v: vertical separation minimum (zone half-height), scalar or (N,), > 0.
        lookahead: look-ahead time (time units, e.g. s), finite and > 0.
        dv2_floor: lower bound applied to |dv|^2 (length^2 / time^2). Default:
            ``(1e-7 * min(sep_h) / lookahead)^2``, i.e. a relative speed that moves a pair
            by 1e-7 of its zone over the lookahead; BlueSky uses ``1e-6`` (m^2/s^2).
        dvs_floor: pairs with |dvs| below this (length / time) are exactly level. Default
            ``1e-7 * min(sep_v) / lookahead``; BlueSky uses ``1e-6`` (m/s).
        method: "auto" (dense for N <= ``DENSE_MAX_N``, else k-d tree), "dense" (all
            N (N - 1) / 2 pairs) or "tree". All give identical results.
        candidates: optional (i, j), two (K,) integer arrays of candidate pairs with
            0 <= i < j < N: only these pairs are tested (``method`` is then unused). For
            points of several independent copies (e.g. the pairs within each copy of a
            batch), where the spatial index over all points would be wasted work; each
            pair's result is bit-identical to a detection over its copy alone.

    Returns:
        A :class:`ConflictResult`; empty arrays have shapes (0, 2) and (0,).

    Raises:
        ValueError: on malformed shapes, non-finite values or non-positive parameters.
    """
    pos = _as_points(pos, "pos")
    n = pos.shape[0]
    vel = _as_points(vel, "vel", n)
    sh = _per_aircraft(sep_h, n, "sep_h")
    sv = _per_aircraft(sep_v, n, "sep_v")
    T = float(lookahead)
    if not (np.isfinite(T) and T > 0.0):
        raise ValueError(f"lookahead must be finite and > 0, got {lookahead!r}")
    if method not in ("auto", "dense", "tree"):
        raise ValueError(f"method must be 'auto', 'dense' or 'tree', got {method!r}")
    if n < 2:
        return ConflictResult(_EMPTY_PAIRS, _EMPTY_PAIRS, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, 0)
    f2 = (_REL_FLOOR * _vmin(sh) / T) ** 2 if dv2_floor is None else float(dv2_floor)
    fv = _REL_FLOOR * _vmin(sv) / T if dvs_floor is None else float(dvs_floor)
    if not (np.isfinite(f2) and f2 > 0.0):
        raise ValueError(f"dv2_floor must be finite and > 0, got {dv2_floor!r}")
    if not (np.isfinite(fv) and fv >= 0.0):
        raise ValueError(f"dvs_floor must be finite and >= 0, got {dvs_floor!r}")

    # Component rows, contiguous: gathers from them are cheaper than from strided columns.
    p = np.ascontiguousarray(pos.T)
    v = np.ascontiguousarray(vel.T)

    dense = candidates is None and (method == "dense" or (method == "auto" and n <= DENSE_MAX_N))
    if candidates is not None:
        i, j = (np.asarray(c, dtype=np.int64).reshape(-1) for c in candidates)
        if i.shape != j.shape or (i.size and (i.min() < 0 or j.max() >= n or np.any(i >= j))):
            raise ValueError(f"candidates must be two equally long integer arrays with 0 <= i < j < {n}")
    elif dense:
        i, j = _triu(n)
    else:
        # Conservative pruning on the midpoints m = p + v T / 2 of the horizontal lookahead
        # segments: a reported pair always has |m_j - m_i| <= R + |dv| T / 2, and
        # |dv| <= |v_i| + |v_j| <= 2 v_max, so a radius R_max + v_max T loses nothing.
        # Proof. With d = p_j - p_i and f = max(|dv|^2, dv2_floor), the formulas are the
        # exact CPA analysis of a relative velocity u with |u|^2 = f and d.u = d.dv (u = dv
        # when not floored; otherwise such a u exists since |d.dv| <= |d| sqrt(f)), and
        # [t_in_h, t_out_h] is exactly where |d + u t| <= R. A conflict has t_in <= t_out,
        # t_out > 0, t_in < T, so [max(t_in, 0), min(t_out, T)] is non-empty and inside
        # [t_in_h, t_out_h]; a LoS pair has |d| < R at t = 0. Either way some t in [0, T]
        # has |d + u t| <= R. For d = 0 the claim is trivial; else along e = d / |d| that
        # gives |(d + dv t).e| = |(d + u t).e| <= R, so |(d + dv T/2).e| <= R + |dv.e| T / 2,
        # while the part across e is |dv_perp| T / 2;
        # hence |d + dv T/2| <= sqrt((R + |dv.e| T/2)^2 + (|dv_perp| T/2)^2) <= R + |dv| T / 2.
        # The tree's test is inclusive; the slack covers rounding (relative, and a few ulp of
        # the coordinates' magnitude).
        sp2 = v[0] * v[0] + v[1] * v[1]
        vmax = float(np.sqrt(sp2.max()))
        half = 0.5 * T
        mid = np.empty((n, 2), dtype=np.float64)
        np.multiply(v[0], half, out=mid[:, 0])
        mid[:, 0] += p[0]
        np.multiply(v[1], half, out=mid[:, 1])
        mid[:, 1] += p[1]
        scale = float(np.abs(mid).max())
        r = (_vmax(sh) + T * vmax) * (1.0 + _RADIUS_SLACK) + 16.0 * _EPS * scale
        i, j = _tree_pairs(mid, r)
    n_cand = int(i.shape[0])
    i, j, li, ci, tcpa, dcpa2, t_in, t_out = _exact_tests(p, v, p, v, i, j, sh, sh, sv, sv, T, f2, fv)

    presorted = dense
    conf_pairs, order = _sorted_pairs(i.take(ci), j.take(ci), n, presorted)
    if order is not None:
        ci = ci.take(order)
    los_pairs, _ = _sorted_pairs(i.take(li), j.take(li), n, presorted)
    if ci.shape[0] == 0:
        return ConflictResult(los_pairs, conf_pairs, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, n_cand)
    return ConflictResult(
        los_pairs=los_pairs,
        conflict_pairs=conf_pairs,
        tcpa=_ro(tcpa.take(ci)),
        dcpa=_ro(np.sqrt(dcpa2.take(ci))),
        t_in=_ro(t_in.take(ci)),
        t_out=_ro(t_out.take(ci)),
        n_candidates=n_cand,
    )


def _take(x: float | np.ndarray, k: np.ndarray) -> float | np.ndarray:
    """``x`` at the pairs ``k``: a scalar stays a scalar."""
    return x if isinstance(x, float) else x.take(k)


def _exact_tests(
    po: np.ndarray,
    vo: np.ndarray,
    pn: np.ndarray,
    vn: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    sh_o: float | np.ndarray,
    sh_n: float | np.ndarray,
    sv_o: float | np.ndarray,
    sv_n: float | np.ndarray,
    T: float | np.ndarray,
    f2: float | np.ndarray,
    fv: float | np.ndarray,
) -> tuple[np.ndarray, ...]:
    """BlueSky's exact LoS and conflict tests on the candidate pairs (ownship i, intruder j).

    The one implementation of the module docstring's formulas, shared by :func:`detect` and
    :func:`detect_batch`. ``po``/``vo`` are the ownships' and ``pn``/``vn`` the intruders'
    (3, N) component rows (the same arrays when both sides see one state); ``sh_*``/``sv_*``
    their zones (scalar or (N,)); ``T``, ``f2``, ``fv`` the lookahead and floors, scalar or
    one per candidate pair.

    Returns:
        (i, j, li, ci, tcpa, dcpa2, t_in, t_out): the candidates left by the vertical
        pre-filter, the indices into them of the LoS pairs and of the conflict pairs, and
        the survivors' tcpa, dcpa^2, t_in, t_out.
    """
    # ---- vertical pre-filter, on all candidates (removes most level pairs) ----
    # With h(t) = dz + dvs t, the set {t : |h(t)| < H} = (t_in_v, t_out_v) meets (0, T) iff
    # the segment h([0, T]) meets (-H, H), i.e. iff |dz + dvs T / 2| < H + |dvs| T / 2
    # (also true for pairs below the level floor that are inside: |dz| < H). This is
    # necessary for a conflict (t_in_v <= t_in < T, t_out_v >= t_out > 0) and for a LoS
    # (|dz| < H). The relative slack dominates the rounding of both this and the exact test
    # (errors are a few ulp of |dz| + |dvs| T <= 3 (H + |dvs| T / 2) near the boundary).
    dz = pn[2].take(j)
    dz -= po[2].take(i)
    dvs = vn[2].take(j)
    dvs -= vo[2].take(i)
    hpz = _pair_max2(sv_o, sv_n, i, j)
    half = 0.5 * T
    reach = np.abs(dvs)
    reach *= half
    zm = dvs * half
    zm += dz
    np.abs(zm, out=zm)
    reach += hpz
    reach *= 1.0 + _RADIUS_SLACK
    keep = np.flatnonzero(zm < reach)
    del zm, reach
    i = i.take(keep)
    j = j.take(keep)
    dz = dz.take(keep)
    dvs = dvs.take(keep)
    hpz = _take(hpz, keep)
    T, f2, fv = _take(T, keep), _take(f2, keep), _take(fv, keep)

    # Exact vertical interval on the survivors. Pairs below the floor get dvs = +/-0, and
    # IEEE division then yields the level answer: (-inf, +inf) when |dz| < H; otherwise
    # an interval with t_in_v = +inf or t_out_v = -inf, or NaN (0 / 0 at |dz| = H), which
    # np.minimum / np.maximum propagate and every later comparison rejects.
    dvs *= np.abs(dvs) >= fv
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = -hpz - dz
        ta /= dvs
        tb = hpz - dz
        tb /= dvs
    tin_v = np.minimum(ta, tb)
    tout_v = np.maximum(ta, tb, out=ta)
    del tb, dvs

    # ---- horizontal CPA on the survivors ----
    dx = pn[0].take(j)
    dx -= po[0].take(i)
    dy = pn[1].take(j)
    dy -= po[1].take(i)
    du = vn[0].take(j)
    du -= vo[0].take(i)
    dw = vn[1].take(j)
    dw -= vo[1].take(i)
    R = _pair_max2(sh_o, sh_n, i, j)
    R2 = R * R
    d2 = dx * dx
    d2 += dy * dy
    # LoS: exact test (the shared hypot) on the few pairs that pass a slack pre-test
    li = np.flatnonzero((d2 < R2 * (1.0 + _RADIUS_SLACK)) & (np.abs(dz) < hpz))
    R_l = _take(R, li)
    li = li.take(np.flatnonzero(_horizontal_distance(dx.take(li), dy.take(li)) < R_l))

    tcpa, dcpa2, dv2 = horizontal_cpa(dx, dy, du, dw, f2)
    del du, dw, dx, dy
    hconf = dcpa2 < R2
    # half-time in the horizontal zone, BlueSky's sqrt(max(0, R^2 - dcpa^2)) / sqrt(|dv|^2)
    dth = np.subtract(R2, dcpa2, out=d2)
    np.maximum(dth, 0.0, out=dth)
    np.sqrt(dth, out=dth)
    dth /= np.sqrt(dv2)
    t_in = np.subtract(tcpa, dth)
    np.maximum(t_in, tin_v, out=t_in)
    t_out = np.add(tcpa, dth, out=dth)
    np.minimum(t_out, tout_v, out=t_out)
    conf = hconf & (t_in <= t_out) & (t_out > 0.0) & (t_in < T)
    return i, j, li, np.flatnonzero(conf), tcpa, dcpa2, t_in, t_out


# ----------------------------------------------------------------------------------------
# Collisions
# ----------------------------------------------------------------------------------------
def collisions(pos: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """Pairs of colliding spheres: 3D centre distance < r_i + r_j (strict).

    Args:
        pos: (N, 3) sphere centres (length units).
        radius: sphere radius, scalar or (N,), >= 0 (length units).

    Returns:
        (K, 2) int64 array of pairs (i, j), i < j, rows sorted lexicographically (read-only).
    """
    pos = _as_points(pos, "pos")
    n = pos.shape[0]
    rad = _per_aircraft(radius, n, "radius", allow_zero=True)
    if n < 2:
        return _EMPTY_PAIRS
    rmax = _vmax(rad)
    if rmax <= 0.0:
        return _EMPTY_PAIRS
    # Conservative: d < r_i + r_j <= 2 r_max; the tree's test is inclusive.
    i, j = _tree_pairs(pos, 2.0 * rmax * (1.0 + _RADIUS_SLACK))
    d = pos.take(j, axis=0)
    d -= pos.take(i, axis=0)
    rr = 2.0 * rad if isinstance(rad, float) else rad.take(i) + rad.take(j)
    k = np.flatnonzero(in_collision(_horizontal_distance(d[:, 0], d[:, 1]), d[:, 2], rr))
    out, _ = _sorted_pairs(i.take(k), j.take(k), n, presorted=False)
    return out


# ----------------------------------------------------------------------------------------
# Normalised separation
# ----------------------------------------------------------------------------------------
def normalised_separation(
    pos_i: np.ndarray, pos_j: np.ndarray, sh: float | np.ndarray, sv: float | np.ndarray
) -> np.ndarray:
    """Elementwise normalised separation ``max(d_h / sh, |dz| / sv)``.

    ``< 1`` exactly when ``d_h < sh`` and ``|dz| < sv`` (for positive finite values IEEE
    division preserves the strict order against 1), i.e. exactly :func:`detect`'s LoS test,
    with which it shares the horizontal-distance computation.

    Args:
        pos_i, pos_j: (..., 3) positions, broadcastable against each other (length units).
        sh, sv: the pair's horizontal and vertical minima (already the larger of the two
            aircraft's values), broadcastable to the result, > 0 (length units).

    Returns:
        (...,) float64 array (dimensionless).
    """
    return offset_separation(np.asarray(pos_j, dtype=np.float64) - np.asarray(pos_i, dtype=np.float64), sh, sv)


def pair_separation(
    pos: np.ndarray,
    sep_h: float | np.ndarray,
    sep_v: float | np.ndarray,
    max_norm_sep: float,
) -> SeparationResult:
    """All pairs with normalised separation below ``max_norm_sep``.

    ``s_ij = max(d_h / S_h, |dz| / S_v)`` with ``S_h = max(sep_h_i, sep_h_j)`` and
    ``S_v = max(sep_v_i, sep_v_j)``; a pair is returned iff ``s_ij < max_norm_sep``
    (strict, so ``max_norm_sep = 1`` returns exactly the LoS pairs of :func:`detect`).

    Args:
        pos: (N, 3) positions (length units).
        sep_h, sep_v: per-aircraft minima, scalar or (N,), > 0 (length units).
        max_norm_sep: threshold (dimensionless). <= 0 returns nothing; +inf returns every
            pair (N (N - 1) / 2 of them: dense, beware of large N).

    Returns:
        A :class:`SeparationResult`, pairs sorted lexicographically.
    """
    pos = _as_points(pos, "pos")
    n = pos.shape[0]
    sh = _per_aircraft(sep_h, n, "sep_h")
    sv = _per_aircraft(sep_v, n, "sep_v")
    c = float(max_norm_sep)
    if np.isnan(c):
        raise ValueError("max_norm_sep must not be NaN")
    if n < 2 or c <= 0.0:
        return SeparationResult(_EMPTY_PAIRS, _EMPTY_F)
    if np.isinf(c):
        i, j = _triu(n)
        presorted = True
    else:
        # s_ij < c implies |dx|, |dy| <= d_h < c S_h <= c Sh_max and
        # |dz| < c S_v <= c Sv_max, i.e. |k dz| < c Sh_max with k = Sh_max / Sv_max: the pair
        # lies within Chebyshev distance c Sh_max in the scaled coordinates (x, y, k z).
        # The slack covers the rounding of k z (relative to |k z|) and of the exact test.
        shm, svm = _vmax(sh), _vmax(sv)
        k = shm / svm
        pts = pos.copy()
        pts[:, 2] *= k
        scale = float(np.abs(pts).max())
        r = c * shm * (1.0 + _RADIUS_SLACK) + 8.0 * _EPS * scale
        i, j = _tree_pairs(pts, r, p=np.inf)
        presorted = False
    S_h = _pair_max(sh, i, j)
    S_v = _pair_max(sv, i, j)
    s = normalised_separation(pos.take(i, axis=0), pos.take(j, axis=0), S_h, S_v)
    k_ = np.flatnonzero(s < c)
    pairs, order = _sorted_pairs(i.take(k_), j.take(k_), n, presorted)
    if order is not None:
        k_ = k_.take(order)
    return SeparationResult(pairs, _ro(s.take(k_)) if k_.shape[0] else _EMPTY_F)


def min_normalised_separation(
    pos: np.ndarray, sep_h: float | np.ndarray, sep_v: float | np.ndarray, cap: float
) -> float:
    """Smallest normalised separation over all pairs, capped.

    Args:
        pos: (N, 3) positions (length units).
        sep_h, sep_v: per-aircraft minima, scalar or (N,), > 0 (length units).
        cap: > 0; only pairs below it are searched (the cost grows with it).

    Returns:
        ``min(min_ij s_ij, cap)``: ``cap`` when no pair is below it (in particular for
        N < 2). A value < 1 means some pair is in loss of separation.
    """
    c = float(cap)
    if not c > 0.0:
        raise ValueError(f"cap must be > 0, got {cap!r}")
    res = pair_separation(pos, sep_h, sep_v, c)
    if res.norm_sep.shape[0] == 0:
        return c
    return float(res.norm_sep.min())


# ----------------------------------------------------------------------------------------
# Batched detection: B independent copies, optional ownship / intruder split
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BatchConflictResult(ConflictResult):
    """Output of :func:`detect_batch`. All arrays are read-only.

    Pairs are flat slot indices ``(b N + i, b N + j)`` of two slots of one copy b; unordered
    (``i < j``, each pair once) or, with ``ordered``, (ownship, intruder) with ``i != j`` (a
    pair seen from both sides appears twice). Rows are sorted lexicographically.

    Attributes:
        n: slots per copy (N).
        ordered: whether the pairs are (ownship, intruder).
        los_pairs: (K, 2) int64, pairs in loss of separation now.
        conflict_pairs: (M, 2) int64, pairs in conflict within the (ownship's) lookahead,
            LoS pairs that stay in LoS included; (0, 2) when detecting LoS only.
        tcpa, dcpa, t_in, t_out: (M,) float64, as in :class:`ConflictResult`.
        n_candidates: pairs examined after spatial pruning (diagnostic).
    """

    n: int = 0
    ordered: bool = False

    @property
    def conflict_copy(self) -> np.ndarray:
        """(M,) int64, the copy b of each conflict pair."""
        return self.conflict_pairs[:, 0] // self.n


def _as_batch_points(a: object, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 3 or (shape is not None and arr.shape[:2] != shape):
        want = "(B, N, 3)" if shape is None else f"{shape + (3,)}"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _batch_mask(a: object, name: str, shape: tuple[int, int]) -> np.ndarray:
    m = np.asarray(a)
    if m.shape != shape or m.dtype != bool:
        raise ValueError(f"{name} must be a bool array of shape {shape}, got {m.dtype} {m.shape}")
    return m.reshape(-1)


def _batch_zone(value: object, shape: tuple[int, int], name: str) -> float | np.ndarray:
    """A scalar (float) or a (B, N) per-slot value, flattened to (B N,); > 0 and finite."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return _per_aircraft(arr, 0, name)
    if arr.shape != shape:
        raise ValueError(f"{name} must be a scalar or have shape {shape}, got {arr.shape}")
    return _per_aircraft(arr.reshape(-1), arr.size, name)


#: :func:`detect_batch` with ``method="auto"`` tests every pair within a copy up to this many
#: slots per copy whatever B, and up to ``DENSE_MAX_N`` while B N (N - 1) / 2 stays within
#: ``DENSE_MAX_N (DENSE_MAX_N - 1) / 2`` pairs; above, a k-d tree over all copies prunes them.
COPY_DENSE_MAX_N = 32


@lru_cache(maxsize=32)
def _copy_pair_index(b: int, n: int, ordered: bool) -> tuple[np.ndarray, np.ndarray]:
    """Flat slot indices of every pair within a copy, lexicographically sorted (read-only):
    i < j, or every i != j when ``ordered``."""
    if ordered:
        ti, tj = np.nonzero(~np.eye(n, dtype=bool))
    else:
        ti, tj = np.triu_indices(n, 1)
    base = (np.arange(b, dtype=np.int64) * n)[:, None]
    gi = (base + ti.astype(np.int64)).reshape(-1)
    gj = (base + tj.astype(np.int64)).reshape(-1)
    gi.setflags(write=False)
    gj.setflags(write=False)
    return gi, gj


def _tree_candidates(
    mo: np.ndarray, mn: np.ndarray, own: np.ndarray, intr: np.ndarray, copy: np.ndarray, r: float, ordered: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pairs within 2D distance ``r`` (inclusive) of one copy, by a k-d tree.

    ``mo``/``mn``: (B N, 2) ownship / intruder points; ``own``/``intr``: flat slot indices of
    the ownships / intruders; ``copy``: (B N,) copy of each slot. The copy is a third tree
    coordinate ``b L`` with ``L > r``, so no pair of two copies is ever within ``r``.
    """
    L = 2.0 * r + 1.0
    one_copy = copy.shape[0] == 0 or copy[-1] == copy[0]  # one copy: a 2D tree (the extra coordinate is constant)
    ext = (lambda m, s: m[s]) if one_copy else (lambda m, s: np.column_stack([m[s], copy[s] * L]))  # noqa: E731
    if not ordered:
        i, j = _tree_pairs(ext(mo, own), r)
        return own.take(i), own.take(j)
    t_o = cKDTree(ext(mo, own), leafsize=16, compact_nodes=False, balanced_tree=False)
    t_n = cKDTree(ext(mn, intr), leafsize=16, compact_nodes=False, balanced_tree=False)
    sdm = t_o.sparse_distance_matrix(t_n, r, output_type="ndarray")
    gi = own.take(sdm["i"].astype(np.int64))
    gj = intr.take(sdm["j"].astype(np.int64))
    k = np.flatnonzero(gi != gj)
    return gi.take(k), gj.take(k)


def detect_batch(
    pos: np.ndarray,
    vel: np.ndarray | None,
    sep_h: float | np.ndarray,
    sep_v: float | np.ndarray,
    lookahead: float | np.ndarray | None = None,
    *,
    active: np.ndarray | None = None,
    ownship: np.ndarray | None = None,
    intruder_pos: np.ndarray | None = None,
    intruder_vel: np.ndarray | None = None,
    ordered: bool | None = None,
    dv2_floor: float | None = None,
    dvs_floor: float | None = None,
    method: str = "auto",
) -> BatchConflictResult:
    """State-based detection over B independent copies of N slots, BlueSky's ``detect(ownship,
    intruder, rpz, hpz, dtlookahead)``.

    Pairs are only ever formed within a copy, and each pair's result is bit-identical to
    :func:`detect` on its copy alone (the same exact tests, :func:`_exact_tests`): nothing of
    one copy moves another's numbers. Without intruder states, ownship mask or per-ownship
    lookahead, the pairs are unordered (``i < j``, as :func:`detect`); otherwise (ownship i,
    intruder j), every ``i != j``: the relative state is ``intruder_pos[j] - pos[i]``,
    ``intruder_vel[j] - vel[i]`` (an ownship's true state against an intruder as broadcast)
    and the pair's conflict test uses the ownship's lookahead. Candidates (``method="auto"``):
    every pair within a copy for N <= ``COPY_DENSE_MAX_N``, or for N <= ``DENSE_MAX_N`` while
    the batch has at most as many pairs as one copy of ``DENSE_MAX_N``; else a k-d tree over
    all copies at once (the copy is a tree coordinate, the pruning radius that of
    :func:`detect`).
    Vectorised: no Python loop over copies, aircraft or pairs.

    Args:
        pos: (B, N, 3) positions (length units).
        vel: (B, N, 3) velocities (length / time), or None: loss of separation only (no
            conflict arrays; ``lookahead`` unused).
        sep_h, sep_v: zone radius and half-height, scalar or (B, N), > 0 (length units); a
            pair uses the larger of its two aircraft's.
        lookahead: scalar, (B,) one per copy or (B, N) one per ownship, finite and > 0 (time
            units). Required with ``vel``.
        active: optional (B, N) bool, the slots that take part (default all).
        ownship: optional (B, N) bool, the active slots that are ownships (default every
            active slot; the intruders are always every active slot). Implies ordered pairs.
        intruder_pos, intruder_vel: optional (B, N, 3) intruder states as seen (e.g. the
            surveillance picture); both or neither. Imply ordered pairs.
        ordered: force ordered pairs (True), or require unordered ones (False: then none of
            the ordered options may be given). Default: as the options imply.
        dv2_floor, dvs_floor: as :func:`detect`. Default: :func:`detect`'s relative floors
            per copy, from the copy's smallest active zone and its (largest ownship's)
            lookahead.
        method: "auto", "dense" or "tree" (identical results).

    Returns:
        A :class:`BatchConflictResult`.

    Raises:
        ValueError: malformed shapes, non-finite values, non-positive parameters, or
            ``ordered=False`` with an option that needs ordered pairs.
    """
    p3 = _as_batch_points(pos, "pos")
    b, n = p3.shape[:2]
    shape = (b, n)
    if method not in ("auto", "dense", "tree"):
        raise ValueError(f"method must be 'auto', 'dense' or 'tree', got {method!r}")
    if (intruder_pos is None) != (intruder_vel is None):
        raise ValueError("intruder_pos and intruder_vel must be given together")
    if intruder_pos is not None and vel is None:
        raise ValueError("intruder_vel needs vel (intruder states are for conflict detection)")
    look = None if lookahead is None else np.asarray(lookahead, dtype=np.float64)
    per_own = look is not None and look.ndim == 2
    implied = intruder_pos is not None or ownship is not None or per_own
    if ordered is False and implied:
        raise ValueError(
            "ordered=False, but intruder states, an ownship mask or per-ownship lookaheads need ordered pairs"
        )
    ordered = bool(implied if ordered is None else ordered)
    act = np.ones(b * n, dtype=bool) if active is None else _batch_mask(active, "active", shape)
    own_m = act if ownship is None else act & _batch_mask(ownship, "ownship", shape)
    sh = _batch_zone(sep_h, shape, "sep_h")
    sv = _batch_zone(sep_v, shape, "sep_v")
    copy = np.arange(b * n, dtype=np.int64) // max(n, 1)
    p = np.ascontiguousarray(p3.reshape(-1, 3).T)
    if vel is None:
        v = None
        pn, vn = p, None
    else:
        v = np.ascontiguousarray(_as_batch_points(vel, "vel", shape).reshape(-1, 3).T)
        if intruder_pos is None:
            pn, vn = p, v
        else:
            pn = np.ascontiguousarray(_as_batch_points(intruder_pos, "intruder_pos", shape).reshape(-1, 3).T)
            vn = np.ascontiguousarray(_as_batch_points(intruder_vel, "intruder_vel", shape).reshape(-1, 3).T)

    # lookahead per slot (ownship) and per copy (the largest of its active ownships)
    if v is not None:
        if look is None:
            raise ValueError("lookahead is required with vel")
        if look.shape not in ((), (b,), shape) or not (np.isfinite(look).all() and (look > 0).all()):
            raise ValueError(f"lookahead must be finite and > 0, a scalar or of shape ({b},) or {shape}, got "
                             f"{look.shape if look.ndim else float(look)!r}")
        if per_own:
            t_slot = look.reshape(-1)
            t_copy = np.max(np.where(own_m, t_slot, -np.inf).reshape(shape), axis=1)
            t_copy = np.where(np.isfinite(t_copy), t_copy, 1.0)
        else:
            t_copy = np.broadcast_to(look, (b,)).astype(np.float64)
            t_slot = None
        t_max = float(t_copy.max()) if b else 1.0

    empty = BatchConflictResult(_EMPTY_PAIRS, _EMPTY_PAIRS, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, 0, n, ordered)
    if n < 2 or not act.any():
        return empty

    # ---- candidates: every pair within a copy, or a k-d tree with the copy as a coordinate ----
    dense = method == "dense" or (method == "auto" and n <= DENSE_MAX_N
                                  and (n <= COPY_DENSE_MAX_N or b * n * (n - 1) <= DENSE_MAX_N * (DENSE_MAX_N - 1)))
    if dense:
        gi, gj = _copy_pair_index(b, n, ordered)
        ok = np.flatnonzero(own_m.take(gi) & act.take(gj))
        gi, gj = gi.take(ok), gj.take(ok)
    else:
        own_i, intr_i = np.flatnonzero(own_m), np.flatnonzero(act)
        if v is None:  # LoS: d_h < R <= R_max
            mo = np.ascontiguousarray(p[:2].T)
            mn = mo if pn is p else np.ascontiguousarray(pn[:2].T)
            r = _vmax(sh) * (1.0 + _RADIUS_SLACK) + 16.0 * _EPS * float(np.abs(mo).max())
        else:  # the midpoint pruning of :func:`detect`, at each copy's lookahead
            assert vn is not None  # given with vel
            half = (0.5 * t_copy).take(copy)
            mo = np.column_stack([p[0] + v[0] * half, p[1] + v[1] * half])
            mn = mo if pn is p else np.column_stack([pn[0] + vn[0] * half, pn[1] + vn[1] * half])
            vmax = float(np.sqrt(max((v[0] ** 2 + v[1] ** 2).max(), (vn[0] ** 2 + vn[1] ** 2).max())))
            scale = max(float(np.abs(mo).max()), float(np.abs(mn).max()))
            r = (_vmax(sh) + t_max * vmax) * (1.0 + _RADIUS_SLACK) + 16.0 * _EPS * scale
        gi, gj = _tree_candidates(mo, mn, own_i, intr_i, copy, r, ordered)  # unsorted: sorted below
    n_cand = int(gi.shape[0])
    if n_cand == 0:
        return BatchConflictResult(_EMPTY_PAIRS, _EMPTY_PAIRS, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, 0, n, ordered)

    if v is None:  # loss of separation only: the exact LoS test of _exact_tests
        d = pn[:, gj] - p[:, gi]
        R = _pair_max2(sh, sh, gi, gj)
        H = _pair_max2(sv, sv, gi, gj)
        li = np.flatnonzero((_horizontal_distance(d[0], d[1]) < R) & (np.abs(d[2]) < H))
        los, _ = _sorted_pairs(gi.take(li), gj.take(li), b * n, presorted=dense)
        return BatchConflictResult(los, _EMPTY_PAIRS, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, n_cand, n, ordered)

    # ---- floors and lookahead per pair (scalars where every copy shares one) ----
    cp = gi // n
    per_copy = lambda x: float(x[0]) if np.all(x == x[0]) else x.take(cp)  # noqa: E731
    T = per_copy(t_copy) if t_slot is None else _uniform_slot(t_slot, gi)
    if dv2_floor is None or dvs_floor is None:  # detect's relative floors, per copy
        zmin = lambda z: np.where(act, np.broadcast_to(z, (b * n,)), np.inf).reshape(shape).min(axis=1)  # noqa: E731
        live = act.reshape(shape).any(axis=1)
        f2c = (_REL_FLOOR * zmin(sh)[live] / t_copy[live]) ** 2
        fvc = _REL_FLOOR * zmin(sv)[live] / t_copy[live]
        rank = np.cumsum(live) - 1  # a copy's row among the live ones
        per_live = lambda x: float(x[0]) if np.all(x == x[0]) else x.take(rank.take(cp))  # noqa: E731
    f2 = per_live(f2c) if dv2_floor is None else float(dv2_floor)
    fv = per_live(fvc) if dvs_floor is None else float(dvs_floor)
    if not (np.isfinite(f2).all() and np.all(f2 > 0.0)):
        raise ValueError(f"dv2_floor must be finite and > 0, got {dv2_floor!r}")
    if not (np.isfinite(fv).all() and np.all(fv >= 0.0)):
        raise ValueError(f"dvs_floor must be finite and >= 0, got {dvs_floor!r}")

    i, j, li, ci, tcpa, dcpa2, t_in, t_out = _exact_tests(p, v, pn, vn, gi, gj, sh, sh, sv, sv, T, f2, fv)
    # dense candidates, hence the survivors, are sorted; the tree's are sorted here (few)
    los, _ = _sorted_pairs(i.take(li), j.take(li), b * n, presorted=dense)
    conf, order = _sorted_pairs(i.take(ci), j.take(ci), b * n, presorted=dense)
    if order is not None:
        ci = ci.take(order)
    if ci.shape[0] == 0:
        return BatchConflictResult(los, conf, _EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_F, n_cand, n, ordered)
    return BatchConflictResult(
        n=n,
        ordered=ordered,
        los_pairs=los,
        conflict_pairs=conf,
        tcpa=_ro(tcpa.take(ci)),
        dcpa=_ro(np.sqrt(dcpa2.take(ci))),
        t_in=_ro(t_in.take(ci)),
        t_out=_ro(t_out.take(ci)),
        n_candidates=n_cand,
    )


def _uniform_slot(t_slot: np.ndarray, gi: np.ndarray) -> float | np.ndarray:
    """The ownships' lookaheads of the pairs: a float where they all share one."""
    t = t_slot.take(gi)
    return float(t[0]) if np.all(t == t[0]) else t
