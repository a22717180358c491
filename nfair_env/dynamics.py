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

from typing import Any

import numpy as np

from .scenarios.base import AircraftLimits

#: Below this |omega dt| (rad) the arc is integrated as a straight line (series expansion).
_ARC_EPS = 1e-9


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def expi(angle: np.ndarray) -> np.ndarray:
    """``exp(i angle)`` as a complex array (from cos and sin: cheaper than complex-scalar arithmetic)."""
    e = np.empty(np.shape(angle), np.complex128)
    e.real = np.cos(angle)
    e.imag = np.sin(angle)
    return e


def arc_chord(u: np.ndarray, omega: np.ndarray, dt: float, ones: np.ndarray | None = None):
    """The held controls' arc over one step ``dt``: (chord length, half turn).

    ``chord = u dt sinc(omega dt / 2)`` (the straight line at omega = 0), ``half = omega dt / 2``.
    The planar displacement of model (1) over ``dt`` is exactly the chord along the
    mid-step heading ``phi + half``; the heading turns by ``2 half``.

    Args:
        u, omega: (...,) held controls. dt: time step. ones: optional (...,) array of ones
            (reused work array).
    """
    half = np.multiply(omega, 0.5 * dt, dtype=np.float64)
    out = np.ones_like(half) if ones is None else ones.copy()
    sinc = np.divide(np.sin(half), half, out=out, where=half != 0.0)
    chord = np.multiply(u, dt, dtype=np.float64)
    chord *= sinc
    return chord, half


def advance_on_arc(pxy: np.ndarray, heading: np.ndarray, chord: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Move complex horizontal positions ``pxy = x + iy`` along their arcs, in place; return the new headings.

    Args:
        pxy: (...,) complex positions (a view into the position array is updated in place).
        heading: (...,) rad. chord, half: :func:`arc_chord`'s (already zero where an aircraft
            does not move).

    Returns:
        (...,) the headings after the step, wrapped to [-pi, pi).
    """
    mid = heading + half
    pxy += expi(mid) * chord
    mid += half
    mid += np.pi
    return np.subtract(np.mod(mid, 2.0 * np.pi, out=mid), np.pi, out=mid)


def step_dynamics(
    pos: np.ndarray, heading: np.ndarray, u: np.ndarray, w: np.ndarray, omega: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate model (1) exactly over ``dt`` for controls held constant.

    The planar displacement of the arc is its chord: length ``u dt sinc(omega dt / 2)``
    along the mid-step heading ``phi + omega dt / 2`` (exact; the straight line at omega = 0).
    The simulator runs the same two functions (:func:`arc_chord`, :func:`advance_on_arc`).

    Args:
        pos: (..., 3) positions. heading: (...,) rad. u, w: (...,) length/time.
        omega: (...,) rad/time. dt: time step.

    Returns:
        (new_pos (..., 3), new_heading (...,) wrapped to [-pi, pi)).
    """
    new_pos = np.array(pos, dtype=np.float64, copy=True, order="C")
    chord, half = arc_chord(np.broadcast_to(u, np.shape(heading)), np.broadcast_to(omega, np.shape(heading)), dt)
    pxy = new_pos[..., :2].view(np.complex128)[..., 0]
    new_heading = advance_on_arc(pxy, np.asarray(heading, dtype=np.float64), chord, half)
    new_pos[..., 2] += np.multiply(w, dt)
    return new_pos, new_heading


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
    # np.minimum(np.maximum(x, lo), hi) is np.clip's own definition, without its Python-level
    # dispatch (a noticeable share of a batched step at small B x N)
    u = np.minimum(np.maximum(u, limits.u_min), limits.u_max)
    omega = np.minimum(np.maximum(omega, -limits.omega_max), limits.omega_max)
    au = np.abs(u)
    w = np.minimum(np.maximum(w, limits.tan_descent * au), limits.tan_climb * au)
    return u, w, omega


def action_map_tables(limits: AircraftLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The piecewise-linear action map as three (..., N, 3) tables: (base, hi, lo).

    ``[u, alpha, omega] = base + a * (hi if a >= 0 else lo)`` per component, with
    base = [u_d, 0, 0], hi = [u_max - u_d, alpha_C, omega_max], lo = [u_d - u_min, -alpha_D, omega_max].
    ``limits``: :class:`AircraftLimits` (N,) or a batched ``BatchLimits`` (B, N).
    """
    ud = np.asarray(limits.u_desired, dtype=np.float64)
    zero = np.zeros_like(ud)
    base = np.stack([ud, zero, zero], axis=-1)
    hi = np.stack([limits.u_max - ud, limits.climb_limit, limits.omega_max], axis=-1)
    lo = np.stack([ud - limits.u_min, -limits.descent_limit, limits.omega_max], axis=-1)
    return base, hi, lo


def apply_action_map(actions: np.ndarray, base: np.ndarray, hi: np.ndarray, lo: np.ndarray) -> np.ndarray:
    """(..., N, 3) packed physical commands [u, alpha, omega] from actions (clipped to [-1, 1] first)."""
    a = np.minimum(np.maximum(actions, -1.0), 1.0)
    return base + a * np.where(a >= 0.0, hi, lo)


def actions_to_controls(actions: np.ndarray, limits: AircraftLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Map actions (..., N, 3) in [-1, 1] onto feasible controls (u, w, omega), each (..., N).

    ``limits`` may be an :class:`AircraftLimits` (N,) or a batched
    :class:`~nfair_env.sim.state.BatchLimits` (B, N). Values outside [-1, 1] are clipped
    first. See the module docstring for the map (:func:`action_map_tables`,
    :func:`apply_action_map`: the simulator's own path).
    """
    phys = apply_action_map(np.asarray(actions, dtype=np.float64), *action_map_tables(limits))
    u, alpha, omega = phys[..., 0], phys[..., 1], phys[..., 2]
    return u, np.tan(alpha) * np.abs(u), omega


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
    return np.minimum(np.maximum(np.stack([a0, a1, a2], axis=-1), -1.0), 1.0).astype(np.float32)


def flying_actions(controls: np.ndarray, limits: Any, active: np.ndarray) -> np.ndarray:
    """(..., N, 3) float32 actions of packed controls, 0 where an aircraft is not flying.

    What a policy's ``controls`` become before a step: :func:`controls_to_actions` of
    ``[u, w, omega]``, with the slots that are not flying set to 0.

    Args:
        controls: (..., N, 3) physical controls ``[u, w, omega]`` (length/time, length/time,
            rad/time). limits: :class:`AircraftLimits` (N,) or a batched ``BatchLimits`` (B, N).
        active: (..., N) bool, the flying aircraft.
    """
    c = np.asarray(controls)
    actions = controls_to_actions(c[..., 0], c[..., 1], c[..., 2], limits)
    actions[~np.asarray(active, dtype=bool)] = 0.0
    return actions


def flight_path_angle(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """alpha = atan(w / |u|) in rad (0 where u = w = 0; +/- pi/2 where u = 0, w != 0)."""
    return np.arctan2(w, np.abs(u))


def limit_tables(limits: AircraftLimits, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """The limits as two (..., N, 3) tables (lo, hi) of the packed controls [u, alpha, omega].

    With a relative tolerance ``rtol`` for rounding: u in [u_min, u_max] +/- rtol max|u|,
    the flight-path angle alpha in [alpha_D, alpha_C] and |omega| <= omega_max, each widened by
    ``rtol``. ``limits``: :class:`AircraftLimits` (N,) or a batched ``BatchLimits`` (B, N).
    """
    tol_u = rtol * np.maximum(np.abs(limits.u_max), np.abs(limits.u_min))
    grow = 1.0 + rtol
    lo = np.stack([limits.u_min - tol_u, limits.descent_limit * grow, -limits.omega_max * grow], axis=-1)
    hi = np.stack([limits.u_max + tol_u, limits.climb_limit * grow, limits.omega_max * grow], axis=-1)
    return lo, hi


def limit_mask(phys: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(..., N, 3) bool: components of packed controls [u, alpha, omega] outside :func:`limit_tables`."""
    return (phys < lo) | (phys > hi)


def limit_violations(
    u: np.ndarray, w: np.ndarray, omega: np.ndarray, limits: AircraftLimits, rtol: float = 1e-9
) -> np.ndarray:
    """(..., N) bool: controls outside the limits (speed, flight-path angle atan(w/|u|), turn rate).

    The one limit test (:func:`limit_tables`, :func:`limit_mask`); the simulator runs it on the
    packed commands with tables cached per copy.
    """
    phys = np.stack([np.asarray(u, float), flight_path_angle(u, w), np.asarray(omega, float)], axis=-1)
    return np.logical_or.reduce(limit_mask(phys, *limit_tables(limits, rtol)), axis=-1)
