"""Named reward terms; the reward of an aircraft is the weighted sum of its terms.

Each term is accumulated over the integration substeps of one env step, per aircraft:

=================  ==========================================================================
term               value per substep (sign of the default weight)
=================  ==========================================================================
progress           (d_before - d_after) / (u_d * dt): 3D distance to goal closed, in units of
                   one substep at desired speed (1 when flying straight at the goal), (+1)
los                1 while the aircraft is in loss of separation with anyone, (-1)
collision          1 on the substep it collides (its episode ends), (-100)
arrival            1 on the substep it arrives (its episode ends), (+50)
control_effort     (|omega|/omega_max + |alpha|/alpha_limit + |u - u_d|/(u_max - u_min)) / 3, (-0.05)
time               1 per substep flown, (-0.01)
left_workspace     1 on the substep it leaves the workspace (its episode ends), (-100)
detour             (3D length flown - distance to goal closed) / (u_d * dt) >= 0: zero when
                   flying straight at the goal; summed over an episode it is
                   (flown length - straight distance) / (u_d dt), the shortfall of path
                   efficiency. Off by default (0); a path-efficiency-aligned shaping term
=================  ==========================================================================

Weights come from ``EnvConfig.reward_weights`` (defaults in
:data:`nfair_env.config.DEFAULT_REWARD_WEIGHTS`).
"""

from __future__ import annotations

import numpy as np

from .config import DEFAULT_REWARD_WEIGHTS

REWARD_TERMS: tuple[str, ...] = tuple(DEFAULT_REWARD_WEIGHTS)


#: Column of each term in the accumulator's last axis.
TERM_INDEX: dict[str, int] = {t: i for i, t in enumerate(REWARD_TERMS)}


class RewardAccumulator:
    """Sums the terms over the substeps of one env step, for B copies x N slots.

    Attributes:
        terms: (B, N, T) unweighted term sums of the current step (T = len(REWARD_TERMS),
            columns in :data:`TERM_INDEX` order).
        weight_vec: (T,) the weights.
    """

    def __init__(self, n_envs: int, n: int, weights: dict[str, float]) -> None:
        self.names = REWARD_TERMS
        self.weight_vec = np.array([weights[t] for t in REWARD_TERMS])
        self.terms = np.zeros((n_envs, n, len(REWARD_TERMS)))

    def clear(self) -> None:
        self.terms.fill(0.0)

    def add(self, name: str, values: np.ndarray) -> None:
        """Add (B, N) values (or a scalar) to term ``name``."""
        self.terms[..., TERM_INDEX[name]] += values

    def total(self) -> np.ndarray:
        """(B, N) weighted sum (einsum's own loop, no BLAS: the same bits for any B)."""
        return np.einsum("bnk,k->bn", self.terms, self.weight_vec)

    def breakdown(self, b: int, slot: int) -> dict[str, float]:
        """Unweighted terms of one slot of copy ``b`` (for infos)."""
        return {t: float(v) for t, v in zip(self.names, self.terms[b, slot])}
