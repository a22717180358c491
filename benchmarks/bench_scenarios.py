"""Benchmark of scenario construction and validation at N = 100, 1000, 10000 aircraft.

Rows per N:

* ``build+validate``: :func:`nfair_env.scenarios.builder.build_scenario` on given positions
  (ATC units, starts and goals on jittered 12 NM grids in a cylinder workspace): the cost of
  every check of ``Scenario.__post_init__`` (types, ranges, workspace, arrival reach, and
  the start and goal contact tests by k-d tree), without any drawing.
* ``contact checks``: the two k-d tree contact tests alone
  (:func:`nfair_env.scenarios.base.first_contact` on starts and on goals).
* ``dense N x N (old)``: the start-collision test the k-d tree replaced (an N x N distance
  matrix), for N <= 2000 only (at 10,000 it needs ~2.4 GB).
* ``random_atc``: the registered family (seeded rejection sampling at 10 aircraft per
  10,000 NM^2 plus the conflict-ahead test, then build+validate).

Median of ``--repeats`` calls after one warm-up (random_atc: a new seed per call).

Usage::

    python benchmarks/bench_scenarios.py            # N = 100, 1000, 10000
    python benchmarks/bench_scenarios.py --quick    # N = 100, 1000, one repeat
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nfair_env.scenarios import Workspace, make_scenario  # noqa: E402
from nfair_env.scenarios.base import first_contact  # noqa: E402
from nfair_env.scenarios.builder import build_scenario  # noqa: E402
from nfair_env.units import FL, NM  # noqa: E402


def grid_positions(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, Workspace]:
    """(N, 3) starts and goals on jittered 12 NM grids (no contact), and a workspace holding them."""
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.divmod(np.arange(n), side), axis=-1).astype(float)
    start = np.column_stack([(ij - side / 2) * 12 * NM + rng.uniform(-NM, NM, (n, 2)), np.full(n, 300 * FL)])
    goal = start + np.array([6 * NM, 6 * NM, 0.0])
    radius = side * 12 * NM
    return start, goal, Workspace("cylinder", (0.0, 0.0, 0.0), radius, 100 * FL, 450 * FL)


def _median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):  # bounded
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def dense_start_check(pos: np.ndarray, radius: np.ndarray) -> bool:
    """The replaced O(N^2) test: any pair with distance <= r_i + r_j."""
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    contact = radius[:, None] + radius[None, :]
    iu = np.triu_indices(pos.shape[0], 1)
    return bool(np.any(d[iu] <= contact[iu]))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    repeats = 1 if args.quick else args.repeats
    rng = np.random.default_rng(0)
    print("| N | build+validate (s) | contact checks (s) | dense N x N (old) (s) | random_atc draw+build (s) |")
    print("|---|---|---|---|---|")
    for n in sizes:
        start, goal, ws = grid_positions(n, rng)
        sc = build_scenario("bench", start, goal, "si", ws, 1000)
        r = sc.limits.radius
        t_build = _median_time(lambda: build_scenario("bench", start, goal, "si", ws, 1000), repeats)
        t_contact = _median_time(lambda: (first_contact(sc.start_pos, r), first_contact(sc.goal_pos, r)), repeats)
        t_dense = (f"{_median_time(lambda: dense_start_check(sc.start_pos, r), repeats):.4f}" if n <= 2000
                   else "n/a (memory)")
        seeds = iter(range(10_000, 10_000 + repeats + 1))
        t_family = _median_time(lambda: make_scenario("random_atc", np.random.default_rng(next(seeds)), n_aircraft=n),
                                repeats)
        print(f"| {n} | {t_build:.4f} | {t_contact:.4f} | {t_dense} | {t_family:.3f} |")


if __name__ == "__main__":
    main()
