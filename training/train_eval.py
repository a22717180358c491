"""The evaluations of a training run: during it (``eval_log.jsonl``) and the final scoreboard.

During a run, :class:`RunEvaluator` scores the current policy (deterministic, on fixed seeds:
``EVAL_SEED_BASE + i``, or a validation suite's) and appends one JSON line per evaluation, with
the reference policy's numbers on the same seeds (computed once, at the start). After a run,
:func:`final_scoreboard` scores the model, NF and direct-to-goal on held-out seeds.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .models import LearnedPolicy
from .residual import make_reference_policy

#: Seeds of the evaluation episodes (disjoint from the training reset seeds in practice).
EVAL_SEED_BASE = 1_000_000


def run_episodes(policy: Any, scenario: Any, env_kwargs: dict[str, Any], seeds: Sequence[int]) -> list:
    """One episode per seed with ``policy``; the env's ``EpisodeMetrics`` of each.

    Through the one evaluator, :func:`training.evaluate.evaluate_seeds`: a batched reference
    (NF, direct, MVP) flies all seeds as one simulator batch, a learned policy one env per seed.
    """
    from dataclasses import fields

    from nfair_env.metrics import EpisodeMetrics

    from .evaluate import evaluate_seeds

    names = {f.name for f in fields(EpisodeMetrics)}
    eps, _ = evaluate_seeds(
        getattr(policy, "name", "policy"), scenario, [int(s) for s in seeds], env_kwargs=env_kwargs, policy=policy
    )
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


def eval_plan(
    scenario: Any, env_kwargs: dict[str, Any], episodes: int, suite: str | None
) -> tuple[list[tuple[Any, dict[str, Any], list[int]]], list[int]]:
    """What a run evaluates on: ``([(scenario, env_kwargs, seeds), ...], all seeds)``.

    ``episodes`` seeds ``EVAL_SEED_BASE + i`` of the training scenario, or, with ``suite`` (a
    validation suite of :mod:`training.suites`), its scenarios and seeds with the run's decision
    settings (:data:`training.evaluate.POLICY_ENV_KEYS` of ``env_kwargs``).
    """
    seeds = [EVAL_SEED_BASE + i for i in range(int(episodes))]
    plan = [(scenario, env_kwargs, seeds)]
    if suite is not None:
        from .evaluate import POLICY_ENV_KEYS
        from .suites import get_suite

        keep = {k: v for k, v in env_kwargs.items() if k in POLICY_ENV_KEYS}
        plan = [(e.scenario, {**e.scenario_options, **e.env_kwargs, **keep}, list(e.seeds)) for e in get_suite(suite)]
        seeds = [s for _, _, ss in plan for s in ss]
    return plan, seeds


class RunEvaluator:
    """Scores a run's current policy on its :func:`eval_plan` and logs each record.

    Args:
        model: the SB3 model being trained. meta: the run's metadata (how to rebuild its policy).
        scenario, env_kwargs, episodes, suite: see :func:`eval_plan`.
        reference_spec: the comparison policy (None: no comparison). residual: the policy is a
            residual on ``reference_spec``. out_dir: the run directory (``eval_log.jsonl``).
        compare: score the reference once now (the run evaluates at all).
    """

    def __init__(
        self,
        model: Any,
        meta: dict[str, Any],
        scenario: Any,
        env_kwargs: dict[str, Any],
        episodes: int,
        suite: str | None,
        reference_spec: str | None,
        residual: bool,
        out_dir: Path,
        compare: bool,
    ) -> None:
        self.model, self.meta, self.suite = model, meta, suite
        self.reference_spec, self.residual, self.out_dir = reference_spec, residual, out_dir
        self.plan, self.seeds = eval_plan(scenario, env_kwargs, episodes, suite)
        #: The records written by this evaluator.
        self.records: list[dict[str, Any]] = []
        self.reference: dict[str, Any] | None = None
        if compare and reference_spec is not None:
            self.reference = summarise_metrics(self._run(make_reference_policy(reference_spec)))

    def _run(self, policy: Any) -> list:
        return [m for sc, kw, seeds in self.plan for m in run_episodes(policy, sc, kw, seeds)]

    def __call__(self) -> dict[str, Any]:
        """Evaluate now; the record (also appended to ``eval_log.jsonl``)."""
        # a residual's reference always loads (the run refuses to start otherwise)
        ref = make_reference_policy(str(self.reference_spec)) if self.residual else None
        pol = LearnedPolicy(self.model, self.meta, reference=ref)
        t0 = time.perf_counter()
        summ = summarise_metrics(self._run(pol))
        rec = {
            "timesteps": int(self.model.num_timesteps),
            "wall_time": time.time(),
            "eval_s": time.perf_counter() - t0,
            "policy": summ,
            "reference": self.reference,
            "reference_name": self.reference_spec,
            "seeds": self.seeds,
            "eval_suite": self.suite,
        }
        append_jsonl(self.out_dir / "eval_log.jsonl", rec)
        self.records.append(rec)
        return rec


def final_scoreboard(
    model_path, scenario, out_dir, episodes: int, scenario_options: dict, seed: int = 10_000, trust_code: bool = False
) -> str:
    """Score the trained model, NF and direct-to-goal on ``episodes`` held-out seeds (from 10,000)
    of the training scenario; writes OUT/final/<policy>/results.json and OUT/scoreboard.{md,png}."""
    from .evaluate import evaluate
    from .scoreboard import scoreboard

    out = Path(out_dir)
    paths: list[str | Path] = []
    for name, spec in (("model", str(model_path)), ("nf", "nf"), ("direct", "direct")):
        evaluate(
            spec,
            scenario,
            episodes,
            seed,
            out / "final" / name,
            scenario_options,
            progress=False,
            trust_code=trust_code,
        )
        paths.append(out / "final" / name / "results.json")
    return scoreboard(paths, out, baseline="nf")
