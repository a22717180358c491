"""Two-aircraft encounters: ``head_on`` and ``crossing``, in either frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import Scenario, Workspace
from .builder import build_scenario
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, NM


def _frame(units: str) -> tuple[float, float, Workspace, int]:
    """(half-distance, cruise z, workspace, max_steps) for the frame."""
    if units == "normalised":
        return 0.6, 0.0, Workspace("sphere", (0, 0, 0), 1.0), 6000
    if units == "si":
        half = 40 * NM
        return half, ATC_CRUISE_Z, Workspace("cylinder", (0, 0, 0), 60 * NM, ATC_Z_MIN, ATC_Z_MAX), 1500
    raise ValueError(f"units must be 'normalised' or 'si', got {units!r}")


def head_on(rng: np.random.Generator | None = None, units: str = "normalised", **overrides: Any) -> Scenario:
    """Two aircraft on the same track and altitude, flying at each other to swap places."""
    half, z, ws, steps = _frame(units)
    start = np.array([[-half, 0.0, z], [half, 0.0, z]])
    goal = start[::-1].copy()
    name = "head_on" if units == "normalised" else "head_on_atc"
    return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)


def crossing(
    rng: np.random.Generator | None = None, units: str = "normalised", angle_deg: float = 90.0, **overrides: Any
) -> Scenario:
    """Two aircraft at the same altitude whose straight paths cross at the origin at the same time."""
    half, z, ws, steps = _frame(units)
    if not 0 < angle_deg < 180:
        raise ValueError(f"angle_deg must be in (0, 180), got {angle_deg!r}")
    a = np.deg2rad(angle_deg)
    d1 = np.array([1.0, 0.0])
    d2 = np.array([np.cos(a), np.sin(a)])
    start = np.array([[*(-half * d1), z], [*(-half * d2), z]])
    goal = np.array([[*(half * d1), z], [*(half * d2), z]])
    name = "crossing" if units == "normalised" else "crossing_atc"
    return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)
