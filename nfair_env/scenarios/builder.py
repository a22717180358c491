"""Assemble a :class:`Scenario` from positions and a frame's defaults."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..aircraft import normalise_types, type_limits
from .base import AircraftLimits, Scenario, Workspace
from .defaults import frame_defaults

_SCENARIO_KEYS = {
    "sep_h", "sep_v", "lookahead", "dt", "max_steps", "target_radius", "arrival_radius",
    "arrival_heading_tol", "sensing_radius", "description",
}


def build_scenario(
    name: str,
    start_pos: np.ndarray,
    goal_pos: np.ndarray,
    units: str,
    workspace: Workspace,
    max_steps: int,
    start_heading: np.ndarray | None = None,
    goal_heading: np.ndarray | None = None,
    limits: dict[str, Any] | None = None,
    aircraft_type: Any = None,
    **overrides: Any,
) -> Scenario:
    """Build a scenario with the frame's defaults, overridden by ``limits`` and ``overrides``.

    Headings default to the bearing from start to goal (the paper's §VI convention).

    Args:
        start_pos, goal_pos: (N, 3). units: "normalised" or "si".
        workspace: the region. max_steps: integration steps before truncation.
        limits: per-field overrides of the fleet limits (scalars or (N,)).
        aircraft_type: None, one ICAO type for all, or N types / None (units "si" only).
            Typed aircraft get limits derived from OpenAP's WRAP model for their altitude
            band (:func:`nfair_env.aircraft.type_limits`); precedence: frame defaults <
            type-derived < ``limits``. Needs the ``aircraft`` extra (else ValueError).
        overrides: any other Scenario field (sep_h, dt, arrival_radius, ...).
    """
    unknown = set(overrides) - _SCENARIO_KEYS
    if unknown:
        raise ValueError(f"unknown scenario options {sorted(unknown)}; allowed: {sorted(_SCENARIO_KEYS)}")
    d = frame_defaults(units)
    start_pos = np.asarray(start_pos, dtype=float)
    goal_pos = np.asarray(goal_pos, dtype=float)
    n = start_pos.shape[0]
    bearing = np.arctan2(goal_pos[:, 1] - start_pos[:, 1], goal_pos[:, 0] - start_pos[:, 0])
    types = normalise_types(aircraft_type, n)
    lim = d.pop("limits")
    if types is not None:
        if units != "si":
            raise ValueError("aircraft_type needs units 'si' (types are defined in ATC units)")
        typed = np.array([t is not None for t in types])
        idx = np.flatnonzero(typed)
        z_lo = np.minimum(start_pos[idx, 2], goal_pos[idx, 2])
        z_hi = np.maximum(start_pos[idx, 2], goal_pos[idx, 2])
        derived = type_limits([types[i] for i in idx], z_lo, z_hi)
        for key, vals in derived.items():
            full = np.broadcast_to(np.asarray(lim[key], dtype=np.float64), (n,)).copy()
            full[idx] = vals
            lim[key] = full
    lim = {**lim, **(limits or {})}
    d.update(overrides)
    return Scenario(
        name=name,
        start_pos=start_pos,
        start_heading=bearing if start_heading is None else start_heading,
        goal_pos=goal_pos,
        goal_heading=bearing if goal_heading is None else goal_heading,
        limits=AircraftLimits.broadcast(n, **lim),
        workspace=workspace,
        max_steps=int(max_steps),
        aircraft_type=types,
        **d,
    )
