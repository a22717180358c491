"""The seed paper's dipolar navigation-function (NF) controller, as a package.

Modules (one concern each):

* :mod:`~baselines.nf.options`: :class:`NFParams` (the potential) and :class:`NFOptions` (the
  law), frozen and validated;
* :mod:`~baselines.nf.potential`: Phi_i of eq. (2) and its gradients (:func:`potential`), over
  dense per-copy blocks or sparse pair lists, with one copy of the algebra;
* :mod:`~baselines.nf.law`: the control law (3)–(8) as stages (:func:`nf_controls`);
* :mod:`~baselines.nf.frame`: the map into the normalised NF frame (:class:`NFFrame`);
* :mod:`~baselines.nf.policy`: the policy (:class:`NFPolicy`) and its statistics (:class:`NFStats`).
"""

from .frame import NFFrame
from .law import NFControls, nf_controls
from .options import (
    BLENDS,
    COLLIDED_MODES,
    FALLBACKS,
    FORMS,
    FORWARD_OMEGA_MAX,
    LAWS,
    NORMALISED_DESIRED_SPEED,
    NFOptions,
    NFParams,
)
from .policy import ATC_PRESET_SENSING_RADIUS, NFPolicy, NFStats, nf_aircraft_atc
from .potential import (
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
    "NFFrame", "NFControls", "nf_controls", "NFOptions", "NFParams", "NFPolicy", "NFStats", "Potential", "potential",
    "potential_time_derivative", "neighbour_pairs", "goal_axes", "BLENDS", "COLLIDED_MODES", "FALLBACKS", "FORMS",
    "FORWARD_OMEGA_MAX", "LAWS", "nf_aircraft_atc", "ATC_PRESET_SENSING_RADIUS", "NORMALISED_DESIRED_SPEED",
    "DENSE_EVAL_MAX_N", "DENSE_PAIRS_MAX_N", "RVF_MAX_OTHERS",
]
