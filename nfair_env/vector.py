"""The public batched API: B copies x N aircraft as arrays in and out.

>>> import numpy as np, nfair_env
>>> venv = nfair_env.vector_env("random_atc", num_envs=64, n_aircraft=5)
>>> obs, infos = venv.reset(seed=0)                 # (64, 5, obs_dim) float32
>>> obs, rew, term, trunc, infos = venv.step(np.zeros((64, 5, 3), np.float32))

It follows Gymnasium's vector-env conventions (``reset(seed=)`` seeds copy b with
``seed + b``; ``autoreset_mode`` "next_step" by default, or "same_step" / "disabled"), with a
second axis for the aircraft slots. It is a thin view of :class:`nfair_env.sim.Simulator`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces

from .config import EnvConfig
from .metrics import EpisodeMetrics
from .scenarios import Scenario
from .sim.batch import AUTORESET_MODES, OUTCOME_NAMES, Simulator
from .sim.state import ScenarioBatch, Traffic


class NfairVectorEnv:
    """B copies of the nfair environment stepped together (arrays (B, N, ...) in and out).

    Spaces: ``single_observation_space`` / ``single_action_space`` are one aircraft's
    (as the PettingZoo env's); ``observation_space`` is ``Box(B, N, obs_dim)``,
    ``action_space`` is ``Box(-1, 1, (B, N, 3))``.

    :meth:`step` takes actions (B, N, 3) (finite; values outside [-1, 1] are clipped; rows of
    slots that are not flying are ignored) and returns
    ``obs (B, N, obs_dim) float32, rewards (B, N) float32, terminated (B, N), truncated (B, N), infos``.
    ``terminated``/``truncated`` are True only on the step a slot ends; a copy's episode ends
    when its last aircraft ends. ``active`` (B, N) tells which slots fly now.

    ``infos`` (a dict of arrays, as Gymnasium's vector envs):

    * ``"outcome"``: (B, N) int8 code of the slots that ended on this step (0 otherwise;
      :data:`OUTCOME_CODES`).
    * ``"episode_over"``: (B,) bool, copies whose episode ended on this step.
    * ``"reset"``: (B,) bool, copies reset during this step (autoreset).
    * ``"episode_metrics"``: {copy: dict} (:class:`~nfair_env.metrics.EpisodeMetrics`) of
      the copies that ended on this step.
    * ``"final_obs"`` / ``"_final_obs"``: in ``same_step`` mode, the last (B, N, obs_dim)
      observation of the copies that ended, and the (B,) mask of those copies.

    **Flows** (timed scenarios, e.g. ``vector_env("flow", ...)``): the B x N rows are
    *slots*, and each flight flown in a slot is one slot-episode. A slot whose flight ends
    reports ``terminated``/``truncated`` on that step; a new flight entering a slot starts a
    new slot-episode there (its first observation is the slot's row of ``obs``, on the step
    it enters: slot-level autoreset is "same step"). A new flight may take a slot freed on
    the same step, so the ended flight's last observation comes separately. Extra infos:

    * ``"flight"``: (B, N) int64, the flight in each slot now (-1: empty);
    * ``"entered"``: (B, N) bool, slots a new flight entered on this step (not at a copy's reset);
    * ``"ended_flight"``: (B, N) int64, the flight that ended in each slot on this step (-1);
    * ``"slot_final_obs"`` / ``"_slot_final_obs"``: when any slot ended, (B, N, obs_dim)
      whose rows at the (B, N) mask ``_slot_final_obs`` are the ended flights' last observations.

    The copy's episode (the demand) ends at its horizon or once every flight has entered and
    ended (``"episode_over"``), and autoresets as above. This replaces respawning as the way
    to fly continuous traffic: the traffic is the seeded demand, so every policy meets the
    same flights and the flow metrics (``EpisodeMetrics.flow``) stay meaningful.

    Args:
        scenario: a registered name, a JSON file or a :class:`Scenario`.
        num_envs: B >= 1.
        config: an :class:`EnvConfig` (or give its fields as keyword arguments).
        autoreset_mode: "next_step" (default), "same_step" or "disabled".
        kwargs: EnvConfig fields and scenario options (e.g. ``n_aircraft``).
    """

    metadata = {"name": "nfair_vector_v0", "autoreset_mode": "next_step"}

    def __init__(self, scenario: str | Scenario = "paper5", num_envs: int = 1, config: EnvConfig | None = None,
                 autoreset_mode: str = "next_step", scenario_options: dict[str, Any] | None = None) -> None:
        self.sim = Simulator(scenario, num_envs, config, scenario_options, autoreset_mode=autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode}
        self.num_envs = self.sim.num_envs
        self.n_aircraft = self.sim.n_aircraft
        self.config = self.sim.config
        clip = float(self.config.obs_clip)
        self.single_observation_space = spaces.Box(-clip, clip, (self.sim.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        b, n = self.num_envs, self.n_aircraft
        self.observation_space = spaces.Box(-clip, clip, (b, n, self.sim.obs_dim), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (b, n, 3), np.float32)
        from .global_state import state_space

        self.single_state_space = state_space(n)

    # ------------------------------------------------------------------ state
    @property
    def traffic(self) -> Traffic:
        """The live batched :class:`Traffic` (B, N, ...); read it, do not write it."""
        self.sim.require_reset()
        return self.sim.traffic

    @property
    def scenarios(self) -> ScenarioBatch:
        """The :class:`ScenarioBatch` of the copies' current episodes."""
        return self.sim.scenarios

    @property
    def active(self) -> np.ndarray:
        """(B, N) bool: the slots flying now (a copy's rows for the new episode after an autoreset)."""
        self.sim.require_reset()
        return self.sim.traffic.active.copy()

    def state(self) -> np.ndarray:
        """(B, N * 13) float32 global state of every copy (layout: :mod:`nfair_env.global_state`)."""
        from .global_state import global_state_from

        self.sim.require_reset()
        return global_state_from(self.sim.traffic, self.sim.scenarios)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Reset every copy (copy b seeded ``seed + b``, or ``seed[b]``); -> (obs (B, N, obs_dim), infos)."""
        copies = None if options is None else options.get("copies")
        obs = self.sim.reset(seed=seed, copies=copies)
        return obs, {}

    def step(self, actions: np.ndarray):
        """Step every copy; see the class docstring for what comes back."""
        out = self.sim.step(actions)
        infos: dict[str, Any] = {
            "outcome": out.outcome, "episode_over": out.episode_over, "reset": out.reset_now,
            "episode_metrics": {b: m.to_dict() for b, m in out.episode_metrics.items()},
        }
        if out.final_obs is not None:
            infos["final_obs"] = out.final_obs
            infos["_final_obs"] = out.episode_over
        if self.sim.timed:
            infos.update(flight_infos(self.sim, out))
        return out.obs, out.rewards.astype(np.float32), out.terminated, out.truncated, infos

    def episode_metrics(self, b: int = 0) -> EpisodeMetrics | None:
        """The last finished episode of copy ``b`` (None before its first episode ends)."""
        if not 0 <= int(b) < self.num_envs:
            raise ValueError(f"copy index must lie in [0, {self.num_envs}), got {b!r}")
        return self.sim.last_episode_metrics[int(b)]

    def current_metrics(self, b: int = 0) -> EpisodeMetrics:
        """Copy ``b``'s running episode scored so far."""
        return self.sim.episode_metrics(int(b))

    def close(self) -> None:
        """Nothing to release (no rendering); present for the vector-env protocol."""

    def __repr__(self) -> str:
        return (f"NfairVectorEnv({self.sim.scenario_spec!r}, num_envs={self.num_envs}, "
                f"n_aircraft={self.n_aircraft}, autoreset_mode={self.sim.autoreset_mode!r})")


def flight_infos(sim: Simulator, out: Any) -> dict[str, np.ndarray]:
    """The flow infos of one step (:class:`NfairVectorEnv`'s docstring) from its ``StepOutput``."""
    tr, log = sim.traffic, sim.flight_log
    if log is None:
        raise ValueError("flight infos need timed traffic (a flow)")
    now = np.stack([log.slot_flights(b) for b in range(sim.num_envs)])
    now = np.where(tr.active, now, -1)
    ended = out.outcome > 0
    infos: dict[str, Any] = {
        "flight": now,
        "entered": tr.active & (tr.age == 0) & ~out.reset_now[:, None],
        "ended_flight": np.where(ended, out.flight, -1),
    }
    if ended.any():
        infos["slot_final_obs"] = out.last_obs()
        infos["_slot_final_obs"] = ended
    return infos


#: ``infos["outcome"]`` codes.
OUTCOME_CODES = dict(OUTCOME_NAMES)

__all__ = ["AUTORESET_MODES", "NfairVectorEnv", "OUTCOME_CODES"]
