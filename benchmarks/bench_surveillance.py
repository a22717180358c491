"""Cost of the broadcast picture (nfair_env.surveillance) per batched step: perfect vs adsb vs degraded.

Rows: B = 1024 copies x N = 5 aircraft and B = 1 x N = 1000 (random_atc, substeps 1,
autoreset "next_step", random actions drawn beforehand, as ``bench_vector.py``), each under
the presets ``perfect`` (no model: the truth), ``adsb`` and ``degraded``. Columns: the
simulator's agent-steps/s, ms per batched step, and the model's overhead over ``perfect``
(ms per step and %). The simulator target (docs/design/architecture.md §6) is 1M agent-steps/s at
1024 x 5. Best of ``repeats`` runs, the presets interleaved. The CPU columns (this process's
CPU time, ``time.process_time``) leave out the time the process waited for a core, so on a
loaded machine they are the steadier measure of the model's cost.

    python benchmarks/bench_surveillance.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from nfair_env.config import EnvConfig  # noqa: E402
from nfair_env.sim import Simulator  # noqa: E402

PRESETS = ("perfect", "adsb", "degraded")


def make(surv: str, b: int, n: int) -> tuple[Simulator, np.ndarray]:
    opts = {"n_aircraft": n} if n <= 20 else {"n_aircraft": n, "density": 10.0}
    sim = Simulator("random_atc", b, EnvConfig(surveillance=surv), opts, autoreset_mode="next_step")
    sim.reset(seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (8, b, n, 3))
    for k in range(3):  # warm-up
        sim.step(pool[k])
    return sim, pool


def run(sim: Simulator, pool: np.ndarray, steps: int) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) for ``steps`` steps."""
    t0, c0 = time.perf_counter(), time.process_time()
    for t in range(steps):
        sim.step(pool[t % 8])
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else 7
    rows = []
    for b, n, steps in ((1024, 5, 40 if args.quick else 100), (1, 1000, 10 if args.quick else 25)):
        sims = {s: make(s, b, n) for s in PRESETS}
        best = {s: np.inf for s in PRESETS}
        cpu = {s: np.inf for s in PRESETS}
        for _ in range(repeats):  # presets interleaved, so that load changes hit them alike
            for s in PRESETS:
                wall, c = run(*sims[s], steps)
                best[s], cpu[s] = min(best[s], wall), min(cpu[s], c)
        base, cbase = best["perfect"] / steps * 1e3, cpu["perfect"] / steps * 1e3
        for s in PRESETS:
            ms, cms = best[s] / steps * 1e3, cpu[s] / steps * 1e3
            rows.append((b, n, s, steps * b * n / best[s], ms, ms - base, 100.0 * (ms - base) / base, cms,
                         cms - cbase, steps * b * n / cpu[s]))
    print(f"{'B':>5} {'N':>5} {'surveillance':>12} {'agent-steps/s':>14} {'ms/step':>9} {'overhead ms':>12} "
          f"{'overhead %':>10} {'CPU ms/step':>12} {'CPU overhead':>13} {'agent-steps/CPU-s':>18}")
    for b, n, surv, rate, ms, d, pct, cms, cd, crate in rows:
        print(f"{b:>5} {n:>5} {surv:>12} {rate:>14,.0f} {ms:>9.3f} {d:>12.3f} {pct:>9.1f}% {cms:>12.3f} "
              f"{cd:>13.3f} {crate:>18,.0f}")


if __name__ == "__main__":
    main()
