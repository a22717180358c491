"""training.select.rank_candidates: the "efficiency" and "los" selection criteria."""

import pytest

from training.select import ARRIVAL_SLACK, rank_candidates
from training.suites import SUITE_CRITERION, SUITE_REFERENCE, get_suite


def _row(name, los_h, arrival, eff=0.95, collisions=0.0, los_count=None):
    return {"model": name, "los_per_flight_hour": los_h, "arrival_share": arrival, "mean_path_efficiency": eff,
            "collisions": collisions, "los_count": los_h * 10 if los_count is None else los_count,
            "arrival_rate": 0.01}


REF = _row("mvp", 1.4, 0.64)


def test_los_criterion_takes_the_fewest_los_among_those_that_deliver_enough_flights():
    rows = [_row("a", 1.0, 0.50),  # fewest LoS, but sends flights out of the airspace
            _row("b", 1.2, 0.64 - ARRIVAL_SLACK / 2),
            _row("c", 1.2, 0.80, eff=0.97),
            _row("d", 0.9, 0.90, collisions=1.0)]
    best, ok = rank_candidates(rows, REF, "los")
    assert best["model"] == "c"  # ties on LoS broken by path efficiency
    assert [r["model"] for r in ok] == ["b", "c"]


def test_los_criterion_without_flow_scores_uses_the_event_counts():
    rows = [{"model": "a", "los_count": 3.0, "arrival_rate": 0.9, "collisions": 0.0, "mean_path_efficiency": 0.9},
            {"model": "b", "los_count": 2.0, "arrival_rate": 0.9, "collisions": 0.0, "mean_path_efficiency": 0.8}]
    ref = {"los_count": 2.5, "arrival_rate": 0.9, "collisions": 0.0, "mean_path_efficiency": 0.9}
    assert rank_candidates(rows, ref, "los")[0]["model"] == "b"


def test_efficiency_criterion_is_unchanged():
    rows = [_row("a", 1.0, 0.9, eff=0.90, los_count=2), _row("b", 1.0, 0.9, eff=0.99, los_count=5),
            _row("c", 1.0, 0.9, eff=0.95, los_count=3)]
    ref = _row("nf", 1.0, 0.9, los_count=3)
    best, ok = rank_candidates(rows, ref, "efficiency")
    assert best["model"] == "c" and [r["model"] for r in ok] == ["a", "c"]
    best, ok = rank_candidates(rows, _row("nf", 1.0, 0.9, los_count=1), "efficiency")
    assert ok == [] and best["model"] == "a"  # none qualifies: the fewest LoS


def test_unknown_criterion_is_an_error():
    with pytest.raises(ValueError, match="criterion"):
        rank_candidates([_row("a", 1.0, 0.9)], REF, "fastest")


def test_the_one_level_suite_is_selected_on_los_against_mvp():
    (entry,) = get_suite("flow1l80-val")
    assert entry.scenario_options["flight_levels"] == [300] and entry.scenario_options["density"] == 80.0
    assert SUITE_CRITERION["flow1l80-val"] == "los" and SUITE_REFERENCE["flow1l80-val"] == "mvp"
