"""Direct-to-goal policy with no avoidance: the floor for every score.

Each aircraft flies its desired speed u_d, turns toward the goal bearing at up to omega_max,
blends its reference heading into the goal heading near the goal, and climbs or descends at
up to the limited flight-path angle toward the goal altitude. It ignores all other traffic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nfair_env.dynamics import clip_controls, controls_to_actions, wrap_angle
from nfair_env.scenarios.base import Scenario
from nfair_env.state import TrafficState

from .base import actions_dict

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.env import NfairParallelEnv


class DirectPolicy:
    """Direct-to-goal, no avoidance (:class:`baselines.base.Policy`).

    Reference heading: the bearing to the goal, blended linearly into the goal heading
    phi_d over the last ``align_radius`` of horizontal distance:
    ``ref = phi_d + min(1, d_h / align_radius) * wrap(bearing - phi_d)``.
    Turn rate: ``omega = clip(wrap(ref - phi) / dt, +-omega_max)`` (dead-beat within the
    limit). Vertical speed: ``w = clip((z_d - z) / dt, tan(alpha_D) u, tan(alpha_C) u)``.
    Horizontal speed: u_d.

    Args:
        align_radius: horizontal distance (scenario length units) over which the reference
            heading turns into the goal heading; ``None``: max(target_radius,
            2 * arrival_radius) of the scenario.
    """

    name = "direct"

    def __init__(self, align_radius: float | None = None) -> None:
        if align_radius is not None and not (np.isfinite(align_radius) and align_radius > 0):
            raise ValueError(f"align_radius must be None or a finite number > 0, got {align_radius!r}")
        self.align_radius = align_radius

    def reset(self, env: "NfairParallelEnv") -> None:
        """Nothing to prepare (stateless)."""

    def controls(self, traffic: TrafficState, scenario: Scenario) -> np.ndarray:
        """(N, 3) [u, w, omega] in the scenario's units for all slots (zeros where inactive).

        Args:
            traffic: the current :class:`TrafficState`.
            scenario: its :class:`Scenario` (limits, dt, radii).
        """
        r_al = self.align_radius
        if r_al is None:
            r_al = max(scenario.target_radius, 2.0 * scenario.arrival_radius)
        u, w, omega = direct_guidance(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, r_al,
                                      scenario.limits, scenario.dt)
        out = np.stack([u, w, omega], axis=-1)
        out[~np.asarray(traffic.active, dtype=bool)] = 0.0
        return out

    def act(self, env: "NfairParallelEnv") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents."""
        traffic = env.traffic
        c = self.controls(traffic, env.scenario)
        actions = controls_to_actions(c[:, 0], c[:, 1], c[:, 2], env.scenario.limits)
        actions[~np.asarray(traffic.active, dtype=bool)] = 0.0
        return actions_dict(env, actions)


def direct_guidance(pos, heading, goal, goal_heading, align_radius, limits, step_time):
    """The direct-to-goal guidance law of :class:`DirectPolicy`, elementwise over any leading shape.

    Args:
        pos: (..., 3) positions; goal: (..., 3) destinations (length units).
        heading, goal_heading: (...,) current and desired final headings, rad.
        align_radius: scalar or (...,) horizontal distance over which the reference heading
            turns into the goal heading (length units).
        limits: :class:`~nfair_env.scenarios.base.AircraftLimits` or any object whose
            ``u_desired``, ``u_min``, ``u_max``, ``omega_max``, ``tan_climb`` and
            ``tan_descent`` broadcast to (...,) (e.g. a ``BatchLimits`` for (B, N)).
        step_time: the time the controls are held (time units; the dead-beat horizon).

    Returns:
        (u, w, omega), each (...,), clipped to the limits (length/time, length/time, rad/time).
    """
    e = np.asarray(goal, dtype=np.float64) - np.asarray(pos, dtype=np.float64)
    dh = np.hypot(e[..., 0], e[..., 1])
    bearing = np.arctan2(e[..., 1], e[..., 0])
    gh = goal_heading
    ref = gh + np.minimum(1.0, dh / align_radius) * wrap_angle(bearing - gh)
    omega = wrap_angle(ref - heading) / step_time
    u = np.array(np.broadcast_to(limits.u_desired, dh.shape), dtype=np.float64)
    w = e[..., 2] / step_time
    return clip_controls(u, w, omega, limits)


__all__ = ["DirectPolicy", "direct_guidance"]
