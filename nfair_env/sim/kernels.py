"""The pairwise kernels, each written once: normalised separation, LoS, collision, CPA.

Used by the simulator step, the observations, the scenario families, rendering and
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


def normalised_separation(dh: np.ndarray, dz: np.ndarray, sep_h: np.ndarray, sep_v: np.ndarray,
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


def in_los(norm_sep: np.ndarray) -> np.ndarray:
    """(...,) bool: loss of separation, ``s < 1`` (strict, as BlueSky)."""
    return norm_sep < 1.0


def in_collision(dh: np.ndarray, dz: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(...,) bool: 3D centre distance < r_i + r_j (strict); ``contact`` = r_i + r_j."""
    return np.hypot(dh, dz) < contact


def pair_zone(sep_i: np.ndarray, sep_j: np.ndarray) -> np.ndarray:
    """The pair's zone dimension: the larger of the two aircraft's values."""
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
