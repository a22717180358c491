"""Bounded episodes of the PettingZoo env's view options, reduced to a digest (tests/test_view_wrappers.py).

The digests in that test were recorded with the ``EnvConfig(keep_finished_agents=, strict_actions=)``
flags before they became the wrappers of :mod:`nfair_env.wrappers`; the wrapped env must reproduce them.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from nfair_env.scenarios import AircraftLimits, Scenario, Workspace


def staggered(goal_dists=(0.02, 0.05, 0.1, 0.9)) -> Scenario:
    """Aircraft k flies east along y = 0.2 k - 0.3 to a goal goal_dists[k] ahead (arrivals near steps 20, 80, 180)."""
    n = len(goal_dists)
    lim = AircraftLimits.broadcast(
        n,
        u_min=-2e-3,
        u_max=2e-3,
        u_desired=5e-4,
        omega_max=0.05,
        climb_limit=np.deg2rad(15),
        descent_limit=np.deg2rad(-20),
        radius=0.025,
    )
    y = 0.2 * np.arange(n) - 0.3
    start = np.stack([np.full(n, -0.45), y, np.zeros(n)], axis=1)
    goal = start + np.stack([np.asarray(goal_dists), np.zeros(n), np.zeros(n)], axis=1)
    return Scenario(
        name="staggered",
        start_pos=start,
        start_heading=np.zeros(n),
        goal_pos=goal,
        goal_heading=np.zeros(n),
        limits=lim,
        sep_h=0.05,
        sep_v=0.05,
        lookahead=100.0,
        workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0,
        max_steps=2000,
        target_radius=0.01,
        arrival_radius=0.01,
        arrival_heading_tol=np.deg2rad(10),
        sensing_radius=0.3,
    )


class Digest:
    """sha256 of a sequence of PettingZoo returns (observation bytes, reward and flag values, infos as JSON)."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()

    def add(self, *dicts) -> None:
        for d in dicts:
            for a in sorted(d):
                v = d[a]
                self.h.update(a.encode())
                if isinstance(v, np.ndarray):
                    self.h.update(str(v.dtype).encode() + v.tobytes())
                elif isinstance(v, dict):
                    self.h.update(json.dumps(v, sort_keys=True, default=repr).encode())
                else:
                    self.h.update(repr((type(v).__name__, v)).encode())

    def hexdigest(self) -> str:
        return self.h.hexdigest()[:16]


def run_episode(env, seed: int, steps: int, send_finished: bool, noise: float = 0.0) -> str:
    """Digest of reset + up to ``steps`` steps (bounded) with seeded actions.

    Args:
        env: a parallel env (wrapped or not).
        send_finished: also send actions (NaN) for every possible agent not in ``env.agents``
            (lenient mode ignores them).
        noise: scale of the seeded random actions (0: all zero).
    """
    rng = np.random.default_rng(seed)
    dg = Digest()
    obs, infos = env.reset(seed=seed)
    dg.add(obs, infos)
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        acts = {a: (noise * rng.uniform(-1, 1, 3)).astype(np.float32) for a in env.agents}
        if send_finished:
            acts.update({a: np.full(3, np.nan, np.float32) for a in env.possible_agents if a not in acts})
        out = env.step(acts)
        dg.add(*out)
        dg.add({"agents": list(env.agents)})
    return dg.hexdigest()
