"""What a training run trains on: the SB3 defaults, the training VecEnv and the fresh model.

:func:`make_training_env` builds the :class:`~training.vec_env.NfairVecEnv` (with the residual
or schedule hook of the run's policy kind); :func:`default_algo_kwargs` and
:func:`default_policy_kwargs` are the SB3 settings a run uses unless told otherwise;
:func:`new_model` builds the untrained SB3 model of a fresh run. The run loop is
:mod:`training.train`.
"""

from __future__ import annotations

from typing import Any

from nfair_env.validation import InputError

from .residual import DEFAULT_LOG_STD, DEFAULT_SCALE, ResidualHook, make_reference_policy, resolve_reference_spec
from .vec_env import NfairVecEnv

DEFAULT_SCENARIO = "random_atc"
DEFAULT_ENV_KWARGS: dict[str, Any] = {"substeps": 10}


# fmt: off
#: PPO's SB3 settings unless ``algo_kwargs`` overrides them (``batch_size`` shrinks to divide the rollout).
PPO_DEFAULTS: dict[str, Any] = {"n_steps": 128, "batch_size": 512, "n_epochs": 5, "learning_rate": 3e-4,
                                "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
                                "vf_coef": 0.5, "max_grad_norm": 0.5}
#: SAC's SB3 settings unless ``algo_kwargs`` overrides them (``learning_starts``: 0 for a residual).
SAC_DEFAULTS: dict[str, Any] = {"buffer_size": 200_000, "batch_size": 256, "learning_rate": 3e-4, "gamma": 0.99,
                                "tau": 0.005, "train_freq": 1, "gradient_steps": 4, "learning_starts": 2000}
# fmt: on


def default_algo_kwargs(algo: str, residual: bool) -> dict[str, Any]:
    """SB3 hyperparameters used unless overridden by ``algo_kwargs`` (a new dict)."""
    if algo == "ppo":
        return dict(PPO_DEFAULTS)
    if algo == "sac":
        return {**SAC_DEFAULTS, "learning_starts": 0 if residual else 2000}
    raise ValueError(f"algo must be 'ppo' or 'sac', got {algo!r}")


def default_policy_kwargs(algo: str, residual: bool, log_std_init: float | None) -> dict[str, Any]:
    """SB3 policy settings used unless overridden by ``policy_kwargs``: 64x64 networks; PPO's
    initial log std is ``log_std_init`` (None: -1.5 for a residual, 0 otherwise)."""
    if algo == "ppo":
        pk: dict[str, Any] = dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))
        pk["log_std_init"] = (DEFAULT_LOG_STD if residual else 0.0) if log_std_init is None else float(log_std_init)
        return pk
    return dict(net_arch=[64, 64])


def make_training_env(
    scenario: Any,
    n_envs: int,
    env_kwargs: dict[str, Any],
    residual: bool,
    reference: str = "auto",
    scale: float = DEFAULT_SCALE,
    obs_includes_nf_action: bool = True,
    safety_sep: float | None = None,
    respawn: bool | None = None,
    seed: int | None = None,
    safety_case2: bool = False,
    schedule: str | None = None,
    decision_every: int = 1,
    cooperation: float = 0.5,
) -> NfairVecEnv:
    """The :class:`NfairVecEnv` used for training (with a :class:`ResidualHook` if residual, a
    :class:`~training.schedule.ScheduleHook` if ``schedule``)."""
    hook: Any = None
    if schedule is not None:
        from .schedule import ScheduleHook

        hook = ScheduleHook(schedule, cooperation=cooperation)
    elif residual:
        spec = resolve_reference_spec(reference)
        hook = ResidualHook(
            lambda: make_reference_policy(spec),
            scale=scale,
            obs_includes_nf_action=obs_includes_nf_action,
            safety_sep=safety_sep,
            safety_case2=safety_case2,
        )
    return NfairVecEnv(
        scenario,
        n_envs=n_envs,
        env_kwargs=env_kwargs,
        respawn=respawn,
        hook=hook,
        seed=seed,
        decision_every=decision_every,
    )


def training_env_from_meta(scenario: Any, env_kwargs: dict[str, Any], meta: dict[str, Any]) -> NfairVecEnv:
    """:func:`make_training_env` with the settings a run's metadata records (fresh or resumed)."""
    return make_training_env(
        scenario,
        int(meta["n_envs"]),
        env_kwargs,
        bool(meta["residual"]),
        reference=meta["reference"] or "auto",
        scale=meta["scale"],
        obs_includes_nf_action=meta["obs_includes_nf_action"],
        safety_sep=meta["safety_sep"],
        safety_case2=bool(meta.get("safety_case2", False)),
        respawn=None,
        schedule=meta.get("schedule"),
        decision_every=int(meta.get("decision_every", 1)),
        cooperation=float(meta.get("cooperation") or 0.5),
    )


def scenario_meta(scenario: Any) -> dict[str, Any]:
    """The run metadata's ``scenario`` (a name) and ``scenario_dict`` (a Scenario's fields, else None)."""
    from nfair_env.scenarios import Scenario

    if isinstance(scenario, Scenario):
        return {"scenario": scenario.name, "scenario_dict": scenario.to_dict()}
    return {"scenario": str(scenario), "scenario_dict": None}


def fitting_batch_size(rollout: int, wanted: int) -> int:
    """The largest minibatch size <= ``wanted`` that divides the PPO rollout (no ragged batch)."""
    for b in range(min(wanted, rollout), 0, -1):
        if rollout % b == 0:
            return b
    return 1


def new_model(
    algo_cls: Any,
    venv: Any,
    meta: dict[str, Any],
    given_algo_kwargs: dict[str, Any] | None,
    tb: str | None,
    verbose: int,
    obs_dim: int,
) -> Any:
    """The untrained SB3 model of a fresh run, with the settings in ``meta`` (updated in place).

    PPO's ``batch_size``, unless the caller gave one, shrinks to the largest that divides the
    rollout (``n_steps * venv.num_envs``); ``meta["algo_kwargs"]`` then records it. With a
    ``meta["features_extractor"]`` (:mod:`training.attention`, for observations of ``obs_dim``
    features per aircraft), SB3 gets its class and ``meta["policy_kwargs"]`` its name and kwargs.

    Raises:
        InputError: (``algo_kwargs``) SB3 rejected the settings; ``venv`` is closed then.
    """
    ak = dict(meta["algo_kwargs"])
    pk = dict(meta["policy_kwargs"])
    if meta["algo"] == "ppo" and "batch_size" not in (given_algo_kwargs or {}):
        ak["batch_size"] = fitting_batch_size(int(ak["n_steps"]) * venv.num_envs, int(ak["batch_size"]))
        meta["algo_kwargs"] = ak
    if meta.get("features_extractor"):  # the class for SB3, its name and kwargs for the metadata
        from .attention import policy_kwargs_for

        pk, meta["policy_kwargs"] = policy_kwargs_for(meta["features_extractor"], pk, obs_dim)
    try:
        return algo_cls(
            "MlpPolicy",
            venv,
            seed=int(meta["seed"]),
            device="cpu",
            policy_kwargs=pk,
            tensorboard_log=tb,
            verbose=verbose,
            **ak,
        )
    except (TypeError, ValueError, AssertionError) as exc:
        venv.close()
        raise InputError(
            "algo_kwargs",
            f"{algo_cls.__name__} rejected the settings algo_kwargs={ak!r}, policy_kwargs={pk!r}: {exc}",
        ) from None
