"""The shared fixtures of tests/conftest.py build what they say."""

from __future__ import annotations

import numpy as np


def test_paper_env_is_reset(paper_env):
    assert paper_env.agents == [f"aircraft_{i}" for i in range(5)]
    assert paper_env.scenario.units == "normalised"


def test_atc_env_is_si(atc_env):
    assert len(atc_env.agents) == 5
    assert atc_env.scenario.units == "si"


def test_head_on_env_two_aircraft(head_on_env):
    assert len(head_on_env.agents) == 2


def test_make_env_passes_config_fields(make_env):
    env = make_env("paper5", max_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert env.agents == []


def test_make_vector_env_shapes(make_vector_env):
    venv = make_vector_env("random_atc", num_envs=3, n_aircraft=4)
    obs, _ = venv.reset(seed=0)
    assert obs.shape[:2] == (3, 4)
