"""Residual policies on top of a reference controller (the seed paper's NF controller).

Executed action (per aircraft, in the env's action box)::

    a_exec = clip(a_ref + scale * r, -1, 1)

where ``a_ref`` is the reference policy's action for the same aircraft in the same state
(``policy.act(env)`` on each env copy at every step, turned into an (N, 3) array with
``env.agent_index``; slots that are not live get zeros) and ``r in [-1, 1]^3`` is the learned
residual (the SB3 policy's action).

Choices (documented defaults):

* **scale** (default 0.3): the largest deviation from the reference per action component,
  in action units. The action map is linear per half-range, so 0.3 lets the residual move
  the turn rate by 0.3 omega_max, the flight-path angle by 0.3 of the climb/descent limit and
  the speed by 0.3 of the half range around u_d. Small enough that a random residual cannot
  undo the reference's manoeuvres, large enough to matter; ``scale=1`` covers the whole box.
* **residual input**: the same env observation as a plain learned policy; with
  ``obs_includes_nf_action=True`` (default) the reference's (N, 3) action is appended, so the
  observation Box grows by 3 (bounds [-1, 1]). The residual can then condition on what the
  reference is about to do. Terminal observations (for SB3's timeout bootstrap) carry the
  reference action applied during the last step (the slot is no longer live, so the
  reference cannot act on it any more); dead slots carry zeros.
* **start near zero**: :func:`init_residual_model` sets the action-mean layer's weights and
  bias to 0 and the log standard deviation to ``log_std`` (default -1.5, std 0.22, i.e. a
  perturbation of at most ~0.07 action units at scale 0.3), so training starts from the
  reference controller itself. For SAC the log-std layer gets zero weights and bias
  ``log_std``, and the warm-up random actions are disabled (``learning_starts = 0``) by
  :mod:`training.train`.
* **safety filter** (optional, off by default): the residual is dropped and the pure
  reference action executed for an aircraft (a) that sees a neighbour with normalised
  separation s_ij < ``safety_sep`` (observation feature 6 of each neighbour), and/or (b) with
  ``safety_case2=True``, that the NF controller reports in the second case of its speed law
  (5a) (``NFPolicy.last.case2``: the neighbours drive Phi up and the NF raises |u| to keep
  dPhi/dt < 0). Inside those zones the NF's decrease condition is untouched; outside them
  the residual is free. (b) needs a reference exposing ``last.case2`` (``NFPolicy`` does);
  other references only get (a).

Reference-policy state: the reference gets ``policy.reset(env)`` after every reset of its
env copy. After a respawn it gets ``policy.on_respawn(env, slots)`` when it has that method,
otherwise ``policy.reset(env)`` (the NF controller keeps previous neighbour velocities;
a reset just restarts that memory).
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

import numpy as np
from gymnasium import spaces

from .vec_env import SlotHook

#: Default residual scale (action units).
DEFAULT_SCALE = 0.3
#: Default initial log standard deviation of the residual's Gaussian.
DEFAULT_LOG_STD = -1.5

PolicyFactory = Callable[[], Any]


# ---------------------------------------------------------------------- reference policies
def make_reference_policy(spec: str = "auto", **kwargs: Any):
    """Build the reference policy named by ``spec``.

    Args:
        spec: a name of :data:`baselines.registry.REFERENCE_POLICIES` ("nf", "nf-aircraft",
            "mvp", ...), ``"auto"`` (NF if available, else direct), or
            ``"package.module:ClassName"`` (any :class:`baselines.base.Policy` class).
        kwargs: passed to a ``module:Class`` (registered names take none).

    Raises:
        ImportError: the policy's module is not available.
    """
    return _resolve_reference(spec)(**kwargs)


def resolve_reference_spec(spec: str = "auto") -> str:
    """The concrete spec ("nf", "direct" or "module:Class") that ``spec`` resolves to."""
    if spec != "auto":
        return spec
    for name in ("nf", "direct"):
        try:
            _resolve_reference(name)
            return name
        except ImportError:
            continue
    raise ImportError("no reference policy available: neither baselines.nf.NFPolicy nor "
                      "baselines.direct.DirectPolicy can be imported")


def _resolve_reference(spec: str):
    """A zero-argument factory of the reference ``spec`` (a registered name or ``module:Class``)."""
    from baselines.registry import REFERENCE_NAMES, REFERENCE_POLICIES

    spec = resolve_reference_spec(spec)
    if spec in REFERENCE_POLICIES:
        return REFERENCE_POLICIES[spec][0]
    target = spec
    if ":" not in target:
        raise ValueError(f"reference policy must be 'auto', one of {', '.join(REFERENCE_NAMES)} or "
                         f"'module:Class', got {spec!r}")
    mod_name, cls_name = target.split(":", 1)
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ImportError(f"reference policy {spec!r}: cannot import {mod_name} ({exc})") from exc
    try:
        return getattr(mod, cls_name)
    except AttributeError:
        raise ImportError(f"reference policy {spec!r}: {mod_name} has no {cls_name}") from None


def reference_actions(policy: Any, env: Any) -> np.ndarray:
    """``policy.act(env)`` as an (N_slots, 3) float64 array (zeros for slots that are not live)."""
    out = np.zeros((env.n_slots, 3))
    for agent, action in policy.act(env).items():
        out[env.agent_index(agent)] = action
    return np.clip(out, -1.0, 1.0)


def is_batched(policy: Any) -> bool:
    """True for policies whose ``controls(traffic, scenarios)`` takes the whole batch (``batched = True``)."""
    return bool(getattr(policy, "batched", False))


def batch_reference_actions(policy: Any, sim: Any) -> np.ndarray:
    """(B, N, 3) actions of a batched policy for every copy of ``sim`` (zeros where not flying)."""
    from nfair_env.dynamics import flying_actions

    tr = sim.traffic
    return flying_actions(policy.controls(tr, sim.scenarios), sim.scenarios.limits, tr.active).astype(np.float64)


# ---------------------------------------------------------------------- composition
def safety_mask(obs: np.ndarray, safety_sep: float | None) -> np.ndarray:
    """(M,) bool: rows of base observations (M, 13 + 8K) with a neighbour at s_ij < safety_sep."""
    from nfair_env.observations import NEIGHBOUR_DIM, OWN_DIM

    obs = np.asarray(obs)
    m = obs.shape[0]
    if safety_sep is None:
        return np.zeros(m, bool)
    k = (obs.shape[1] - OWN_DIM) // NEIGHBOUR_DIM
    if k <= 0:
        return np.zeros(m, bool)
    nb = obs[:, OWN_DIM:OWN_DIM + k * NEIGHBOUR_DIM].reshape(m, k, NEIGHBOUR_DIM)
    return np.any((nb[..., 7] > 0.5) & (nb[..., 6] < safety_sep), axis=1)


def case2_mask(policy: Any, env: Any) -> np.ndarray:
    """(N_slots,) bool: slots the reference reported in case 2 of (5a) at its last ``act``.

    Reads ``policy.last.case2`` (per live aircraft, slot order) of :class:`NFPolicy`; all
    False for references without it. Call right after ``policy.act(env)``.
    """
    out = np.zeros(env.n_slots, bool)
    last = getattr(policy, "last", None)
    flags = getattr(last, "case2", None)
    if flags is None:
        return out
    live = np.sort(np.array([env.agent_index(a) for a in env.agents], dtype=int))
    flags = np.asarray(flags, bool)
    if flags.shape == live.shape:
        out[live] = flags
    return out


def override_mask(policy: Any, env: Any, base_obs: np.ndarray, safety_sep: float | None,
                  safety_case2: bool) -> np.ndarray | None:
    """The safety filter's (N_slots,) mask (None when the filter is off); after ``policy.act``."""
    if safety_sep is None and not safety_case2:
        return None
    mask = safety_mask(base_obs, safety_sep)
    if safety_case2:
        mask |= case2_mask(policy, env)
    return mask


def compose_actions(
    reference: np.ndarray, residual: np.ndarray, scale: float, override: np.ndarray | None = None
) -> np.ndarray:
    """``clip(reference + scale * clip(residual, -1, 1), -1, 1)``; rows in ``override`` keep ``reference``.

    Args:
        reference: (M, 3) reference actions. residual: (M, 3) learned residuals.
        scale: residual scale. override: optional (M,) bool (safety filter).
    """
    ref = np.asarray(reference, dtype=np.float64)
    out = np.clip(ref + scale * np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0), -1.0, 1.0)
    if override is not None and np.any(override):
        out[override] = ref[override]
    return out


def extend_observation_space(base: spaces.Box) -> spaces.Box:
    """The base Box with 3 more entries in [-1, 1] (the reference action)."""
    low = np.concatenate([base.low, -np.ones(3, np.float32)]).astype(np.float32)
    high = np.concatenate([base.high, np.ones(3, np.float32)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class ResidualHook(SlotHook):
    """:class:`~training.vec_env.SlotHook` that turns SB3 actions into residuals on a reference.

    A batched reference (``policy.batched``, e.g. the NF controller and the direct policy)
    is one policy computing the whole batch in one call; any other :class:`Policy` gets one
    instance per copy, acting on a :class:`~nfair_env.sim.CopyView`. The reference action
    is computed once per state, when the observation of that state is produced, cached, and
    used both as the observation extension and as the base of the next executed action.

    Args:
        policy_factory: ``() -> Policy`` (e.g. ``lambda: make_reference_policy("nf")``).
        scale: residual scale.
        obs_includes_nf_action: append the reference action to the observation.
        safety_sep: optional safety-filter threshold (normalised separation), None = off.
        safety_case2: safety filter on the NF's case-2 flag.

    Attributes:
        policies: the reference policies (one if batched, else one per copy).
        ref: (B, N, 3) the cached reference actions of the current state.
        override: (B, N) bool safety-filter mask of the current state, or None (filter off).
    """

    def __init__(self, policy_factory: PolicyFactory, scale: float = DEFAULT_SCALE,
                 obs_includes_nf_action: bool = True, safety_sep: float | None = None,
                 safety_case2: bool = False) -> None:
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be finite and > 0, got {scale!r}")
        if safety_sep is not None and not safety_sep > 0:
            raise ValueError(f"safety_sep must be None or > 0, got {safety_sep!r}")
        self.policy_factory = policy_factory
        self.scale = float(scale)
        self.obs_includes_nf_action = bool(obs_includes_nf_action)
        self.safety_sep = safety_sep
        self.safety_case2 = bool(safety_case2)
        self.policies: list[Any] = []
        self.batched = False
        self.views: list[Any] = []
        self.ref = np.zeros((0, 0, 3))
        self.override: np.ndarray | None = None
        self.n_overridden = 0  #: actions replaced by the safety filter so far

    def observation_space(self, base: spaces.Box) -> spaces.Box:
        return extend_observation_space(base) if self.obs_includes_nf_action else base

    def setup(self, sim: Any) -> None:
        from nfair_env.sim import CopyView

        first = self.policy_factory()
        self.batched = is_batched(first)
        self.policies = [first] if self.batched else [first] + [self.policy_factory() for _ in range(sim.num_envs - 1)]
        self.views = [CopyView(sim, k) for k in range(sim.num_envs)]
        self.ref = np.zeros((sim.num_envs, sim.n_aircraft, 3))

    def on_reset(self, sim: Any, copies: np.ndarray) -> None:
        if not self.batched:  # batched policies follow resets through traffic.age / scenario_id
            for k in np.asarray(copies).tolist():
                self.policies[k].reset(self.views[k])

    def on_respawn(self, sim: Any, mask: np.ndarray) -> None:
        if self.batched:
            return
        for k in np.flatnonzero(mask.any(axis=1)).tolist():
            pol = self.policies[k]
            if hasattr(pol, "on_respawn"):
                pol.on_respawn(self.views[k], np.flatnonzero(mask[k]))
            else:
                pol.reset(self.views[k])

    def observe(self, sim: Any, obs: np.ndarray) -> np.ndarray:
        b, n = obs.shape[:2]
        if self.batched:
            pol = self.policies[0]
            self.ref = batch_reference_actions(pol, sim)
            if self.safety_sep is not None or self.safety_case2:
                mask = safety_mask(obs.reshape(b * n, -1), self.safety_sep).reshape(b, n)
                if self.safety_case2:
                    flags = getattr(getattr(pol, "last", None), "case2", None)
                    if flags is not None and np.shape(flags) == (b, n):
                        mask |= np.asarray(flags, bool)
                self.override = mask
        else:
            ref = np.zeros((b, n, 3))
            masks = []
            for k in range(b):  # non-batched references only: one policy per copy
                pol, view = self.policies[k], self.views[k]
                ref[k] = reference_actions(pol, view)
                masks.append(override_mask(pol, view, obs[k], self.safety_sep, self.safety_case2))
            self.ref = ref
            self.override = None if masks[0] is None else np.stack(masks)
        if not self.obs_includes_nf_action:
            return obs
        return np.concatenate([obs, self.ref.astype(np.float32)], axis=2)

    def terminal(self, sim: Any, obs: np.ndarray, copies: np.ndarray, slots: np.ndarray) -> np.ndarray:
        if not self.obs_includes_nf_action:
            return obs
        return np.concatenate([obs, self.ref[copies, slots].astype(np.float32)], axis=1)

    def transform(self, sim: Any, actions: np.ndarray) -> np.ndarray:
        override = self.override
        if override is not None:
            self.n_overridden += int(override.sum())
        b, n = actions.shape[:2]
        out = compose_actions(self.ref.reshape(b * n, 3), actions.reshape(b * n, 3), self.scale,
                              None if override is None else override.reshape(-1))
        return out.reshape(b, n, 3)


# ---------------------------------------------------------------------- initialisation
def init_residual_model(model: Any, log_std: float = DEFAULT_LOG_STD) -> None:
    """Make an SB3 PPO/SAC model's initial action ~0 with a small spread (in place).

    PPO: ``policy.action_net`` weights and bias := 0, ``policy.log_std`` := ``log_std``.
    SAC: ``actor.mu`` weights and bias := 0, ``actor.log_std`` weights := 0 and bias :=
    ``log_std`` (the squashed mean is then tanh(0) = 0).
    """
    import torch

    with torch.no_grad():
        pol = model.policy
        if hasattr(pol, "action_net") and hasattr(pol, "log_std"):  # PPO / A2C Gaussian
            pol.action_net.weight.zero_()
            pol.action_net.bias.zero_()
            pol.log_std.fill_(log_std)
        elif hasattr(pol, "actor") and hasattr(pol.actor, "mu"):  # SAC
            actor = pol.actor
            actor.mu.weight.zero_()
            actor.mu.bias.zero_()
            if isinstance(actor.log_std, torch.nn.Linear):
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(log_std)
            else:  # gSDE: a parameter
                actor.log_std.fill_(log_std)
        else:
            raise ValueError(f"don't know how to initialise a residual for {type(pol).__name__}")
