"""Benchmark of the BlueSky interchange and measurement of its projection's error.

Timing table: :func:`nfair_env.scenarios.to_bluesky` and :func:`from_bluesky` on N-aircraft
files (N = 1,000 and 10,000; ``--quick``: 1,000 only). Traffic: a square grid of starts
6 NM apart at FL300 (so every pair is separated), each aircraft's goal 40 NM away on a
random track, levels FL280-FL320; the workspace cylinder encloses everything. Times are
the median of ``--repeats`` runs (wall clock; ``--clock cpu`` for process CPU time on a
shared machine), the file written to a temporary directory; ``from_bluesky`` includes the
Scenario's validation.

Projection table: for cylinders of radius 60, 160 and 300 NM about a reference at 52N (and
the equator), the relative difference between nfair's planar distance and the great-circle
distance on BlueSky's sphere (R = 6,371 km) over 400 random points (79,800 pairs) and the
largest absolute difference for pairs <= 10 NM apart (separation-scale distances); and
the round-trip (nfair -> .scn -> nfair) position, heading and speed errors on the 10,000-
aircraft file.

Usage::

    python benchmarks/bench_interchange.py            # N = 1000, 10000
    python benchmarks/bench_interchange.py --quick    # N = 1000, fewer repeats
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from nfair_env.scenarios import Workspace, from_bluesky, to_bluesky  # noqa: E402
from nfair_env.scenarios.bluesky import R_EARTH, Projection  # noqa: E402
from nfair_env.scenarios.builder import build_scenario  # noqa: E402
from nfair_env.units import FL, NM  # noqa: E402


def grid_scenario(n: int, seed: int = 0):
    """N aircraft on a 6 NM grid at FL280-FL320, goals 40 NM away on random tracks."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    xy = np.stack([k % side, k // side], axis=-1) * 6 * NM
    xy -= xy.mean(axis=0)
    z = (280 + 10 * rng.integers(0, 5, n)) * FL
    trk = rng.uniform(0, 2 * np.pi, n)
    start = np.c_[xy, z]
    goal = np.c_[xy + 40 * NM * np.c_[np.cos(trk), np.sin(trk)], z]
    radius = float(np.hypot(*np.abs(xy).max(axis=0))) + 50 * NM
    ws = Workspace("cylinder", (0, 0, 0), radius, 100 * FL, 450 * FL)
    return build_scenario(f"grid{n}", start, goal, "si", ws, 2000)


def _timed(fn, repeats: int, clock) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = clock()
        out = fn()
        times.append(clock() - t0)
    return statistics.median(times), out


def projection_rows() -> list[str]:
    rows = []
    for lat0 in (52.0, 0.0):
        proj = Projection(lat0, 4.0)
        for r_nm in (60, 160, 300):
            rng = np.random.default_rng(1)
            r = r_nm * NM * np.sqrt(rng.uniform(0, 1, 400))
            a = rng.uniform(0, 2 * np.pi, 400)
            x, y = r * np.cos(a), r * np.sin(a)
            lat, lon = np.radians(proj.to_latlon(x, y))
            i, j = np.triu_indices(400, 1)
            hav = np.sin((lat[j] - lat[i]) / 2) ** 2 + np.cos(lat[i]) * np.cos(lat[j]) * np.sin((lon[j] - lon[i]) / 2) ** 2
            d_gc = 2 * R_EARTH * np.arcsin(np.sqrt(hav))
            d_pl = np.hypot(x[i] - x[j], y[i] - y[j])
            rel = np.abs(d_pl - d_gc) / d_gc
            near = d_gc <= 10 * NM
            rows.append(f"| {lat0:.0f} | {r_nm} | {rel.max():.2e} | {np.abs(d_pl - d_gc)[near].max():.3f} |")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--clock", choices=["wall", "cpu"], default="wall")
    args = ap.parse_args()
    sizes = [1000] if args.quick else [1000, 10000]
    repeats = args.repeats or (2 if args.quick else 5)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    print(f"BlueSky interchange ({args.clock} clock, median of {repeats})\n")
    print("| N aircraft | file lines | file MB | to_bluesky (ms) | from_bluesky (ms) |")
    print("|---|---|---|---|---|")
    errors = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            sc = grid_scenario(n)
            path = Path(tmp) / f"grid{n}.scn"
            t_exp, _ = _timed(lambda: to_bluesky(sc, path), repeats, clock)
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                t_imp, back = _timed(lambda: from_bluesky(path), repeats, clock)
            text = path.read_text()
            print(f"| {n:,} | {text.count(chr(10)):,} | {len(text) / 1e6:.2f} | {1e3 * t_exp:.1f} | {1e3 * t_imp:.1f} |")
            dh = np.angle(np.exp(1j * (back.start_heading - sc.start_heading)))
            errors = (n, np.abs(back.start_pos - sc.start_pos).max(), np.abs(back.goal_pos - sc.goal_pos).max(),
                      np.abs(dh).max(), np.abs(back.limits.u_desired - sc.limits.u_desired).max())
    print(f"\nround trip nfair -> .scn -> nfair, N = {errors[0]:,}: max |start error| {errors[1]:.2e} m, "
          f"|goal error| {errors[2]:.2e} m, |heading error| {errors[3]:.2e} rad, |u_d error| {errors[4]:.2e} m/s")
    print("\nprojection (azimuthal equidistant, sphere R = 6,371 km): planar vs great-circle distance")
    print("| ref lat (deg) | workspace radius (NM) | max relative error | max abs error, pairs <= 10 NM (m) |")
    print("|---|---|---|---|")
    for row in projection_rows():
        print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
