"""Throughput of the single-agent ownship env (``nfair/Ownship-v0``): ownship-steps/s.

Rows: the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
at B copies x N aircraft (``ownship_encounters`` with N - 1 intruders) for each traffic
policy, with random ownship actions drawn beforehand (a pool of 16 (B, 3) arrays, cycled);
one step = the traffic policy's batched controls + the simulator's step of every copy
(dynamics, proximity, rewards, terminations, observations) + the automatic resets of the
copies whose ownship ended. Then the single env (``gym.make``, with Gymnasium's default
wrappers) and, for scale, ``SyncVectorEnv`` over it, and the simulator alone (no traffic
policy: random actions for all N slots, ``nfair_env.vector_env``) at the same B x N, to read
the numbers against the machine's load. Best of ``--repeats`` runs of ``--steps`` steps, in
wall time and in this process's CPU time (what the step costs with a core to itself).

    python benchmarks/bench_ownship.py [--quick] [--steps 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402

import nfair_env  # noqa: E402  (its import registers nfair/Ownship-v0)


def _time(step, pool, steps: int, repeats: int) -> tuple[float, float]:
    """Best (wall, CPU) times (s) of ``repeats`` runs of ``steps`` calls ``step(pool[t % len(pool)])``.

    The CPU time (``time.process_time``, this process only) is what a run takes when it has a
    core to itself; on a shared, loaded machine the wall time is longer.
    """
    for k in range(3):  # warm-up
        step(pool[k % len(pool)])
    best, best_cpu = np.inf, np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for t in range(steps):
            step(pool[t % len(pool)])
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def bench_vector(traffic: str, b: int, n: int, steps: int, repeats: int, mode: str = "vector_entry_point"
                 ) -> tuple[float, float]:
    """(wall, CPU) seconds per vector step of ``make_vec`` at B x N."""
    envs = gym.make_vec("nfair/Ownship-v0", num_envs=b, vectorization_mode=mode, traffic_policy=traffic,
                        n_intruders=n - 1)
    envs.reset(seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (16, b, 3)).astype(np.float32)
    wall, cpu = _time(envs.step, pool, steps, repeats)
    envs.close()
    return wall / steps, cpu / steps


def bench_single(traffic: str, n: int, steps: int, repeats: int) -> tuple[float, float]:
    """(wall, CPU) seconds per step of ``gym.make`` (OrderEnforcing + PassiveEnvChecker), resetting when the ownship ends."""
    env = gym.make("nfair/Ownship-v0", traffic_policy=traffic, n_intruders=n - 1)
    env.reset(seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (16, 3)).astype(np.float32)

    def step(a):
        if any(env.step(a)[2:4]):
            env.reset()

    wall, cpu = _time(step, pool, steps, repeats)
    return wall / steps, cpu / steps


def bench_sim(b: int, n: int, steps: int, repeats: int) -> tuple[float, float]:
    """(wall, CPU) seconds per step of the simulator alone (``nfair_env.vector_env``, random actions for every slot)."""
    venv = nfair_env.vector_env("ownship_encounters", num_envs=b, n_intruders=n - 1)
    venv.reset(seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (16, b, n, 3)).astype(np.float32)
    wall, cpu = _time(venv.step, pool, steps, repeats)
    return wall / steps, cpu / steps


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="64 x 5 only, fewer steps")
    args = ap.parse_args(argv)
    steps, repeats = (50, 2) if args.quick else (args.steps, args.repeats)
    sizes = [(64, 5)] if args.quick else [(1, 5), (64, 5), (256, 5), (1024, 5), (64, 10)]
    rows: list[tuple[str, str, int, int, tuple[float, float]]] = []
    for traffic in ("mvp", "direct", "nf-aircraft"):
        for b, n in sizes:
            rows.append(("vector_entry_point", traffic, b, n, bench_vector(traffic, b, n, steps, repeats)))
    rows.append(("gym.make (single)", "mvp", 1, 5, bench_single("mvp", 5, steps, repeats)))
    if not args.quick:
        rows.append(("SyncVectorEnv", "mvp", 64, 5, bench_vector("mvp", 64, 5, max(10, steps // 10), repeats, "sync")))
    for b, n in sizes:
        rows.append(("simulator alone", "(none)", b, n, bench_sim(b, n, steps, repeats)))
    print(f"{'env':<20} {'traffic':<12} {'copies x aircraft':>18} {'ownship-steps/s':>16} {'ms / step':>10} "
          f"{'CPU ms / step':>14} {'steps/s (CPU)':>14}")
    for env, traffic, b, n, (wall, cpu) in rows:
        note = f"   (agent-steps/s: {b * n / wall:,.0f})" if env == "simulator alone" else ""
        print(f"{env:<20} {traffic:<12} {f'{b} x {n}':>18} {b / wall:>16,.0f} {wall * 1e3:>10.3f} {cpu * 1e3:>14.3f} "
              f"{b / cpu:>14,.0f}{note}")

if __name__ == "__main__":
    main()
