"""Read and write scenarios as JSON files.

A scenario file is a JSON object with the fields of :class:`Scenario` (see
``Scenario.to_dict``). Required: ``start_pos`` and ``goal_pos`` ((N, 3) lists), and
``units`` ("normalised" or "si"). Every other field defaults to the frame's defaults
(``nfair_env.scenarios.defaults``): ``limits`` (an object of u_min, u_max, u_desired,
omega_max, climb_limit, descent_limit, radius: scalars or N-lists; angles in rad),
``workspace`` ({shape, center, radius, z_min, z_max}), ``start_heading`` / ``goal_heading``
(rad; default: bearing start -> goal), ``sep_h``, ``sep_v``, ``lookahead``, ``dt``,
``max_steps``, ``target_radius``, ``arrival_radius``, ``arrival_heading_tol``,
``sensing_radius``, ``name``, ``description``.
"""

from __future__ import annotations

import json
import os
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from .base import Scenario, Workspace
from .builder import build_scenario

_ALLOWED = {f.name for f in fields(Scenario)}


def scenario_from_dict(data: Any, source: str = "scenario") -> Scenario:
    """Build a validated :class:`Scenario` from a JSON-like dict.

    Raises:
        ValueError: naming the field, for missing, unknown, mistyped or impossible values.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: top level must be a JSON object, got {type(data).__name__}")
    unknown = set(data) - _ALLOWED
    if unknown:
        raise ValueError(f"{source}: unknown fields {sorted(unknown)}; allowed: {sorted(_ALLOWED)}")
    for key in ("start_pos", "goal_pos", "units"):
        if key not in data:
            raise ValueError(f"{source}: missing required field {key!r}")
    d = dict(data)
    try:
        start = np.asarray(d.pop("start_pos"), dtype=float)
        goal = np.asarray(d.pop("goal_pos"), dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: start_pos/goal_pos must be (N, 3) lists of numbers") from exc
    if start.ndim != 2 or start.shape[1:] != (3,) or start.shape[0] < 1:
        raise ValueError(f"{source}: start_pos must have shape (N, 3), got {start.shape}")
    if goal.shape != start.shape:
        raise ValueError(f"{source}: goal_pos must have shape {start.shape} like start_pos, got {goal.shape}")
    units = d.pop("units")
    ws = d.pop("workspace", None)
    if ws is None:
        workspace = Workspace("sphere", (0, 0, 0), 1.0) if units == "normalised" else None
        if workspace is None:
            raise ValueError(f"{source}: 'workspace' is required for units 'si'")
    else:
        if not isinstance(ws, dict):
            raise ValueError(f"{source}: workspace must be an object")
        bad = set(ws) - {f.name for f in fields(Workspace)}
        if bad:
            raise ValueError(f"{source}: workspace has unknown fields {sorted(bad)}")
        try:
            workspace = Workspace(**ws)
        except TypeError as exc:
            raise ValueError(f"{source}: workspace: {exc}") from exc
    limits = d.pop("limits", None)
    if limits is not None and not isinstance(limits, dict):
        raise ValueError(f"{source}: limits must be an object")
    name = d.pop("name", Path(source).stem if source != "scenario" else "custom")
    max_steps = d.pop("max_steps", 10000)
    if isinstance(max_steps, float) and max_steps.is_integer():
        max_steps = int(max_steps)
    kw = {}
    for key in ("start_heading", "goal_heading"):
        if key in d:
            kw[key] = np.asarray(d.pop(key), dtype=float)
    try:
        return build_scenario(name, start, goal, units, workspace, max_steps, limits=limits, **kw, **d)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Load and validate a scenario JSON file (errors name the file and the field)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc})") from exc
    return scenario_from_dict(data, source=str(p))


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> None:
    """Write ``scenario`` as JSON atomically (temp file + rename)."""
    from ..fileio import write_json_atomic

    write_json_atomic(path, scenario.to_dict())
