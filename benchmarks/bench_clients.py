"""Throughput of nfair through RL clients: random-policy rollouts and RLlib PPO iterations.

Rows (only the clients importable in the running venv are measured; RLlib and AgileRL need
their own venvs, see the README, "Use with RL libraries"):

* ``nfair dict``: ``env.step({agent: random action})`` on the PettingZoo env itself.
* ``SB3 NfairVecEnv``: ``training.vec_env.NfairVecEnv`` (one VecEnv slot per aircraft,
  respawn on, 1 copy), random actions.
* ``TorchRL``: ``PettingZooWrapper`` (the recipe of :mod:`nfair_env.wrappers.torchrl`),
  ``env.rollout`` with random actions; agent steps counted from the ``mask``.
* ``TorchRL native``: :func:`nfair_env.wrappers.torchrl.NfairTorchRLEnv`, an ``EnvBase``
  over the array step ``step_slots`` (same keys), the same rollout.
* ``TorchRL batched``: :class:`nfair_env.wrappers.torchrl.NfairTorchRLVectorEnv`, 64 copies
  as one ``batch_size=(64,)`` ``EnvBase`` over the batched simulator (same keys, copy axis first).
* ``RLlib``: ``MultiAgentEnvRunner.sample(random_actions=True)`` in the driver (0 env
  runners) over :class:`nfair_env.wrappers.rllib.NfairMultiAgentEnv`.
* ``AgileRL``: ``AsyncPettingZooVecEnv`` (1 subprocess copy, ``FixedAgents``),
  random actions; frozen aircraft count as agent steps (AgileRL steps them).

Traffic: scenario ``random`` with N = 5 and 20 aircraft, episodes of at most 500 steps
(clients reset as they do). Agent-steps/s = live agent steps / wall time of the rollout,
after a warm-up. ``--ppo`` also times RLlib PPO training iterations (shared policy,
2000 env steps per iteration on paper5, episodes of 200 steps) with 0, 1 and 2 env runners
(``ray.init(num_cpus=2)``): the median of iterations 2..K.

Usage::

    python benchmarks/bench_clients.py                 # clients in this venv, N = 5, 20
    python benchmarks/bench_clients.py --ppo --iterations 4
    python benchmarks/bench_clients.py --quick
    python benchmarks/bench_clients.py --no-rollouts --sb3-learn 20480
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import nfair_env

MAX_CYCLES = 500


def _env_kwargs(n: int) -> dict:
    return {"scenario": "random", "n_aircraft": n, "max_cycles": MAX_CYCLES}


def bench_nfair(n: int, steps: int) -> tuple[int, float]:
    env = nfair_env.parallel_env(**_env_kwargs(n))
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    agent_steps = 0
    t0 = time.perf_counter()
    for _ in range(steps):  # bounded
        if not env.agents:
            env.reset()
        agent_steps += len(env.agents)
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    return agent_steps, time.perf_counter() - t0


def bench_sb3(n: int, steps: int) -> tuple[int, float]:
    from training.vec_env import NfairVecEnv

    kw = _env_kwargs(n)
    venv = NfairVecEnv(kw.pop("scenario"), n_envs=1, env_kwargs=kw, respawn=True, seed=0)
    rng = np.random.default_rng(0)
    venv.reset()
    t0 = time.perf_counter()
    for _ in range(steps):  # bounded
        venv.step(rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32))
    return steps * venv.num_envs, time.perf_counter() - t0


def bench_torchrl(n: int, steps: int) -> tuple[int, float]:
    from nfair_env.wrappers.torchrl import GROUP, make_torchrl_env

    env = make_torchrl_env(seed=0, **_env_kwargs(n))
    env.rollout(20, break_when_any_done=False)  # warm-up
    t0 = time.perf_counter()
    td = env.rollout(steps, break_when_any_done=False)
    dt = time.perf_counter() - t0
    return int(td.get((GROUP, "mask")).sum()), dt


def bench_torchrl_native(n: int, steps: int) -> tuple[int, float]:
    from nfair_env.wrappers.torchrl import GROUP, NfairTorchRLEnv

    env = NfairTorchRLEnv(seed=0, **_env_kwargs(n))
    env.rollout(20, break_when_any_done=False)  # warm-up
    t0 = time.perf_counter()
    td = env.rollout(steps, break_when_any_done=False)
    dt = time.perf_counter() - t0
    return int(td.get((GROUP, "mask")).sum()), dt


def bench_torchrl_batched(n: int, steps: int, copies: int = 64) -> tuple[int, float]:
    """:class:`NfairTorchRLVectorEnv`: ``copies`` copies in one batched simulator step."""
    from nfair_env.wrappers.torchrl import GROUP, NfairTorchRLVectorEnv

    kw = _env_kwargs(n)
    env = NfairTorchRLVectorEnv(kw.pop("scenario"), num_envs=copies, seed=0, **kw)
    env.rollout(5, break_when_any_done=False)  # warm-up
    k = max(10, steps // copies)
    t0 = time.perf_counter()
    td = env.rollout(k, break_when_any_done=False)
    dt = time.perf_counter() - t0
    return int(td.get((GROUP, "mask")).sum()), dt


def bench_rllib(n: int, steps: int) -> tuple[int, float]:
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from nfair_env.wrappers.rllib import shared_policy_ppo_config

    runner = MultiAgentEnvRunner(config=shared_policy_ppo_config(_env_kwargs(n), num_env_runners=0))
    runner.sample(num_timesteps=20, random_actions=True)  # warm-up
    t0 = time.perf_counter()
    episodes = runner.sample(num_timesteps=steps, random_actions=True, force_reset=True)
    dt = time.perf_counter() - t0
    runner.stop()
    return int(sum(e.agent_steps() for e in episodes)), dt


def _fixed_agents_env(**kwargs):
    from nfair_env.wrappers import FixedAgents

    return FixedAgents(nfair_env.parallel_env(**kwargs))


def bench_agilerl(n: int, steps: int) -> tuple[int, float]:
    import functools

    from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

    fn = functools.partial(_fixed_agents_env, **_env_kwargs(n))
    env = AsyncPettingZooVecEnv([fn])
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    agents = list(env.possible_agents)
    try:
        for _ in range(20):  # warm-up
            env.step({a: rng.uniform(-1, 1, (1, 3)).astype(np.float32) for a in agents})
        t0 = time.perf_counter()
        for _ in range(steps):  # bounded
            env.step({a: rng.uniform(-1, 1, (1, 3)).astype(np.float32) for a in agents})
        dt = time.perf_counter() - t0
    finally:
        env.close()
    return steps * len(agents), dt


CLIENTS = {
    "nfair dict": ("numpy", bench_nfair),
    "SB3 NfairVecEnv": ("stable_baselines3", bench_sb3),
    "TorchRL": ("torchrl", bench_torchrl),
    "TorchRL native (step_slots)": ("torchrl", bench_torchrl_native),
    "TorchRL batched (64 copies)": ("torchrl", bench_torchrl_batched),
    "RLlib (sampling, 0 runners)": ("ray.rllib", bench_rllib),
    "AgileRL (async vec, 1 copy)": ("agilerl", bench_agilerl),
}


def _available(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def bench_ppo(runners: list[int], iterations: int) -> list[tuple[int, float, int]]:
    import ray

    from nfair_env.wrappers.rllib import shared_policy_ppo_config

    rows = []
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        for r in runners:  # 0, 1, 2 env runners
            algo = shared_policy_ppo_config({"scenario": "paper5", "max_cycles": 200}, num_env_runners=r,
                                            train_batch_size=2000, minibatch_size=500, num_epochs=5).build_algo()
            times, agent_steps = [], 0
            for _ in range(iterations):  # bounded
                t0 = time.perf_counter()
                res = algo.train()
                times.append(time.perf_counter() - t0)
                v = res["env_runners"].get("num_agent_steps_sampled", 0)
                agent_steps = int(sum(v.values())) if isinstance(v, dict) else int(v)
            algo.stop()
            rows.append((r, statistics.median(times[1:]) if len(times) > 1 else times[0], agent_steps))
    finally:
        ray.shutdown()
    return rows


def bench_sb3_learn(total: int) -> tuple[int, float]:
    """SB3 PPO learning on NfairVecEnv (paper5, 4 copies = 20 aircraft slots, n_steps 256)."""
    import torch
    from stable_baselines3 import PPO

    from training.vec_env import NfairVecEnv

    torch.set_num_threads(1)
    venv = NfairVecEnv("paper5", n_envs=4, env_kwargs={"max_cycles": 500}, respawn=True, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=256, seed=0)
    t0 = time.perf_counter()
    model.learn(total)
    return int(model.num_timesteps), time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="nfair throughput through RL clients")
    p.add_argument("--quick", action="store_true", help="fewer steps")
    p.add_argument("--ppo", action="store_true", help="also time RLlib PPO iterations with 0, 1, 2 env runners")
    p.add_argument("--iterations", type=int, default=4, help="PPO iterations per runner count (>= 2)")
    p.add_argument("--no-rollouts", action="store_true", help="skip the rollout table")
    p.add_argument("--sb3-learn", type=int, default=0, help="also time SB3 PPO learning for this many agent steps")
    args = p.parse_args(argv)
    steps = 300 if args.quick else 1500
    if not args.no_rollouts:
        print(f"random-policy rollouts, scenario 'random', {steps} env steps per row (agent-steps/s)")
        print(f"{'client':32s} {'N':>4s} {'agent steps':>12s} {'seconds':>8s} {'agent-steps/s':>14s}")
        for name, (module, fn) in CLIENTS.items():
            if not _available(module):
                print(f"{name:32s}  (not installed in this venv)")
                continue
            for n in (5, 20):
                k, dt = fn(n, steps)
                print(f"{name:32s} {n:4d} {k:12d} {dt:8.2f} {k / dt:14.0f}", flush=True)
    if args.sb3_learn:
        k, dt = bench_sb3_learn(args.sb3_learn)
        print(f"\nSB3 PPO learn on NfairVecEnv (paper5 x 4 copies): {k} agent steps in {dt:.2f} s = {k / dt:.0f}/s")
    if args.ppo:
        print("\nRLlib PPO, shared policy, paper5, 2000 env steps (10000 agent steps) per iteration")
        print(f"{'env runners':>11s} {'s/iteration':>12s} {'agent steps':>12s} {'agent-steps/s':>14s}")
        for r, t, k in bench_ppo([0, 1, 2], max(2, args.iterations)):
            print(f"{r:11d} {t:12.2f} {k:12d} {k / t:14.0f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
