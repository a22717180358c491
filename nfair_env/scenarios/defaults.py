"""Default fleet parameters for the two frames (normalised paper frame, ATC SI units)."""

from __future__ import annotations

import math
from typing import Any

from ..units import DEG, FL, FT, KT, NM, PAPER_DESIRED_SPEED, SEP_H_ENROUTE_M, SEP_V_ENROUTE_M

#: The seed paper's frame (section VI) and docs/design/nf.md §6.1: workspace radius 1, dt = 1.
NORMALISED: dict[str, Any] = dict(
    limits=dict(
        u_min=-4 * PAPER_DESIRED_SPEED,  # model (1) reverses ("paper" kinematics)
        u_max=4 * PAPER_DESIRED_SPEED,  # the u_max guard of docs/design/nf.md §4.7, 4 u_d
        u_desired=PAPER_DESIRED_SPEED,
        omega_max=0.05,  # rad / time unit (docs/design/nf.md §6.1: "none, or 0.05")
        climb_limit=15 * DEG,
        descent_limit=-20 * DEG,
        radius=0.025,
    ),
    # The paper has no separation minima; its protected zone is the contact distance of two
    # r = 0.025 spheres, used as a cylinder of radius and half-height 0.05.
    sep_h=0.05,
    sep_v=0.05,
    lookahead=120.0,
    dt=1.0,
    target_radius=0.01,
    arrival_radius=0.01,
    arrival_heading_tol=10 * DEG,
    sensing_radius=0.3,
    units="normalised",
)

#: ATC units (SI): A320-like cruise (docs/design/architecture.md §3), ICAO en-route separation.
ATC: dict[str, Any] = dict(
    limits=dict(
        u_min=180.0,  # m/s (350 kt), forward flight only ("aircraft" kinematics)
        u_max=260.0,  # m/s (505 kt)
        u_desired=230.0,  # m/s (~447 kt, Mach 0.78 at FL360)
        omega_max=3 * DEG,  # standard-rate turn, rad/s
        climb_limit=3.0 * DEG,  # ~12 m/s (2370 fpm) at 230 m/s
        descent_limit=-4.0 * DEG,  # ~16 m/s (3160 fpm) at 230 m/s
        radius=250 * FT,  # collision spheres touch at 500 ft (an NMAC-like zone)
    ),
    sep_h=SEP_H_ENROUTE_M,
    sep_v=SEP_V_ENROUTE_M,
    lookahead=300.0,
    dt=1.0,
    target_radius=2.5 * NM,
    arrival_radius=2.5 * NM,  # = target_radius: arrival is entering the target sphere
    arrival_heading_tol=15 * DEG,
    sensing_radius=40 * NM,
    units="si",
)

ATC_Z_MIN = 100 * FL
ATC_Z_MAX = 450 * FL
ATC_CRUISE_Z = 300 * FL


def frame_defaults(units: str) -> dict[str, Any]:
    """The default fleet/frame parameters for ``units`` in {"normalised", "si"} (a copy)."""
    from ..validation import require_choice

    src = NORMALISED if require_choice("units", units, ("normalised", "si")) == "normalised" else ATC
    out = dict(src)
    out["limits"] = dict(src["limits"])
    return out


def bearing(a, b) -> float:
    """Heading (rad) of the horizontal vector from point a to point b."""
    return math.atan2(b[1] - a[1], b[0] - a[0])


__all__ = ["NORMALISED", "ATC", "frame_defaults", "bearing", "KT", "NM", "FT", "FL", "DEG"]
