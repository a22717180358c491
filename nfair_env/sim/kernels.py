"""The core kernels, each written once: velocity, pair zone, normalised separation, LoS,
collision, CPA.

Used by the simulator step, the observations, the scenario families, rendering, the replay and
:func:`nfair_env.conflicts.detect`. All functions are elementwise over leading axes, so they
serve dense per-copy matrices ``(B, N, N)`` and sparse pair lists ``(P,)`` alike.

Conventions: a pair's relative position is ``d = q_j - q_i`` (length units); its zone is
the larger of the two aircraft's (``S_h = max(sep_h_i, sep_h_j)``, ``S_v`` likewise).
"""

from __future__ import annotations

import numpy as np

#: Up to this many aircraft per copy, pairwise work is dense ((B, N, N) matrices with a
#: masked diagonal); above it, it uses a spatial index per copy (``scipy.spatial.cKDTree``).
#: Measured here: dense is faster up to 100 for the simulator (N = 100: 122k vs 101k
#: agent-steps/s) and for ``conflicts.detect`` (0.12 vs 0.28 ms). A dense step holds a few
#: (B, N, N) float64 work arrays: ~80 MB each at B = 1024, N = 100.
DENSE_MAX_N = 100


def horizontal_distance(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """(...,) ``hypot(dx, dy)`` (length units): the one horizontal-distance formula."""
    return np.hypot(dx, dy)


def velocity(u: np.ndarray, heading: np.ndarray, w: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(..., 3) velocity ``[u cos(phi), u sin(phi), w]`` (length/time) of aircraft states.

    Args:
        u: (...,) horizontal speeds (length/time). heading: (...,) headings phi (rad,
            counter-clockwise from +x). w: (...,) vertical speeds (length/time).
        out: optional (..., 3) array for the result (default: a new one of the inputs' dtype,
            ``np.result_type(u, heading, w)``).
    """
    if out is None:
        shape = np.broadcast_shapes(np.shape(u), np.shape(heading), np.shape(w))
        out = np.empty(shape + (3,), dtype=np.result_type(u, heading, w))
    np.multiply(u, np.cos(heading), out=out[..., 0])
    np.multiply(u, np.sin(heading), out=out[..., 1])
    out[..., 2] = w
    return out


def normalised_separation(dh: np.ndarray, dz: np.ndarray, sep_h: np.ndarray | float, sep_v: np.ndarray | float,
                          out: np.ndarray | None = None, work: np.ndarray | None = None) -> np.ndarray:
    """(...,) ``s = max(d_h / S_h, |dz| / S_v)`` (dimensionless; < 1 is a loss of separation).

    Args:
        dh: (...,) horizontal distances, >= 0. dz: (...,) vertical offsets (length units).
        sep_h, sep_v: the pair's zone (already the larger of the two aircraft's), > 0,
            broadcastable to ``dh``.
        out, work: optional arrays of the result's shape for the result and a temporary.

    ``s < 1`` exactly when ``d_h < S_h`` and ``|dz| < S_v``: for positive finite values IEEE
    division preserves the strict order against 1, so this is BlueSky's LoS test.
    """
    if out is None:
        return np.maximum(dh / sep_h, np.abs(dz) / sep_v)
    np.divide(dh, sep_h, out=out)
    t = np.abs(dz, out=work)
    np.divide(t, sep_v, out=t)
    return np.maximum(out, t, out=out)


def offset_separation(d: np.ndarray, sep_h: np.ndarray | float, sep_v: np.ndarray | float) -> np.ndarray:
    """(...,) normalised separation of relative positions: positions to ``s_ij``.

    Args:
        d: (..., 3) relative positions ``q_j - q_i`` (length units).
        sep_h, sep_v: the pairs' zone (:func:`pair_zone` of the two aircraft's), > 0,
            broadcastable to ``d[..., 0]`` (length units).

    Returns:
        (...,) ``s = max(hypot(dx, dy) / S_h, |dz| / S_v)`` (dimensionless; :func:`in_los` below 1),
        the :func:`normalised_separation` of :func:`horizontal_distance`.
    """
    return normalised_separation(horizontal_distance(d[..., 0], d[..., 1]), d[..., 2], sep_h, sep_v)


#: Relative tolerance of a zone's boundary. Flight levels in metres are not exact: FL300 -
#: FL290 is 304.7999999999993 m, a hair inside a 304.8 m (1000 ft) zone, so an exact test reads
#: two level aircraft one vertical minimum apart as a loss of separation for as long as they
#: overlap horizontally (BlueSky issue #345 has the same artefact). Pairs within this fraction
#: of the boundary count as separated.
BOUNDARY_TOL = 1e-9
#: Normalised separation below which a pair is in LoS: ``1 - BOUNDARY_TOL``.
LOS_BELOW = 1.0 - BOUNDARY_TOL


def in_los(norm_sep: np.ndarray) -> np.ndarray:
    """(...,) bool: loss of separation, ``s < 1 - BOUNDARY_TOL`` (BlueSky's strict ``s < 1``, less
    the rounding of flight levels in metres: :data:`BOUNDARY_TOL`)."""
    return norm_sep < LOS_BELOW


def on_vertical_boundary(dz: np.ndarray, dvs: np.ndarray, hpz: np.ndarray | float, lookahead: np.ndarray | float,
                         tol: float = BOUNDARY_TOL) -> np.ndarray:
    """(M,) bool: level pairs sitting on (or outside) the vertical boundary of their zone.

    A pair is level when its relative vertical speed moves it by at most ``tol * H`` over the
    lookahead (``|dvs| T <= tol H``), and on the boundary when ``|dz| >= H (1 - tol)``. Such a
    pair is vertically separated, whatever rounding put its altitudes in metres
    (:data:`BOUNDARY_TOL`); exact state-based detection (and BlueSky's, issue #345) reads it as
    a loss of vertical separation that lasts forever, so a conflict whenever the two only cross
    horizontally.

    Args:
        dz: (M,) relative altitudes z_j - z_i; dvs: (M,) relative vertical speeds.
        hpz: the pairs' zone half-heights (no margin), scalar or (M,).
        lookahead: scalar or (M,) detection lookahead (time units).
        tol: relative tolerance >= 0 (0: nothing is on the boundary but ``|dz| >= H``).
    """
    h = np.asarray(hpz, dtype=np.float64)
    return (np.abs(dvs) * lookahead <= tol * h) & (np.abs(dz) >= h * (1.0 - tol))


def in_collision(dh: np.ndarray, dz: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(...,) bool: 3D centre distance < r_i + r_j (strict); ``contact`` = r_i + r_j."""
    return np.hypot(dh, dz) < contact


def pair_zone(sep_i: np.ndarray, sep_j: np.ndarray) -> np.ndarray:
    """(...,) the pairs' zone dimension ``max(S_i, S_j)``: the larger of the two aircraft's values.

    Args:
        sep_i, sep_j: broadcastable per-aircraft zone radii or half-heights (length units), e.g.
            ``sep_h[:, None]`` and ``sep_h[None, :]`` for an (N, N) matrix of pairs.
    """
    return np.maximum(sep_i, sep_j)


def horizontal_cpa(dx, dy, dvx, dvy, dv2_floor: float):
    """Horizontal closest point of approach of pairs (BlueSky StateBased).

    Args:
        dx, dy: (...,) relative position ``q_j - q_i``. dvx, dvy: (...,) relative velocity
            ``v_j - v_i``. dv2_floor: floor on ``|dv|^2`` (BlueSky: 1e-6 m^2/s^2).

    Returns:
        (tcpa, dcpa2, dv2): time to CPA (``-(d . dv) / |dv|^2``, negative in the past), the
        squared distance at CPA (``| |d|^2 - tcpa^2 |dv|^2 |``) and the floored ``|dv|^2``.
    """
    dv2 = np.maximum(dvx * dvx + dvy * dvy, dv2_floor)
    tcpa = -(dx * dvx + dy * dvy) / dv2
    dcpa2 = np.abs(dx * dx + dy * dy - tcpa * tcpa * dv2)
    return tcpa, dcpa2, dv2
