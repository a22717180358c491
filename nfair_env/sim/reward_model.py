"""The reward model of the batched simulator: the named terms of :mod:`nfair_env.rewards`, with their
per-slot constants.

:class:`RewardModel` is the simulator's :class:`~nfair_env.rewards.RewardAccumulator` (``sim.rewards``):
it holds the constants the terms are normalised by (one substep at desired speed, the control ranges
of the effort), installs them when a slot gets a new aircraft, and writes the terms of one env step
from what the step measured (the distance closed, the held controls, the ends).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..rewards import TERM_INDEX, RewardAccumulator

_PROGRESS, _DETOUR, _TIME, _EFFORT = (TERM_INDEX[t] for t in ("progress", "detour", "time", "control_effort"))
_LOS, _ARRIVAL, _COLLISION, _LEFT = (TERM_INDEX[t] for t in ("los", "arrival", "collision", "left_workspace"))


class RewardModel(RewardAccumulator):
    """Reward terms of B copies x N slots, with their per-slot constants.

    Args:
        num_envs: B. n_slots: N. weights: {term: weight}, every term of :data:`~nfair_env.rewards.REWARD_TERMS`.

    Attributes:
        terms: (B, N, T) unweighted term sums of the current step (from the accumulator).
        inv_step: (B, N) 1 / (u_d dt), per substep length at desired speed (scenario length units^-1).
        effort_w: (B, N, 3) weights of |u - u_d|, |alpha|, |omega| in the control effort:
            1 / (3 (u_max - u_min)), 1 / (3 max(alpha_C, -alpha_D)), 1 / (3 omega_max).
    """

    def __init__(self, num_envs: int, n_slots: int, weights: dict[str, float]) -> None:
        super().__init__(num_envs, n_slots, weights)
        self.inv_step = np.ones((num_envs, n_slots))
        self.effort_w = np.zeros((num_envs, n_slots, 3))

    def install_slots(self, b: int, slots: np.ndarray, rows: Any, dt: float) -> None:
        """The constants of copy ``b``'s ``slots`` (K,) from their limits ``rows`` (u_min, u_max,
        u_desired, climb_limit, descent_limit, omega_max, each (K,)) and the substep ``dt``."""
        self.inv_step[b, slots] = 1.0 / (rows.u_desired * dt)
        # effort = (|u - u_d| / (u_max - u_min) + |alpha| / alpha_lim + |omega| / omega_max) / 3
        self.effort_w[b, slots] = 1.0 / (
            3.0
            * np.stack(
                [rows.u_max - rows.u_min, np.maximum(rows.climb_limit, -rows.descent_limit), rows.omega_max], axis=-1
            )
        )

    def effort(self, dev: np.ndarray) -> np.ndarray:
        """(B, N) control effort per substep from ``dev`` (B, N, 3) = |u - u_d|, |alpha|, |omega|."""
        return np.einsum("bnk,bnk->bn", dev, self.effort_w)

    def add_los(self, los_any: np.ndarray) -> None:
        """One substep: (B, N) bool, slots in loss of separation with anyone."""
        self.terms[..., _LOS] += los_any

    def add_ends(self, collided: np.ndarray | None, arrived: np.ndarray | None, left: np.ndarray | None) -> None:
        """One substep: (B, N) bool masks of the slots that collided, arrived, left the workspace (None: none)."""
        terms = self.terms
        if collided is not None:
            terms[..., _COLLISION] += collided
        if arrived is not None:
            terms[..., _ARRIVAL] += arrived
        if left is not None:
            terms[..., _LEFT] += left

    def finish_step(
        self, closed: np.ndarray, path_rate: np.ndarray, n_fly: np.ndarray | float, effort: np.ndarray
    ) -> None:
        """The step's progress, detour, time and effort terms.

        Args:
            closed: (B, N) distance to goal closed over the step (scenario length units).
            path_rate: (B, N) 3D length flown per substep under the held controls.
            n_fly: (B, N) or scalar, substeps flown.
            effort: (B, N) control effort per substep (:meth:`effort`).
        """
        terms, inv_step = self.terms, self.inv_step
        np.multiply(closed, inv_step, out=terms[..., _PROGRESS])
        detour = path_rate * n_fly
        detour -= closed
        np.multiply(detour, inv_step, out=terms[..., _DETOUR])
        terms[..., _TIME] = n_fly
        np.multiply(effort, n_fly, out=terms[..., _EFFORT])
