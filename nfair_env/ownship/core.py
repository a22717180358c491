"""The ownship core: B copies of a scenario, one learning aircraft per copy, the rest flown by a resolver.

Both Gymnasium views (:class:`~nfair_env.ownship.env.OwnshipEnv`, B = 1, and
:class:`~nfair_env.ownship.vector.OwnshipVectorEnv`) are this class; it is itself a thin layer
on :class:`nfair_env.sim.Simulator` (``autoreset_mode="disabled"``): each step it asks the
traffic policy for the controls of every slot in one batched call
(``policy.controls(traffic, scenarios) -> (B, N, 3)``), maps them onto actions
(:func:`nfair_env.dynamics.controls_to_actions`), puts the agent's actions into the ownship's
slot and steps the simulator once. Observation, reward and termination are the ownship slot's.

By default the traffic does not see the ownship (``traffic_sees_ownship=False``): the policy
gets the traffic with the ownship's slot marked inactive, so the traffic resolves its
conflicts among itself but flies on as if the ownship were not there, and separation from
it is the ownship's job alone (BlueSky-Gym's traffic does not react either). With ``True``
the resolver treats the ownship as one more aircraft: MVP, cooperative as in BlueSky, then
resolves the ownship's conflicts from the intruders' side too.

A copy's episode is the ownship's: it ends when the ownship arrives, collides, leaves the
workspace (``terminated``) or is cut by the step limit (``truncated``), whatever the traffic
does; traffic aircraft that arrive earlier simply stop flying. With ``autoreset=True`` a copy
whose ownship ended is reset at the start of the next step (Gymnasium's "next_step"
autoreset, :meth:`Simulator.schedule_reset`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..config import EnvConfig
from ..dynamics import controls_to_actions
from ..rewards import TERM_INDEX
from ..scenarios import Scenario
from ..sim.batch import Simulator
from ..validation import InputError, require_action_values, require_bool, require_int

#: The traffic policies named in the docs; any batched name of ``baselines.registry`` works.
TRAFFIC_POLICIES = ("mvp", "nf-aircraft", "direct")
_LOS = TERM_INDEX["los"]


def make_traffic_policy(spec: Any) -> Any:
    """The batched policy that flies the traffic.

    Args:
        spec: a name of ``baselines.registry.REFERENCE_POLICIES`` whose policy is batched
            (``"mvp"``, ``"nf-aircraft"``, ``"direct"``, ...), or a policy object with
            ``batched = True`` and ``controls(traffic, scenarios) -> (B, N, 3)``.

    Raises:
        InputError: an unknown name or an object without the batched interface (field
            ``traffic_policy``).
    """
    if isinstance(spec, str):
        from baselines.registry import REFERENCE_NAMES, make_reference_policy

        if spec not in REFERENCE_NAMES:
            raise InputError("traffic_policy", f"unknown traffic_policy {spec!r}; use one of {list(TRAFFIC_POLICIES)} "
                                               f"(or any batched reference policy: {', '.join(REFERENCE_NAMES)})")
        policy = make_reference_policy(spec)
    else:
        policy = spec
    if getattr(policy, "batched", False) is not True or not callable(getattr(policy, "controls", None)):
        raise InputError("traffic_policy", f"traffic_policy {getattr(policy, 'name', spec)!r} must be batched "
                                           "(batched = True and controls(traffic, scenarios) -> (B, N, 3))")
    return policy


@dataclass
class OwnshipStep:
    """One :meth:`OwnshipCore.step` (B copies).

    Attributes:
        obs: (B, obs_dim) float32, the ownship rows (a reset copy: its new episode's first).
        reward: (B,) float64, the ownship's reward (0 for copies reset on this step).
        terminated: (B,) bool, the ownship arrived, collided or left the workspace on this step.
        truncated: (B,) bool, the ownship was cut by the step limit on this step.
        outcome: (B,) int8, :data:`nfair_env.sim.OUTCOME_NAMES` code of an ownship that ended now, else 0.
        los: (B,) bool, the ownship was in loss of separation during some substep of this step.
        reset_now: (B,) bool, copies reset at the start of this step (autoreset).
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    outcome: np.ndarray
    los: np.ndarray
    reset_now: np.ndarray


class OwnshipCore:
    """B copies, each with one learning ownship among traffic flown by a batched resolver.

    Args:
        scenario: a registered name (default family: ``ownship_encounters``), a JSON path or a Scenario.
        num_envs: B >= 1.
        traffic_policy: see :func:`make_traffic_policy`.
        ownship: the learning slot, an integer in [0, N).
        config: an :class:`EnvConfig` (substeps, observation and reward settings).
        scenario_options: family options (e.g. ``n_intruders``).
        autoreset: reset a copy at the start of the step after its ownship ended.
        traffic_sees_ownship: whether the traffic policy sees (and avoids) the ownship.

    Attributes:
        sim: the :class:`Simulator`. policy: the traffic policy. obs_dim: observation length.
    """

    def __init__(self, scenario: str | Scenario, num_envs: int = 1, traffic_policy: Any = "mvp", ownship: int = 0,
                 config: EnvConfig | None = None, scenario_options: dict[str, Any] | None = None,
                 autoreset: bool = True, traffic_sees_ownship: bool = False) -> None:
        self.traffic_sees_ownship = require_bool("traffic_sees_ownship", traffic_sees_ownship)
        self.policy = make_traffic_policy(traffic_policy)
        self.sim = Simulator(scenario, num_envs, config, scenario_options, autoreset_mode="disabled")
        self.num_envs = self.sim.num_envs
        self.n_aircraft = self.sim.n_aircraft
        self.ownship = require_int("ownship", ownship, min_value=0, max_value=self.n_aircraft - 1)
        self.obs_dim = self.sim.obs_dim
        self.autoreset = bool(autoreset)
        self.done = np.ones(self.num_envs, bool)  # the ownship's episode is over (or never started)

    def reset(self, seed: int | Sequence[int] | None = None, copies: Sequence[int] | np.ndarray | None = None
              ) -> np.ndarray:
        """New episodes in ``copies`` (default all; seeds as :meth:`Simulator.reset`) -> (B, obs_dim) float32."""
        obs = self.sim.reset(seed=seed, copies=copies)
        self.done[np.arange(self.num_envs) if copies is None else self.sim.copy_indices(copies)] = False
        return obs[:, self.ownship].copy()

    def step(self, actions: Any) -> OwnshipStep:
        """Step every copy once with the ownships' ``actions``.

        Args:
            actions: (B, 3) finite actions in [-1, 1] (finite values outside are clipped to
                the box by the simulator).

        Raises:
            ValueError: wrong shape or non-finite values (nothing is changed).
            RuntimeError: before :meth:`reset`, or (``autoreset=False``) a copy whose
                ownship's episode is over.
        """
        self.sim.require_reset()
        a = require_action_values("action", actions)
        b, own = self.num_envs, self.ownship
        if a.shape != (b, 3):
            raise InputError("action", f"actions must have shape ({b}, 3) (one [speed, climb, turn] action in "
                                       f"[-1, 1] per copy), got shape {a.shape}")
        if np.count_nonzero(np.isfinite(a)) != a.size:
            raise InputError("action", "actions must be finite (no NaN or inf)")
        if not self.autoreset and np.count_nonzero(self.done):
            raise RuntimeError("the ownship's episode is over: call reset() before step()")
        sim = self.sim
        tr, sb = sim.traffic, sim.scenarios
        seen = tr
        if not self.traffic_sees_ownship:  # the ownship's slot hidden from the traffic policy
            act = tr.active.copy()
            act[:, own] = False
            seen = dataclasses.replace(tr, active=act)  # the picture too
        c = self.policy.controls(seen, sb)  # held for sb.hold_time (dt x substeps)
        full = controls_to_actions(c[..., 0], c[..., 1], c[..., 2], sb.limits)  # type: ignore[arg-type]  # BatchLimits
        full[:, own] = a
        out = sim.step(full)
        term = out.terminated[:, own].copy()
        trunc = out.truncated[:, own].copy()
        ended = term | trunc
        self.done = (self.done & ~out.reset_now) | ended
        if self.autoreset and np.count_nonzero(ended):
            sim.schedule_reset(ended)
        return OwnshipStep(
            obs=out.obs[:, own].copy(), reward=out.rewards[:, own].copy(), terminated=term, truncated=trunc,
            outcome=out.outcome[:, own].copy(), los=sim.rewards.terms[:, own, _LOS] > 0, reset_now=out.reset_now,
        )
