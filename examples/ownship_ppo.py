"""SB3 PPO on the single-agent ownship env ``nfair/Ownship-v0`` (one learning ownship among resolver-flown traffic).

    python examples/ownship_ppo.py                          # a short run: 8192 steps, MVP traffic
    python examples/ownship_ppo.py --traffic direct --timesteps 50000 --intruders 4

The env comes from ``gymnasium.make`` (via SB3's ``make_vec_env``, ``--n-envs`` copies in a
``DummyVecEnv``); torch runs on one thread (``torch.set_num_threads(1)``: on a small shared
CPU, torch's default thread count made PPO updates many times slower). After training it
flies ``--eval-episodes`` seeded episodes with the trained policy (deterministic) and with
the "fly straight" action 0, and prints for each: the mean return, the share of episodes
whose ownship lost separation, and the outcomes. Exits 0.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--traffic", default="mvp", help="traffic policy: mvp, nf-aircraft, direct, ...")
    p.add_argument("--intruders", type=int, default=2, help="intruders per episode (ownship_encounters)")
    p.add_argument("--timesteps", type=int, default=8192, help="PPO environment steps (>= 1)")
    p.add_argument("--n-envs", type=int, default=4, help="env copies in SB3's DummyVecEnv")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--max-steps", type=int, default=800, help="env steps per episode before truncation")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.timesteps < 1 or args.n_envs < 1 or args.eval_episodes < 1:
        p.error("--timesteps, --n-envs and --eval-episodes must be >= 1")
    return args


def evaluate(env, act, episodes: int, seed: int) -> dict[str, float]:
    """Fly ``episodes`` seeded episodes with ``act(obs) -> action``: mean return, LoS share, outcomes."""
    from nfair_env.sim import OUTCOME_NAMES

    returns, los, outcomes = [], 0, []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, had_los = 0.0, False
        for _ in range(100_000):  # bounded: every episode is truncated by max_steps
            obs, r, term, trunc, info = env.step(act(obs))
            total += r
            had_los |= info["los"]
            if term or trunc:
                break
        returns.append(total)
        los += had_los
        outcomes.append(OUTCOME_NAMES.get(info["outcome"], "flying"))
    counts = {o: outcomes.count(o) for o in sorted(set(outcomes))}
    return {"return": float(np.mean(returns)), "los_share": los / episodes, "outcomes": counts}


def main(argv=None) -> int:
    args = parse_args(argv)
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    import nfair_env  # noqa: F401  (registers nfair/Ownship-v0)

    torch.set_num_threads(1)
    kw = dict(traffic_policy=args.traffic, n_intruders=args.intruders, max_steps=args.max_steps)
    venv = make_vec_env("nfair/Ownship-v0", n_envs=args.n_envs, seed=args.seed, env_kwargs=kw)
    model = PPO("MlpPolicy", venv, n_steps=max(64, 1024 // args.n_envs), batch_size=256, seed=args.seed,
                device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    wall = time.perf_counter() - t0
    print(f"trained {model.num_timesteps} steps in {wall:.1f} s ({model.num_timesteps / wall:.0f} steps/s, "
          f"1 torch thread), traffic {args.traffic!r}, {args.intruders} intruders")
    env = gym.make("nfair/Ownship-v0", **kw)
    trained = evaluate(env, lambda o: model.predict(o, deterministic=True)[0], args.eval_episodes, 10_000)
    straight = evaluate(env, lambda o: np.zeros(3, np.float32), args.eval_episodes, 10_000)
    for name, res in (("PPO", trained), ("fly straight", straight)):
        print(f"{name:<13} mean return {res['return']:9.2f}   episodes with LoS {res['los_share']:.0%}   "
              f"outcomes {res['outcomes']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
