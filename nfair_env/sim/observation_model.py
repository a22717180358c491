"""The observation model of the batched simulator: its per-copy constants and the call that observes.

:class:`ObservationModel` holds what the observations of :mod:`nfair_env.observations` need beyond
the state (the limit features of every slot, the vertical and goal scales of every copy, K and the
clip bound), installs them when a copy gets a scenario or a slot a new flight, and builds the
(B, N, obs_dim) observations from the traffic with :func:`~nfair_env.observations.build_observations`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..observations import build_observations, observation_size
from .scratch import Scratch

if TYPE_CHECKING:  # pragma: no cover
    from ..surveillance import BroadcastPicture
    from .state import Traffic


class ObservationModel:
    """Observations of B copies x N slots, with their per-copy constants.

    Args:
        num_envs: B. n_slots: N.
        n_neighbours: K, neighbours per observation. clip: the bound of every entry.
        dense: the (B, N, N) pair path (N <= ``DENSE_MAX_N``): ``pair_sh`` / ``pair_sv`` are used.
        pair_sh, pair_sv: (B, N, N) pair zones the simulator keeps up to date in place (dense path), or None.
        pos_xy, goal_xy: (B, N) complex views ``x + iy`` of the traffic's (never reallocated) position
            and goal arrays.
        scratch: the simulator's :class:`~nfair_env.sim.scratch.Scratch` (work arrays).

    Attributes:
        obs_dim: observation length, ``13 + 8 K``.
        static_own: (B, N, 5) the limit features (entries 8-12): u_min / u_d, u_max / u_d,
            tan(alpha_C), tan(alpha_D), omega_max R_s / u_d.
        v_scale: (B,) S_h / S_v, the scale of vertical distances (max over the copy's aircraft).
        goal_scale: (B,) L_goal, the workspace's horizontal radius.
    """

    def __init__(
        self,
        num_envs: int,
        n_slots: int,
        n_neighbours: int,
        clip: float,
        dense: bool,
        pair_sh: np.ndarray | None,
        pair_sv: np.ndarray | None,
        pos_xy: np.ndarray,
        goal_xy: np.ndarray,
        scratch: Scratch,
    ) -> None:
        self.k = int(n_neighbours)
        self.clip = float(clip)
        self.obs_dim = observation_size(self.k)
        self.dense = bool(dense)
        self.static_own = np.zeros((num_envs, n_slots, 5))
        self.v_scale = np.ones(num_envs)
        self.goal_scale = np.ones(num_envs)
        self._pair_sh, self._pair_sv = (pair_sh, pair_sv) if dense else (None, None)
        self._pos_xy, self._goal_xy = pos_xy, goal_xy
        self._scratch = scratch

    def install_copy(self, b: int, sc: Any) -> None:
        """Copy ``b``'s scales from its scenario ``sc`` (a :class:`~nfair_env.scenarios.Scenario`)."""
        self.v_scale[b] = float(np.max(sc.sep_h) / np.max(sc.sep_v))
        self.goal_scale[b] = float(sc.workspace.horizontal_radius)

    def install_slots(self, b: int, slots: np.ndarray, rows: Any, sensing_radius: float) -> None:
        """The limit features of copy ``b``'s ``slots`` (K,).

        Args:
            rows: the slots' limits (attributes u_min, u_max, u_desired, climb_limit, descent_limit,
                omega_max, each (K,)). sensing_radius: R_s of the copy.
        """
        ud = rows.u_desired
        self.static_own[b, slots] = np.stack(
            [
                rows.u_min / ud,
                rows.u_max / ud,
                np.tan(rows.climb_limit),
                np.tan(rows.descent_limit),
                rows.omega_max * sensing_radius / ud,
            ],
            axis=-1,
        )

    def observe(
        self,
        traffic: Traffic,
        scenarios: Any,
        geometry: tuple | None = None,
        picture: BroadcastPicture | None = None,
    ) -> np.ndarray:
        """(B, N, obs_dim) float32 observations of the current state (layout: :mod:`nfair_env.observations`).

        Args:
            traffic: the :class:`~nfair_env.sim.state.Traffic`. scenarios: the
                :class:`~nfair_env.sim.state.ScenarioBatch` (u_d, zones, R_s per slot).
            geometry: the (rxy, rz, dh, s) pair geometry of the current positions that the
                proximity test left (dense path; consumed), or None.
            picture: the :class:`~nfair_env.surveillance.BroadcastPicture` the neighbours are seen
                through, or None (they are seen as they are).
        """
        tr, sb = traffic, scenarios
        return build_observations(
            tr.pos,
            tr.heading,
            None if self.dense else tr.vel,
            tr.u,
            tr.w,
            tr.goal,
            tr.goal_heading,
            tr.active,
            self.static_own,
            sb.limits.u_desired,
            sb.sep_h,
            sb.sep_v,
            self.v_scale,
            self.goal_scale,
            sb.sensing_radius,
            self.k,
            self.clip,
            geometry=geometry,
            pair_sh=self._pair_sh,
            pair_sv=self._pair_sv,
            scratch=self._scratch,
            pos_xy=self._pos_xy,
            goal_xy=self._goal_xy,
            seen_pos=None if picture is None else picture.seen_pos,
            seen_vel=None if picture is None else picture.seen_vel,
        )
