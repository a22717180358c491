"""Batched simulation throughput: ``nfair_env.vector_env`` with random actions (agent-steps/s).

Rows: N = 5 and 20 aircraft per copy x B = 1, 64, 1024, 4096 copies (random_atc, substeps 1,
autoreset "next_step"); the actions are drawn beforehand (a pool of 16 random (B, N, 3)
arrays, cycled), so the rate is the simulator's alone: dynamics, proximity (LoS,
collisions), rewards, terminations, metrics and observations of every step, and the
automatic resets of the copies that finish. If ``vmas`` is installed, its ``navigation``
scenario (torch, CPU) is timed in the same run at the same B and N as a peer.

    python benchmarks/bench_vector.py [--quick] [--scenario random_atc] [--no-vmas]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import nfair_env  # noqa: E402


def bench_nfair(scenario: str, b: int, n: int, steps: int, repeats: int) -> tuple[float, float, float]:
    """(agent-steps/s, ms per batched step, episodes ended per copy-step) of the best of ``repeats`` runs."""
    venv = nfair_env.vector_env(scenario, num_envs=b, n_aircraft=n)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, (16, b, n, 3)).astype(np.float32)
    for k in range(3):  # warm-up
        venv.step(pool[k])
    best = np.inf
    ended = 0
    for _ in range(repeats):
        ended = 0
        t0 = time.perf_counter()
        for t in range(steps):
            ended += len(venv.step(pool[t % 16])[4]["episode_metrics"])
        best = min(best, time.perf_counter() - t0)
    return steps * b * n / best, best / steps * 1e3, ended / (steps * b)


def bench_vmas(b: int, n: int, steps: int, repeats: int) -> tuple[float, float] | None:
    """VMAS navigation (CPU) with random actions: (agent-steps/s, ms per step), or None if absent."""
    try:
        import torch
        import vmas
    except ImportError:
        return None
    torch.set_num_threads(2)
    env = vmas.make_env("navigation", num_envs=b, device="cpu", continuous_actions=True, n_agents=n, seed=0)
    env.reset()
    acts = [[env.get_random_action(a) for a in env.agents] for _ in range(8)]
    for k in range(3):
        env.step(acts[k % 8])
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for t in range(steps):
            env.step(acts[t % 8])
        best = min(best, time.perf_counter() - t0)
    return steps * b * n / best, best / steps * 1e3


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (noisier)")
    ap.add_argument("--scenario", default="random_atc")
    ap.add_argument("--no-vmas", action="store_true", help="skip the VMAS peer")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick else 3
    rows = []
    for n in (5, 20):
        for b in (1, 64, 1024, 4096):
            steps = max(20, min(2000, int((2e5 if args.quick else 6e5) / (b * n))))
            rate, ms, ended = bench_nfair(args.scenario, b, n, steps, repeats)
            rows.append((f"nfair {args.scenario}", n, b, rate, ms, f"{ended:.4f}"))
    if not args.no_vmas:
        for b in (64, 1024):
            steps = 50 if args.quick else 150
            res = bench_vmas(b, 5, steps, repeats)
            if res is None:
                print("(vmas not installed: peer row skipped)")
                break
            rows.append(("VMAS navigation (torch CPU)", 5, b, res[0], res[1], ""))
    print(f"\nBatched throughput, random actions, {os.cpu_count()} cores")
    print(f"{'simulator':<30}{'N':>5}{'B':>7}{'agent-steps/s':>16}{'ms / step':>12}{'ends / copy-step':>18}")
    print("-" * 88)
    for name, n, b, rate, ms, ended in rows:
        print(f"{name:<30}{n:>5}{b:>7}{rate:>16,.0f}{ms:>12.3f}{ended:>18}")


if __name__ == "__main__":
    main()
