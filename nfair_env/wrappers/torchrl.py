"""TorchRL (>= 0.15) recipe: nfair through ``torchrl.envs.PettingZooWrapper``.

The settings that work with aircraft leaving the episode at different steps:

* ``use_mask=True``: TorchRL keeps a fixed ``(N,)`` agent axis and marks finished agents in
  ``("aircraft", "mask")``; it sends actions for every possible agent, which nfair ignores
  for finished ones (``EnvConfig(strict_actions=False)``, the default).
* ``done_on_any=False``: the root ``done`` is True only when every aircraft is done (the
  default ``True`` would reset the whole env at the first arrival).
* ``group_map={"aircraft": possible_agents}``: one group, so a shared policy sees a
  ``(..., N, obs_dim)`` tensor.
* ``return_state=True`` adds nfair's global state (``state``, ``(N * 13,)``) for centralised critics.

Flows (timed scenarios, e.g. ``"flow"``): :func:`make_torchrl_env` refuses them (TorchRL's
``PettingZooWrapper`` needs every possible agent in the reset observations, and flights
enter later); the native envs run them with the *slots* as the agent axis (N = the
scenario's ``slots``). Per slot, ``("aircraft", "done" | "terminated" | "truncated")`` is
True on the step its flight ends (not sticky: a later flight in the slot starts a new
trajectory), ``("aircraft", "mask")`` is True where a flight flies and its observation is
shown, ``("aircraft", "reward")`` goes to the flights that flew the step; root ``done`` is
the episode's end (the horizon, or every flight entered and ended) and TorchRL resets then.
A new flight that takes a slot on the step its previous flight ended is shown one step later
(the slot shows the ended flight's last observation, mask False); it flies that step with
action 0 (nominal speed, level, straight) and then is controlled from its observation.

Do not combine with ``keep_finished_agents=True`` (TorchRL masks agents itself, and builds
its info spec from the reset infos).

:class:`NfairTorchRLEnv` gives the same keys as a native ``EnvBase`` over nfair's array step
``step_slots`` (no per-agent dicts; 2-5x the wrapper's throughput, README "Use with RL libraries"),
and :class:`NfairTorchRLVectorEnv` B copies over the batched simulator. Both native envs also have
``group_map`` (``{"aircraft": [agent names]}``, as TorchRL's multi-agent wrappers), ``render()``
(an ``rgb_array`` frame through :mod:`nfair_env.render`) and, with ``safety_info=True`` (the
default), per-step safety metrics under ``("aircraft", "info")`` (:data:`INFO_KEYS`), which
TorchRL's and BenchMARL's loggers pick up.
This module imports torch, tensordict and torchrl.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, PettingZooWrapper

import nfair_env
from nfair_env.rewards import TERM_INDEX
from nfair_env.sim.batch import ARRIVED, COLLISION, LEFT_WORKSPACE, OUTCOME_NAMES
from nfair_env.validation import require_seed

#: The TorchRL group holding every aircraft.
GROUP = "aircraft"

#: Per-step safety metrics under ``(GROUP, "info")``, each (..., N, 1), for the step just flown:
#: ``los`` float32 share of the step's substeps the aircraft spent in loss of separation
#: (0 for aircraft finished before the step); ``arrived`` / ``collided`` / ``left_workspace``
#: bool, the aircraft ended on this step that way; ``outcome`` int64, the
#: :data:`nfair_env.sim.batch.OUTCOME_NAMES` code of the aircraft that ended on this step
#: (1 arrived, 2 collision, 3 left the workspace, 4 truncated), 0 otherwise. All zeros at reset.
INFO_KEYS = ("los", "arrived", "collided", "left_workspace", "outcome")

_OUTCOME_CODE = {name: code for code, name in OUTCOME_NAMES.items()}


def _info_spec(shape: tuple[int, ...], device) -> Composite:
    """The ``(GROUP, "info")`` spec for agent axes ``shape`` (``(N,)`` or ``(B, N)``)."""
    flag = Categorical(2, shape + (1,), dtype=torch.bool, device=device)
    return Composite({"los": Bounded(0.0, 1.0, shape + (1,), dtype=torch.float32, device=device),
                      "arrived": flag, "collided": flag.clone(), "left_workspace": flag.clone(),
                      "outcome": Categorical(5, shape + (1,), dtype=torch.int64, device=device)},
                     shape=shape, device=device)


def _safety_info(los_substeps: np.ndarray, substeps: int, outcome: np.ndarray, device) -> TensorDict:
    """The ``(GROUP, "info")`` entries of one step.

    Args:
        los_substeps: (..., N) substeps each aircraft spent in LoS over the step (the ``los``
            reward term; 0 for aircraft that did not fly).
        substeps: substeps per env step (>= 1).
        outcome: (..., N) int outcome codes of the aircraft that ended on the step, else 0.
        device: torch device.

    Returns:
        a TensorDict with batch size ``outcome.shape`` and the :data:`INFO_KEYS` entries (..., N, 1).
    """
    t = torch.as_tensor
    oc = np.asarray(outcome, np.int64)[..., None]
    return TensorDict({"los": t((np.asarray(los_substeps, np.float32) / float(substeps))[..., None], device=device),
                       "arrived": t(oc == ARRIVED, device=device), "collided": t(oc == COLLISION, device=device),
                       "left_workspace": t(oc == LEFT_WORKSPACE, device=device), "outcome": t(oc, device=device)},
                      batch_size=oc.shape[:-1], device=device)


def _check_render_mode(mode: str) -> None:
    if mode != "rgb_array":
        raise ValueError(f"render mode must be 'rgb_array', got {mode!r}")


def make_torchrl_env(scenario: Any = "paper5", return_state: bool = True, device: str = "cpu", seed: int | None = None,
                     **kwargs: Any):
    """A TorchRL ``PettingZooWrapper`` around ``nfair_env.parallel_env(scenario, **kwargs)``.

    Args:
        scenario: registered name, JSON path or Scenario.
        return_state: add the global state under the root key ``"state"``.
        device: torch device of the tensordicts.
        seed: seed of the first reset (None: the env's default).
        kwargs: :func:`nfair_env.parallel_env` keyword arguments (``max_cycles``, EnvConfig
            fields, scenario options).

    Returns:
        the wrapper: keys ``("aircraft", "observation")`` (N, 13 + 8K), ``("aircraft", "action")``
        (N, 3), ``("aircraft", "reward" | "done" | "terminated" | "truncated" | "mask")`` (N, 1)
        or (N,), root ``done`` / ``terminated`` / ``truncated`` (1,), ``state`` (N * 13,).
    """
    if kwargs.get("keep_finished_agents"):
        raise ValueError("keep_finished_agents must be False with TorchRL (it masks finished agents itself)")
    env = nfair_env.parallel_env(scenario=scenario, **kwargs)
    if env.timed:
        raise ValueError("flows (timed scenarios) do not fit TorchRL's PettingZooWrapper, which needs every agent in "
                         "the reset observations while flights enter later: use NfairTorchRLEnv or "
                         "NfairTorchRLVectorEnv (slots as the agent axis)")
    return PettingZooWrapper(env, return_state=return_state, group_map={GROUP: list(env.possible_agents)},
                             use_mask=True, done_on_any=False, categorical_actions=False, seed=seed, device=device)


class NfairTorchRLEnv(EnvBase):
    """nfair as a native TorchRL ``EnvBase`` over the array step ``step_slots`` (no per-agent dicts).

    Same keys, shapes and episode semantics as :func:`make_torchrl_env` (the
    ``PettingZooWrapper`` recipe), without building per-agent dicts each step:
    ``("aircraft", "observation")`` (N, obs_dim) (zeros for aircraft finished before the
    step), ``("aircraft", "action")`` (N, 3) (rows of finished aircraft ignored),
    ``("aircraft", "reward")`` (N, 1) (0 once finished), ``("aircraft", "done" |
    "terminated" | "truncated")`` (N, 1) (set from the step an aircraft ends on),
    ``("aircraft", "mask")`` (N,) (still flying), root ``done`` = every aircraft done,
    root ``terminated`` / ``truncated`` = every aircraft terminated / truncated, and
    ``state`` (N * 13,) when ``return_state``, ``("aircraft", "info")`` (:data:`INFO_KEYS`,
    (N, 1) each) when ``safety_info``. Batch copies with TorchRL's ``SerialEnv`` /
    ``ParallelEnv``. ``group_map`` is ``{"aircraft": possible_agents}``; ``render()`` returns
    the current ``(H, W, 3)`` uint8 frame of :func:`nfair_env.render.render_frame` (trails
    with ``record_history=True``).

    Args:
        scenario: registered name, JSON path or Scenario.
        return_state: add the global state.
        device: torch device.
        seed: seed of the first reset.
        safety_info: add the per-step safety metrics ``("aircraft", "info")``.
        kwargs: :func:`nfair_env.parallel_env` keyword arguments.
    """

    def __init__(self, scenario: Any = "paper5", return_state: bool = True, device: str = "cpu",
                 seed: int | None = None, safety_info: bool = True, **kwargs: Any) -> None:
        if kwargs.get("keep_finished_agents"):
            raise ValueError("keep_finished_agents must be False with TorchRL (it masks finished agents itself)")
        super().__init__(device=device, batch_size=torch.Size([]))
        self.par_env = nfair_env.parallel_env(scenario=scenario, **kwargs)
        self.return_state = bool(return_state)
        self.safety_info = bool(safety_info)
        self._seed = require_seed(seed)
        pe = self.par_env
        n = pe.n_slots
        a0 = pe.possible_agents[0]
        ob = pe.observation_space(a0)
        self.n_agents = n
        self.group_map = {GROUP: list(pe.possible_agents)}
        obs_spec = Composite(
            {GROUP: Composite(
                {"observation": Bounded(float(ob.low.min()), float(ob.high.max()), (n, ob.shape[0]),
                                        dtype=torch.float32, device=self.device),
                 "mask": Categorical(2, (n,), dtype=torch.bool, device=self.device)},
                shape=(n,), device=self.device)},
            device=self.device,
        )
        if self.safety_info:
            obs_spec[GROUP]["info"] = _info_spec((n,), self.device)
        if self.return_state:
            ss = pe.state_space
            obs_spec["state"] = Bounded(torch.as_tensor(ss.low), torch.as_tensor(ss.high), ss.shape,
                                        dtype=torch.float32, device=self.device)
        self.observation_spec = obs_spec
        self.action_spec = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, (n, 3), dtype=torch.float32, device=self.device)},
                              shape=(n,), device=self.device)},
            device=self.device,
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((n, 1), dtype=torch.float32, device=self.device)},
                              shape=(n,), device=self.device)},
            device=self.device,
        )
        flag = {k: Categorical(2, (n, 1), dtype=torch.bool, device=self.device)
                for k in ("done", "terminated", "truncated")}
        self.done_spec = Composite(
            {**{k: Categorical(2, (1,), dtype=torch.bool, device=self.device)
                for k in ("done", "terminated", "truncated")},
             GROUP: Composite(flag, shape=(n,), device=self.device)},
            device=self.device,
        )
        self._term = np.zeros(n, bool)
        self._trunc = np.zeros(n, bool)
        self.timed = pe.timed
        self._mask = np.zeros(n, bool)  # flows: slots shown as flying (module docstring)

    def _out(self, obs: np.ndarray, active: np.ndarray) -> dict:
        t = torch.as_tensor
        out = {GROUP: {"observation": t(obs, device=self.device), "mask": t(active, device=self.device),
                       "done": t((self._term | self._trunc)[:, None], device=self.device),
                       "terminated": t(self._term[:, None].copy(), device=self.device),
                       "truncated": t(self._trunc[:, None].copy(), device=self.device)}}
        ended = self._term | self._trunc
        out["done"] = t([bool(ended.all())], device=self.device)
        out["terminated"] = t([bool(self._term.all())], device=self.device)
        out["truncated"] = t([bool(self._trunc.all())], device=self.device)
        if self.return_state:
            out["state"] = t(self.par_env.state(), device=self.device)
        return out

    def _reset(self, tensordict=None, **kwargs):
        self.par_env.reset(seed=self._seed)
        self._seed = None
        self._term[:] = False
        self._trunc[:] = False
        obs = self.par_env.observe_slots()
        if self.timed:
            self._mask = self.par_env.sim.traffic.active[0].copy()
            return self._td(self._flow_out(obs * self._mask[:, None], self._mask, False))
        active = np.ones(self.n_agents, bool)
        out = self._out(obs, active)
        if self.safety_info:
            zero = np.zeros(self.n_agents)
            out[GROUP]["info"] = _safety_info(zero, 1, zero, self.device)
        return self._td(out)

    def _flow_out(self, obs: np.ndarray, mask: np.ndarray, over: bool, los: np.ndarray | None = None,
                  outcome: np.ndarray | None = None) -> dict:
        """Flows: per-slot flags of this step only, root flags from the episode's end."""
        t, dev = torch.as_tensor, self.device
        term, trunc = self._term, self._trunc
        out = {GROUP: {"observation": t(obs.astype(np.float32), device=dev), "mask": t(mask.copy(), device=dev),
                       "done": t((term | trunc)[:, None].copy(), device=dev),
                       "terminated": t(term[:, None].copy(), device=dev),
                       "truncated": t(trunc[:, None].copy(), device=dev)}}
        out["done"] = t([bool(over)], device=dev)
        out["terminated"] = t([bool(over and not trunc.any())], device=dev)
        out["truncated"] = t([bool(over and trunc.any())], device=dev)
        if self.safety_info:
            zero = np.zeros(self.n_agents)
            out[GROUP]["info"] = _safety_info(zero if los is None else los, self.par_env.config.substeps,
                                              zero if outcome is None else outcome, dev)
        if self.return_state:
            out["state"] = t(self.par_env.state(), device=dev)
        return out

    def _td(self, out: dict) -> TensorDict:
        out[GROUP] = TensorDict(out[GROUP], batch_size=(self.n_agents,), device=self.device)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def render(self, mode: str = "rgb_array") -> np.ndarray:
        """The current traffic as an ``(H, W, 3)`` uint8 frame (``EnvConfig.render_size``).

        Args:
            mode: "rgb_array" (the only mode).
        """
        from nfair_env.render import render_frame

        _check_render_mode(mode)
        self.par_env._require_reset()
        return render_frame(self.par_env)

    def _step(self, tensordict):
        act = tensordict.get((GROUP, "action")).detach().cpu().numpy().astype(np.float64)
        pe = self.par_env
        if self.timed:
            return self._flow_step(act)
        was = ~(self._term | self._trunc)  # flying before the step
        act[~was] = 0.0  # rows of finished aircraft are ignored (may be anything)
        obs, rew, term, trunc, infos = pe.step_slots(act)
        self._term |= term
        self._trunc |= trunc
        obs = obs * was[:, None]
        out = self._out(obs.astype(np.float32), ~(self._term | self._trunc))
        out[GROUP]["reward"] = torch.as_tensor((rew * was)[:, None], dtype=torch.float32, device=self.device)
        if self.safety_info:
            outcome = np.zeros(self.n_agents, np.int64)
            for i, inf in infos.items():  # bounded: the slots that ended on this step
                outcome[i] = _OUTCOME_CODE[inf["outcome"]]
            out[GROUP]["info"] = _safety_info(pe.sim.rewards.terms[0, :, TERM_INDEX["los"]], pe.config.substeps,
                                              outcome, self.device)
        return self._td(out)

    def _flow_step(self, act: np.ndarray):
        pe = self.par_env
        was = self._mask  # slots whose flight the policy saw
        act[~was] = 0.0
        obs, rew, term, trunc, infos = pe.step_slots(act)
        ended = term | trunc
        active = pe.sim.traffic.active[0]
        step = pe.last_step
        last = obs if step is None else step.last_obs()[0]
        obs = np.where(ended[:, None], last, obs * active[:, None])
        self._term, self._trunc = term.copy(), trunc.copy()
        self._mask = active & ~ended  # a slot reused on the step it ended is shown next step
        los, outcome = None, None
        if self.safety_info:
            outcome = np.zeros(self.n_agents, np.int64)
            for i, inf in infos.items():  # bounded: the slots that ended on this step
                outcome[i] = _OUTCOME_CODE[inf["outcome"]]
            los = pe.sim.rewards.terms[0, :, TERM_INDEX["los"]]
        out = self._flow_out(obs, self._mask, pe.episode_over, los, outcome)
        out[GROUP]["reward"] = torch.as_tensor((rew * was)[:, None], dtype=torch.float32, device=self.device)
        return self._td(out)

    def _set_seed(self, seed: int | None):
        self._seed = require_seed(seed)
        return seed


class NfairTorchRLVectorEnv(EnvBase):
    """B copies of nfair as one batched TorchRL ``EnvBase`` (``batch_size=(B,)``) over the batched simulator.

    The keys of :class:`NfairTorchRLEnv` with a leading copy axis: ``("aircraft",
    "observation")`` (B, N, obs_dim), ``("aircraft", "action")`` (B, N, 3),
    ``("aircraft", "reward" | "done" | "terminated" | "truncated")`` (B, N, 1),
    ``("aircraft", "mask")`` (B, N), root ``done`` / ``terminated`` / ``truncated`` (B, 1) and
    ``state`` (B, N * 13), ``("aircraft", "info")`` (:data:`INFO_KEYS`, (B, N, 1) each) with
    ``safety_info``. ``group_map`` is ``{"aircraft": ["aircraft_0", ...]}``; ``render(copy=b)``
    draws copy b (trails with ``record_history=True``).
    One step is one :class:`nfair_env.sim.Simulator` step of every copy
    (no per-copy loop, no per-agent dicts). TorchRL resets the copies whose root ``done`` is
    set (``"_reset"`` mask), and only those; copy b of a batch first reset with seed s is
    seeded ``s + b`` (Gymnasium's convention), so it flies the episodes of
    ``NfairTorchRLEnv(..., seed=s + b)`` under the same actions.

    Args:
        scenario: registered name, JSON path or Scenario.
        num_envs: B >= 1.
        return_state: add the global state.
        device: torch device.
        seed: seed of the first reset.
        safety_info: add the per-step safety metrics ``("aircraft", "info")``.
        kwargs: EnvConfig fields (``max_cycles`` too) and scenario options.
    """

    def __init__(self, scenario: Any = "paper5", num_envs: int = 1, return_state: bool = True, device: str = "cpu",
                 seed: int | None = None, safety_info: bool = True, **kwargs: Any) -> None:
        if kwargs.get("keep_finished_agents"):
            raise ValueError("keep_finished_agents must be False with TorchRL (it masks finished agents itself)")
        if "max_cycles" in kwargs:
            if "max_steps" in kwargs:
                raise ValueError("give either max_cycles or max_steps (the same limit), not both")
            kwargs["max_steps"] = kwargs.pop("max_cycles")
        self.venv = nfair_env.vector_env(scenario, num_envs=num_envs, autoreset_mode="disabled", **kwargs)
        b, n = self.venv.num_envs, self.venv.n_aircraft
        super().__init__(device=device, batch_size=torch.Size([b]))
        self.return_state = bool(return_state)
        self.safety_info = bool(safety_info)
        self._seed = require_seed(seed)
        self.n_agents = n
        self.group_map = {GROUP: [f"aircraft_{i}" for i in range(n)]}
        self._views: dict[int, Any] = {}
        ob = self.venv.single_observation_space
        dev = self.device
        obs_spec = Composite(
            {GROUP: Composite(
                {"observation": Bounded(float(ob.low.min()), float(ob.high.max()), (b, n, ob.shape[0]),
                                        dtype=torch.float32, device=dev),
                 "mask": Categorical(2, (b, n), dtype=torch.bool, device=dev)},
                shape=(b, n), device=dev)},
            shape=(b,), device=dev,
        )
        if self.safety_info:
            obs_spec[GROUP]["info"] = _info_spec((b, n), dev)
        if self.return_state:
            ss = self.venv.single_state_space
            obs_spec["state"] = Bounded(torch.as_tensor(ss.low).expand(b, -1), torch.as_tensor(ss.high).expand(b, -1),
                                        (b,) + ss.shape, dtype=torch.float32, device=dev)
        self.observation_spec = obs_spec
        self.action_spec = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, (b, n, 3), dtype=torch.float32, device=dev)},
                              shape=(b, n), device=dev)},
            shape=(b,), device=dev,
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((b, n, 1), dtype=torch.float32, device=dev)},
                              shape=(b, n), device=dev)},
            shape=(b,), device=dev,
        )
        flag = {k: Categorical(2, (b, n, 1), dtype=torch.bool, device=dev) for k in ("done", "terminated", "truncated")}
        self.done_spec = Composite(
            {**{k: Categorical(2, (b, 1), dtype=torch.bool, device=dev) for k in ("done", "terminated", "truncated")},
             GROUP: Composite(flag, shape=(b, n), device=dev)},
            shape=(b,), device=dev,
        )
        self._term = np.zeros((b, n), bool)
        self._trunc = np.zeros((b, n), bool)
        self._was_reset = False
        self.timed = self.venv.sim.timed
        self._mask = np.zeros((b, n), bool)  # flows: slots shown as flying (module docstring)
        self._over = np.zeros(b, bool)

    def _out(self, obs: np.ndarray, los: np.ndarray | None = None, outcome: np.ndarray | None = None) -> TensorDict:
        t = torch.as_tensor
        dev = self.device
        term, trunc = self._term, self._trunc
        ended = term | trunc
        b, n = term.shape
        if self.timed:
            return self._flow_out(obs, los, outcome)
        group = TensorDict({"observation": t(obs, device=dev), "mask": t(~ended, device=dev),
                            "done": t(ended[..., None].copy(), device=dev),
                            "terminated": t(term[..., None].copy(), device=dev),
                            "truncated": t(trunc[..., None].copy(), device=dev)}, batch_size=(b, n), device=dev)
        self._add_safety_info(group, los, outcome)
        out = {GROUP: group, "done": t(ended.all(axis=1, keepdims=True), device=dev),
               "terminated": t(term.all(axis=1, keepdims=True), device=dev),
               "truncated": t(trunc.all(axis=1, keepdims=True), device=dev)}
        if self.return_state:
            out["state"] = t(self.venv.state(), device=dev)
        return TensorDict(out, batch_size=self.batch_size, device=dev)

    def _reset(self, tensordict=None, **kwargs):
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(-1).cpu().numpy().astype(bool)
        if not self._was_reset or mask is None or mask.all():
            copies = None
            self._term[:] = False
            self._trunc[:] = False
        else:
            copies = np.flatnonzero(mask)
            self._term[copies] = False
            self._trunc[copies] = False
        seed = self._seed if copies is None else None
        self.venv.reset(seed=seed, options=None if copies is None else {"copies": copies})
        self._seed = None
        self._was_reset = True
        obs = self.venv.sim.observe()
        if self.timed:
            rows = slice(None) if copies is None else copies
            self._mask[rows] = self.venv.sim.traffic.active[rows]
            self._over[rows] = False
            obs = obs * self._mask[..., None]
        return self._out(obs)

    def _add_safety_info(self, group: TensorDict, los: np.ndarray | None, outcome: np.ndarray | None) -> None:
        """Put the step's safety infos (LoS share, outcome flags; zeros without a step) into ``group``."""
        if self.safety_info:
            zero = np.zeros(self._term.shape)
            group["info"] = _safety_info(zero if los is None else los, self.venv.config.substeps,
                                         zero if outcome is None else outcome, self.device)

    def _flow_out(self, obs: np.ndarray, los: np.ndarray | None = None,
                  outcome: np.ndarray | None = None) -> TensorDict:
        """Flows: per-slot flags of this step only, root flags from each copy's episode end."""
        t, dev = torch.as_tensor, self.device
        term, trunc, over = self._term, self._trunc, self._over[:, None]
        b, n = term.shape
        group = TensorDict({"observation": t(obs.astype(np.float32), device=dev),
                            "mask": t(self._mask.copy(), device=dev),
                            "done": t((term | trunc)[..., None].copy(), device=dev),
                            "terminated": t(term[..., None].copy(), device=dev),
                            "truncated": t(trunc[..., None].copy(), device=dev)}, batch_size=(b, n), device=dev)
        self._add_safety_info(group, los, outcome)
        out = {GROUP: group, "done": t(over.copy(), device=dev),
               "terminated": t(over & ~trunc.any(axis=1, keepdims=True), device=dev),
               "truncated": t(over & trunc.any(axis=1, keepdims=True), device=dev)}
        if self.return_state:
            out["state"] = t(self.venv.state(), device=dev)
        return TensorDict(out, batch_size=self.batch_size, device=dev)

    def _step(self, tensordict):
        act = tensordict.get((GROUP, "action")).detach().cpu().numpy().astype(np.float64)
        if self.timed:
            return self._flow_step(act)
        was = ~(self._term | self._trunc)  # flying before the step
        act[~was] = 0.0  # rows of finished aircraft are ignored (may be anything)
        obs, rew, term, trunc, infos = self.venv.step(act)
        self._term |= term
        self._trunc |= trunc
        obs = obs * was[..., None]
        los = self.venv.sim.rewards.terms[..., TERM_INDEX["los"]] if self.safety_info else None
        out = self._out(obs, los, infos["outcome"])
        out.set((GROUP, "reward"), torch.as_tensor((rew * was)[..., None], dtype=torch.float32, device=self.device))
        return out

    def _set_seed(self, seed: int | None):
        self._seed = require_seed(seed)
        return seed

    def _flow_step(self, act: np.ndarray):
        was = self._mask  # slots whose flight the policy saw
        act[~was] = 0.0
        obs, rew, term, trunc, info = self.venv.step(act)
        ended = term | trunc
        active = self.venv.sim.traffic.active
        if "slot_final_obs" in info:
            obs = np.where(ended[..., None], info["slot_final_obs"], obs * active[..., None])
        else:
            obs = obs * active[..., None]
        self._term, self._trunc = term.copy(), trunc.copy()
        self._mask = active & ~ended  # a slot reused on the step it ended is shown next step
        self._over = self._over | info["episode_over"]
        los = self.venv.sim.rewards.terms[..., TERM_INDEX["los"]] if self.safety_info else None
        out = self._out(obs, los, info["outcome"])
        out.set((GROUP, "reward"), torch.as_tensor((rew * was)[..., None], dtype=torch.float32, device=self.device))
        return out

    def render(self, mode: str = "rgb_array", copy: int = 0) -> np.ndarray:
        """Copy ``copy``'s current traffic as an ``(H, W, 3)`` uint8 frame (``EnvConfig.render_size``).

        Args:
            mode: "rgb_array" (the only mode).
            copy: the copy to draw, in [0, B).
        """
        from nfair_env.render import render_frame
        from nfair_env.sim.view import CopyView

        _check_render_mode(mode)
        if not 0 <= int(copy) < self.venv.num_envs:
            raise ValueError(f"copy must lie in [0, {self.venv.num_envs}), got {copy!r}")
        self.venv.sim.require_reset()
        view = self._views.setdefault(int(copy), CopyView(self.venv.sim, int(copy)))  # one Figure cache per copy
        return render_frame(view)
