"""Every bad user input is a ValueError naming the field: scenario files and dicts, EnvConfig,
scenario-family options. (CLI arguments: tests/test_cli.py; random documents:
tests/test_hypothesis.py.)

``python tests/audit_bad_inputs.py`` counts the outcomes of these tables (and the CLI's).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import nfair_env
from nfair_env.config import EnvConfig
from nfair_env.scenarios import load_scenario, make_scenario, scenario_from_dict
from nfair_env.validation import InputError


def _minimal() -> dict:
    return {"units": "normalised", "start_pos": [[-0.5, 0, 0], [0.5, 0.1, 0]], "goal_pos": [[0.5, 0, 0], [-0.5, 0.1, 0]]}


def _si() -> dict:
    return {"units": "si", "workspace": {"shape": "cylinder", "center": [0, 0, 0], "radius": 1e5, "z_min": 0,
                                         "z_max": 12000},
            "start_pos": [[-5e4, 0, 9000], [5e4, 1000, 9000]], "goal_pos": [[5e4, 0, 9000], [-5e4, 1000, 9000]]}


def _lim(**kw) -> dict:
    return {"limits": kw}


def _ws(**kw) -> dict:
    return {"workspace": {"shape": "sphere", "center": [0, 0, 0], "radius": 1.0, **kw}}


# (patch of the minimal document, text the message must contain)
DOC_CASES: list[tuple[dict, str]] = [
    ({"max_steps": None}, "max_steps"), ({"max_steps": [100]}, "max_steps"), ({"max_steps": 1.5}, "max_steps"),
    ({"max_steps": "100"}, "max_steps"), ({"max_steps": True}, "max_steps"), ({"max_steps": 0}, "max_steps"),
    ({"max_steps": -3}, "max_steps"), ({"max_steps": 1e300}, "max_steps"), ({"max_steps": 10**20}, "max_steps"),
    ({"max_steps": {"a": 1}}, "max_steps"),
    ({"arrival_heading_tol": "x"}, "arrival_heading_tol"), ({"arrival_heading_tol": 0}, "arrival_heading_tol"),
    ({"arrival_heading_tol": 4.0}, "arrival_heading_tol"), ({"arrival_heading_tol": None}, "arrival_heading_tol"),
    ({"arrival_heading_tol": True}, "arrival_heading_tol"),
    ({"start_heading": "abc"}, "start_heading"), ({"start_heading": [1, "a"]}, "start_heading"),
    ({"start_heading": [[1, 2]]}, "start_heading"), ({"start_heading": [1, 2, 3]}, "start_heading"),
    ({"start_heading": 1e9}, "start_heading"), ({"start_heading": [True, False]}, "start_heading"),
    ({"goal_heading": None}, "goal_heading"), ({"goal_heading": {"x": 1}}, "goal_heading"),
    ({"start_pos": [[1e200, 0, 0], [0.5, 0, 0]]}, "start_pos"), ({"goal_pos": [[1e200, 0, 0], [-0.5, 0, 0]]}, "goal_pos"),
    ({"start_pos": [["a", 0, 0], [0.5, 0, 0]]}, "start_pos"), ({"start_pos": [[True, 0, 0], [0.5, 0, 0]]}, "start_pos"),
    ({"start_pos": [[0, 0, 0], [0.5, 0]]}, "start_pos"), ({"start_pos": []}, "start_pos"),
    ({"start_pos": [[]]}, "start_pos"), ({"start_pos": {"x": 0}}, "start_pos"), ({"start_pos": "here"}, "start_pos"),
    ({"start_pos": 0.5}, "start_pos"), ({"start_pos": [0.5, 0, 0]}, "start_pos"), ({"start_pos": None}, "start_pos"),
    ({"start_pos": [[[0, 0, 0]], [[1, 0, 0]]]}, "start_pos"), ({"start_pos": [[0, None, 0], [0.5, 0, 0]]}, "start_pos"),
    ({"goal_pos": [[0.5, 0, 0]]}, "goal_pos"), ({"goal_pos": [[0.5, 0, 0], [-0.5, 0, 0], [0, 0, 0]]}, "goal_pos"),
    ({"start_pos": [[-0.5, 0, 0], [0.5, 0, 0]], "goal_pos": [[-0.5, 0, 0], [-0.5, 0.5, 0]]}, "equals its goal_pos"),
    ({"goal_pos": [[0, 0, 0], [0, 0, 0]]}, "goals closer"), ({"goal_pos": [[0, 0, 0], [0.03, 0, 0]]}, "goals closer"),
    ({"start_pos": [[0, 0, 0], [0.01, 0, 0]]}, "collision"), ({"start_pos": [[0, 0, 0], [0, 0, 0]]}, "collision"),
    ({"arrival_radius": 0.999}, "arrival_radius"), ({"arrival_radius": 2.0}, "arrival_radius"),
    ({"arrival_radius": -1}, "arrival_radius"), ({"target_radius": 1.5}, "target_radius"),
    ({"target_radius": "0.01"}, "target_radius"), ({"sensing_radius": 0}, "sensing_radius"),
    ({"sensing_radius": float("inf")}, "sensing_radius"),
    ({"dt": 1e300}, "dt"), ({"dt": 0}, "dt"), ({"dt": -1}, "dt"), ({"dt": "1"}, "dt"), ({"dt": True}, "dt"),
    ({"dt": None}, "dt"), ({"dt": [1.0]}, "dt"), ({"dt": 5000.0}, "dt"),
    ({"lookahead": -1}, "lookahead"), ({"lookahead": 1e300}, "lookahead"), ({"lookahead": "x"}, "lookahead"),
    ({"sep_h": 0}, "sep_h"), ({"sep_h": 5.0}, "sep_h"), ({"sep_h": [0.05]}, "sep_h"), ({"sep_v": "a"}, "sep_v"),
    ({"sep_v": -0.1}, "sep_v"), ({"sep_h": [0.05, float("nan")]}, "sep_h"),
    (_lim(u_max=1e300), "u_max"), (_lim(u_max=2.0), "dt"), (_lim(u_max=-1), "u_max"), (_lim(u_max="fast"), "u_max"),
    (_lim(u_min=1.0), "u_min"), (_lim(u_min=-1.0), "u_min"), (_lim(u_desired=0), "u_desired"),
    (_lim(u_desired=1.0), "u_desired"), (_lim(omega_max=0), "omega_max"), (_lim(omega_max=10.0), "omega_max"),
    (_lim(climb_limit=0.0), "climb_limit"), (_lim(climb_limit=2.0), "climb_limit"),
    (_lim(descent_limit=0.1), "descent_limit"), (_lim(descent_limit=-2.0), "descent_limit"),
    (_lim(radius=2.0), "limits.radius"), (_lim(radius=0.6), "collision"), (_lim(radius=0), "limits.radius"),
    (_lim(radius=[0.01, 0.02, 0.03]), "limits.radius"), (_lim(radius=None), "limits.radius"),
    (_lim(radius=True), "limits.radius"), (_lim(bogus=1), "limits"), ({"limits": [1, 2]}, "limits"),
    ({"limits": "fast"}, "limits"),
    ({"units": 5}, "units"), ({"units": "imperial"}, "units"), ({"units": "normalized"}, "units"),
    ({"units": None}, "units"), ({"units": ["si"]}, "units"), ({"units": "si"}, "workspace"),
    ({"workspace": [0, 0, 0, 1]}, "workspace"), (_ws(radius=0), "workspace.radius"),
    (_ws(radius="1"), "workspace.radius"), (_ws(radius=1e300), "workspace.radius"), (_ws(center=[0, 0]), "center"),
    (_ws(center="origin"), "center"), (_ws(shape=5), "workspace.shape"), (_ws(shape="cube"), "workspace.shape"),
    (_ws(z_min=-1), "z_min"), (_ws(bogus=1), "workspace"),
    ({"workspace": {"shape": "cylinder", "radius": 1.0, "z_min": 1, "z_max": -1}}, "z_min"),
    ({"workspace": {"shape": "cylinder", "radius": 1.0}}, "z_min"),
    ({"workspace": {"shape": "cylinder", "radius": 1.0, "z_min": -1, "z_max": "top"}}, "z_max"),
    ({"name": 5}, "name"), ({"name": "x" * 1000}, "name"), ({"description": ["a"]}, "description"),
    ({"speed": 3}, "unknown fields"), ({"units": "normalised", "limits": {"u_max": [1e-3, "x"]}}, "u_max"),
]

TOP_LEVEL_CASES: list[tuple[object, str]] = [
    ([1, 2], "top level"), ("scenario", "top level"), (None, "top level"), (5, "top level"),
    ({"start_pos": [[0, 0, 0]]}, "goal_pos"), ({"goal_pos": [[0, 0, 0]], "start_pos": [[0, 0, 0]]}, "units"),
]


@pytest.mark.parametrize("patch, field", DOC_CASES)
def test_bad_scenario_documents_name_the_field(tmp_path, patch, field):
    d = _minimal()
    d.update(patch)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=field) as err:
        load_scenario(p)
    assert isinstance(err.value, InputError) and str(p) in str(err.value)
    with pytest.raises(InputError, match=field):
        scenario_from_dict(d)


@pytest.mark.parametrize("doc, field", TOP_LEVEL_CASES)
def test_bad_top_level(doc, field):
    with pytest.raises(InputError, match=field):
        scenario_from_dict(doc)


@pytest.mark.parametrize("literal", ["Infinity", "-Infinity", "NaN"])
@pytest.mark.parametrize("field", ["max_steps", "dt", "arrival_radius"])
def test_non_finite_json_constants_name_the_field(tmp_path, literal, field):
    text = json.dumps(_minimal())[:-1] + f', "{field}": {literal}}}'
    p = tmp_path / "inf.json"
    p.write_text(text)
    with pytest.raises(InputError, match=field):
        load_scenario(p)


def test_si_frame_bounds():
    d = _si()
    assert scenario_from_dict(d).n_aircraft == 2
    for patch, field in [({"limits": {"radius": 7000.0}}, "limits.radius"), ({"sep_v": 20000.0}, "sep_v"),
                         ({"dt": 1000.0}, "dt"), ({"arrival_radius": 9.999e4}, "arrival_radius")]:
        with pytest.raises(InputError, match=field):
            scenario_from_dict({**d, **patch})


def test_file_level_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.json"
    with pytest.raises(InputError, match="no such scenario file") as e:
        load_scenario(missing)
    assert str(missing) in str(e.value)
    folder = tmp_path / "x.json"
    folder.mkdir()
    with pytest.raises(InputError, match="is a directory"):
        load_scenario(folder)
    with pytest.raises(InputError, match="is a directory"):
        make_scenario(str(folder), np.random.default_rng(0))
    latin = tmp_path / "latin.json"
    latin.write_bytes(json.dumps({**_minimal(), "name": "caf\u00e9"}, ensure_ascii=False).encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8") as e:
        load_scenario(latin)
    assert "latin.json" in str(e.value)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match="nested too deeply"):
        load_scenario(deep)
    deep_obj = tmp_path / "deep_obj.json"
    deep_obj.write_text(json.dumps({**_minimal(), "description": None})[:-1] + ', "name": ' + "[" * 50 + "]" * 50 + "}")
    with pytest.raises(InputError, match="nested too deeply"):
        load_scenario(deep_obj)
    for text, match in [("", "not valid JSON"), ("{", "not valid JSON"), ("\ufeff{}", "not valid JSON")]:
        p = tmp_path / "t.json"
        p.write_text(text)
        with pytest.raises(InputError, match=match):
            load_scenario(p)


# ------------------------------------------------------------------------------- EnvConfig
CONFIG_CASES: list[tuple[dict, str]] = [
    ({"sensing_radius": "1"}, "sensing_radius"), ({"sensing_radius": float("nan")}, "sensing_radius"),
    ({"sensing_radius": -1.0}, "sensing_radius"), ({"sensing_radius": True}, "sensing_radius"),
    ({"obs_clip": None}, "obs_clip"), ({"obs_clip": 1e-30}, "obs_clip"), ({"obs_clip": float("inf")}, "obs_clip"),
    ({"obs_clip": -1.0}, "obs_clip"), ({"obs_clip": "10"}, "obs_clip"), ({"obs_clip": 1e300}, "obs_clip"),
    ({"reward_weights": None}, "reward_weights"), ({"reward_weights": [("los", 1)]}, "reward_weights"),
    ({"reward_weights": {"bogus": 1}}, "reward_weights"), ({"reward_weights": {"los": "x"}}, "los"),
    ({"reward_weights": {"los": float("nan")}}, "los"), ({"reward_weights": {"los": True}}, "los"),
    ({"reward_weights": {"los": 1e300}}, "los"), ({"reward_weights": {1: 1.0}}, "reward_weights"),
    ({"render_size": 5}, "render_size"), ({"render_size": (10, 10)}, "render_size"),
    ({"render_size": ("a", "b")}, "render_size"), ({"render_size": (480, 640, 3)}, "render_size"),
    ({"render_size": (480.5, 640)}, "render_size"), ({"render_size": None}, "render_size"),
    ({"substeps": True}, "substeps"), ({"substeps": 0}, "substeps"), ({"substeps": 1.5}, "substeps"),
    ({"substeps": "2"}, "substeps"), ({"substeps": 10**9}, "substeps"), ({"substeps": None}, "substeps"),
    ({"max_steps": 0}, "max_steps"), ({"max_steps": "5"}, "max_steps"), ({"max_steps": float("inf")}, "max_steps"),
    ({"max_steps": True}, "max_steps"), ({"n_neighbours": -1}, "n_neighbours"), ({"n_neighbours": 1.5}, "n_neighbours"),
    ({"n_neighbours": 10**6}, "n_neighbours"), ({"n_neighbours": False}, "n_neighbours"),
    ({"record_history": "no"}, "record_history"), ({"record_history": 1}, "record_history"),
    ({"record_history": None}, "record_history"),
]


@pytest.mark.parametrize("kwargs, field", CONFIG_CASES)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(InputError, match=field) as err:
        EnvConfig(**kwargs)
    assert "must be" in str(err.value) or "unknown" in str(err.value)
    with pytest.raises(InputError, match=field):
        nfair_env.parallel_env("head_on", **kwargs)


def test_config_canonicalises_accepted_values():
    cfg = EnvConfig(substeps=np.int64(3), render_size=[64, 96], max_steps=10.0, obs_clip=5)
    assert cfg.substeps == 3 and type(cfg.substeps) is int
    assert cfg.render_size == (64, 96) and cfg.max_steps == 10 and type(cfg.max_steps) is int
    assert cfg.obs_clip == 5.0 and type(cfg.obs_clip) is float
    assert EnvConfig().render_size == (480, 640) and EnvConfig().obs_clip == 10.0


# ------------------------------------------------------------------------------- family options
OPTION_CASES: list[tuple[str, dict, str]] = [
    ("circle", {"n_aircraft": 1}, "n_aircraft"), ("circle", {"n_aircraft": "5"}, "n_aircraft"),
    ("circle", {"n_aircraft": 5.5}, "n_aircraft"), ("circle", {"n_aircraft": True}, "n_aircraft"),
    ("circle", {"n_aircraft": 10**7}, "n_aircraft"), ("circle", {"units": "imperial"}, "units"),
    ("circle", {"n_aircraft": 200}, "collision"), ("circle", {"dt": 1e300}, "dt"),
    ("random", {"density": 5.0}, "density"), ("random_atc", {"density": -1.0}, "density"),
    ("random_atc", {"density": "x"}, "density"), ("random", {"min_start_sep": 0.5}, "min_start_sep"),
    ("random", {"sep_h": "x"}, "sep_h"), ("random", {"n_aircraft": 0}, "n_aircraft"),
    ("random", {"sensing_radius": -1}, "sensing_radius"), ("random", {"n_aircraft": 500}, "could not place"),
    ("crossing", {"angle_deg": 0}, "angle_deg"), ("crossing", {"angle_deg": 180}, "angle_deg"),
    ("crossing", {"angle_deg": "x"}, "angle_deg"), ("crossing", {"angle_deg": float("nan")}, "angle_deg"),
    ("head_on", {"units": 5}, "units"), ("head_on", {"dt": 1e300}, "dt"), ("head_on", {"max_steps": 2.5}, "max_steps"),
    ("paper5", {"bogus": 1}, "unknown options"), ("paper5", {"units": "si"}, "units"), ("circle", {"start_pos": [[0, 0, 0]]}, "start_pos"), ("paper5", {"limits": {"u_max": 1e300}}, "u_max"),
    ("paper5", {"arrival_radius": 1.5}, "arrival_radius"), ("head_on_atc", {"sep_h": 1e9}, "sep_h"),
]


@pytest.mark.parametrize("name, options, field", OPTION_CASES)
def test_bad_family_options_name_the_field(name, options, field):
    with pytest.raises(ValueError, match=field):
        nfair_env.parallel_env(name, **options)


def test_huge_circle_fails_fast():
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="collision"):
        nfair_env.parallel_env("circle", n_aircraft=10**6)
    assert time.perf_counter() - t0 < 20  # was a 21.8 TiB allocation; the k-d tree check is O(N log N)


@pytest.mark.parametrize("spec", [5, None, 1.5, ["paper5"], "nope", "missing.json"])
def test_bad_scenario_spec(spec):
    with pytest.raises(ValueError):
        nfair_env.parallel_env(spec)


SMALL_CASES: list[tuple[dict, str]] = [
    ({"sep_v": 1e-300}, "sep_v"), ({"sep_h": 1e-300}, "sep_h"), ({"sensing_radius": 1e-300}, "sensing_radius"),
    ({"target_radius": 1e-300}, "target_radius"), ({"arrival_radius": 1e-300}, "arrival_radius"),
    ({"lookahead": 1e-300}, "lookahead"), ({"dt": 1e-300}, "u_desired"), ({"limits": {"radius": 1e-300}}, "radius"),
    ({"limits": {"u_desired": 1e-300, "u_min": -1e-300}}, "u_desired"),
]


@pytest.mark.parametrize("patch, field", SMALL_CASES)
def test_degenerately_small_lengths_rejected(patch, field):
    d = _minimal()
    d.update(patch)
    with pytest.raises(InputError, match=field):
        scenario_from_dict(d)
