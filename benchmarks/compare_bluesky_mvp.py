"""nfair's MVP against BlueSky 1.1.1's own MVP on atc5, seed by seed.

BlueSky's per-seed metrics (``tests/data/bluesky_mvp_atc5_episodes.json``, its "about" says
how they were made: the 50 atc5 scenarios flown in BlueSky with RESO MVP, speed-unit fix,
3 deg/s turns, scored with nfair's metric definitions) are paired with nfair's MVP on the same
seeds. For LoS events, path efficiency and arrival it prints the mean of the per-seed
differences (nfair - BlueSky) with a 95% Student-t interval, and win / tie / loss counts
(win: nfair better, i.e. fewer LoS, higher path efficiency or arrival; tie: equal, path
efficiency within ``--tie-eff``).

    python benchmarks/compare_bluesky_mvp.py                       # runs nfair's mvp on atc5 (~20 s)
    python benchmarks/compare_bluesky_mvp.py --results DIR/results.json   # or reads a saved run
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BLUESKY = ROOT / "tests" / "data" / "bluesky_mvp_atc5_episodes.json"

#: (metric key, label, higher is better)
METRICS = [("los_count", "LoS events", False), ("mean_path_efficiency", "path efficiency", True),
           ("arrival_rate", "arrival", True)]


def paired(ours: dict[int, dict], theirs: dict[int, dict], key: str, higher: bool, tie: float) -> dict:
    """Per-seed differences ours - theirs on the common seeds where both are defined."""
    seeds = sorted(s for s in set(ours) & set(theirs)
                   if ours[s].get(key) is not None and theirs[s].get(key) is not None)
    diff = np.array([float(ours[s][key]) - float(theirs[s][key]) for s in seeds])
    n = diff.size
    from scipy import stats

    mean = float(diff.mean()) if n else math.nan
    half = float(stats.t.ppf(0.975, n - 1) * diff.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    better = diff if higher else -diff
    win = int(np.count_nonzero(better > tie))
    loss = int(np.count_nonzero(better < -tie))
    return {"n": n, "mean_diff": mean, "ci95": half, "win": win, "tie": n - win - loss, "loss": loss,
            "ours": float(np.mean([ours[s][key] for s in seeds])),
            "bluesky": float(np.mean([theirs[s][key] for s in seeds]))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=None, help="an nfair results.json on atc5 (default: run --policy now)")
    ap.add_argument("--policy", default="mvp", help="policy to run when --results is not given (mvp, mvp-3d, ...)")
    ap.add_argument("--tie-eff", type=float, default=1e-3, help="path-efficiency differences within this are ties")
    args = ap.parse_args(argv)
    if args.results:
        res = json.loads(Path(args.results).read_text())
    else:
        from training.evaluate import evaluate_suite

        res = evaluate_suite(args.policy, "atc5", progress=False)
    ours = {int(e["seed"]): e["metrics"] for e in res["episodes"]}
    bs = json.loads(BLUESKY.read_text())
    theirs = {int(e["seed"]): e for e in bs["episodes"]}
    print(f"nfair {res['policy']} vs BlueSky 1.1.1 MVP ({bs['config']['cond']}, resofach {bs['config']['resofach']}) "
          f"on atc5, per seed (nfair - BlueSky)\n")
    print("| metric | nfair | BlueSky | mean diff | 95% CI | win | tie | loss | seeds |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key, label, higher in METRICS:
        r = paired(ours, theirs, key, higher, args.tie_eff if key == "mean_path_efficiency" else 0.0)
        ci = "n/a" if math.isnan(r["ci95"]) else f"± {r['ci95']:.4f}"
        print(f"| {label} | {r['ours']:.4f} | {r['bluesky']:.4f} | {r['mean_diff']:+.4f} | {ci} | {r['win']} | "
              f"{r['tie']} | {r['loss']} | {r['n']} |")
    worse = [s for s in sorted(ours) if s in theirs and (ours[s]["los_count"] > theirs[s]["los_count"]
                                                         or ours[s]["arrival_rate"] < theirs[s]["arrival_rate"])]
    print(f"\nseeds where nfair has more LoS or fewer arrivals than BlueSky: {worse or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
