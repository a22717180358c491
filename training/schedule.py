"""A learned schedule of a geometric resolver's parameter: every aircraft picks, every K steps,
one value from a small set, and the resolver (the NF or MVP) flies every step with it.

RL tuning a geometric resolver is the field's most successful recipe for learned conflict
resolution (Ribeiro et al. 2022): every action is a valid controller, so exploration cannot
fly an aircraft away from its goal, and the signal is the difference between parameter
choices, not between an avoidance manoeuvre and none.

Schedules (:data:`SCHEDULES`, by name):

* ``"nf"``: the NF for aircraft (``NFOptions(law="aircraft")``); the choice is each aircraft's
  sensing radius d_s, in multiples of the horizontal separation S_h: (2, 2.8, 4, 5.6, 8) S_h,
  i.e. 10, 14, 20, 28 and 40 NM at S_h = 5 NM (the faithful NF uses 40, the ATC preset 20).
  A small d_s ignores far traffic (straighter paths); a large one starts avoiding earlier.
* ``"nf-near"``: the same with d_s in (1.4, 1.6, 2, 2.8, 4) S_h = 7, 8, 10, 14, 20 NM. A fixed
  d_s of 7 NM loses separation (0.85 LoS per episode on atc5-val), 10 NM does not, so a
  schedule here has to look at the traffic to gain anything over the best constant.
* ``"mvp"``: BlueSky's MVP; the choice is each aircraft's share of the resolution velocity
  ``dv`` (:meth:`baselines.mvp.MVPPolicy.controls` ``dv_scale``): (0.5, 0.75, 1, 1.25). BlueSky
  gives both aircraft of a pair the whole horizontal dv, so each pair is resolved twice over.
* ``"mvp-params"``: MVP's parameters together, Ribeiro et al. 2022's kind: each choice is one
  (look-ahead, dv share, method) combination (:data:`MVP_PARAM_CHOICES`, 8 of them): the
  look-ahead as a multiple of the scenario's (0.5, 1, 1.5: 150, 300, 450 s at the usual
  300 s), the dv share (0.5, 1, 1.5) and horizontal or 3D MVP
  (:meth:`~baselines.mvp.MVPPolicy.controls` ``lookahead``, ``dv_scale``, ``three_d``, all
  (B, N)). Choice 0 is BlueSky's MVP (300 s, share 1, horizontal), the default.

:class:`ScheduleHook` is the :class:`training.vec_env.SlotHook` that trains it (a Discrete(K)
action per aircraft, held for ``decision_every`` simulator steps by
:class:`~training.vec_env.NfairVecEnv`); :class:`BatchedScheduleController` flies a trained
model (:class:`training.models.LearnedPolicy` uses it), computing the same observation and the
same controls.

Observation: the env's per-aircraft observation, then (``EXTRA_DIM`` = K + 7 entries)

* the one-hot of the aircraft's current choice (K);
* the two most urgent predicted conflicts (horizontal CPA within ``CPA_HORIZON_S``, closest
  approach < 2 S_h and vertically within 2 S_v at CPA), nearest in time first, each
  ``(t_CPA / horizon, d_CPA / (2 S_h), d_now / d_s,max)``, (1, 1, 1) where absent; and the
  number of such conflicts / 4, clipped to 1.

Reward (training): the env's reward terms with :data:`SCHEDULE_REWARD_WEIGHTS` (the detour,
i.e. the path-efficiency shortfall in units of u_d dt, LoS seconds, collisions, leaving, a
small arrival term), a penalty per LoS event (``los_event_penalty``, 50, on the step an
aircraft enters a loss of separation: rare events would otherwise weigh little against the
detour saved), mixed with the mean over the copy's flying aircraft (``cooperation``: 0.5)
so that "let the other one avoid" is not free, and a penalty per aircraft still flying at
truncation (not on flows, whose horizon truncates the flights in the air through no fault of
theirs).

Flying a model: :class:`BatchedScheduleController` over B copies (``batched = True``:
``nfair evaluate`` runs it on the batched path, which is how flows are evaluated) or one
PettingZoo env (a batch of one), through :mod:`baselines.adapter`; it reads the env's
observations (``actions(traffic, scenarios, observe)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np
from gymnasium import spaces

from .vec_env import SlotHook

#: Horizon of the CPA features (s in SI scenarios; scaled by S_h / 9260 m otherwise).
CPA_HORIZON_S = 600.0
#: Reward weights for schedule training (path efficiency and separation, as scored).
SCHEDULE_REWARD_WEIGHTS: dict[str, float] = {
    "progress": 0.0, "los": -2.0, "collision": -100.0, "arrival": 1.0, "control_effort": 0.0, "time": 0.0,
    "left_workspace": -100.0, "detour": -1.0,
}
N_CPA_FEATURES = 7
#: The combined choices of the ``"mvp-params"`` schedule: (look-ahead / the scenario's, dv share,
#: 1 for 3D MVP else 0). Index 0 is BlueSky's default MVP.
MVP_PARAM_CHOICES: tuple[tuple[float, float, float], ...] = (
    (1.0, 1.0, 0.0), (0.5, 1.0, 0.0), (1.5, 1.0, 0.0), (1.0, 0.5, 0.0),
    (1.0, 1.5, 0.0), (1.0, 1.0, 1.0), (1.5, 1.0, 1.0), (1.5, 1.5, 1.0),
)


@dataclass(frozen=True)
class ScheduleSpec:
    """One scheduled parameter: its base resolver, the values offered and the default.

    Attributes:
        base: "nf" or "mvp". parameter: the parameter's name. choices: its values (d_s in
        multiples of S_h; MVP's dv share; or, for several parameters at once, one tuple per
        choice: MVP's (look-ahead factor, dv share, 3D)). default_index: the choice before an
        aircraft's first decision. description: one line.
    """

    base: str
    parameter: str
    choices: tuple[Any, ...]
    default_index: int
    description: str


SCHEDULES: dict[str, ScheduleSpec] = {
    "nf": ScheduleSpec("nf", "sensing_radius / S_h", (2.0, 2.8, 4.0, 5.6, 8.0), 2,
                       "NF for aircraft; each aircraft's sensing radius d_s"),
    "nf-near": ScheduleSpec("nf", "sensing_radius / S_h", (1.4, 1.6, 2.0, 2.8, 4.0), 2,
                            "NF for aircraft; each aircraft's d_s from 7 to 20 NM (below 8 NM a fixed d_s loses "
                            "separation: the choice must depend on the traffic)"),
    "mvp": ScheduleSpec("mvp", "dv share", (0.5, 0.75, 1.0, 1.25), 2,
                        "BlueSky MVP; each aircraft's share of the resolution velocity dv"),
    "mvp-params": ScheduleSpec("mvp", "(lookahead / scenario's, dv share, 3D)", MVP_PARAM_CHOICES, 0,
                               "BlueSky MVP; each aircraft's look-ahead, dv share and horizontal/3D method together "
                               "(Ribeiro et al. 2022)"),
}


def get_schedule(name: str) -> ScheduleSpec:
    """The :class:`ScheduleSpec` named ``name`` (ValueError naming the allowed ones)."""
    try:
        return SCHEDULES[name]
    except KeyError:
        raise ValueError(f"schedule must be one of {sorted(SCHEDULES)}, got {name!r}") from None


def make_base_policy(spec: ScheduleSpec):
    """The resolver a schedule tunes (:mod:`baselines.registry`): the NF for aircraft, or
    BlueSky's horizontal MVP."""
    from baselines.registry import make_reference_policy

    return make_reference_policy("nf-aircraft" if spec.base == "nf" else "mvp")


def cpa_features(sim: Any) -> np.ndarray:
    """(B, N, 7) predicted-conflict features of every slot (see the module docstring), from the
    neighbours' broadcast picture (``traffic.seen_pos`` / ``seen_vel``) and the own true state.

    Dense over each copy's N x N pairs (the schedule is trained at N <= 20; ``DENSE_MAX_N``
    bounds it like the simulator's dense path).
    """
    from nfair_env.sim.kernels import horizontal_cpa

    tr, sb = sim.traffic, sim.scenarios
    pos, vel, act = tr.pos, tr.vel, np.asarray(tr.active, bool)
    # neighbours as broadcast (the surveillance picture; the truth under "perfect"), own state exact
    npos, nvel = tr.seen_pos, tr.seen_vel
    b, n = act.shape
    out = np.ones((b, n, N_CPA_FEATURES))
    out[..., 6] = 0.0
    if n < 2:
        return out
    sh = sb.sep_h[..., None]  # (B, N, 1) own zone
    sv = sb.sep_v[..., None]
    unit = 1.0 if sb.units == "si" else float(np.max(sb.sep_h)) / 9260.0  # SEP_H_ENROUTE_M
    horizon = CPA_HORIZON_S * unit
    d = npos[:, None, :, :] - pos[:, :, None, :]  # [b, i, j] = p_j (as seen) - p_i
    dv = nvel[:, None, :, :] - vel[:, :, None, :]
    tcpa, dcpa2, _ = horizontal_cpa(d[..., 0], d[..., 1], dv[..., 0], dv[..., 1], 1e-6)
    zc = np.abs(d[..., 2] + dv[..., 2] * tcpa)
    pair = act[:, :, None] & act[:, None, :] & ~np.eye(n, dtype=bool)
    conflict = pair & (tcpa > 0) & (tcpa < horizon) & (dcpa2 < (2.0 * sh) ** 2) & (zc < 2.0 * sv)
    key = np.where(conflict, tcpa, np.inf)
    order = np.argsort(key, axis=2)[..., :2]  # the two soonest
    k_t = np.take_along_axis(key, order, 2)
    k_d = np.sqrt(np.take_along_axis(dcpa2, order, 2))
    dnow = np.hypot(d[..., 0], d[..., 1])
    k_n = np.take_along_axis(dnow, order, 2)
    ok = np.isfinite(k_t)
    scale_d = 8.0 * sh  # the largest d_s choice
    for m in range(2):  # the two conflicts (fixed, not over agents)
        out[..., 3 * m] = np.where(ok[..., m], k_t[..., m] / horizon, 1.0)
        out[..., 3 * m + 1] = np.where(ok[..., m], k_d[..., m] / (2.0 * sh[..., 0]), 1.0)
        out[..., 3 * m + 2] = np.where(ok[..., m], np.minimum(k_n[..., m] / scale_d[..., 0], 1.0), 1.0)
    out[..., 6] = np.minimum(conflict.sum(axis=2) / 4.0, 1.0)
    out *= act[..., None]
    return out


class _ScheduleCore:
    """What training and flying share: the base resolver, the held choices, features, controls."""

    def __init__(self, name: str) -> None:
        self.spec = get_schedule(name)
        self.k = len(self.spec.choices)
        self.values = np.asarray(self.spec.choices, dtype=np.float64)
        self.policy = make_base_policy(self.spec)
        self.choice: np.ndarray | None = None  # (B, N) int, the held choice

    def bind(self, sim: Any) -> None:
        self.choice = np.full(sim.traffic.active.shape, self.spec.default_index, dtype=np.int64)

    def reset_slots(self, mask: np.ndarray) -> None:
        self.choice[mask] = self.spec.default_index

    def features(self, sim: Any, obs: np.ndarray) -> np.ndarray:
        """(B, N, D) env observations -> (B, N, D + EXTRA) with the choice one-hot and CPA features."""
        b, n = self.choice.shape
        onehot = np.zeros((b, n, self.k), np.float32)
        np.put_along_axis(onehot, self.choice[..., None], 1.0, axis=2)
        onehot *= np.asarray(sim.traffic.active, np.float32)[..., None]
        return np.concatenate([np.asarray(obs, np.float32), onehot, cpa_features(sim).astype(np.float32)], axis=2)

    def controls(self, sim: Any, choice: np.ndarray) -> np.ndarray:
        """(B, N) choice indices -> (B, N, 3) env actions of the base resolver with them."""
        from nfair_env.dynamics import flying_actions

        c = self.resolver_controls(sim, choice)
        return flying_actions(c, sim.scenarios.limits, sim.traffic.active).astype(np.float64)

    def resolver_controls(self, sim: Any, choice: np.ndarray) -> np.ndarray:
        """(B, N) choice indices -> (B, N, 3) physical controls of the base resolver with them."""
        self.choice = np.asarray(choice, dtype=np.int64).reshape(self.choice.shape)
        tr, sb = sim.traffic, sim.scenarios
        val = self.values[self.choice]
        if self.spec.base == "nf":
            c = self.policy.controls(tr, sb, record=False, sensing_radius=val * sb.sep_h)
        elif self.values.ndim == 2:  # MVP's (look-ahead factor, dv share, 3D) per aircraft
            look = val[..., 0] * np.asarray(sb.lookahead, np.float64)[:, None]
            c = self.policy.controls(tr, sb, dv_scale=val[..., 1], lookahead=look, three_d=val[..., 2] > 0.5)
        else:
            c = self.policy.controls(tr, sb, dv_scale=val)
        return c


class ScheduleHook(SlotHook):
    """Trains a per-aircraft schedule of the base resolver's parameter (see the module docstring).

    Args:
        schedule: a name of :data:`SCHEDULES` ("nf", "nf-near", "mvp").
        cooperation: weight in [0, 1] of the copy's mean reward in each aircraft's reward.
        truncation_penalty: subtracted (>= 0) from an aircraft still flying at truncation.
        los_event_penalty: subtracted (>= 0) on the step an aircraft enters a loss of separation.
    """

    def __init__(self, schedule: str = "nf", cooperation: float = 0.5, truncation_penalty: float = 20.0,
                 los_event_penalty: float = 50.0) -> None:
        from nfair_env.validation import require_real

        self.core = _ScheduleCore(schedule)
        self.los_event_penalty = require_real("los_event_penalty", los_event_penalty, min_value=0.0, max_value=1e6)
        self._in_los: np.ndarray | None = None
        self.cooperation = require_real("cooperation", cooperation, min_value=0.0, max_value=1.0)
        self.truncation_penalty = require_real("truncation_penalty", truncation_penalty, min_value=0.0,
                                               max_value=1e6)

    @property
    def n_choices(self) -> int:
        return self.core.k

    def observation_space(self, base: spaces.Box) -> spaces.Box:
        extra = self.core.k + N_CPA_FEATURES
        low = np.concatenate([base.low, np.zeros(extra, np.float32)]).astype(np.float32)
        high = np.concatenate([base.high, np.ones(extra, np.float32)]).astype(np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    def action_space(self, base: spaces.Box) -> spaces.Discrete:
        return spaces.Discrete(self.core.k)

    def setup(self, sim: Any) -> None:
        self.core.bind(sim)
        self._in_los = np.zeros(self.core.choice.shape, bool)
        self._flows = bool(getattr(sim, "timed", False))  # flows: no truncation penalty (module docstring)

    def on_reset(self, sim: Any, copies: np.ndarray) -> None:
        mask = np.zeros(self.core.choice.shape, bool)
        mask[copies] = True
        self.core.reset_slots(mask)
        self._in_los[mask] = False

    def on_respawn(self, sim: Any, mask: np.ndarray) -> None:
        self.core.reset_slots(mask)
        self._in_los[mask] = False

    def observe(self, sim: Any, obs: np.ndarray) -> np.ndarray:
        return self.core.features(sim, obs)

    def terminal(self, sim: Any, obs: np.ndarray, copies: np.ndarray, slots: np.ndarray) -> np.ndarray:
        m = obs.shape[0]
        extra = np.zeros((m, self.core.k + N_CPA_FEATURES), np.float32)
        extra[np.arange(m), self.core.choice[copies, slots]] = 1.0
        extra[:, self.core.k:self.core.k + 6] = 1.0  # the aircraft is gone: no conflicts ahead
        return np.concatenate([np.asarray(obs, np.float32), extra], axis=1)

    def transform(self, sim: Any, actions: np.ndarray) -> np.ndarray:
        return self.core.controls(sim, actions)

    def reward(self, sim: Any, out: Any, rewards: np.ndarray) -> np.ndarray:
        from nfair_env.rewards import TERM_INDEX

        flying = np.asarray(sim.traffic.active, bool) | out.terminated | out.truncated
        r = np.asarray(rewards, np.float64)
        if self.los_event_penalty > 0:  # the step's LoS substeps (terms) -> onsets
            los_now = (sim.rewards.terms[..., TERM_INDEX["los"]] > 0) & flying
            onset = los_now & ~self._in_los
            self._in_los = los_now & ~(out.terminated | out.truncated)
            if onset.any():
                r = r - self.los_event_penalty * onset
        if self.cooperation > 0:
            cnt = np.maximum(flying.sum(axis=1, keepdims=True), 1)
            mean = r.sum(axis=1, keepdims=True) / cnt
            r = (1.0 - self.cooperation) * r + self.cooperation * mean * flying
        if self.truncation_penalty > 0 and not getattr(self, "_flows", False):
            trunc = out.truncated & ~out.terminated
            if trunc.any():
                r = r - self.truncation_penalty * trunc
        return r


class _Batch(NamedTuple):
    """The (traffic, scenarios) pair that :class:`_ScheduleCore` reads (in place of a Simulator)."""

    traffic: Any
    scenarios: Any


class BatchedScheduleController:
    """Flies a trained schedule model over B copies (``batched = True``; one env is a batch of one):
    a :class:`baselines.base.ObservingPolicy`.

    ``actions(traffic, scenarios, observe)`` (or ``controls``, the resolver's physical controls):
    every ``decision_every`` calls a new choice for each flying aircraft (deterministic, one
    ``predict`` over all of them), the base resolver every call; a slot whose flight is new
    (``traffic.age == 0``: a flow's new flight, or a reset) starts from the default choice, as
    in training (:meth:`ScheduleHook.on_respawn`). A new batch (every copy at step 0, another
    shape, or after :meth:`reset`) clears the resolver's memory and the held choices.

    Args:
        model: the SB3 model (Discrete(K) actions). schedule: its :data:`SCHEDULES` name.
        decision_every: K (calls per decision).
        name: the policy's name.
    """

    batched = True

    def __init__(self, model: Any, schedule: str, decision_every: int, name: str | None = None) -> None:
        self.model = model
        self.core = _ScheduleCore(schedule)
        self.decision_every = int(decision_every)
        self.name = name or f"schedule-{schedule}"
        self._t = 0
        self._shape: tuple[int, int] | None = None
        #: (K,) decisions per choice (flying aircraft), over every call since construction
        self.choice_counts = np.zeros(self.core.k, np.int64)

    @property
    def stats(self) -> Any:
        """The base resolver's counters (MVP: conflict pairs and resolution steps)."""
        return getattr(self.core.policy, "stats", None)

    def reset(self, env: Any = None) -> None:
        """Start afresh at the next call (a new batch)."""
        self._shape = None

    def actions(self, traffic: Any, scenarios: Any, observe: Callable[[], np.ndarray]) -> np.ndarray:
        """(B, N, 3) float32 env actions of :meth:`controls` (zeros where inactive)."""
        from nfair_env.dynamics import flying_actions

        return flying_actions(self.controls(traffic, scenarios, observe), scenarios.limits, traffic.active)

    def controls(self, traffic: Any, scenarios: Any, observe: Callable[[], np.ndarray] | None = None) -> np.ndarray:
        """(B, N, 3) physical controls [u, w, omega] (zeros where inactive).

        Args:
            traffic, scenarios: the batch's :class:`~nfair_env.sim.state.Traffic` and
                :class:`~nfair_env.sim.state.ScenarioBatch` (the base resolver holds its
                controls for ``scenarios.hold_time``, as in training).
            observe: ``() -> (B, N, obs_dim)`` the env's observations of this state; required.
        """
        if observe is None:
            raise ValueError("BatchedScheduleController.controls needs observe= (the env's observations)")
        sim = _Batch(traffic, scenarios)
        shape = tuple(np.asarray(traffic.active).shape)
        if self._shape != shape or np.all(np.asarray(traffic.steps) == 0):  # a new batch
            reset = getattr(self.core.policy, "reset_memory", None)
            if reset is not None:
                reset()
            self.core.bind(sim)
            self._shape = shape
            self._t = 0
        active = np.asarray(traffic.active, bool)
        fresh = active & (np.asarray(traffic.age) == 0)
        if fresh.any():
            self.core.reset_slots(fresh)
        if self._t % self.decision_every == 0 and active.any():
            obs = self.core.features(sim, observe())
            pred, _ = self.model.predict(obs[active], deterministic=True)
            choice = self.core.choice.copy()
            choice[active] = np.asarray(pred, np.int64).reshape(-1)
            np.add.at(self.choice_counts, choice[active], 1)
            self.core.choice = choice
        self._t += 1
        return self.core.resolver_controls(sim, self.core.choice) * active[..., None]


__all__ = ["MVP_PARAM_CHOICES", "SCHEDULES", "SCHEDULE_REWARD_WEIGHTS", "BatchedScheduleController",
           "ScheduleHook", "ScheduleSpec",
           "cpa_features", "get_schedule"]
