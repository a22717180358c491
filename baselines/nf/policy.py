"""The NF controller as a policy: :class:`NFPolicy` and its per-episode statistics :class:`NFStats`.

:class:`NFPolicy` maps each scenario into the NF frame (:class:`~baselines.nf.frame.NFFrame`),
runs the law (:func:`~baselines.nf.law.nf_controls`) for every active aircraft, maps the
controls back, clips them to the aircraft limits and returns env actions.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from nfair_env.dynamics import clip_controls, controls_to_actions
from nfair_env.scenarios.base import AircraftLimits, Scenario
from nfair_env.state import TrafficState

from ..base import actions_dict
from .frame import NFFrame
from .law import NFControls, nf_controls
from .options import NFOptions, NFParams

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.env import NfairParallelEnv


@dataclass
class NFStats:
    """Per-episode counters of :class:`NFPolicy` (reset by ``reset``).

    Counts are agent-steps (one per active aircraft per ``act``/``controls`` call).

    Attributes:
        steps: calls. agent_steps: active aircraft summed over calls.
        case2: second case of (5a). u_capped: the u_max guard hit.
        omega_capped: |omega| cut to the law's or the aircraft's omega_max.
        reversing: the law asked for u < 0. reverse_clipped: ... and u_min > 0 clipped it.
        limit_clipped: any control changed by the aircraft limits (clip_controls).
        collided: Phi_i = 1 (contact or outside the workspace ball) seen by the law.
        phi_rise: en-route agent-steps (farther than 2c from the goal) where Phi_i rose by
            more than ``phi_rise_tol`` since the previous call; phi_rise_max the largest rise.
        per_aircraft_phi_rise, per_aircraft_reversing: (N_slots,) int counts.
    """

    steps: int = 0
    agent_steps: int = 0
    case2: int = 0
    u_capped: int = 0
    omega_capped: int = 0
    reversing: int = 0
    reverse_clipped: int = 0
    limit_clipped: int = 0
    collided: int = 0
    phi_rise: int = 0
    phi_rise_max: float = 0.0
    per_aircraft_phi_rise: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    per_aircraft_reversing: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable counters (arrays as lists)."""
        out: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    def rates(self) -> dict[str, float]:
        """Each count divided by ``agent_steps``."""
        n = max(self.agent_steps, 1)
        keys = (
            "case2", "u_capped", "omega_capped", "reversing", "reverse_clipped", "limit_clipped", "collided", "phi_rise",
        )
        return {k: getattr(self, k) / n for k in keys}


class NFPolicy:
    """The seed paper's decentralised dipolar-NF controller as a :class:`baselines.base.Policy`.

    Args:
        options: :class:`NFOptions` (default: the faithful law).
        params: :class:`NFParams` (default ``NFParams()``). Its ``workspace_radius`` is
            replaced by the frame's, and its ``sensing_radius`` by the scenario's (in the
            frame) when ``use_scenario_sensing``.
        radius: collision radius the NF keeps apart: "auto" (the aircraft radius for
            normalised scenarios; max(radius, sep_h / 2) for SI ones, so that
            r_i + r_j = S_h: the protected zone, NF_SPEC §6.2), "collision" or "separation".
        use_scenario_sensing: take d_s from ``scenario.sensing_radius``.
        phi_rise_tol: tolerance of the Phi-rise counter.

    Attributes:
        stats: :class:`NFStats` of the current episode.
        last: the :class:`NFControls` of the last call (frame units, active aircraft only).
        frame: the :class:`NFFrame` in use.
    """

    def __init__(
        self,
        options: NFOptions | None = None,
        params: NFParams | None = None,
        *,
        radius: str = "auto",
        use_scenario_sensing: bool = True,
        phi_rise_tol: float = 1e-9,
    ) -> None:
        if radius not in ("auto", "collision", "separation"):
            raise ValueError(f"radius must be 'auto', 'collision' or 'separation', got {radius!r}")
        self.options = options if options is not None else NFOptions()
        self.base_params = params if params is not None else NFParams()
        self.radius_mode = radius
        self.use_scenario_sensing = use_scenario_sensing
        self.phi_rise_tol = float(phi_rise_tol)
        self.name = f"nf_{self.options.law}"
        self.stats = NFStats()
        self.last: NFControls | None = None
        self.frame: NFFrame | None = None
        self._scenario: Scenario | None = None
        self._prev_phi: np.ndarray | None = None

    # -- setup ---------------------------------------------------------------------------
    def _setup(self, scenario: Scenario, sensing_radius: float | None = None) -> None:
        kappa = self.base_params.kappa
        frame = NFFrame.from_scenario(scenario, kappa=kappa)
        lim = scenario.limits
        n = scenario.n_aircraft
        mode = self.radius_mode
        if mode == "auto":
            mode = "collision" if scenario.units == "normalised" else "separation"
        r = lim.radius if mode == "collision" else np.maximum(lim.radius, 0.5 * scenario.sep_h)
        upd: dict[str, Any] = {"workspace_radius": frame.workspace_radius}
        if self.use_scenario_sensing:
            ds = scenario.sensing_radius if sensing_radius is None else sensing_radius
            upd["sensing_radius"] = float(frame.length_to(ds))
        self.params = replace(self.base_params, **upd)
        self.frame = frame
        self._scenario = scenario
        self._radii = frame.length_to(r)
        self._ud = frame.speed_to(lim.u_desired)
        self._climb = frame.angle_to(lim.climb_limit)
        self._descent = frame.angle_to(lim.descent_limit)
        self._umax = frame.speed_to(lim.u_max)
        self._wmax = frame.rate_to(lim.omega_max)
        self._rev = lim.u_min < 0
        self._c = float(frame.length_to(scenario.target_radius))
        self._prev_phi = np.full(n, np.nan)
        self._lim_cache = None
        self.stats = NFStats(
            per_aircraft_phi_rise=np.zeros(n, dtype=np.int64), per_aircraft_reversing=np.zeros(n, dtype=np.int64)
        )

    def reset(self, env: "NfairParallelEnv") -> None:
        """Build the frame from ``env.scenario`` and clear the statistics.

        The sensing radius is the env's (``env.config.sensing_radius`` if set, else the
        scenario's), so the NF sees the neighbours the observations see.
        """
        cfg = getattr(env, "config", None)
        self._setup(env.scenario, getattr(cfg, "sensing_radius", None))

    # -- core ----------------------------------------------------------------------------
    def controls(self, traffic: TrafficState, scenario: Scenario, record: bool = True) -> np.ndarray:
        """Controls for every slot, in the scenario's units, clipped to the aircraft limits.

        Inactive slots are ignored (not neighbours) and get zeros. Neighbour velocities are
        the broadcast ones, ``traffic.vel`` (the controls applied over the last step).

        Args:
            traffic: the current :class:`TrafficState` (N slots).
            scenario: its :class:`Scenario`.
            record: update :attr:`stats` and :attr:`last`.

        Returns:
            (N, 3) [u, w, omega].
        """
        if scenario is not self._scenario:
            self._setup(scenario)
        fr = self.frame
        assert fr is not None
        act = np.flatnonzero(np.asarray(traffic.active, dtype=bool))
        n_slots = traffic.n
        out = np.zeros((n_slots, 3))
        if act.size == 0:
            return out
        pos = fr.pos_to(traffic.pos[act])
        goals = fr.pos_to(traffic.goal[act])
        vel = fr.vel_to(traffic.vel[act])
        res = nf_controls(
            pos, traffic.heading[act], vel, goals, traffic.goal_heading[act], self._radii[act], self._ud[act],
            self._climb[act], self._descent[act], self.params, self.options,
            u_max=self._umax[act], omega_max=self._wmax[act], c=self._c, can_reverse=self._rev[act],
        )
        u = fr.speed_from(res.u)
        w = fr.vspeed_from(res.w)
        om = fr.rate_from(res.omega)
        lim = self._limits_of(scenario, act)
        uc, wc, oc = clip_controls(u, w, om, lim)
        out[act, 0], out[act, 1], out[act, 2] = uc, wc, oc
        if record:
            self._record(res, act, pos, goals, u, w, om, uc, wc, oc, lim)
        return out

    def _limits_of(self, scenario: Scenario, act: np.ndarray) -> AircraftLimits:
        """The limits of the active slots ``act`` (cached for the last active set)."""
        if act.size == scenario.n_aircraft:
            return scenario.limits
        key = act.tobytes()
        if self._lim_cache is None or self._lim_cache[0] != key:
            self._lim_cache = (key, scenario.limits.subset(act))
        return self._lim_cache[1]

    def _record(self, res: NFControls, act, pos, goals, u, w, om, uc, wc, oc, lim: AircraftLimits) -> None:
        st = self.stats
        st.steps += 1
        st.agent_steps += int(act.size)
        st.case2 += int(res.case2.sum())
        st.u_capped += int(res.u_capped.sum())
        st.omega_capped += int((res.omega_capped | (np.abs(oc) < np.abs(om) * (1 - 1e-12))).sum())
        st.reversing += int(res.reversing.sum())
        st.reverse_clipped += int((res.reversing & (lim.u_min > 0)).sum())
        tol = 1e-12 * np.maximum(np.abs(lim.u_max), 1.0)
        changed = (np.abs(uc - u) > tol) | (np.abs(wc - w) > tol) | (np.abs(oc - om) > 1e-12)
        st.limit_clipped += int(changed.sum())
        st.collided += int(res.collided.sum())
        st.per_aircraft_reversing[act] += res.reversing
        prev = self._prev_phi[act]
        rise = res.phi - prev
        en_route = np.linalg.norm(pos - goals, axis=1) > 2.0 * (self.options.c or self._c)
        rose = np.isfinite(rise) & (rise > self.phi_rise_tol) & en_route
        st.phi_rise += int(rose.sum())
        st.per_aircraft_phi_rise[act] += rose
        if rose.any():
            st.phi_rise_max = max(st.phi_rise_max, float(rise[rose].max()))
        self._prev_phi[act] = res.phi
        self.last = res

    def act(self, env: "NfairParallelEnv") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents (actions through the env's action map)."""
        traffic = env.traffic
        scenario = env.scenario
        ctrl = self.controls(traffic, scenario)
        actions = np.zeros((traffic.n, 3), dtype=np.float32)
        act = np.flatnonzero(np.asarray(traffic.active, dtype=bool))
        if act.size:
            actions[act] = controls_to_actions(ctrl[act, 0], ctrl[act, 1], ctrl[act, 2], self._limits_of(scenario, act))
        return actions_dict(env, actions)


__all__ = ["NFPolicy", "NFStats"]
