"""Modified Voltage Potential (MVP) conflict resolution, equivalent to BlueSky 1.1.1's.

MVP (Eby 1994; Hoekstra's BlueSky ``traffic/asas/mvp.py``) is the field's standard
state-based resolver. It sits on top of state-based detection (:func:`nfair_env.conflicts.detect`,
which agrees pair for pair with BlueSky's ``StateBased``). For every conflict pair, seen from
aircraft i (ownship) with intruder j, ``d = p_j - p_i``, ``v_rel = v_j - v_i``, the pair's zone
times the margins ``R = max(R_i, R_j) * margin_h``, ``H = max(H_i, H_j) * margin_v``, the
horizontal CPA ``tcpa`` and the time to loss of separation ``tLOS`` from detection::

    dist   = |d_h|                                (horizontal distance now)
    c      = d_h + v_rel,h * tcpa,  |c| = d_cpa   (horizontal CPA vector and distance)
    i_H    = R - |c|                              (horizontal intrusion, before the exception)
    head-on exception: |c| <= 10 m  ->  |c| := 10 m, c := 10 m * (d_y, -d_x) / dist
    if R < dist and |c| < dist:                   (intruder outside the zone: BlueSky's "erratum")
        e    = cos(asin(R / dist) - asin(|c| / dist))
        dv_h = (R / e - |c|) * c / (|tcpa| |c|)
    else:
        dv_h = i_H * c / (|tcpa| |c|)
    vertical, level pair (v_rel,z == 0):  i_V = H - |d_z|,  t_V = tLOS
    otherwise:                            i_V = H,          t_V = |d_z / v_rel,z|
    if t_V > lookahead:                   i_V = H,          t_V = tLOS
    dv_z   = i_V / t_V * (-sign(v_rel,z))   (level pair: + i_V / t_V, both aircraft alike)

Aircraft i then changes its velocity by ``-sum_j (dv_h, dv_z / 2)`` over its pairs (the
vertical part is shared between the two aircraft, the horizontal part is not: BlueSky's
cooperative default). ``method="horizontal"`` (BlueSky's default, ``RESO MVP``) commands the
new track and ground speed of ``v + dv`` and keeps the vertical speed; ``"3d"`` (``RMETHH
OFF``) commands all three components of ``v + dv``.

BlueSky's quirks are reproduced: both aircraft of a level pair get the same vertical dv, the
denominator uses ``|tcpa|`` (pairs past CPA while in LoS), ``tLOS < 0`` for a level pair
already in LoS flips the vertical sign, and dv grows without bound as ``|tcpa| -> 0``. The one
deviation: where BlueSky divides by exactly zero (``tcpa = 0``, ``t_V = 0``, ``dist = 0``) the
time is floored at ``1e-9 * lookahead`` (sign kept) and a zero ``d_h`` is replaced by the x
axis, so dv stays finite.

:class:`MVPPolicy` flies direct to the goal (:func:`baselines.direct.direct_guidance`) and,
while an aircraft is under resolution, the MVP command through the env's action map, with
BlueSky's ``resumenav`` logic for when to stop (see the class docstring). It is batched:
``controls(traffic, scenarios) -> (B, N, 3)`` over B copies, pairs only within a copy.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from nfair_env.conflicts import ConflictResult, detect
from nfair_env.dynamics import clip_controls, wrap_angle
from nfair_env.sim.kernels import BOUNDARY_TOL, on_vertical_boundary
from nfair_env.sim.state import ScenarioBatch, Traffic
from nfair_env.units import SEP_H_ENROUTE_M

from . import adapter
from .direct import direct_guidance

if TYPE_CHECKING:  # pragma: no cover
    from .base import EnvView

__all__ = [
    "MVPResolution",
    "MVPOptions",
    "MVPPolicy",
    "MVPStats",
    "resolve",
    "mvp_pair_dv",
    "METHODS",
    "HEAD_ON_DCPA_M",
    "BOUNCE_ANGLE",
    "BOUNDARY_TOL",
    "asas_altitude",
    "on_vertical_boundary",
    "split_level_pairs",
]

#: Resolution methods: BlueSky's default horizontal one (``RESO MVP``) and 3D (``RMETHH OFF``).
METHODS = ("horizontal", "3d")
#: BlueSky's head-on exception threshold on the horizontal CPA distance, metres.
HEAD_ON_DCPA_M = 10.0
#: BlueSky's "bouncing conflict" test in ``resumenav``: tracks within this angle (rad).
BOUNCE_ANGLE = math.radians(30.0)
#: BlueSky's ``swvsact``: hold altitude when the pair is predicted inside ``1.2 H`` vertically.
_VSACT_FACTOR = 1.2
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
        err = np.cos(np.arcsin(np.where(outside, rpz / safe_dist, 0.0))
                     - np.arcsin(np.where(outside, dabs / safe_dist, 0.0)))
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


def _per_aircraft_dv(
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


def _ownship_dv(n: int, i: np.ndarray, pair_dv: np.ndarray, pair_tv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (each seen from its ownship i): i subtracts ``(h, v / 2)`` of each of its pairs.

    The same share :func:`_per_aircraft_dv` gives aircraft i of an unordered pair (and, for a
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
    rpz = np.maximum(sh[i], sh[j]) * mh
    hpz = np.maximum(sv[i], sv[j]) * mv
    vrel = v[j] - v[i]
    pdv, ptv = mvp_pair_dv(p[j] - p[i], vrel, det.tcpa, det.t_in, rpz, hpz, float(lookahead), hod)
    dv, tv = _per_aircraft_dv(n, i, j, pdv, ptv, vrel[:, 2] == 0.0)
    new = v + dv
    if method == "horizontal":
        new[:, 2] = v[:, 2]
    in_conf = np.zeros(n, dtype=bool)
    in_conf[pairs.ravel()] = True
    _ro(dv, new, pdv, ptv, tv, in_conf)
    return MVPResolution(dv=dv, vel=new, conflict_pairs=pairs, pair_dv=pdv, pair_t_solve_v=ptv, t_solve_v=tv,
                         in_conflict=in_conf, detection=det, method=method)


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


def asas_altitude(z: np.ndarray, vs: np.ndarray, t_solve_v: np.ndarray, dv_z: np.ndarray, sel_alt: np.ndarray,
                  ap_vs: np.ndarray, lookahead: np.ndarray | float, bluesky_compat: bool = False) -> np.ndarray:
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


# ----------------------------------------------------------------------------------------
# The policy
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MVPOptions:
    """Options of :class:`MVPPolicy` (validated; ``ValueError`` names the field).

    Attributes:
        method: "horizontal" (BlueSky's default: track and speed from MVP, vertical speed
            kept) or "3d" (vertical speed from MVP too).
        margin_h, margin_v: resolution factors on the zone radius / half-height, in
            [1, 3] (BlueSky ships 1.05).
        lookahead: detection lookahead (time units), > 0; None: the scenario's.
        sensing_range: 3D distance (length units) within which an aircraft receives another's
            broadcast state, > 0 (``math.inf``: everyone, BlueSky's global ADS-B); None: the
            scenario's sensing radius (the env's ``sensing_radius`` in :meth:`MVPPolicy.act`).
        approach: navigation outside resolutions, :func:`~baselines.direct.direct_guidance`'s
            ``approach``: "line" (default; intercept the final-approach line near the goal, so
            an aircraft released off track near its goal still arrives aligned) or "direct"
            (exactly :class:`~baselines.direct.DirectPolicy`'s law).
        bluesky_compat: False (default): the policy layer's three fixes (docs/mvp.md):
            a level pair sitting on the vertical boundary (``|dz| >= H (1 - boundary_tol)``,
            e.g. FL300 / FL310 in metres, an ulp inside 1000 ft) is no conflict (BlueSky
            issue #345); an aircraft without a current conflict pair gets no vertical target
            from a ``1e9`` s solve time, and the solve time of a pair in LoS is ``|tLOS|``
            (#660); a level pair (``v_rel,z == 0``) splits vertically, the upper aircraft
            climbing and the lower descending (equal altitudes: the higher slot index climbs)
            (#661). True: BlueSky 1.1.1's behaviour in all three (``mvp-bluesky``,
            ``mvp-3d-bluesky`` in the registry). The last two only matter for ``"3d"``.
        boundary_tol: relative tolerance of the vertical-boundary test above, in [0, 1e-3]
            (0: the exact ``|dz| < H`` of :func:`~nfair_env.conflicts.detect`).
    """

    method: str = "horizontal"
    margin_h: float = 1.05
    margin_v: float = 1.05
    lookahead: float | None = None
    sensing_range: float | None = None
    approach: str = "line"
    bluesky_compat: bool = False
    boundary_tol: float = BOUNDARY_TOL

    def __post_init__(self) -> None:
        if self.approach not in ("direct", "line"):
            raise ValueError(f"approach must be 'direct' or 'line', got {self.approach!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("margin_h", "margin_v"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 1.0 <= v <= 3.0):
                raise ValueError(f"{name} must be a number in [1, 3], got {v!r}")
        if self.lookahead is not None and not (isinstance(self.lookahead, (int, float))
                                               and math.isfinite(self.lookahead) and self.lookahead > 0):
            raise ValueError(f"lookahead must be None or a finite number > 0, got {self.lookahead!r}")
        if self.sensing_range is not None and not (isinstance(self.sensing_range, (int, float))
                                                   and self.sensing_range > 0 and not math.isnan(self.sensing_range)):
            raise ValueError(f"sensing_range must be None or a number > 0 (inf allowed), got {self.sensing_range!r}")
        if not isinstance(self.bluesky_compat, bool):
            raise ValueError(f"bluesky_compat must be a bool, got {self.bluesky_compat!r}")
        if not (isinstance(self.boundary_tol, (int, float)) and not isinstance(self.boundary_tol, bool)
                and 0.0 <= self.boundary_tol <= 1e-3):
            raise ValueError(f"boundary_tol must be a number in [0, 1e-3], got {self.boundary_tol!r}")


@dataclass
class MVPStats:
    """Per-episode diagnostics of :class:`MVPPolicy` (summed over the copies it flies).

    Attributes:
        steps: calls of ``controls``. conflict_pair_steps: sum over calls of the sensed
        conflict pairs. resolution_aircraft_steps: sum over calls of the aircraft under
        resolution. active_aircraft_steps: sum over calls of the flying aircraft.
    """

    steps: int = 0
    conflict_pair_steps: int = 0
    resolution_aircraft_steps: int = 0
    active_aircraft_steps: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(steps=self.steps, conflict_pair_steps=self.conflict_pair_steps,
                    resolution_aircraft_steps=self.resolution_aircraft_steps,
                    active_aircraft_steps=self.active_aircraft_steps)

    def rates(self) -> dict[str, float]:
        """Fraction of flying aircraft-steps spent under resolution."""
        a = self.active_aircraft_steps
        return {"resolution": self.resolution_aircraft_steps / a if a else 0.0}


_EMPTY_KEYS = np.zeros(0, dtype=np.int64)


@dataclass
class _Memory:
    """Per-(B, N) memory of the policy (BlueSky's ``resopairs`` and its ASAS commands)."""

    shape: tuple[int, int]
    pairs: np.ndarray = field(default_factory=lambda: _EMPTY_KEYS)  # sorted keys gi * BN + gj, gi < gj
    trk: np.ndarray = None  # (B*N,) commanded track, rad (math convention: atan2(vy, vx))
    gs: np.ndarray = None  # (B*N,) commanded horizontal speed
    vs: np.ndarray = None  # (B*N,) commanded vertical speed
    alt: np.ndarray = None  # (B*N,) target altitude
    scenario_id: np.ndarray = None  # (B,)
    ordered: bool = False  # pairs keyed (ownship, intruder) by the last call (else unordered, gi < gj)

    def __post_init__(self) -> None:
        bn = self.shape[0] * self.shape[1]
        self.trk, self.gs, self.vs, self.alt = (np.zeros(bn) for _ in range(4))


def _offset_copies(p: np.ndarray, v: np.ndarray, cb: np.ndarray, b: int, sep_h: np.ndarray,
                   look_b: np.ndarray) -> np.ndarray:
    """Positions (M, 3) of points of B copies (copy ``cb``) moved apart on a grid for one detection.

    The grid cell is >= 2 (extent + R + v_max T) + 1, so no pair across copies can be a
    candidate (|d_h| > R + |dv| T for every such pair); copy 0 is not moved.
    """
    ext = float(np.max(np.abs(p[:, :2])))
    vmax = float(np.sqrt(np.max(v[:, 0] ** 2 + v[:, 1] ** 2)))
    cell = 2.0 * (ext + float(np.max(sep_h)) + vmax * float(np.max(look_b))) + 1.0
    g = int(math.ceil(math.sqrt(b)))
    out = p.copy()
    out[:, 0] += (cb % g) * cell
    out[:, 1] += (cb // g) * cell
    return out


#: Up to this many slots per copy, :meth:`MVPPolicy._detect` tests the pairs within each copy
#: directly (``detect(candidates=...)``) instead of one spatial index over all copies.
COPY_PAIRS_MAX_N = 32


@functools.lru_cache(maxsize=16)
def _all_copy_pairs(b: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(B N (N - 1) / 2,) global slot indices (b N + i, b N + j), i < j, of every pair within a copy (read-only)."""
    ti, tj = np.triu_indices(n, 1)
    base = (np.arange(b, dtype=np.int64) * n)[:, None]
    gi, gj = (base + ti).reshape(-1), (base + tj).reshape(-1)
    gi.setflags(write=False)
    gj.setflags(write=False)
    return gi, gj


def _copy_pairs(active: np.ndarray, b: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) pairs within each copy among the active slots, as indices into ``flatnonzero(active)``, sorted.

    Args:
        active: (B * N,) bool, slot b * N + k of copy b.
    """
    gi, gj = _all_copy_pairs(b, n)
    ok = active[gi] & active[gj]
    rank = np.cumsum(active) - 1  # position of a slot among the active ones
    return rank[gi[ok]], rank[gj[ok]]


def _sensed(outs: list, pos: np.ndarray, intruder_pos: np.ndarray, sens_b: np.ndarray, copy_of: np.ndarray,
            empty: tuple) -> tuple:
    """The detection passes' (gi, gj, tcpa, tLOS) joined, kept where the intruder (as seen:
    ``intruder_pos``) is within the ownship copy's sensing range (3D)."""
    if not outs:
        return empty
    gi, gj, tcpa, tlos = (np.concatenate(x) for x in zip(*outs)) if len(outs) > 1 else outs[0]
    dd = intruder_pos[gj] - pos[gi]
    dist3 = np.sqrt(np.einsum("ij,ij->i", dd, dd))
    keep = np.flatnonzero(dist3 <= sens_b[copy_of[gi]])
    return gi[keep], gj[keep], tcpa[keep], tlos[keep]


class MVPPolicy:
    """BlueSky-equivalent MVP: direct to the goal, MVP while in conflict (batched).

    Every call (one BlueSky ASAS update per env step):

    1. **Detection**, decentralised: each copy's flying aircraft, pairs only within a copy
       and only between aircraft within ``sensing_range`` (3D) of each other; the copies are
       flattened into one :func:`~nfair_env.conflicts.detect` call (k-d tree above
       ``DENSE_MAX_N``) with copy b's positions offset on a grid far enough apart that no
       pair across copies can be a candidate (copy 0 is not moved). With at most
       ``COPY_PAIRS_MAX_N`` slots per copy and one lookahead, the pairs within each copy are
       the candidates instead (``detect(candidates=...)``: no index, no offsets, so copy b
       gets bit for bit the controls it gets alone).
    2. **Resolution** (BlueSky ``MVP.resolve``, only in copies with a conflict pair): every
       aircraft of the copy gets the command ``v + dv`` (horizontal: track and speed, vertical
       speed kept; 3D: all three, with the target altitude ``z + v_z' t_V``); aircraft whose dv
       is 0 thereby hold their current velocity. In copies without a conflict the last
       commands are kept, as BlueSky does. In horizontal LoS with a predicted vertical
       intrusion next step (``|dz'| < 1.2 H``), the target altitude is the current one
       (BlueSky's ``swvsact``; here if any of the aircraft's pairs says so).
    3. **Resume navigation** (BlueSky ``resumenav``): the current conflict pairs join the
       memory of pairs under resolution (``resopairs``); a remembered pair stays while both
       aircraft fly, are within sensing range and the pair is not past CPA
       (``d_h . v_rel,h <= 0``), or in horizontal LoS (``d_h < R``), or "bouncing" (tracks
       within 30 deg and ``d_h < R * margin_h``); otherwise it is dropped. An aircraft is under
       resolution while it has a remembered pair.
    4. **Controls**: aircraft under resolution fly the command through the action map: turn
       toward the commanded track dead-beat within the turn-rate limit, the commanded speed,
       and the vertical speed ``sign(alt - z) min(|vs|, |alt - z| / T)`` (BlueSky's altitude
       capture), all clipped to the aircraft's limits (:func:`~nfair_env.dynamics.clip_controls`);
       the others fly :func:`~baselines.direct.direct_guidance`.

    **Surveillance.** Intruders are seen as broadcast: with a picture
    (``traffic.picture``, :mod:`nfair_env.surveillance`) every pair is
    judged from each ownship's side (its true state against the intruder's report: ordered
    pairs, each ownship applying its own share of the resolution, as BlueSky's per-ownship
    loop does); without one (perfect surveillance) both sides see the same geometry and
    each pair is computed once.

    Memory is per slot and cleared where ``traffic.age == 0`` or a copy's ``scenario_id``
    changed. Units: the scenario's; BlueSky's absolute constants (the 10 m head-on threshold,
    the 1e-6 detection floors) apply in SI and are scaled by ``sep_h / 9260 m`` otherwise.

    Args:
        options: :class:`MVPOptions` (default: BlueSky's horizontal MVP, margins 1.05, the
            scenario's lookahead and sensing radius).
        name: the policy's name (default "mvp", or "mvp-3d" for ``method="3d"``).
    """

    batched = True  #: controls(traffic, scenarios) takes the whole batch (training.residual, evaluate)

    def __init__(self, options: MVPOptions | None = None, name: str | None = None) -> None:
        self.options = options if options is not None else MVPOptions()
        if not isinstance(self.options, MVPOptions):
            raise ValueError(f"options must be an MVPOptions, got {type(self.options).__name__}")
        self.name = name or ("mvp" if self.options.method == "horizontal" else "mvp-3d")
        self.stats = MVPStats()
        self._mem: _Memory | None = None
        #: (B, N, 3) the resolution velocity change ``dv`` of the last ``controls`` call
        #: (after ``dv_scale``; 0 for aircraft without a conflict pair), None before one.
        self.last_dv: np.ndarray | None = None

    # ------------------------------------------------------------------ batched core
    def reset_memory(self) -> None:
        """Forget every remembered pair and command (all copies) and zero the stats."""
        self._mem = None
        self.stats = MVPStats()

    def controls(self, traffic: Traffic, scenarios: ScenarioBatch, dv_scale: np.ndarray | None = None,
                 lookahead: np.ndarray | None = None, three_d: np.ndarray | None = None) -> np.ndarray:
        """(B, N, 3) physical controls [u, w, omega] (zeros where inactive), held for
        ``scenarios.hold_time`` (dt x the simulator's substeps).

        Args:
            traffic: the :class:`~nfair_env.sim.state.Traffic` of B copies (one env: a batch
                of one, ``env.traffic``).
            scenarios: their :class:`~nfair_env.sim.state.ScenarioBatch` (``env.scenarios``).
            dv_scale: optional (B, N) finite factors >= 0 on each aircraft's resolution
                velocity change ``dv`` (its share of the resolution: BlueSky gives each
                aircraft of a pair the whole horizontal dv, so 0.5 on both resolves a pair
                once rather than twice; a learned schedule picks it, :mod:`training.schedule`).
                None: 1 (BlueSky's MVP).
            lookahead: optional (B, N) finite lookaheads > 0 (time units), one per aircraft
                (Ribeiro et al. 2022's tuned look-ahead; a learned schedule picks it). An
                aircraft resolves a conflict pair only if the pair's time to loss of separation
                is within its own lookahead (BlueSky's per-ownship ``dtlookahead``), with its own
                lookahead in MVP's vertical rule and the 3D altitude target. Where the flying
                aircraft of every copy share one value, this is the plain resolver with that
                lookahead (bit for bit); otherwise the pairs are taken per ownship (ordered, as
                under surveillance), each aircraft applying its own share. Detection runs at
                the copy's largest lookahead and is filtered per ownship, which is exact in SI
                (absolute detection floors). None: ``options.lookahead`` or the scenario's.
            three_d: optional (B, N) bools: True where the aircraft flies MVP's 3D command
                (``"3d"``: vertical speed and altitude target from MVP too), False where the
                horizontal one (track and speed only). None: ``options.method`` for all.

        Returns:
            (B, N, 3) float64 in the scenario's units, within the aircraft limits.
        """
        opt = self.options
        b, n = traffic.pos.shape[:2]
        bn = b * n
        T = float(scenarios.hold_time)
        mem = self._memory(traffic, scenarios)
        pos = traffic.pos.reshape(bn, 3)
        vel = traffic.vel.reshape(bn, 3)
        active = np.asarray(traffic.active, dtype=bool).reshape(bn)
        heading = traffic.heading.reshape(bn)
        sep_h = scenarios.sep_h.reshape(bn)
        sep_v = scenarios.sep_v.reshape(bn)
        look_b = (np.full(b, float(opt.lookahead)) if opt.lookahead is not None
                  else np.asarray(scenarios.lookahead, float))
        sens_b = (np.full(b, float(opt.sensing_range)) if opt.sensing_range is not None
                  else np.asarray(scenarios.sensing_radius, float))
        si = scenarios.units == "si"
        unit = 1.0 if si else float(np.max(scenarios.sep_h)) / SEP_H_ENROUTE_M
        copy_of = np.arange(bn) // n
        look_own = None  # (B*N,) per-aircraft lookaheads where they differ within a copy
        if lookahead is not None:
            look_b, look_own = _per_aircraft_lookahead(lookahead, active, look_b, b, n)
        td = _three_d_mask(three_d, opt.method, b, n)

        # the intruders as broadcast (nfair_env.surveillance): with a picture, every pair is seen
        # from each ownship (its true state, the intruder's report): ordered pairs
        pic = traffic.picture
        picture = pic is not None
        if pic is not None:
            npos = pic.pos.reshape(bn, 3)
            nvel = pic.vel.reshape(bn, 3)
        else:
            npos, nvel = pos, vel
        # ordered pairs (each seen from its ownship): under a picture, or per-aircraft lookaheads
        ordered = picture or look_own is not None
        # 1. detection on the flying aircraft, copies offset apart
        if ordered:
            gi, gj, tcpa, tlos = self._detect_seen(pos, vel, npos, nvel, active, sep_h, sep_v, look_b, sens_b,
                                                   copy_of, b, si)
        else:
            gi, gj, tcpa, tlos = self._detect(pos, vel, active, sep_h, sep_v, look_b, sens_b, copy_of, b, unit, si)
        look_ac = look_b[copy_of] if look_own is None else look_own  # (B*N,) each ownship's lookahead
        if look_own is not None and gi.shape[0]:  # detected at the copy's largest: keep the ownship's
            k = np.flatnonzero(tlos < look_own[gi])
            gi, gj, tcpa, tlos = gi[k], gj[k], tcpa[k], tlos[k]
        compat = opt.bluesky_compat
        if not compat and gi.shape[0]:  # level pairs on the vertical boundary are separated (#345)
            sv_p = np.maximum(sep_v[gi], sep_v[gj])
            off = on_vertical_boundary(npos[gj, 2] - pos[gi, 2], nvel[gj, 2] - vel[gi, 2], sv_p,
                                       look_ac[gi], opt.boundary_tol)
            if off.any():
                k = np.flatnonzero(~off)
                gi, gj, tcpa, tlos = gi[k], gj[k], tcpa[k], tlos[k]
        # 2. MVP on the sensed conflict pairs
        rpz = np.maximum(sep_h[gi], sep_h[gj]) * opt.margin_h
        hpz = np.maximum(sep_v[gi], sep_v[gj]) * opt.margin_v
        d = npos[gj] - pos[gi]
        vrel = nvel[gj] - vel[gi]
        look_p = look_ac[gi]
        if gi.shape[0]:
            pdv, ptv = _mvp_pairs_by_lookahead(d, vrel, tcpa, tlos, rpz, hpz, look_p, HEAD_ON_DCPA_M * unit)
        else:
            pdv, ptv = np.zeros((0, 3)), np.zeros(0)
        level = vrel[:, 2] == 0.0
        if not compat and level.any():  # a level pair splits vertically (#661)
            pdv[level, 2] = split_level_pairs(pdv[level, 2], d[level, 2], gi[level], gj[level])
            level = np.zeros_like(level)
        if ordered:
            dv, tv = _ownship_dv(bn, gi, pdv, ptv)
        else:
            dv, tv = _per_aircraft_dv(bn, gi, gj, pdv, ptv, level)
        if dv_scale is not None:
            f = np.asarray(dv_scale, dtype=np.float64)
            if f.shape != (b, n) or not np.all(np.isfinite(f)) or np.any(f < 0):
                raise ValueError(f"dv_scale must be finite factors >= 0 of shape ({b}, {n}), got "
                                 f"{getattr(f, 'shape', None)}")
            dv = dv * f.reshape(bn, 1)
        self.last_dv = dv.reshape(b, n, 3)  # the resolution velocity change of this call (replay overlay)
        # the autopilot: direct guidance (also BlueSky's ap.vs in the 3D altitude rule)
        r_al = np.maximum(scenarios.target_radius, 2.0 * scenarios.arrival_radius)[:, None]
        lim = scenarios.limits
        u, w, om = direct_guidance(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, r_al, lim, T,
                                   approach=self.options.approach)
        u, w, om = u.reshape(bn), w.reshape(bn), om.reshape(bn)
        conf_copy = np.zeros(b, dtype=bool)
        conf_copy[copy_of[gi]] = True
        upd = conf_copy[copy_of] & active
        if upd.any():
            self._update_commands(mem, upd, pos, vel, dv, tv, look_ac, traffic.goal.reshape(bn, 3),
                                  gi, gi if ordered else gj, d, vrel, rpz, hpz, T, w, td)
        # 3. resume navigation
        if ordered and not mem.ordered and mem.pairs.shape[0]:  # unordered pairs: both aircraft resolved them
            mem.pairs = np.union1d(mem.pairs, (mem.pairs % bn) * bn + mem.pairs // bn)
        mem.ordered = ordered
        if picture:
            reso = self._resume(mem, gi, gj, pos, vel, heading, active, sep_h, sens_b[copy_of], bn, npos, nvel)
        else:
            reso = self._resume(mem, gi, gj, pos, vel, heading, active, sep_h, sens_b[copy_of], bn, ordered=ordered)
        # 4. controls
        if reso.any():
            k = np.flatnonzero(reso)
            u[k] = mem.gs[k]
            om[k] = wrap_angle(mem.trk[k] - heading[k]) / T
            gap = mem.alt[k] - pos[k, 2]
            w[k] = np.sign(gap) * np.minimum(np.abs(mem.vs[k]), np.abs(gap) / T)
            uc, wc, oc = clip_controls(u.reshape(b, n), w.reshape(b, n), om.reshape(b, n), lim)
            u, w, om = uc.reshape(bn), wc.reshape(bn), oc.reshape(bn)
        out = np.stack([u, w, om], axis=-1)
        out[~active] = 0.0
        st = self.stats
        st.steps += 1
        st.conflict_pair_steps += int(gi.shape[0])
        st.resolution_aircraft_steps += int(np.count_nonzero(reso))
        st.active_aircraft_steps += int(np.count_nonzero(active))
        return out.reshape(b, n, 3)

    def _memory(self, traffic: Traffic, scenarios: ScenarioBatch) -> _Memory:
        """The memory for this batch shape, cleared for respawned slots and new scenarios."""
        b, n = traffic.pos.shape[:2]
        mem = self._mem
        if mem is None or mem.shape != (b, n):
            mem = self._mem = _Memory((b, n))
            mem.scenario_id = np.array(scenarios.scenario_id, copy=True)
            return mem
        fresh = np.asarray(traffic.age).reshape(b * n) == 0
        new_sc = np.asarray(scenarios.scenario_id) != mem.scenario_id
        if new_sc.any():
            fresh |= np.repeat(new_sc, n)
            mem.scenario_id = np.array(scenarios.scenario_id, copy=True)
        if fresh.any():
            bn = b * n
            if mem.pairs.shape[0]:
                keep = ~(fresh[mem.pairs // bn] | fresh[mem.pairs % bn])
                mem.pairs = mem.pairs[keep]
            for a in (mem.trk, mem.gs, mem.vs, mem.alt):  # a new flight has no ASAS command yet
                a[fresh] = 0.0
        return mem

    def _detect(self, pos, vel, active, sep_h, sep_v, look_b, sens_b, copy_of, b, unit, si):
        """Sensed conflict pairs (global slot indices gi < gj, same copy) with tcpa, tLOS."""
        idx = np.flatnonzero(active)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
        if idx.shape[0] < 2:
            return empty
        p = pos[idx]
        v = vel[idx]
        cb = copy_of[idx]
        floors = dict(dv2_floor=1e-6, dvs_floor=1e-6) if si else {}
        n = active.shape[0] // b
        if b > 1 and n <= COPY_PAIRS_MAX_N and np.all(look_b == look_b[0]):
            # few slots per copy: the pairs within each copy are the candidates (no index, no offsets)
            det = detect(p, v, sep_h[idx], sep_v[idx], float(look_b[0]), candidates=_copy_pairs(active, b, n),
                         **floors)
            outs = [(idx[det.conflict_pairs[:, 0]], idx[det.conflict_pairs[:, 1]], det.tcpa, det.t_in)]
            return _sensed(outs if det.n_conflicts else [], pos, pos, sens_b, copy_of, empty)
        if b > 1:
            p = _offset_copies(p, v, cb, b, sep_h, look_b)
        outs = []
        for look in np.unique(look_b):  # one pass in the usual case of a common lookahead
            sel = np.flatnonzero(look_b[cb] == look) if look_b.shape[0] > 1 and not np.all(look_b == look) else None
            ps, vs_, ids = (p, v, idx) if sel is None else (p[sel], v[sel], idx[sel])
            if ids.shape[0] < 2:
                continue
            det = detect(ps, vs_, sep_h[ids], sep_v[ids], float(look), **floors)
            if det.n_conflicts:
                outs.append((ids[det.conflict_pairs[:, 0]], ids[det.conflict_pairs[:, 1]], det.tcpa, det.t_in))
        return _sensed(outs, pos, pos, sens_b, copy_of, empty)

    def _detect_seen(self, pos, vel, npos, nvel, active, sep_h, sep_v, look_b, sens_b, copy_of, b, si):
        """Conflict pairs as each ownship sees them: (own gi, intruder gj, tcpa, tLOS), ordered.

        Pair (i, j) is the geometry of i's true state against j's broadcast one
        (``npos[j] - pos[i]``, ``nvel[j] - vel[i]``). One :func:`~nfair_env.conflicts.detect`
        call on the true and the broadcast points of every copy (copies offset apart as in
        :meth:`_detect`); only (true i, broadcast j != i) pairs of one copy are kept.
        """
        idx = np.flatnonzero(active)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
        m = idx.shape[0]
        if m < 2:
            return empty
        p = np.concatenate([pos[idx], npos[idx]])
        v = np.concatenate([vel[idx], nvel[idx]])
        cb = np.concatenate([copy_of[idx], copy_of[idx]])
        ids = np.concatenate([idx, idx])
        if b > 1:
            p = _offset_copies(p, v, cb, b, sep_h, look_b)
        floors = dict(dv2_floor=1e-6, dvs_floor=1e-6) if si else {}
        outs = []
        for look in np.unique(look_b):  # one pass in the usual case of a common lookahead
            sel = np.flatnonzero(look_b[cb] == look) if look_b.shape[0] > 1 and not np.all(look_b == look) else None
            rows = np.arange(2 * m) if sel is None else sel
            if rows.shape[0] < 2:
                continue
            sid = ids[rows]
            det = detect(p[rows], v[rows], sep_h[sid], sep_v[sid], float(look), **floors)
            if det.n_conflicts:
                a, c = rows[det.conflict_pairs[:, 0]], rows[det.conflict_pairs[:, 1]]
                # a < c; keep (true, broadcast) pairs of two different aircraft
                ok = np.flatnonzero((a < m) & (c >= m) & (ids[a] != ids[c]))
                outs.append((ids[a[ok]], ids[c[ok]], det.tcpa[ok], det.t_in[ok]))
        return _sensed(outs, pos, npos, sens_b, copy_of, empty)

    def _update_commands(self, mem, upd, pos, vel, dv, tv, look, goal, gi, gj, d, vrel, rpz, hpz, T, ap_vs, td):
        """BlueSky ``MVP.resolve``'s commands for the aircraft of copies with a conflict.

        ``ap_vs``: (B*N,) the autopilot's (direct guidance's) vertical speed; ``look``: (B*N,)
        each aircraft's lookahead; ``td``: (B*N,) bool, True where the aircraft flies the 3D
        command.
        """
        k = np.flatnonzero(upd)
        new = vel[k] + dv[k]
        mem.trk[k] = np.arctan2(new[:, 1], new[:, 0])
        mem.gs[k] = np.hypot(new[:, 0], new[:, 1])
        z = pos[k, 2]
        tk = td[k]
        alt = goal[k, 2].copy()  # horizontal: vertical speed kept, the autopilot's selected altitude
        mem.vs[k] = np.where(tk, new[:, 2], vel[k, 2])
        if tk.any():
            vs = new[:, 2]
            alt3 = asas_altitude(z, vs, tv[k], dv[k, 2], goal[k, 2], ap_vs[k], look[k], self.options.bluesky_compat)
            alt = np.where(tk, alt3, alt)
        # swvsact: in the (margin) zone horizontally and predicted inside 1.2 H next step
        if gi.shape[0]:
            hor = np.hypot(d[:, 0], d[:, 1]) < rpz
            ver = np.abs(d[:, 2] + vrel[:, 2] * T) < hpz / self.options.margin_v * max(self.options.margin_v,
                                                                                       _VSACT_FACTOR)
            hold = np.zeros(upd.shape[0], dtype=bool)
            both = hor & ver
            hold[gi[both]] = True
            hold[gj[both]] = True
            alt = np.where(hold[k], z, alt)
        mem.alt[k] = alt

    def _resume(self, mem, gi, gj, pos, vel, heading, active, sep_h, sens, bn, npos=None, nvel=None,
                ordered: bool | None = None) -> np.ndarray:
        """BlueSky ``resumenav``: update the remembered pairs; (B*N,) bool under resolution.

        With a broadcast picture (``npos``, ``nvel`` (B*N, 3)) the pairs are ordered
        (ownship a, intruder c), judged from a's view (c's report, c's reported track), and
        only the ownship is under resolution through them. ``ordered=True`` without a picture:
        the same on the true states (per-aircraft lookaheads).
        """
        ordered = npos is not None if ordered is None else ordered
        keys = gi * bn + gj
        pairs = np.union1d(mem.pairs, keys) if keys.shape[0] else mem.pairs
        reso = np.zeros(bn, dtype=bool)
        if pairs.shape[0] == 0:
            mem.pairs = _EMPTY_KEYS
            return reso
        a, c = pairs // bn, pairs % bn
        seen = npos is not None
        cpos, cvel = (npos, nvel) if seen else (pos, vel)
        d = cpos[c, :2] - pos[a, :2]
        vr = cvel[c, :2] - vel[a, :2]
        past = np.einsum("ij,ij->i", d, vr) > 0.0
        hdist = np.hypot(d[:, 0], d[:, 1])
        rpz = np.maximum(sep_h[a], sep_h[c])
        hor_los = hdist < rpz
        head_c = np.arctan2(cvel[c, 1], cvel[c, 0]) if seen else heading[c]
        bouncing = (np.abs(wrap_angle(heading[a] - head_c)) < BOUNCE_ANGLE) & (hdist < rpz * self.options.margin_h)
        d3 = cpos[c] - pos[a]
        sensed = np.sqrt(np.einsum("ij,ij->i", d3, d3)) <= sens[a]
        keep = active[a] & active[c] & sensed & (~past | hor_los | bouncing)
        mem.pairs = pairs[keep]
        reso[a[keep]] = True
        if not ordered:
            reso[c[keep]] = True
        return reso

    # ------------------------------------------------------------------ single env
    def reset(self, env: "EnvView | None" = None) -> None:
        """Forget all memory and zero the stats (:meth:`reset_memory`; call it after ``env.reset``)."""
        self.reset_memory()

    def act(self, env: "EnvView") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents of one env (:func:`baselines.adapter.act`)."""
        return adapter.act(self, env)


def _per_aircraft_lookahead(lookahead: np.ndarray, active: np.ndarray, look_b: np.ndarray, b: int,
                            n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate (B, N) per-aircraft lookaheads; (per-copy detection lookahead (B,), per-aircraft
    (B*N,) or None where every copy's flying aircraft share one value).

    Copies without a flying aircraft keep ``look_b``; otherwise a copy detects at its flying
    aircraft's largest lookahead.
    """
    la = np.asarray(lookahead, dtype=np.float64)
    if la.shape != (b, n) or not np.all(np.isfinite(la)) or np.any(la <= 0):
        raise ValueError(f"lookahead must be finite times > 0 of shape ({b}, {n}), got {getattr(la, 'shape', None)}")
    act = active.reshape(b, n)
    hi = np.max(np.where(act, la, -np.inf), axis=1)
    lo = np.min(np.where(act, la, np.inf), axis=1)
    any_ = act.any(axis=1)
    out_b = np.where(any_, hi, look_b)
    if np.all(~any_ | (hi == lo)):
        return out_b, None
    return out_b, la.reshape(b * n)


def _three_d_mask(three_d: np.ndarray | None, method: str, b: int, n: int) -> np.ndarray:
    """(B*N,) bool: True where an aircraft flies MVP's 3D command (``three_d``, or ``method`` for all)."""
    if three_d is None:
        return np.full(b * n, method == "3d")
    m = np.asarray(three_d)
    if m.shape != (b, n) or m.dtype != bool:
        raise ValueError(f"three_d must be a bool array of shape ({b}, {n}), got "
                         f"{getattr(m, 'dtype', None)} {getattr(m, 'shape', None)}")
    return m.reshape(b * n)


def _mvp_pairs_by_lookahead(d, vrel, tcpa, tlos, rpz, hpz, look_p, head_on):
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
