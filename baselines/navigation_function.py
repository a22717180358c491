"""Compatibility shim: the dipolar navigation function now lives in :mod:`baselines.nf.potential`
(and its parameters in :mod:`baselines.nf.options`); this module re-exports the public names."""

from .nf.options import FORMS, NFParams
from .nf.potential import (
    DENSE_EVAL_MAX_N,
    DENSE_PAIRS_MAX_N,
    RVF_MAX_OTHERS,
    Potential,
    goal_axes,
    neighbour_pairs,
    potential,
    potential_time_derivative,
)

__all__ = [
    "NFParams", "Potential", "potential", "potential_time_derivative", "neighbour_pairs", "goal_axes", "FORMS",
    "DENSE_PAIRS_MAX_N", "DENSE_EVAL_MAX_N", "RVF_MAX_OTHERS",
]
