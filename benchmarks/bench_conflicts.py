"""Benchmark of :func:`nfair_env.conflicts.detect` on random en-route traffic.

Traffic: ground speed 250 kt +/- 30 kt (uniform), random tracks, altitudes uniform in
FL200-FL300, 80% level and 20% climbing or descending at 1500 fpm; separation 5 NM /
1000 ft, lookahead 300 s. The density is that of 1000 aircraft in a 300 x 300 NM box, the
box growing with N (side = 300 NM * sqrt(N / 1000)).

Prints, per N, the median time per call (after a warm-up) of ``detect`` (method "auto":
the dense upper-triangle path up to ``DENSE_MAX_N`` aircraft, the k-d tree above; for small
N the tree path is shown too), the number of candidate pairs examined, conflicts and LoS;
and for N <= 1000 the same for a brute-force N x N reference (BlueSky-style matrices),
checked to agree.

Usage::

    python benchmarks/bench_conflicts.py            # N = 100, 1000, 10000
    python benchmarks/bench_conflicts.py --quick    # fewer repeats, N = 100, 1000
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

NM = 1852.0
FT = 0.3048
KT = NM / 3600.0
FPM = FT / 60.0

SEP_H = 5.0 * NM
SEP_V = 1000.0 * FT
LOOKAHEAD = 300.0


def _load_conflicts():
    """Import nfair_env.conflicts, falling back to the file if the package is incomplete."""
    root = Path(__file__).resolve().parents[1]
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    try:
        from nfair_env import conflicts

        return conflicts
    except Exception:  # noqa: BLE001 - the package's __init__ may not be importable yet
        path = root / "nfair_env" / "conflicts.py"
        spec = importlib.util.spec_from_file_location("_nfair_conflicts", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        return mod


def make_traffic(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) positions (m) and velocities (m/s) of random en-route traffic."""
    side = 300.0 * NM * np.sqrt(n / 1000.0)
    pos = np.empty((n, 3))
    pos[:, :2] = rng.uniform(0.0, side, (n, 2))
    pos[:, 2] = rng.uniform(200 * 100 * FT, 300 * 100 * FT, n)
    gs = rng.uniform(220.0, 280.0, n) * KT
    trk = rng.uniform(0.0, 2.0 * np.pi, n)
    vel = np.empty((n, 3))
    vel[:, 0] = gs * np.sin(trk)
    vel[:, 1] = gs * np.cos(trk)
    u = rng.uniform(size=n)
    vel[:, 2] = np.where(u < 0.1, -1500.0 * FPM, np.where(u < 0.2, 1500.0 * FPM, 0.0))
    return pos, vel


def dense_reference(pos: np.ndarray, vel: np.ndarray, sh: float, sv: float, T: float):
    """BlueSky-style N x N detection (brute force); returns (conflict pairs, LoS pairs)."""
    d = pos[None, :, :] - pos[:, None, :]  # [i, j] = p_j - p_i
    dv = vel[None, :, :] - vel[:, None, :]
    dv2 = np.maximum(dv[..., 0] ** 2 + dv[..., 1] ** 2, (1e-7 * sh / T) ** 2)
    tcpa = -(d[..., 0] * dv[..., 0] + d[..., 1] * dv[..., 1]) / dv2
    dist = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    dcpa2 = np.abs(dist**2 - tcpa**2 * dv2)
    hconf = dcpa2 < sh * sh
    dth = np.sqrt(np.maximum(0.0, sh * sh - dcpa2)) / np.sqrt(dv2)
    dz, dvs = d[..., 2], dv[..., 2]
    lvl = np.abs(dvs) < 1e-7 * sv / T
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(lvl, np.inf, (-sv - dz) / np.where(lvl, 1.0, dvs))
        b = np.where(lvl, np.inf, (sv - dz) / np.where(lvl, 1.0, dvs))
    inside = np.abs(dz) < sv
    tin_v = np.where(lvl, np.where(inside, -np.inf, np.inf), np.minimum(a, b))
    tout_v = np.where(lvl, np.where(inside, np.inf, -np.inf), np.maximum(a, b))
    t_in = np.maximum(tcpa - dth, tin_v)
    t_out = np.minimum(tcpa + dth, tout_v)
    upper = np.triu(np.ones(dz.shape, dtype=bool), 1)
    conf = hconf & (t_in <= t_out) & (t_out > 0) & (t_in < T) & upper
    los = (dist < sh) & inside & upper
    return np.argwhere(conf), np.argwhere(los)


def _time(fn, repeats: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, skip N = 10000")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    conflicts = _load_conflicts()
    rng = np.random.default_rng(args.seed)
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    reps = {100: 50, 1000: 20, 10000: 7} if not args.quick else {100: 10, 1000: 5}
    targets = {1000: 10.0, 10000: 300.0}

    print(f"detect: 5 NM / 1000 ft, lookahead {LOOKAHEAD:.0f} s, 1000 ac per 300x300 NM")
    hdr = f"{'method':<8} {'N':>7} {'ms/call':>9} {'candidates':>11} {'conflicts':>10} {'LoS':>6} {'target':>8}"
    print(hdr)
    print("-" * len(hdr))
    ok = True
    for n in sizes:
        pos, vel = make_traffic(n, rng)
        res = conflicts.detect(pos, vel, SEP_H, SEP_V, LOOKAHEAD)
        ms = _time(lambda: conflicts.detect(pos, vel, SEP_H, SEP_V, LOOKAHEAD), reps[n])
        tgt = targets.get(n)
        flag = "" if tgt is None else (f"<={tgt:g}" + (" ok" if ms <= tgt else " MISS"))
        ok &= tgt is None or ms <= tgt
        print(f"{'detect':<8} {n:>7} {ms:>9.3f} {res.n_candidates:>11} {res.n_conflicts:>10} {res.n_los:>6} {flag:>8}")
        if n <= conflicts.DENSE_MAX_N:  # "auto" ran the dense path: show the k-d tree path too
            rt = conflicts.detect(pos, vel, SEP_H, SEP_V, LOOKAHEAD, method="tree")
            mst = _time(lambda: conflicts.detect(pos, vel, SEP_H, SEP_V, LOOKAHEAD, method="tree"), reps[n])
            print(f"{'tree':<8} {n:>7} {mst:>9.3f} {rt.n_candidates:>11} {rt.n_conflicts:>10} {rt.n_los:>6} {'':>8}")
        if n <= 1000:
            ref_c, ref_l = dense_reference(pos, vel, SEP_H, SEP_V, LOOKAHEAD)
            if not (np.array_equal(ref_c, res.conflict_pairs) and np.array_equal(ref_l, res.los_pairs)):
                print("  !! dense reference disagrees")
                ok = False
            msd = _time(lambda: dense_reference(pos, vel, SEP_H, SEP_V, LOOKAHEAD), max(3, reps[n] // 5))
            print(f"{'brute':<8} {n:>7} {msd:>9.3f} {n * (n - 1) // 2:>11} {len(ref_c):>10} {len(ref_l):>6} {'':>8}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
