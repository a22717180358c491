"""Per-copy random generators, without Gymnasium.

:func:`make_rng` gives the stream of ``gymnasium.utils.seeding.np_random(seed)`` (a PCG64
generator over ``numpy.random.SeedSequence(seed)``), so every seeded episode is the one it
was when the core used Gymnasium's helper.
"""

from __future__ import annotations

import numpy as np

from ..validation import require_seed


def make_rng(seed: int | None = None) -> np.random.Generator:
    """A ``numpy`` generator seeded with ``seed`` (an int >= 0) or fresh entropy (None).

    Raises:
        ValueError: ``seed`` is not None and not an integer >= 0.
    """
    seed = require_seed(seed)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))
