"""Seeded evaluation of a policy with the env's own scoring, and summaries with confidence intervals.

Every number comes from :meth:`nfair_env.env.NfairParallelEnv.episode_metrics`, computed by
the env from the trajectories, never by the policy. Policies: "nf" (the paper's law,
faithful), "nf-forward" (NF_SPEC §9.1's forward-flight variant), "nf-aircraft" (the faithful
law with the turn-to-descend rule for aircraft that cannot reverse), "nf-aircraft-atc" (that law
with the ATC preset chosen on the validation seeds atc5-val: d_s = 20 NM), "direct" (direct to goal,
no avoidance), or a path to a saved model (``DIR/model.zip``, see :mod:`training.models`).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from nfair_env.fileio import write_json_atomic

#: Scalar metrics shown in tables and scoreboards, with a short label and whether higher is better.
TABLE_METRICS: list[tuple[str, str]] = [
    ("min_separation", "min sep"),
    ("los_count", "LoS"),
    ("los_seconds", "LoS time"),
    ("collisions", "collisions"),
    ("arrival_rate", "arrival"),
    ("mean_path_efficiency", "path eff"),
    ("mean_time_to_goal", "time to goal"),
    ("mean_control_effort_omega", "effort |omega|"),
    ("limit_violations", "limit viol"),
]


def make_policy(spec: str):
    """A policy from a name ("nf", "nf-forward", "nf-aircraft", "nf-aircraft-atc", "direct", "mvp",
    "mvp-3d") or a saved-model path."""
    if spec == "nf":
        from baselines.nf_controller import NFPolicy

        return NFPolicy()
    if spec in ("nf-forward", "nf-aircraft"):
        from baselines.nf_controller import NFOptions, NFPolicy

        return NFPolicy(options=NFOptions(law=spec[3:]))
    if spec == "nf-aircraft-atc":
        from baselines.nf import nf_aircraft_atc

        return nf_aircraft_atc()
    if spec == "direct":
        from baselines.direct import DirectPolicy

        return DirectPolicy()
    if spec in ("mvp", "mvp-3d"):
        from baselines.mvp import MVPOptions, MVPPolicy

        return MVPPolicy(MVPOptions(method="horizontal" if spec == "mvp" else "3d"))
    p = Path(spec)
    if p.suffix == ".zip" or p.is_dir():
        if not (p.exists() or p.with_suffix(".zip").exists()):
            raise ValueError(f"--policy: saved model {spec!r} does not exist")
        from .models import load_policy

        return load_policy(p)
    raise ValueError(f"--policy must be 'nf', 'nf-forward', 'nf-aircraft', 'nf-aircraft-atc', 'direct', 'mvp', "
                     f"'mvp-3d' or a path to a saved model .zip, got {spec!r}")


#: Env settings that are part of a learned policy's interface (decision rate, observation).
POLICY_ENV_KEYS = ("substeps", "n_neighbours", "sensing_radius", "obs_clip")


def policy_env_kwargs(policy) -> dict[str, Any]:
    """The env settings a saved model was trained with and must be evaluated with."""
    meta = getattr(policy, "meta", None) or {}
    return {k: v for k, v in (meta.get("env_kwargs") or {}).items() if k in POLICY_ENV_KEYS}


def run_episode(env, policy, seed: int) -> dict[str, Any]:
    """Run one seeded episode to its end (the env truncates, so this terminates).

    Returns:
        {"seed", "metrics" (EpisodeMetrics dict), "policy_stats" (dict, if the policy has
        ``episode_stats()``), "wall_s"}.
    """
    t0 = time.perf_counter()
    env.reset(seed=seed)
    policy.reset(env)
    while env.agents:
        env.step(policy.act(env))
    out: dict[str, Any] = {"seed": int(seed), "metrics": env.episode_metrics().to_dict()}
    stats = getattr(policy, "stats", None)
    if stats is not None and hasattr(stats, "as_dict"):
        d = stats.as_dict()
        d.update({f"{k}_rate": v for k, v in stats.rates().items()} if hasattr(stats, "rates") else {})
        out["policy_stats"] = d
    out["wall_s"] = time.perf_counter() - t0
    m = out["metrics"]
    m["mean_control_effort_omega"] = float(np.mean(m["control_effort_omega"]))
    return out


def mean_ci(values: Iterable[float | None], confidence: float = 0.95) -> dict[str, float | int | None]:
    """Mean and Student-t confidence half-width of the finite values (None if there are none)."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"mean": None, "ci": None, "n": 0}
    if x.size == 1:
        return {"mean": float(x[0]), "ci": None, "n": 1}
    from scipy import stats

    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return {"mean": float(x.mean()), "ci": half, "n": int(x.size)}


def summarise(episodes: list[dict[str, Any]]) -> dict[str, dict]:
    """Mean and 95% CI over episodes of every scalar metric (and of summed policy stats)."""
    keys = [k for k, v in episodes[0]["metrics"].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    keys += [k for k, v in episodes[0]["metrics"].items() if v is None and k not in keys]
    out = {k: mean_ci(e["metrics"].get(k) for e in episodes) for k in keys}
    stats0 = episodes[0].get("policy_stats")
    if stats0:
        for k, v in stats0.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[f"policy.{k}"] = mean_ci(e["policy_stats"][k] for e in episodes)
    return out


def evaluate(
    policy_spec: str,
    scenario: str,
    episodes: int,
    seed: int,
    out_dir: str | Path | None = None,
    scenario_options: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run ``episodes`` seeded episodes (seeds seed, seed+1, ...) and summarise them.

    Writes ``out_dir/results.json`` atomically (per-episode metrics, summary) if given.
    """
    import nfair_env

    from nfair_env.validation import require_int

    require_int("episodes", episodes, min_value=1)
    require_int("seed", seed, min_value=0, max_value=2**32 - 1 - episodes)
    policy = make_policy(policy_spec)
    env_kwargs = {**policy_env_kwargs(policy), **(env_kwargs or {})}
    env = nfair_env.parallel_env(scenario=scenario, **env_kwargs, **(scenario_options or {}))
    seeds = range(seed, seed + episodes)
    if progress:
        from tqdm.auto import tqdm

        seeds = tqdm(seeds, desc=f"{policy_spec} on {scenario}", unit="ep")
    eps = [run_episode(env, policy, s) for s in seeds]
    result = {
        "policy": policy_spec,
        "scenario": scenario,
        "scenario_options": scenario_options or {},
        "env_kwargs": env_kwargs or {},
        "seeds": [seed, seed + episodes - 1],
        "summary": summarise(eps),
        "episodes": eps,
    }
    if out_dir is not None:
        write_json_atomic(Path(out_dir) / "results.json", result)
    return result


def evaluate_suite(
    policy_spec: str, suite: str, out_dir: str | Path | None = None, progress: bool = True,
    env_kwargs: dict[str, Any] | None = None, max_episodes: int | None = None,
) -> dict[str, Any]:
    """Evaluate on a named suite (:mod:`training.suites`): its scenarios and fixed seeds.

    Writes ``out_dir/results.json`` (scenario = the suite name; each episode records its
    scenario) if given. ``max_episodes`` truncates each entry's seed list (for quick looks).
    """
    import nfair_env

    from .suites import get_suite

    from nfair_env.validation import require_int

    require_int("max_episodes", max_episodes, min_value=1, allow_none=True)
    entries = get_suite(suite)
    policy = make_policy(policy_spec)
    env_kwargs = {**policy_env_kwargs(policy), **(env_kwargs or {})}
    eps: list[dict[str, Any]] = []
    jobs = [(e, s) for e in entries for s in e.seeds[: max_episodes or None]]
    it = jobs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(jobs, desc=f"{policy_spec} on {suite}", unit="ep")
    envs: dict[int, Any] = {}
    for entry, seed in it:
        key = id(entry)
        if key not in envs:
            envs[key] = nfair_env.parallel_env(scenario=entry.scenario, **{**entry.env_kwargs, **env_kwargs},
                                               **entry.scenario_options)
        ep = run_episode(envs[key], policy, seed)
        ep["scenario"] = entry.scenario
        eps.append(ep)
    result = {
        "policy": policy_spec, "scenario": suite, "suite": [e.__dict__ | {"seeds": list(e.seeds)} for e in entries],
        "env_kwargs": env_kwargs or {}, "seeds": [0, len(eps) - 1], "summary": summarise(eps), "episodes": eps,
    }
    if out_dir is not None:
        write_json_atomic(Path(out_dir) / "results.json", result)
    return result


def format_table(results: list[dict[str, Any]], metrics: list[tuple[str, str]] = TABLE_METRICS) -> str:
    """A markdown table: one row per result, mean +/- 95% CI per metric."""
    head = "| policy | scenario | episodes | " + " | ".join(lbl for _, lbl in metrics) + " |"
    sep = "|" + "---|" * (3 + len(metrics))
    rows = [head, sep]
    for r in results:
        cells = []
        for key, _ in metrics:
            s = r["summary"].get(key, {"mean": None})
            if s["mean"] is None:
                cells.append("n/a")
            elif s.get("ci") is None:
                cells.append(f"{s['mean']:.3g}")
            else:
                cells.append(f"{s['mean']:.3g} ± {s['ci']:.2g}")
        n = r["seeds"][1] - r["seeds"][0] + 1
        rows.append(f"| {r['policy']} | {r['scenario']} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(rows)
