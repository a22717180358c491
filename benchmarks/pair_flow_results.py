"""Paired per-seed differences of flow metrics between two ``nfair evaluate`` results.

Usage::

    python benchmarks/pair_flow_results.py MODEL/results.json MVP/results.json [--direct DIRECT/results.json]

For each metric (LoS per flight hour, extra distance %, DEP, conflicts per flight hour,
collisions) it prints, over the seeds both runs share: the two means, the mean of the
per-seed differences (first - second; lower is better) with its 95% Student-t interval, and
the wins / ties / losses of the first (a tie: |difference| <= 1e-12). ``--direct``: the same
seeds flown without resolution (``nfair evaluate --policy direct``); each run's DEP is then
``conflicts / conflicts without resolution - 1`` per seed (runs made with ``--no-dep``). Used where
``nfair benchmark density`` is not available (it pairs against MVP itself).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

METRICS = ("los_per_flight_hour", "los", "collisions", "mean_extra_distance", "dep", "conflicts_per_flight_hour",
           "flight_hours")
TIE = 1e-12


def _t95(df: int) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.975, df))


def paired(a: dict[int, float | None], b: dict[int, float | None]) -> dict[str, float | int | None]:
    """Paired statistics of ``a - b`` over the seeds where both are finite."""
    seeds = sorted(s for s in a if s in b and a[s] is not None and b[s] is not None
                   and math.isfinite(a[s]) and math.isfinite(b[s]))
    d = np.array([a[s] - b[s] for s in seeds], dtype=float)
    n = d.size
    if n == 0:
        return {"n": 0, "mean_a": None, "mean_b": None, "diff": None, "ci": None, "win": 0, "tie": 0, "loss": 0}
    ci = _t95(n - 1) * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else float("nan")
    return {"n": n, "mean_a": float(np.mean([a[s] for s in seeds])), "mean_b": float(np.mean([b[s] for s in seeds])),
            "diff": float(d.mean()), "ci": ci, "win": int((d < -TIE).sum()), "tie": int((np.abs(d) <= TIE).sum()),
            "loss": int((d > TIE).sum())}


def _per_seed(path: Path, key: str, direct: Path | None = None) -> dict[int, float | None]:
    res = json.loads(Path(path).read_text())
    out = {int(e["seed"]): e["metrics"].get(key) for e in res["episodes"]}
    if key == "dep" and direct is not None:
        c0 = _per_seed(direct, "conflicts")
        c = _per_seed(path, "conflicts")
        out = {s: (c[s] / c0[s] - 1.0) if c.get(s) is not None and c0.get(s) else None for s in c}
    return out


def table(first: Path, second: Path, label: str = "", direct: Path | None = None) -> str:
    """A markdown table of the paired differences (first - second)."""
    na, nb = json.loads(first.read_text())["policy"], json.loads(second.read_text())["policy"]
    rows = [f"Paired per seed: {na} - {nb} {label}".rstrip(),
            "", "| metric | seeds | first | second | diff (first - second) ± 95% CI | wins/ties/losses |",
            "|---|---|---|---|---|---|"]
    for k in METRICS:
        r = paired(_per_seed(first, k, direct), _per_seed(second, k, direct))
        if not r["n"]:
            rows.append(f"| {k} | 0 | n/a | n/a | n/a | n/a |")
            continue
        rows.append(f"| {k} | {r['n']} | {r['mean_a']:.4g} | {r['mean_b']:.4g} | {r['diff']:+.4g} ± {r['ci']:.3g} | "
                    f"{r['win']}/{r['tie']}/{r['loss']} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("first", type=Path)
    p.add_argument("second", type=Path)
    p.add_argument("--label", default="")
    p.add_argument("--direct", type=Path, default=None, help="results.json of the same seeds without resolution (DEP)")
    a = p.parse_args(argv)
    print(table(a.first, a.second, a.label, a.direct))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
