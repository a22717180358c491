import json

import numpy as np
import pytest

import nfair_env
from nfair_env.scenarios import list_scenarios, load_scenario, make_scenario, save_scenario, scenario_from_dict
from nfair_env.scenarios.paper import PAPER5_GOAL, PAPER5_START


def test_registry_names():
    assert {"paper5", "head_on", "crossing", "circle", "random", "head_on_atc", "crossing_atc", "circle_atc",
            "random_atc"} <= set(list_scenarios())


def test_paper5_matches_spec():
    sc = make_scenario("paper5", np.random.default_rng(0))
    np.testing.assert_allclose(sc.start_pos, PAPER5_START)
    np.testing.assert_allclose(sc.goal_pos, PAPER5_GOAL)
    np.testing.assert_allclose(sc.limits.u_desired, 5e-4)
    np.testing.assert_allclose(np.rad2deg(sc.limits.climb_limit), 15)
    np.testing.assert_allclose(np.rad2deg(sc.limits.descent_limit), -20)
    assert sc.target_radius == 0.01 and sc.dt == 1.0
    bearing = np.arctan2(PAPER5_GOAL[:, 1] - PAPER5_START[:, 1], PAPER5_GOAL[:, 0] - PAPER5_START[:, 0])
    np.testing.assert_allclose(sc.goal_heading, bearing)
    np.testing.assert_allclose(sc.start_heading, bearing)


@pytest.mark.parametrize("name", ["random", "random_atc"])
def test_random_is_seeded_separated_and_conflicting(name):
    from nfair_env.conflicts import detect, min_normalised_separation

    a = make_scenario(name, np.random.default_rng(3), n_aircraft=6)
    b = make_scenario(name, np.random.default_rng(3), n_aircraft=6)
    c = make_scenario(name, np.random.default_rng(4), n_aircraft=6)
    np.testing.assert_array_equal(a.start_pos, b.start_pos)
    assert not np.array_equal(a.start_pos, c.start_pos)
    assert min_normalised_separation(a.start_pos, a.sep_h, a.sep_v, 10.0) >= 1.0
    d = a.goal_pos - a.start_pos
    dur = np.linalg.norm(d[:, :2], axis=1) / a.limits.u_desired
    res = detect(a.start_pos, d / dur[:, None], a.sep_h, a.sep_v, float(dur.max()))
    assert res.conflict_pairs.shape[0] >= 1


def test_circle_antipodes():
    sc = make_scenario("circle", np.random.default_rng(0), n_aircraft=6)
    np.testing.assert_allclose(sc.goal_pos[:, :2], -sc.start_pos[:, :2])
    assert np.ptp(sc.start_pos[:, 2]) > 0  # altitudes varied


def test_json_round_trip(tmp_path):
    sc = make_scenario("crossing_atc", np.random.default_rng(0))
    p = tmp_path / "s.json"
    save_scenario(sc, p)
    back = load_scenario(p)
    np.testing.assert_allclose(back.start_pos, sc.start_pos)
    np.testing.assert_allclose(back.limits.u_max, sc.limits.u_max)
    assert back.workspace == sc.workspace
    env = nfair_env.parallel_env(scenario=str(p))
    env.reset(seed=0)
    assert len(env.agents) == 2


def _minimal():
    return {"units": "normalised", "start_pos": [[-0.5, 0, 0], [0.5, 0, 0]], "goal_pos": [[0.5, 0, 0], [-0.5, 0, 0]]}


@pytest.mark.parametrize(
    "patch, field",
    [
        ({"goal_pos": [[1.5, 0, 0], [-0.5, 0, 0]]}, "goal_pos"),
        ({"limits": {"climb_limit": 0.0}}, "climb_limit"),
        ({"limits": {"descent_limit": 0.1}}, "descent_limit"),
        ({"start_pos": [[0, 0, 0], [0.01, 0, 0]]}, "collision"),
        ({"start_pos": [[0, 0], [1, 0]]}, "start_pos"),
        ({"units": "furlongs"}, "units"),
        ({"dt": -1}, "dt"),
        ({"speed": 3}, "unknown fields"),
        ({"limits": {"u_min": 1.0}}, "u_min"),
        ({"workspace": {"shape": "cube"}}, "workspace"),
        ({"start_pos": [[0, float("nan"), 0], [0.5, 0, 0]]}, "start_pos"),
    ],
)
def test_malformed_files_rejected_naming_field(tmp_path, patch, field):
    d = _minimal()
    d.update(patch)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=field):
        load_scenario(p)


def test_missing_required_field():
    d = _minimal()
    del d["goal_pos"]
    with pytest.raises(ValueError, match="goal_pos"):
        scenario_from_dict(d)


def test_not_json(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_scenario(p)


def test_unknown_scenario_name():
    with pytest.raises(ValueError, match="unknown scenario"):
        nfair_env.parallel_env(scenario="nope")
