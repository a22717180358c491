"""The NF controller as a policy: :class:`NFPolicy` and its per-episode statistics :class:`NFStats`.

:class:`NFPolicy` maps each scenario into the NF frame (:class:`~baselines.nf.frame.NFFrame`),
runs the law (:func:`~baselines.nf.law.nf_controls`) for every active aircraft, maps the
controls back, clips them to the aircraft limits and returns env actions.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from nfair_env.dynamics import clip_controls
from nfair_env.scenarios.base import Scenario
from nfair_env.sim.state import ScenarioBatch, Traffic

from .. import adapter
from .frame import NFFrame, NFFrameBatch
from .law import NFControls, nf_controls
from .options import NFOptions, NFParams

if TYPE_CHECKING:  # pragma: no cover
    from ..base import EnvView


@dataclass
class NFStats:
    """Counters of :class:`NFPolicy`, summed over the copies since the policy was bound to its
    batch (its first ``controls`` call, or the first after ``reset``; one env: one episode).

    Counts are agent-steps (one per active aircraft per ``controls`` call).

    Attributes:
        steps: calls. agent_steps: active aircraft summed over calls.
        case2: second case of (5a). u_capped: the u_max guard hit.
        omega_capped: |omega| cut to the law's or the aircraft's omega_max.
        reversing: the law asked for u < 0. reverse_clipped: ... and u_min > 0 clipped it.
        turn_to_descend: ... and the "aircraft" law's turn-to-descend rule flew u_min instead.
        limit_clipped: any control changed by the aircraft limits (clip_controls).
        collided: Phi_i = 1 (contact or outside the workspace ball) seen by the law.
        phi_rise: en-route agent-steps (farther than 2c from the goal) where Phi_i rose by
            more than ``phi_rise_tol`` since the previous call; phi_rise_max the largest rise.
        per_aircraft_phi_rise, per_aircraft_reversing: (B, N) int counts per slot.
    """

    steps: int = 0
    agent_steps: int = 0
    case2: int = 0
    u_capped: int = 0
    omega_capped: int = 0
    reversing: int = 0
    reverse_clipped: int = 0
    turn_to_descend: int = 0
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
            "case2", "u_capped", "omega_capped", "reversing", "reverse_clipped", "turn_to_descend", "limit_clipped",
            "collided", "phi_rise",
        )
        return {k: getattr(self, k) / n for k in keys}


class NFPolicy:
    """The seed paper's decentralised dipolar-NF controller as a :class:`baselines.base.Policy`.

    ``controls(traffic: Traffic, scenarios: ScenarioBatch) -> (B, N, 3)`` for B copies at once
    (the law runs once over all B x N slots; neighbours only within a copy); one env is a batch
    of one (``act(env)``: :func:`baselines.adapter.act`).

    Per-copy state (the frame and the scaled limits) is rebuilt for the copies whose
    ``scenarios.scenario_id`` changed; per-aircraft memory (the previous Phi_i of the
    Phi-rise counter) is cleared there and where ``traffic.age == 0``. Neighbour positions and
    velocities are the broadcast ones: the surveillance picture ``traffic.picture`` when there
    is one (:mod:`nfair_env.surveillance`), else the truth ``traffic.pos`` / ``traffic.vel``
    (the controls applied over the last step); each aircraft
    uses its own true state. The law keeps no other memory.

    Args:
        options: :class:`NFOptions` (default: the faithful law).
        params: :class:`NFParams` (default ``NFParams()``). Its ``workspace_radius`` is
            replaced by the frame's, and its ``sensing_radius`` by the scenario's (in the
            frame) when ``use_scenario_sensing``.
        radius: collision radius the NF keeps apart: "auto" (the aircraft radius for
            normalised scenarios; max(radius, sep_h / 2) for SI ones, so that
            r_i + r_j = S_h: the protected zone, docs/design/nf.md §6.2), "collision" or "separation".
        use_scenario_sensing: take d_s from the scenario (``scenario.sensing_radius``, or the
            batch's ``sensing_radius``, which is the env config's when set).
        phi_rise_tol: tolerance of the Phi-rise counter.
        sensing_radius: the NF's own d_s in the scenarios' length units, for every copy
            (overrides the scenario's and the env's; the env's observations keep theirs);
            ``None``: see ``use_scenario_sensing``.

    Attributes:
        stats: :class:`NFStats`.
        last: the :class:`NFControls` of the last recorded call (frame units), all (B, N) slots.
        frame: the :class:`NFFrame` of copy 0.
        frames: the :class:`NFFrameBatch` in use.
    """

    #: ``controls`` takes a whole batch (the evaluator runs all seeds as one batch).
    batched = True

    def __init__(
        self,
        options: NFOptions | None = None,
        params: NFParams | None = None,
        *,
        radius: str = "auto",
        use_scenario_sensing: bool = True,
        phi_rise_tol: float = 1e-9,
        sensing_radius: float | None = None,
    ) -> None:
        if sensing_radius is not None and not (np.isfinite(sensing_radius) and sensing_radius > 0):
            raise ValueError(f"sensing_radius must be None or a finite number > 0, got {sensing_radius!r}")
        self.sensing_radius = None if sensing_radius is None else float(sensing_radius)
        if radius not in ("auto", "collision", "separation"):
            raise ValueError(f"radius must be 'auto', 'collision' or 'separation', got {radius!r}")
        self.options = options if options is not None else NFOptions()
        self.base_params = params if params is not None else NFParams()
        self.radius_mode = radius
        self.use_scenario_sensing = use_scenario_sensing
        self.phi_rise_tol = float(phi_rise_tol)
        self.name = f"nf_{self.options.law}"
        self.stats = NFStats()
        self.frames: NFFrameBatch | None = None
        self._batch: ScenarioBatch | None = None  # the batch the per-copy arrays belong to
        self._sid: np.ndarray | None = None
        self.last: NFControls | None = None

    # -- per-copy setup ------------------------------------------------------------------
    def _bind(self, sb: ScenarioBatch) -> None:
        """Allocate the per-copy arrays for batch ``sb`` (every copy then counts as changed)."""
        b, n = sb.n_envs, sb.n_aircraft
        self._batch = sb
        self._sid = np.full(b, -1, dtype=np.int64)
        self.frames = NFFrameBatch(b)
        z = lambda: np.zeros((b, n))  # noqa: E731
        self._radii, self._ud, self._climb, self._descent = z(), z(), z(), z()
        self._umax, self._wmax, self._c, self._ds, self._rw, self._umin = z(), z(), z(), z(), z(), z()
        self._rev = np.zeros((b, n), dtype=bool)
        self._prev_phi = np.full((b, n), np.nan)
        self._nh = None  # cached dense Neighbourhood and the active mask it was built for
        self._nh_act = None
        self.stats = NFStats(per_aircraft_phi_rise=np.zeros((b, n), np.int64),
                             per_aircraft_reversing=np.zeros((b, n), np.int64))

    def _setup_copy(self, b: int, sc: Scenario, sensing_radius: float, sb: ScenarioBatch) -> None:
        """Frame and frame-scaled limits of copy ``b`` from its scenario (the frame) and the
        batch's slot rows (the limits and zones: a timed scenario's slots hold its flights)."""
        frame = NFFrame.from_scenario(sc, kappa=self.base_params.kappa)
        lim = sb.limits.row(b)
        mode = self.radius_mode
        if mode == "auto":
            mode = "collision" if sc.units == "normalised" else "separation"
        r = lim.radius if mode == "collision" else np.maximum(lim.radius, 0.5 * sb.sep_h[b])
        self.frames.set_copy(b, frame)
        self._radii[b] = frame.length_to(r)
        self._ud[b] = frame.speed_to(lim.u_desired)
        self._climb[b] = frame.angle_to(lim.climb_limit)
        self._descent[b] = frame.angle_to(lim.descent_limit)
        self._umax[b] = frame.speed_to(lim.u_max)
        self._umin[b] = frame.speed_to(lim.u_min)
        self._wmax[b] = frame.rate_to(lim.omega_max)
        self._rev[b] = lim.u_min < 0
        self._c[b] = float(frame.length_to(sc.target_radius))
        if self.sensing_radius is not None:
            sensing_radius = self.sensing_radius
        own = self.use_scenario_sensing or self.sensing_radius is not None
        self._ds[b] = float(frame.length_to(sensing_radius)) if own else self.base_params.sensing_radius
        self._rw[b] = frame.workspace_radius

    def _sync(self, sb: ScenarioBatch, age: np.ndarray | None) -> None:
        """Rebuild the copies whose scenario changed; clear memory there and where age == 0."""
        if sb is not self._batch or self._sid.shape[0] != sb.n_envs or self._radii.shape[1] != sb.n_aircraft:
            self._bind(sb)
        changed = np.flatnonzero(sb.scenario_id != self._sid)
        if changed.size:
            for b in changed:  # only copies that just got a new scenario (reset / autoreset)
                self._setup_copy(int(b), sb.scenarios[b], float(sb.sensing_radius[b]), sb)
            self.frames.finish()
            self._sid = sb.scenario_id.copy()
            self._prev_phi[changed] = np.nan
            self._nh = None
        if age is None:
            return
        spawned = age == 0
        if spawned.any():
            self._prev_phi[spawned] = np.nan

    @property
    def frame(self) -> NFFrame | None:
        """The :class:`NFFrame` of copy 0."""
        return None if self.frames is None else self.frames.frames[0]

    @property
    def params(self) -> NFParams:
        """The :class:`NFParams` of copy 0 (its frame's workspace radius and its d_s), once bound."""
        if self._batch is None:
            return self.base_params
        return replace(self.base_params, workspace_radius=float(self._rw[0, 0]), sensing_radius=float(self._ds[0, 0]))

    def reset(self, env: "EnvView | None" = None) -> None:
        """Forget the memory and the counters (call it after ``env.reset`` for per-episode
        :attr:`stats`); with an env, bind its batch of one (``env.scenarios``) now."""
        self._batch = None
        self.stats = NFStats()
        if env is not None:
            self._sync(env.scenarios, None)

    # -- core ----------------------------------------------------------------------------
    def controls(self, traffic: Traffic, scenarios: ScenarioBatch, record: bool = True,
                 sensing_radius: np.ndarray | None = None) -> np.ndarray:
        """(B, N, 3) [u, w, omega] for every slot, in the scenarios' units, clipped to the aircraft limits.

        Inactive slots are nobody's neighbour and get zeros. Neighbour velocities are the
        broadcast ones, ``traffic.seen_vel`` (the controls applied over the last step).

        Args:
            traffic: the :class:`Traffic` of B copies (one env: a batch of one, ``env.traffic``).
            scenarios: their :class:`ScenarioBatch` (``env.scenarios``).
            record: update :attr:`stats` and :attr:`last`.
            sensing_radius: optional (B, N) d_s per aircraft for this call, in the scenarios'
                length units, > the protected-zone diameter r_i + r_j (overrides the policy's
                and the scenario's; e.g. a learned schedule of d_s, :mod:`training.schedule`).
                Each aircraft's Phi_i counts the neighbours within its own d_s.
        """
        return self._controls(traffic, scenarios, record, sensing_radius)

    def _controls(self, tr: Traffic, sb: ScenarioBatch, record: bool,
                  sensing_radius: np.ndarray | None = None) -> np.ndarray:
        self._sync(sb, tr.age)
        fr = self.frames
        act = np.asarray(tr.active, dtype=bool)
        pos = fr.pos_to(tr.pos)
        goals = fr.pos_to(tr.goal)
        # neighbours as broadcast (nfair_env.surveillance): the picture when there is one
        pic = tr.picture
        vel = fr.vel_to(tr.vel if pic is None else pic.vel)
        nbr_pos = None if pic is None else fr.pos_to(pic.pos)
        ds = self._ds
        if sensing_radius is not None:
            ds = np.asarray(sensing_radius, dtype=np.float64)
            if ds.shape != act.shape or not np.all(np.isfinite(ds)):
                raise ValueError(f"sensing_radius must be a finite array of shape {act.shape}, got "
                                 f"{getattr(ds, 'shape', None)}")
            ds = ds / fr.L[:, None]
        # the cached dense neighbourhood is built for self._ds: not for a per-call d_s
        cached = sensing_radius is None and self._nh is not None and np.array_equal(act, self._nh_act)
        nh = self._nh if cached else None
        used: list = []
        res = nf_controls(
            pos, tr.heading, vel, goals, tr.goal_heading, self._radii, self._ud, self._climb, self._descent,
            self.base_params, self.options, u_max=self._umax, omega_max=self._wmax, c=self._c, can_reverse=self._rev,
            active=act, sensing_radius=ds, workspace_radius=self._rw, neighbourhood=nh, neighbourhood_out=used,
            u_min=self._umin, neighbour_pos=nbr_pos,
        )
        if nh is None and sensing_radius is None and used[0].layout == "dense":
            self._nh, self._nh_act = used[0], act.copy()
        u = fr.speed_from(res.u)
        w = fr.vspeed_from(res.w)
        om = fr.rate_from(res.omega)
        lim = sb.limits
        uc, wc, oc = clip_controls(u, w, om, lim)
        out = np.empty(tr.pos.shape)
        out[..., 0], out[..., 1], out[..., 2] = uc, wc, oc
        out[~act] = 0.0
        if record:
            self._record(res, act, pos, goals, u, w, om, uc, wc, oc, lim)
        return out

    def _record(self, res: NFControls, act, pos, goals, u, w, om, uc, wc, oc, lim) -> None:
        st = self.stats
        n_act = int(np.count_nonzero(act))
        every = n_act == act.size

        def count(mask: np.ndarray) -> int:
            return int(np.count_nonzero(mask if every else mask & act))

        st.steps += 1
        st.agent_steps += n_act
        st.case2 += count(res.case2)
        st.u_capped += count(res.u_capped)
        st.omega_capped += count(res.omega_capped | (np.abs(oc) < np.abs(om) * (1 - 1e-12)))
        st.reversing += count(res.reversing)
        st.reverse_clipped += count((res.u < 0.0) & (lim.u_min > 0))
        st.turn_to_descend += count(res.turning)
        tol = 1e-12 * np.maximum(np.abs(lim.u_max), 1.0)
        changed = (np.abs(uc - u) > tol) | (np.abs(wc - w) > tol) | (np.abs(oc - om) > 1e-12)
        st.limit_clipped += count(changed)
        st.collided += count(res.collided)
        if res.reversing.any():
            rev = res.reversing & act
            st.per_aircraft_reversing += rev
        prev = self._prev_phi
        rise = res.phi - prev
        c = self._c if self.options.c is None else self.options.c
        e = pos - goals
        en_route = np.sqrt(np.add.reduce(e * e, -1)) > 2.0 * c
        rose = np.isfinite(rise) & (rise > self.phi_rise_tol) & en_route & act
        if rose.any():
            st.phi_rise += int(np.count_nonzero(rose))
            st.per_aircraft_phi_rise += rose
            st.phi_rise_max = max(st.phi_rise_max, float(rise[rose].max()))
        np.copyto(self._prev_phi, res.phi, where=act)
        self.last = res

    def act(self, env: "EnvView") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents of one env (:func:`baselines.adapter.act`)."""
        return adapter.act(self, env)


#: The ATC preset's NF sensing radius, m (20 NM), chosen on the validation seeds atc5-val
#: (``benchmarks/nf_sensitivity.py``: d_s in {20, 30, 40} NM x epsilon in {5e-4, 1e-3, 2e-3},
#: the aircraft law; 20 NM gave the best path efficiency at arrival 1.0 and 0 LoS).
ATC_PRESET_SENSING_RADIUS = 20 * 1852.0


def nf_aircraft_atc() -> NFPolicy:
    """``--policy nf-aircraft-atc``: the "aircraft" law with the NF's own sensing radius set
    to 20 NM (:data:`ATC_PRESET_SENSING_RADIUS`; the env's observations keep theirs), the
    other options at their defaults. For ATC-unit (SI) scenarios; chosen on atc5-val."""
    pol = NFPolicy(NFOptions(law="aircraft"), sensing_radius=ATC_PRESET_SENSING_RADIUS)
    pol.name = "nf_aircraft_atc"
    return pol


__all__ = ["NFPolicy", "NFStats", "nf_aircraft_atc", "ATC_PRESET_SENSING_RADIUS"]
