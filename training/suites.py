"""Named evaluation suites: scenarios with fixed, held-out seeds.

Training never uses these seeds: every suite's seeds lie in [10,000, 2**20)
(``training.vec_env.HELD_OUT_MIN/MAX``), a band that ``nfair train``'s reset seeds skip.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite: name, family options, env options, seeds."""

    scenario: str
    seeds: tuple[int, ...]
    scenario_options: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)


SUITES: dict[str, tuple[SuiteEntry, ...]] = {
    # 5 aircraft in ATC units (random tracks at 10 aircraft per 10,000 NM^2, conflicts ahead)
    "atc5": (SuiteEntry("random_atc", tuple(range(10000, 10050)), {"n_aircraft": 5}),),
    "atc5-quick": (SuiteEntry("random_atc", tuple(range(10000, 10010)), {"n_aircraft": 5}),),
    # validation seeds for model selection (checkpoints), disjoint from atc5's test seeds
    "atc5-val": (SuiteEntry("random_atc", tuple(range(20000, 20020)), {"n_aircraft": 5}),),
    # 10 aircraft in ATC units, denser
    "atc10": (SuiteEntry("random_atc", tuple(range(10000, 10030)), {"n_aircraft": 10, "density": 15.0}),),
    # two-aircraft encounters in ATC units (deterministic geometry)
    "encounters-atc": (SuiteEntry("head_on_atc", (10000,)), SuiteEntry("crossing_atc", (10000,))),
    # the paper's frame: random 5-aircraft batches like docs/design/nf.md §9
    "paper-random5": (SuiteEntry("random", tuple(range(10000, 10020)), {"n_aircraft": 5}),),
    # validation seeds for the denser suites (model selection), disjoint from atc10's / atc20's
    "atc10-val": (SuiteEntry("random_atc", tuple(range(20000, 20010)), {"n_aircraft": 10, "density": 15.0}),),
    "atc20-val": (SuiteEntry("random_atc", tuple(range(20000, 20010)), {"n_aircraft": 20, "density": 20.0}),),
    # one validation set across densities for model selection (rare LoS need many episodes)
    "atc-val": (SuiteEntry("random_atc", tuple(range(20000, 20020)), {"n_aircraft": 5}),
                SuiteEntry("random_atc", tuple(range(20000, 20030)), {"n_aircraft": 10, "density": 15.0}),
                SuiteEntry("random_atc", tuple(range(20000, 20010)), {"n_aircraft": 20, "density": 20.0})),
    # harder: 20 aircraft in ATC units at 20 aircraft per 10,000 NM^2
    "atc20": (SuiteEntry("random_atc", tuple(range(10000, 10020)), {"n_aircraft": 20, "density": 20.0}),),
    # N aircraft on a 40 NM circle, each to its antipode (deterministic geometry: one seed)
    "circle-atc10": (SuiteEntry("circle_atc", (10000,), {"n_aircraft": 10}),),
    "circle-atc20": (SuiteEntry("circle_atc", (10000,), {"n_aircraft": 20}),),
    # flows (continuous traffic): validation at the sweep's top density (its default flight
    # levels) on a 60 NM disc, 30 min (5 min warm-up), for selecting flow-trained models
    # (test: nfair benchmark density's seeds, 30,000 onwards)
    "flow40-val": (SuiteEntry("flow", tuple(range(20000, 20004)),
                              {"density": 40.0, "radius": 60 * 1852.0, "duration": 1800.0, "warmup": 300.0}),),
    # flows on ONE flight level (FL300) with a 20% speed spread, at density 80, where MVP starts
    # to fail (docs/learning_flows.md): validation for the one-level models of the MVP-failure
    # study (test: nfair benchmark density, seeds 30,000 onwards)
    "flow1l80-val": (SuiteEntry("flow", tuple(range(20000, 20004)),
                                {"density": 80.0, "radius": 60 * 1852.0, "duration": 1800.0, "warmup": 300.0,
                                 "flight_levels": [300], "speed_spread": 0.2}),),
}

#: The reference a suite's selection compares LoS against: MVP on flows, the NF elsewhere.
SUITE_REFERENCE: dict[str, str] = {"flow40-val": "mvp", "flow1l80-val": "mvp"}
#: How a suite's selection ranks its candidates (:func:`training.select.select_best`):
#: "efficiency" (default: the most path-efficient of those no worse than the reference on LoS)
#: or "los" (the fewest LoS among those that deliver no fewer flights than the reference less
#: 0.02, then the most efficient: where MVP has LoS, fewer LoS is the aim).
SUITE_CRITERION: dict[str, str] = {"flow1l80-val": "los"}


def _check_disjoint() -> None:
    from .vec_env import HELD_OUT_MAX, HELD_OUT_MIN

    for name, entries in SUITES.items():
        for e in entries:
            if not all(HELD_OUT_MIN <= s < HELD_OUT_MAX for s in e.seeds):
                raise AssertionError(f"suite {name}: seeds must lie in [{HELD_OUT_MIN}, {HELD_OUT_MAX})")


def get_suite(name: str) -> tuple[SuiteEntry, ...]:
    try:
        return SUITES[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r}; available: {sorted(SUITES)}") from None
