"""Scoreboard: several ``results.json`` (from ``nfair evaluate``) against a baseline policy.

Rows are grouped by scenario; every number is the env's own scoring (mean ± 95% CI over
episodes). Writes ``OUT/scoreboard.md`` and ``OUT/scoreboard.png`` atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .evaluate import TABLE_METRICS, format_table
from nfair_env.fileio import atomic_path, write_text_atomic

PLOT_METRICS = [("mean_path_efficiency", "path efficiency"), ("min_separation", "min normalised separation"),
                ("los_count", "LoS events / episode"), ("arrival_rate", "arrival rate")]


def load_results(paths: list[str | Path]) -> list[dict[str, Any]]:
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


def _delta_rows(results: list[dict[str, Any]], baseline: str) -> list[str]:
    lines = []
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
            cells = []
            for key in ("mean_path_efficiency", "los_count", "collisions", "min_separation"):
                a, b = r["summary"].get(key, {}).get("mean"), base["summary"].get(key, {}).get("mean")
                cells.append("n/a" if a is None or b is None else f"{a - b:+.3g}")
            lines.append(f"| {r['policy']} | {scn} | " + " | ".join(cells) + " |")
    if lines:
        lines = [f"\nDifference to `{baseline}` (policy minus baseline):\n",
                 "| policy | scenario | Δ path eff | Δ LoS | Δ collisions | Δ min sep |", "|---|---|---|---|---|---|", *lines]
    return lines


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


def scoreboard(paths: list[str | Path], out_dir: str | Path, baseline: str = "nf") -> str:
    """Markdown scoreboard of ``paths`` (also written to OUT/scoreboard.md, plot to OUT/scoreboard.png)."""
    results = load_results(paths)
    policies = sorted({r["policy"] for r in results})
    if baseline not in policies:
        raise ValueError(f"--baseline {baseline!r} is not among the results' policies {policies}")
    results.sort(key=lambda r: (r["scenario"], r["policy"] != baseline, r["policy"]))
    md = "\n".join([format_table(results, TABLE_METRICS), *_delta_rows(results, baseline)])
    out = Path(out_dir)
    write_text_atomic(out / "scoreboard.md", md + "\n")
    plot_scoreboard(results, out / "scoreboard.png")
    return md
