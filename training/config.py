"""The frozen, validated settings of one training run: :class:`TrainConfig` (and the residual's
own :class:`ResidualConfig`).

``nfair train`` builds one from its options, :func:`training.train.train` takes one (or the
same fields as keywords), and the run's sidecar stores it (``meta["config"]``), so a model
says exactly how it was made::

    from training.config import TrainConfig
    from training.train import train

    cfg = TrainConfig(schedule="nf", env_kwargs={"substeps": 1, "n_aircraft": 10, "density": 20.0},
                      decision_every=10, timesteps=1_500_000)
    train(cfg, out_dir="runs/schedule_nf")

Every field is checked when the config is built; a bad value raises
:class:`~nfair_env.validation.InputError` (a ValueError) naming the field and the allowed range.
The policy kind follows from the fields: ``schedule`` set (a learned schedule of a
resolver's parameter, :mod:`training.schedule`), ``residual`` set (a residual on a reference
controller behind an optional safety filter, :mod:`training.residual`), or neither (PPO/SAC
from scratch).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping

from nfair_env.validation import (InputError, require_bool, require_choice, require_int, require_mapping,
                                  require_positive, require_real)

from .options import MAX_SEED

#: Policy kinds, by the fields that select them.
KINDS = ("scratch", "residual", "schedule")


@dataclass(frozen=True)
class ResidualConfig:
    """A residual on a reference controller: ``a = clip(a_ref + scale * r, -1, 1)``.

    Attributes:
        scale: largest deviation per action component, in (0, 1000] action units.
        obs_includes_nf_action: append the reference action to the observation.
        safety_sep: hand control back to the reference where a neighbour is within this
            normalised separation (None: off). safety_case2: also where the NF is in case 2
            of its speed law.
    """

    scale: float = 0.3
    obs_includes_nf_action: bool = True
    safety_sep: float | None = None
    safety_case2: bool = False

    def __post_init__(self) -> None:
        require_positive("residual.scale", self.scale, max_value=1e3)
        require_bool("residual.obs_includes_nf_action", self.obs_includes_nf_action)
        require_positive("residual.safety_sep", self.safety_sep, allow_none=True, max_value=1e6)
        require_bool("residual.safety_case2", self.safety_case2)


@dataclass(frozen=True)
class TrainConfig:
    """What a training run learns, on what, for how long (see the module docstring).

    Attributes:
        algo: "ppo" or "sac" (a schedule: PPO only).
        scenario: scenario name, JSON path or Scenario.
        timesteps: total learner timesteps (decisions x aircraft), in [1, 1e12].
        seed: in [0, 2**32 - 1]; seeds SB3 and the env reset stream.
        n_envs: simulator copies, in [1, 4096].
        env_kwargs: EnvConfig fields and scenario options (default ``{"substeps": 10}``; given
            keys update it).
        decision_every: simulator steps per decision, in [1, 10000].
        reference: the reference policy (a registered name, "auto" or "module:Class"): the
            residual's base, and the comparison in evaluations.
        residual: a :class:`ResidualConfig` (or a dict of its fields) for a residual run.
        schedule: "nf" or "mvp" for a learned schedule (:data:`training.schedule.SCHEDULES`).
        cooperation: schedule: weight in [0, 1] of the copy's mean reward.
        eval_every, eval_episodes, checkpoint_every: >= 0 (0: off).
        eval_suite: evaluate on this validation suite (a ``-val`` suite of
            :mod:`training.suites`: model selection never sees test seeds); None: on
            ``eval_episodes`` held-out seeds of the training scenario.
        log_std_init: initial log std in [-20, 5] (None: the kind's default).
        algo_kwargs, policy_kwargs: SB3 settings overriding the defaults.
        features_extractor: None (SB3's flat MLP) or "attention": attention over the neighbours
            in sensing range (:mod:`training.attention`, docs/attention.md), any kind.
    """

    algo: str = "ppo"
    scenario: Any = "random_atc"
    timesteps: int = 200_000
    seed: int = 0
    n_envs: int = 8
    env_kwargs: Mapping[str, Any] = field(default_factory=lambda: {"substeps": 10})
    decision_every: int = 1
    reference: str = "auto"
    residual: ResidualConfig | None = None
    schedule: str | None = None
    cooperation: float = 0.5
    eval_every: int = 20_000
    eval_episodes: int = 5
    checkpoint_every: int = 50_000
    eval_suite: str | None = None
    log_std_init: float | None = None
    algo_kwargs: Mapping[str, Any] | None = None
    policy_kwargs: Mapping[str, Any] | None = None
    features_extractor: str | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "algo", require_choice("algo", self.algo.lower() if isinstance(self.algo, str) else self.algo,
                                          ("ppo", "sac")))
        require_int("timesteps", self.timesteps, min_value=1, max_value=10**12)
        require_int("seed", self.seed, min_value=0, max_value=MAX_SEED)
        require_int("n_envs", self.n_envs, min_value=1, max_value=4096)
        require_int("decision_every", self.decision_every, min_value=1, max_value=10_000)
        require_int("eval_every", self.eval_every, min_value=0, max_value=10**12)
        require_int("eval_episodes", self.eval_episodes, min_value=0, max_value=10**6)
        require_int("checkpoint_every", self.checkpoint_every, min_value=0, max_value=10**12)
        require_real("cooperation", self.cooperation, min_value=0.0, max_value=1.0)
        require_real("log_std_init", self.log_std_init, allow_none=True, min_value=-20.0, max_value=5.0)
        set_(self, "env_kwargs", dict(require_mapping("env_kwargs", self.env_kwargs)))
        for k in ("algo_kwargs", "policy_kwargs"):
            v = getattr(self, k)
            if v is not None:
                set_(self, k, dict(require_mapping(k, v)))
        if self.features_extractor is not None:
            from .attention import extractor_class

            extractor_class(self.features_extractor)
        if self.eval_suite is not None:
            from .suites import SUITES

            require_choice("eval_suite", self.eval_suite, tuple(n for n in SUITES if n.endswith("-val")))
        if not isinstance(self.reference, str):
            raise InputError("reference", f"reference must be a string (a registered name, 'auto' or "
                                          f"'module:Class'), got {self.reference!r}")
        if isinstance(self.residual, Mapping):
            set_(self, "residual", ResidualConfig(**self.residual))
        elif self.residual is not None and not isinstance(self.residual, ResidualConfig):
            raise InputError("residual", f"residual must be None, a ResidualConfig or a dict, got {self.residual!r}")
        if self.schedule is not None:
            from .schedule import SCHEDULES

            require_choice("schedule", self.schedule, tuple(SCHEDULES))
            if self.residual is not None:
                raise InputError("schedule", "schedule and residual are different policy kinds: choose one")
            if self.algo != "ppo":
                raise InputError("algo", "a schedule (a discrete choice per aircraft) trains with PPO only")

    @property
    def kind(self) -> str:
        """"schedule", "residual" or "scratch"."""
        return "schedule" if self.schedule is not None else ("residual" if self.residual is not None else "scratch")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (a Scenario object becomes its name)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["residual"] = None if self.residual is None else asdict(self.residual)
        sc = self.scenario
        out["scenario"] = sc if isinstance(sc, str) else getattr(sc, "name", str(sc))
        out["kind"] = self.kind
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        """The inverse of :meth:`to_dict` (unknown keys are an error naming them)."""
        names = {f.name for f in fields(cls)}
        extra = sorted(set(data) - names - {"kind"})
        if extra:
            raise InputError(extra[0], f"unknown TrainConfig field(s) {extra}; allowed: {sorted(names)}")
        return cls(**{k: v for k, v in data.items() if k in names})


__all__ = ["KINDS", "ResidualConfig", "TrainConfig"]
