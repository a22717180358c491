"""Aircraft types: WRAP-derived limits, the fleet option, the optional-extra contract."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from nfair_env import aircraft, atmosphere
from nfair_env.aircraft import Fleet, normalise_types
from nfair_env.scenarios import load_scenario, make_scenario, save_scenario, scenario_from_dict
from nfair_env.units import DEG, FL, FT

DATA = Path(__file__).parent / "data" / "atc_scenario_digests.json"
TYPES = ("A320", "B738", "A359", "E190", "CRJ9")


def _digest(sc) -> str:
    h = hashlib.sha256()
    for a in (sc.start_pos, sc.goal_pos, sc.start_heading, sc.goal_heading, sc.sep_h, sc.sep_v):
        h.update(np.ascontiguousarray(a).tobytes())
    for f in fields(sc.limits):
        h.update(getattr(sc.limits, f.name).tobytes())
    return h.hexdigest()


# --- no openap needed -------------------------------------------------------------------

def test_seeded_atc_scenarios_without_fleet_are_unchanged():
    """atc5 / atc10 seeds draw bit-identical scenarios (digests made on main before the change)."""
    ref = json.loads(DATA.read_text())
    for seed, dig in ref["random_atc_n5"].items():
        assert _digest(make_scenario("random_atc", np.random.default_rng(int(seed)), n_aircraft=5)) == dig, seed
    for seed, dig in ref["random_atc_n10_d15"].items():
        sc = make_scenario("random_atc", np.random.default_rng(int(seed)), n_aircraft=10, density=15.0)
        assert _digest(sc) == dig, seed
        assert sc.aircraft_type is None
    assert _digest(make_scenario("circle_atc", np.random.default_rng(10000), n_aircraft=10)) == ref["circle_atc_n10"]["10000"]
    for seed, nxt in ref["rng_after_random_atc_n5"].items():  # no extra numbers consumed
        r = np.random.default_rng(int(seed))
        make_scenario("random_atc", r, n_aircraft=5)
        assert r.uniform() == nxt


def test_fleet_parse_and_validation():
    f = Fleet.parse({"a320": 3, "B738": 1})
    assert f.types == ("A320", "B738") and f.probs == pytest.approx((0.75, 0.25))
    assert Fleet.parse("e190").types == ("E190",)
    assert Fleet.parse([("A320", 1.0), ("E190", 1.0)]).probs == (0.5, 0.5)
    for bad, msg in (({}, "at least one"), ({"A320": 0}, "> 0"), ({"A320": float("nan")}, "> 0"),
                     ({"A320": "x"}, "number"), ([("A320",)], "pairs"), (3, "mapping"), ({"": 1}, "non-empty")):
        with pytest.raises(ValueError, match=msg):
            Fleet.parse(bad)
    with pytest.raises(ValueError, match="duplicate"):
        Fleet.parse([("A320", 1), ("a320", 2)])


def test_fleet_draw_uses_rng_only_with_several_types():
    r = np.random.default_rng(0)
    state = r.bit_generator.state
    assert Fleet.parse("A320").draw(4, r) == ("A320",) * 4
    assert r.bit_generator.state == state
    draws = Fleet.parse({"A320": 0.7, "E190": 0.3}).draw(4000, np.random.default_rng(1))
    assert abs(draws.count("A320") / 4000 - 0.7) < 0.03  # ~4.5 sigma
    with pytest.raises(ValueError, match="rng"):
        Fleet.parse({"A320": 1, "E190": 1}).draw(3, None)


def test_normalise_types():
    assert normalise_types(None, 3) is None
    assert normalise_types("a320", 2) == ("A320", "A320")
    assert normalise_types([None, None], 2) is None
    assert normalise_types(["b738", None], 2) == ("B738", None)
    with pytest.raises(ValueError, match="N = 3"):
        normalise_types(["A320"], 3)
    with pytest.raises(ValueError, match=r"aircraft_type\[1\]"):
        normalise_types(["A320", 7], 2)


def test_named_type_without_openap_names_the_extra(monkeypatch):
    """With openap not importable, a scenario naming a type fails with the extra's name."""
    monkeypatch.setitem(sys.modules, "openap", None)  # import openap -> ImportError
    aircraft.type_performance.cache_clear()
    try:
        with pytest.raises(ValueError, match=r"pip install -e \"\.\[aircraft\]\""):
            make_scenario("circle_atc", None, n_aircraft=4, fleet="A320")
        data = make_scenario("circle_atc", None, n_aircraft=4).to_dict()
        data["aircraft_type"] = ["A320", None, None, None]
        with pytest.raises(ValueError, match=r"\.\[aircraft\]"):
            scenario_from_dict(data)
        # a scenario without types needs nothing
        assert make_scenario("random_atc", np.random.default_rng(5), n_aircraft=3).aircraft_type is None
    finally:
        aircraft.type_performance.cache_clear()


def test_types_need_si_units():
    with pytest.raises(ValueError, match="units 'si'"):
        make_scenario("circle", None, n_aircraft=4, fleet="A320")
    with pytest.raises(ValueError, match="units 'si'"):
        make_scenario("random", np.random.default_rng(0), n_aircraft=3, fleet="A320")


# --- with openap -------------------------------------------------------------------------

def _wrap(t):
    openap = pytest.importorskip("openap")
    return openap.WRAP(t)


@pytest.mark.parametrize("actype", TYPES)
@pytest.mark.parametrize("fl", [250, 300, 360])
def test_derived_limits_match_openap(actype, fl):
    """Each limit equals the documented formula applied to OpenAP's own WRAP and ISA numbers."""
    w = _wrap(actype)
    from openap import aero

    h = fl * FL
    d = aircraft.type_limits([actype], [h - 1000 * FT], [h + 1000 * FT])
    hx = w.climb_cross_alt_conmach()["default"] * 1000
    m = w.cruise_mach()
    for key, stat in (("u_min", "minimum"), ("u_desired", "default"), ("u_max", "maximum")):
        if h >= hx:
            want = aero.mach2tas(m[stat], h)
        else:
            want = aero.cas2tas(aero.mach2cas(m[stat], hx), h)
        assert d[key][0] == pytest.approx(float(want), rel=1e-9), key
    vs_c = (w.climb_vs_conmach() if h >= hx else w.climb_vs_concas())["maximum"]
    hd = w.descent_cross_alt_conmach()["default"] * 1000
    vs_d = (w.descent_vs_conmach() if h >= hd else w.descent_vs_concas())["minimum"]
    assert d["climb_limit"][0] == pytest.approx(math.atan(vs_c / d["u_desired"][0]), rel=1e-12)
    assert d["descent_limit"][0] == pytest.approx(math.atan(vs_d / d["u_desired"][0]), rel=1e-12)
    assert d["omega_max"][0] == pytest.approx(3 * DEG)
    assert d["u_min"][0] < d["u_desired"][0] <= d["u_max"][0]
    assert 0 < d["climb_limit"][0] < 6 * DEG and -6 * DEG < d["descent_limit"][0] < 0


def test_speed_envelope_is_continuous_at_the_crossover():
    pytest.importorskip("openap")
    p = aircraft.type_performance("A320")
    below = aircraft.type_limits(["A320"], [p.climb_crossover - 1e-6], [p.climb_crossover - 1e-6])
    above = aircraft.type_limits(["A320"], [p.climb_crossover], [p.climb_crossover])
    assert below["u_desired"][0] == pytest.approx(above["u_desired"][0], rel=1e-6)


def test_synonyms_and_unknown_types():
    pytest.importorskip("openap")
    assert aircraft.type_performance("A359").wrap_model == "B789"
    assert aircraft.type_performance("CRJ9").wrap_model == "E190"
    assert aircraft.type_performance("a320").wrap_model == "A320"
    assert {"A320", "B738", "E190", "A359", "CRJ9"} <= set(aircraft.available_types())
    with pytest.raises(ValueError, match="no kinematic"):
        aircraft.type_performance("ZZZZ")


def test_ceiling_rejected():
    pytest.importorskip("openap")
    ceiling = aircraft.type_performance("E190").ceiling
    with pytest.raises(ValueError, match="maximum cruise altitude"):
        aircraft.type_limits(["E190"], [ceiling - 100], [ceiling + 100])


def test_fleet_scenarios_get_type_limits():
    pytest.importorskip("openap")
    fleet = {"A320": 1, "B738": 1, "A359": 1, "E190": 1, "CRJ9": 1}
    sc = make_scenario("random_atc", np.random.default_rng(10000), n_aircraft=10, fleet=fleet)
    plain = make_scenario("random_atc", np.random.default_rng(10000), n_aircraft=10)
    np.testing.assert_array_equal(sc.start_pos, plain.start_pos)  # geometry drawn first, unchanged
    assert len(sc.aircraft_type) == 10 and set(sc.aircraft_type) <= set(fleet)
    z_lo = np.minimum(sc.start_pos[:, 2], sc.goal_pos[:, 2])
    z_hi = np.maximum(sc.start_pos[:, 2], sc.goal_pos[:, 2])
    want = aircraft.type_limits(sc.aircraft_type, z_lo, z_hi)
    for k, v in want.items():
        np.testing.assert_allclose(getattr(sc.limits, k), v, rtol=0, atol=0)
    # same seed, same fleet -> same types; the rng moved on by exactly the draw
    again = make_scenario("random_atc", np.random.default_rng(10000), n_aircraft=10, fleet=fleet)
    assert again.aircraft_type == sc.aircraft_type
    circ = make_scenario("circle_atc", np.random.default_rng(3), n_aircraft=6, fleet={"A320": 1, "E190": 1})
    assert set(circ.aircraft_type) <= {"A320", "E190"}


def test_mixed_typed_and_generic_and_overrides(tmp_path):
    pytest.importorskip("openap")
    base = make_scenario("circle_atc", None, n_aircraft=4)
    data = base.to_dict()
    data.pop("limits")
    data["aircraft_type"] = ["A320", None, "b738", None]
    sc = scenario_from_dict(data)
    assert sc.aircraft_type == ("A320", None, "B738", None)
    np.testing.assert_array_equal(sc.limits.u_desired[[1, 3]], base.limits.u_desired[[1, 3]])
    assert sc.limits.u_desired[0] != base.limits.u_desired[0]
    # explicit limits win over derived ones
    data["limits"] = {"omega_max": 0.04}
    assert np.all(scenario_from_dict(data).limits.omega_max == 0.04)
    # JSON round trip keeps types and limits
    p = tmp_path / "typed.json"
    save_scenario(sc, p)
    back = load_scenario(p)
    assert back.aircraft_type == sc.aircraft_type
    for f in fields(sc.limits):
        np.testing.assert_array_equal(getattr(back.limits, f.name), getattr(sc.limits, f.name))


def test_atmosphere_matches_openap():
    pytest.importorskip("openap")
    from openap import aero

    h = np.linspace(0, 20000, 41)
    np.testing.assert_allclose(atmosphere.mach2tas(0.8, h), aero.mach2tas(0.8, h), rtol=1e-12)
    np.testing.assert_allclose(atmosphere.cas2tas(150.0, h), aero.cas2tas(150.0, h), rtol=1e-10)
    np.testing.assert_allclose(atmosphere.tas2cas(240.0, h), aero.tas2cas(240.0, h), rtol=1e-10)
    np.testing.assert_allclose(atmosphere.tas2cas(atmosphere.cas2tas(140.0, h), h), 140.0, rtol=1e-12)


def test_env_flies_the_typed_limits():
    """The env's batched scenario carries the type-derived limits of its episode's draw."""
    pytest.importorskip("openap")
    from gymnasium.utils import seeding

    from nfair_env.env import NfairParallelEnv

    fleet = {"A320": 2, "E190": 1, "A359": 1}
    env = NfairParallelEnv("random_atc", scenario_options={"n_aircraft": 6, "fleet": fleet})
    env.reset(seed=10007)
    sc = env.scenario
    want = make_scenario("random_atc", seeding.np_random(10007)[0], n_aircraft=6, fleet=fleet)
    assert sc.aircraft_type == want.aircraft_type
    np.testing.assert_array_equal(sc.limits.u_max, want.limits.u_max)
    np.testing.assert_array_equal(env.sim.scenarios.limits.u_max[0], want.limits.u_max)
    np.testing.assert_array_equal(env.sim.scenarios.limits.climb_limit[0], want.limits.climb_limit)
