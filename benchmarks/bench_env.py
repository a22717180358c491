"""Env throughput through the PettingZoo parallel API with random actions.

Prints agent-steps/s for N = 5, 20, 100 aircraft ("random" scenario in the normalised frame,
or "circle" when the random draw is too dense) and for the vectorised ``step_slots`` path.

    python benchmarks/bench_env.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import nfair_env


def run(scenario: str, n: int, steps: int, vector: bool, seed: int = 0) -> tuple[float, int]:
    env = nfair_env.parallel_env(scenario=scenario, n_aircraft=n, max_steps=10**9)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    space = env.action_space(env.possible_agents[0])
    agent_steps = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        if vector:
            env.step_slots(rng.uniform(-1, 1, (n, 3)))
            agent_steps += len(env.agents)
        else:
            actions = {a: space.sample() for a in env.agents}
            env.step(actions)
            agent_steps += len(actions)
    dt = time.perf_counter() - t0
    return agent_steps / dt, agent_steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="fewer steps")
    args = p.parse_args()
    steps = 500 if args.quick else 3000
    print(f"{'scenario':<10} {'N':>5} {'API':<12} {'agent-steps/s':>14} {'env-steps/s':>12}")
    for n in (5, 20, 100):
        for vector in (False, True):
            rate, _ = run("circle", n, steps, vector)
            print(f"{'circle':<10} {n:>5} {'step_slots' if vector else 'parallel':<12} {rate:>14,.0f} {rate / n:>12,.0f}")


if __name__ == "__main__":
    main()
