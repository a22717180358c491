"""The seed paper's decentralised control law (3)–(8) on the dipolar NF, in the normalised frame.

:func:`nf_controls` runs the law for all aircraft at once (docs/design/nf.md §4–§5), as a chain of
stages, each a function of its own:

1. the potential (:func:`potential_stage`): Phi_i, grad_i Phi_i and dPhi_i/dt from the
   neighbours' broadcast (previous-step) velocities (§3.4, option (a));
2. the speed (:func:`speed_stage`, (5a)): the projections P and alpha_nh, the nominal speed
   U of (6), case 2 of (5a) with the u_max guard, the sign of u;
3. the vertical speed (:func:`vertical_stage`, (5b)): the switches sigma_Phi (3,
   division-free), sigma_n (4) and sigma_alpha;
4. the reference heading (:func:`reference_heading_stage`, (8), §4.8–§4.9): the blended
   heading of sgn(p) grad_h Phi and its rate from a central directional difference;
5. the heading law (:func:`heading_stage`, (7)), with the omega cap;
6. the "aircraft" law only: the turn-to-descend rule (:func:`turn_to_descend_stage`);
7. where Phi_i = 1 (the law is undefined), the rule of ``options.collided_mode``
   (:func:`collided_stage`).

Arrays have an "aircraft shape" A: (N,) for one traffic, (B, N) for B independent copies
(neighbours only within a copy). Every stage but the first is elementwise over A.

Three laws (``NFOptions.law``):

* ``"faithful"`` (default): the paper's law as written. u = -sgn(P) |u|, so the aircraft
  reverses (u < 0) whenever the heading is more than 90 deg off the descent direction, and it
  backs onto its goal when it is past the target plane (p > 0). With "aircraft" kinematics
  (u_min > 0) :class:`~baselines.nf.policy.NFPolicy` clips such reversing commands to u_min
  (counted in ``stats.reverse_clipped``): the law's Phi-decrease argument is then void.
* ``"forward"`` (docs/design/nf.md §9.1, not in the paper): outside the target cylinder and belt
  (||n - n_d|| > c + b) u = +|u| and the heading reference is the heading of -grad_h Phi;
  sigma_Phi is computed with the actual P u; inside, the paper's sgn(p) logic. omega_max is
  mandatory (default 0.005 rad per normalised time unit). It gives up per-aircraft
  monotonicity of Phi outside the cylinder, and it collides in exactly symmetric head-on /
  crossing encounters (it flies into the saddle). Two additions of ours: optionally an
  aircraft that can reverse runs the faithful law while any neighbour is within d_s
  (``forward_fallback="neighbours"``, §9.1's suggested safeguard; off by default), and an
  aircraft that cannot reverse (u_min > 0, ``can_reverse``) flies forward everywhere, inside
  the target cylinder too.
* ``"aircraft"`` [OURS]: the faithful law plus the **turn-to-descend rule** for aircraft that
  cannot reverse (u_min > 0): where the faithful law asks for u < 0 (the heading is more
  than 90 deg off the descent direction -grad_h Phi, which includes flying past the target
  plane), the aircraft flies at u_min and turns at its turn-rate limit (``omega_max``)
  towards the heading of -grad_h Phi, the shorter way round, instead of flying straight on
  at u_min with the heading law's switch holding omega at 0 (what clipping the faithful
  law's command does: the aircraft then recedes from its goal until it leaves the workspace
  or the episode ends). The vertical speed is the faithful law's. Elsewhere, and for
  aircraft that can reverse, it is the faithful law exactly. Like the forward law it gives up
  the per-aircraft Phi decrease while it turns (P u > 0 at u_min > 0).

Where Phi_i = 1 (the law is undefined: contact of the NF spheres, e.g. a loss of separation
in the SI frame) the aircraft flies straight away from the contact (``collided_mode``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from nfair_env.dynamics import wrap_angle

from .options import NFOptions, NFParams
from .potential import DENSE_EVAL_MAX_N, Evaluation, Neighbourhood, block_pairs


@dataclass(frozen=True)
class NFControls:
    """Output of :func:`nf_controls` (normalised frame), one entry per aircraft (shape A).

    Attributes:
        u: A horizontal speed, length/time (negative = reverse).
        w: A vertical speed, length/time.
        omega: A turn rate, rad/time.
        phi: A Phi_i.
        grad: A + (3,) grad_i Phi_i.
        dphidt: A dPhi_i/dt due to the neighbours (previous-step velocities).
        case2: A bool, second case of (5a) (|u| raised above U).
        u_capped: A bool, the u_max guard of case 2 was hit.
        omega_capped: A bool, |omega| was cut to omega_max.
        reversing: A bool, the law asked for u < 0 (for the "aircraft" law: before the
            turn-to-descend rule, which then flies u_min > 0 instead).
        collided: A bool, Phi_i = 1 (contact or outside the workspace ball): the controls
            are those of ``options.collided_mode``.
        sigma_phi, sigma_n, sigma_alpha: A the switches (3), (4) and sigma_alpha.
        U: A nominal speed (6), length/time.
        P: A projection of grad_h Phi on the heading.
        alpha_nh: A elevation of -grad Phi, rad.
        phi_ref: A blended reference heading phi_hat_nh, rad.
        phi_ref_dot: A its rate from the stencil, rad/time.
        phi_dot_estimate: A velocity-weighted Phi_i rate predicted by the law,
            P u + Phi_z w + dPhi/dt, 1/time.
        turning: A bool, the turn-to-descend rule set the controls ("aircraft" law).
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
    turning: np.ndarray

    def as_array(self) -> np.ndarray:
        """A + (3,) [u, w, omega]."""
        return np.stack([self.u, self.w, self.omega], axis=-1)

    def take(self, idx: np.ndarray) -> "NFControls":
        """The entries ``idx`` (an index array or mask over the raveled aircraft) of every field."""
        out = {}
        for f in fields(self):
            a = getattr(self, f.name)
            a = a.reshape((-1, 3)) if f.name == "grad" else a.reshape(-1)
            out[f.name] = a[idx]
        return NFControls(**out)

    def reshape(self, shape: tuple[int, ...]) -> "NFControls":
        """Every field reshaped to aircraft shape ``shape``."""
        return NFControls(**{f.name: getattr(self, f.name).reshape(shape + ((3,) if f.name == "grad" else ()))
                             for f in fields(self)})


class LawInputs(NamedTuple):
    """The per-aircraft inputs of the law, broadcast to the aircraft shape A (frame units).

    Attributes:
        pos, vel, goals: A + (3,) positions, neighbour (broadcast) velocities, destinations.
        heading, gh: A headings and goal headings, rad. jx, jy: A cos and sin of gh.
        radii: A sphere radii. rw: A R_w - r_i. ud: A desired speeds. a_c, a_d: A climb and
            descent limits, rad. cc, bb: A target radius c and belt width b. guard: A the
            case-2 cap on |u|. wcap: A cap on |omega| or None. cr: A bool, may reverse.
        npos: A + (3,) the neighbours' broadcast positions (as aircraft j is seen by the
            others), or None: neighbours are where they are (``pos``).
    """

    pos: np.ndarray
    vel: np.ndarray
    goals: np.ndarray
    heading: np.ndarray
    gh: np.ndarray
    jx: np.ndarray
    jy: np.ndarray
    radii: np.ndarray
    rw: np.ndarray
    ud: np.ndarray
    a_c: np.ndarray
    a_d: np.ndarray
    cc: np.ndarray
    bb: np.ndarray
    guard: np.ndarray
    wcap: np.ndarray | None
    cr: np.ndarray
    npos: np.ndarray | None = None


class PotentialStage(NamedTuple):
    """Stage 1: the neighbourhood used, Phi and its gradients, dPhi_i/dt (shape A)."""

    nh: Neighbourhood
    ev: Evaluation
    dphidt: np.ndarray


class SpeedStage(NamedTuple):
    """Stage 2, (5a) (shape A): u, |u| = mag, U, epsilon, P, the slope tan(alpha~) = tt and
    tt Phi_z = tz, alpha_nh, case2, u_capped, the forward law's mask (None for the faithful
    law), cos/sin of the heading, horizontal distance to the goal dh and its square dh2."""

    u: np.ndarray
    mag: np.ndarray
    U: np.ndarray
    eps: np.ndarray | float
    P: np.ndarray
    tt: np.ndarray
    tz: np.ndarray
    alpha_nh: np.ndarray
    case2: np.ndarray
    u_capped: np.ndarray
    outside: np.ndarray | None
    ch: np.ndarray
    sh: np.ndarray
    dh: np.ndarray


class VerticalStage(NamedTuple):
    """Stage 3, (5b) (shape A): w and the switches sigma_Phi (3), sigma_n (4), sigma_alpha."""

    w: np.ndarray
    sigma_phi: np.ndarray
    sigma_n: np.ndarray
    sigma_alpha: np.ndarray


def _arr(x: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Scalar or array broadcastable to ``shape`` -> float64 array of ``shape`` (a view when possible)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == shape:
        return x
    if type(x) is float:
        return np.full(shape, x)
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        return np.full(shape, float(a))
    try:
        return np.broadcast_to(a, shape)
    except ValueError:
        raise ValueError(f"expected a scalar or an array broadcastable to {shape}, got {a.shape}") from None


# ------------------------------------------------------------------------------ stages


def potential_stage(inp: LawInputs, params: NFParams, pairs: np.ndarray | None, active: np.ndarray | None,
                    sensing_radius: np.ndarray, block: int | None = None,
                    neighbourhood: Neighbourhood | None = None) -> PotentialStage:
    """Stage 1: Phi_i, grad_i Phi_i and dPhi_i/dt (docs/design/nf.md §2, §3).

    Dense blocks (every slot of a copy a candidate, inactive ones masked) when no pairs are
    given, the form is the product and N <= ``DENSE_EVAL_MAX_N``; otherwise a sparse pair list
    (``pairs``, or the neighbours within d_s inside each copy). A sparse evaluation of a (B, N)
    shape works on the raveled aircraft (the caller ravels ``inp`` first, see :func:`nf_controls`).

    Args:
        inp: :class:`LawInputs`. params: :class:`NFParams`.
        pairs: optional (M, 2) flat candidate pairs (sorted by i).
        active: A bool or None: the slots that are aircraft (others are no one's neighbour).
        sensing_radius: A d_s per aircraft, length (pair (i, j) uses i's; it may differ
            within a copy, e.g. a learned schedule of d_s per aircraft).
        block: slots per copy (default: the last axis of A); a raveled (B N,) shape needs it.
        neighbourhood: a prebuilt dense :class:`Neighbourhood` for exactly these radii, d_s
            and active slots (a caller's cache); used when the dense layout applies.
    """
    shape = inp.heading.shape
    n = shape[-1] if block is None else int(block)
    dense = pairs is None and params.form == "product" and n <= DENSE_EVAL_MAX_N and len(shape) <= 2 and n == shape[-1]
    if dense and neighbourhood is not None and neighbourhood.layout == "dense":
        nh = neighbourhood
    elif dense:
        ds = sensing_radius
        if ds.ndim and np.all(ds == ds[..., :1]):  # one d_s per copy (the usual case)
            ds = ds[..., 0]
        nh = Neighbourhood.dense(inp.radii, ds, active)
    else:
        if pairs is None:
            blk = (inp.heading.size // n, n)
            # search within the largest d_s of each copy; pairs beyond i's own d_s are harmless
            search_pos, search_r = inp.pos, sensing_radius.reshape(blk).max(axis=1)
            if inp.npos is not None:
                # pair (i, j) is |pos_i - npos_j| <= |npos_i - npos_j| + |pos_i - npos_i|: search
                # the picture with each copy's largest own-report offset added (a superset)
                off = inp.pos - inp.npos
                off = np.sqrt(np.einsum("...k,...k->...", off, off)).reshape(blk)
                if active is not None:
                    off = np.where(active.reshape(blk), off, 0.0)
                search_pos, search_r = inp.npos, search_r + off.max(axis=1)
            pairs = block_pairs(search_pos.reshape(blk + (3,)), search_r,
                                None if active is None else active.reshape(blk))
        nh = Neighbourhood.sparse(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), inp.radii,
                                  sensing_radius, nb=n)
    ev = nh.evaluate(inp.pos, inp.pos if inp.npos is None else inp.npos, inp.goals, inp.jx, inp.jy, inp.rw, params)
    return PotentialStage(nh, ev, nh.dphidt(ev, inp.vel))


def forward_mask(dh2: np.ndarray, G: np.ndarray, can_reverse: np.ndarray, r_belt: np.ndarray,
                 fallback: str) -> np.ndarray:
    """Where the forward law flies forward with the heading of -grad_h Phi (docs/design/nf.md §9.1).

    Outside the target cylinder and belt (horizontal distance > c + b), except, with
    ``fallback == "neighbours"``, for reversing-capable aircraft with a neighbour within d_s
    (G < 1); and everywhere for aircraft that cannot reverse (u_min > 0), for which the
    paper's sgn(p) parking logic is not flyable. All arguments broadcast.
    """
    fwd = dh2 > r_belt * r_belt
    if fallback == "neighbours":
        fwd &= ~(can_reverse & (G < 1.0))
    return fwd | ~can_reverse


def speed_stage(inp: LawInputs, pot: PotentialStage, opt: NFOptions) -> SpeedStage:
    """Stage 2: projections (§4.1, §4.2), nominal speed (6) and u of (5a) with the case-2
    guard (§4.6, §4.7); u = -sgn(P) |u| (faithful) or +|u| where :func:`forward_mask`."""
    g = pot.ev.grad
    dphidt = pot.dphidt
    a_c, a_d = inp.a_c, inp.a_d
    gx, gy, gz = g[..., 0], g[..., 1], g[..., 2]
    rho = np.hypot(gx, gy)
    ch, sh = np.cos(inp.heading), np.sin(inp.heading)
    P = ch * gx + sh * gy
    absP = np.abs(P)
    alpha_nh = -np.arctan2(gz, rho)
    tt = np.tan(np.minimum(np.maximum(alpha_nh, a_d), a_c))
    tz = tt * gz  # <= 0

    e = inp.pos - inp.goals
    ex, ey, ez = e[..., 0], e[..., 1], e[..., 2]
    dh2 = ex * ex + ey * ey
    d3 = np.sqrt(dh2 + ez * ez)
    dh = np.sqrt(dh2)
    ramp = np.minimum(d3 / inp.cc, 1.0)
    U = inp.ud * ramp
    eps = opt.epsilon * ramp if opt.epsilon_schedule else opt.epsilon
    D = absP - tz
    num = U * eps + dphidt
    case2 = dphidt > U * (D - eps)
    guard = inp.guard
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
        outside = forward_mask(dh2, pot.ev.G, inp.cr, inp.cc + inp.bb, opt.forward_fallback)
        s[outside] = -1.0
    u = -s * mag
    return SpeedStage(u, mag, U, eps, P, tt, tz, alpha_nh, case2, u_capped, outside, ch, sh, dh)


def vertical_stage(inp: LawInputs, pot: PotentialStage, sp: SpeedStage, opt: NFOptions) -> VerticalStage:
    """Stage 3: the switches (3), (4), sigma_alpha and w of (5b) (§4.3–§4.5).

    sigma_alpha's angles theta^0 < theta_hat are scaled down per aircraft where
    min(alpha_C, |alpha_D|) < theta_hat.
    """
    mag = sp.mag
    A = pot.dphidt + sp.P * sp.u + mag * sp.eps
    E = -mag * sp.tz
    sigma_phi = np.ones(A.shape)
    pos_a = A > 0.0
    if pos_a.any():
        sigma_phi[pos_a] = 0.0
        mid = pos_a & (A < E)
        sigma_phi[mid] = 1.0 - A[mid] / E[mid]
    sigma_n = np.minimum(np.maximum((sp.dh - inp.cc) / inp.bb, 0.0), 1.0)
    lim = np.minimum(inp.a_c, -inp.a_d)
    if lim.min() < opt.theta_hat:
        scale = np.minimum(lim / opt.theta_hat, 1.0)
        th_hat = opt.theta_hat * scale
        th0 = opt.theta0 * scale
    else:
        th_hat, th0 = opt.theta_hat, opt.theta0
    sigma_alpha = np.minimum(np.maximum((th_hat - np.abs(sp.alpha_nh)) / (th_hat - th0), 0.0), 1.0)
    w = (1.0 - np.minimum(np.minimum(sigma_phi, sigma_n), sigma_alpha)) * sp.tt * mag
    return VerticalStage(w, sigma_phi, sigma_n, sigma_alpha)


def reference_heading(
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
        gx, gy: horizontal gradient. p: signed distance along the goal heading (the shape S).
        jx, jy: cos and sin of the goal headings phi_d (``goal_headings``); broadcast to S.
        outside: S bool or None; where True (forward law outside the cylinder and belt)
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
            ref[zero] = np.broadcast_to(goal_headings, ref.shape)[zero]
        return ref
    nh = np.arctan2(vy, vx)
    near = rho <= eps_rho
    if near.any():
        nh0 = np.where(rho > 0.0, nh, goal_headings)
        nh = np.where(near, goal_headings + (rho / eps_rho) * wrap_angle(nh0 - goal_headings), nh)
    return nh


def reference_heading_stage(inp: LawInputs, pot: PotentialStage, sp: SpeedStage, w: np.ndarray, params: NFParams,
                            opt: NFOptions) -> tuple[np.ndarray, np.ndarray]:
    """Stage 4: the reference heading phi_hat_nh of (8) (§4.8) and its rate (§4.9).

    The rate is a central difference over +-tau along the aircraft's own new velocity
    [u cos(phi), u sin(phi), w], the neighbours moving by their broadcast velocities; one
    stacked evaluation of the potential at the two shifted states. A difference above pi/2
    is a jump of the reference (a sign flip of p or a branch cut), not a rate: the one-sided
    difference of the smaller side is used (0 if both jump).

    Returns:
        (phi_ref A rad, phi_ref_dot A rad/time).
    """
    pos, vel, goals = inp.pos, inp.vel, inp.goals
    shape = inp.heading.shape
    tau = opt.tau
    v_self = np.empty(shape + (3,))
    v_self[..., 0] = sp.u * sp.ch
    v_self[..., 1] = sp.u * sp.sh
    v_self[..., 2] = w
    v_self *= tau
    vt = vel * tau
    # [0]: the current state; [1]: +tau; [2]: -tau
    spos = np.empty((3,) + shape + (3,))
    spos[0] = pos
    np.add(pos, v_self, out=spos[1])
    np.subtract(pos, v_self, out=spos[2])
    npos = np.empty((2,) + shape + (3,))
    nbr = pos if inp.npos is None else inp.npos
    np.add(nbr, vt, out=npos[0])
    np.subtract(nbr, vt, out=npos[1])
    ev2 = pot.nh.evaluate(spos[1:], npos, goals, inp.jx, inp.jy, inp.rw, params, need_pairs=False)
    g3 = np.empty((3,) + shape + (3,))
    g3[0] = pot.ev.grad
    g3[1:] = ev2.grad
    G3 = np.empty((3,) + shape)
    G3[0] = pot.ev.G
    G3[1:] = ev2.G
    e3 = spos - goals
    e3x, e3y = e3[..., 0], e3[..., 1]
    out3 = None
    if sp.outside is not None:
        out3 = forward_mask(e3x * e3x + e3y * e3y, G3, inp.cr, inp.cc + inp.bb, opt.forward_fallback)
    ref3 = reference_heading(g3[..., 0], g3[..., 1], e3x * inp.jx + e3y * inp.jy, inp.jx, inp.jy, inp.gh, out3,
                             opt.eps_rho, opt.blend)
    phi_ref, rp, rm = ref3[0], ref3[1], ref3[2]
    ref_dot = wrap_angle(rp - rm) * (0.5 / tau)
    jump = np.abs(ref_dot) > (0.25 * np.pi / tau)  # |difference| > pi/2: a jump, not a rate
    if jump.any():
        dp = wrap_angle(rp - phi_ref)
        dm = wrap_angle(phi_ref - rm)
        one = np.where(np.abs(dp) <= np.abs(dm), dp, dm)
        one = np.where(np.abs(one) <= 0.5 * np.pi, one, 0.0)
        ref_dot = np.where(jump, one / tau, ref_dot)
    return phi_ref, ref_dot


def heading_stage(inp: LawInputs, phi_ref: np.ndarray, ref_dot: np.ndarray, opt: NFOptions
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Stage 5: the heading law (7) (§4.10) and the omega cap.

    omega = Omega = phi_ref_dot - k_phi theta, theta = wrap(phi - phi_ref), scaled by
    (1 - M / eps_phi) where 0 < M = phi_ref_dot theta < eps_phi and 0 where M >= eps_phi;
    then |omega| <= ``inp.wcap``.

    Returns:
        (omega A rad/time, omega_capped A bool).
    """
    theta = wrap_angle(inp.heading - phi_ref)
    M = ref_dot * theta
    omega = ref_dot - opt.k_phi * theta  # Omega
    eps_phi = opt.eps_phi
    if (M > 0.0).any():
        omega = np.where(M >= eps_phi, 0.0, np.where(M > 0.0, omega * (1.0 - M / eps_phi), omega))
    wcap = inp.wcap
    if wcap is not None:
        omega_capped = np.abs(omega) > wcap
        omega = np.minimum(np.maximum(omega, -wcap), wcap)
    else:
        omega_capped = np.zeros(omega.shape, dtype=bool)
    return omega, omega_capped


def turn_to_descend_stage(inp: LawInputs, pot: PotentialStage, u: np.ndarray, omega: np.ndarray,
                          omega_capped: np.ndarray, u_min: np.ndarray):
    """Stage 6 ("aircraft" law): the turn-to-descend rule [OURS].

    Where the faithful law asks for u < 0 and the aircraft cannot reverse: u = u_min and
    omega = +-omega_max (``inp.wcap``) towards the heading of -grad_h Phi, the shorter way
    (counter-clockwise when exactly opposite). Elsewhere unchanged.

    Args:
        u_min: A minimum speeds (> 0 where the rule applies), length/time.

    Returns:
        (u, omega, omega_capped, turning), shape A.
    """
    turning = (u < 0.0) & ~inp.cr
    if not turning.any():
        return u, omega, omega_capped, turning
    g = pot.ev.grad
    psi = np.arctan2(-g[..., 1], -g[..., 0])
    side = np.copysign(1.0, wrap_angle(psi - inp.heading) + 0.0)
    u = np.where(turning, u_min, u)
    omega = np.where(turning, side * inp.wcap, omega)
    return u, omega, omega_capped | turning, turning


def _escape(col, pos, heading, pairs, rs2, rw, ud, can_reverse, a_c, a_d, wcap, npos=None):
    """Escape controls (flat arrays, (n,)) for aircraft with Phi = 1 [OURS, not in the paper]:
    move straight away from the contacts.

    Escape direction r_i = sum over contacting neighbours of the unit vector from j to i,
    plus -q_i/|q_i| when outside the workspace ball. Horizontal speed u_d along r_h (backwards
    if that is closer and the aircraft can reverse), turn toward it at (capped) rate
    -wrap(heading error) per time unit, flight-path angle toward r (clipped to the limits).

    ``npos`` (n, 3): the neighbours' broadcast positions (None: ``pos``).

    Returns:
        (u, w, omega, omega_capped), each (n,).
    """
    n = pos.shape[0]
    r = np.zeros((n, 3))
    if pairs.shape[0]:
        pi, pj = pairs[:, 0], pairs[:, 1]
        d = pos.take(pi, 0) - (pos if npos is None else npos).take(pj, 0)
        dd = np.einsum("ij,ij->i", d, d)
        touch = dd <= rs2
        if touch.any():
            dn = d[touch] / np.maximum(np.sqrt(dd[touch]), 1e-300)[:, None]
            np.add.at(r, pi[touch], dn)
    q2 = np.einsum("ij,ij->i", pos, pos)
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
    return ue, we, om, oc


def collided_stage(inp: LawInputs, pot: PotentialStage, u, w, omega, omega_capped, opt: NFOptions):
    """Stage 6: controls where Phi_i = 1 (docs/design/nf.md §2.8: gradients 0, the law undefined).

    "escape" (default, [OURS]): fly at u_d straight away from the contacts (and back into
    the workspace ball); "hold": u = w = omega = 0. Other aircraft are unchanged.

    Returns:
        (u, w, omega, omega_capped), shape A.
    """
    col = pot.ev.collided
    if opt.collided_mode == "hold":
        ok = ~col
        return u * ok, w * ok, omega * ok, omega_capped & ok
    shape = col.shape
    pairs, rs2 = pot.nh.pairs()
    wcap = None if inp.wcap is None else inp.wcap.reshape(-1)
    flat = [np.ascontiguousarray(a).reshape(-1) for a in (inp.heading, inp.rw, inp.ud, inp.cr, inp.a_c, inp.a_d)]
    ue, we, oe, oce = _escape(col.reshape(-1), inp.pos.reshape(-1, 3), flat[0], pairs, rs2, flat[1], flat[2],
                              flat[3], flat[4], flat[5], wcap, None if inp.npos is None else inp.npos.reshape(-1, 3))
    ue, we, oe, oce = (a.reshape(shape) for a in (ue, we, oe, oce))
    return np.where(col, ue, u), np.where(col, we, w), np.where(col, oe, omega), np.where(col, oce, omega_capped)


# ------------------------------------------------------------------------------ the law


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
    c: np.ndarray | float | None = None,
    pairs: np.ndarray | None = None,
    can_reverse: np.ndarray | bool = True,
    active: np.ndarray | None = None,
    sensing_radius: np.ndarray | float | None = None,
    workspace_radius: np.ndarray | float | None = None,
    neighbourhood: Neighbourhood | None = None,
    neighbourhood_out: list | None = None,
    u_min: np.ndarray | float | None = None,
    neighbour_pos: np.ndarray | None = None,
) -> NFControls:
    """The control law (3)–(8) for all aircraft at once, normalised frame (docs/design/nf.md §4).

    Decentralised: aircraft i uses only its own state and goal and the positions and
    broadcast velocities of the aircraft within d_s (``params.sensing_radius``) of its copy.

    The aircraft shape A is ``pos.shape[:-1]``: (N,) for one traffic or (B, N) for B
    independent copies (neighbours only within a copy). Every per-aircraft argument is a
    scalar or broadcasts to A.

    Args:
        pos: A + (3,) positions, length (frame: workspace ball of radius R_w at the origin).
        heading: A headings phi_i, rad.
        neighbour_vel: A + (3,) velocities of all aircraft as broadcast at the previous step
            ([u cos(phi), u sin(phi), w]), used as i's estimate of its neighbours' velocities
            in dPhi_i/dt and in the phi_nh-dot stencil, length/time.
        goals: A + (3,) destinations q_id. goal_headings: A phi_id, rad.
        radii: A sphere radii, length.
        u_desired: A desired speed u_d > 0, length/time.
        climb_limit, descent_limit: A alpha_C > 0 and alpha_D < 0, rad.
        params: :class:`NFParams`. options: :class:`NFOptions` (default ``NFOptions()``).
        u_max: optional A upper bound on the case-2 guard (e.g. the aircraft limit); the
            guard is min(options guard, u_max).
        omega_max: optional A upper bound on |omega| (combined with ``options.omega_max``
            by min).
        c: A target radius used when ``options.c`` is None (default 0.01).
        pairs: optional (M, 2) candidate neighbour pairs over the raveled aircraft (see
            :func:`~baselines.nf.potential.potential`); forces the sparse layout.
        can_reverse: A bool, the aircraft may fly u < 0 (u_min < 0). Used by the forward law
            (aircraft that cannot reverse fly forward everywhere, also inside the target
            cylinder, and never fall back to the faithful law) and by the escape rule. The
            faithful law ignores it (its reversing commands are for the caller to clip).
        active: optional A bool: slots that are aircraft; the others are nobody's neighbour
            (their own outputs are computed but meaningless).
        sensing_radius, workspace_radius: optional A d_s and R_w (constant within a copy),
            overriding ``params``' (length).
        neighbourhood: optional prebuilt dense :class:`~baselines.nf.potential.Neighbourhood`
            of these radii, d_s and ``active`` (a cache kept by the caller; see
            e.g. :class:`~baselines.nf.policy.NFPolicy`).
        neighbourhood_out: optional list; the :class:`Neighbourhood` used is appended to it.
        u_min: A minimum speeds, length/time: required by the "aircraft" law (with
            ``omega_max`` or ``options.omega_max``), the speed of its turn-to-descend rule.
        neighbour_pos: optional A + (3,) positions of all aircraft as broadcast (the
            surveillance picture, :mod:`nfair_env.surveillance`): aircraft i sits at
            ``pos[i]`` (its own state, exact) and sees neighbour j at ``neighbour_pos[j]``
            (with ``neighbour_vel[j]``). None: neighbours are seen at ``pos``.

    Returns:
        :class:`NFControls` of shape A. Collided aircraft (Phi = 1) get the controls of
        ``options.collided_mode``.
    """
    global _DEFAULT_OPTIONS
    if options is None:
        if _DEFAULT_OPTIONS is None:
            _DEFAULT_OPTIONS = NFOptions()
        options = _DEFAULT_OPTIONS
    opt = options
    pos = np.asarray(pos, dtype=np.float64)
    shape = pos.shape[:-1]
    if pos.shape[-1] != 3 or len(shape) not in (1, 2):
        raise ValueError(f"pos must have shape (N, 3) or (B, N, 3), got {pos.shape}")
    n = shape[-1]
    dense = pairs is None and params.form == "product" and n <= DENSE_EVAL_MAX_N
    flat = not dense and len(shape) == 2  # the sparse layout works on raveled aircraft
    ash = (shape[0] * n,) if flat else shape

    def vec(x: Any) -> np.ndarray:
        a = _arr(x, shape)
        return a.reshape(ash) if flat else a

    def vec3(x: Any) -> np.ndarray:
        a = np.asarray(x, dtype=np.float64)
        if a.shape != shape + (3,):
            a = np.broadcast_to(a, shape + (3,))
        return a.reshape(ash + (3,)) if flat else a

    cc = vec(opt.c if opt.c is not None else (0.01 if c is None else c))
    guard = opt.u_max if opt.u_max is not None else opt.u_max_factor * _arr(u_desired, shape)
    if u_max is not None:
        guard = np.minimum(guard, _arr(u_max, shape))
    wcap = opt.omega_max
    if omega_max is not None:
        wcap = np.minimum(np.inf if wcap is None else wcap, _arr(omega_max, shape))
    gh = vec(goal_headings)
    radii = vec(radii)
    rwv = vec(params.workspace_radius if workspace_radius is None else workspace_radius)
    inp = LawInputs(
        pos=vec3(pos), vel=vec3(neighbour_vel), goals=vec3(goals), heading=vec(heading), gh=gh, jx=np.cos(gh),
        jy=np.sin(gh), radii=radii, rw=rwv - radii, ud=vec(u_desired), a_c=vec(climb_limit), a_d=vec(descent_limit),
        cc=cc, bb=vec(opt.b) if opt.b is not None else cc, guard=vec(guard), wcap=None if wcap is None else vec(wcap),
        cr=np.broadcast_to(np.asarray(can_reverse, dtype=bool), shape).reshape(ash),
        npos=None if neighbour_pos is None else vec3(neighbour_pos),
    )
    act = None if active is None else np.broadcast_to(np.asarray(active, dtype=bool), shape).reshape(ash)
    ds = vec(params.sensing_radius if sensing_radius is None else sensing_radius)

    pot = potential_stage(inp, params, pairs, act, ds, block=n, neighbourhood=neighbourhood)
    if neighbourhood_out is not None:
        neighbourhood_out.append(pot.nh)
    sp = speed_stage(inp, pot, opt)
    vs = vertical_stage(inp, pot, sp, opt)
    phi_ref, ref_dot = reference_heading_stage(inp, pot, sp, vs.w, params, opt)
    omega, omega_capped = heading_stage(inp, phi_ref, ref_dot, opt)
    u, w = sp.u, vs.w
    turning = np.zeros(u.shape, dtype=bool)
    if opt.law == "aircraft":
        if u_min is None or inp.wcap is None:
            raise ValueError("NFOptions.law 'aircraft' needs u_min and omega_max (the aircraft's limits)")
        u, omega, omega_capped, turning = turn_to_descend_stage(inp, pot, u, omega, omega_capped, vec(u_min))
    case2, u_capped = sp.case2, sp.u_capped
    col = pot.ev.collided
    if col.any():
        ok = ~col
        case2 = case2 & ok
        u_capped = u_capped & ok
        u, w, omega, omega_capped = collided_stage(inp, pot, u, w, omega, omega_capped, opt)
    g = pot.ev.grad
    out = NFControls(
        u=u, w=w, omega=omega, phi=pot.ev.phi, grad=g, dphidt=pot.dphidt, case2=case2, u_capped=u_capped,
        omega_capped=omega_capped, reversing=(u < 0.0) | (turning & ~col), collided=col, sigma_phi=vs.sigma_phi,
        sigma_n=vs.sigma_n,
        sigma_alpha=vs.sigma_alpha, U=sp.U, P=sp.P, alpha_nh=sp.alpha_nh, phi_ref=phi_ref, phi_ref_dot=ref_dot,
        phi_dot_estimate=sp.P * u + g[..., 2] * w + pot.dphidt, turning=turning & ~col,
    )
    return out.reshape(shape) if flat else out


__all__ = ["NFControls", "nf_controls", "potential_stage", "speed_stage", "vertical_stage", "reference_heading_stage",
           "heading_stage", "turn_to_descend_stage", "collided_stage", "reference_heading", "forward_mask", "LawInputs"]
