"""Per-aircraft observation vectors (float32, fixed size, zero-padded).

Layout of one aircraft's vector (length ``OWN_DIM + K * NEIGHBOUR_DIM``):

own (13):
    0-2  goal position relative to the aircraft, in its heading frame (forward, left, up),
         horizontal / L_goal, vertical / (L_goal * S_v / S_h); L_goal = workspace radius
    3    3D distance to goal / L_goal (vertical scaled as above)
    4-5  sin, cos of (goal_heading - heading)
    6-7  u / u_d, w / u_d
    8-12 limits in use: u_min / u_d, u_max / u_d, tan(alpha_C), tan(alpha_D),
         omega_max * R_s / u_d (turn capability over the time to cross the sensing radius)
per neighbour k < K (8 each), the K nearest active aircraft within the sensing radius R_s
(distance with vertical scaled by S_h / S_v), nearest first:
    0-2  relative position in the own heading frame / R_s (vertical scaled by S_h / S_v)
    3-5  relative velocity in the own heading frame / u_d
    6    normalised separation s_ij = max(d_h / S_h, |dz| / S_v) (< 1 is a loss of separation)
    7    presence mask (1 present, 0 padding; padded slots are all zero)

Every entry is clipped to [-obs_clip, obs_clip], the bounds of the observation Box, so the
observation is always finite and inside its space.
"""

from __future__ import annotations

import numpy as np

from .sim.kernels import DENSE_MAX_N, horizontal_distance, normalised_separation, pair_zone

OWN_DIM = 13
NEIGHBOUR_DIM = 8


def observation_size(n_neighbours: int) -> int:
    """Length of one aircraft's observation for K = ``n_neighbours``."""
    return OWN_DIM + n_neighbours * NEIGHBOUR_DIM


def nearest_neighbours(
    pos_scaled: np.ndarray, active: np.ndarray, k: int, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """K nearest active neighbours within ``radius`` of every aircraft.

    Args:
        pos_scaled: (N, 3) positions with the vertical axis scaled by S_h / S_v.
        active: (N,) bool. k: neighbours wanted. radius: sensing radius.

    Returns:
        (idx (N, k) int64, -1 where absent; dist (N, k) float64, inf where absent).
    """
    n = pos_scaled.shape[0]
    if k == 0 or n < 2:
        return np.full((n, k), -1, dtype=np.int64), np.full((n, k), np.inf)
    if n <= DENSE_MAX_N:
        diff = pos_scaled[None, :, :] - pos_scaled[:, None, :]
        d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        bad = ~(active[None, :] & active[:, None])
        np.fill_diagonal(bad, True)
        d[bad | (d > radius)] = np.inf
        kk = min(k, n - 1)
        order = np.argsort(d, axis=1, kind="stable")[:, :kk]
        dist = np.take_along_axis(d, order, axis=1)
        idx = np.where(np.isfinite(dist), order, -1)
    else:
        from scipy.spatial import cKDTree

        act = np.flatnonzero(active)
        idx = np.full((n, k), -1, dtype=np.int64)
        dist = np.full((n, k), np.inf)
        if act.size >= 2:
            tree = cKDTree(pos_scaled[act])
            kk = min(k + 1, act.size)
            dd, ii = tree.query(pos_scaled[act], k=kk, distance_upper_bound=radius)
            dd, ii = dd.reshape(act.size, kk)[:, 1:], ii.reshape(act.size, kk)[:, 1:]  # drop self
            ok = np.isfinite(dd)
            ii = np.where(ok, act[np.minimum(ii, act.size - 1)], -1)
            idx[act, : kk - 1] = ii
            dist[act, : kk - 1] = dd
    if idx.shape[1] < k:  # fewer aircraft than K: pad
        pad = k - idx.shape[1]
        idx = np.pad(idx, ((0, 0), (0, pad)), constant_values=-1)
        dist = np.pad(dist, ((0, 0), (0, pad)), constant_values=np.inf)
    return idx, dist


def build_observations(
    pos: np.ndarray,
    heading: np.ndarray,
    vel: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    goal: np.ndarray,
    goal_heading: np.ndarray,
    active: np.ndarray,
    static_own: np.ndarray,
    u_desired: np.ndarray,
    sep_h: np.ndarray,
    sep_v: np.ndarray,
    v_scale: np.ndarray,
    goal_scale: np.ndarray,
    sensing_radius: np.ndarray,
    k: int,
    clip: float,
    rel: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of every slot of B copies, (B, N, OWN_DIM + K * NEIGHBOUR_DIM) float32.

    Args:
        pos: (B, N, 3). heading: (B, N) rad. vel: (B, N, 3) current velocities. u, w: (B, N).
        goal: (B, N, 3). goal_heading: (B, N). active: (B, N) bool (inactive slots still get
            their own features, but are never anyone's neighbour).
        static_own: (B, N, 5) the constant limit features (entries 8-12).
        u_desired: (B, N). sep_h, sep_v: (B, N). v_scale: (B,) S_h / S_v used to scale vertical
            distances. goal_scale: (B,) L_goal. sensing_radius: (B,) R_s. k: K. clip: bound.
        rel: optional (B, N, N, 3) relative positions ``q_j - q_i`` of ``pos`` (reused from
            the step's proximity test; dense path only).
    """
    b, n = pos.shape[:2]
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty((b, n, OWN_DIM + k * NEIGHBOUR_DIM), dtype=np.float64)
    g = goal - pos
    inv = (1.0 / goal_scale)[:, None]
    gx, gy = g[..., 0], g[..., 1]
    np.multiply(c * gx + s * gy, inv, out=out[..., 0])
    np.multiply(c * gy - s * gx, inv, out=out[..., 1])
    np.multiply(g[..., 2], (v_scale[:, None] * inv), out=out[..., 2])
    own = out[..., 0:3]
    np.sqrt(np.einsum("bnk,bnk->bn", own, own), out=out[..., 3])
    dh = goal_heading - heading
    np.sin(dh, out=out[..., 4])
    np.cos(dh, out=out[..., 5])
    np.divide(u, u_desired, out=out[..., 6])
    np.divide(w, u_desired, out=out[..., 7])
    out[..., 8:13] = static_own
    if k > 0 and n > 1:
        if n <= DENSE_MAX_N:
            _dense_neighbours(out, pos, vel, c, s, active, u_desired, sep_h, sep_v, v_scale, sensing_radius, k, rel)
        else:
            for bb in range(b):  # per copy: one spatial index each
                _sparse_neighbours(out[bb], pos[bb], vel[bb], c[bb], s[bb], active[bb], u_desired[bb], sep_h[bb],
                                   sep_v[bb], float(v_scale[bb]), float(sensing_radius[bb]), k)
    else:
        out[..., OWN_DIM:] = 0.0
    np.clip(out, -clip, clip, out=out)
    return out.astype(np.float32)


def _pair_features(rp, rv, c, s, ud, sh, sv, v_scale, inv_radius) -> np.ndarray:
    """(..., 8) neighbour features from relative positions/velocities (..., 3) and own c, s, ud."""
    f = np.empty(rp.shape[:-1] + (NEIGHBOUR_DIM,))
    rx, ry, rz = rp[..., 0], rp[..., 1], rp[..., 2]
    np.multiply(c * rx + s * ry, inv_radius, out=f[..., 0])
    np.multiply(c * ry - s * rx, inv_radius, out=f[..., 1])
    np.multiply(rz, v_scale * inv_radius, out=f[..., 2])
    inv_ud = 1.0 / ud
    vx, vy = rv[..., 0], rv[..., 1]
    np.multiply(c * vx + s * vy, inv_ud, out=f[..., 3])
    np.multiply(c * vy - s * vx, inv_ud, out=f[..., 4])
    np.multiply(rv[..., 2], inv_ud, out=f[..., 5])
    f[..., 6] = normalised_separation(horizontal_distance(rx, ry), rz, sh, sv)
    f[..., 7] = 1.0
    return f


def _dense_neighbours(out, pos, vel, c, s, active, ud, sep_h, sep_v, v_scale, radius, k, rel=None) -> None:
    b, n = pos.shape[:2]
    rp = pos[:, None, :, :] - pos[:, :, None, :] if rel is None else rel  # (B, N, N, 3): [b, i, j] = q_j - q_i
    vs = v_scale[:, None, None]
    d2 = rp[..., 0] ** 2 + rp[..., 1] ** 2 + (rp[..., 2] * vs) ** 2
    ok = active[:, None, :] & active[:, :, None] & (d2 <= (radius * radius)[:, None, None])
    ok.reshape(b, n * n)[:, :: n + 1] = False
    d2 = np.where(ok, d2, np.inf)
    kk = min(k, n - 1)
    order = np.argsort(d2, axis=2)[:, :, :kk] if kk < n else np.argsort(d2, axis=2)
    present = np.take_along_axis(ok, order, axis=2)
    rpk = np.take_along_axis(rp, order[..., None], axis=2)
    flat = (order + (np.arange(b) * n)[:, None, None]).reshape(-1)
    vel2 = vel.reshape(b * n, 3)
    rvk = vel2[flat].reshape(b, n, kk, 3) - vel[:, :, None, :]
    f = _pair_features(
        rpk, rvk, c[..., None], s[..., None], ud[..., None],
        pair_zone(sep_h[..., None], sep_h.reshape(-1)[flat].reshape(b, n, kk)),
        pair_zone(sep_v[..., None], sep_v.reshape(-1)[flat].reshape(b, n, kk)),
        vs, (1.0 / radius)[:, None, None],
    )
    f *= present[..., None]
    out[..., OWN_DIM : OWN_DIM + kk * NEIGHBOUR_DIM] = f.reshape(b, n, kk * NEIGHBOUR_DIM)
    out[..., OWN_DIM + kk * NEIGHBOUR_DIM :] = 0.0


def _sparse_neighbours(out, pos, vel, c, s, active, ud, sep_h, sep_v, v_scale, radius, k) -> None:
    """One copy: out (N, D), pos (N, 3), ... (N,)."""
    n = pos.shape[0]
    idx, _ = nearest_neighbours(pos * np.array([1.0, 1.0, v_scale]), active, k, radius)
    present = idx >= 0
    j = np.where(present, idx, 0)
    f = _pair_features(
        pos[j] - pos[:, None, :], vel[j] - vel[:, None, :], c[:, None], s[:, None], ud[:, None],
        pair_zone(sep_h[:, None], sep_h[j]), pair_zone(sep_v[:, None], sep_v[j]), v_scale, 1.0 / radius,
    )
    f *= present[..., None]
    out[:, OWN_DIM:] = f.reshape(n, k * NEIGHBOUR_DIM)
