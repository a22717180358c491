"""NF sensitivity in ATC units: sensing radius x epsilon on a suite's seeds (default: atc5-val).

Runs the NF policy (default the "aircraft" law) on every seed of the suite for each pair
(d_s, epsilon), with d_s given to the env (``sensing_radius``, which the NF takes as its own)
and epsilon to :class:`baselines.nf.NFOptions`, and prints a markdown table of the env's
episode metrics (mean over episodes; path efficiency over arrived aircraft). Use validation
seeds (atc5-val) for any choice of parameters, never the test suite.

Usage: ``python benchmarks/nf_sensitivity.py [--suite atc5-val] [--law aircraft]
[--radii-nm 20 30 40] [--epsilons 5e-4 1e-3 2e-3] [--out FILE.json]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

NM = 1852.0


def run(suite: str, law: str, radius_nm: float, epsilon: float) -> dict:
    """Metrics of the NF (``law``, ``epsilon``) at d_s = ``radius_nm`` on every seed of ``suite``."""
    import nfair_env
    from baselines.nf import NFOptions, NFPolicy
    from training.evaluate import run_episode, summarise
    from training.suites import get_suite

    pol = NFPolicy(NFOptions(law=law, epsilon=epsilon))
    eps = []
    for entry in get_suite(suite):
        env = nfair_env.parallel_env(scenario=entry.scenario, sensing_radius=radius_nm * NM, **entry.env_kwargs,
                                     **entry.scenario_options)
        eps += [run_episode(env, pol, s) for s in entry.seeds]
    s = summarise(eps)
    pe = np.array([e["metrics"]["path_efficiency"] for e in eps], dtype=float)
    return {
        "radius_nm": radius_nm, "epsilon": epsilon, "episodes": len(eps),
        "arrival": s["arrival_rate"]["mean"], "los": s["los_count"]["mean"],
        "los_total": int(sum(e["metrics"]["los_count"] for e in eps)),
        "collisions": int(sum(e["metrics"]["collisions"] for e in eps)), "path_eff": float(np.nanmean(pe)),
        "path_eff_ci": s["mean_path_efficiency"]["ci"], "min_sep": s["min_separation"]["mean"],
        "time_to_goal": s["mean_time_to_goal"]["mean"],
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="atc5-val")
    ap.add_argument("--law", default="aircraft")
    ap.add_argument("--radii-nm", type=float, nargs="+", default=[20.0, 30.0, 40.0])
    ap.add_argument("--epsilons", type=float, nargs="+", default=[5e-4, 1e-3, 2e-3])
    ap.add_argument("--out", default=None, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    print(f"# NF law {args.law!r} on {args.suite}; d_s and epsilon grid")
    print("| d_s NM | epsilon | episodes | arrival | LoS/ep | LoS total | collisions | path eff (arrived) | min sep "
          "| time to goal s | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for r in args.radii_nm:
        for e in args.epsilons:
            t0 = time.perf_counter()
            row = run(args.suite, args.law, r, e)
            row["wall_s"] = time.perf_counter() - t0
            rows.append(row)
            print(f"| {r:g} | {e:g} | {row['episodes']} | {row['arrival']:.3f} | {row['los']:.2f} | {row['los_total']} | "
                  f"{row['collisions']} | {row['path_eff']:.4f} | {row['min_sep']:.2f} | {row['time_to_goal']:.0f} | "
                  f"{row['wall_s']:.0f} |", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"suite": args.suite, "law": args.law, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
