"""The MVP policy: BlueSky's ASAS loop (detection, resolution, ``resumenav``) with its memory.

:class:`MVPPolicy` keeps, per (B, N) batch, BlueSky's ``resopairs`` and the ASAS commands, and
flies them through the env's action map; the resolution math is :mod:`baselines.mvp.resolve`
(pure functions). See :mod:`baselines.mvp` for the formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from nfair_env.conflicts import detect_batch
from nfair_env.dynamics import clip_controls, wrap_angle
from nfair_env.sim.kernels import BOUNDARY_TOL, on_vertical_boundary, pair_zone
from nfair_env.sim.state import ScenarioBatch, Traffic
from nfair_env.units import SEP_H_ENROUTE_M

from .. import adapter
from ..direct import direct_guidance
from .resolve import (
    HEAD_ON_DCPA_M,
    METHODS,
    asas_altitude,
    mvp_pairs_by_lookahead,
    ownship_dv,
    per_aircraft_dv,
    split_level_pairs,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..base import EnvView

__all__ = ["MVPOptions", "MVPPolicy", "MVPStats", "BOUNCE_ANGLE"]

#: BlueSky's "bouncing conflict" test in ``resumenav``: tracks within this angle (rad).
BOUNCE_ANGLE = math.radians(30.0)
#: BlueSky's ``swvsact``: hold altitude when the pair is predicted inside ``1.2 H`` vertically.
_VSACT_FACTOR = 1.2


# ----------------------------------------------------------------------------------------
# The policy
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MVPOptions:
    """Options of :class:`MVPPolicy` (validated; ``ValueError`` names the field).

    Attributes:
        method: "horizontal" (BlueSky's default: track and speed from MVP, vertical speed
            kept) or "3d" (vertical speed from MVP too).
        margin_h, margin_v: resolution factors on the zone radius / half-height, in
            [1, 3] (BlueSky ships 1.05).
        lookahead: detection lookahead (time units), > 0; None: the scenario's.
        sensing_range: 3D distance (length units) within which an aircraft receives another's
            broadcast state, > 0 (``math.inf``: everyone, BlueSky's global ADS-B); None: the
            scenario's sensing radius (the env's ``sensing_radius`` in :meth:`MVPPolicy.act`).
        approach: navigation outside resolutions, :func:`~baselines.direct.direct_guidance`'s
            ``approach``: "line" (default; intercept the final-approach line near the goal, so
            an aircraft released off track near its goal still arrives aligned) or "direct"
            (exactly :class:`~baselines.direct.DirectPolicy`'s law).
        bluesky_compat: False (default): the policy layer's three fixes (docs/mvp.md):
            a level pair sitting on the vertical boundary (``|dz| >= H (1 - boundary_tol)``,
            e.g. FL300 / FL310 in metres, an ulp inside 1000 ft) is no conflict (BlueSky
            issue #345); an aircraft without a current conflict pair gets no vertical target
            from a ``1e9`` s solve time, and the solve time of a pair in LoS is ``|tLOS|``
            (#660); a level pair (``v_rel,z == 0``) splits vertically, the upper aircraft
            climbing and the lower descending (equal altitudes: the higher slot index climbs)
            (#661). True: BlueSky 1.1.1's behaviour in all three (``mvp-bluesky``,
            ``mvp-3d-bluesky`` in the registry). The last two only matter for ``"3d"``.
        boundary_tol: relative tolerance of the vertical-boundary test above, in [0, 1e-3]
            (0: the exact ``|dz| < H`` of :func:`~nfair_env.conflicts.detect`).
    """

    method: str = "horizontal"
    margin_h: float = 1.05
    margin_v: float = 1.05
    lookahead: float | None = None
    sensing_range: float | None = None
    approach: str = "line"
    bluesky_compat: bool = False
    boundary_tol: float = BOUNDARY_TOL

    def __post_init__(self) -> None:
        if self.approach not in ("direct", "line"):
            raise ValueError(f"approach must be 'direct' or 'line', got {self.approach!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("margin_h", "margin_v"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 1.0 <= v <= 3.0):
                raise ValueError(f"{name} must be a number in [1, 3], got {v!r}")
        if self.lookahead is not None and not (isinstance(self.lookahead, (int, float))
                                               and math.isfinite(self.lookahead) and self.lookahead > 0):
            raise ValueError(f"lookahead must be None or a finite number > 0, got {self.lookahead!r}")
        if self.sensing_range is not None and not (isinstance(self.sensing_range, (int, float))
                                                   and self.sensing_range > 0 and not math.isnan(self.sensing_range)):
            raise ValueError(f"sensing_range must be None or a number > 0 (inf allowed), got {self.sensing_range!r}")
        if not isinstance(self.bluesky_compat, bool):
            raise ValueError(f"bluesky_compat must be a bool, got {self.bluesky_compat!r}")
        if not (isinstance(self.boundary_tol, (int, float)) and not isinstance(self.boundary_tol, bool)
                and 0.0 <= self.boundary_tol <= 1e-3):
            raise ValueError(f"boundary_tol must be a number in [0, 1e-3], got {self.boundary_tol!r}")


@dataclass
class MVPStats:
    """Per-episode diagnostics of :class:`MVPPolicy` (summed over the copies it flies).

    Attributes:
        steps: calls of ``controls``. conflict_pair_steps: sum over calls of the sensed
        conflict pairs. resolution_aircraft_steps: sum over calls of the aircraft under
        resolution. active_aircraft_steps: sum over calls of the flying aircraft.
    """

    steps: int = 0
    conflict_pair_steps: int = 0
    resolution_aircraft_steps: int = 0
    active_aircraft_steps: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(steps=self.steps, conflict_pair_steps=self.conflict_pair_steps,
                    resolution_aircraft_steps=self.resolution_aircraft_steps,
                    active_aircraft_steps=self.active_aircraft_steps)

    def rates(self) -> dict[str, float]:
        """Fraction of flying aircraft-steps spent under resolution."""
        a = self.active_aircraft_steps
        return {"resolution": self.resolution_aircraft_steps / a if a else 0.0}


_EMPTY_KEYS = np.zeros(0, dtype=np.int64)


@dataclass
class _Memory:
    """Per-(B, N) memory of the policy (BlueSky's ``resopairs`` and its ASAS commands)."""

    shape: tuple[int, int]
    pairs: np.ndarray = field(default_factory=lambda: _EMPTY_KEYS)  # sorted keys gi * BN + gj, gi < gj
    trk: np.ndarray = None  # (B*N,) commanded track, rad (math convention: atan2(vy, vx))
    gs: np.ndarray = None  # (B*N,) commanded horizontal speed
    vs: np.ndarray = None  # (B*N,) commanded vertical speed
    alt: np.ndarray = None  # (B*N,) target altitude
    scenario_id: np.ndarray = None  # (B,)
    ordered: bool = False  # pairs keyed (ownship, intruder) by the last call (else unordered, gi < gj)

    def __post_init__(self) -> None:
        bn = self.shape[0] * self.shape[1]
        self.trk, self.gs, self.vs, self.alt = (np.zeros(bn) for _ in range(4))


class MVPPolicy:
    """BlueSky-equivalent MVP: direct to the goal, MVP while in conflict (batched).

    Every call (one BlueSky ASAS update per env step):

    1. **Detection**, decentralised: each copy's flying aircraft, pairs only within a copy
       and only between aircraft within ``sensing_range`` (3D) of each other, all copies in
       one :func:`~nfair_env.conflicts.detect_batch` call (every pair within a copy for few
       slots, a k-d tree over all copies otherwise), so copy b gets bit for bit the controls
       it gets alone.
    2. **Resolution** (BlueSky ``MVP.resolve``, only in copies with a conflict pair): every
       aircraft of the copy gets the command ``v + dv`` (horizontal: track and speed, vertical
       speed kept; 3D: all three, with the target altitude ``z + v_z' t_V``); aircraft whose dv
       is 0 thereby hold their current velocity. In copies without a conflict the last
       commands are kept, as BlueSky does. In horizontal LoS with a predicted vertical
       intrusion next step (``|dz'| < 1.2 H``), the target altitude is the current one
       (BlueSky's ``swvsact``; here if any of the aircraft's pairs says so).
    3. **Resume navigation** (BlueSky ``resumenav``): the current conflict pairs join the
       memory of pairs under resolution (``resopairs``); a remembered pair stays while both
       aircraft fly, are within sensing range and the pair is not past CPA
       (``d_h . v_rel,h <= 0``), or in horizontal LoS (``d_h < R``), or "bouncing" (tracks
       within 30 deg and ``d_h < R * margin_h``); otherwise it is dropped. An aircraft is under
       resolution while it has a remembered pair.
    4. **Controls**: aircraft under resolution fly the command through the action map: turn
       toward the commanded track dead-beat within the turn-rate limit, the commanded speed,
       and the vertical speed ``sign(alt - z) min(|vs|, |alt - z| / T)`` (BlueSky's altitude
       capture), all clipped to the aircraft's limits (:func:`~nfair_env.dynamics.clip_controls`);
       the others fly :func:`~baselines.direct.direct_guidance`.

    **Surveillance.** Intruders are seen as broadcast: with a picture
    (``traffic.picture``, :mod:`nfair_env.surveillance`) every pair is
    judged from each ownship's side (its true state against the intruder's report: ordered
    pairs, each ownship applying its own share of the resolution, as BlueSky's per-ownship
    loop does); without one (perfect surveillance) both sides see the same geometry and
    each pair is computed once.

    Memory is per slot and cleared where ``traffic.age == 0`` or a copy's ``scenario_id``
    changed. Units: the scenario's; BlueSky's absolute constants (the 10 m head-on threshold,
    the 1e-6 detection floors) apply in SI and are scaled by ``sep_h / 9260 m`` otherwise.

    Args:
        options: :class:`MVPOptions` (default: BlueSky's horizontal MVP, margins 1.05, the
            scenario's lookahead and sensing radius).
        name: the policy's name (default "mvp", or "mvp-3d" for ``method="3d"``).
    """

    batched = True  #: controls(traffic, scenarios) takes the whole batch (training.residual, evaluate)

    def __init__(self, options: MVPOptions | None = None, name: str | None = None) -> None:
        self.options = options if options is not None else MVPOptions()
        if not isinstance(self.options, MVPOptions):
            raise ValueError(f"options must be an MVPOptions, got {type(self.options).__name__}")
        self.name = name or ("mvp" if self.options.method == "horizontal" else "mvp-3d")
        self.stats = MVPStats()
        self._mem: _Memory | None = None
        #: (B, N, 3) the resolution velocity change ``dv`` of the last ``controls`` call
        #: (after ``dv_scale``; 0 for aircraft without a conflict pair), None before one.
        self.last_dv: np.ndarray | None = None

    # ------------------------------------------------------------------ batched core
    def reset_memory(self) -> None:
        """Forget every remembered pair and command (all copies) and zero the stats."""
        self._mem = None
        self.stats = MVPStats()

    def controls(self, traffic: Traffic, scenarios: ScenarioBatch, dv_scale: np.ndarray | None = None,
                 lookahead: np.ndarray | None = None, three_d: np.ndarray | None = None) -> np.ndarray:
        """(B, N, 3) physical controls [u, w, omega] (zeros where inactive), held for
        ``scenarios.hold_time`` (dt x the simulator's substeps).

        Args:
            traffic: the :class:`~nfair_env.sim.state.Traffic` of B copies (one env: a batch
                of one, ``env.traffic``).
            scenarios: their :class:`~nfair_env.sim.state.ScenarioBatch` (``env.scenarios``).
            dv_scale: optional (B, N) finite factors >= 0 on each aircraft's resolution
                velocity change ``dv`` (its share of the resolution: BlueSky gives each
                aircraft of a pair the whole horizontal dv, so 0.5 on both resolves a pair
                once rather than twice; a learned schedule picks it, :mod:`training.schedule`).
                None: 1 (BlueSky's MVP).
            lookahead: optional (B, N) finite lookaheads > 0 (time units), one per aircraft
                (Ribeiro et al. 2022's tuned look-ahead; a learned schedule picks it). An
                aircraft resolves a conflict pair only if the pair's time to loss of separation
                is within its own lookahead (BlueSky's per-ownship ``dtlookahead``), with its own
                lookahead in MVP's vertical rule and the 3D altitude target. Where the flying
                aircraft of every copy share one value, this is the plain resolver with that
                lookahead (bit for bit); otherwise the pairs are taken per ownship (ordered, as
                under surveillance), each aircraft applying its own share. Detection runs at
                the copy's largest lookahead and is filtered per ownship, which is exact in SI
                (absolute detection floors). None: ``options.lookahead`` or the scenario's.
            three_d: optional (B, N) bools: True where the aircraft flies MVP's 3D command
                (``"3d"``: vertical speed and altitude target from MVP too), False where the
                horizontal one (track and speed only). None: ``options.method`` for all.

        Returns:
            (B, N, 3) float64 in the scenario's units, within the aircraft limits.
        """
        opt = self.options
        b, n = traffic.pos.shape[:2]
        bn = b * n
        T = float(scenarios.hold_time)
        mem = self._memory(traffic, scenarios)
        pos = traffic.pos.reshape(bn, 3)
        vel = traffic.vel.reshape(bn, 3)
        active = np.asarray(traffic.active, dtype=bool).reshape(bn)
        heading = traffic.heading.reshape(bn)
        sep_h = scenarios.sep_h.reshape(bn)
        sep_v = scenarios.sep_v.reshape(bn)
        look_b = (np.full(b, float(opt.lookahead)) if opt.lookahead is not None
                  else np.asarray(scenarios.lookahead, float))
        sens_b = (np.full(b, float(opt.sensing_range)) if opt.sensing_range is not None
                  else np.asarray(scenarios.sensing_radius, float))
        si = scenarios.units == "si"
        unit = 1.0 if si else float(np.max(scenarios.sep_h)) / SEP_H_ENROUTE_M
        copy_of = np.arange(bn) // n
        look_own = None  # (B*N,) per-aircraft lookaheads where they differ within a copy
        if lookahead is not None:
            look_b, look_own = _per_aircraft_lookahead(lookahead, active, look_b, b, n)
        td = _three_d_mask(three_d, opt.method, b, n)

        # the intruders as broadcast (nfair_env.surveillance): with a picture, every pair is seen
        # from each ownship (its true state, the intruder's report): ordered pairs
        pic = traffic.picture
        picture = pic is not None
        if pic is not None:
            npos = pic.pos.reshape(bn, 3)
            nvel = pic.vel.reshape(bn, 3)
        else:
            npos, nvel = pos, vel
        # ordered pairs (each seen from its ownship): under a picture, or per-aircraft lookaheads
        ordered = picture or look_own is not None
        # 1. detection on the flying aircraft, pairs within each copy (ordered: seen from each ownship)
        gi, gj, tcpa, tlos = self._detect(pos, vel, scenarios, active, npos if picture else None,
                                          nvel if picture else None, look_b if look_own is None else look_own,
                                          sens_b, copy_of, si, b, n)
        look_ac = look_b[copy_of] if look_own is None else look_own  # (B*N,) each ownship's lookahead
        compat = opt.bluesky_compat
        if not compat and gi.shape[0]:  # level pairs on the vertical boundary are separated (#345)
            sv_p = pair_zone(sep_v[gi], sep_v[gj])
            off = on_vertical_boundary(npos[gj, 2] - pos[gi, 2], nvel[gj, 2] - vel[gi, 2], sv_p,
                                       look_ac[gi], opt.boundary_tol)
            if off.any():
                k = np.flatnonzero(~off)
                gi, gj, tcpa, tlos = gi[k], gj[k], tcpa[k], tlos[k]
        # 2. MVP on the sensed conflict pairs
        rpz = pair_zone(sep_h[gi], sep_h[gj]) * opt.margin_h
        hpz = pair_zone(sep_v[gi], sep_v[gj]) * opt.margin_v
        d = npos[gj] - pos[gi]
        vrel = nvel[gj] - vel[gi]
        look_p = look_ac[gi]
        if gi.shape[0]:
            pdv, ptv = mvp_pairs_by_lookahead(d, vrel, tcpa, tlos, rpz, hpz, look_p, HEAD_ON_DCPA_M * unit)
        else:
            pdv, ptv = np.zeros((0, 3)), np.zeros(0)
        level = vrel[:, 2] == 0.0
        if not compat and level.any():  # a level pair splits vertically (#661)
            pdv[level, 2] = split_level_pairs(pdv[level, 2], d[level, 2], gi[level], gj[level])
            level = np.zeros_like(level)
        if ordered:
            dv, tv = ownship_dv(bn, gi, pdv, ptv)
        else:
            dv, tv = per_aircraft_dv(bn, gi, gj, pdv, ptv, level)
        if dv_scale is not None:
            f = np.asarray(dv_scale, dtype=np.float64)
            if f.shape != (b, n) or not np.all(np.isfinite(f)) or np.any(f < 0):
                raise ValueError(f"dv_scale must be finite factors >= 0 of shape ({b}, {n}), got "
                                 f"{getattr(f, 'shape', None)}")
            dv = dv * f.reshape(bn, 1)
        self.last_dv = dv.reshape(b, n, 3)  # the resolution velocity change of this call (replay overlay)
        # the autopilot: direct guidance (also BlueSky's ap.vs in the 3D altitude rule)
        r_al = np.maximum(scenarios.target_radius, 2.0 * scenarios.arrival_radius)[:, None]
        lim = scenarios.limits
        u, w, om = direct_guidance(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, r_al, lim, T,
                                   approach=self.options.approach)
        u, w, om = u.reshape(bn), w.reshape(bn), om.reshape(bn)
        conf_copy = np.zeros(b, dtype=bool)
        conf_copy[copy_of[gi]] = True
        upd = conf_copy[copy_of] & active
        if upd.any():
            self._update_commands(mem, upd, pos, vel, dv, tv, look_ac, traffic.goal.reshape(bn, 3),
                                  gi, gi if ordered else gj, d, vrel, rpz, hpz, T, w, td)
        # 3. resume navigation
        if ordered and not mem.ordered and mem.pairs.shape[0]:  # unordered pairs: both aircraft resolved them
            mem.pairs = np.union1d(mem.pairs, (mem.pairs % bn) * bn + mem.pairs // bn)
        mem.ordered = ordered
        if picture:
            reso = self._resume(mem, gi, gj, pos, vel, heading, active, sep_h, sens_b[copy_of], bn, npos, nvel)
        else:
            reso = self._resume(mem, gi, gj, pos, vel, heading, active, sep_h, sens_b[copy_of], bn, ordered=ordered)
        # 4. controls
        if reso.any():
            k = np.flatnonzero(reso)
            u[k] = mem.gs[k]
            om[k] = wrap_angle(mem.trk[k] - heading[k]) / T
            gap = mem.alt[k] - pos[k, 2]
            w[k] = np.sign(gap) * np.minimum(np.abs(mem.vs[k]), np.abs(gap) / T)
            uc, wc, oc = clip_controls(u.reshape(b, n), w.reshape(b, n), om.reshape(b, n), lim)
            u, w, om = uc.reshape(bn), wc.reshape(bn), oc.reshape(bn)
        out = np.stack([u, w, om], axis=-1)
        out[~active] = 0.0
        st = self.stats
        st.steps += 1
        st.conflict_pair_steps += int(gi.shape[0])
        st.resolution_aircraft_steps += int(np.count_nonzero(reso))
        st.active_aircraft_steps += int(np.count_nonzero(active))
        return out.reshape(b, n, 3)

    def _memory(self, traffic: Traffic, scenarios: ScenarioBatch) -> _Memory:
        """The memory for this batch shape, cleared for respawned slots and new scenarios."""
        b, n = traffic.pos.shape[:2]
        mem = self._mem
        if mem is None or mem.shape != (b, n):
            mem = self._mem = _Memory((b, n))
            mem.scenario_id = np.array(scenarios.scenario_id, copy=True)
            return mem
        fresh = np.asarray(traffic.age).reshape(b * n) == 0
        new_sc = np.asarray(scenarios.scenario_id) != mem.scenario_id
        if new_sc.any():
            fresh |= np.repeat(new_sc, n)
            mem.scenario_id = np.array(scenarios.scenario_id, copy=True)
        if fresh.any():
            bn = b * n
            if mem.pairs.shape[0]:
                keep = ~(fresh[mem.pairs // bn] | fresh[mem.pairs % bn])
                mem.pairs = mem.pairs[keep]
            for a in (mem.trk, mem.gs, mem.vs, mem.alt):  # a new flight has no ASAS command yet
                a[fresh] = 0.0
        return mem

    @staticmethod
    def _detect(pos, vel, scenarios, active, npos, nvel, look, sens_b, copy_of, si, b, n):
        """Sensed conflict pairs (flat slot indices gi, gj of one copy) with tcpa and tLOS.

        One :func:`~nfair_env.conflicts.detect_batch` call on the flying aircraft: unordered
        pairs (gi < gj) on the true states, or ordered (ownship gi, intruder gj) with a broadcast
        picture (``npos``, ``nvel`` (B*N, 3): the ownship's true state against the intruder's
        report) or per-aircraft lookaheads (``look`` (B*N,); else (B,)). Kept where the intruder
        (as seen) is within the ownship copy's sensing range (3D).
        """
        floor = 1e-6 if si else None  # BlueSky's absolute floors in SI, else detect's relative ones
        seen = npos is not None
        det = detect_batch(pos.reshape(b, n, 3), vel.reshape(b, n, 3), scenarios.sep_h, scenarios.sep_v,
                           look if look.shape[0] == b else look.reshape(b, n), active=active.reshape(b, n),
                           intruder_pos=npos.reshape(b, n, 3) if seen else None,
                           intruder_vel=nvel.reshape(b, n, 3) if seen else None, dv2_floor=floor, dvs_floor=floor)
        gi, gj = det.conflict_pairs[:, 0], det.conflict_pairs[:, 1]
        dd = (npos if seen else pos)[gj] - pos[gi]
        keep = np.flatnonzero(np.sqrt(np.einsum("ij,ij->i", dd, dd)) <= sens_b[copy_of[gi]])
        return gi[keep], gj[keep], det.tcpa[keep], det.t_in[keep]

    def _update_commands(self, mem, upd, pos, vel, dv, tv, look, goal, gi, gj, d, vrel, rpz, hpz, T, ap_vs, td):
        """BlueSky ``MVP.resolve``'s commands for the aircraft of copies with a conflict.

        ``ap_vs``: (B*N,) the autopilot's (direct guidance's) vertical speed; ``look``: (B*N,)
        each aircraft's lookahead; ``td``: (B*N,) bool, True where the aircraft flies the 3D
        command.
        """
        k = np.flatnonzero(upd)
        new = vel[k] + dv[k]
        mem.trk[k] = np.arctan2(new[:, 1], new[:, 0])
        mem.gs[k] = np.hypot(new[:, 0], new[:, 1])
        z = pos[k, 2]
        tk = td[k]
        alt = goal[k, 2].copy()  # horizontal: vertical speed kept, the autopilot's selected altitude
        mem.vs[k] = np.where(tk, new[:, 2], vel[k, 2])
        if tk.any():
            vs = new[:, 2]
            alt3 = asas_altitude(z, vs, tv[k], dv[k, 2], goal[k, 2], ap_vs[k], look[k], self.options.bluesky_compat)
            alt = np.where(tk, alt3, alt)
        # swvsact: in the (margin) zone horizontally and predicted inside 1.2 H next step
        if gi.shape[0]:
            hor = np.hypot(d[:, 0], d[:, 1]) < rpz
            ver = np.abs(d[:, 2] + vrel[:, 2] * T) < hpz / self.options.margin_v * max(self.options.margin_v,
                                                                                       _VSACT_FACTOR)
            hold = np.zeros(upd.shape[0], dtype=bool)
            both = hor & ver
            hold[gi[both]] = True
            hold[gj[both]] = True
            alt = np.where(hold[k], z, alt)
        mem.alt[k] = alt

    def _resume(self, mem, gi, gj, pos, vel, heading, active, sep_h, sens, bn, npos=None, nvel=None,
                ordered: bool | None = None) -> np.ndarray:
        """BlueSky ``resumenav``: update the remembered pairs; (B*N,) bool under resolution.

        With a broadcast picture (``npos``, ``nvel`` (B*N, 3)) the pairs are ordered
        (ownship a, intruder c), judged from a's view (c's report, c's reported track), and
        only the ownship is under resolution through them. ``ordered=True`` without a picture:
        the same on the true states (per-aircraft lookaheads).
        """
        ordered = npos is not None if ordered is None else ordered
        keys = gi * bn + gj
        pairs = np.union1d(mem.pairs, keys) if keys.shape[0] else mem.pairs
        reso = np.zeros(bn, dtype=bool)
        if pairs.shape[0] == 0:
            mem.pairs = _EMPTY_KEYS
            return reso
        a, c = pairs // bn, pairs % bn
        seen = npos is not None
        cpos, cvel = (npos, nvel) if seen else (pos, vel)
        d = cpos[c, :2] - pos[a, :2]
        vr = cvel[c, :2] - vel[a, :2]
        past = np.einsum("ij,ij->i", d, vr) > 0.0
        hdist = np.hypot(d[:, 0], d[:, 1])
        rpz = pair_zone(sep_h[a], sep_h[c])
        hor_los = hdist < rpz
        head_c = np.arctan2(cvel[c, 1], cvel[c, 0]) if seen else heading[c]
        bouncing = (np.abs(wrap_angle(heading[a] - head_c)) < BOUNCE_ANGLE) & (hdist < rpz * self.options.margin_h)
        d3 = cpos[c] - pos[a]
        sensed = np.sqrt(np.einsum("ij,ij->i", d3, d3)) <= sens[a]
        keep = active[a] & active[c] & sensed & (~past | hor_los | bouncing)
        mem.pairs = pairs[keep]
        reso[a[keep]] = True
        if not ordered:
            reso[c[keep]] = True
        return reso

    # ------------------------------------------------------------------ single env
    def reset(self, env: "EnvView | None" = None) -> None:
        """Forget all memory and zero the stats (:meth:`reset_memory`; call it after ``env.reset``)."""
        self.reset_memory()

    def act(self, env: "EnvView") -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents of one env (:func:`baselines.adapter.act`)."""
        return adapter.act(self, env)


def _per_aircraft_lookahead(lookahead: np.ndarray, active: np.ndarray, look_b: np.ndarray, b: int,
                            n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate (B, N) per-aircraft lookaheads; (per-copy detection lookahead (B,), per-aircraft
    (B*N,) or None where every copy's flying aircraft share one value).

    Copies without a flying aircraft keep ``look_b``; otherwise a copy detects at its flying
    aircraft's largest lookahead.
    """
    la = np.asarray(lookahead, dtype=np.float64)
    if la.shape != (b, n) or not np.all(np.isfinite(la)) or np.any(la <= 0):
        raise ValueError(f"lookahead must be finite times > 0 of shape ({b}, {n}), got {getattr(la, 'shape', None)}")
    act = active.reshape(b, n)
    hi = np.max(np.where(act, la, -np.inf), axis=1)
    lo = np.min(np.where(act, la, np.inf), axis=1)
    any_ = act.any(axis=1)
    out_b = np.where(any_, hi, look_b)
    if np.all(~any_ | (hi == lo)):
        return out_b, None
    return out_b, la.reshape(b * n)


def _three_d_mask(three_d: np.ndarray | None, method: str, b: int, n: int) -> np.ndarray:
    """(B*N,) bool: True where an aircraft flies MVP's 3D command (``three_d``, or ``method`` for all)."""
    if three_d is None:
        return np.full(b * n, method == "3d")
    m = np.asarray(three_d)
    if m.shape != (b, n) or m.dtype != bool:
        raise ValueError(f"three_d must be a bool array of shape ({b}, {n}), got "
                         f"{getattr(m, 'dtype', None)} {getattr(m, 'shape', None)}")
    return m.reshape(b * n)
