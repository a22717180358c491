"""Two-aircraft encounters: ``head_on`` and ``crossing``, in either frame."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import require_choice, require_real
from .base import Scenario, Workspace
from .builder import build_scenario, check_overrides
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, NM


def _frame(units: str) -> tuple[float, float, Workspace, int]:
    """(half-distance, cruise z, workspace, max_steps) for the frame."""
    if require_choice("units", units, ("normalised", "si")) == "normalised":
        return 0.6, 0.0, Workspace("sphere", (0, 0, 0), 1.0), 6000
    half = 40 * NM
    return half, ATC_CRUISE_Z, Workspace("cylinder", (0, 0, 0), 60 * NM, ATC_Z_MIN, ATC_Z_MAX), 1500


#: Relative offset that breaks the exact mirror symmetry of the encounters. A perfectly
#: symmetric encounter sits on a saddle of any potential field (the NF deadlocks there,
#: docs/design/nf.md §5); real encounters are never exact.
#: The prototype's own head-on test (docs/design/nf.md §9) uses 1%.
SYMMETRY_BREAK = 0.01


def head_on(rng: np.random.Generator | None = None, units: str = "normalised", **overrides: Any) -> Scenario:
    """Two aircraft at the same altitude flying at each other to swap places.

    Aircraft 1's start and goal are offset laterally by SYMMETRY_BREAK of the half-distance
    (0.006 in the normalised frame, 0.4 NM in ATC units): still a head-on conflict.
    """
    check_overrides("head_on", overrides)
    half, z, ws, steps = _frame(units)
    off = SYMMETRY_BREAK * half
    start = np.array([[-half, 0.0, z], [half, off, z]])
    goal = np.array([[half, 0.0, z], [-half, off, z]])
    name = "head_on" if units == "normalised" else "head_on_atc"
    return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)


def crossing(
    rng: np.random.Generator | None = None, units: str = "normalised", angle_deg: float = 90.0, **overrides: Any
) -> Scenario:
    """Two aircraft at the same altitude whose straight paths cross at the origin.

    Aircraft 1 starts SYMMETRY_BREAK of the half-distance farther out, so it reaches the
    crossing point slightly later (still a conflict: the gap at the crossing is far below
    the separation minimum).
    """
    check_overrides("crossing", overrides)
    half, z, ws, steps = _frame(units)
    angle_deg = require_real("angle_deg", angle_deg, min_value=0.0, max_value=180.0, min_open=True, max_open=True)
    a = np.deg2rad(angle_deg)
    d1 = np.array([1.0, 0.0])
    d2 = np.array([np.cos(a), np.sin(a)])
    start = np.array([[*(-half * d1), z], [*(-half * (1 + SYMMETRY_BREAK) * d2), z]])
    goal = np.array([[*(half * d1), z], [*(half * d2), z]])
    name = "crossing" if units == "normalised" else "crossing_atc"
    return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)
