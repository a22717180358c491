"""Options of the dipolar navigation function and of the control law (docs/design/nf.md §2, §4, §6.1).

Two frozen, validated records, both in the normalised frame:

* :class:`NFParams`: the navigation function Phi_i of eq. (2) (exponent, dipole, cooperation
  term, sensing and workspace radii, collision-function form).
* :class:`NFOptions`: the control law (3)-(8) built on it (which law, epsilon, guards, heading
  gains, switches, the collided-aircraft rule).

Bad values raise ``ValueError`` naming the field and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Forms of the collision function G_i (docs/design/nf.md §2.4).
FORMS = ("product", "rvf")
#: Control laws (see :class:`NFOptions`).
LAWS = ("faithful", "forward", "aircraft")
#: Reference-heading regularisations near rho = 0 (docs/design/nf.md §4.8).
BLENDS = ("vector", "angle")
#: Forward-law fallbacks (docs/design/nf.md §9.1).
FALLBACKS = ("none", "neighbours")
#: Controls where Phi_i = 1.
COLLIDED_MODES = ("escape", "hold")

#: u_d in the normalised frame: the seed's tuning (docs/design/nf.md §6.1) holds at this speed.
NORMALISED_DESIRED_SPEED = 5e-4

#: Default omega cap of the forward law (rad per normalised time unit, docs/design/nf.md §9.1).
FORWARD_OMEGA_MAX = 0.005


def validate_number(obj: Any, name: str, lo: float | None = None, lo_open: bool = True, optional: bool = False) -> None:
    """Check ``obj.name`` is a finite number (> ``lo``, or >= with ``lo_open=False``; ``None``
    allowed with ``optional``) and store it back as a float (for frozen dataclasses).

    Raises:
        ValueError: naming ``type(obj).__name__.name`` and the allowed range.
    """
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
    """Options of the control law, all in the normalised frame (docs/design/nf.md §4, §6.1).

    Attributes:
        law: "faithful" (the paper's law, default), "forward" (docs/design/nf.md §9.1) or "aircraft"
            (the faithful law with the turn-to-descend rule for aircraft that cannot reverse:
            see :mod:`baselines.nf.law`).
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
            phi_d + (rho / eps_rho) wrap(phi_nh - phi_d) used by the prototype of docs/design/nf.md §9).
        forward_fallback: forward law only: "none" (default: docs/design/nf.md §9.1 as written) or
            "neighbours" (an aircraft with any neighbour within d_s, i.e. G_i < 1, runs the
            faithful law, which restores the per-aircraft Phi decrease during encounters;
            docs/design/nf.md §9.1's "untested safeguard"; it avoids the collisions of "none" in exactly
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
            validate_number(self, name, 0.0)
        for name in ("u_max", "omega_max", "c", "b"):
            validate_number(self, name, 0.0, optional=True)
        validate_number(self, "u_max_factor", 1.0, lo_open=False)
        if not self.theta0 < self.theta_hat <= math.pi / 2:
            raise ValueError(
                "NFOptions.theta0 < theta_hat <= pi/2 required, "
                f"got theta0={self.theta0!r}, theta_hat={self.theta_hat!r}"
            )
        if self.law == "forward" and self.omega_max is None:
            object.__setattr__(self, "omega_max", FORWARD_OMEGA_MAX)


@dataclass(frozen=True)
class NFParams:
    """Parameters of the navigation function (normalised frame, docs/design/nf.md §6.1 defaults).

    Attributes:
        k: exponent k of (2), >= 1 and <= 20 (larger overflows nothing but makes Phi flat).
        eps_nh: epsilon_nh > 0 of the dipolar obstacle H = eps_nh + p^2, length^2.
        X: threshold of the cooperation term f, 0 < X < 1 (f = 0 for G > X).
        Y: value f(0) = Y > 0 of the cooperation term, length^2 (like gamma).
        sensing_radius: d_s > 0, centre-to-centre sensing radius, length; it must exceed
            r_i + r_j of every pair (checked at evaluation time).
        workspace_radius: R_w > 0 of the workspace ball centred at the origin, length.
        kappa: vertical scale z_frame = kappa * z / L used when a scenario's coordinates are
            mapped into the frame (docs/design/nf.md §6.2); ``None`` = automatic (1 for normalised
            scenarios, S_h / S_v for SI ones); must be > 0 when given. :func:`potential` itself
            takes frame coordinates and does not use it.
        form: "product" (default, §2.4a) or "rvf" (relation verification functions, §2.4b).
        lam: lambda > 0 of the RVF (only for form "rvf").
        h: h > 0 of the RVF (only for form "rvf").
    """

    k: float = 4.0
    eps_nh: float = 1e-3
    X: float = 0.3
    Y: float = 0.02
    sensing_radius: float = 0.3
    workspace_radius: float = 1.0
    kappa: float | None = None
    form: str = "product"
    lam: float = 1.0
    h: float = 10.0

    def __post_init__(self) -> None:
        def num(name: str) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"NFParams.{name} must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"NFParams.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
            return v

        if not 1.0 <= num("k") <= 20.0:
            raise ValueError(f"NFParams.k must be in [1, 20], got {self.k!r}")
        for name in ("eps_nh", "Y", "sensing_radius", "workspace_radius", "lam", "h"):
            if not num(name) > 0:
                raise ValueError(f"NFParams.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 < num("X") < 1.0:
            raise ValueError(f"NFParams.X must be in (0, 1), got {self.X!r}")
        if self.kappa is not None and not num("kappa") > 0:
            raise ValueError(f"NFParams.kappa must be None or > 0, got {self.kappa!r}")
        if self.form not in FORMS:
            raise ValueError(f"NFParams.form must be one of {FORMS}, got {self.form!r}")


__all__ = [
    "NFParams", "NFOptions", "FORMS", "LAWS", "BLENDS", "FALLBACKS", "COLLIDED_MODES", "NORMALISED_DESIRED_SPEED",
    "FORWARD_OMEGA_MAX",
]
