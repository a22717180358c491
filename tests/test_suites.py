"""The named evaluation suites: held-out seeds and buildable scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from training.suites import SUITES, _check_disjoint, get_suite


def test_every_suite_uses_held_out_seeds():
    _check_disjoint()


@pytest.mark.parametrize("name, scenario, n", [("atc20", "random_atc", 20), ("circle-atc10", "circle_atc", 10),
                                               ("circle-atc20", "circle_atc", 20)])
def test_harder_suites_build_their_scenarios(name, scenario, n):
    import nfair_env

    entries = get_suite(name)
    assert all(e.scenario == scenario for e in entries)
    e = entries[0]
    env = nfair_env.parallel_env(scenario=e.scenario, **e.env_kwargs, **e.scenario_options)
    env.reset(seed=e.seeds[0])
    assert env.scenario.n_aircraft == n and env.scenario.units == "si"
    if name == "atc20":  # denser than atc5's 10 aircraft per 10,000 NM^2
        assert e.scenario_options["density"] == 20.0 and len(e.seeds) >= 20


def test_existing_suites_kept():
    assert {"atc5", "atc5-quick", "atc5-val", "atc10", "encounters-atc", "paper-random5"} <= set(SUITES)
    test_seeds = {s for n in ("atc5", "atc10", "atc20") for e in SUITES[n] for s in e.seeds}
    assert not test_seeds & set(SUITES["atc5-val"][0].seeds)  # validation disjoint from test
    assert np.all(np.diff(SUITES["atc20"][0].seeds) == 1)
