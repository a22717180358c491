"""Scenario registry and loader.

Registered names (``list_scenarios()``): ``paper5``, ``head_on``, ``crossing``, ``circle``,
``random`` in the paper's normalised frame, and ``head_on_atc``, ``crossing_atc``,
``circle_atc``, ``random_atc`` in ATC units (SI; 5 NM / 1000 ft), ``flow`` (continuous
traffic at a set density, ATC units: :mod:`nfair_env.scenarios.flow`) and ``ownship_encounters``
(ATC units: intruders on collision courses with slot 0, :mod:`.ownship`). ``make_scenario`` also
accepts a path to a JSON file (see :mod:`nfair_env.scenarios.io`) or a :class:`Scenario`.
:func:`to_bluesky` / :func:`from_bluesky` convert to and from BlueSky ``.scn`` files
(:mod:`nfair_env.scenarios.bluesky`).
"""

from __future__ import annotations

import functools
import inspect
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..validation import InputError
from .base import AircraftLimits, FlowSpec, Scenario, Workspace
from .bluesky import from_bluesky, to_bluesky
from .circle import circle
from .encounters import crossing, head_on
from .flow import flow
from .io import load_scenario, save_scenario, scenario_from_dict
from .ownship import ownship_encounters
from .paper import paper5
from .random_traffic import random_traffic

ScenarioFactory = Callable[..., Scenario]

_REGISTRY: dict[str, ScenarioFactory] = {}


def register_scenario(name: str, factory: ScenarioFactory) -> None:
    """Register ``factory(rng, **kwargs) -> Scenario`` under ``name``."""
    if name in _REGISTRY:
        raise ValueError(f"scenario {name!r} is already registered")
    _REGISTRY[name] = factory


def list_scenarios() -> list[str]:
    """Names of the registered scenarios."""
    return sorted(_REGISTRY)


def make_scenario(spec: str | os.PathLike | Scenario, rng: np.random.Generator, **kwargs: Any) -> Scenario:
    """Build a scenario from a registered name, a JSON path, or return a Scenario as is.

    Args:
        spec: registered name, path to a ``.json`` file, or a :class:`Scenario`.
        rng: the env's generator (random families draw from it).
        kwargs: family options (e.g. ``n_aircraft``); not allowed with a file or object.
    """
    if isinstance(spec, Scenario):
        if kwargs:
            raise ValueError(f"scenario options {sorted(kwargs)} cannot be applied to a Scenario object")
        return spec
    if isinstance(spec, (str, os.PathLike)) and str(spec) in _REGISTRY:
        factory = _REGISTRY[str(spec)]
        try:  # options the factory's signature cannot take: an InputError, not a TypeError
            inspect.signature(factory).bind(rng, **kwargs)
        except TypeError as exc:
            msg = f"scenario {str(spec)!r}: bad options {sorted(kwargs)} ({exc})"
            raise InputError("scenario_options", msg) from None
        return factory(rng, **kwargs)
    if isinstance(spec, (str, os.PathLike)) and (str(spec).endswith(".json") or Path(spec).is_file()):
        if kwargs:
            raise ValueError(f"scenario options {sorted(kwargs)} cannot be applied to a scenario file")
        return load_scenario(spec)
    raise ValueError(f"unknown scenario {spec!r}; registered: {list_scenarios()}, or a path to a .json file")


def _atc(factory: ScenarioFactory) -> ScenarioFactory:
    @functools.wraps(factory)
    def build(rng: np.random.Generator, **kw: Any) -> Scenario:
        if "units" in kw:
            raise InputError("units", f"units is fixed to 'si' for the ATC scenarios, got {kw['units']!r}")
        return factory(rng, units="si", **kw)

    return build


register_scenario("paper5", paper5)
register_scenario("head_on", head_on)
register_scenario("crossing", crossing)
register_scenario("circle", circle)
register_scenario("random", random_traffic)
register_scenario("head_on_atc", _atc(head_on))
register_scenario("crossing_atc", _atc(crossing))
register_scenario("circle_atc", _atc(circle))
register_scenario("random_atc", _atc(random_traffic))
register_scenario("flow", flow)
register_scenario("ownship_encounters", ownship_encounters)

__all__ = [
    "AircraftLimits", "FlowSpec", "Scenario", "Workspace", "from_bluesky", "list_scenarios", "load_scenario",
    "make_scenario",
    "register_scenario", "save_scenario", "scenario_from_dict", "to_bluesky",
]
