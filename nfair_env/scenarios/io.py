"""Read and write scenarios as JSON files.

A scenario file is a JSON object with the fields of :class:`Scenario` (see
``Scenario.to_dict``). Required: ``start_pos`` and ``goal_pos`` ((N, 3) lists), and
``units`` ("normalised" or "si"). Every other field defaults to the frame's defaults
(``nfair_env.scenarios.defaults``): ``limits`` (an object of u_min, u_max, u_desired,
omega_max, climb_limit, descent_limit, radius: scalars or N-lists; angles in rad),
``workspace`` ({shape, center, radius, z_min, z_max}), ``start_heading`` / ``goal_heading``
(rad; default: bearing start -> goal), ``sep_h``, ``sep_v``, ``lookahead``, ``dt``,
``max_steps``, ``target_radius``, ``arrival_radius``, ``arrival_heading_tol``,
``sensing_radius``, ``name``, ``description``, ``aircraft_type`` (an ICAO type for all,
or an N-list of types / null: limits derived from OpenAP, :mod:`nfair_env.aircraft`; needs
``pip install -e ".[aircraft]"``; explicit ``limits`` override the derived ones).
Timed traffic: ``start_time`` (an N-list of scheduled entry times, >= 0), ``slots``
(simultaneous aircraft, default N) and ``flow`` ({warmup, logging_radius, center, ...}:
:class:`~nfair_env.scenarios.base.FlowSpec`).
"""

from __future__ import annotations

import json
import os
from dataclasses import fields
from pathlib import Path
from typing import Any

from ..validation import InputError, describe, json_depth_ok, require_choice, require_mapping
from .base import UNIT_SYSTEMS, AircraftLimits, FlowSpec, Scenario, Workspace
from .builder import build_scenario

#: max_steps of a scenario file that gives none.
DEFAULT_MAX_STEPS = 10000

_ALLOWED = {f.name for f in fields(Scenario)}
_WORKSPACE_FIELDS = [f.name for f in fields(Workspace)]
_LIMIT_FIELDS = [f.name for f in fields(AircraftLimits)]
_FLOW_FIELDS = [f.name for f in fields(FlowSpec)]
#: Largest scenario file read (bytes): 10,000 aircraft take about 2 MB.
MAX_FILE_BYTES = 256 * 2**20
#: Deepest nesting of JSON containers accepted (a scenario needs 3).
MAX_JSON_DEPTH = 32


def parse_json_text(text: str, source: str) -> Any:
    """JSON with bounded nesting; ValueError naming ``source``.

    ``NaN``/``Infinity`` parse as floats, so that the field they stand in is named when it
    rejects them (every field requires finite numbers).
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(source, f"{source}: not valid JSON ({exc})") from None
    except RecursionError:
        raise InputError(source, f"{source}: JSON nested too deeply (at most {MAX_JSON_DEPTH} levels)") from None
    if not json_depth_ok(data, MAX_JSON_DEPTH):
        raise InputError(source, f"{source}: JSON nested too deeply (at most {MAX_JSON_DEPTH} levels)")
    return data


def scenario_from_dict(data: Any, source: str = "scenario") -> Scenario:
    """Build a validated :class:`Scenario` from a JSON-like dict.

    Raises:
        ValueError: (an :class:`~nfair_env.validation.InputError`) naming the source and
            the field, for missing, unknown, mistyped or impossible values.
    """
    try:
        return _from_dict(data, source)
    except InputError as exc:
        raise InputError(exc.field, f"{source}: {exc}") from None
    except RecursionError:
        raise InputError(source, f"{source}: nested too deeply") from None


def _from_dict(data: Any, source: str) -> Scenario:
    if not isinstance(data, dict):
        raise InputError("scenario", f"the top level must be a JSON object, got {describe(data)}")
    if not all(isinstance(k, str) for k in data):
        raise InputError("scenario", "field names must be strings")
    unknown = set(data) - _ALLOWED
    if unknown:
        raise InputError("scenario", f"unknown fields {sorted(unknown)}; allowed: {sorted(_ALLOWED)}")
    for key in ("start_pos", "goal_pos", "units"):
        if key not in data:
            raise InputError(key, f"missing required field {key!r}")
    nulls = sorted(k for k, v in data.items() if v is None)
    if nulls:
        raise InputError(nulls[0], f"{nulls[0]} is null; give a value or omit the field to use its default")
    d = dict(data)
    units = require_choice("units", d.pop("units"), UNIT_SYSTEMS)
    ws = d.pop("workspace", None)
    if ws is None:
        if units != "normalised":
            raise InputError("workspace", "'workspace' is required for units 'si' (the normalised frame's default "
                                          "is the unit sphere)")
        workspace = Workspace("sphere", (0, 0, 0), 1.0)
    else:
        workspace = Workspace(**require_mapping("workspace", ws, allowed_keys=_WORKSPACE_FIELDS))
    limits = d.pop("limits", None)
    if limits is not None:
        limits = require_mapping("limits", limits, allowed_keys=_LIMIT_FIELDS)
    flow = d.pop("flow", None)
    if flow is not None:
        d["flow"] = FlowSpec(**require_mapping("flow", flow, allowed_keys=_FLOW_FIELDS))
    name = d.pop("name", Path(source).stem if source != "scenario" else "custom")
    max_steps = d.pop("max_steps", DEFAULT_MAX_STEPS)
    return build_scenario(name, d.pop("start_pos"), d.pop("goal_pos"), units, workspace, max_steps, limits=limits,
                          **d)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Load and validate a scenario JSON file (errors name the file and the field).

    Raises:
        ValueError: (an :class:`~nfair_env.validation.InputError`) for a missing file, a
            directory, an unreadable, non-UTF-8, oversized or invalid JSON file, or a bad
            scenario.
    """
    p = Path(path)
    if not p.exists():
        raise InputError("path", f"{p}: no such scenario file")
    if p.is_dir():
        raise InputError("path", f"{p}: is a directory, not a scenario JSON file")
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError("path", f"{p}: {size} bytes, larger than the {MAX_FILE_BYTES} allowed for a scenario")
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError("path", f"{p}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError("path", f"{p}: not UTF-8 text (byte {exc.start}: {exc.reason}); scenario files are "
                                 "UTF-8 JSON") from None
    return scenario_from_dict(parse_json_text(text, str(p)), source=str(p))


def save_scenario(scenario: Scenario, path: str | os.PathLike) -> None:
    """Write ``scenario`` as JSON atomically (temp file + rename)."""
    from ..fileio import write_json_atomic

    write_json_atomic(path, scenario.to_dict())
