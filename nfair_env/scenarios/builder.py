"""Assemble a :class:`Scenario` from positions and a frame's defaults."""

from __future__ import annotations

from typing import Any

import numpy as np

from dataclasses import fields

from ..aircraft import normalise_types, type_limits
from ..validation import InputError, require_array, require_mapping
from .base import MAX_AIRCRAFT, AircraftLimits, Scenario, Workspace
from .defaults import frame_defaults

_LIMIT_FIELDS = [f.name for f in fields(AircraftLimits)]


def positions(name: str, value: Any) -> np.ndarray:
    """(N, 3) finite float64 positions with 1 <= N <= MAX_AIRCRAFT (InputError otherwise)."""
    if isinstance(value, np.ndarray):
        shape = value.shape
    elif isinstance(value, (list, tuple)):
        shape = (len(value), len(value[0]) if value and isinstance(value[0], (list, tuple)) else -1)
    else:
        shape = ()
    if len(shape) != 2 or shape[1] != 3 or not 1 <= shape[0] <= MAX_AIRCRAFT:
        raise InputError(name, f"{name} must be a list of N positions [x, y, z] with 1 <= N <= {MAX_AIRCRAFT}, "
                               f"got {'shape ' + str(tuple(shape)) if shape else type(value).__name__}")
    return require_array(name, value, (shape[0], 3), broadcast=False)

_SCENARIO_KEYS = {
    "sep_h", "sep_v", "lookahead", "dt", "max_steps", "target_radius", "arrival_radius",
    "arrival_heading_tol", "sensing_radius", "description",
}


#: Options a scenario family passes on to :func:`build_scenario` (besides its own).
FAMILY_OVERRIDES = _SCENARIO_KEYS | {"limits", "start_heading", "goal_heading"}
#: Fields of timed scenarios (files and the flow family give them; other families do not).
_SCENARIO_KEYS = _SCENARIO_KEYS | {"start_time", "slots", "flow"}


def check_overrides(family: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Reject options a family cannot pass on (InputError naming them), e.g. ``units`` to
    ``paper5`` or ``start_pos`` to ``circle``; returns ``overrides``."""
    unknown = sorted(set(overrides) - FAMILY_OVERRIDES)
    if unknown:
        raise InputError(unknown[0], f"{family}: unknown options {unknown}; allowed: its own and "
                                     f"{sorted(FAMILY_OVERRIDES)}")
    return overrides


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
        raise InputError("scenario", f"unknown scenario options {sorted(unknown)}; allowed: {sorted(_SCENARIO_KEYS)}")
    d = frame_defaults(units)
    start_pos = positions("start_pos", start_pos)
    n = start_pos.shape[0]
    goal_pos = require_array("goal_pos", goal_pos, (n, 3), broadcast=False)
    bearing = np.arctan2(goal_pos[:, 1] - start_pos[:, 1], goal_pos[:, 0] - start_pos[:, 0])
    if limits is not None:
        limits = require_mapping("limits", limits, allowed_keys=_LIMIT_FIELDS)
    types = normalise_types(aircraft_type, n)
    lim = d.pop("limits")
    if types is not None:
        if units != "si":
            raise InputError("aircraft_type", "aircraft_type needs units 'si' (types are defined in ATC units)")
        idx = np.flatnonzero(np.array([t is not None for t in types]))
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
        max_steps=max_steps,
        aircraft_type=types,
        **d,
    )
