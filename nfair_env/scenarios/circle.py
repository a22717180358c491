"""``circle``: N aircraft on a circle, each flying to its antipode, altitudes varied."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..aircraft import Fleet
from ..validation import InputError, require_choice, require_int
from .base import MAX_AIRCRAFT, Scenario, Workspace
from .builder import build_scenario, check_overrides
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, FT, NM


def circle(
    rng: np.random.Generator | None = None,
    n_aircraft: int = 8,
    units: str = "normalised",
    fleet: Any = None,
    **overrides: Any,
) -> Scenario:
    """N aircraft equally spaced on a circle, each flying to the antipodal point.

    Start altitudes vary as ``z0 + dz * sin(3 theta)``; each goal keeps its aircraft's start
    altitude, so antipodal partners meet at different altitudes. Deterministic (``rng``
    unused) unless ``fleet`` (ATC units only; see :class:`nfair_env.aircraft.Fleet`) has
    several types: each aircraft's type is then drawn i.i.d. from ``rng``.
    """
    check_overrides("circle", overrides)
    n_aircraft = require_int("n_aircraft", n_aircraft, min_value=2, max_value=MAX_AIRCRAFT)
    if require_choice("units", units, ("normalised", "si")) == "normalised":
        radius, z0, dz, ws, steps = 0.6, 0.0, 0.1, Workspace("sphere", (0, 0, 0), 1.0), 8000
    else:
        radius, z0, dz = 40 * NM, ATC_CRUISE_Z, 1500 * FT
        ws, steps = Workspace("cylinder", (0, 0, 0), 60 * NM, ATC_Z_MIN, ATC_Z_MAX), 2000
    theta = 2 * np.pi * np.arange(n_aircraft) / n_aircraft
    z = z0 + dz * np.sin(3 * theta)
    start = np.stack([radius * np.cos(theta), radius * np.sin(theta), z], axis=-1)
    goal = np.stack([-start[:, 0], -start[:, 1], z], axis=-1)
    name = "circle" if units == "normalised" else "circle_atc"
    if fleet is not None:
        if units != "si":
            raise InputError("fleet", "fleet needs units 'si' (circle_atc); aircraft types are defined in ATC units")
        overrides["aircraft_type"] = Fleet.parse(fleet).draw(n_aircraft, rng)
    return build_scenario(name, start, goal, units, ws, overrides.pop("max_steps", steps), **overrides)
