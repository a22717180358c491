"""Write the results pages' tables from the committed result files (run by ``docs/conf.py``).

Inputs (all committed): ``results/*/results.json`` (``nfair evaluate`` runs) and
``models/scoreboard/<suite>/<policy>/results.json`` (``benchmarks/make_scoreboard.py``).
Outputs: markdown tables under ``docs/_generated/`` (ignored by git), included by the pages
in ``docs/results/``. Nothing here is typed by hand: rerun the evaluations and rebuild.

Usage: ``python docs/_scripts/gen_results.py`` writes them without building the site.
"""

from __future__ import annotations

import json
from pathlib import Path

#: Suites of the reference scoreboard, in the order of ``models/scoreboard/scoreboard.md``.
SUITES = ["atc5", "atc10", "atc20", "paper-random5", "encounters-atc", "circle-atc10", "circle-atc20"]
#: Reference rows of the pivot tables: (directory name, label).
POLICIES = [
    ("direct", "direct to goal"),
    ("nf", "NF (faithful)"),
    ("nf-forward", "NF (forward)"),
    ("nf-aircraft", "NF for aircraft"),
    ("nf-aircraft-atc", "NF for aircraft, ATC preset"),
    ("nf-aircraft-d10", "NF for aircraft, d_s = 10 NM"),
    ("mvp", "MVP"),
    ("mvp-3d", "MVP 3D"),
    ("residual", "residual PPO on NF (first round)"),
    ("ppo", "PPO from scratch (first round)"),
]


def _mean(summary: dict, key: str) -> float | None:
    v = summary.get(key)
    return None if v is None or v.get("mean") is None else float(v["mean"])


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None or x != x:  # None or NaN (no aircraft arrived)
        return "n/a"
    return f"{x:.{digits}f}"


def _short(x: float | None) -> str:
    if x is None:
        return "n/a"
    return f"{x:.3g}"


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def results_table(root: Path) -> str:
    """One row per ``results/<run>/results.json``: the summary of an ``nfair evaluate`` run."""
    lines = [
        "| run | policy | scenario | episodes | collisions / ep | LoS events / ep | min sep | arrival | path eff |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for path in sorted((root / "results").glob("*/results.json")):
        d = _load(path)
        if d is None:
            continue
        s = d.get("summary", {})
        n = s.get("arrival_rate", {}).get("n", len(d.get("episodes", [])))
        opts = d.get("scenario_options") or {}
        scen = d.get("scenario", "?") + (f" ({', '.join(f'{k}={v}' for k, v in opts.items())})" if opts else "")
        lines.append(
            f"| `{path.parent.name}` | {d.get('policy', '?')} | {scen} | {n} | {_short(_mean(s, 'collisions'))} | "
            f"{_short(_mean(s, 'los_count'))} | {_fmt(_mean(s, 'min_separation'), 3)} | "
            f"{_fmt(_mean(s, 'arrival_rate'), 3)} | {_fmt(_mean(s, 'mean_path_efficiency'))} |"
        )
    return "\n".join(lines) + "\n"


def _suite_runs(root: Path) -> dict[tuple[str, str], dict]:
    runs = {}
    for suite in SUITES:
        for pol, _ in POLICIES:
            d = _load(root / "models" / "scoreboard" / suite / pol / "results.json")
            if d is not None:
                runs[suite, pol] = d
    return runs


def _episodes(d: dict) -> int:
    return int(d["summary"].get("arrival_rate", {}).get("n", len(d.get("episodes", []))))


def pivot_tables(root: Path) -> str:
    """Policy x suite tables of the reference scoreboard (means over the suite's episodes)."""
    runs = _suite_runs(root)
    heads = []
    for suite in SUITES:
        ns = {_episodes(d) for (s, _), d in runs.items() if s == suite}
        heads.append(f"{suite} ({'/'.join(str(n) for n in sorted(ns))})" if ns else suite)
    head = "| policy | " + " | ".join(heads) + " |\n|---|" + "---|" * len(SUITES) + "\n"
    eff, safety = [head], [head]
    for pol, label in POLICIES:
        if not any((s, pol) in runs for s in SUITES):
            continue
        e_cells, s_cells = [], []
        for suite in SUITES:
            d = runs.get((suite, pol))
            if d is None:
                e_cells.append("–")
                s_cells.append("–")
                continue
            s = d["summary"]
            e_cells.append(f"{_fmt(_mean(s, 'mean_path_efficiency'))} / {_fmt(_mean(s, 'system_path_efficiency'))}")
            s_cells.append(
                f"{_short(_mean(s, 'los_count'))} / {_short(_mean(s, 'collisions'))} / "
                f"{_fmt(_mean(s, 'arrival_rate'), 2)}"
            )
        eff.append(f"| {label} | " + " | ".join(e_cells) + " |\n")
        safety.append(f"| {label} | " + " | ".join(s_cells) + " |\n")
    return (
        "Path efficiency / system path efficiency (means; episodes in brackets):\n\n"
        + "".join(eff)
        + "\nLoS events / collisions per episode / arrival rate:\n\n"
        + "".join(safety)
    )


def write_all(root: Path, out: Path) -> list[Path]:
    """Write every generated table under ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in [("results_runs.md", results_table(root)), ("scoreboard_pivot.md", pivot_tables(root))]:
        path = out / name
        if not path.exists() or path.read_text() != text:  # unchanged files keep their mtime (no rebuild)
            path.write_text(text)
        written.append(path)
    return written


if __name__ == "__main__":
    here = Path(__file__).resolve().parent.parent
    for p in write_all(here.parent, here / "_generated"):
        print(p)
