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

import argparse
import contextlib
import json
import math
import os
import re
import signal
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from nfair_env.fileio import atomic_path, fsync_file
from nfair_env.validation import InputError, require_bool, require_choice

from .models import ALGOS, LearnedPolicy, algo_class, is_complete_model, read_sidecar, save_model
from .options import MAX_SEED, int_at_least, json_object_option, positive_float, validate_algo_kwargs
from .residual import (DEFAULT_LOG_STD, DEFAULT_SCALE, ResidualHook, init_residual_model, make_reference_policy,
                       resolve_reference_spec)
from .vec_env import NfairVecEnv

DEFAULT_SCENARIO = "random_atc"
DEFAULT_ENV_KWARGS: dict[str, Any] = {"substeps": 10}
#: Seeds of the evaluation episodes (disjoint from the training reset seeds in practice).
EVAL_SEED_BASE = 1_000_000
_CKPT_RE = re.compile(r"^step_(\d+)\.zip$")
#: Metadata a checkpoint must hold to be resumed from.
_RESUME_KEYS = ("algo", "residual", "env_kwargs", "n_envs", "seed", "algo_kwargs", "policy_kwargs", "scale",
                "obs_includes_nf_action", "safety_sep", "reference", "scenario")


def default_algo_kwargs(algo: str, residual: bool) -> dict[str, Any]:
    """SB3 hyperparameters used unless overridden by ``algo_kwargs``."""
    if algo == "ppo":
        return dict(n_steps=128, batch_size=512, n_epochs=5, learning_rate=3e-4, gamma=0.99, gae_lambda=0.95,
                    clip_range=0.2, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5)
    if algo == "sac":
        return dict(buffer_size=200_000, batch_size=256, learning_rate=3e-4, gamma=0.99, tau=0.005,
                    train_freq=1, gradient_steps=4, learning_starts=0 if residual else 2000)
    raise ValueError(f"algo must be 'ppo' or 'sac', got {algo!r}")


def default_policy_kwargs(algo: str, residual: bool, log_std_init: float | None) -> dict[str, Any]:
    if algo == "ppo":
        pk: dict[str, Any] = dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))
        pk["log_std_init"] = (DEFAULT_LOG_STD if residual else 0.0) if log_std_init is None else float(log_std_init)
        return pk
    return dict(net_arch=[64, 64])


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


# ---------------------------------------------------------------------- evaluation helpers
def run_episodes(policy: Any, scenario: Any, env_kwargs: dict[str, Any], seeds: Sequence[int]) -> list:
    """One episode per seed with ``policy``; the env's ``EpisodeMetrics`` of each.

    Through the one evaluator, :func:`training.evaluate.evaluate_seeds`: a batched reference
    (NF, direct, MVP) flies all seeds as one simulator batch, a learned policy one env per seed.
    """
    from dataclasses import fields

    from nfair_env.metrics import EpisodeMetrics

    from .evaluate import evaluate_seeds

    names = {f.name for f in fields(EpisodeMetrics)}
    eps, _ = evaluate_seeds(getattr(policy, "name", "policy"), scenario, [int(s) for s in seeds],
                            env_kwargs=env_kwargs, policy=policy)
    return [EpisodeMetrics(**{k: v for k, v in e["metrics"].items() if k in names}) for e in eps]


def summarise_metrics(metrics: Sequence[Any]) -> dict[str, Any]:
    """Means over episodes of the headline scores (None where undefined)."""
    def mean(vals):
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        return float(np.mean(vals)) if vals else None

    return {
        "episodes": len(metrics),
        "mean_path_efficiency": mean([m.mean_path_efficiency for m in metrics]),
        "arrival_rate": mean([m.arrival_rate for m in metrics]),
        "los_count": mean([m.los_count for m in metrics]),
        "los_seconds": mean([m.los_seconds for m in metrics]),
        "collisions": mean([m.collisions for m in metrics]),
        "min_separation": min((m.min_separation for m in metrics), default=None),
        "mean_time_to_goal": mean([m.mean_time_to_goal for m in metrics]),
        "limit_violations": int(sum(m.limit_violations for m in metrics)),
    }


def append_jsonl(path: Path, record: dict[str, Any]) -> None:
    """Append one JSON line with a single ``O_APPEND`` write (atomic for readers of whole lines)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(record, sort_keys=True) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------- callbacks
def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback

    class _Periodic(BaseCallback):
        """Fires ``fire()`` when num_timesteps crosses a multiple of ``every``.

        On-policy algorithms check at rollout start (right after the update, so the saved or
        evaluated parameters include all data counted); off-policy ones after every step.
        """

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = int(every)
            self.next_at = 0

        def _init_callback(self) -> None:
            # the model's count, not the callback's (still 0 here): a resumed run must not
            # fire at once for the steps done before the interruption
            self.next_at = (int(self.model.num_timesteps) // self.every + 1) * self.every

        def _maybe(self) -> None:
            if self.num_timesteps >= self.next_at:
                self.fire()
                self.next_at = (self.num_timesteps // self.every + 1) * self.every

        def _on_rollout_start(self) -> None:
            if self._on_policy():
                self._maybe()

        def _on_step(self) -> bool:
            if not self._on_policy():
                self._maybe()
            return True

        def _on_policy(self) -> bool:
            from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

            return isinstance(self.model, OnPolicyAlgorithm)

        def fire(self) -> None:  # pragma: no cover - overridden
            raise NotImplementedError

    class TrainedStepsCb(BaseCallback):
        """Tracks how many timesteps the parameters have been trained on.

        PPO collects a rollout, then trains on it: a rollout interrupted half-way was never
        trained on, so the trained count is the count at the last rollout start. Off-policy
        algorithms train as they go from their replay buffer, but SB3 stores a step's
        transition only after the callbacks of that step: the count excludes the current
        step (an interruption between storing and the next step undercounts by one env step).
        """

        def __init__(self) -> None:
            super().__init__()
            self.trained = 0

        def _init_callback(self) -> None:
            self.trained = int(self.model.num_timesteps)

        def _on_rollout_start(self) -> None:
            self.trained = int(self.model.num_timesteps)

        def _on_step(self) -> bool:
            from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

            if not isinstance(self.model, OnPolicyAlgorithm):
                self.trained = int(self.model.num_timesteps) - int(self.model.n_envs)
            return True

    class CheckpointCb(_Periodic):
        def __init__(self, every: int, saver) -> None:
            super().__init__(every)
            self.saver = saver

        def fire(self) -> None:
            self.saver()

    class EvalCb(_Periodic):
        def __init__(self, every: int, evaluator) -> None:
            super().__init__(every)
            self.evaluator = evaluator

        def fire(self) -> None:
            rec = self.evaluator()
            for k, v in rec["policy"].items():
                if isinstance(v, (int, float)) and v is not None:
                    self.logger.record(f"eval/{k}", v)
            for k, v in (rec.get("reference") or {}).items():
                if isinstance(v, (int, float)) and v is not None:
                    self.logger.record(f"eval/reference_{k}", v)

    class TqdmCb(BaseCallback):
        """A plain tqdm progress bar (SB3's own needs ``rich``)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = int(total)
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=min(self.num_timesteps, self.total), unit="step",
                            dynamic_ncols=True, smoothing=0.05)

        def _on_step(self) -> bool:
            if self.bar is not None and self.n_calls % 20 == 0:
                self.bar.update(min(self.num_timesteps, self.total) - self.bar.n)
            return True

        def close(self) -> None:
            if self.bar is not None:
                self.bar.n = min(self.num_timesteps, self.total)
                self.bar.close()
                self.bar = None

        def _on_training_end(self) -> None:
            self.close()

    return CheckpointCb, EvalCb, TqdmCb, TrainedStepsCb


# ---------------------------------------------------------------------- env construction
def make_training_env(
    scenario: Any, n_envs: int, env_kwargs: dict[str, Any], residual: bool, reference: str = "auto",
    scale: float = DEFAULT_SCALE, obs_includes_nf_action: bool = True, safety_sep: float | None = None,
    respawn: bool | None = None, seed: int | None = None, safety_case2: bool = False, schedule: str | None = None,
    decision_every: int = 1, cooperation: float = 0.5,
) -> NfairVecEnv:
    """The :class:`NfairVecEnv` used for training (with a :class:`ResidualHook` if residual, a
    :class:`~training.schedule.ScheduleHook` if ``schedule``)."""
    hook = None
    if schedule is not None:
        from .schedule import ScheduleHook

        hook = ScheduleHook(schedule, cooperation=cooperation)
    elif residual:
        spec = resolve_reference_spec(reference)
        hook = ResidualHook(lambda: make_reference_policy(spec), scale=scale,
                            obs_includes_nf_action=obs_includes_nf_action, safety_sep=safety_sep,
                            safety_case2=safety_case2)
    return NfairVecEnv(scenario, n_envs=n_envs, env_kwargs=env_kwargs, respawn=respawn, hook=hook, seed=seed,
                       decision_every=decision_every)


def _scenario_meta(scenario: Any) -> dict[str, Any]:
    from nfair_env.scenarios import Scenario

    if isinstance(scenario, Scenario):
        return {"scenario": scenario.name, "scenario_dict": scenario.to_dict()}
    return {"scenario": str(scenario), "scenario_dict": None}


def list_checkpoints(out_dir: str | os.PathLike, warn: bool = True) -> list[tuple[int, Path]]:
    """(timesteps, path) of the complete checkpoints in ``out_dir/checkpoints``, oldest first.

    Complete: a readable zip with its metadata (inside the zip or in the sidecar). Others
    (a kill during a save by an older version, a truncated file) are skipped, with a warning.
    """
    d = Path(out_dir) / "checkpoints"
    if not d.is_dir():
        return []
    found = []
    for p in d.iterdir():
        m = _CKPT_RE.match(p.name)
        if not m:
            continue
        if is_complete_model(p):
            found.append((int(m.group(1)), p))
        elif warn:
            warnings.warn(f"{p}: incomplete checkpoint (no metadata or unreadable zip), skipped", stacklevel=2)
    return sorted(found)


def _latest_saved(out_dir: Path) -> Path | None:
    """The complete checkpoint (or final model) with the most timesteps, or None."""
    cands = [(n, p) for n, p in list_checkpoints(out_dir)]
    final = out_dir / "model.zip"
    if final.is_file():
        if is_complete_model(final):
            cands.append((int(read_sidecar(final, warn=False).get("num_timesteps", 0)), final))
        else:
            warnings.warn(f"{final}: incomplete or unreadable model, skipped for --resume", stacklevel=2)
    return max(cands, key=lambda c: c[0])[1] if cands else None


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Delete the temporary files of saves killed half-way (``.<name>.<random>.tmp*``)."""
    for d in (out_dir, out_dir / "checkpoints"):
        if d.is_dir():
            for p in d.iterdir():
                if p.name.startswith((".model.", ".step_", ".replay_buffer", ".best_model.")) and ".tmp" in p.name:
                    with contextlib.suppress(OSError):
                        p.unlink()


def _replay_buffer_path(ckpt_dir: Path, timesteps: int) -> Path:
    return ckpt_dir / f"replay_buffer_{int(timesteps)}.pkl"


# ---------------------------------------------------------------------- train
def train(config: Any = None, out_dir: str | os.PathLike = "runs/ppo", resume: bool = False, *,
          progress_bar: bool = False, tensorboard: bool = True, callbacks: Sequence[Any] | None = None,
          save_replay_buffer: bool = False, torch_threads: int | None = 1, verbose: int = 0,
          trust_code: bool = False, **fields: Any) -> TrainResult:
    """Train the policy a :class:`~training.config.TrainConfig` describes.

    Args:
        config: a :class:`TrainConfig`, or None to build one from ``fields`` (its field names,
            plus the residual's ``scale``, ``obs_includes_nf_action``, ``safety_sep`` and
            ``safety_case2`` together with ``residual=True``, as before the config existed).
        out_dir, resume, progress_bar, tensorboard, callbacks, save_replay_buffer,
        torch_threads, verbose, trust_code: how to run it (see :func:`_train_run`).

    Returns:
        A :class:`TrainResult`.

    Raises:
        ValueError: (an :class:`~nfair_env.validation.InputError`) for a bad setting, naming it.
    """
    from .config import ResidualConfig, TrainConfig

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
    r = config.residual or ResidualConfig()
    return _train_run(
        algo=config.algo, residual=config.residual is not None, scenario=config.scenario,
        timesteps=config.timesteps, seed=config.seed, out_dir=out_dir, n_envs=config.n_envs,
        env_kwargs=config.env_kwargs, eval_every=config.eval_every, checkpoint_every=config.checkpoint_every,
        resume=resume, eval_episodes=config.eval_episodes, reference=config.reference, scale=r.scale,
        obs_includes_nf_action=r.obs_includes_nf_action, safety_sep=r.safety_sep, safety_case2=r.safety_case2,
        schedule=config.schedule, decision_every=config.decision_every, cooperation=config.cooperation,
        log_std_init=config.log_std_init, algo_kwargs=config.algo_kwargs, policy_kwargs=config.policy_kwargs,
        progress_bar=progress_bar, tensorboard=tensorboard, callbacks=callbacks,
        save_replay_buffer=save_replay_buffer, torch_threads=torch_threads, verbose=verbose, config=config,
        eval_suite=config.eval_suite, trust_code=trust_code, features_extractor=config.features_extractor,
    )


def _train_run(
    algo: str = "ppo",
    residual: bool = False,
    scenario: Any = DEFAULT_SCENARIO,
    timesteps: int = 200_000,
    seed: int = 0,
    out_dir: str | os.PathLike = "runs/ppo",
    n_envs: int = 8,
    env_kwargs: dict[str, Any] | None = None,
    eval_every: int = 20_000,
    checkpoint_every: int = 50_000,
    resume: bool = False,
    *,
    eval_episodes: int = 5,
    reference: str = "auto",
    scale: float = DEFAULT_SCALE,
    obs_includes_nf_action: bool = True,
    safety_sep: float | None = None,
    safety_case2: bool = False,
    schedule: str | None = None,
    decision_every: int = 1,
    cooperation: float = 0.5,
    log_std_init: float | None = None,
    algo_kwargs: dict[str, Any] | None = None,
    policy_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = False,
    tensorboard: bool = True,
    callbacks: Sequence[Any] | None = None,
    save_replay_buffer: bool = False,
    torch_threads: int | None = 1,
    verbose: int = 0,
    config: Any = None,
    eval_suite: str | None = None,
    trust_code: bool = False,
    features_extractor: str | None = None,
) -> TrainResult:
    """The training loop behind :func:`train`, one keyword per setting, already validated by the
    :class:`~training.config.TrainConfig` that :func:`train` builds (call :func:`train`).

    Trains a shared-parameter PPO or SAC policy (a residual on the reference controller, or a
    schedule of a resolver's parameter).

    Args:
        algo: "ppo" or "sac".
        residual: learn a residual on top of the reference policy (``reference``).
        scenario: scenario name, JSON path or Scenario object.
        timesteps: total aircraft-steps to train for (the total including a resumed part).
        seed: seeds SB3 (torch, numpy) and the env reset sequence (``PPO(seed=...)``).
        out_dir: run directory (created).
        n_envs: env copies (VecEnv slots = n_envs * N aircraft).
        env_kwargs: ``nfair_env.parallel_env`` kwargs (default ``{"substeps": 10}``; given
            keys update the default).
        eval_every: timesteps between evaluations (0 = none; a final one runs at the end).
        checkpoint_every: timesteps between checkpoints (0 = none).
        resume: continue from the latest checkpoint in ``out_dir`` (the run's stored settings
            win over differing arguments, except ``timesteps``/frequencies/progress bar);
            without a checkpoint, training starts fresh.
        eval_episodes: episodes per evaluation (seeds ``EVAL_SEED_BASE + i``).
        reference: reference policy spec for residual training and evaluation comparisons
            ("auto", "nf", "direct", "module:Class"; see :mod:`training.residual`).
        scale, obs_includes_nf_action, safety_sep, safety_case2: residual options (:mod:`training.residual`).
        schedule: learn a schedule of a resolver's parameter instead ("nf": each aircraft's NF
            sensing radius; "mvp": its share of MVP's dv; :mod:`training.schedule`), PPO only.
        decision_every: simulator steps per decision, the action held over them while the
            reference / base resolver runs every step (:class:`NfairVecEnv`).
        cooperation: schedule: weight of the copy's mean reward in each aircraft's.
        log_std_init: initial log std (default -1.5 residual, 0 otherwise; PPO; SAC residual).
        algo_kwargs: SB3 hyperparameters overriding :func:`default_algo_kwargs`.
        policy_kwargs: SB3 policy kwargs overriding :func:`default_policy_kwargs`.
        features_extractor: None or a :data:`training.attention.FEATURES_EXTRACTORS` name.
        eval_suite: evaluate on this validation suite's scenarios and seeds (a ``-val`` suite of
            :mod:`training.suites`) instead of ``eval_episodes`` seeds of the training scenario.
        progress_bar: show a tqdm progress bar.
        tensorboard: write TensorBoard logs to ``out_dir/tb``.
        callbacks: extra SB3 callbacks.
        save_replay_buffer: SAC: also save the replay buffer with each checkpoint
            (``checkpoints/replay_buffer.pkl``, the latest only) and reload it on resume.
        torch_threads: ``torch.set_num_threads`` (None leaves it).
        verbose: SB3 verbosity.
        trust_code: resume: allow a checkpoint that needs unpickling, and a ``module:Class``
            reference recorded in it that differs from ``reference`` (see
            :func:`training.models.load_sb3_model`; the checkpoint is read safely otherwise).

    Returns:
        A :class:`TrainResult`. On Ctrl-C or SIGTERM a checkpoint of the steps trained on is
        saved and the result has ``interrupted=True`` (no ``model.zip``).

    Raises:
        ValueError: (an :class:`~nfair_env.validation.InputError`) for a bad argument, an
            unknown or out-of-range ``algo_kwargs`` entry, or a reference policy asked for by
            name that cannot be loaded; nothing is written then.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecMonitor

    if torch_threads is not None:
        torch.set_num_threads(int(torch_threads))
    algo = require_choice("algo", algo.lower() if isinstance(algo, str) else algo, ALGOS)
    Algo = algo_class(algo)
    if algo_kwargs:
        algo_kwargs = validate_algo_kwargs(Algo, dict(algo_kwargs))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("out_dir", f"out_dir {out_dir} exists and is not a directory")
    ckpt_dir = out_dir / "checkpoints"
    _remove_stale_temporaries(out_dir)

    start_from = _latest_saved(out_dir) if resume else None
    if resume and start_from is None:
        warnings.warn(f"resume: no checkpoint in {out_dir}; starting a new run", stacklevel=2)

    if start_from is not None:
        meta = read_sidecar(start_from)
        missing = [k for k in _RESUME_KEYS if k not in meta]
        if missing:
            raise InputError("resume", f"resume: {start_from} has incomplete metadata (missing {missing}); "
                                       "move it away to resume from an earlier checkpoint")
        _report_differences(meta, algo=algo, residual=residual, scenario=_scenario_meta(scenario)["scenario"],
                            n_envs=n_envs, seed=seed)
        algo, residual = meta["algo"], bool(meta["residual"])
        Algo = algo_class(algo)
        from .models import scenario_from_meta

        scenario = scenario_from_meta(meta)
        env_kwargs_full = dict(meta["env_kwargs"])
        n_envs, seed = int(meta["n_envs"]), int(meta["seed"])
        reference_spec = meta.get("reference") or reference
        if reference_spec != reference:  # a reference the checkpoint names, not the caller
            from .models import check_reference_spec

            check_reference_spec(meta, trust_code, str(start_from))
    else:
        env_kwargs_full = {**DEFAULT_ENV_KWARGS, **dict(env_kwargs or {})}
        reference_spec = reference
        meta = None

    # the reference policy is needed for residual training; for the evaluation comparison
    # it is optional when left at "auto", but a reference asked for by name must load
    try:
        reference_spec = resolve_reference_spec(reference_spec)
        if reference_spec != "auto" and (residual or reference != "auto"):
            make_reference_policy(reference_spec)
    except ImportError as exc:
        if residual or reference != "auto":
            raise InputError("reference", f"reference policy {reference_spec!r} cannot be loaded: {exc}") from None
        reference_spec = None

    if meta is None:
        ak = {**default_algo_kwargs(algo, residual), **dict(algo_kwargs or {})}
        pk = {**default_policy_kwargs(algo, residual, log_std_init), **dict(policy_kwargs or {})}
        meta = {
            "algo": algo, "residual": bool(residual), "scale": float(scale) if residual else 1.0,
            "obs_includes_nf_action": bool(obs_includes_nf_action) if residual else False,
            "safety_sep": safety_sep if residual else None,
            "safety_case2": bool(safety_case2) if residual else False, "reference": reference_spec,
            **_scenario_meta(scenario), "env_kwargs": env_kwargs_full, "n_envs": int(n_envs), "seed": int(seed),
            "algo_kwargs": ak, "policy_kwargs": pk,
            "schedule": schedule, "decision_every": int(decision_every),
            **({"features_extractor": features_extractor} if features_extractor else {}),
            "cooperation": float(cooperation) if schedule is not None else None,
            "log_std_init": ((DEFAULT_LOG_STD if log_std_init is None else float(log_std_init)) if residual
                             else log_std_init),
        }
    meta = {**meta, "total_timesteps": int(timesteps)}
    if config is not None and "config" not in meta:
        meta["config"] = {**config.to_dict(), "env_kwargs": dict(meta["env_kwargs"])}
    run_meta = dict(meta)

    venv = make_training_env(
        scenario, n_envs, env_kwargs_full, residual, reference=meta["reference"] or "auto", scale=meta["scale"],
        obs_includes_nf_action=meta["obs_includes_nf_action"], safety_sep=meta["safety_sep"],
        safety_case2=bool(meta.get("safety_case2", False)), respawn=None, schedule=meta.get("schedule"),
        decision_every=int(meta.get("decision_every", 1)), cooperation=float(meta.get("cooperation") or 0.5),
    )
    # flows: the VecEnv reports per-flight episodes itself (VecMonitor would count the empty
    # steps between flights in a slot)
    venv_m = venv if venv.flows else VecMonitor(venv)
    out_dir.mkdir(parents=True, exist_ok=True)  # only once the scenario and settings were accepted
    tb = str(out_dir / "tb") if tensorboard else None

    if start_from is not None:
        custom = {"tensorboard_log": tb, "verbose": verbose}
        from .models import load_sb3_model

        model, _ = load_sb3_model(start_from, env=venv_m, device="cpu", trust_code=trust_code, **custom)
        # the count of trained-on steps recorded at the save (PPO: without a half rollout)
        model.num_timesteps = int(meta.get("num_timesteps", model.num_timesteps))
        venv.seed(int(seed) + int(model.num_timesteps))  # a fresh, deterministic reset stream
        rb = _replay_buffer_path(ckpt_dir, model.num_timesteps)
        legacy = ckpt_dir / "replay_buffer.pkl"
        if algo == "sac" and rb.is_file():
            model.load_replay_buffer(str(rb))
        elif algo == "sac" and legacy.is_file():
            warnings.warn(f"resume: no replay buffer saved with {start_from.name}; loading {legacy.name}, which may "
                          "be from another step", stacklevel=2)
            model.load_replay_buffer(str(legacy))
        elif algo == "sac":
            warnings.warn("resume: no saved replay buffer; SAC restarts with an empty buffer", stacklevel=2)
    else:
        ak = dict(meta["algo_kwargs"])
        pk = dict(meta["policy_kwargs"])
        if algo == "ppo" and "batch_size" not in (algo_kwargs or {}):
            ak["batch_size"] = _fitting_batch_size(int(ak["n_steps"]) * venv.num_envs, int(ak["batch_size"]))
            meta["algo_kwargs"] = run_meta["algo_kwargs"] = ak
        if meta.get("features_extractor"):  # the class for SB3, its name and kwargs for the metadata
            from .attention import policy_kwargs_for

            pk, meta["policy_kwargs"] = policy_kwargs_for(meta["features_extractor"], pk, venv.sim.obs_dim)
            run_meta["policy_kwargs"] = meta["policy_kwargs"]
        try:
            model = Algo("MlpPolicy", venv_m, seed=int(seed), device="cpu", policy_kwargs=pk, tensorboard_log=tb,
                         verbose=verbose, **ak)
        except (TypeError, ValueError, AssertionError) as exc:
            venv_m.close()
            raise InputError("algo_kwargs", f"{Algo.__name__} rejected the settings algo_kwargs={ak!r}, "
                                            f"policy_kwargs={pk!r}: {exc}") from None
        if residual:
            init_residual_model(model, meta["log_std_init"])

    done_before = int(model.num_timesteps)
    remaining = int(timesteps) - done_before
    evaluations: list[dict[str, Any]] = []
    last_ckpt: list[Path | None] = [None]

    CheckpointCb, EvalCb, TqdmCb, TrainedStepsCb = _callbacks()
    trained = TrainedStepsCb()

    def save_checkpoint() -> Path:
        """Checkpoint at the trained timesteps. The replay buffer (SAC) goes first, under its
        step's name, so that a visible checkpoint always has its buffer."""
        n = int(trained.trained)
        rb = _replay_buffer_path(ckpt_dir, n)
        if save_replay_buffer and algo == "sac":
            with atomic_path(rb, suffix=".tmp.pkl") as tmp:
                model.save_replay_buffer(str(tmp))
                fsync_file(tmp)
        p = save_model(model, ckpt_dir / f"step_{n}.zip", run_meta, num_timesteps=n)
        if save_replay_buffer and algo == "sac":  # keep the latest buffer only (they are large)
            for old in ckpt_dir.glob("replay_buffer*.pkl"):
                if old != rb:
                    with contextlib.suppress(OSError):
                        old.unlink()
        last_ckpt[0] = p
        return p

    eval_seeds = [EVAL_SEED_BASE + i for i in range(int(eval_episodes))]
    eval_plan = [(scenario, env_kwargs_full, eval_seeds)]
    if eval_suite is not None:  # validation suite: its scenarios and seeds, the run's decision settings
        from .evaluate import POLICY_ENV_KEYS
        from .suites import get_suite

        keep = {k: v for k, v in env_kwargs_full.items() if k in POLICY_ENV_KEYS}
        eval_plan = [(e.scenario, {**e.scenario_options, **e.env_kwargs, **keep}, list(e.seeds))
                     for e in get_suite(eval_suite)]
        eval_seeds = [s for _, _, seeds in eval_plan for s in seeds]

    def run_plan(policy: Any) -> list:
        return [m for sc, kw, seeds in eval_plan for m in run_episodes(policy, sc, kw, seeds)]

    ref_summary: dict[str, Any] | None = None
    if (eval_every or 0) > 0 and eval_episodes > 0 and reference_spec is not None:
        ref_summary = summarise_metrics(run_plan(make_reference_policy(reference_spec)))

    def evaluate() -> dict[str, Any]:
        pol = LearnedPolicy(model, meta, reference=make_reference_policy(reference_spec) if residual else None)
        t0 = time.perf_counter()
        summ = summarise_metrics(run_plan(pol))
        rec = {"timesteps": int(model.num_timesteps), "wall_time": time.time(), "eval_s": time.perf_counter() - t0,
               "policy": summ, "reference": ref_summary, "reference_name": reference_spec, "seeds": eval_seeds,
               "eval_suite": eval_suite}
        append_jsonl(out_dir / "eval_log.jsonl", rec)
        evaluations.append(rec)
        return rec

    cbs: list[Any] = [trained]
    if checkpoint_every and checkpoint_every > 0:
        cbs.append(CheckpointCb(checkpoint_every, save_checkpoint))
    do_eval = bool(eval_every and eval_every > 0 and eval_episodes > 0)
    if do_eval:
        cbs.append(EvalCb(eval_every, evaluate))
    bar = TqdmCb(int(timesteps)) if progress_bar else None
    if bar is not None:
        cbs.append(bar)
    cbs.extend(callbacks or [])

    interrupted = False
    trained.trained = done_before
    try:
        with _sigterm_as_interrupt():
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=CallbackList(cbs),
                            reset_num_timesteps=start_from is None,
                            tb_log_name=algo.upper() + ("_residual" if residual else ""), progress_bar=False)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (turned into one): save what was trained
        interrupted = True
        with _sigterm_as_interrupt():
            save_checkpoint()
    finally:
        if bar is not None:
            bar.close()

    model_path = None
    if not interrupted:
        final = out_dir / "model.zip"
        if remaining > 0 or start_from != final:
            if do_eval:
                evaluate()
            model_path = save_model(model, final, run_meta)
        else:  # resumed a finished run: nothing to do
            model_path = final
    venv_m.close()
    done = trained.trained if interrupted else int(model.num_timesteps)
    return TrainResult(model=model, out_dir=out_dir, model_path=model_path, num_timesteps=int(done),
                       interrupted=interrupted, checkpoint=last_ckpt[0], evaluations=evaluations)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While active, SIGTERM (what ``timeout``, ``kill`` and schedulers send) raises
    KeyboardInterrupt like Ctrl-C, so the run saves a checkpoint. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _fitting_batch_size(rollout: int, wanted: int) -> int:
    """The largest minibatch size <= ``wanted`` that divides the PPO rollout (no ragged batch)."""
    for b in range(min(wanted, rollout), 0, -1):
        if rollout % b == 0:
            return b
    return 1


def _report_differences(meta: dict[str, Any], **given: Any) -> None:
    diffs = [f"{k}: stored {meta.get(k)!r}, given {v!r}" for k, v in given.items()
             if k in meta and v is not None and meta.get(k) != v]
    if diffs:
        warnings.warn("resume: using the run's stored settings; differing arguments ignored: " + "; ".join(diffs),
                      stacklevel=3)


# ---------------------------------------------------------------------- CLI helpers
def add_train_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``nfair train`` options to ``parser`` (used by ``training/cli.py``)."""
    parser.add_argument("--algo", choices=["ppo", "sac"], default="ppo", help="RL algorithm (default ppo)")
    parser.add_argument("--residual", action="store_true", help="learn a residual on top of the NF controller")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"scenario name or JSON path (default {DEFAULT_SCENARIO})")
    parser.add_argument(
        "--timesteps", type=int_at_least(1), default=200_000, help="total aircraft-steps (default 200000)"
    )
    parser.add_argument("--seed", type=int_at_least(0, MAX_SEED), default=0, help="random seed (default 0)")
    parser.add_argument("--out", required=True, help="run directory")
    parser.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    parser.add_argument("--n-envs", type=int_at_least(1, 4096), default=8, help="env copies (default 8)")
    parser.add_argument("--substeps", type=int_at_least(1), default=DEFAULT_ENV_KWARGS["substeps"],
                        help=f"integration substeps per decision (default {DEFAULT_ENV_KWARGS['substeps']})")
    parser.add_argument("--n-aircraft", type=int_at_least(1), default=None,
                        help="aircraft per copy (scenarios that accept it)")
    parser.add_argument("--max-steps", type=int_at_least(1), default=None, help="env steps before truncation")
    parser.add_argument("--scenario-options", default=None,
                        help='scenario family options as JSON, e.g. \'{"density": 20}\' (random_atc)')
    parser.add_argument("--algo-kwargs", default=None,
                        help='SB3 algorithm settings as JSON, e.g. \'{"learning_rate": 1e-4}\' (override the defaults)')
    parser.add_argument("--final-episodes", type=int_at_least(0), default=10,
                        help="at the end, score model vs NF vs direct on this many held-out seeds (0 = off)")
    parser.add_argument("--reward-weights", default=None,
                        help='reward weights as JSON, e.g. \'{"los": -5}\' (names: nfair_env.rewards)')
    parser.add_argument("--eval-every", type=int_at_least(0), default=20_000,
                        help="timesteps between evaluations (0 = off)")
    parser.add_argument("--eval-episodes", type=int_at_least(0), default=5, help="episodes per evaluation")
    parser.add_argument("--eval-suite", default=None,
                        help="evaluate on a validation suite (atc5-val, atc10-val, atc20-val) instead of "
                             "--eval-episodes seeds of the training scenario")
    parser.add_argument("--checkpoint-every", type=int_at_least(0), default=50_000,
                        help="timesteps between checkpoints (0 = off)")
    parser.add_argument("--scale", type=positive_float, default=DEFAULT_SCALE, help="residual scale (action units)")
    parser.add_argument("--no-nf-obs", action="store_true",
                        help="residual: do not append the NF action to the observation")
    parser.add_argument("--safety-sep", type=positive_float, default=None,
                        help="residual: use the pure NF action when a neighbour is within this normalised separation")
    parser.add_argument("--safety-case2", action="store_true",
                        help="residual: use the pure NF action where the NF is in case 2 of its speed law")
    parser.add_argument("--schedule", choices=["nf", "nf-near", "mvp", "mvp-params"], default=None,
                        help="learn a schedule of a resolver's parameter per aircraft: 'nf' (its sensing radius, "
                             "10-40 NM), 'nf-near' (7-20 NM), 'mvp' (its share of the resolution dv) or 'mvp-params' "
                             "(MVP's look-ahead, dv share and horizontal/3D method together); PPO, discrete "
                             "choices (training/schedule.py)")
    parser.add_argument("--decision-every", type=int_at_least(1, 10_000), default=1,
                        help="simulator steps per decision, the action held while the reference/base resolver flies "
                             "every step (default 1)")
    parser.add_argument("--cooperation", type=float, default=0.5,
                        help="schedule: weight in [0, 1] of the copy's mean reward in each aircraft's (default 0.5)")
    parser.add_argument("--gamma", type=float, default=None, help="discount (shortcut for --algo-kwargs gamma)")
    parser.add_argument("--reference", default=None,
                        help="reference policy: auto, nf, direct or module:Class (residual runs, and the comparison "
                             "in evaluations; default auto)")
    parser.add_argument("--trust-model-code", action="store_true",
                        help="--resume: allow a checkpoint that needs unpickling or names a module:Class reference "
                             "(runs code from the files; only for files you trust, docs/models.md)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    parser.add_argument("--verbose", type=int_at_least(0, 2), default=0)
    return parser


def run_train(args: argparse.Namespace) -> int:
    """Run :func:`train` from parsed :func:`add_train_arguments` options; returns an exit code.

    Raises:
        ValueError: an option that does not apply (``--reference`` where nothing uses it,
            residual-only options without ``--residual``) or a bad value.
    """
    if not args.residual:
        unused = [opt for opt, given in (("--scale", args.scale != DEFAULT_SCALE), ("--no-nf-obs", args.no_nf_obs),
                                         ("--safety-sep", args.safety_sep is not None),
                                         ("--safety-case2", args.safety_case2)) if given]
        if args.reference is not None and (args.eval_every == 0 or args.eval_episodes == 0):
            unused.append("--reference")
        if unused:
            raise InputError(unused[0], f"{', '.join(unused)} {'applies' if len(unused) == 1 else 'apply'} only to "
                                        "--residual runs"
                             + (" (or, for --reference, to evaluations: --eval-every > 0)"
                                if "--reference" in unused else ""))
    if args.schedule is None and args.cooperation != 0.5:
        raise InputError("--cooperation", "--cooperation applies only to --schedule runs")
    if args.schedule is not None and args.residual:
        raise InputError("--schedule", "--schedule and --residual are different policy kinds: choose one")
    reference = args.reference or "auto"
    env_kwargs: dict[str, Any] = {"substeps": args.substeps}
    if args.n_aircraft is not None:
        env_kwargs["n_aircraft"] = args.n_aircraft
    if args.max_steps is not None:
        env_kwargs["max_steps"] = args.max_steps
    if args.reward_weights:
        env_kwargs["reward_weights"] = json_object_option(args.reward_weights, "--reward-weights")
    if args.schedule is not None and not args.reward_weights:
        from .schedule import SCHEDULE_REWARD_WEIGHTS

        env_kwargs["reward_weights"] = dict(SCHEDULE_REWARD_WEIGHTS)
    algo_kwargs = json_object_option(args.algo_kwargs, "--algo-kwargs") if args.algo_kwargs else None
    if args.gamma is not None:
        algo_kwargs = {**(algo_kwargs or {}), "gamma": args.gamma}
    for key, value in json_object_option(args.scenario_options, "--scenario-options").items() \
            if getattr(args, "scenario_options", None) else ():
        env_kwargs[key] = value
    from .config import ResidualConfig, TrainConfig

    residual = (ResidualConfig(scale=args.scale, obs_includes_nf_action=not args.no_nf_obs,
                               safety_sep=args.safety_sep, safety_case2=args.safety_case2)
                if args.residual else None)
    config = TrainConfig(
        algo=args.algo, scenario=args.scenario, timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs,
        env_kwargs=env_kwargs, decision_every=args.decision_every, reference=reference,
        residual=residual, schedule=args.schedule, cooperation=args.cooperation, eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, checkpoint_every=args.checkpoint_every, algo_kwargs=algo_kwargs,
        eval_suite=args.eval_suite,
    )
    res = train(config, out_dir=args.out, resume=args.resume, progress_bar=not args.no_progress,
                tensorboard=not args.no_tensorboard, verbose=args.verbose, trust_code=args.trust_model_code)
    if res.interrupted:
        print(f"interrupted at {res.num_timesteps} timesteps; checkpoint {res.checkpoint}; "
              f"continue with --resume --out {res.out_dir}")
        return 130
    print(f"trained {res.num_timesteps} timesteps; model {res.model_path}")
    if res.evaluations:
        last = res.evaluations[-1]
        print("eval:", json.dumps({"policy": last["policy"], "reference": last["reference"]}, indent=1))
    if args.final_episodes:
        # a module:Class reference was named on this command line: this run's own model may import it
        print(final_scoreboard(res.model_path, args.scenario, args.out, args.final_episodes,
                               {"n_aircraft": args.n_aircraft} if args.n_aircraft is not None else {},
                               trust_code=args.trust_model_code or ":" in reference))
    return 0


def final_scoreboard(model_path, scenario, out_dir, episodes: int, scenario_options: dict, seed: int = 10_000,
                     trust_code: bool = False) -> str:
    """Score the trained model, NF and direct-to-goal on ``episodes`` held-out seeds (from 10,000)
    of the training scenario; writes OUT/final/<policy>/results.json and OUT/scoreboard.{md,png}."""
    from .evaluate import evaluate
    from .scoreboard import scoreboard

    out = Path(out_dir)
    paths = []
    for name, spec in (("model", str(model_path)), ("nf", "nf"), ("direct", "direct")):
        evaluate(spec, scenario, episodes, seed, out / "final" / name, scenario_options, progress=False,
                 trust_code=trust_code)
        paths.append(out / "final" / name / "results.json")
    return scoreboard(paths, out, baseline="nf")
