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
from nfair_env.sim.state import ScenarioBatch, Traffic
from nfair_env.state import TrafficState

from .base import actions_dict

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.env import NfairParallelEnv


def direct_controls(pos: np.ndarray, heading: np.ndarray, goal: np.ndarray, goal_heading: np.ndarray,
                    active: np.ndarray, limits, dt: float, align_radius: np.ndarray | float) -> np.ndarray:
    """The direct-to-goal controls, elementwise over any aircraft shape A ((N,) or (B, N)).

    Args:
        pos, goal: A + (3,) positions and destinations. heading, goal_heading: A, rad.
        active: A bool (inactive slots get zeros). limits: per-aircraft limits of shape A
            (:class:`AircraftLimits` or :class:`BatchLimits`). dt: the step, time units.
        align_radius: scalar or broadcastable to A, length.

    Returns:
        A + (3,) [u, w, omega].
    """
    e = goal - pos
    dh = np.hypot(e[..., 0], e[..., 1])
    bearing = np.arctan2(e[..., 1], e[..., 0])
    ref = goal_heading + np.minimum(1.0, dh / align_radius) * wrap_angle(bearing - goal_heading)
    omega = wrap_angle(ref - heading) / dt
    u = limits.u_desired.copy()
    w = e[..., 2] / dt
    u, w, omega = clip_controls(u, w, omega, limits)
    out = np.stack([u, w, omega], axis=-1)
    out[~np.asarray(active, dtype=bool)] = 0.0
    return out


class DirectPolicy:
    """Direct-to-goal, no avoidance (:class:`baselines.base.Policy`).

    Reference heading: the bearing to the goal, blended linearly into the goal heading
    phi_d over the last ``align_radius`` of horizontal distance:
    ``ref = phi_d + min(1, d_h / align_radius) * wrap(bearing - phi_d)``.
    Turn rate: ``omega = clip(wrap(ref - phi) / dt, +-omega_max)`` (dead-beat within the
    limit). Vertical speed: ``w = clip((z_d - z) / dt, tan(alpha_D) u, tan(alpha_C) u)``.
    Horizontal speed: u_d.

    ``controls`` takes one env's (``TrafficState``, ``Scenario``) -> (N, 3) or a batch
    (``Traffic``, ``ScenarioBatch``) -> (B, N, 3) (:func:`direct_controls`, one call for all copies).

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

    def controls(self, traffic: Traffic | TrafficState, scenario: ScenarioBatch | Scenario) -> np.ndarray:
        """[u, w, omega] in the scenarios' units for all slots (zeros where inactive).

        Args:
            traffic: a batched :class:`Traffic` (B, N), or one env's :class:`TrafficState` (N,).
            scenario: the :class:`ScenarioBatch` of ``traffic``, or the env's :class:`Scenario`
                (anything with ``limits``, ``dt``, ``target_radius`` and ``arrival_radius``).

        Returns:
            (B, N, 3) for a batch, (N, 3) for a single env.
        """
        r_al = self.align_radius
        if isinstance(traffic, Traffic):
            if r_al is None:
                r_al = np.maximum(scenario.target_radius, 2.0 * scenario.arrival_radius)[:, None]
        elif r_al is None:
            r_al = max(scenario.target_radius, 2.0 * scenario.arrival_radius)
        return direct_controls(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, traffic.active,
                               scenario.limits, scenario.dt, r_al)

    def act(self, env: "NfairParallelEnv") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents."""
        traffic = env.traffic
        c = self.controls(traffic, env.scenario)
        actions = controls_to_actions(c[:, 0], c[:, 1], c[:, 2], env.scenario.limits)
        actions[~np.asarray(traffic.active, dtype=bool)] = 0.0
        return actions_dict(env, actions)


__all__ = ["DirectPolicy", "direct_controls"]
