"""``paper5``: the seed paper's section VI test case, as reconstructed in docs/design/nf.md §8.

Five aircraft with converging straight-line paths in the normalised frame (workspace ball of
radius 1, u_d = 5e-4, alpha_C = 15 deg, alpha_D = -20 deg, c = 0.01, dt = 1). The start and
goal coordinates are our reconstruction (docs/design/nf.md §8) (the paper does not print them).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import Scenario, Workspace
from .builder import build_scenario, check_overrides

PAPER5_START = np.array(
    [
        [-0.62, -0.30, -0.55],
        [-0.65, 0.35, 0.00],
        [-0.05, -0.30, 0.00],
        [0.25, -0.70, -0.30],
        [0.62, 0.05, 0.45],
    ]
)
PAPER5_GOAL = np.array(
    [
        [0.60, 0.25, -0.58],
        [0.55, 0.45, 0.00],
        [0.25, 0.75, 0.00],
        [-0.15, 0.35, 0.20],
        [-0.60, 0.10, 0.10],
    ]
)


def paper5(rng: np.random.Generator | None = None, **overrides: Any) -> Scenario:
    """The 5-aircraft scenario of the paper's section VI (deterministic; ``rng`` unused)."""
    check_overrides("paper5", overrides)
    overrides.setdefault("description", "Seed paper section VI, reconstruction of docs/design/nf.md §8")
    return build_scenario(
        "paper5", PAPER5_START, PAPER5_GOAL, "normalised", Workspace("sphere", (0, 0, 0), 1.0),
        max_steps=overrides.pop("max_steps", 10000), **overrides,
    )
