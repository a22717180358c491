"""Model (1) of the seed paper, its limits, and the action map.

Model (1): x' = u cos(phi), y' = u sin(phi), z' = w, phi' = omega, with controls held over dt
(zero-order hold). For constant u and omega the planar motion is a circular arc, integrated
exactly here (a straight line when |omega dt| is tiny).

Limits (per aircraft): u in [u_min, u_max]; |omega| <= omega_max; flight-path angle
alpha = atan(w / |u|) in [alpha_D, alpha_C], i.e. tan(alpha_D)|u| <= w <= tan(alpha_C)|u|
(so w = 0 whenever u = 0).

Action map (``Box(-1, 1, (3,))``), piecewise linear so that the zero action is
"cruise at u_d, level, straight":
    a0 in [-1, 0] -> u in [u_min, u_d],    a0 in [0, 1] -> u in [u_d, u_max]
    a1 in [-1, 0] -> alpha in [alpha_D, 0], a1 in [0, 1] -> alpha in [0, alpha_C];  w = tan(alpha)|u|
    a2 in [-1, 1] -> omega = a2 * omega_max
Every action in the box is therefore legal; finite values outside the box are clipped to it.
"""

from __future__ import annotations

import numpy as np

from .scenarios.base import AircraftLimits

#: Below this |omega dt| (rad) the arc is integrated as a straight line (series expansion).
_ARC_EPS = 1e-9


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def step_dynamics(
    pos: np.ndarray, heading: np.ndarray, u: np.ndarray, w: np.ndarray, omega: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate model (1) exactly over ``dt`` for controls held constant.

    The planar displacement of the arc is its chord: length ``u dt sinc(omega dt / 2)``
    along the mid-step heading ``phi + omega dt / 2`` (exact; the straight line at omega = 0).

    Args:
        pos: (..., 3) positions. heading: (...,) rad. u, w: (...,) length/time.
        omega: (...,) rad/time. dt: time step.

    Returns:
        (new_pos (..., 3), new_heading (...,) wrapped to [-pi, pi)).
    """
    half = np.multiply(omega, 0.5 * dt, dtype=np.float64)
    sinc = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
    chord = np.multiply(u, dt) * sinc
    mid = heading + half
    new_pos = np.array(pos, dtype=np.float64, copy=True)
    new_pos[..., 0] += chord * np.cos(mid)
    new_pos[..., 1] += chord * np.sin(mid)
    new_pos[..., 2] += np.multiply(w, dt)
    return new_pos, wrap_angle(mid + half)


def clip_controls(
    u: np.ndarray, w: np.ndarray, omega: np.ndarray, limits: AircraftLimits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project physical controls onto the feasible set (speed, angle and turn-rate limits).

    Args:
        u, w, omega: (N,) controls. limits: per-aircraft limits for the same N.

    Returns:
        (u, w, omega) clipped: u to [u_min, u_max], omega to +/- omega_max, then
        w to [tan(alpha_D)|u|, tan(alpha_C)|u|].
    """
    u = np.clip(u, limits.u_min, limits.u_max)
    omega = np.clip(omega, -limits.omega_max, limits.omega_max)
    au = np.abs(u)
    w = np.clip(w, limits.tan_descent * au, limits.tan_climb * au)
    return u, w, omega


def actions_to_controls(actions: np.ndarray, limits: AircraftLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map actions (..., N, 3) in [-1, 1] onto feasible controls (u, w, omega), each (..., N).

    ``limits`` may be an :class:`AircraftLimits` (N,) or a batched
    :class:`~nfair_env.sim.state.BatchLimits` (B, N).

    Values outside [-1, 1] are clipped first. See the module docstring for the map.
    """
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    a0, a1 = a[..., 0], a[..., 1]
    u = limits.u_desired + a0 * np.where(a0 >= 0, limits.u_max - limits.u_desired, limits.u_desired - limits.u_min)
    alpha = a1 * np.where(a1 >= 0, limits.climb_limit, -limits.descent_limit)
    w = np.tan(alpha) * np.abs(u)
    omega = a[..., 2] * limits.omega_max
    return u, w, omega


def controls_to_actions(u: np.ndarray, w: np.ndarray, omega: np.ndarray, limits: AircraftLimits) -> np.ndarray:
    """Inverse of :func:`actions_to_controls` for feasible controls -> (N, 3) float32 actions.

    Infeasible controls are first projected with :func:`clip_controls`. Where u = 0 the
    flight-path angle is undefined and a1 = 0 is returned (w must then be 0 anyway).
    """
    u, w, omega = clip_controls(np.asarray(u, float), np.asarray(w, float), np.asarray(omega, float), limits)
    ud = limits.u_desired
    up = limits.u_max - ud
    a0 = np.where(u >= ud, (u - ud) / np.where(up > 0, up, 1.0), (u - ud) / (ud - limits.u_min))
    au = np.abs(u)
    alpha = np.arctan2(w, np.where(au > 0, au, 1.0)) * (au > 0)
    a1 = np.where(alpha >= 0, alpha / limits.climb_limit, alpha / -limits.descent_limit)
    a2 = omega / limits.omega_max
    return np.clip(np.stack([a0, a1, a2], axis=-1), -1.0, 1.0).astype(np.float32)


def flight_path_angle(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """alpha = atan(w / |u|) in rad (0 where u = w = 0; +/- pi/2 where u = 0, w != 0)."""
    return np.arctan2(w, np.abs(u))


def limit_violations(u: np.ndarray, w: np.ndarray, omega: np.ndarray, limits: AircraftLimits, rtol: float = 1e-9) -> np.ndarray:
    """(N,) bool: controls outside the limits (with a relative tolerance for rounding)."""
    tol_u = rtol * np.maximum(np.abs(limits.u_max), np.abs(limits.u_min))
    au = np.abs(u)
    bad = (u < limits.u_min - tol_u) | (u > limits.u_max + tol_u)
    bad |= np.abs(omega) > limits.omega_max * (1 + rtol)
    bad |= w > limits.tan_climb * au + tol_u
    bad |= w < limits.tan_descent * au - tol_u
    return bad
