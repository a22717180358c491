"""BlueSky 1.1.1's MVP resolution math: pure functions, no memory (see :mod:`baselines.mvp`).

:func:`mvp_pair_dv` is BlueSky's ``MVP.MVP`` for a batch of (ownship, intruder) pairs,
:func:`resolve` its ``MVP.resolve`` on one snapshot; :func:`split_level_pairs` and
:func:`asas_altitude` are the rules of the policy layer (:mod:`baselines.mvp.policy`) on top,
the default one and BlueSky's (``bluesky_compat``) side by side. The formulas are in the
package docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nfair_env.conflicts import ConflictResult, detect
from nfair_env.sim.kernels import pair_zone

__all__ = [
    "MVPResolution",
    "resolve",
    "mvp_pair_dv",
    "mvp_pairs_by_lookahead",
    "ownship_dv",
    "per_aircraft_dv",
    "METHODS",
    "HEAD_ON_DCPA_M",
    "asas_altitude",
    "split_level_pairs",
]

#: Resolution methods: BlueSky's default horizontal one (``RESO MVP``) and 3D (``RMETHH OFF``).
METHODS = ("horizontal", "3d")
#: BlueSky's head-on exception threshold on the horizontal CPA distance, metres.
HEAD_ON_DCPA_M = 10.0
#: Relative floor on the times MVP divides by (x lookahead).
_T_FLOOR_REL = 1e-9
#: BlueSky's timesolveV for aircraft without a conflict pair (s): the #660 quirk (compat only).
_BLUESKY_NO_SOLVE_T = 1e9


# ----------------------------------------------------------------------------------------
# resolve: one snapshot
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MVPResolution:
    """Output of :func:`resolve`. Arrays are read-only.

    Attributes:
        dv: (N, 3) summed resolution velocity change per aircraft (length/time); 0 for
            aircraft without a conflict.
        vel: (N, 3) commanded velocity: ``v + dv`` horizontally, and vertically ``v_z``
            (``method="horizontal"``) or ``v_z + dv_z`` (``"3d"``) (length/time).
        conflict_pairs: (M, 2) int64 conflict pairs (i, j), i < j, sorted lexicographically.
        pair_dv: (M, 3) the pair's MVP vector seen from i (ownship i, intruder j), before
            the vertical halving; aircraft i subtracts it, j subtracts its mirror.
        pair_t_solve_v: (M,) the pair's vertical solve time ``t_V`` (time units).
        t_solve_v: (N,) smallest ``t_V`` over the aircraft's pairs (inf without a conflict).
        in_conflict: (N,) bool, aircraft with at least one conflict pair.
        detection: the :class:`~nfair_env.conflicts.ConflictResult` it was computed from.
        method: "horizontal" or "3d".
    """

    dv: np.ndarray
    vel: np.ndarray
    conflict_pairs: np.ndarray
    pair_dv: np.ndarray
    pair_t_solve_v: np.ndarray
    t_solve_v: np.ndarray
    in_conflict: np.ndarray
    detection: ConflictResult
    method: str

    @property
    def n_conflicts(self) -> int:
        """Number of conflict pairs (unordered)."""
        return int(self.conflict_pairs.shape[0])


def _check_margin(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _floor_time(t: np.ndarray, floor: float) -> np.ndarray:
    """``t`` with |t| raised to at least ``floor`` (sign kept; +floor at exactly 0)."""
    return np.where(np.abs(t) < floor, np.where(t < 0.0, -floor, floor), t)


def mvp_pair_dv(
    d: np.ndarray,
    vrel: np.ndarray,
    tcpa: np.ndarray,
    tlos: np.ndarray,
    rpz: np.ndarray | float,
    hpz: np.ndarray | float,
    lookahead: float,
    head_on_dcpa: float = HEAD_ON_DCPA_M,
) -> tuple[np.ndarray, np.ndarray]:
    """BlueSky's ``MVP.MVP`` for M pairs at once, ownship i and intruder j.

    Args:
        d: (M, 3) relative position p_j - p_i (length units).
        vrel: (M, 3) relative velocity v_j - v_i (length/time).
        tcpa: (M,) time to horizontal CPA from detection (time units).
        tlos: (M,) time to loss of separation from detection (``t_in``; <= 0 in LoS).
        rpz, hpz: the pair's zone radius and half-height, margins included (scalar or (M,)).
        lookahead: the ownship's lookahead (time units).
        head_on_dcpa: the head-on exception threshold and the substituted CPA distance
            (length units; BlueSky: 10 m).

    Returns:
        (dv_pair (M, 3) in length/time, t_solve_v (M,) in time units). Aircraft i applies
        ``-(dv_x, dv_y, dv_z / 2)``.
    """
    d = np.asarray(d, dtype=np.float64)
    vrel = np.asarray(vrel, dtype=np.float64)
    tfloor = _T_FLOOR_REL * float(lookahead)
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    dist = np.hypot(dx, dy)
    cx = dx + vrel[:, 0] * tcpa
    cy = dy + vrel[:, 1] * tcpa
    dabs = np.hypot(cx, cy)
    i_h = rpz - dabs
    # head-on exception: a 10 m CPA vector perpendicular to the relative position
    head = dabs <= head_on_dcpa
    if head.any():
        has_d = dist > 0.0
        safe = np.where(has_d, dist, 1.0)
        ux = np.where(has_d, dx / safe, 1.0)
        uy = np.where(has_d, dy / safe, 0.0)
        cx = np.where(head, uy * head_on_dcpa, cx)
        cy = np.where(head, -ux * head_on_dcpa, cy)
        dabs = np.where(head, head_on_dcpa, dabs)
    # intruder outside the zone: BlueSky's extra factor so the solution does not graze it
    outside = (rpz < dist) & (dabs < dist)
    safe_dist = np.where(outside, dist, 1.0)
    with np.errstate(invalid="ignore"):
        err = np.cos(
            np.arcsin(np.where(outside, rpz / safe_dist, 0.0)) - np.arcsin(np.where(outside, dabs / safe_dist, 0.0))
        )
    mag = np.where(outside, rpz / np.where(outside, err, 1.0) - dabs, i_h)
    scale = mag / (np.abs(_floor_time(tcpa, tfloor)) * dabs)
    out = np.empty((d.shape[0], 3))
    np.multiply(scale, cx, out=out[:, 0])
    np.multiply(scale, cy, out=out[:, 1])
    # vertical
    vz = vrel[:, 2]
    level = vz == 0.0
    adz = np.abs(dz)
    i_v = np.where(level, hpz - adz, hpz)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_v = np.where(level, tlos, adz / np.abs(vz))
    long = t_v > lookahead
    t_v = np.where(long, tlos, t_v)
    i_v = np.where(long, hpz, i_v)
    t_v = _floor_time(t_v, tfloor)
    out[:, 2] = np.where(level, i_v / t_v, i_v / t_v * -np.sign(vz))
    return out, t_v


def per_aircraft_dv(
    n: int, i: np.ndarray, j: np.ndarray, pair_dv: np.ndarray, pair_tv: np.ndarray, level: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Sum the pairs' vectors per aircraft: (dv (n, 3), t_solve_v (n,), inf where none).

    Aircraft i subtracts ``(h, v / 2)``; j subtracts the mirror ``(-h, v' / 2)`` with
    ``v' = v`` for level pairs and ``-v`` otherwise (ownship j sees ``-d``, ``-v_rel``).
    """
    dv = np.zeros((n, 3))
    if i.shape[0] == 0:
        return dv, np.full(n, np.inf)
    idx = np.concatenate([i, j])
    h = pair_dv[:, :2]
    vz_half = 0.5 * pair_dv[:, 2]
    vz_j = np.where(level, vz_half, -vz_half)
    dv[:, 0] = np.bincount(idx, np.concatenate([-h[:, 0], h[:, 0]]), minlength=n)
    dv[:, 1] = np.bincount(idx, np.concatenate([-h[:, 1], h[:, 1]]), minlength=n)
    dv[:, 2] = np.bincount(idx, np.concatenate([-vz_half, -vz_j]), minlength=n)
    tv = np.full(n, np.inf)
    np.minimum.at(tv, idx, np.concatenate([pair_tv, pair_tv]))
    return dv, tv


def ownship_dv(n: int, i: np.ndarray, pair_dv: np.ndarray, pair_tv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (each seen from its ownship i): i subtracts ``(h, v / 2)`` of each of its pairs.

    The same share :func:`per_aircraft_dv` gives aircraft i of an unordered pair (and, for a
    pair seen alike from both sides, the mirror share to j through the pair (j, i)).

    Returns:
        (dv (n, 3), t_solve_v (n,), inf where none).
    """
    dv = np.zeros((n, 3))
    tv = np.full(n, np.inf)
    if i.shape[0] == 0:
        return dv, tv
    dv[:, 0] = -np.bincount(i, pair_dv[:, 0], minlength=n)
    dv[:, 1] = -np.bincount(i, pair_dv[:, 1], minlength=n)
    dv[:, 2] = -np.bincount(i, 0.5 * pair_dv[:, 2], minlength=n)
    np.minimum.at(tv, i, pair_tv)
    return dv, tv


def _ro(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def resolve(
    pos: np.ndarray,
    vel: np.ndarray,
    sep_h: float | np.ndarray,
    sep_v: float | np.ndarray,
    lookahead: float,
    *,
    method: str = "horizontal",
    margin_h: float = 1.05,
    margin_v: float = 1.05,
    head_on_dcpa: float = HEAD_ON_DCPA_M,
    dv2_floor: float | None = None,
    dvs_floor: float | None = None,
) -> MVPResolution:
    """MVP resolution of the current conflicts (BlueSky 1.1.1's ``MVP.resolve``, one snapshot).

    Detection is :func:`nfair_env.conflicts.detect` (k-d tree pruning above
    ``DENSE_MAX_N``; nothing N x N is built); the MVP formulas (module docstring) run on the
    conflict pairs only, vectorised.

    Args:
        pos: (N, 3) positions x, y, z (length units, e.g. m).
        vel: (N, 3) velocities (length/time, e.g. m/s).
        sep_h, sep_v: protected-zone radius and half-height, scalar or (N,) (a pair uses the
            larger of its two aircraft's zones), > 0 (length units).
        lookahead: detection lookahead, > 0 (time units).
        method: "horizontal" (new track and speed, vertical speed unchanged) or "3d".
        margin_h, margin_v: BlueSky's resolution factors ``resofach`` / ``resofacv`` (> 0;
            BlueSky ships 1.05).
        head_on_dcpa: head-on exception threshold (length units; BlueSky's 10 m in SI).
        dv2_floor, dvs_floor: passed to :func:`~nfair_env.conflicts.detect` (``1e-6`` each for
            BlueSky's absolute floors in SI; default: detect's relative floors).

    Returns:
        An :class:`MVPResolution`.

    Raises:
        ValueError: malformed inputs (as :func:`detect`), unknown ``method``, margins <= 0.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    mh = _check_margin("margin_h", margin_h)
    mv = _check_margin("margin_v", margin_v)
    hod = _check_margin("head_on_dcpa", head_on_dcpa)
    det = detect(pos, vel, sep_h, sep_v, lookahead, dv2_floor=dv2_floor, dvs_floor=dvs_floor)
    p = np.asarray(pos, dtype=np.float64)
    v = np.asarray(vel, dtype=np.float64)
    n = p.shape[0]
    pairs = det.conflict_pairs
    i, j = pairs[:, 0], pairs[:, 1]
    sh = np.broadcast_to(np.asarray(sep_h, dtype=np.float64), (n,))
    sv = np.broadcast_to(np.asarray(sep_v, dtype=np.float64), (n,))
    rpz = pair_zone(sh[i], sh[j]) * mh
    hpz = pair_zone(sv[i], sv[j]) * mv
    vrel = v[j] - v[i]
    pdv, ptv = mvp_pair_dv(p[j] - p[i], vrel, det.tcpa, det.t_in, rpz, hpz, float(lookahead), hod)
    dv, tv = per_aircraft_dv(n, i, j, pdv, ptv, vrel[:, 2] == 0.0)
    new = v + dv
    if method == "horizontal":
        new[:, 2] = v[:, 2]
    in_conf = np.zeros(n, dtype=bool)
    in_conf[pairs.ravel()] = True
    _ro(dv, new, pdv, ptv, tv, in_conf)
    return MVPResolution(
        dv=dv,
        vel=new,
        conflict_pairs=pairs,
        pair_dv=pdv,
        pair_t_solve_v=ptv,
        t_solve_v=tv,
        in_conflict=in_conf,
        detection=det,
        method=method,
    )


# ----------------------------------------------------------------------------------------
# The policy layer's rules (pure functions; BlueSky's resolve math above is untouched)
# ----------------------------------------------------------------------------------------
def split_level_pairs(pair_dv_z: np.ndarray, dz: np.ndarray, own: np.ndarray, intruder: np.ndarray) -> np.ndarray:
    """(M,) the vertical MVP component of level pairs, re-signed so the pair splits (#661 fix).

    BlueSky gives both aircraft of a level pair (``v_rel,z == 0``) the same vertical change
    (``dv_z = i_V / t_V`` for both), so they climb or descend together. Here the magnitude is
    kept and the sign is ``sign(dz)`` (``dz = z_intruder - z_own``), so the ownship, which
    applies ``-dv_z / 2``, moves away from the intruder: the upper aircraft climbs, the lower
    descends; at ``dz == 0`` the aircraft with the higher slot index climbs. Seen from the
    intruder (``-dz``) the same rule gives it the opposite half, so the pair's aircraft always
    part. Returns ``sign * |pair_dv_z|`` (pass the pair as not level to the summation).

    Args:
        pair_dv_z: (M,) BlueSky's ``i_V / t_V`` of the level pairs; dz: (M,) z_j - z_i seen
            from the ownship; own, intruder: (M,) int slot indices (the tie break).
    """
    s = np.where(dz > 0.0, 1.0, np.where(dz < 0.0, -1.0, np.where(own < intruder, 1.0, -1.0)))
    return s * np.abs(pair_dv_z)


def asas_altitude(
    z: np.ndarray,
    vs: np.ndarray,
    t_solve_v: np.ndarray,
    dv_z: np.ndarray,
    sel_alt: np.ndarray,
    ap_vs: np.ndarray,
    lookahead: np.ndarray | float,
    bluesky_compat: bool = False,
) -> np.ndarray:
    """(K,) the 3D method's target altitude (BlueSky's ``asasalt``) before the ``swvsact`` hold.

    Default (the #660 fix): an aircraft with a vertical solution (``t_V`` finite and within
    the lookahead, ``dv_z != 0``) targets ``z + vs |t_V|`` (``|t_V|``: a pair already in LoS has
    ``tLOS < 0``, which would put the target behind the commanded climb); otherwise its
    selected altitude if ``vs`` heads there, else it holds ``z``. An aircraft without a
    conflict pair (``t_V = inf``) is thus never sent beyond its selected altitude.

    ``bluesky_compat=True``: BlueSky 1.1.1's rule, ``t_V = 1e9`` s without a conflict::

        asasalttemp = z + vs t_V
        alt = asasalttemp where sign(vs - ap_vs sign(sel - z)) in (0, sign(asasalttemp - sel)),
              else sel
        alt = asasalttemp where t_V < lookahead and |dv_z| > 0

    so an aircraft under resolution without a current conflict that climbs at the
    autopilot's rate is sent to ``z + 1e9 vs`` (issue #660).

    Args:
        z, vs: (K,) altitude and commanded vertical speed ``v_z + dv_z``; t_solve_v: (K,)
            smallest pair ``t_V`` (inf: no conflict pair); dv_z: (K,) the resolution's change;
            sel_alt: (K,) the selected (goal) altitude; ap_vs: (K,) the autopilot's vertical
            speed (the direct guidance's); lookahead: scalar or (K,) (time units).
    """
    if bluesky_compat:
        tv = np.where(np.isfinite(t_solve_v), t_solve_v, _BLUESKY_NO_SOLVE_T)
        tmp = z + vs * tv
        signdvs = np.sign(vs - ap_vs * np.sign(sel_alt - z))
        alt = np.where((signdvs == 0) | (signdvs == np.sign(tmp - sel_alt)), tmp, sel_alt)
        return np.where((tv < lookahead) & (np.abs(dv_z) > 0.0), tmp, alt)
    has_v = (t_solve_v < lookahead) & (np.abs(dv_z) > 0.0)
    towards = np.sign(sel_alt - z) == np.sign(vs)
    return np.where(has_v, z + vs * np.abs(np.where(has_v, t_solve_v, 0.0)), np.where(towards, sel_alt, z))


def mvp_pairs_by_lookahead(d, vrel, tcpa, tlos, rpz, hpz, look_p, head_on):
    """:func:`mvp_pair_dv` for pairs whose ownship lookahead may differ (grouped by value)."""
    looks = np.unique(look_p)
    if looks.shape[0] == 1:
        return mvp_pair_dv(d, vrel, tcpa, tlos, rpz, hpz, float(looks[0]), head_on)
    pdv = np.empty((d.shape[0], 3))
    ptv = np.empty(d.shape[0])
    for look in looks:  # bounded by the number of distinct lookaheads
        s = np.flatnonzero(look_p == look)
        pdv[s], ptv[s] = mvp_pair_dv(d[s], vrel[s], tcpa[s], tlos[s], rpz[s], hpz[s], float(look), head_on)
    return pdv, ptv
