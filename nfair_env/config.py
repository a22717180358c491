"""Frozen, validated configuration dataclasses.

Every invalid value raises ``ValueError`` naming the field and the allowed range.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from .surveillance import SurveillanceConfig, make_surveillance
from .validation import (InputError, describe, require_bool, require_int, require_mapping, require_positive,
                         require_real)

#: Reward terms understood by :mod:`nfair_env.rewards`, with their default weights.
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "progress": 1.0,
    "los": -1.0,
    "collision": -100.0,
    "arrival": 50.0,
    "control_effort": -0.05,
    "time": -0.01,
    "left_workspace": -100.0,
    "detour": 0.0,
}


#: EnvConfig's deprecated view flags and the :mod:`nfair_env.wrappers` class that replaces each.
DEPRECATED_VIEW_FLAGS: dict[str, str] = {"strict_actions": "StrictActions", "keep_finished_agents": "FixedAgents"}


#: Bounds of EnvConfig fields (beyond them the env is meaningless or its arrays explode).
MAX_SUBSTEPS = 10_000
MAX_NEIGHBOURS = 1_000
MAX_REWARD_WEIGHT = 1e9
#: obs_clip range: below 1e-3 every observation is clipped flat; above 1e6 float32 loses
#: the resolution of the normalised features.
OBS_CLIP_MIN, OBS_CLIP_MAX = 1e-3, 1e6


@dataclass(frozen=True)
class EnvConfig:
    """Run-time settings of the environment that are not part of a scenario.

    Attributes:
        substeps: integration substeps per env step (>= 1). One env step holds the action
            for ``substeps * scenario.dt`` time; dynamics, conflict detection and scoring run
            at every substep.
        max_steps: env steps before truncation; ``None`` uses the scenario's value.
        n_neighbours: K, the number of nearest neighbours in each observation (>= 0).
        sensing_radius: radius (scenario length units) within which neighbours are observed;
            ``None`` uses the scenario's value.
        reward_weights: weight per named reward term (see :mod:`nfair_env.rewards`); names
            not given keep their defaults, unknown names are an error.
        render_size: (height, width) of ``rgb_array`` frames in pixels.
        record_history: keep every substep's positions and controls (needed by
            :func:`nfair_env.render.plot_episode`; on by default when a render mode is set).
        obs_clip: observations are clipped to [-obs_clip, obs_clip] (the Box bounds).
        strict_actions: deprecated (removed in the next release): wrap the env in
            :class:`nfair_env.wrappers.StrictActions` instead. A view option, not read by the
            simulator; True warns (``DeprecationWarning``) and :func:`nfair_env.parallel_env`
            then applies the wrapper.
        keep_finished_agents: deprecated (removed in the next release): wrap the env in
            :class:`nfair_env.wrappers.FixedAgents` instead. True warns and
            :func:`nfair_env.parallel_env` then applies the wrapper.
        surveillance: what each aircraft knows of its neighbours (:mod:`nfair_env.surveillance`):
            a preset name (``"perfect"``, the default: the truth; ``"adsb"``; ``"degraded"``),
            a :class:`~nfair_env.surveillance.SurveillanceConfig`, or a dict of its fields
            (optionally with ``"preset"``). Stored as a ``SurveillanceConfig``. Observations
            and the baselines read the broadcast picture for neighbours; scoring uses the truth.
    """

    substeps: int = 1
    max_steps: int | None = None
    n_neighbours: int = 4
    sensing_radius: float | None = None
    reward_weights: Mapping[str, float] = field(default_factory=dict)
    render_size: tuple[int, int] = (480, 640)
    record_history: bool = False
    obs_clip: float = 10.0
    strict_actions: bool = False
    keep_finished_agents: bool = False
    surveillance: SurveillanceConfig | str | Mapping[str, Any] = "perfect"

    def __post_init__(self) -> None:
        # every check goes through nfair_env.validation: bad values raise InputError (a
        # ValueError) naming the field, the value and the allowed type or range
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("substeps", require_int("substeps", self.substeps, min_value=1, max_value=MAX_SUBSTEPS))
        set_("max_steps", require_int("max_steps", self.max_steps, min_value=1, allow_none=True))
        set_("n_neighbours", require_int("n_neighbours", self.n_neighbours, min_value=0, max_value=MAX_NEIGHBOURS))
        set_("sensing_radius", require_positive("sensing_radius", self.sensing_radius, allow_none=True))
        weights = require_mapping("reward_weights", self.reward_weights, allowed_keys=DEFAULT_REWARD_WEIGHTS)
        for name, value in weights.items():
            require_real(f"reward_weights[{name!r}]", value, max_magnitude=MAX_REWARD_WEIGHT)
        rs = self.render_size
        if not (isinstance(rs, (tuple, list)) and len(rs) == 2):
            raise InputError("render_size", f"render_size must be (height, width), two integers in [32, 4096], "
                                            f"got {describe(rs)}")
        set_("render_size", tuple(require_int(f"render_size[{k}]", v, min_value=32, max_value=4096)
                                  for k, v in enumerate(rs)))
        set_("record_history", require_bool("record_history", self.record_history))
        set_("obs_clip", require_real("obs_clip", self.obs_clip, min_value=OBS_CLIP_MIN, max_value=OBS_CLIP_MAX))
        for name, wrapper in DEPRECATED_VIEW_FLAGS.items():
            set_(name, require_bool(name, getattr(self, name)))
            if getattr(self, name):
                warnings.warn(f"EnvConfig({name}=True) is deprecated and goes in the next release: wrap the env in "
                              f"nfair_env.wrappers.{wrapper} instead (nfair_env.parallel_env applies it meanwhile)",
                              DeprecationWarning, stacklevel=3)
        set_("surveillance", make_surveillance(self.surveillance, "surveillance"))

    @property
    def weights(self) -> dict[str, float]:
        """All reward weights: the defaults updated with ``reward_weights``."""
        return {**DEFAULT_REWARD_WEIGHTS, **{k: float(v) for k, v in self.reward_weights.items()}}


def _config_fields() -> set[str]:
    return {f.name for f in fields(EnvConfig)}


def split_kwargs(kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split keyword arguments into EnvConfig fields and scenario options.

    ``max_cycles`` (PettingZoo's name for the step limit) becomes ``max_steps``.
    """
    kwargs = dict(kwargs)
    if "max_cycles" in kwargs:
        if "max_steps" in kwargs:
            raise ValueError("give either max_cycles or max_steps (the same limit), not both")
        kwargs["max_steps"] = kwargs.pop("max_cycles")
    names = _config_fields()
    cfg = {k: v for k, v in kwargs.items() if k in names}
    return cfg, {k: v for k, v in kwargs.items() if k not in names}
