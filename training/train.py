"""Train PPO or SAC (optionally as a residual on the NF controller) with shared parameters.

:func:`train` is the entry point (``nfair train`` calls it through :func:`run_train`).
One policy is shared by all aircraft: the env copies are exposed to SB3 through
:class:`training.vec_env.NfairVecEnv` (one VecEnv slot per aircraft, respawning finished
aircraft so the agent count stays fixed).

Outputs in ``out_dir``:

* ``model.zip`` + ``model.json`` (sidecar, see :mod:`training.models`) at the end;
* ``checkpoints/step_<n>.zip`` + ``step_<n>.json`` every ``checkpoint_every`` timesteps and
  on Ctrl-C or SIGTERM (written atomically; ``n`` counts only timesteps trained on, and each
  zip holds its own metadata, see :func:`training.models.save_model`); with SAC's
  ``save_replay_buffer`` also ``checkpoints/replay_buffer_<n>.pkl`` (written first);
* ``eval_log.jsonl``: one JSON line per evaluation (deterministic policy on fixed seeds,
  the env's ``episode_metrics()`` averaged) with the reference policy's numbers on the same
  seeds, computed once at start;
* ``tb/``: TensorBoard logs (``rollout/``, ``train/``, ``eval/``).

Timesteps count aircraft-steps (one per VecEnv slot per env step): ``n_envs * N`` per env
step. PPO collects whole rollouts (``n_steps * n_envs * N`` timesteps), so its final count
is the first multiple of that at or above ``timesteps``.

Defaults for this env: ``substeps=10`` (a decision every 10 s in ATC units), scenario
``random_atc`` (5 aircraft), networks 64x64, ``torch.set_num_threads(1)``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from nfair_env.validation import InputError, require_bool

from .callbacks import sb3_callbacks
from .checkpoints import (
    latest_saved,
    list_checkpoints,
    load_replay_buffer,
    remove_stale_temporaries,
    resume_meta,
    save_checkpoint,
    sigterm_as_interrupt,
)
from .config import ResidualConfig, TrainConfig
from .models import algo_class, save_model
from .options import validate_algo_kwargs
from .residual import DEFAULT_LOG_STD, init_residual_model, make_reference_policy, resolve_reference_spec
from .train_cli import add_train_arguments, run_train
from .train_env import (
    DEFAULT_ENV_KWARGS,
    DEFAULT_SCENARIO,
    default_algo_kwargs,
    default_policy_kwargs,
    make_training_env,
    new_model,
    scenario_meta,
    training_env_from_meta,
)
from .train_eval import EVAL_SEED_BASE, RunEvaluator, append_jsonl, final_scoreboard, run_episodes, summarise_metrics

#: Re-exported for the callers of the one-module version (``from training.train import ...``).
__all__ = [
    "DEFAULT_ENV_KWARGS",
    "DEFAULT_SCENARIO",
    "EVAL_SEED_BASE",
    "RunOptions",
    "TrainResult",
    "add_train_arguments",
    "append_jsonl",
    "default_algo_kwargs",
    "default_policy_kwargs",
    "final_scoreboard",
    "list_checkpoints",
    "make_training_env",
    "run_episodes",
    "run_train",
    "summarise_metrics",
    "train",
]


@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        model: the SB3 model. out_dir: the run directory. model_path: ``out_dir/model.zip``
        (None when interrupted). num_timesteps: timesteps trained on. interrupted: stopped by
        Ctrl-C or SIGTERM (a checkpoint was saved). checkpoint: the last checkpoint written, if any.
        evaluations: the eval records written during this call.
    """

    model: Any
    out_dir: Path
    model_path: Path | None
    num_timesteps: int
    interrupted: bool
    checkpoint: Path | None
    evaluations: list[dict[str, Any]]


@dataclass(frozen=True)
class RunOptions:
    """How a run is carried out (what it learns is the :class:`~training.config.TrainConfig`).

    Attributes:
        out_dir: run directory (created).
        resume: continue from the latest checkpoint in ``out_dir`` (the run's stored settings
            win over differing config fields, except ``timesteps`` and the frequencies);
            without a checkpoint, training starts fresh.
        progress_bar: show a tqdm progress bar. tensorboard: write TensorBoard logs to ``out_dir/tb``.
        callbacks: extra SB3 callbacks.
        save_replay_buffer: SAC: also save the replay buffer with each checkpoint
            (``checkpoints/replay_buffer_<n>.pkl``, the latest only) and reload it on resume.
        torch_threads: ``torch.set_num_threads`` (None leaves it). verbose: SB3 verbosity.
        trust_code: resume: allow a checkpoint that needs unpickling, and a ``module:Class``
            reference recorded in it that differs from the config's (see
            :func:`training.models.load_sb3_model`; the checkpoint is read safely otherwise).
    """

    out_dir: Path
    resume: bool = False
    progress_bar: bool = False
    tensorboard: bool = True
    callbacks: tuple[Any, ...] = field(default_factory=tuple)
    save_replay_buffer: bool = False
    torch_threads: int | None = 1
    verbose: int = 0
    trust_code: bool = False


def train(
    config: Any = None,
    out_dir: str | os.PathLike = "runs/ppo",
    resume: bool = False,
    *,
    progress_bar: bool = False,
    tensorboard: bool = True,
    callbacks: Sequence[Any] | None = None,
    save_replay_buffer: bool = False,
    torch_threads: int | None = 1,
    verbose: int = 0,
    trust_code: bool = False,
    **fields: Any,
) -> TrainResult:
    """Train the policy a :class:`~training.config.TrainConfig` describes.

    Args:
        config: a :class:`TrainConfig`, or None to build one from ``fields`` (its field names,
            plus the residual's ``scale``, ``obs_includes_nf_action``, ``safety_sep`` and
            ``safety_case2`` together with ``residual=True``, as before the config existed).
        out_dir, resume, progress_bar, tensorboard, callbacks, save_replay_buffer,
        torch_threads, verbose, trust_code: how to run it (:class:`RunOptions`).

    Returns:
        A :class:`TrainResult`. On Ctrl-C or SIGTERM a checkpoint of the steps trained on is
        saved and the result has ``interrupted=True`` (no ``model.zip``).

    Raises:
        ValueError: (an :class:`~nfair_env.validation.InputError`) for a bad setting, naming it:
            an unknown or out-of-range ``algo_kwargs`` entry, or a reference policy asked for by
            name that cannot be loaded; nothing is written then.
    """
    if config is None:
        res_keys = ("scale", "obs_includes_nf_action", "safety_sep", "safety_case2")
        res_fields = {k: fields.pop(k) for k in res_keys if k in fields}
        residual = fields.pop("residual", False)
        require_bool("residual", residual)
        rc = ResidualConfig(**res_fields)  # validated either way; used only with residual=True
        if "env_kwargs" in fields and fields["env_kwargs"] is None:  # None: the default, as before the config
            del fields["env_kwargs"]
        config = TrainConfig(residual=rc if residual else None, **fields)
    elif fields:
        raise InputError(next(iter(fields)), f"give either a TrainConfig or its fields, not both ({sorted(fields)})")
    if not isinstance(config, TrainConfig):
        raise InputError("config", f"config must be a TrainConfig, got {type(config).__name__}")
    run = RunOptions(
        out_dir=Path(out_dir),
        resume=resume,
        progress_bar=progress_bar,
        tensorboard=tensorboard,
        callbacks=tuple(callbacks or ()),
        save_replay_buffer=save_replay_buffer,
        torch_threads=torch_threads,
        verbose=verbose,
        trust_code=trust_code,
    )
    return _train_run(config, run)


def _run_meta(
    config: TrainConfig, algo_kwargs: dict[str, Any] | None, start_from: Path | None, trust_code: bool
) -> tuple[dict[str, Any], Any, dict[str, Any], str | None]:
    """The run's settings: ``(meta, scenario, env_kwargs, reference_spec)``.

    ``meta`` is what every checkpoint of the run records: the config's settings for a fresh run,
    the checkpoint's for a resumed one (``start_from``), plus ``total_timesteps`` and ``config``.
    ``reference_spec`` is None where an ``"auto"`` reference is not needed and cannot load.
    """
    if start_from is not None:
        given = dict(
            algo=config.algo,
            residual=config.residual is not None,
            n_envs=config.n_envs,
            seed=config.seed,
            scenario=scenario_meta(config.scenario)["scenario"],
        )
        meta = resume_meta(start_from, given)
        residual = bool(meta["residual"])
        from .models import scenario_from_meta

        scenario = scenario_from_meta(meta)
        env_kwargs_full = dict(meta["env_kwargs"])
        reference_spec = meta.get("reference") or config.reference
        if reference_spec != config.reference:  # a reference the checkpoint names, not the caller
            from .models import check_reference_spec

            check_reference_spec(meta, trust_code, str(start_from))
    else:
        residual, scenario = config.residual is not None, config.scenario
        env_kwargs_full = {**DEFAULT_ENV_KWARGS, **dict(config.env_kwargs)}
        reference_spec = config.reference
        meta = None

    # the reference policy is needed for residual training; for the evaluation comparison
    # it is optional when left at "auto", but a reference asked for by name must load
    spec: str | None
    try:
        spec = resolve_reference_spec(reference_spec)
        if spec != "auto" and (residual or config.reference != "auto"):
            make_reference_policy(spec)
    except ImportError as exc:
        if residual or config.reference != "auto":
            raise InputError("reference", f"reference policy {reference_spec!r} cannot be loaded: {exc}") from None
        spec = None

    if meta is None:
        algo, r = config.algo, config.residual or ResidualConfig()
        log_std_init, schedule = config.log_std_init, config.schedule
        meta = {
            "algo": algo,
            "residual": bool(residual),
            "scale": float(r.scale) if residual else 1.0,
            "obs_includes_nf_action": bool(r.obs_includes_nf_action) if residual else False,
            "safety_sep": r.safety_sep if residual else None,
            "safety_case2": bool(r.safety_case2) if residual else False,
            "reference": spec,
            **scenario_meta(scenario),
            "env_kwargs": env_kwargs_full,
            "n_envs": int(config.n_envs),
            "seed": int(config.seed),
            "algo_kwargs": {**default_algo_kwargs(algo, residual), **dict(algo_kwargs or {})},
            "policy_kwargs": {
                **default_policy_kwargs(algo, residual, log_std_init),
                **dict(config.policy_kwargs or {}),
            },
            "schedule": schedule,
            "decision_every": int(config.decision_every),
            **({"features_extractor": config.features_extractor} if config.features_extractor else {}),
            "cooperation": float(config.cooperation) if schedule is not None else None,
            "log_std_init": (
                (DEFAULT_LOG_STD if log_std_init is None else float(log_std_init)) if residual else log_std_init
            ),
        }
    meta = {**meta, "total_timesteps": int(config.timesteps)}
    if "config" not in meta:
        meta["config"] = {**config.to_dict(), "env_kwargs": dict(meta["env_kwargs"])}
    return meta, scenario, env_kwargs_full, spec


def _train_run(config: TrainConfig, run: RunOptions) -> TrainResult:
    """The training loop behind :func:`train` (call :func:`train`): trains the shared-parameter
    PPO or SAC policy that ``config`` describes (from scratch, a residual on the reference
    controller, or a schedule of a resolver's parameter), carried out as ``run`` says.

    ``config`` is already validated. The timesteps count includes a resumed part; the
    evaluations use seeds ``EVAL_SEED_BASE + i`` (or the config's validation suite), and a
    final one runs at the end when ``eval_every > 0``.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecMonitor

    if run.torch_threads is not None:
        torch.set_num_threads(int(run.torch_threads))
    # the caller's algo_kwargs, checked against the algorithm's signature and ranges
    algo_kwargs = validate_algo_kwargs(algo_class(config.algo), dict(config.algo_kwargs or {}))
    out_dir = run.out_dir
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("out_dir", f"out_dir {out_dir} exists and is not a directory")
    ckpt_dir = out_dir / "checkpoints"
    remove_stale_temporaries(out_dir)

    start_from = latest_saved(out_dir) if run.resume else None
    if run.resume and start_from is None:
        warnings.warn(f"resume: no checkpoint in {out_dir}; starting a new run", stacklevel=3)
    meta, scenario, env_kwargs_full, reference_spec = _run_meta(config, algo_kwargs, start_from, run.trust_code)
    algo, residual, seed = meta["algo"], bool(meta["residual"]), int(meta["seed"])

    venv = training_env_from_meta(scenario, env_kwargs_full, meta)
    # flows: the VecEnv reports per-flight episodes itself (VecMonitor would count the empty
    # steps between flights in a slot)
    venv_m = venv if venv.flows else VecMonitor(venv)
    out_dir.mkdir(parents=True, exist_ok=True)  # only once the scenario and settings were accepted
    tb = str(out_dir / "tb") if run.tensorboard else None

    if start_from is not None:
        from .models import load_sb3_model

        model, _ = load_sb3_model(
            start_from, env=venv_m, device="cpu", trust_code=run.trust_code, tensorboard_log=tb, verbose=run.verbose
        )
        # the count of trained-on steps recorded at the save (PPO: without a half rollout)
        model.num_timesteps = int(meta.get("num_timesteps", model.num_timesteps))
        venv.seed(seed + int(model.num_timesteps))  # a fresh, deterministic reset stream
        if algo == "sac":
            load_replay_buffer(model, ckpt_dir, start_from)
    else:
        model = new_model(algo_class(algo), venv_m, meta, algo_kwargs, tb, run.verbose, venv.sim.obs_dim)
        if residual:
            init_residual_model(model, meta["log_std_init"])

    done_before = int(model.num_timesteps)
    remaining = int(config.timesteps) - done_before
    last_ckpt: list[Path | None] = [None]

    CheckpointCb, EvalCb, TqdmCb, TrainedStepsCb = sb3_callbacks()
    trained = TrainedStepsCb()

    def save() -> Path:
        p = save_checkpoint(model, ckpt_dir, meta, trained.trained, run.save_replay_buffer and algo == "sac")
        last_ckpt[0] = p
        return p

    do_eval = config.eval_every > 0 and config.eval_episodes > 0
    evaluate = RunEvaluator(
        model,
        meta,
        scenario,
        env_kwargs_full,
        config.eval_episodes,
        config.eval_suite,
        reference_spec,
        residual,
        out_dir,
        compare=do_eval,
    )

    cbs: list[Any] = [trained]
    if config.checkpoint_every > 0:
        cbs.append(CheckpointCb(config.checkpoint_every, save))
    if do_eval:
        cbs.append(EvalCb(config.eval_every, evaluate))
    bar = TqdmCb(int(config.timesteps)) if run.progress_bar else None
    if bar is not None:
        cbs.append(bar)
    cbs.extend(run.callbacks)

    interrupted = False
    trained.trained = done_before
    try:
        with sigterm_as_interrupt():
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=CallbackList(cbs),
                    reset_num_timesteps=start_from is None,
                    tb_log_name=algo.upper() + ("_residual" if residual else ""),
                    progress_bar=False,
                )
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (turned into one): save what was trained
        interrupted = True
        with sigterm_as_interrupt():
            save()
    finally:
        if bar is not None:
            bar.close()

    model_path = None
    if not interrupted:
        final = out_dir / "model.zip"
        if remaining > 0 or start_from != final:
            if do_eval:
                evaluate()
            model_path = save_model(model, final, meta)
        else:  # resumed a finished run: nothing to do
            model_path = final
    venv_m.close()
    done = trained.trained if interrupted else int(model.num_timesteps)
    return TrainResult(
        model=model,
        out_dir=out_dir,
        model_path=model_path,
        num_timesteps=int(done),
        interrupted=interrupted,
        checkpoint=last_ckpt[0],
        evaluations=evaluate.records,
    )
