"""The density sweep: every resolver on ``flow`` traffic at a series of densities (``nfair benchmark density``).

Each (policy, density) pair is one run: the K seeds are the K copies of one simulator batch
(:func:`training.evaluate.evaluate_seeds`; a saved model runs one env per seed). ``direct``
(no resolution) is flown once per density, always, and gives every policy's domino effect
(:func:`training.evaluate.add_dep`: the demand is a function of the seed alone, so the seeds
pair; the DEP is set when the runs are gathered, so runs may come from separate
invocations sharing ``DIR`` with ``resume``). The seeds are held out: by default
``DEFAULT_FIRST_SEED`` = 30,000 onwards, inside the band [10,000, 2**20) that ``nfair train``'s
reset seeds skip and outside every named suite's seeds (10,000-10,049 test, 20,000-20,029
validation).

Files under ``DIR``:

* ``runs/<policy>@<density>.json``: one run's per-seed scalar metrics (no flight lists), its
  summary (mean and 95% Student-t CI) and its settings; a run already there with the same
  settings is skipped under ``resume=True``.
* ``flights/<policy>@<density>.json.gz``: the bulky per-seed ``flights_list`` and
  ``flight_records`` (only with ``keep_flights=True``).
* ``results.json``: the settings, every run, and the differences paired per seed against the
  baseline (MVP by default).
* ``density.md``: the tables (:func:`format_markdown`).
* ``capacity.png``: five panels against density, one line per resolver with its 95% CI band
  (:func:`plot_capacity`).

Paired differences (policy - baseline, per seed) carry their mean and 95% Student-t CI,
wins / ties / losses (lower is better for every compared metric; a tie is a difference of
at most ``TIE_TOL``), and a two-sided paired t-test's p-value, Holm-corrected across the
densities of each (policy, metric).
"""

from __future__ import annotations

import gzip
import json
import math
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nfair_env.fileio import (
    atomic_path,
    json_default,
    write_json_atomic,
    write_text_atomic,
)
from nfair_env.validation import InputError

from .evaluate import (
    add_dep,
    evaluate_seeds,
    make_policy,
    mean_ci,
    policy_env_kwargs,
    summarise,
)

#: The reference resolvers of the sweep, in table order.
DEFAULT_POLICIES = ("direct", "nf", "nf-aircraft-atc", "mvp", "mvp-3d")
DEFAULT_DENSITIES = (5.0, 10.0, 20.0, 40.0)
#: First held-out seed of the sweep (see the module docstring).
DEFAULT_FIRST_SEED = 30_000
#: Per-seed metric keys too bulky for results.json (kept per run in flights/ if asked).
BULKY_KEYS = ("flights_list", "flight_records")
#: Metrics of the main table: (key, label).
TABLE_METRICS: list[tuple[str, str]] = [
    ("los_per_flight_hour", "LoS/h"),
    ("conflicts_per_flight_hour", "conflicts/h"),
    ("ipr", "IPR"),
    ("dep", "DEP"),
    ("mean_extra_distance", "extra dist %"),
    ("mean_extra_time", "extra time %"),
    ("arrival_share", "arrival"),
    ("mean_density", "density"),
    ("spawn_delays", "spawn delays"),
]
#: Metrics compared per seed against the baseline (all lower-is-better).
PAIRED_METRICS: list[tuple[str, str]] = [
    ("los_per_flight_hour", "LoS per flight hour"),
    ("mean_extra_distance", "extra distance (%)"),
    ("mean_extra_time", "extra time (%)"),
]
#: Metrics with a Holm-corrected p-value (the issue's two headline comparisons).
TESTED_METRICS = ("los_per_flight_hour", "mean_extra_distance")
#: Panels of the capacity figure: (key, axis label).
PLOT_METRICS: list[tuple[str, str]] = [
    ("los_per_flight_hour", "LoS per flight hour"),
    ("conflicts_per_flight_hour", "conflicts per flight hour"),
    ("ipr", "IPR"),
    ("dep", "DEP"),
    ("mean_extra_distance", "extra distance (%)"),
]
#: |difference| at most this is a tie.
TIE_TOL = 1e-9
TEST_NAME = ("two-sided paired t-test on the per-seed differences (scipy.stats.ttest_1samp of the differences, "
             "= ttest_rel), Holm-corrected across densities")


# ---------------------------------------------------------------------------- options
def parse_policies(text: str | Sequence[str]) -> list[str]:
    """Policy specs from ``"direct,mvp,..."``; each a reference name or a saved model (checked by make_policy)."""
    items = [s.strip() for s in (text.split(",") if isinstance(text, str) else text)]
    if not items or any(not s for s in items):
        raise InputError("policies", f"--policies must be a comma-separated list of policies, got {text!r}")
    if len(set(items)) != len(items):
        raise InputError("policies", f"--policies lists a policy twice: {text!r}")
    return items


def parse_densities(text: str | Sequence[float]) -> list[float]:
    """Densities (aircraft per 10,000 NM^2) from ``"5,10,20,40"``: distinct, finite, in (0, 1000]."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for s in items:
        try:
            x = float(s)
        except (TypeError, ValueError):
            raise InputError("densities", f"--densities must be comma-separated numbers (aircraft per 10,000 NM^2), "
                                          f"got {text!r}") from None
        if not (math.isfinite(x) and 0 < x <= 1000):
            raise InputError("densities", f"--densities: each density must be in (0, 1000], got {s!r}")
        out.append(x)
    if not out:
        raise InputError("densities", "--densities must list at least one density")
    if len(set(out)) != len(out):
        raise InputError("densities", f"--densities lists a density twice: {text!r}")
    return sorted(out)


def run_name(policy: str, density: float) -> str:
    """File-safe name of one run, e.g. ``mvp@20`` (a model path's odd characters become ``_``)."""
    return f"{re.sub(r'[^A-Za-z0-9._-]+', '_', policy).strip('_') or 'policy'}@{density:g}"


# ---------------------------------------------------------------------------- statistics
def holm(pvalues: Sequence[float | None]) -> list[float | None]:
    """Holm-Bonferroni adjusted p-values (None stays None and is not counted in the family).

    p_(i) sorted ascending over the m given values: adjusted p_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)).
    """
    given = {i: float(p) for i, p in enumerate(pvalues) if p is not None}
    m = len(given)
    out: list[float | None] = [None] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(sorted(given, key=given.__getitem__)):
        running = max(running, min(1.0, (m - rank) * given[i]))
        out[i] = running
    return out


def paired_t_pvalue(d: np.ndarray) -> float | None:
    """Two-sided paired t-test p-value of differences ``d`` (None below 2 pairs).

    Zero spread: 1 if every difference is 0, else 0 (the test's limit; scipy returns NaN).
    """
    if d.size < 2:
        return None
    if np.ptp(d) <= TIE_TOL:
        return 1.0 if abs(float(d.mean())) <= TIE_TOL else 0.0
    from scipy import stats

    return float(stats.ttest_1samp(d, 0.0).pvalue)


def paired(values: dict[int, float | None], base: dict[int, float | None]) -> dict[str, Any]:
    """Per-seed differences ``values - base`` over the seeds where both are finite (lower is better).

    Returns:
        {"n", "mean", "ci" (95% Student-t half-width), "wins", "ties", "losses", "p" (paired t)}.
    """
    pairs = [(float(v), float(b)) for s, v in sorted(values.items())
             if (b := base.get(s)) is not None and v is not None and _finite(v) and _finite(b)]
    d = np.array([v - b for v, b in pairs], dtype=np.float64)
    ci = mean_ci(d.tolist())
    return {"n": int(d.size), "mean": ci["mean"], "ci": ci["ci"],
            "wins": int(np.count_nonzero(d < -TIE_TOL)), "ties": int(np.count_nonzero(np.abs(d) <= TIE_TOL)),
            "losses": int(np.count_nonzero(d > TIE_TOL)), "p": paired_t_pvalue(d)}


def _finite(x: Any) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def paired_against(runs: dict[tuple[str, float], dict[str, Any]], policies: Sequence[str],
                   densities: Sequence[float], baseline: str) -> dict[str, Any]:
    """The differences paired per seed of every policy against ``baseline``, per metric and density.

    Returns:
        {policy: {metric: {density label: paired(...) + "p_holm"}}} (p_holm for
        :data:`TESTED_METRICS`, across the densities of that policy and metric).
    """
    out: dict[str, Any] = {}
    for pol in policies:
        if pol == baseline:
            continue
        out[pol] = {}
        for key, _ in PAIRED_METRICS:
            row = {}
            for dens in densities:
                a, b = runs.get((pol, dens)), runs.get((baseline, dens))
                if a is None or b is None:
                    continue
                row[f"{dens:g}"] = paired(_by_seed(a, key), _by_seed(b, key))
            if key in TESTED_METRICS:
                labels = list(row)
                for lbl, p in zip(labels, holm([row[k]["p"] for k in labels])):
                    row[lbl]["p_holm"] = p
            out[pol][key] = row
    return out


def _by_seed(run: dict[str, Any], key: str) -> dict[int, float | None]:
    return {e["seed"]: e["metrics"].get(key) for e in run["episodes"]}


# ---------------------------------------------------------------------------- running
def _split_bulky(episodes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Keep only scalar metrics in each episode (in place); returns the rest per seed.

    The rest: the flight lists and records (:data:`BULKY_KEYS`) and the simulator's per-slot
    lists (slots are reused by many flights on flow traffic: per-flight values are in the
    records).
    """
    bulky = []
    for e in episodes:
        m = e["metrics"]
        rest = [k for k, v in m.items() if isinstance(v, (list, dict))]
        bulky.append({"seed": e["seed"], **{k: m.pop(k) for k in rest}})
    return bulky


def _write_gz_json(path: Path, data: Any) -> None:
    with atomic_path(path) as tmp, gzip.open(tmp, "wt", encoding="utf-8") as f:
        json.dump(data, f, allow_nan=False, default=json_default)


def _settings(policy: str, density: float, seeds: list[int], options: dict[str, Any],
              env_kwargs: dict[str, Any]) -> dict[str, Any]:
    return {"policy": policy, "density": density, "seeds": seeds, "scenario": "flow",
            "scenario_options": {**options, "density": density}, "env_kwargs": env_kwargs}


def _check_options(options: dict[str, Any], densities: Sequence[float]) -> None:
    """Raise the family's own error for a bad option now (one seed-0 draw per density, before any run)."""
    from nfair_env.scenarios import make_scenario

    if "density" in options:
        raise InputError("scenario_options", "give the densities with --densities, not in --scenario-options")
    for dens in densities:
        make_scenario("flow", np.random.default_rng(0), **{**options, "density": dens})


def run_sweep(
    out_dir: str | Path,
    policies: Sequence[str] = DEFAULT_POLICIES,
    densities: Sequence[float] = DEFAULT_DENSITIES,
    seeds: int = 10,
    first_seed: int = DEFAULT_FIRST_SEED,
    scenario_options: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    baseline: str = "mvp",
    resume: bool = False,
    keep_flights: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the sweep and write its files (module docstring).

    Args:
        out_dir: DIR.
        policies: policy specs (reference names or saved models); ``direct`` is added first
            if missing (it gives the DEP).
        densities: aircraft per 10,000 NM^2.
        seeds: K >= 1 seeds per run: first_seed, ..., first_seed + K - 1.
        scenario_options: further ``flow`` options (duration, warmup, radius, ...; not density).
        env_kwargs: EnvConfig fields (e.g. substeps).
        baseline: the policy the paired differences are taken against (skipped if absent).
        resume: skip runs already in ``DIR/runs`` with the same settings (a run with other
            settings is an error: use another DIR).
        keep_flights: also write each run's flight lists and records to ``DIR/flights``.
        progress: a tqdm bar over the runs.

    Returns:
        The results.json record.

    Raises:
        ValueError (InputError): a bad option (before any run).
    """
    from nfair_env.validation import require_int

    policies = parse_policies(policies)
    densities = parse_densities(densities)
    require_int("seeds", seeds, min_value=1, max_value=10_000)
    require_int("first_seed", first_seed, min_value=0, max_value=2**32 - 1 - seeds)
    options = dict(scenario_options or {})
    env_kwargs = dict(env_kwargs or {})
    _check_options(options, densities)
    if "direct" not in policies:
        policies = ["direct", *policies]
    made = {p: make_policy(p) for p in policies}  # a bad policy or model path fails now
    out = Path(out_dir)
    seed_list = list(range(first_seed, first_seed + seeds))
    todo = [(p, d) for d in densities for p in policies]
    runs: dict[tuple[str, float], dict[str, Any]] = {}
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc="density sweep", unit="run")
    try:
        for pol, dens in todo:
            name = run_name(pol, dens)
            path = out / "runs" / f"{name}.json"
            env_kw = {**policy_env_kwargs(made[pol]), **env_kwargs}
            settings = _settings(pol, dens, seed_list, options, env_kw)
            if bar is not None:
                bar.set_postfix_str(name)
            if resume and path.exists():
                old = json.loads(path.read_text())
                if old.get("settings") != json.loads(json.dumps(settings, default=json_default)):
                    raise InputError("resume", f"{path} was run with other settings ({old.get('settings')}); "
                                               "use another --out or drop --resume")
                runs[(pol, dens)] = old
            else:
                t1 = time.perf_counter()
                eps, batches = evaluate_seeds(pol, "flow", seed_list, settings["scenario_options"], env_kw,
                                              policy=made[pol] if not _is_batched(made[pol]) else None)
                bulky = _split_bulky(eps)
                for e in eps:
                    e.pop("wall_s", None)
                run = {"settings": settings, "episodes": eps, "wall_s": time.perf_counter() - t1,
                       "steps": batches[0]["steps"] if batches else None, "summary": summarise(eps)}
                write_json_atomic(path, run)
                if keep_flights:
                    _write_gz_json(out / "flights" / f"{name}.json.gz", bulky)
                runs[(pol, dens)] = run
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    for (_, dens), run in runs.items():  # the domino effect against direct on the same seeds
        add_dep(run["episodes"], runs[("direct", dens)]["episodes"])
        run["summary"] = summarise(run["episodes"])
    result = {
        "benchmark": "density",
        "scenario": "flow",
        "policies": policies,
        "densities": densities,
        "seeds": [first_seed, first_seed + seeds - 1],
        "scenario_options": options,
        "env_kwargs": env_kwargs,
        "baseline": baseline if baseline in policies else None,
        "test": TEST_NAME,
        "runs": [{"policy": p, "density": d, **runs[(p, d)]} for p, d in todo],
        "paired": paired_against(runs, policies, densities, baseline) if baseline in policies else {},
        "wall_s": time.perf_counter() - t0,
    }
    write_json_atomic(out / "results.json", result)
    write_text_atomic(out / "density.md", format_markdown(result))
    plot_capacity(result, out / "capacity.png")
    return result


def _is_batched(policy: Any) -> bool:
    return bool(getattr(policy, "batched", False))


# ---------------------------------------------------------------------------- reports
def _num(x: float, digits: int) -> str:
    """``x`` to ``digits`` significant digits; |x| <= TIE_TOL (rounding, e.g. direct's extra distance) is 0."""
    return "0" if abs(x) <= TIE_TOL else f"{x:.{digits}g}"


def _cell(s: dict[str, Any] | None, digits: int = 3) -> str:
    if not s or s.get("mean") is None:
        return "n/a"
    if s.get("ci") is None:
        return _num(s["mean"], digits)
    return f"{_num(s['mean'], digits)} ± {_num(s['ci'], 2)}"


def _fmt_p(p: float | None) -> str:
    if p is None:
        return "n/a"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def format_markdown(result: dict[str, Any]) -> str:
    """The sweep's tables: per density, per policy, mean ± 95% CI; then the paired differences."""
    opts = json.dumps(result["scenario_options"], sort_keys=True) if result["scenario_options"] else "defaults"
    s0, s1 = result["seeds"]
    lines = [
        (f"Density sweep on `flow` traffic: seeds {s0}-{s1} ({s1 - s0 + 1} per run), scenario options {opts}. "
         "Mean ± 95% Student-t CI over seeds. Densities in aircraft per 10,000 NM²; `density` is the achieved "
         "mean in the logging area. Rates per flight hour inside the logging area after the warm-up."),
        "",
    ]
    by = {(r["policy"], r["density"]): r for r in result["runs"]}
    for dens in result["densities"]:
        lines += [f"### density {dens:g}", "",
                  "| policy | " + " | ".join(lbl for _, lbl in TABLE_METRICS) + " |",
                  "|---|" + "---|" * len(TABLE_METRICS)]
        for pol in result["policies"]:
            r = by.get((pol, dens))
            if r is None:
                continue
            lines.append(f"| {pol} | " + " | ".join(_cell(r["summary"].get(k)) for k, _ in TABLE_METRICS) + " |")
        lines.append("")
    base = result.get("baseline")
    if base and result["paired"]:
        lines += [f"### paired against {base}", "",
                  (f"Per seed, policy - {base} (lower is better): mean ± 95% CI, wins/ties/losses over the seeds, "
                   f"and for LoS per flight hour and extra distance the {TEST_NAME} (p)."), ""]
        for key, label in PAIRED_METRICS:
            lines += [f"**{label}**", "",
                      "| policy | " + " | ".join(f"density {d:g}" for d in result["densities"]) + " |",
                      "|---|" + "---|" * len(result["densities"])]
            for pol, metrics in result["paired"].items():
                cells = []
                for dens in result["densities"]:
                    c = metrics.get(key, {}).get(f"{dens:g}")
                    if c is None or c["mean"] is None:
                        cells.append("n/a")
                        continue
                    txt = _cell(c) + f" ({c['wins']}/{c['ties']}/{c['losses']}"
                    txt += f", p {_fmt_p(c.get('p_holm'))})" if key in TESTED_METRICS else ")"
                    cells.append(txt)
                lines.append(f"| {pol} | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def plot_capacity(result: dict[str, Any], path: str | Path) -> Path:
    """Five panels against density (log axis), one line per policy with its 95% CI band; PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dens = result["densities"]
    by = {(r["policy"], r["density"]): r for r in result["runs"]}
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.2))
    flat = axes.ravel()
    for ax, (key, label) in zip(flat, PLOT_METRICS):
        for k, pol in enumerate(result["policies"]):
            xs, ms, cs = [], [], []
            for d in dens:
                s = by.get((pol, d), {}).get("summary", {}).get(key)
                if s and s.get("mean") is not None:
                    xs.append(d)
                    ms.append(s["mean"])
                    cs.append(s["ci"] or 0.0)
            if not xs:
                continue
            x, m, c = np.array(xs), np.array(ms), np.array(cs)
            color = f"C{k}"
            # distinct markers and dashes: resolvers at the same value (e.g. 0 LoS) stay visible
            ax.plot(x, m, color=color, label=pol, lw=1.6, ms=6 - 0.6 * (k % 5), marker="osD^v"[k % 5],
                    ls=("-", "--", "-.", ":", (0, (5, 1)))[k % 5], mfc="none" if k % 2 else color)
            ax.fill_between(x, m - c, m + c, color=color, alpha=0.18, lw=0)
        ax.set_xscale("log")
        ax.set_xticks(dens)
        ax.set_xticklabels([f"{d:g}" for d in dens])
        ax.minorticks_off()
        ax.set_xlabel("density (aircraft per 10,000 NM²)")
        ax.set_ylabel(label)
        ax.set_title(label)
        ax.grid(alpha=0.3)
    handles, labels = flat[0].get_legend_handles_labels()
    flat[-1].axis("off")
    flat[-1].legend(handles, labels, loc="center", title="resolver", fontsize=11)
    s0, s1 = result["seeds"]
    fig.suptitle(f"flow traffic: capacity against density (mean and 95% CI over {s1 - s0 + 1} seeds)")
    fig.tight_layout()
    p = Path(path)
    with atomic_path(p, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return p
