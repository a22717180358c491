"""MVP before / after the policy-layer fix (docs/mvp.md), paired per seed on random_atc.

"before" is ``mvp-bluesky`` (BlueSky 1.1.1's policy behaviour, exactly nfair's MVP before the
fix), "after" is ``mvp``. For each N it prints, over the seeds: LoS events (the simulator's
strict count, and the episodes whose worst intrusion is >= 1e-9, i.e. not the rounding of a
pair one minimum apart), mean path efficiency, the worst route factor (flown / straight, the
largest over aircraft and seeds) and the mean per-seed worst route factor, with the mean
per-seed difference after - before and its 95% Student-t interval.

    PYTHONPATH=$PWD python benchmarks/mvp_boundary_fix.py --seeds 25 --n 20,40 --density 40
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def _episode_stats(ep: dict) -> dict[str, float]:
    m = ep["metrics"]
    eff = np.array([np.nan if x is None else x for x in m["path_efficiency"]], dtype=float)
    return {"los": float(m["los_count"]), "los_real": float(m["worst_intrusion"] >= 1e-9 and m["los_count"] > 0),
            "eff": float(m["mean_path_efficiency"]), "route_max": float(np.nanmax(1.0 / eff)),
            "arrival": float(m["arrival_rate"])}


def _ci(d: np.ndarray) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan


def main(argv: list[str] | None = None) -> int:
    from baselines.registry import make_reference_policy
    from training.evaluate import run_batch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=25)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--n", default="20,40", help="aircraft counts, comma separated")
    ap.add_argument("--density", type=float, default=40.0, help="aircraft per 10,000 NM^2")
    ap.add_argument("--before", default="mvp-bluesky")
    ap.add_argument("--after", default="mvp")
    a = ap.parse_args(argv)
    seeds = list(range(a.first_seed, a.first_seed + a.seeds))
    print(f"random_atc, density {a.density:g}, seeds {seeds[0]}..{seeds[-1]}: {a.before} -> {a.after}")
    print("| N | metric | before | after | after - before (95% CI) |")
    print("|---|---|---|---|---|")
    for n in (int(x) for x in a.n.split(",")):
        res = {}
        for spec in (a.before, a.after):
            eps, _ = run_batch(make_reference_policy(spec), "random_atc", seeds, {"n_aircraft": n, "density": a.density})
            res[spec] = [_episode_stats(e) for e in eps]
        for key, label in (("los", "LoS events / episode"), ("los_real", "episodes with LoS intrusion >= 1e-9"),
                           ("eff", "mean path efficiency"), ("route_max", "worst route factor / episode"),
                           ("arrival", "arrival rate")):
            b = np.array([r[key] for r in res[a.before]])
            f = np.array([r[key] for r in res[a.after]])
            d = f - b
            fmt = "{:.4f}" if key in ("eff", "route_max", "arrival") else "{:.2f}"
            print(f"| {n} | {label} | {fmt.format(b.mean())} | {fmt.format(f.mean())} | "
                  f"{fmt.format(d.mean())} ± {fmt.format(_ci(d))} |")
        wb = max(r["route_max"] for r in res[a.before])
        wf = max(r["route_max"] for r in res[a.after])
        print(f"| {n} | worst route factor, all seeds | {wb:.3f} | {wf:.3f} | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
