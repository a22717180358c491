"""The seed paper's decentralised control law (3)–(8) on the dipolar NF, and the NF policy.

Three layers:

* :func:`nf_controls` — the vectorised control law in the normalised frame (NF_SPEC §4–§5):
  u from (5a) with the u_max guard (case 2 only), the switches sigma_Phi (3, division-free),
  sigma_n (4) and sigma_alpha, w from (5b), the heading law (7) on the blended reference
  heading of (8) with phi_nh-dot from a central directional difference (§4.9), dPhi_i/dt from
  the neighbours' broadcast (previous-step) velocities (§3.4, option (a)).
* :class:`NFFrame` — maps a scenario's coordinates into the normalised, kappa-scaled frame
  in which Phi and all default parameters are meant (NF_SPEC §6.2) and back.
* :class:`NFPolicy` — the :class:`baselines.base.Policy` that runs the law for every active
  aircraft, clips to the aircraft limits and returns env actions; it keeps per-episode
  diagnostics in :attr:`NFPolicy.stats`.

Two laws (``NFOptions.law``):

* ``"faithful"`` (default): the paper's law as written. u = -sgn(P) |u|, so the aircraft
  reverses (u < 0) whenever the heading is more than 90 deg off the descent direction, and it
  backs onto its goal when it is past the target plane (p > 0). With "aircraft" kinematics
  (u_min > 0) :class:`NFPolicy` clips such reversing commands to u_min (counted in
  ``stats.reverse_clipped``): the law's Phi-decrease argument is then void; use "forward".
* ``"forward"`` (NF_SPEC §9.1, not in the paper): outside the target cylinder and belt
  (||n - n_d|| > c + b) u = +|u| and the heading reference is the heading of -grad_h Phi;
  sigma_Phi is computed with the actual P u; inside, the paper's sgn(p) logic. omega_max is
  mandatory (default 0.005 rad per normalised time unit). It gives up per-aircraft
  monotonicity of Phi outside the cylinder, and it collides in exactly symmetric head-on /
  crossing encounters (it flies into the saddle). Two additions of ours: optionally an
  aircraft that can reverse runs the faithful law while any neighbour is within d_s
  (``forward_fallback="neighbours"``, §9.1's suggested safeguard; off by default), and an
  aircraft that cannot reverse (u_min > 0, ``can_reverse``) flies forward everywhere, inside
  the target cylinder too.

Where Phi_i = 1 (the law is undefined: contact of the NF spheres, e.g. a loss of separation
in the SI frame) the aircraft flies straight away from the contact (``collided_mode``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from nfair_env.dynamics import clip_controls, controls_to_actions, wrap_angle
from nfair_env.scenarios.base import AircraftLimits, Scenario
from nfair_env.state import TrafficState

from .base import actions_dict
from .navigation_function import (
    DENSE_EVAL_MAX_N,
    NFParams,
    _dense_geometry,
    _evaluate,
    _evaluate_dense,
    _Pairs,
    neighbour_pairs,
)

if TYPE_CHECKING:  # pragma: no cover
    from nfair_env.env import NfairParallelEnv

LAWS = ("faithful", "forward")
BLENDS = ("vector", "angle")
FALLBACKS = ("none", "neighbours")
COLLIDED_MODES = ("escape", "hold")

#: u_d in the normalised frame: the seed's tuning (NF_SPEC §6.1) holds at this speed.
NORMALISED_DESIRED_SPEED = 5e-4

#: Default omega cap of the forward law (rad per normalised time unit, NF_SPEC §9.1).
FORWARD_OMEGA_MAX = 0.005


def _num(obj: Any, name: str, lo: float | None = None, lo_open: bool = True, optional: bool = False) -> None:
    v = getattr(obj, name)
    if v is None and optional:
        return
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"{type(obj).__name__}.{name} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{type(obj).__name__}.{name} must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    object.__setattr__(obj, name, v)


@dataclass(frozen=True)
class NFOptions:
    """Options of the control law, all in the normalised frame (NF_SPEC §4, §6.1).

    Attributes:
        law: "faithful" (the paper's law, default) or "forward" (NF_SPEC §9.1).
        epsilon: epsilon > 0 of (3) and (5a), 1/length (U epsilon is 1/time).
        epsilon_schedule: use epsilon_i = epsilon * min(1, ||q_i - q_id|| / c) (§4.7), which
            removes the terminal chattering that a large constant epsilon causes.
        u_max: cap of |u| in case 2 of (5a) (length/time); ``None``: ``u_max_factor * u_d``
            per aircraft. The caller may lower it further per aircraft (the aircraft limit).
        u_max_factor: see ``u_max``; >= 1.
        omega_max: cap of |omega| (rad/time) or ``None`` (no cap from the law; the
            aircraft's own limit still applies in :class:`NFPolicy`). The forward law
            requires one: ``None`` becomes ``FORWARD_OMEGA_MAX`` = 0.005 there.
        k_phi: heading gain k_phi > 0 of (7), 1/time.
        eps_phi: epsilon_phi > 0 of (7), rad^2/time.
        eps_rho: blend radius epsilon_rho > 0 in ||grad_h Phi|| of the reference heading
            near rho = 0 (§4.8), 1/length.
        c: target cylinder / sphere radius c_i > 0, length; ``None``: the scenario's
            ``target_radius`` in :class:`NFPolicy`, 0.01 in :func:`nf_controls`.
        b: belt width b_i > 0 of (4), length; ``None``: b = c.
        theta0, theta_hat: the angles theta^0 < theta_hat of sigma_alpha, rad, with
            0 < theta0 < theta_hat <= pi/2. Where an aircraft's min(alpha_C, |alpha_D|) (in the
            frame) is below theta_hat, both are scaled down for it by the same factor.
        tau: half-width of the phi_nh-dot directional stencil (§4.9), time, > 0.
        blend: reference-heading regularisation near rho = 0 (§4.8): "vector" (default,
            v = sgn(p) grad_h Phi + max(0, eps_rho - rho) J_d) or "angle" (the angle blend
            phi_d + (rho / eps_rho) wrap(phi_nh - phi_d) used by the NF_SPEC prototype).
        forward_fallback: forward law only: "none" (default: NF_SPEC §9.1 as written) or
            "neighbours" (an aircraft with any neighbour within d_s, i.e. G_i < 1, runs the
            faithful law, which restores the per-aircraft Phi decrease during encounters;
            NF_SPEC §9.1's "untested safeguard"; it avoids the collisions of "none" in exactly
            symmetric head-on / crossing encounters, but on paper5 it makes aircraft 3 speed
            up for 25 steps). Aircraft that cannot reverse never fall back (see
            ``can_reverse`` of :func:`nf_controls`).
        collided_mode: controls where Phi_i = 1 (NF-sphere contact, e.g. a loss of
            separation in the SI frame, or outside the workspace ball), where the law is
            undefined: "escape" (default, [OURS]: fly at u_d straight away from the contacts)
            or "hold" (u = w = omega = 0).
    """

    law: str = "faithful"
    epsilon: float = 1e-3
    epsilon_schedule: bool = False
    u_max: float | None = None
    u_max_factor: float = 4.0
    omega_max: float | None = None
    k_phi: float = 0.02
    eps_phi: float = 1e-5
    eps_rho: float = 1e-2
    c: float | None = None
    b: float | None = None
    theta0: float = math.radians(10.0)
    theta_hat: float = math.radians(15.0)
    tau: float = 1e-2
    blend: str = "vector"
    forward_fallback: str = "none"
    collided_mode: str = "escape"

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"NFOptions.law must be one of {LAWS}, got {self.law!r}")
        if self.forward_fallback not in FALLBACKS:
            raise ValueError(f"NFOptions.forward_fallback must be one of {FALLBACKS}, got {self.forward_fallback!r}")
        if self.collided_mode not in COLLIDED_MODES:
            raise ValueError(f"NFOptions.collided_mode must be one of {COLLIDED_MODES}, got {self.collided_mode!r}")
        if self.blend not in BLENDS:
            raise ValueError(f"NFOptions.blend must be one of {BLENDS}, got {self.blend!r}")
        if not isinstance(self.epsilon_schedule, (bool, np.bool_)):
            raise ValueError(f"NFOptions.epsilon_schedule must be a bool, got {self.epsilon_schedule!r}")
        for name in ("epsilon", "k_phi", "eps_phi", "eps_rho", "tau", "theta0", "theta_hat"):
            _num(self, name, 0.0)
        for name in ("u_max", "omega_max", "c", "b"):
            _num(self, name, 0.0, optional=True)
        _num(self, "u_max_factor", 1.0, lo_open=False)
        if not self.theta0 < self.theta_hat <= math.pi / 2:
            raise ValueError(
                "NFOptions.theta0 < theta_hat <= pi/2 required, "
                f"got theta0={self.theta0!r}, theta_hat={self.theta_hat!r}"
            )
        if self.law == "forward" and self.omega_max is None:
            object.__setattr__(self, "omega_max", FORWARD_OMEGA_MAX)


@dataclass(frozen=True)
class NFControls:
    """Output of :func:`nf_controls` (normalised frame), one entry per aircraft.

    Attributes:
        u: (N,) horizontal speed, length/time (negative = reverse).
        w: (N,) vertical speed, length/time.
        omega: (N,) turn rate, rad/time.
        phi: (N,) Phi_i.
        grad: (N, 3) grad_i Phi_i.
        dphidt: (N,) dPhi_i/dt due to the neighbours (previous-step velocities).
        case2: (N,) bool, second case of (5a) (|u| raised above U).
        u_capped: (N,) bool, the u_max guard of case 2 was hit.
        omega_capped: (N,) bool, |omega| was cut to omega_max.
        reversing: (N,) bool, u < 0.
        collided: (N,) bool, Phi_i = 1 (contact or outside the workspace ball): the controls
            are those of ``options.collided_mode``.
        sigma_phi, sigma_n, sigma_alpha: (N,) the switches (3), (4) and sigma_alpha.
        U: (N,) nominal speed (6), length/time.
        P: (N,) projection of grad_h Phi on the heading.
        alpha_nh: (N,) elevation of -grad Phi, rad.
        phi_ref: (N,) blended reference heading phi_hat_nh, rad.
        phi_ref_dot: (N,) its rate from the stencil, rad/time.
        phi_dot_estimate: (N,) velocity-weighted Phi_i rate predicted by the law,
            P u + Phi_z w + dPhi/dt, 1/time.
    """

    u: np.ndarray
    w: np.ndarray
    omega: np.ndarray
    phi: np.ndarray
    grad: np.ndarray
    dphidt: np.ndarray
    case2: np.ndarray
    u_capped: np.ndarray
    omega_capped: np.ndarray
    reversing: np.ndarray
    collided: np.ndarray
    sigma_phi: np.ndarray
    sigma_n: np.ndarray
    sigma_alpha: np.ndarray
    U: np.ndarray
    P: np.ndarray
    alpha_nh: np.ndarray
    phi_ref: np.ndarray
    phi_ref_dot: np.ndarray
    phi_dot_estimate: np.ndarray

    def as_array(self) -> np.ndarray:
        """(N, 3) [u, w, omega]."""
        return np.stack([self.u, self.w, self.omega], axis=-1)


def _reference_heading(
    gx: np.ndarray,
    gy: np.ndarray,
    p: np.ndarray,
    jx: np.ndarray,
    jy: np.ndarray,
    goal_headings: np.ndarray,
    outside: np.ndarray | None,
    eps_rho: float,
    blend: str,
) -> np.ndarray:
    """phi_hat_nh (§4.8): heading of sgn(p) grad_h Phi, regularised near rho = 0.

    Args:
        gx, gy: (N,) horizontal gradient. p: (N,) signed distance along the goal heading.
        jx, jy: (N,) cos and sin of the goal headings phi_d (``goal_headings``).
        outside: (N,) bool or None; where True (forward law outside the cylinder and belt)
            the sign is -1 (heading of -grad_h Phi) whatever p is.
    """
    sg = np.copysign(1.0, p + 0.0)  # sgn(0) = +1 (also for -0.0)
    if outside is not None:
        sg[outside] = -1.0
    vx = sg * gx
    vy = sg * gy
    rho = np.hypot(gx, gy)
    if blend == "vector":
        wgt = np.maximum(eps_rho - rho, 0.0)
        vx += wgt * jx
        vy += wgt * jy
        ref = np.arctan2(vy, vx)
        zero = (vx == 0.0) & (vy == 0.0)
        if zero.any():
            ref[zero] = goal_headings[zero]
        return ref
    nh = np.arctan2(vy, vx)
    near = rho <= eps_rho
    if near.any():
        nh0 = np.where(rho > 0.0, nh, goal_headings)
        nh = np.where(near, goal_headings + (rho / eps_rho) * wrap_angle(nh0 - goal_headings), nh)
    return nh


def _forward_mask(dh2: np.ndarray, G: np.ndarray, can_reverse: np.ndarray, r_belt: float, fallback: str) -> np.ndarray:
    """Where the forward law flies forward with the heading of -grad_h Phi (NF_SPEC §9.1).

    Outside the target cylinder and belt (horizontal distance > c + b), except, with
    ``fallback == "neighbours"``, for reversing-capable aircraft with a neighbour within d_s
    (G < 1); and everywhere for aircraft that cannot reverse (u_min > 0), for which the
    paper's sgn(p) parking logic is not flyable.
    """
    fwd = dh2 > r_belt * r_belt
    if fallback == "neighbours":
        fwd &= ~(can_reverse & (G < 1.0))
    return fwd | ~can_reverse


def _escape(col, pos, heading, pr, radii, params, ud, can_reverse, a_c, a_d, wcap, u, w, omega, omega_capped):
    """Controls for aircraft with Phi = 1 (contact in the NF's spheres, or outside the
    workspace ball) [OURS, not in the paper]: move straight away from the contacts.

    Escape direction r_i = sum over contacting neighbours of the unit vector from j to i,
    plus -q_i/|q_i| when outside the workspace ball. Horizontal speed u_d along r_h (backwards
    if that is closer and the aircraft can reverse), turn toward it at (capped) rate
    -wrap(heading error) per time unit, flight-path angle toward r (clipped to the limits).
    """
    n = pos.shape[0]
    r = np.zeros((n, 3))
    if pr.pi.shape[0]:
        d = pos.take(pr.pi, 0) - pos.take(pr.pj, 0)
        dd = np.einsum("ij,ij->i", d, d)
        touch = dd <= pr.rs2
        if touch.any():
            dn = d[touch] / np.maximum(np.sqrt(dd[touch]), 1e-300)[:, None]
            np.add.at(r, pr.pi[touch], dn)
    q2 = np.einsum("ij,ij->i", pos, pos)
    rw = params.workspace_radius - radii
    out = q2 >= rw * rw
    if out.any():
        r[out] -= pos[out] / np.maximum(np.sqrt(q2[out]), 1e-300)[:, None]
    rh = np.hypot(r[:, 0], r[:, 1])
    psi = np.where(rh > 0.0, np.arctan2(r[:, 1], r[:, 0]), heading)
    back = can_reverse & (np.cos(heading - psi) < 0.0)
    ue = np.where(back, -ud, ud)
    target = np.where(back, psi + np.pi, psi)
    om = -wrap_angle(heading - target)
    alpha = np.minimum(np.maximum(np.arctan2(r[:, 2], rh), a_d), a_c)
    we = np.tan(alpha) * ud
    oc = np.zeros(n, dtype=bool)
    if wcap is not None:
        oc = np.abs(om) > wcap
        om = np.minimum(np.maximum(om, -wcap), wcap)
    return (
        np.where(col, ue, u),
        np.where(col, we, w),
        np.where(col, om, omega),
        np.where(col, oc, omega_capped),
    )


def _vec(x: Any, n: int) -> np.ndarray:
    """Scalar or (N,) -> float64 (N,) (fast path for the common cases)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,):
        return x
    if type(x) is float:
        return np.full(n, x)
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"expected a scalar or shape ({n},), got {a.shape}")
    return a


_DEFAULT_OPTIONS: NFOptions | None = None


def nf_controls(
    pos: np.ndarray,
    heading: np.ndarray,
    neighbour_vel: np.ndarray,
    goals: np.ndarray,
    goal_headings: np.ndarray,
    radii: np.ndarray,
    u_desired: np.ndarray,
    climb_limit: np.ndarray,
    descent_limit: np.ndarray,
    params: NFParams,
    options: NFOptions | None = None,
    *,
    u_max: np.ndarray | float | None = None,
    omega_max: np.ndarray | float | None = None,
    c: float | None = None,
    pairs: np.ndarray | None = None,
    can_reverse: np.ndarray | bool = True,
) -> NFControls:
    """The control law (3)–(8) for all aircraft at once, normalised frame (NF_SPEC §4).

    Decentralised: aircraft i uses only its own state and goal and the positions and
    broadcast velocities of the aircraft within d_s (``params.sensing_radius``).

    Args:
        pos: (N, 3) positions, length (frame: workspace ball of radius R_w at the origin).
        heading: (N,) headings phi_i, rad.
        neighbour_vel: (N, 3) velocities of all aircraft as broadcast at the previous step
            ([u cos(phi), u sin(phi), w]), used as i's estimate of its neighbours' velocities
            in dPhi_i/dt and in the phi_nh-dot stencil, length/time.
        goals: (N, 3) destinations q_id. goal_headings: (N,) phi_id, rad.
        radii: (N,) or scalar sphere radii, length.
        u_desired: (N,) or scalar desired speed u_d > 0, length/time.
        climb_limit, descent_limit: (N,) or scalar alpha_C > 0 and alpha_D < 0, rad.
        params: :class:`NFParams`. options: :class:`NFOptions` (default ``NFOptions()``).
        u_max: optional per-aircraft upper bound on the case-2 guard (e.g. the aircraft
            limit); the guard is min(options guard, u_max).
        omega_max: optional per-aircraft upper bound on |omega| (combined with
            ``options.omega_max`` by min).
        c: target radius used when ``options.c`` is None (default 0.01).
        pairs: optional candidate neighbour pairs (see :func:`~baselines.navigation_function.potential`).
        can_reverse: (N,) or scalar bool, the aircraft may fly u < 0 (u_min < 0). Used by
            the forward law only: aircraft that cannot reverse fly forward everywhere
            (also inside the target cylinder) and never fall back to the faithful law.
            The faithful law ignores it (its reversing commands are for the caller to clip).

    Returns:
        :class:`NFControls`. Collided aircraft (Phi = 1) get the escape controls of
        ``options.collided_mode``.
    """
    global _DEFAULT_OPTIONS
    if options is None:
        if _DEFAULT_OPTIONS is None:
            _DEFAULT_OPTIONS = NFOptions()
        options = _DEFAULT_OPTIONS
    opt = options
    pos = np.asarray(pos, dtype=np.float64)
    n = pos.shape[0]
    heading = _vec(heading, n)
    vel = np.asarray(neighbour_vel, dtype=np.float64).reshape(n, 3)
    goals = np.asarray(goals, dtype=np.float64).reshape(n, 3)
    gh = _vec(goal_headings, n)
    radii = _vec(radii, n)
    ud = _vec(u_desired, n)
    a_c = _vec(climb_limit, n)
    a_d = _vec(descent_limit, n)
    cr = None
    if opt.law == "forward":
        cr = np.broadcast_to(np.asarray(can_reverse, dtype=bool), (n,))
    cc = opt.c if opt.c is not None else (0.01 if c is None else float(c))
    bb = opt.b if opt.b is not None else cc
    jx, jy = np.cos(gh), np.sin(gh)
    dense = pairs is None and params.form == "product" and n <= DENSE_EVAL_MAX_N
    pr = None
    if dense:
        geom = _dense_geometry(radii, params)
        phi1, g1, col1, G1, _, (cgp, w3) = _evaluate_dense(pos[None], pos[None], goals, jx, jy, radii, params, geom)
        phi, g, col, G = phi1[0], g1[0], col1[0], G1[0]
        # dPhi_i/dt = sum_j cgp_i w3_ij . v_j
        dphidt = cgp[0] * np.einsum("ijk,jk->i", w3[0], vel)
        m = 0
    else:
        if pairs is None:
            pairs = neighbour_pairs(pos, params.sensing_radius)
        pr = _Pairs(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), radii, params, n)
        m = pr.pi.shape[0]
        # --- potential, dPhi/dt (§2, §3)
        phi, g, gp, col, G = _evaluate(pos, pos, goals, jx, jy, radii, params, pr)
        if m:
            vj = vel.take(pr.pj, 0)
            dphidt = np.bincount(pr.pi, np.add.reduce(gp * vj, 1), n)
        else:
            dphidt = np.zeros(n)

    # --- projections (§4.1, §4.2)
    gx, gy, gz = g.T
    rho = np.hypot(gx, gy)
    ch, sh = np.cos(heading), np.sin(heading)
    P = ch * gx + sh * gy
    absP = np.abs(P)
    alpha_nh = -np.arctan2(gz, rho)
    tt = np.tan(np.minimum(np.maximum(alpha_nh, a_d), a_c))
    tz = tt * gz  # <= 0

    # --- nominal speed and (5a) with the case-2 guard (§4.6, §4.7)
    ex, ey, ez = (pos - goals).T
    dh2 = ex * ex + ey * ey
    d3 = np.sqrt(dh2 + ez * ez)
    dh = np.sqrt(dh2)
    ramp = np.minimum(d3 / cc, 1.0)
    U = ud * ramp
    eps = opt.epsilon * ramp if opt.epsilon_schedule else opt.epsilon
    D = absP - tz
    num = U * eps + dphidt
    case2 = dphidt > U * (D - eps)
    guard = opt.u_max if opt.u_max is not None else opt.u_max_factor * ud
    if u_max is not None:
        guard = np.minimum(guard, u_max)
    guard = _vec(guard, n)
    mag = U.copy()
    if case2.any():
        u_capped = case2 & (D * guard <= num)
        free = case2 & ~u_capped
        mag[u_capped] = guard[u_capped]
        mag[free] = num[free] / D[free]
    else:
        u_capped = case2
    # sgn(P) = +1 at P = 0 (also -0.0): u = -sgn(P) |u|
    s = np.copysign(1.0, P + 0.0)
    outside = None
    if opt.law == "forward":
        outside = _forward_mask(dh2, G, cr, cc + bb, opt.forward_fallback)
        s[outside] = -1.0
    u = -s * mag

    # --- switches and (5b) (§4.3–§4.5)
    A = dphidt + P * u + mag * eps
    E = -mag * tz
    sigma_phi = np.ones(n)
    pos_a = A > 0.0
    if pos_a.any():
        sigma_phi[pos_a] = 0.0
        mid = pos_a & (A < E)
        sigma_phi[mid] = 1.0 - A[mid] / E[mid]
    sigma_n = np.minimum(np.maximum((dh - cc) / bb, 0.0), 1.0)
    lim = np.minimum(a_c, -a_d)
    if lim.min() < opt.theta_hat:
        scale = np.minimum(lim / opt.theta_hat, 1.0)
        th_hat = opt.theta_hat * scale
        th0 = opt.theta0 * scale
    else:
        th_hat, th0 = opt.theta_hat, opt.theta0
    sigma_alpha = np.minimum(np.maximum((th_hat - np.abs(alpha_nh)) / (th_hat - th0), 0.0), 1.0)
    w = (1.0 - np.minimum(np.minimum(sigma_phi, sigma_n), sigma_alpha)) * tt * mag

    # --- reference heading and its rate (§4.8, §4.9)
    tau = opt.tau
    v_self = np.empty((n, 3))
    v_self[:, 0] = u * ch
    v_self[:, 1] = u * sh
    v_self[:, 2] = w
    v_self *= tau
    vt = vel * tau
    # rows [0, n): the current state; [n, 2n): +tau; [2n, 3n): -tau
    sp = np.empty((3, n, 3))
    sp[0] = pos
    np.add(pos, v_self, out=sp[1])
    np.subtract(pos, v_self, out=sp[2])
    g3 = np.empty((3, n, 3))
    g3[0] = g
    G3 = np.empty((3, n))
    G3[0] = G
    if dense:
        npos = np.empty((2, n, 3))
        np.add(pos, vt, out=npos[0])
        np.subtract(pos, vt, out=npos[1])
        _, g3[1:], _, G3[1:], _, _ = _evaluate_dense(sp[1:], npos, goals, jx, jy, radii, params, geom)
    else:
        sp2 = sp[1:].reshape(2 * n, 3)
        npos = np.concatenate((pos + vt, pos - vt))
        pr2 = pr.doubled() if m else _Pairs(np.zeros((0, 2), dtype=np.int64), radii, params, 2 * n)
        _, g2, _, _, G2 = _evaluate(
            sp2, npos, np.concatenate((goals, goals)), np.concatenate((jx, jx)), np.concatenate((jy, jy)),
            np.concatenate((radii, radii)), params, pr2, need_pairs=False,
        )
        g3[1:] = g2.reshape(2, n, 3)
        G3[1:] = G2.reshape(2, n)
    e3 = sp - goals
    e3x, e3y = e3[..., 0].ravel(), e3[..., 1].ravel()
    jx3, jy3 = np.tile(jx, 3), np.tile(jy, 3)
    out3 = None
    if outside is not None:
        out3 = _forward_mask(e3x * e3x + e3y * e3y, G3.ravel(), np.tile(cr, 3), cc + bb, opt.forward_fallback)
    ref3 = _reference_heading(
        g3[..., 0].ravel(), g3[..., 1].ravel(), e3x * jx3 + e3y * jy3, jx3, jy3, np.tile(gh, 3), out3, opt.eps_rho,
        opt.blend,
    )
    phi_ref, rp, rm = ref3[:n], ref3[n : 2 * n], ref3[2 * n :]
    ref_dot = wrap_angle(rp - rm) * (0.5 / tau)
    jump = np.abs(ref_dot) > (0.25 * np.pi / tau)  # |difference| > pi/2: a jump, not a rate
    if jump.any():
        dp = wrap_angle(rp - phi_ref)
        dm = wrap_angle(phi_ref - rm)
        one = np.where(np.abs(dp) <= np.abs(dm), dp, dm)
        one = np.where(np.abs(one) <= 0.5 * np.pi, one, 0.0)
        ref_dot = np.where(jump, one / tau, ref_dot)

    # --- heading law (7) (§4.10)
    theta = wrap_angle(heading - phi_ref)
    M = ref_dot * theta
    omega = ref_dot - opt.k_phi * theta  # Omega
    eps_phi = opt.eps_phi
    if (M > 0.0).any():
        omega = np.where(M >= eps_phi, 0.0, np.where(M > 0.0, omega * (1.0 - M / eps_phi), omega))
    wcap = opt.omega_max
    if omega_max is not None:
        wcap = np.minimum(np.inf if wcap is None else wcap, omega_max)
    if wcap is not None:
        wcap = _vec(wcap, n)
        omega_capped = np.abs(omega) > wcap
        omega = np.minimum(np.maximum(omega, -wcap), wcap)
    else:
        omega_capped = np.zeros(n, dtype=bool)

    # collided aircraft (Phi := 1, gradients 0, NF_SPEC §2.8): escape or hold
    if col.any():
        ok = ~col
        case2 = case2 & ok
        u_capped = u_capped & ok
        if opt.collided_mode == "hold":
            u = u * ok
            w = w * ok
            omega = omega * ok
            omega_capped = omega_capped & ok
        else:
            if pr is None:
                pr = _Pairs(neighbour_pairs(pos, params.sensing_radius), radii, params, n)
            u, w, omega, omega_capped = _escape(
                col, pos, heading, pr, radii, params, ud, np.broadcast_to(np.asarray(can_reverse, dtype=bool), (n,)),
                a_c, a_d, wcap, u, w, omega, omega_capped,
            )

    return NFControls(
        u=u,
        w=w,
        omega=omega,
        phi=phi,
        grad=g,
        dphidt=dphidt,
        case2=case2,
        u_capped=u_capped,
        omega_capped=omega_capped,
        reversing=u < 0.0,
        collided=col,
        sigma_phi=sigma_phi,
        sigma_n=sigma_n,
        sigma_alpha=sigma_alpha,
        U=U,
        P=P,
        alpha_nh=alpha_nh,
        phi_ref=phi_ref,
        phi_ref_dot=ref_dot,
        phi_dot_estimate=P * u + gz * w + dphidt,
    )


# --------------------------------------------------------------------------------------
# frames
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NFFrame:
    """Affine map between a scenario's frame and the normalised, kappa-scaled NF frame.

    frame position  q~ = [(x - cx) / L, (y - cy) / L, kappa (z - cz) / L]
    frame time      t~ = t / T_s   (so u~ = u T_s / L, w~ = kappa w T_s / L, omega~ = omega T_s)
    slopes          tan(alpha~) = kappa tan(alpha)

    Attributes:
        L: scenario length units per frame length unit, > 0.
        kappa: vertical scale (> 0); 1 for the isotropic frame.
        center: (3,) scenario coordinates of the frame origin.
        T_s: scenario time units per frame time unit, > 0.
        workspace_radius: R_w of the workspace ball in the frame (it encloses the scenario's
            workspace).
    """

    L: float = 1.0
    kappa: float = 1.0
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    T_s: float = 1.0
    workspace_radius: float = 1.0

    def __post_init__(self) -> None:
        for name in ("L", "kappa", "T_s", "workspace_radius"):
            _num(self, name, 0.0)
        c = np.asarray(self.center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"NFFrame.center must be 3 finite numbers, got {self.center!r}")
        object.__setattr__(self, "center", tuple(float(v) for v in c))

    @classmethod
    def from_scenario(cls, scenario: Scenario, kappa: float | None = None) -> "NFFrame":
        """The frame for ``scenario``.

        "normalised" scenarios: L = 1, kappa = 1, T_s = 1, origin at the workspace centre
        (the identity for the paper's workspace), R_w = radius of the ball enclosing the
        workspace. "si" scenarios: kappa = ``kappa`` or max(sep_h) / max(sep_v); L = radius
        of the smallest centred ball enclosing the kappa-scaled workspace (so R_w = 1);
        T_s such that the mean u_desired maps to 5e-4 (the seed's tuning).
        """
        ws = scenario.workspace
        if ws.shape == "cylinder":
            cz = 0.5 * (ws.z_min + ws.z_max)
            hz = 0.5 * (ws.z_max - ws.z_min)
            center = (ws.center[0], ws.center[1], cz)
        else:
            hz = ws.radius
            center = ws.center
        if scenario.units == "normalised":
            k = 1.0
            r = math.hypot(ws.radius, hz) if ws.shape == "cylinder" else ws.radius
            return cls(L=1.0, kappa=1.0, center=center, T_s=1.0, workspace_radius=r)
        k = float(kappa) if kappa is not None else float(np.max(scenario.sep_h) / np.max(scenario.sep_v))
        if ws.shape == "cylinder":
            L = math.hypot(ws.radius, k * hz)
        else:
            L = ws.radius * max(1.0, k)
        T_s = NORMALISED_DESIRED_SPEED * L / float(np.mean(scenario.limits.u_desired))
        return cls(L=L, kappa=k, center=center, T_s=T_s, workspace_radius=1.0)

    @property
    def _zs(self) -> np.ndarray:
        return np.array([1.0, 1.0, self.kappa])

    def pos_to(self, pos: np.ndarray) -> np.ndarray:
        """(..., 3) scenario positions -> frame positions."""
        return (np.asarray(pos, dtype=np.float64) - np.asarray(self.center)) * self._zs / self.L

    def pos_from(self, q: np.ndarray) -> np.ndarray:
        """(..., 3) frame positions -> scenario positions."""
        return np.asarray(q, dtype=np.float64) * self.L / self._zs + np.asarray(self.center)

    def vel_to(self, v: np.ndarray) -> np.ndarray:
        """(..., 3) scenario velocities -> frame velocities."""
        return np.asarray(v, dtype=np.float64) * self._zs * (self.T_s / self.L)

    def vel_from(self, v: np.ndarray) -> np.ndarray:
        """(..., 3) frame velocities -> scenario velocities."""
        return np.asarray(v, dtype=np.float64) / self._zs * (self.L / self.T_s)

    def speed_to(self, u: np.ndarray) -> np.ndarray:
        """Horizontal speed (scenario) -> frame."""
        return np.asarray(u, dtype=np.float64) * (self.T_s / self.L)

    def speed_from(self, u: np.ndarray) -> np.ndarray:
        """Horizontal speed (frame) -> scenario."""
        return np.asarray(u, dtype=np.float64) * (self.L / self.T_s)

    def vspeed_from(self, w: np.ndarray) -> np.ndarray:
        """Vertical speed (frame) -> scenario: w = w~ L / (kappa T_s)."""
        return np.asarray(w, dtype=np.float64) * (self.L / (self.kappa * self.T_s))

    def length_to(self, r: np.ndarray | float) -> np.ndarray:
        """Horizontal length (scenario) -> frame."""
        return np.asarray(r, dtype=np.float64) / self.L

    def angle_to(self, alpha: np.ndarray) -> np.ndarray:
        """Flight-path angle (scenario) -> frame: tan(alpha~) = kappa tan(alpha)."""
        return np.arctan(self.kappa * np.tan(np.asarray(alpha, dtype=np.float64)))

    def angle_from(self, alpha: np.ndarray) -> np.ndarray:
        """Flight-path angle (frame) -> scenario."""
        return np.arctan(np.tan(np.asarray(alpha, dtype=np.float64)) / self.kappa)

    def rate_to(self, omega: np.ndarray) -> np.ndarray:
        """Turn rate (scenario) -> frame (rad per frame time unit)."""
        return np.asarray(omega, dtype=np.float64) * self.T_s

    def rate_from(self, omega: np.ndarray) -> np.ndarray:
        """Turn rate (frame) -> scenario."""
        return np.asarray(omega, dtype=np.float64) / self.T_s


# --------------------------------------------------------------------------------------
# the policy
# --------------------------------------------------------------------------------------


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


__all__ = [
    "NFOptions",
    "NFControls",
    "NFFrame",
    "NFPolicy",
    "NFStats",
    "nf_controls",
    "LAWS",
    "BLENDS",
    "FORWARD_OMEGA_MAX",
    "NORMALISED_DESIRED_SPEED",
]
