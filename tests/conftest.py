"""Shared fixtures (the common env constructions) and the slow-test list of the fast lane.

Fast lane: ``pytest -m "not slow"`` (under a minute on a 2-core machine); CI runs everything.
A test is marked slow either with ``@pytest.mark.slow`` in its file or by its node id in
:data:`SLOW` below (one list, so marking does not touch the test files).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

import nfair_env

#: Tests of more than about 2 s (measured with ``pytest --durations=0`` on the 2-core machine), by
#: node id without parameters: every parametrisation of a listed test is slow.
SLOW: frozenset[str] = frozenset()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.nodeid.split("[")[0] in SLOW:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def make_env() -> Iterator[Callable[..., nfair_env.NfairParallelEnv]]:
    """Factory of PettingZoo envs, ``make_env(scenario="paper5", **kwargs)``; each is closed after the test."""
    made: list[nfair_env.NfairParallelEnv] = []

    def make(scenario: Any = "paper5", **kwargs: Any) -> nfair_env.NfairParallelEnv:
        env = nfair_env.parallel_env(scenario=scenario, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture
def paper_env(make_env) -> nfair_env.NfairParallelEnv:
    """The paper's five aircraft (``paper5``), reset with seed 0."""
    env = make_env("paper5")
    env.reset(seed=0)
    return env


@pytest.fixture
def atc_env(make_env) -> nfair_env.NfairParallelEnv:
    """Five aircraft of ``random_atc`` (SI units), reset with seed 0."""
    env = make_env("random_atc", n_aircraft=5)
    env.reset(seed=0)
    return env


@pytest.fixture
def head_on_env(make_env) -> nfair_env.NfairParallelEnv:
    """Two aircraft flying at each other (``head_on``, normalised frame), reset with seed 0."""
    env = make_env("head_on")
    env.reset(seed=0)
    return env


@pytest.fixture
def make_vector_env() -> Callable[..., nfair_env.NfairVectorEnv]:
    """Factory of batched envs, ``make_vector_env(scenario, num_envs, **kwargs)``."""

    def make(scenario: Any = "paper5", num_envs: int = 2, **kwargs: Any) -> nfair_env.NfairVectorEnv:
        return nfair_env.vector_env(scenario, num_envs=num_envs, **kwargs)

    return make
