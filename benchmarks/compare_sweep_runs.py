"""Compare the runs two density sweeps share, seed by seed (the same code path should agree).

Usage::

    python benchmarks/compare_sweep_runs.py OLD NEW [--policies direct,mvp,mvp-3d]

OLD and NEW are sweep directories (their ``runs/<policy>@<density>.json``) or a sweep's
``results.json`` (its ``runs`` list). For each run both have: how many seeds have every
scalar metric identical, how many differ in an event count (flights, conflicts, LoS, NMAC,
collisions), and the largest relative difference of any other metric. Used to check that a
refactor left results unchanged, or to say where and by how much a number moved.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

COUNTS = ("flights", "conflicts", "los", "nmac", "collisions")


def load_runs(path: Path) -> dict[str, dict]:
    """{"<policy>@<density>": run} of a sweep directory or a sweep's results.json."""
    if path.is_file():
        return {f"{r['policy']}@{float(r['density']):g}": r for r in json.loads(path.read_text())["runs"]}
    return {f.stem: json.loads(f.read_text()) for f in sorted((path / "runs").glob("*.json"))}


def compare(old: Path, new: Path, policies: list[str] | None) -> str:
    lines = [f"old: {old}", f"new: {new}", "",
             "| run | seeds identical | seeds with a different event count | max relative difference |",
             "|---|---|---|---|"]
    runs_old, runs_new = load_runs(old), load_runs(new)
    for name, a in runs_old.items():
        pol = name.rsplit("@", 1)[0]
        if name not in runs_new or (policies and pol not in policies):
            continue
        b = runs_new[name]
        same = counts = 0
        worst = 0.0
        for ea, eb in zip(a["episodes"], b["episodes"]):
            ma, mb = ea["metrics"], eb["metrics"]
            keys = [k for k in ma if isinstance(ma[k], (int, float)) and not isinstance(ma[k], bool) and k != "wall_s"]
            if all(ma[k] == mb.get(k) for k in keys):
                same += 1
            if any(ma.get(k) != mb.get(k) for k in COUNTS):
                counts += 1
            for k in keys:
                x, y = ma[k], mb.get(k)
                if isinstance(y, (int, float)) and math.isfinite(x) and math.isfinite(y) and x != y:
                    worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1e-300))
        lines.append(f"| {name} | {same}/{len(a['episodes'])} | {counts} | {worst:.1e} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--policies", default=None)
    args = ap.parse_args()
    print(compare(args.old, args.new, args.policies.split(",") if args.policies else None))


if __name__ == "__main__":
    main()
