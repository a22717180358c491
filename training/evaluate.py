"""Seeded evaluation of a policy with the env's own scoring, and summaries with confidence intervals.

Every number comes from the simulator's episode metrics
(:class:`~nfair_env.metrics.EpisodeMetrics`), computed from the trajectories, never by the
policy. Policies: "nf" (the paper's law, faithful), "nf-forward" (docs/design/nf.md §9.1's
forward-flight variant), "nf-aircraft" (the faithful law with the turn-to-descend rule for
aircraft that cannot reverse), "nf-aircraft-atc" (that law with the ATC preset chosen on the
validation seeds atc5-val: d_s = 20 NM), "direct" (direct to goal, no avoidance), "mvp" /
"mvp-3d" (BlueSky-equivalent MVP), or a path to a saved model (``DIR/model.zip``, see
:mod:`training.models`).

Two paths, one set of records (:func:`evaluate_seeds` picks):

* **batched** (policies with ``batched = True``: the batched protocol of :mod:`baselines.base`,
  whose copies do not interact): all seeds of a scenario are the B copies of one
  :class:`nfair_env.sim.Simulator` with ``autoreset_mode="disabled"``, copy b reset with seed
  s_b, stepped together until every copy's episode is over (:func:`run_batch`);
* **sequential** (everything else, e.g. plain and residual learned models, whose network
  would see a different batch): one PettingZoo env, one episode per seed (:func:`run_episode`).

Both fly the policy through the one adapter, :mod:`baselines.adapter` (``policy.act(env)`` is
:func:`baselines.adapter.act` on one env).

Copy b of a batch is bit-identical to the single env seeded s_b, so both paths give the same
per-episode metrics for the same policy (``tests/test_evaluate.py``). Per-episode
``policy_stats`` exist only on the sequential path: a batched policy counts over all its
copies, so the batched path records its counters once per batch (``result["batches"]``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from nfair_env.fileio import write_json_atomic

from .provenance import provenance

#: Scalar metrics shown in tables and scoreboards, with a short label and whether higher is better.
TABLE_METRICS: list[tuple[str, str]] = [
    ("min_separation", "min sep"),
    ("los_count", "LoS"),
    ("los_seconds", "LoS time"),
    ("collisions", "collisions"),
    ("arrival_rate", "arrival"),
    ("mean_path_efficiency", "path eff"),
    ("system_path_efficiency", "system path eff"),
    ("mean_time_to_goal", "time to goal"),
    ("mean_control_effort_omega", "effort |omega|"),
    ("limit_violations", "limit viol"),
]


#: The flow metrics (continuous traffic) shown in tables: per flight hour, IPR, DEP, extra distance.
FLOW_TABLE_METRICS: list[tuple[str, str]] = [
    ("flights", "flights"),
    ("flight_hours", "flight h"),
    ("mean_density", "density"),
    ("conflicts_per_flight_hour", "conflicts/h"),
    ("los_per_flight_hour", "LoS/h"),
    ("nmac_per_flight_hour", "NMAC/h"),
    ("ipr", "IPR"),
    ("dep", "DEP"),
    ("mean_extra_distance", "extra dist %"),
    ("mean_extra_time", "extra time %"),
    ("arrival_share", "arrival"),
    ("spawn_delays", "spawn delays"),
]


def make_policy(spec: str, trust_code: bool = False):
    """A policy from a registered name (:data:`baselines.registry.REFERENCE_NAMES`: "nf",
    "nf-forward", "nf-aircraft", "nf-aircraft-atc", "nf-aircraft-d10", "direct", "mvp", "mvp-3d") or a
    saved-model path (loaded safely, :func:`training.models.load_policy`; ``trust_code`` as there)."""
    from baselines.registry import REFERENCE_POLICIES, make_reference_policy

    if spec in REFERENCE_POLICIES:
        return make_reference_policy(spec)
    p = Path(spec)
    if p.suffix == ".zip" or p.is_dir():
        if not (p.exists() or p.with_suffix(".zip").exists()):
            raise ValueError(f"--policy: saved model {spec!r} does not exist")
        from .models import load_policy

        return load_policy(p, trust_code=trust_code)
    raise ValueError(f"--policy must be one of {', '.join(REFERENCE_POLICIES)} or a path to a saved model .zip, "
                     f"got {spec!r}")


#: Env settings that are part of a learned policy's interface (decision rate, observation).
POLICY_ENV_KEYS = ("substeps", "n_neighbours", "sensing_radius", "obs_clip")


def policy_env_kwargs(policy) -> dict[str, Any]:
    """The env settings a saved model was trained with and must be evaluated with."""
    meta = getattr(policy, "meta", None) or {}
    return {k: v for k, v in (meta.get("env_kwargs") or {}).items() if k in POLICY_ENV_KEYS}


def run_episode(env, policy, seed: int) -> dict[str, Any]:
    """Run one seeded episode to its end (the env truncates, so this terminates).

    The loop runs until ``env.episode_over`` (flows: ``env.agents`` may be empty for a while
    between flights), bounded by the env's horizon.

    Returns:
        {"seed", "metrics" (EpisodeMetrics dict), "policy_stats" (dict, if the policy has
        ``episode_stats()``), "wall_s"}.
    """
    t0 = time.perf_counter()
    env.reset(seed=seed)
    policy.reset(env)
    for _ in range(env.max_steps + 1):  # bounded: the env ends the episode at max_steps
        if env.episode_over:
            break
        env.step(policy.act(env) if env.agents else {})
    if not env.episode_over:  # pragma: no cover - guarded by the env's truncation
        raise RuntimeError(f"seed {seed}: the episode did not end within max_steps = {env.max_steps}")
    out: dict[str, Any] = {"seed": int(seed), "metrics": flat_metrics(env.episode_metrics())}
    stats = getattr(policy, "stats", None)
    if stats is not None and hasattr(stats, "as_dict"):
        d = stats.as_dict()
        d.update({f"{k}_rate": v for k, v in stats.rates().items()} if hasattr(stats, "rates") else {})
        out["policy_stats"] = d
    out["wall_s"] = time.perf_counter() - t0
    return out


def flat_metrics(em: Any) -> dict[str, Any]:
    """An episode's metrics dict for ``results.json``: the EpisodeMetrics fields, the derived
    table scalars and, for timed traffic (flows), the flow metrics at the top level
    (``flights``, ``los_per_flight_hour``, ``ipr``, ..., ``flights_list``, ``flight_records``)."""
    m = em.to_dict()
    flow = m.pop("flow", None)
    _add_derived(m)
    if flow:
        m.update(flow)
    return m


def add_dep(episodes: list[dict[str, Any]], reference: list[dict[str, Any]]) -> None:
    """Set each episode's ``dep`` = conflicts / conflicts of the same seed without resolution - 1
    (the domino effect parameter; None where the unresolved traffic had no conflict)."""
    by_seed = {e["seed"]: e["metrics"].get("conflicts") for e in reference}
    for e in episodes:
        c, c0 = e["metrics"].get("conflicts"), by_seed.get(e["seed"])
        e["metrics"]["dep"] = (c / c0 - 1.0) if c is not None and c0 else None


def _add_derived(m: dict[str, Any]) -> None:
    """Scalars derived from an EpisodeMetrics dict for the tables (in place)."""
    m["mean_control_effort_omega"] = float(np.mean(m["control_effort_omega"]))


#: Evaluation paths of :func:`evaluate_seeds`.
MODES = ("auto", "batched", "sequential")


def is_batched(policy: Any) -> bool:
    """True for policies the evaluator may run as one batch (``batched = True``: a
    :class:`baselines.base.Policy` or :class:`~baselines.base.ObservingPolicy` whose copies'
    results do not depend on the batch)."""
    from baselines.base import ObservingPolicy, Policy

    return bool(getattr(policy, "batched", False)) and isinstance(policy, (Policy, ObservingPolicy))


def run_batch(
    policy: Any,
    scenario: Any,
    seeds: Sequence[int],
    scenario_options: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    observer: Any = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run one seeded episode per seed as the B = len(seeds) copies of one Simulator.

    The copies are reset with ``seed=[s_0, ..., s_{B-1}]`` (copy b draws exactly the
    scenario of ``parallel_env(...).reset(seed=s_b)``), with ``autoreset_mode="disabled"``
    so a finished copy stays finished, and stepped together until every copy's episode is
    over. Actions: :func:`baselines.adapter.policy_actions` of ``sim.traffic``,
    ``sim.scenarios`` and ``sim.observe`` (zeros where inactive). Metrics:
    ``sim.last_episode_metrics[b]``, taken on the step copy b ended.

    Args:
        policy: a batched policy (``batched = True``); use a fresh one per call (its
            memory and counters then cover exactly this batch).
        scenario: a registered scenario name, JSON path or Scenario.
        seeds: B >= 1 episode seeds (integers >= 0).
        scenario_options: family options (e.g. ``n_aircraft``).
        env_kwargs: :class:`~nfair_env.config.EnvConfig` fields (and, as in
            ``nfair_env.parallel_env``, any further scenario options).
        observer: optional ``observer(sim, policy)``, called after every decision of the policy
            (before the step; ``nfair replay`` reads the history and the policy's overlay).

    Returns:
        (episodes, batch): per-seed records in seed order, each ``{"seed", "metrics",
        "wall_s"}`` (``wall_s`` = the batch's wall time / B), and the batch record
        ``{"seeds", "steps", "wall_s", "policy_stats"?}``.

    Raises:
        ValueError: no seeds, or a policy without the batched interface.
    """
    import nfair_env
    from baselines.adapter import policy_actions
    from nfair_env.config import EnvConfig
    from nfair_env.sim import Simulator

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    if not is_batched(policy):
        raise ValueError(f"policy {getattr(policy, 'name', policy)!r} is not batched (needs batched = True "
                         "and controls(traffic, scenarios), or actions(traffic, scenarios, observe))")
    t0 = time.perf_counter()
    cfg_kw, opts = nfair_env.split_kwargs({**(env_kwargs or {}), **(scenario_options or {})})
    sim = Simulator(scenario, len(seeds), EnvConfig(**cfg_kw), opts, autoreset_mode="disabled")
    sim.reset(seed=seeds)
    sb = sim.scenarios
    done = np.zeros(sim.num_envs, bool)
    steps = 0
    for _ in range(int(sb.max_steps.max()) + 1):  # every episode is truncated by max_steps
        if done.all():
            break
        a = policy_actions(policy, sim.traffic, sb, sim.observe)  # held for sb.hold_time (dt x substeps)
        if observer is not None:
            observer(sim, policy)
        done |= sim.step(a).episode_over
        steps += 1
    if not done.all():  # pragma: no cover - guarded by the simulator's truncation
        raise RuntimeError(f"copies {np.flatnonzero(~done).tolist()} did not finish within max_steps")
    wall = time.perf_counter() - t0
    eps = []
    for b, s in enumerate(seeds):
        m = flat_metrics(sim.last_episode_metrics[b])
        eps.append({"seed": s, "metrics": m, "wall_s": wall / len(seeds)})
    batch: dict[str, Any] = {"seeds": seeds, "steps": steps, "wall_s": wall}
    stats = getattr(policy, "stats", None)
    if stats is not None and hasattr(stats, "as_dict"):
        d = {k: v for k, v in stats.as_dict().items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        if hasattr(stats, "rates"):
            d.update({f"{k}_rate": v for k, v in stats.rates().items()})
        batch["policy_stats"] = d
    return eps, batch


def evaluate_seeds(
    policy_spec: str,
    scenario: Any,
    seeds: Sequence[int],
    scenario_options: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    mode: str = "auto",
    policy: Any = None,
    progress: Any = None,
    trust_code: bool = False,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The one evaluator: per-seed episode records of ``policy_spec`` on ``scenario``.

    Args:
        policy_spec: a :func:`make_policy` spec (a fresh policy is made per batch).
        scenario, scenario_options, env_kwargs: as :func:`run_batch`.
        seeds: the episode seeds.
        mode: "auto" (batched if the policy is, else sequential), "batched" or "sequential".
        policy: an already made policy for the sequential path (default: make one).
        progress: a tqdm bar to advance by one per episode, or None.
        trust_code: :func:`make_policy`'s.

    Returns:
        (episodes, batches): the records in seed order (:func:`run_episode`'s or
        :func:`run_batch`'s), and the batch records (empty on the sequential path).

    Raises:
        ValueError: unknown mode, or mode "batched" with a policy that is not batched.
    """
    import nfair_env

    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    policy = policy if policy is not None else make_policy(policy_spec, trust_code)
    batched = is_batched(policy) if mode == "auto" else mode == "batched"
    if batched and not is_batched(policy):
        raise ValueError(f"mode 'batched': policy {policy_spec!r} has no batched interface")
    if batched:
        eps, batch = run_batch(policy, scenario, seeds, scenario_options, env_kwargs)
        if progress is not None:
            progress.update(len(eps))
        return eps, [batch]
    env = nfair_env.parallel_env(scenario=scenario, **(env_kwargs or {}), **(scenario_options or {}))
    eps = []
    for s in seeds:
        eps.append(run_episode(env, policy, s))
        if progress is not None:
            progress.update(1)
    return eps, []


def _check_scenario(scenario: Any, scenario_options: dict[str, Any] | None) -> None:
    """Raise the scenario's own ValueError now (its seed-0 draw) for a bad name, file or option."""
    import numpy as np

    from nfair_env.scenarios import make_scenario

    make_scenario(scenario, np.random.default_rng(0), **(scenario_options or {}))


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


def summarise(episodes: list[dict[str, Any]], batches: list[dict[str, Any]] | None = None) -> dict[str, dict]:
    """Mean and 95% CI over episodes of every scalar metric (and of the policy's counters).

    Policy counters: per episode (sequential path) -> their mean and CI; per batch (batched
    path) -> ``policy.K`` = the batches' total of K per episode, ``policy.K_rate`` the
    batches' rates weighted by their episodes, ``policy.K_max`` the largest (no CI: one
    pooled number each).
    """
    keys: list[str] = []
    for e in episodes:  # every scalar key of any episode (older records may lack new fields)
        for k, v in e["metrics"].items():
            if k not in keys and (v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))):
                keys.append(k)
    out = {k: mean_ci(e["metrics"].get(k) for e in episodes) for k in keys}
    stats0 = episodes[0].get("policy_stats")
    if stats0:
        for k, v in stats0.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out[f"policy.{k}"] = mean_ci(e["policy_stats"][k] for e in episodes)
    with_stats = [b for b in (batches or []) if b.get("policy_stats")]
    if with_stats:
        n_eps = sum(len(b["seeds"]) for b in with_stats)
        for k in with_stats[0]["policy_stats"]:
            vals = [(b["policy_stats"].get(k), len(b["seeds"])) for b in with_stats]
            if any(v is None for v, _ in vals):
                continue
            if k.endswith("_rate"):
                mean = sum(v * n for v, n in vals) / n_eps
            elif k.endswith("_max"):  # a maximum over the batch's copies: the largest
                mean = max(v for v, _ in vals)
            else:
                mean = sum(v for v, _ in vals) / n_eps
            out[f"policy.{k}"] = {"mean": float(mean), "ci": None, "n": n_eps}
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
    mode: str = "auto",
    dep: bool = True,
    trust_code: bool = False,
) -> dict[str, Any]:
    """Run ``episodes`` seeded episodes (seeds seed, seed+1, ...) and summarise them.

    ``mode``: :func:`evaluate_seeds`'s (batched policies run as one batch by default).
    ``dep``: on flow traffic, also fly the same demand with ``direct`` and record each
    episode's ``dep`` (:func:`add_dep`; 0 for ``direct`` itself). ``trust_code``: :func:`make_policy`'s.
    Writes ``out_dir/results.json`` atomically (per-episode metrics, summary,
    :func:`training.provenance.provenance`) if given.
    """
    from nfair_env.validation import require_int

    require_int("episodes", episodes, min_value=1)
    require_int("seed", seed, min_value=0, max_value=2**32 - 1 - episodes)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    policy = make_policy(policy_spec, trust_code)
    env_kwargs = {**policy_env_kwargs(policy), **(env_kwargs or {})}
    _check_scenario(scenario, scenario_options)  # a bad scenario fails before the progress bar shows
    t0 = time.perf_counter()
    bar = _bar(progress, episodes, f"{policy_spec} on {scenario}")
    try:
        eps, batches = evaluate_seeds(policy_spec, scenario, list(range(seed, seed + episodes)), scenario_options,
                                      env_kwargs, mode, policy=policy, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    if dep and eps and "conflicts" in eps[0]["metrics"]:  # flow traffic: the same demand without resolution
        if policy_spec == "direct":
            add_dep(eps, eps)
        else:
            ref, _ = evaluate_seeds("direct", scenario, list(range(seed, seed + episodes)), scenario_options,
                                    env_kwargs)
            add_dep(eps, ref)
    result = {
        "policy": policy_spec,
        "scenario": scenario,
        "scenario_options": scenario_options or {},
        "env_kwargs": env_kwargs or {},
        "seeds": [seed, seed + episodes - 1],
        "summary": summarise(eps, batches),
        "episodes": eps,
        "batched": bool(batches),
        "batches": batches,
        "wall_s": time.perf_counter() - t0,
        "provenance": provenance(policy),
    }
    if out_dir is not None:
        write_json_atomic(Path(out_dir) / "results.json", result)
    return result


def evaluate_suite(
    policy_spec: str, suite: str, out_dir: str | Path | None = None, progress: bool = True,
    env_kwargs: dict[str, Any] | None = None, max_episodes: int | None = None, mode: str = "auto",
    trust_code: bool = False,
) -> dict[str, Any]:
    """Evaluate on a named suite (:mod:`training.suites`): its scenarios and fixed seeds.

    Each suite entry is one :func:`evaluate_seeds` call (one batch for a batched policy).
    Writes ``out_dir/results.json`` (scenario = the suite name; each episode records its
    scenario, and the provenance) if given. ``max_episodes`` truncates each entry's seed list
    (for quick looks). ``trust_code``: :func:`make_policy`'s.
    """
    from .suites import get_suite

    from nfair_env.validation import require_int

    require_int("max_episodes", max_episodes, min_value=1, allow_none=True)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    entries = get_suite(suite)
    policy = make_policy(policy_spec, trust_code)
    env_kwargs = {**policy_env_kwargs(policy), **(env_kwargs or {})}
    eps: list[dict[str, Any]] = []
    batches: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    bar = _bar(progress, sum(len(e.seeds[: max_episodes or None]) for e in entries), f"{policy_spec} on {suite}")
    try:
        for k, entry in enumerate(entries):
            # a batched policy is made fresh per entry (its memory and counters cover one batch)
            pol = policy if k == 0 or not is_batched(policy) else make_policy(policy_spec, trust_code)
            e_eps, e_batches = evaluate_seeds(policy_spec, entry.scenario, entry.seeds[: max_episodes or None],
                                              entry.scenario_options, {**entry.env_kwargs, **env_kwargs}, mode,
                                              policy=pol, progress=bar)
            for ep in e_eps:
                ep["scenario"] = entry.scenario
            for b in e_batches:
                b["scenario"] = entry.scenario
            eps += e_eps
            batches += e_batches
    finally:
        if bar is not None:
            bar.close()
    result = {
        "policy": policy_spec, "scenario": suite, "suite": [e.__dict__ | {"seeds": list(e.seeds)} for e in entries],
        "env_kwargs": env_kwargs or {}, "seeds": [0, len(eps) - 1], "summary": summarise(eps, batches),
        "episodes": eps, "batched": bool(batches), "batches": batches, "wall_s": time.perf_counter() - t0,
        "provenance": provenance(policy),
    }
    if out_dir is not None:
        write_json_atomic(Path(out_dir) / "results.json", result)
    return result


def _bar(progress: bool, total: int, desc: str):
    """A tqdm bar of ``total`` episodes, or None."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="ep")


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
