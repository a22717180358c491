"""Env throughput with random actions: agent-steps/s for N = 5, 20, 100 aircraft.

Three ways of stepping, all on ``circle_atc`` (N aircraft on a 40 NM circle), substeps 1:

* ``parallel+sample``: the PettingZoo parallel API with ``action_space(a).sample()`` per agent
  (what the README's loop does; Gymnasium's Box.sample costs ~20 us per call),
* ``parallel``: the PettingZoo parallel API with random actions drawn by numpy up front,
* ``step_slots``: the env's vectorised array step (what the SB3 adapter uses).

A peer is timed in the same run when ``mpe2`` is installed: MPE2's ``simple_spread_v4``
(PettingZoo parallel API, continuous actions drawn by numpy up front, N agents).

    python benchmarks/bench_env.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import nfair_env


def run(n: int, steps: int, mode: str, seed: int = 0) -> float:
    """Agent-steps per second over ``steps`` env steps (resetting when an episode ends)."""
    env = nfair_env.parallel_env(scenario="circle_atc", n_aircraft=n)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    space = env.action_space(env.possible_agents[0])
    pre = rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    agent_steps = 0
    t0 = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset()
        if mode == "step_slots":
            agent_steps += len(env.agents)
            env.step_slots(pre[k])
        elif mode == "parallel":
            acts = {a: pre[k, int(a[9:])] for a in env.agents}
            env.step(acts)
            agent_steps += len(acts)
        else:
            acts = {a: space.sample() for a in env.agents}
            env.step(acts)
            agent_steps += len(acts)
    return agent_steps / (time.perf_counter() - t0)


def run_mpe2(n: int, steps: int, seed: int = 0) -> float | None:
    """MPE2 simple_spread_v4 agent-steps/s with numpy-drawn continuous actions (None if absent)."""
    try:
        from mpe2 import simple_spread_v4
    except ImportError:
        return None
    env = simple_spread_v4.parallel_env(N=n, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=seed)
    dim = env.action_space(env.possible_agents[0]).shape[0]
    pre = np.random.default_rng(seed).uniform(0, 1, (steps, n, dim)).astype(np.float32)
    agent_steps = 0
    t0 = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset()
        acts = {a: pre[k, i] for i, a in enumerate(env.agents)}
        env.step(acts)
        agent_steps += len(acts)
    return agent_steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="fewer steps")
    args = p.parse_args()
    steps = 600 if args.quick else 4000
    modes = ("parallel+sample", "parallel", "step_slots")
    print(f"{'N':>5} " + " ".join(f"{m:>16}" for m in modes) + "   (agent-steps/s, circle_atc, best of 3)")
    parallel_5 = None
    for n in (5, 20, 100):
        rates = [max(run(n, steps if n < 100 else steps // 4, m, seed=s) for s in range(3)) for m in modes]
        parallel_5 = rates[1] if n == 5 else parallel_5
        print(f"{n:>5} " + " ".join(f"{r:>16,.0f}" for r in rates))
    mpe = [run_mpe2(5, steps, seed=s) for s in range(3)]
    if mpe[0] is None:
        print("(mpe2 not installed: no peer row)")
    else:
        best = max(mpe)
        print(f"MPE2 simple_spread_v4, N = 5, parallel API, numpy actions: {best:,.0f} agent-steps/s "
              f"(nfair parallel at N = 5 is {parallel_5 / best:.1f}x that)")


if __name__ == "__main__":
    main()
