"""Evaluation wall time: the batched path (all seeds of an entry as one Simulator) against the
sequential one (one PettingZoo env per seed), same policy, same suite, same records.

    python benchmarks/bench_evaluate.py                              # direct, nf, mvp on atc5 and atc20
    python benchmarks/bench_evaluate.py --policies mvp --suites atc5 --repeats 3

Prints one row per (policy, suite): the wall time of ``evaluate_suite`` in each mode (best
of ``--repeats``), the ratio, and whether every per-episode record is identical (``==``) or
only equal to a relative 1e-9 (``~``, MVP's cross-copy offset; ``tests/test_evaluate.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from training.evaluate import evaluate_suite  # noqa: E402


def _same(a: dict, b: dict) -> str:
    if all(x["metrics"] == y["metrics"] for x, y in zip(a["episodes"], b["episodes"])):
        return "=="

    def close(p, q):
        if isinstance(p, list):
            return len(p) == len(q) and all(close(u, v) for u, v in zip(p, q))
        if p is None or q is None or isinstance(p, bool):
            return p == q
        return math.isclose(p, q, rel_tol=1e-9, abs_tol=1e-12)

    ok = all(close(x["metrics"][k], y["metrics"][k]) for x, y in zip(a["episodes"], b["episodes"]) for k in x["metrics"])
    return "~" if ok else "DIFFERENT"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", nargs="*", default=["direct", "nf", "mvp"])
    ap.add_argument("--suites", nargs="*", default=["atc5", "atc20"])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args(argv)
    if args.repeats < 1:
        raise SystemExit("--repeats must be >= 1")
    print("| policy | suite | episodes | sequential s | batched s | speed-up | records |")
    print("|---|---|---|---|---|---|---|")
    for pol in args.policies:
        for suite in args.suites:
            best, res = {}, {}
            for mode in ("sequential", "batched"):
                for _ in range(args.repeats):  # bounded by --repeats
                    t0 = time.perf_counter()
                    res[mode] = evaluate_suite(pol, suite, progress=False, mode=mode)
                    best[mode] = min(best.get(mode, math.inf), time.perf_counter() - t0)
            n = len(res["batched"]["episodes"])
            print(f"| {pol} | {suite} | {n} | {best['sequential']:.2f} | {best['batched']:.2f} | "
                  f"{best['sequential'] / best['batched']:.1f}x | {_same(res['sequential'], res['batched'])} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
