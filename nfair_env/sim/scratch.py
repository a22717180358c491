"""Reusable work arrays, so that the per-step temporaries of a large batch are allocated once.

Large temporaries (the (B, N, N) pair matrices, the (B, N, K) neighbour gathers) are above
the C allocator's mmap threshold: allocating them afresh every step means fresh pages,
page faults and zeroing on every call, which costs more than the arithmetic at B ~ 1000.
A :class:`Scratch` hands out one array per name, reallocated only when the shape changes.
"""

from __future__ import annotations

import numpy as np


class Scratch:
    """Named work arrays: ``get(name, shape, dtype)`` returns the same array while the shape holds.

    The contents are undefined on return (as ``np.empty``); every user overwrites them.
    """

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
        a = self._arrays.get(name)
        if a is None or a.shape != shape or a.dtype != dtype:
            a = self._arrays[name] = np.empty(shape, dtype)
        return a
