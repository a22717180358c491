"""Benchmark of MVP: :func:`baselines.mvp.resolve` and :meth:`baselines.mvp.MVPPolicy.controls`.

Traffic: nfair's ``random_atc`` scenarios (ATC units, random tracks, FL280-FL320, 30% changing
level) at its default density of 10 aircraft per 10,000 NM^2, and at 111 (1000 aircraft in
300 x 300 NM, the density of ``bench_conflicts.py`` and of the BlueSky timings of docs/design/peers.md); N
aircraft in one copy, and B = 1024 copies of 5.
The policy is first flown for ``--warm`` steps from the scenario's start (model (1) integrated
with its own controls) so that it has conflicts and pairs under resolution, then timed on
that state (the memory evolves call by call, as it does in an episode: each timed call is one
full decision step). ``resolve`` is timed on the same positions and velocities (one copy; the
1024 x 5 row flattens the copies with offsets, as the policy does).

Prints the median ms per call, the number of conflict pairs at the timed state and the
aircraft under resolution.

    python benchmarks/bench_mvp.py            # N = 5, 100, 1000 and 1024 x 5
    python benchmarks/bench_mvp.py --quick    # fewer repeats
    python benchmarks/bench_mvp.py --grid     # MVPPolicy.controls at N = 20, 50, 200 and B = 1, 16
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from baselines.mvp import MVPPolicy, resolve  # noqa: E402
from nfair_env.dynamics import step_dynamics, wrap_angle  # noqa: E402
from nfair_env.scenarios import make_scenario  # noqa: E402
from nfair_env.sim.state import ScenarioBatch, Traffic  # noqa: E402


def _batch(b: int, n: int, seed: int, density: float) -> tuple[Traffic, ScenarioBatch]:
    scs = [make_scenario("random_atc", np.random.default_rng(seed + k), n_aircraft=n, density=density)
           for k in range(b)]
    sb = ScenarioBatch.from_scenarios(scs)
    tr = Traffic(pos=sb.start_pos.copy(), heading=wrap_angle(sb.start_heading.copy()), u=sb.limits.u_desired.copy(),
                 w=np.zeros((b, n)), omega=np.zeros((b, n)), active=np.ones((b, n), bool), goal=sb.goal_pos.copy(),
                 goal_heading=sb.goal_heading.copy(), time=np.zeros(b), steps=np.zeros(b, np.int64),
                 age=np.zeros((b, n), np.int64))
    return tr, sb


def _step(tr: Traffic, c: np.ndarray, dt: float) -> None:
    tr.u, tr.w, tr.omega = c[..., 0], c[..., 1], c[..., 2]
    tr.pos, tr.heading = step_dynamics(tr.pos, tr.heading, tr.u, tr.w, tr.omega, dt)
    tr.age += 1
    tr.steps += 1


def _median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def bench(b: int, n: int, density: float, repeats: int, warm: int, method: str) -> dict:
    tr, sb = _batch(b, n, seed=1, density=density)
    pol = MVPPolicy()
    for _ in range(warm):  # fly into the traffic so the memory holds pairs
        _step(tr, pol.controls(tr, sb), sb.dt)
    bn = b * n
    pos = tr.pos.reshape(bn, 3).copy()
    vel = tr.vel.reshape(bn, 3)
    if b > 1:  # the copies side by side, far apart (as the policy flattens them)
        g = int(np.ceil(np.sqrt(b)))
        cell = 4.0 * float(np.abs(pos[:, :2]).max()) + 2.0e6
        cb = np.arange(bn) // n
        pos[:, 0] += (cb % g) * cell
        pos[:, 1] += (cb // g) * cell
    sh, sv = sb.sep_h.reshape(bn), sb.sep_v.reshape(bn)
    look = float(sb.lookahead[0])
    res = resolve(pos, vel, sh, sv, look, method=method)
    t_res = _median_ms(lambda: resolve(pos, vel, sh, sv, look, method=method), repeats)
    t_pol = _median_ms(lambda: pol.controls(tr, sb), repeats)
    reso = 0 if pol._mem.pairs.shape[0] == 0 else len(np.unique(np.concatenate([pol._mem.pairs // bn,
                                                                                    pol._mem.pairs % bn])))
    return {"B": b, "N": n, "resolve_ms": t_res, "controls_ms": t_pol, "conflicts": res.n_conflicts,
            "under_resolution": reso, "candidates": res.detection.n_candidates}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="MVP resolve / MVPPolicy.controls timings")
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--warm", type=int, default=5, help="policy steps flown before timing")
    ap.add_argument("--method", default="horizontal", choices=["horizontal", "3d"])
    ap.add_argument("--grid", action="store_true",
                    help="only MVPPolicy.controls at N = 20, 50, 200 and B = 1, 16 (density 10)")
    args = ap.parse_args(argv)
    if args.grid:
        print(f"MVPPolicy.controls ({args.method}), random_atc (density 10) after {args.warm} policy steps, "
              "median ms per call\n")
        print("| N | B = 1 ms | B = 16 ms |")
        print("|---|---|---|")
        for n in (20, 50, 200):
            ms = [bench(b, n, 10.0, (10 if args.quick else 40) if b * n <= 1000 else (5 if args.quick else 15),
                        args.warm, args.method)["controls_ms"] for b in (1, 16)]
            print(f"| {n} | {ms[0]:.3f} | {ms[1]:.3f} |")
        return 0
    # (B, N, density in aircraft per 10,000 NM^2): random_atc's default 10, and 111 = 1000 aircraft
    # in 300 x 300 NM, the density of bench_conflicts.py and of the BlueSky detection timings of docs/design/peers.md
    rows = [(1, 5, 10.0), (1, 100, 10.0), (1, 1000, 10.0), (1, 1000, 111.0), (1024, 5, 10.0)]
    print(f"MVP ({args.method}), random_atc traffic after {args.warm} policy steps, median ms per call\n")
    print("| B x N | density | resolve ms | MVPPolicy.controls ms | conflict pairs | under resolution "
          "| candidate pairs |")
    print("|---|---|---|---|---|---|---|")
    for b, n, dens in rows:
        reps = (20 if args.quick else 100) if b * n <= 100 else (5 if args.quick else 20)
        r = bench(b, n, dens, reps, args.warm, args.method)
        print(f"| {b} x {n} | {dens:g} | {r['resolve_ms']:.3f} | {r['controls_ms']:.3f} | {r['conflicts']} | "
              f"{r['under_resolution']} | {r['candidates']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
