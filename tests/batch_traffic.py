"""Test helpers: a batched Traffic at its scenarios' starts, and one step of model (1) on it
(for driving batched policies without a Simulator)."""

from __future__ import annotations

import numpy as np

from nfair_env.dynamics import step_dynamics, wrap_angle
from nfair_env.sim.state import ScenarioBatch, Traffic


def start_traffic(sb: ScenarioBatch) -> Traffic:
    """A Traffic of B copies at their scenarios' starts (cruise speed, level, every slot active)."""
    b, n = sb.n_envs, sb.n_aircraft
    return Traffic(pos=sb.start_pos.copy(), heading=wrap_angle(sb.start_heading.copy()), u=sb.limits.u_desired.copy(),
                   w=np.zeros((b, n)), omega=np.zeros((b, n)), active=np.ones((b, n), bool), goal=sb.goal_pos.copy(),
                   goal_heading=sb.goal_heading.copy(), time=np.zeros(b), steps=np.zeros(b, np.int64),
                   age=np.zeros((b, n), np.int64))


def advance(tr: Traffic, c: np.ndarray, dt: float) -> None:
    """Fly controls ``c`` (B, N, 3) [u, w, omega] for ``dt`` in place."""
    tr.u, tr.w, tr.omega = c[..., 0], c[..., 1], c[..., 2]
    tr.pos, tr.heading = step_dynamics(tr.pos, tr.heading, tr.u, tr.w, tr.omega, dt)
    tr.time += dt
    tr.steps += 1
    tr.age += 1


def one_traffic(pos, heading, u, w, omega, active, goal, goal_heading, age=None) -> Traffic:
    """One env's traffic from per-aircraft arrays ((N, 3) or (N,)) as a batch of one, (1, N, ...).

    ``age`` (N,) defaults to ones: no slot just appeared, so a policy's memory is kept between calls.
    """
    n = np.shape(heading)[0]
    row = lambda a, dtype=np.float64: np.array(a, dtype=dtype)[None]  # noqa: E731
    return Traffic(pos=row(pos), heading=row(heading), u=row(u), w=row(w), omega=row(omega),
                   active=row(active, bool), goal=row(goal), goal_heading=row(goal_heading), time=np.zeros(1),
                   steps=np.zeros(1, np.int64), age=np.ones((1, n), np.int64) if age is None else row(age, np.int64))
