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

import functools

import numpy as np

from .sim.scratch import Scratch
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


def _nearest_seen(own: np.ndarray, seen: np.ndarray, active: np.ndarray, k: int, radius: float) -> np.ndarray:
    """(N, k) int64 indices of the K nearest active others by their broadcast positions.

    Args: own (N, 3) true positions, seen (N, 3) broadcast positions (vertical scaled alike),
    active (N,) bool, k, radius. Aircraft i's candidates are the other active slots j with
    ``|seen_j - own_i| <= radius``, nearest first; -1 where absent.
    """
    from scipy.spatial import cKDTree

    n = own.shape[0]
    idx = np.full((n, k), -1, dtype=np.int64)
    act = np.flatnonzero(active)
    if act.size < 2 or k == 0:
        return idx
    kk = min(k + 1, act.size)  # one more: i's own report may be among the nearest
    dd, ii = cKDTree(seen[act]).query(own[act], k=kk, distance_upper_bound=radius)
    dd, ii = dd.reshape(act.size, kk), ii.reshape(act.size, kk)
    ok = np.isfinite(dd)
    jj = np.where(ok, act[np.minimum(ii, act.size - 1)], -1)
    jj[jj == act[:, None]] = -1  # drop i itself
    # keep the first k valid, in distance order (stable: -1 entries move to the end)
    order = np.argsort(jj < 0, axis=1, kind="stable")[:, :k]
    sel = np.take_along_axis(jj, order, axis=1)
    idx[act, : sel.shape[1]] = sel
    return idx


def build_observations(
    pos: np.ndarray,
    heading: np.ndarray,
    vel: np.ndarray | None,
    u: np.ndarray,
    w_vert: np.ndarray,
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
    geometry: tuple | None = None,
    pair_sh: np.ndarray | None = None,
    pair_sv: np.ndarray | None = None,
    scratch: Scratch | None = None,
    pos_xy: np.ndarray | None = None,
    goal_xy: np.ndarray | None = None,
    seen_pos: np.ndarray | None = None,
    seen_vel: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of every slot of B copies, (B, N, OWN_DIM + K * NEIGHBOUR_DIM) float32.

    Horizontal vectors are handled as complex numbers ``x + iy``: turning one into the
    aircraft's heading frame (forward, left) is the product with ``exp(-i phi)``.

    Args:
        pos: (B, N, 3) C-contiguous float64. heading: (B, N) rad. vel: (B, N, 3) current
            velocities, or None (the dense path does not read them; the sparse path then
            derives them from heading, u and w). u, w_vert: (B, N) horizontal and vertical
            speed. goal: (B, N, 3) C-contiguous float64. goal_heading: (B, N).
            active: (B, N) bool (inactive slots still get their own features, but are never
            anyone's neighbour).
        static_own: (B, N, 5) the constant limit features (entries 8-12).
        u_desired: (B, N). sep_h, sep_v: (B, N). v_scale: (B,) S_h / S_v used to scale vertical
            distances. goal_scale: (B,) L_goal. sensing_radius: (B,) R_s. k: K. clip: bound.
        geometry: optional (rxy, rz, dh, s), each (B, N, N), of ``pos``: ``[b, i, j]`` for
            ``q_j - q_i`` (rxy complex horizontal, rz vertical), dh = |rxy|, s the normalised
            separation; as the simulator's proximity test left them (dense path only).
        pair_sh, pair_sv: optional (B, N, N) pair zones (computed from sep_h/sep_v if absent).
        scratch: optional :class:`~nfair_env.sim.scratch.Scratch` for the work arrays.
        pos_xy, goal_xy: optional (B, N) complex views ``x + iy`` of pos and goal.
        seen_pos, seen_vel: optional (B, N, 3) broadcast picture of every slot
            (:mod:`nfair_env.surveillance`). When given, the neighbour features (relative
            position and velocity, s_ij, the nearest-K selection within R_s) use the picture
            for the neighbours and the truth (``pos``, ``heading``, ``u``, ``w``) for the own
            aircraft; a given ``geometry`` (of the truth) is then turned into the picture's in
            place. None: neighbours are seen as they are.
    """
    b, n = pos.shape[:2]
    if pos_xy is None or goal_xy is None:
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        goal = np.ascontiguousarray(goal, dtype=np.float64)
        pos_xy = pos[..., :2].view(np.complex128)[..., 0]
        goal_xy = goal[..., :2].view(np.complex128)[..., 0]
    w = scratch if scratch is not None else Scratch()
    dim = OWN_DIM + k * NEIGHBOUR_DIM
    out = w.get("obs", (b, n, dim))
    rot = np.empty(heading.shape, np.complex128)  # exp(-i phi): world -> heading frame
    c = rot.real
    np.cos(heading, out=c)
    s = np.sin(heading)
    np.negative(s, out=rot.imag)
    inv = (1.0 / goal_scale)[:, None]
    pxy = pos_xy
    gxy = goal_xy - pxy
    gxy *= rot
    gxy *= inv
    out[..., 0:2].view(np.complex128)[..., 0] = gxy
    gz = (goal[..., 2] - pos[..., 2]) * (v_scale[:, None] * inv)
    out[..., 2] = gz
    np.hypot(np.abs(gxy), gz, out=out[..., 3])
    dh = goal_heading - heading
    out[..., 4] = np.sin(dh)
    out[..., 5] = np.cos(dh)
    inv_ud = 1.0 / u_desired
    w_ = w_vert
    out[..., 6] = u * inv_ud
    out[..., 7] = w_ * inv_ud
    out[..., 8:13] = static_own
    if k > 0 and n > 1:
        if n <= DENSE_MAX_N:
            nbr = None
            own_v = np.conjugate(rot) * u
            if seen_pos is not None:
                sp = np.ascontiguousarray(seen_pos, dtype=np.float64)
                sv = np.ascontiguousarray(seen_vel, dtype=np.float64)
                nbr = (sp[..., :2].view(np.complex128)[..., 0], sp[..., 2], sv[..., :2].view(np.complex128)[..., 0],
                       sv[..., 2])
            _dense_neighbours(out, pxy, pos[..., 2], own_v, w_, rot, active, inv_ud, sep_h, sep_v,
                              v_scale, sensing_radius, k, geometry, pair_sh, pair_sv, w, nbr)
        else:
            if vel is None:
                vel = np.stack([u * c, u * s, w_vert], axis=-1)
            for bb in range(b):  # per copy: one spatial index each
                _sparse_neighbours(out[bb], pos[bb], vel[bb], c[bb], s[bb], active[bb], u_desired[bb], sep_h[bb],
                                   sep_v[bb], float(v_scale[bb]), float(sensing_radius[bb]), k,
                                   None if seen_pos is None else seen_pos[bb],
                                   None if seen_vel is None else seen_vel[bb])
    else:
        out[..., OWN_DIM:] = 0.0
    np.minimum(out, clip, out=out)
    res = np.empty((b, n, dim), np.float32)
    np.maximum(out, -clip, out=res, casting="same_kind")
    return res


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


def _dense_neighbours(out, pxy, pz, vxy, vz, rot, active, inv_ud, sep_h, sep_v, v_scale, radius, k,
                      geometry=None, pair_sh=None, pair_sv=None, scratch=None, nbr=None) -> None:
    """K nearest neighbours from (B, N, N) matrices, written into ``out[..., OWN_DIM:]``.

    Args: out (B, N, D); pxy (B, N) complex positions; pz (B, N); vxy (B, N) complex
    horizontal velocities; vz (B, N); rot (B, N) exp(-i phi); nbr: None (neighbours as they
    are) or (nxy, nz, nvxy, nvz), the neighbours' broadcast positions and velocities in the
    same forms (pair [b, i, j] then uses i's own state and j's broadcast one); the rest as
    :func:`build_observations`.
    """
    b, n = pxy.shape
    nxy, nz, nvxy, nvz = (pxy, pz, vxy, vz) if nbr is None else nbr
    w = scratch if scratch is not None else Scratch()
    shape = (b, n, n)
    if geometry is not None and nbr is not None:
        # the picture's geometry from the truth's, in place in its (consumed) arrays:
        # seen_j - q_i = (q_j - q_i) + (seen_j - q_j), one broadcast add per component
        rxy, rz, dh, sn = geometry
        rxy += (nxy - pxy)[:, None, :]
        rz += (nz - pz)[:, None, :]
        np.abs(rxy, out=dh)
        if pair_sh is None:
            pair_sh = pair_zone(sep_h[:, :, None], sep_h[:, None, :])
            pair_sv = pair_zone(sep_v[:, :, None], sep_v[:, None, :])
        normalised_separation(dh, rz, pair_sh, pair_sv, out=sn, work=w.get("o_key", shape))
    elif geometry is None:
        rxy = np.subtract(nxy[:, None, :], pxy[:, :, None], out=w.get("o_rxy", shape, np.complex128))
        rz = np.subtract(nz[:, None, :], pz[:, :, None], out=w.get("o_rz", shape))
        dh = np.abs(rxy, out=w.get("o_dh", shape))
        if pair_sh is None:
            pair_sh = pair_zone(sep_h[:, :, None], sep_h[:, None, :])
            pair_sv = pair_zone(sep_v[:, :, None], sep_v[:, None, :])
        sn = normalised_separation(dh, rz, pair_sh, pair_sv, out=w.get("o_sn", shape), work=w.get("o_key", shape))
    else:
        rxy, rz, dh, sn = geometry
    vs = v_scale[:, None, None]
    rzs = np.multiply(rz, vs, out=w.get("o_rzs", shape))
    d2 = np.hypot(dh, rzs, out=w.get("o_d2", shape))  # distance with the vertical scaled by S_h / S_v
    ok = np.less_equal(d2, radius[:, None, None], out=w.get("o_ok", shape, bool))
    if np.count_nonzero(active) != active.size:
        ok &= active[:, None, :]
        ok &= active[:, :, None]
    ok &= _not_self(n)
    kk = min(k, n - 1)
    key = w.get("o_key", shape)
    key.fill(np.inf)
    np.copyto(key, d2, where=ok)
    order = np.argsort(key, axis=2, kind="stable")  # ties keep slot order
    if kk < n:
        order = order[:, :, :kk]  # nearest first
    gshape = (b, n, kk)
    flat = np.add(order, _row_base(b, n), out=w.get("o_flat", gshape, np.int64))  # into flattened (B*N*N)
    jflat = np.add(order, _copy_base(b, n), out=w.get("o_jflat", gshape, np.int64))  # into flattened (B*N)
    inv_r = (1.0 / radius)[:, None, None]
    f = out[..., OWN_DIM : OWN_DIM + kk * NEIGHBOUR_DIM].reshape(b, n, kk, NEIGHBOUR_DIM)
    rot_k = rot[..., None]
    gc = w.get("o_gc", gshape, np.complex128)
    gr = w.get("o_gr", gshape)
    gc = _gather(rxy, flat, gc)
    gc *= rot_k * inv_r
    f[..., 0:2].view(np.complex128)[..., 0] = gc
    gr = _gather(rzs, flat, gr)
    gr *= inv_r
    f[..., 2] = gr
    iu = inv_ud[..., None]
    gc = _gather(nvxy, jflat, gc)
    gc -= vxy[..., None]
    gc *= rot_k * iu
    f[..., 3:5].view(np.complex128)[..., 0] = gc
    gr = _gather(nvz, jflat, gr)
    gr -= vz[..., None]
    gr *= iu
    f[..., 5] = gr
    f[..., 6] = _gather(sn, flat, gr)
    present = _gather(ok, flat, w.get("o_present", gshape, bool))
    f[..., 7] = present
    if np.count_nonzero(present) != present.size:
        f *= present[..., None]
    out[..., OWN_DIM + kk * NEIGHBOUR_DIM :] = 0.0


#: Below this many gathered entries, fancy indexing (a fresh array) is cheaper than ``take(out=)``.
_SMALL_GATHER = 4096


def _gather(src: np.ndarray, idx: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``src.ravel()[idx]``, written into ``out`` for large gathers (no fresh pages per step)."""
    if idx.size < _SMALL_GATHER:
        return src.ravel()[idx]
    return np.take(src.ravel(), idx, out=out)


@functools.lru_cache(maxsize=64)
def _not_self(n: int) -> np.ndarray:
    """(N, N) bool, False on the diagonal (read-only, cached)."""
    m = ~np.eye(n, dtype=bool)
    m.setflags(write=False)
    return m


@functools.lru_cache(maxsize=64)
def _row_base(b: int, n: int) -> np.ndarray:
    """(B, N, 1) offsets ``(b * N + i) * N`` of the rows of flattened (B, N, N) matrices (cached)."""
    base = (np.arange(b * n, dtype=np.int64) * n).reshape(b, n, 1)
    base.setflags(write=False)
    return base


@functools.lru_cache(maxsize=64)
def _copy_base(b: int, n: int) -> np.ndarray:
    """(B, 1, 1) offsets ``b * N`` of the copies in flattened (B, N) arrays (cached)."""
    base = (np.arange(b, dtype=np.int64) * n).reshape(b, 1, 1)
    base.setflags(write=False)
    return base


def _sparse_neighbours(out, pos, vel, c, s, active, ud, sep_h, sep_v, v_scale, radius, k, seen_pos=None,
                       seen_vel=None) -> None:
    """One copy: out (N, D), pos (N, 3), ... (N,); seen_pos, seen_vel: (N, 3) the broadcast
    picture of the neighbours (None: as they are)."""
    n = pos.shape[0]
    scale = np.array([1.0, 1.0, v_scale])
    if seen_pos is None:
        idx, _ = nearest_neighbours(pos * scale, active, k, radius)
        npos, nvel = pos, vel
    else:
        idx = _nearest_seen(pos * scale, seen_pos * scale, active, k, radius)
        npos, nvel = seen_pos, seen_vel
    present = idx >= 0
    j = np.where(present, idx, 0)
    f = _pair_features(
        npos[j] - pos[:, None, :], nvel[j] - vel[:, None, :], c[:, None], s[:, None], ud[:, None],
        pair_zone(sep_h[:, None], sep_h[j]), pair_zone(sep_v[:, None], sep_v[j]), v_scale, 1.0 / radius,
    )
    f *= present[..., None]
    out[:, OWN_DIM:] = f.reshape(n, k * NEIGHBOUR_DIM)
