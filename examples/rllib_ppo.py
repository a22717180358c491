"""Shared-policy PPO on nfair with RLlib (one machine or a Ray cluster).

    python examples/rllib_ppo.py --scenario paper5 --iterations 3 --env-runners 2
    python examples/rllib_ppo.py --scenario my_scenario.json --iterations 10 --env-runners 8 --address auto

Without ``--address`` a local Ray instance is started (``--num-cpus`` CPUs, no dashboard).
On a cluster (``ray start --head`` on one machine, ``ray start --address HEAD:6379`` on the
others) pass ``--address auto`` (on a cluster node) or ``--address HEAD:6379``; env runners
are then spread over the cluster's CPUs. Every node needs nfair installed (``pip install
-e ".[rllib]"`` from a clone, or the wheel: ``pip install "dist/nfair_env-0.1.0-py3-none-any.whl[rllib]"``) and, for a JSON scenario, the file at the same path.

Prints one line per training iteration: the agent steps sampled in it and RLlib's mean episode
return (the return summed over all aircraft, over the episodes that ended in it; "n/a" when
none did). Exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper5", help="registered scenario name or a scenario JSON file")
    p.add_argument("--iterations", type=int, default=3, help="training iterations (>= 1)")
    p.add_argument("--env-runners", type=int, default=0, help="remote sampling workers (0: sample in the driver)")
    p.add_argument("--address", default=None, help="Ray cluster address (e.g. auto or HEAD:6379); default: local")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: runners + 1)")
    p.add_argument("--max-cycles", type=int, default=200, help="env steps per episode before truncation")
    p.add_argument("--train-batch", type=int, default=2000, help="agent steps per iteration")
    p.add_argument("--minibatch", type=int, default=500)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.iterations < 1:
        p.error("--iterations must be >= 1")
    if args.env_runners < 0:
        p.error("--env-runners must be >= 0")
    return args


def _agent_steps(env_runners: dict) -> int:
    """Agent steps sampled this iteration (RLlib reports a total or a per-agent dict)."""
    v = env_runners.get("num_agent_steps_sampled", 0)
    return int(sum(v.values())) if isinstance(v, dict) else int(v)


def main(argv=None) -> int:
    args = parse_args(argv)
    import ray

    from nfair_env.wrappers.rllib import shared_policy_ppo_config

    scenario = os.path.abspath(args.scenario) if args.scenario.endswith(".json") else args.scenario
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.num_cpus or args.env_runners + 1, include_dashboard=False)
    config = shared_policy_ppo_config(
        {"scenario": scenario, "max_cycles": args.max_cycles}, num_env_runners=args.env_runners,
        train_batch_size=args.train_batch, minibatch_size=args.minibatch, num_epochs=args.epochs, seed=args.seed,
    )
    algo = config.build_algo()
    try:
        for it in range(1, args.iterations + 1):  # bounded by --iterations
            t0 = time.perf_counter()
            result = algo.train()
            dt = time.perf_counter() - t0
            er = result.get("env_runners", {})
            ret = er.get("episode_return_mean", float("nan"))
            ret_s = "n/a" if ret is None or not math.isfinite(ret) else f"{ret:.3f}"
            print(f"iteration {it}: agent_steps_sampled={_agent_steps(er)} episode_return_mean={ret_s} "
                  f"time_s={dt:.2f}", flush=True)
    finally:
        algo.stop()
        ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
