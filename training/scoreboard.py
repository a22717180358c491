"""Scoreboard: several ``results.json`` (from ``nfair evaluate``) against a baseline policy.

Rows are grouped by scenario; every number is the env's own scoring (mean ± 95% CI over
episodes). Where a policy and the baseline flew the same seeds of a scenario, the
scoreboard also gives the **paired** differences (:func:`paired_differences`): per seed,
policy minus baseline, their mean ± 95% Student-t CI and the wins / ties / losses, for path
efficiency, system path efficiency, LoS events and arrival. Pairing removes the
scenario-to-scenario spread that dominates the unpaired CIs. Writes ``OUT/scoreboard.md``
and ``OUT/scoreboard.png`` atomically.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nfair_env.fileio import atomic_path, write_text_atomic

from .evaluate import TABLE_METRICS, format_table

PLOT_METRICS = [("mean_path_efficiency", "path efficiency"), ("system_path_efficiency", "system path efficiency"),
                ("min_separation", "min normalised separation"), ("los_count", "LoS events / episode"),
                ("arrival_rate", "arrival rate")]

#: (metric key, label, higher is better) of the paired comparison.
PAIRED_METRICS: list[tuple[str, str, bool]] = [
    ("mean_path_efficiency", "path eff", True),
    ("system_path_efficiency", "system path eff", True),
    ("los_count", "LoS", False),
    ("arrival_rate", "arrival", True),
]


@dataclass(frozen=True)
class PairedOptions:
    """Options of :func:`paired_differences` (validated; ``ValueError`` names the field).

    Attributes:
        confidence: level of the Student-t interval, in (0, 1).
        tie_efficiency: per-seed |difference| of a path efficiency (either kind) at or below
            which the seed is a tie, in [0, 1) (1e-3: as ``benchmarks/compare_bluesky_mvp.py``);
            other metrics tie only when equal.
    """

    confidence: float = 0.95
    tie_efficiency: float = 1e-3

    def __post_init__(self) -> None:
        if not (isinstance(self.confidence, (int, float)) and 0.0 < self.confidence < 1.0):
            raise ValueError(f"confidence must be a number in (0, 1), got {self.confidence!r}")
        if not (isinstance(self.tie_efficiency, (int, float)) and 0.0 <= self.tie_efficiency < 1.0):
            raise ValueError(f"tie_efficiency must be a number in [0, 1), got {self.tie_efficiency!r}")

    def tie(self, key: str) -> float:
        return self.tie_efficiency if key.endswith("path_efficiency") else 0.0


def load_results(paths: list[str | Path]) -> list[dict[str, Any]]:
    """Read ``results.json`` files (or directories holding one); ValueError names a bad file."""
    out = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            p = p / "results.json"
        try:
            r = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            raise ValueError(f"{p}: cannot read results ({exc})") from exc
        if not (isinstance(r, dict) and isinstance(r.get("summary"), dict) and isinstance(r.get("policy"), str)
                and isinstance(r.get("scenario"), str) and isinstance(r.get("seeds"), list) and len(r["seeds"]) == 2
                and all(isinstance(v, dict) for v in r["summary"].values())):
            raise ValueError(f"{p}: not a results.json written by `nfair evaluate`")
        r["_path"] = str(p)
        out.append(r)
    return out


def _per_seed(result: dict[str, Any], key: str) -> dict[tuple[str, int], float]:
    """{(episode scenario, seed): value} of one metric, for the episodes where it is defined."""
    out = {}
    for e in result.get("episodes", []):
        v = e["metrics"].get(key)
        if v is not None and math.isfinite(v):
            out[(str(e.get("scenario", result["scenario"])), int(e["seed"]))] = float(v)
    return out


def paired_stats(diff: np.ndarray, higher_is_better: bool, tie: float, confidence: float = 0.95) -> dict[str, Any]:
    """Mean, Student-t half-width and wins / ties / losses of per-seed differences (policy - baseline).

    Args:
        diff: (n,) differences. higher_is_better: the metric's direction. tie: |diff| <= tie
            counts as a tie. confidence: interval level.

    Returns:
        {"n", "mean", "ci" (None for n < 2), "win", "tie", "loss"}; mean None for n = 0.
    """
    d = np.asarray(diff, dtype=float)
    n = int(d.size)
    if n == 0:
        return {"n": 0, "mean": None, "ci": None, "win": 0, "tie": 0, "loss": 0}
    ci = None
    if n > 1:
        from scipy import stats

        ci = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * d.std(ddof=1) / math.sqrt(n))
    better = d if higher_is_better else -d
    win = int(np.count_nonzero(better > tie))
    loss = int(np.count_nonzero(better < -tie))
    return {"n": n, "mean": float(d.mean()), "ci": ci, "win": win, "tie": n - win - loss, "loss": loss}


def paired_differences(result: dict[str, Any], baseline: dict[str, Any], options: PairedOptions | None = None,
                       metrics: list[tuple[str, str, bool]] = PAIRED_METRICS) -> dict[str, dict[str, Any]]:
    """Per-seed differences ``result - baseline`` on the (scenario, seed) pairs both flew.

    A metric undefined in either episode of a pair (``mean_path_efficiency`` when no aircraft
    arrived) drops that pair for that metric only (``n`` says how many remain).

    Returns:
        {metric key: :func:`paired_stats`'s dict}.
    """
    opt = options or PairedOptions()
    out = {}
    for key, _, higher in metrics:
        a, b = _per_seed(result, key), _per_seed(baseline, key)
        common = sorted(set(a) & set(b))
        out[key] = paired_stats(np.array([a[k] - b[k] for k in common]), higher, opt.tie(key), opt.confidence)
    return out


def _fmt_paired(p: dict[str, Any]) -> str:
    if p["mean"] is None:
        return "n/a"
    ci = "" if p["ci"] is None else f" ± {p['ci']:.2g}"
    return f"{p['mean']:+.3g}{ci} ({p['win']}/{p['tie']}/{p['loss']})"


def paired_table(results: list[dict[str, Any]], baseline: str, options: PairedOptions | None = None,
                 label=None) -> list[str]:
    """Markdown lines of the paired differences of every result against ``baseline`` (same scenario).

    ``label(result) -> str`` names the rows (default: the policy). Empty if no result shares
    seeds with the baseline.
    """
    opt = options or PairedOptions()
    label = label or (lambda r: r["policy"])
    rows = []
    by_scn: dict[str, list] = {}
    for r in results:
        by_scn.setdefault(r["scenario"], []).append(r)
    for scn, rs in by_scn.items():
        base = next((r for r in rs if r["policy"] == baseline), None)
        if base is None:
            continue
        for r in rs:
            if r is base:
                continue
            pd = paired_differences(r, base, opt)
            n = max(p["n"] for p in pd.values())
            if n == 0:
                continue
            rows.append(f"| {label(r)} | {scn} | {n} | " + " | ".join(_fmt_paired(pd[k]) for k, _, _ in PAIRED_METRICS)
                        + " |")
    if not rows:
        return []
    head = "| policy | scenario | seeds | " + " | ".join(f"Δ {lbl}" for _, lbl, _ in PAIRED_METRICS) + " |"
    return [f"\nDifference to `{baseline}`, paired by seed (policy − baseline): mean ± {opt.confidence:.0%} CI "
            f"(wins/ties/losses; a win is better for the policy; path efficiencies within {opt.tie_efficiency:g} "
            "tie):\n", head, "|" + "---|" * (3 + len(PAIRED_METRICS)), *rows]


def check_baseline(results: list[dict[str, Any]], baseline: str) -> None:
    """ValueError unless some result is the baseline policy's."""
    names = sorted({r["policy"] for r in results})
    if baseline not in names:
        raise ValueError(f"--baseline {baseline!r} is not among the results' policies {names}")


def plot_scoreboard(results: list[dict[str, Any]], path: str | Path) -> Path:
    """Bar chart with 95% CI error bars for the PLOT_METRICS, one bar per (policy, scenario)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4 * len(PLOT_METRICS), 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    labels = [f"{r['policy']}\n{r['scenario']}" for r in results]
    for k, (key, title) in enumerate(PLOT_METRICS):
        ax = fig.add_subplot(1, len(PLOT_METRICS), k + 1)
        means = [r["summary"].get(key, {}).get("mean") for r in results]
        cis = [r["summary"].get(key, {}).get("ci") or 0.0 for r in results]
        xs = range(len(results))
        ax.bar(xs, [m if m is not None else 0.0 for m in means], yerr=cis, capsize=3,
               color=[f"C{i % 10}" for i in xs])
        ax.set_xticks(list(xs), labels, fontsize=7, rotation=30, ha="right")
        ax.set_title(title, fontsize=9)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    return Path(path)


def model_hash_lines(results: list[dict[str, Any]]) -> list[str]:
    """Markdown naming the exact model of each learned row: its weights' SHA-256 (first 12 hex digits)."""
    from .provenance import short_hash

    seen = {r["policy"]: h for r in results if (h := short_hash(r)) is not None}
    if not seen:
        return []
    return ["\nModels (SHA-256 of the policy weights, first 12 hex digits): "
            + ", ".join(f"`{p}` {h}" for p, h in seen.items())]


def scoreboard(paths: list[str | Path], out_dir: str | Path, baseline: str = "nf",
               options: PairedOptions | None = None) -> str:
    """Markdown scoreboard of ``paths`` (also written to OUT/scoreboard.md, plot to OUT/scoreboard.png).

    Raises:
        ValueError: unreadable results, or ``baseline`` is none of their policies.
    """
    results = load_results(paths)
    check_baseline(results, baseline)
    results.sort(key=lambda r: (r["scenario"], r["policy"] != baseline, r["policy"]))
    md = "\n".join([format_table(results, TABLE_METRICS), *paired_table(results, baseline, options),
                    *model_hash_lines(results)])
    out = Path(out_dir)
    write_text_atomic(out / "scoreboard.md", md + "\n")
    plot_scoreboard(results, out / "scoreboard.png")
    return md
