"""The global state for centralised critics (PettingZoo's ``state()``), batched.

A pure function of the traffic and the scenario arrays, with a leading batch axis
(B copies x N slots); the field names are those of :class:`nfair_env.sim.state.Traffic`
and :class:`nfair_env.sim.state.ScenarioBatch`, so the batched simulator and the
single-env ``NfairParallelEnv.state()`` (B = 1) share it.

**Layout**: ``(B, N * STATE_FEATURES)`` float32, slot-major: slot i occupies columns
``[i * F, (i + 1) * F)`` with F = :data:`STATE_FEATURES` = 13 features, in this order
(:data:`STATE_FEATURE_NAMES`):

====  ============  =====================================================================
col   name          value (fixed normalisation)
====  ============  =====================================================================
0-2   pos_x/y/z     position relative to the workspace: (x, y) minus the centre divided by
                    the workspace radius; z minus the centre's z divided by the radius
                    for a sphere, minus the band's middle divided by half the band height
                    for a cylinder
3-4   sin/cos_hdg   sin(phi), cos(phi) of the heading
5     u             horizontal speed / u_desired of the slot
6     w             vertical speed / u_desired of the slot
7-9   goal_x/y/z    the goal, normalised as the position
10-11 sin/cos_goal  sin, cos of the desired final heading
12    active        1.0 while the aircraft flies, else 0.0
====  ============  =====================================================================

Finished (inactive) slots are all zeros (so ``active`` = 0 and the rest carry no stale
values). Every value is clipped to the bounds of :func:`state_space` (positions, goals
and speeds to [-:data:`STATE_CLIP`, :data:`STATE_CLIP`], sin/cos to [-1, 1], active
to [0, 1]); inside the workspace positions lie in [-1, 1].
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

#: Features per slot.
STATE_FEATURES = 13
#: Names of the per-slot features, in column order.
STATE_FEATURE_NAMES = (
    "pos_x", "pos_y", "pos_z", "sin_heading", "cos_heading", "u", "w",
    "goal_x", "goal_y", "goal_z", "sin_goal_heading", "cos_goal_heading", "active",
)
#: Bound of the position, goal and speed features (aircraft just outside the workspace,
#: speeds up to STATE_CLIP * u_desired).
STATE_CLIP = 4.0


def _feature_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(F,) lower and upper bounds of one slot's features."""
    high = np.full(STATE_FEATURES, STATE_CLIP, np.float32)
    high[[3, 4, 10, 11, 12]] = 1.0
    low = -high
    low[12] = 0.0
    return low, high


def state_space(n_aircraft: int) -> spaces.Box:
    """The Box of one copy's global state: shape ``(n_aircraft * STATE_FEATURES,)``, float32."""
    if not isinstance(n_aircraft, (int, np.integer)) or n_aircraft < 1:
        raise ValueError(f"n_aircraft must be an integer >= 1, got {n_aircraft!r}")
    low, high = _feature_bounds()
    return spaces.Box(np.tile(low, int(n_aircraft)), np.tile(high, int(n_aircraft)), dtype=np.float32)


def global_state(
    pos: np.ndarray,
    heading: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    goal: np.ndarray,
    goal_heading: np.ndarray,
    active: np.ndarray,
    u_desired: np.ndarray,
    ws_center: np.ndarray,
    ws_radius: np.ndarray,
    ws_sphere: np.ndarray,
    ws_z_min: np.ndarray,
    ws_z_max: np.ndarray,
) -> np.ndarray:
    """Global state of B copies (layout in the module docstring).

    Args:
        pos: (B, N, 3) positions (length units). heading: (B, N) rad.
        u, w: (B, N) horizontal / vertical speeds (length/time).
        goal: (B, N, 3) goals. goal_heading: (B, N) rad.
        active: (B, N) bool.
        u_desired: (B, N) desired speeds (``ScenarioBatch.limits.u_desired``), > 0.
        ws_center: (B, 3). ws_radius: (B,). ws_sphere: (B,) bool (False: cylinder).
        ws_z_min, ws_z_max: (B,) cylinder band (ignored for spheres).

    Returns:
        (B, N * STATE_FEATURES) float32 state, within :func:`state_space` (N).
    """
    pos = np.asarray(pos, dtype=np.float64)
    b, n = pos.shape[:2]
    centre = np.asarray(ws_center, dtype=np.float64).reshape(b, 1, 3)
    radius = np.asarray(ws_radius, dtype=np.float64).reshape(b, 1)
    sphere = np.asarray(ws_sphere, dtype=bool).reshape(b, 1)
    zlo = np.asarray(ws_z_min, dtype=np.float64).reshape(b, 1)
    zhi = np.asarray(ws_z_max, dtype=np.float64).reshape(b, 1)
    # Vertical offset and scale: sphere -> centre z and radius; cylinder -> band middle, half height.
    with np.errstate(invalid="ignore"):
        z_mid = np.where(sphere, centre[..., 2], 0.5 * (zlo + zhi))
        z_half = np.where(sphere, radius, 0.5 * (zhi - zlo))
    scale = np.stack([radius, radius, z_half], axis=-1)  # (B, 1, 3)
    offset = np.concatenate([centre[..., :2], z_mid[..., None]], axis=-1)  # (B, 1, 3)
    ud = np.asarray(u_desired, dtype=np.float64)
    out = np.empty((b, n, STATE_FEATURES), np.float64)
    out[..., 0:3] = (pos - offset) / scale
    hdg = np.asarray(heading, dtype=np.float64)
    out[..., 3] = np.sin(hdg)
    out[..., 4] = np.cos(hdg)
    out[..., 5] = np.asarray(u, dtype=np.float64) / ud
    out[..., 6] = np.asarray(w, dtype=np.float64) / ud
    out[..., 7:10] = (np.asarray(goal, dtype=np.float64) - offset) / scale
    gh = np.asarray(goal_heading, dtype=np.float64)
    out[..., 10] = np.sin(gh)
    out[..., 11] = np.cos(gh)
    act = np.asarray(active, dtype=bool)
    out[..., 12] = 1.0
    out *= act[..., None]
    low, high = _feature_bounds()
    np.clip(out, low, high, out=out)
    return out.reshape(b, n * STATE_FEATURES).astype(np.float32)


def global_state_from(traffic, scenarios) -> np.ndarray:
    """:func:`global_state` of a :class:`~nfair_env.sim.state.Traffic` and its
    :class:`~nfair_env.sim.state.ScenarioBatch`: (B, N * STATE_FEATURES) float32."""
    return global_state(
        traffic.pos, traffic.heading, traffic.u, traffic.w, traffic.goal, traffic.goal_heading, traffic.active,
        scenarios.limits.u_desired, scenarios.ws_center, scenarios.ws_radius, scenarios.ws_sphere,
        scenarios.ws_z_min, scenarios.ws_z_max,
    )
