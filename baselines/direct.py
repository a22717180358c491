"""Direct-to-goal policy with no avoidance: the floor for every score.

Each aircraft flies its desired speed u_d, turns toward the goal bearing at up to omega_max,
blends its reference heading into the goal heading near the goal, and climbs or descends at
up to the limited flight-path angle toward the goal altitude. It ignores all other traffic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nfair_env.dynamics import clip_controls, wrap_angle
from nfair_env.sim.state import ScenarioBatch, Traffic

from . import adapter

if TYPE_CHECKING:  # pragma: no cover
    from .base import EnvView


class DirectPolicy:
    """Direct-to-goal, no avoidance (:class:`baselines.base.Policy`).

    Reference heading: the bearing to the goal, blended linearly into the goal heading
    phi_d over the last ``align_radius`` of horizontal distance:
    ``ref = phi_d + min(1, d_h / align_radius) * wrap(bearing - phi_d)``.
    Turn rate: ``omega = clip(wrap(ref - phi) / T, +-omega_max)`` with T the time an action is
    held, ``scenarios.hold_time`` = dt x substeps (dead-beat within the limit). Vertical speed:
    ``w = clip((z_d - z) / T, tan(alpha_D) u, tan(alpha_C) u)``.
    Horizontal speed: u_d.

    Args:
        align_radius: horizontal distance (scenario length units) over which the reference
            heading turns into the goal heading; ``None``: max(target_radius,
            2 * arrival_radius) of the scenario.
    """

    name = "direct"
    #: ``controls`` takes a whole batch (the evaluator runs all seeds as one batch).
    batched = True

    def __init__(self, align_radius: float | None = None) -> None:
        if align_radius is not None and not (np.isfinite(align_radius) and align_radius > 0):
            raise ValueError(f"align_radius must be None or a finite number > 0, got {align_radius!r}")
        self.align_radius = align_radius

    def reset(self, env: "EnvView | None" = None) -> None:
        """Nothing to forget (stateless)."""

    def controls(self, traffic: Traffic, scenarios: ScenarioBatch) -> np.ndarray:
        """(B, N, 3) [u, w, omega] in the scenarios' units for all slots (zeros where inactive),
        held for ``scenarios.hold_time`` (the dead-beat horizon, time units).

        Args:
            traffic: the :class:`Traffic` of B copies.
            scenarios: their :class:`ScenarioBatch` (``limits``, ``target_radius``,
                ``arrival_radius``, ``hold_time``).
        """
        r_al = self.align_radius
        if r_al is None:
            r_al = np.maximum(scenarios.target_radius, 2.0 * scenarios.arrival_radius)[:, None]
        u, w, omega = direct_guidance(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, r_al,
                                      scenarios.limits, scenarios.hold_time)
        out = np.stack([u, w, omega], axis=-1)
        out[~np.asarray(traffic.active, dtype=bool)] = 0.0
        return out

    def act(self, env: "EnvView") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents of one env (:func:`baselines.adapter.act`)."""
        return adapter.act(self, env)


#: Half-angle of the final-approach cone of ``direct_guidance(approach="line")``: tan(30 deg).
_TAN_CONE = float(np.tan(np.radians(30.0)))


def direct_guidance(pos, heading, goal, goal_heading, align_radius, limits, step_time, approach="direct"):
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
        approach: "direct" (:class:`DirectPolicy`'s law: aim at the goal) or "line", which
            differs only within ``3 * align_radius`` of the goal. There, with the final-approach
            line through the goal along ``goal_heading``: an aircraft within ``align_radius / 2``
            of the goal flies the "direct" law; one before the goal inside the 30 deg cone
            around the line, heading within 90 deg of ``goal_heading``
            aims at the point of the line ``align_radius`` ahead of its projection on it (the
            goal once that point would pass it; pure pursuit of the line); any other aircraft
            flies straight at the point of the line ``3 * align_radius`` before the goal, to
            begin the approach again. "direct" brings an aircraft that nears its goal off that
            line (e.g. released from a resolution manoeuvre) into the arrival zone with its
            heading too far off, after which it circles the goal for ever; on the line the
            two coincide.

    Returns:
        (u, w, omega), each (...,), clipped to the limits (length/time, length/time, rad/time).
    """
    if approach not in ("direct", "line"):
        raise ValueError(f"approach must be 'direct' or 'line', got {approach!r}")
    e = np.asarray(goal, dtype=np.float64) - np.asarray(pos, dtype=np.float64)
    ex, ey = e[..., 0], e[..., 1]
    dh = np.hypot(ex, ey)
    gh = goal_heading
    restart = False
    if approach == "line":
        tx, ty = np.cos(gh), np.sin(gh)
        along = ex * tx + ey * ty  # distance to the goal along the approach line (> 0: ahead)
        lateral = np.abs(tx * ey - ty * ex)
        near = dh < 3.0 * align_radius
        on_approach = (dh < 0.5 * align_radius) | (
            (along > 0.0) & (lateral < along * _TAN_CONE) & (np.cos(heading - gh) > 0.0))
        restart = near & ~on_approach
        back = np.where(near, np.where(on_approach, np.maximum(along - align_radius, 0.0), 3.0 * align_radius), 0.0)
        ex = ex - back * tx  # aim point: on the line, ``back`` before the goal
        ey = ey - back * ty
    bearing = np.arctan2(ey, ex)
    ref = np.where(restart, bearing, gh + np.minimum(1.0, dh / align_radius) * wrap_angle(bearing - gh))
    omega = wrap_angle(ref - heading) / step_time
    u = np.array(np.broadcast_to(limits.u_desired, dh.shape), dtype=np.float64)
    w = e[..., 2] / step_time
    return clip_controls(u, w, omega, limits)


__all__ = ["DirectPolicy", "direct_guidance"]
