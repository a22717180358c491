"""Property-based tests (hypothesis) of the input layer.

Properties:

* a random JSON-like scenario document gives a valid Scenario or an
  :class:`~nfair_env.validation.InputError` (a ValueError) naming a field, never another
  exception; an accepted one gives an env whose first steps are finite (no NaN or inf in
  positions, observations and rewards);
* random file contents (bytes) give a Scenario or an InputError naming the file;
* random EnvConfig arguments give a config or an InputError naming the field.

Runtime is bounded by ``max_examples`` and the document sizes (the file takes ~10 s on one core).
"""

from __future__ import annotations

import json
import math
import os
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import nfair_env  # noqa: E402
from nfair_env.config import DEFAULT_REWARD_WEIGHTS, EnvConfig  # noqa: E402
from nfair_env.scenarios import load_scenario, scenario_from_dict  # noqa: E402
from nfair_env.validation import InputError  # noqa: E402

#: NFAIR_HYPOTHESIS_SCALE=10 runs ten times the examples (a longer bug hunt than CI's).
SCALE = max(1, int(os.environ.get("NFAIR_HYPOTHESIS_SCALE", "1")))
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                      HealthCheck.function_scoped_fixture])

# ----------------------------------------------------------------------------- strategies
#: any JSON value (floats include NaN and +/-inf, as Python's json module reads them)
json_leaf = st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=8)
json_any = st.recursive(json_leaf, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6),
                                                                                             kids, max_size=4),
                        max_leaves=12)

# plausible numbers around the valid ranges of the normalised frame (and far outside them)
inner = st.floats(-0.55, 0.55, allow_nan=False)  # a cube inside the unit-sphere workspace
plausible = st.one_of(st.floats(1e-4, 2.0), st.floats(-2.0, 0.0), st.sampled_from([0.0, 1e300, -1e300, 1e-300]),
                      st.integers(-3, 10**6))


def positions(n: int):
    """(n, 3) lists: uniform from a drawn seed (hypothesis alone favours coincident points),
    or hypothesis's own (edge) values now and then."""
    seeded = st.integers(0, 2**32 - 1).map(lambda seed: np.random.default_rng(seed).uniform(-0.55, 0.55, (n, 3)).tolist())
    own = st.lists(st.lists(inner, min_size=3, max_size=3), min_size=n, max_size=n)
    return st.integers(0, 4).flatmap(lambda k: own if k == 4 else seeded)


def pick(good, junk_odds: int = 12):
    """Mostly ``good``, now and then any JSON value (hypothesis favours small integers, so
    the top of the range is the rare branch; repeated one_of branches would be merged)."""
    return st.integers(0, junk_odds).flatmap(lambda k: json_any if k == junk_odds else good)


def rarely(odds: int):
    return st.integers(0, odds).map(lambda k: k == odds)


@st.composite
def scenario_docs(draw):
    """Scenario documents: valid-looking fields, each replaced by any JSON value now and
    then; sometimes a required field dropped, an unknown field added or the whole document junk."""
    n = draw(st.integers(1, 4))
    doc: dict = {"units": draw(pick(st.sampled_from(["normalised", "normalised", "normalised", "si"]))),
                 "start_pos": draw(pick(positions(n))), "goal_pos": draw(pick(positions(n)))}
    optional = {
        "max_steps": st.integers(1, 200) | st.floats(0.5, 300.0),
        "dt": plausible, "lookahead": plausible, "target_radius": plausible, "arrival_radius": st.floats(1e-4, 0.3),
        "arrival_heading_tol": plausible, "sensing_radius": plausible,
        "sep_h": plausible | st.lists(plausible, max_size=4), "sep_v": plausible,
        "start_heading": st.floats(-7, 7) | st.lists(st.floats(-7, 7), min_size=n, max_size=n),
        "goal_heading": st.floats(-7, 7), "name": st.text(max_size=10), "description": st.text(max_size=10),
        "limits": st.fixed_dictionaries({}, optional={
            k: plausible for k in ("u_min", "u_max", "u_desired", "omega_max", "climb_limit", "descent_limit",
                                   "radius")}),
        "workspace": st.fixed_dictionaries({"shape": st.sampled_from(["sphere", "cylinder"])},
                                           optional={"radius": plausible,
                                                     "center": st.lists(inner, min_size=3, max_size=3),
                                                     "z_min": plausible, "z_max": plausible}),
    }
    for key in draw(st.sets(st.sampled_from(sorted(optional)), max_size=4)):
        doc[key] = draw(pick(optional[key]))
    if draw(rarely(40)):
        doc["bogus"] = draw(json_any)
    if draw(rarely(40)):
        doc.pop(draw(st.sampled_from(["units", "start_pos", "goal_pos"])))
    if draw(rarely(40)):
        return draw(json_any)
    return doc


def _names_a_field(exc: InputError) -> bool:
    leaf = exc.field.split("[")[0].split(".")[-1]
    return bool(exc.field) and leaf in str(exc)


def _first_steps_finite(sc, steps: int = 4) -> None:
    env = nfair_env.parallel_env(sc, n_neighbours=2)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for o in obs.values():
        assert np.all(np.isfinite(o))
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        obs, rew, _, _, _ = env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
        assert all(math.isfinite(r) for r in rew.values()), rew
        assert all(np.all(np.isfinite(o)) for o in obs.values())
        assert np.all(np.isfinite(env.traffic.pos))
    m = env.episode_metrics()
    assert math.isfinite(m.min_separation) and all(math.isfinite(e) for e in m.control_effort_omega)


# ----------------------------------------------------------------------------- properties
@settings(max_examples=400 * SCALE, **SETTINGS)
@given(scenario_docs())
def test_random_documents_valid_or_a_field_error(doc):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an overflow on the way is a bug too
        try:
            sc = scenario_from_dict(doc)
        except InputError as exc:
            assert _names_a_field(exc), (exc.field, str(exc))
            return
        _first_steps_finite(sc)


@settings(max_examples=60 * SCALE, **SETTINGS)
@given(scenario_docs().filter(lambda d: isinstance(d, dict) and d.get("units") == "normalised"))
def test_round_trip_of_accepted_documents(doc):
    try:
        sc = scenario_from_dict(doc)
    except InputError:
        return
    back = scenario_from_dict(json.loads(json.dumps(sc.to_dict())))
    np.testing.assert_array_equal(back.start_pos, sc.start_pos)
    np.testing.assert_array_equal(back.limits.radius, sc.limits.radius)
    assert back.max_steps == sc.max_steps and back.workspace == sc.workspace


@settings(max_examples=150 * SCALE, **SETTINGS)
@given(st.one_of(st.binary(max_size=64), scenario_docs().map(lambda d: json.dumps(d).encode()),
                 st.text(max_size=40).map(str.encode)))
def test_random_file_contents(tmp_path_factory, raw):
    p = tmp_path_factory.mktemp("h") / "scenario.json"
    p.write_bytes(raw)
    try:
        load_scenario(p)
    except InputError as exc:
        assert str(p) in str(exc), str(exc)


config_values = st.one_of(json_leaf, st.tuples(json_leaf, json_leaf), st.integers(-5, 5000),
                          st.floats(-1e3, 1e3), st.dictionaries(st.sampled_from([*DEFAULT_REWARD_WEIGHTS, "bogus"]),
                                                                json_leaf | st.floats(-10, 10), max_size=3))


@settings(max_examples=300 * SCALE, **SETTINGS)
@given(st.dictionaries(st.sampled_from(["substeps", "max_steps", "n_neighbours", "sensing_radius", "reward_weights",
                                        "render_size", "record_history", "obs_clip"]), config_values, max_size=4))
def test_random_config_valid_or_a_field_error(kwargs):
    try:
        cfg = EnvConfig(**kwargs)
    except InputError as exc:
        assert exc.field.split("[")[0] in kwargs and _names_a_field(exc), (exc.field, str(exc))
        return
    assert isinstance(cfg.substeps, int) and cfg.substeps >= 1
    assert isinstance(cfg.record_history, bool) and math.isfinite(cfg.obs_clip) and cfg.obs_clip > 0
    assert all(math.isfinite(w) for w in cfg.weights.values())


family_options = st.dictionaries(
    st.sampled_from(["n_aircraft", "units", "density", "min_start_sep", "angle_deg", "sep_h", "dt", "max_steps",
                     "arrival_radius", "sensing_radius", "limits", "description", "bogus"]),
    st.one_of(json_leaf, st.integers(0, 12), st.floats(0.0, 200.0), st.sampled_from(["si", "normalised"]),
              st.fixed_dictionaries({}, optional={"u_max": plausible, "radius": plausible})),
    max_size=3)


@settings(max_examples=200 * SCALE, **SETTINGS)
@given(st.sampled_from(sorted(nfair_env.list_scenarios())), family_options)
def test_random_family_options_valid_or_a_field_error(name, options):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            env = nfair_env.parallel_env(name, **options)
    except InputError as exc:
        assert _names_a_field(exc), (exc.field, str(exc))
        return
    except ValueError as exc:  # the families' own outcomes: no feasible draw
        assert "could not place" in str(exc) or "no draw with a conflict" in str(exc), str(exc)
        return
    _first_steps_finite(env.scenario, steps=2)
