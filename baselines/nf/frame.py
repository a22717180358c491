"""The affine map between a scenario's frame and the normalised, kappa-scaled NF frame (docs/design/nf.md §6.2).

Phi and all default parameters of :class:`~baselines.nf.options.NFParams` and
:class:`~baselines.nf.options.NFOptions` are meant in that frame; :class:`NFFrame` maps one
scenario's positions, velocities, speeds, angles and rates into it and back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nfair_env.scenarios.base import Scenario

from .options import NORMALISED_DESIRED_SPEED, validate_number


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
            validate_number(self, name, 0.0)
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



class NFFrameBatch:
    """The frames of B copies, one :class:`NFFrame` each, as (B,) arrays (updated per copy).

    The conversions take (B, N, ...) arrays and apply copy b's frame to row b, with the same
    arithmetic as :class:`NFFrame` (so copy b's result equals ``frames[b]``'s, bit for bit).

    Attributes:
        frames: the B :class:`NFFrame` objects. L, kappa, T_s, workspace_radius: (B,).
        center: (B, 3). zs: (B, 3) [1, 1, kappa].
    """

    def __init__(self, n_envs: int) -> None:
        b = int(n_envs)
        self.frames: list[NFFrame | None] = [None] * b
        self.L = np.ones(b)
        self.kappa = np.ones(b)
        self.T_s = np.ones(b)
        self.workspace_radius = np.ones(b)
        self.center = np.zeros((b, 3))
        self.zs = np.ones((b, 3))
        self._derive()

    def set_copy(self, b: int, frame: NFFrame) -> None:
        """Install ``frame`` as copy ``b``'s (call :meth:`finish` after a series of updates)."""
        self.frames[b] = frame
        self.L[b] = frame.L
        self.kappa[b] = frame.kappa
        self.T_s[b] = frame.T_s
        self.workspace_radius[b] = frame.workspace_radius
        self.center[b] = frame.center
        self.zs[b, 2] = frame.kappa

    def finish(self) -> None:
        """Recompute the derived per-copy factors after :meth:`set_copy` calls."""
        self._derive()

    def _derive(self) -> None:
        L, T = self.L, self.T_s
        self._c3 = self.center[:, None, :]
        self._z3 = self.zs[:, None, :]
        self._L3 = L[:, None, None]
        self._v3 = (T / L)[:, None, None]  # T_s / L: velocities and speeds into the frame
        self._tl = (T / L)[:, None]
        self._lt = (L / T)[:, None]  # L / T_s: speeds out of the frame
        self._wl = (L / (self.kappa * T))[:, None]
        self._T = T[:, None]

    def pos_to(self, pos: np.ndarray) -> np.ndarray:
        """(B, N, 3) scenario positions -> frame positions."""
        return (pos - self._c3) * self._z3 / self._L3

    def vel_to(self, v: np.ndarray) -> np.ndarray:
        """(B, N, 3) scenario velocities -> frame velocities."""
        return v * self._z3 * self._v3

    def speed_from(self, u: np.ndarray) -> np.ndarray:
        """(B, N) horizontal speed (frame) -> scenario."""
        return u * self._lt

    def vspeed_from(self, w: np.ndarray) -> np.ndarray:
        """(B, N) vertical speed (frame) -> scenario: w = w~ L / (kappa T_s)."""
        return w * self._wl

    def rate_from(self, omega: np.ndarray) -> np.ndarray:
        """(B, N) turn rate (frame) -> scenario."""
        return omega / self._T


__all__ = ["NFFrame", "NFFrameBatch"]
