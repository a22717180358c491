"""AgileRL IPPO on nfair with a fixed agent count (``nfair_env.wrappers.FixedAgents``).

    pip install torch==2.13.0 && pip install -e ".[agilerl]"   # agilerl + peft (import agilerl needs peft)
    python examples/agilerl_ippo.py --scenario paper5 --iterations 3 --num-envs 2

AgileRL's vectorised PettingZoo env sends actions for every possible agent and cannot follow
aircraft leaving the agent list, so the env keeps finished aircraft listed, frozen, with reward
0 and a sticky done flag (``infos[agent]["active"]`` is False); AgileRL resets a copy when every
aircraft is done. AgileRL groups ``aircraft_0 ... aircraft_{N-1}`` by name prefix, so all
aircraft share one actor and one critic.

Prints one line per iteration (``--learn-step`` env steps per copy, then an IPPO update): the
mean per-aircraft return of the episodes that ended in it ("n/a" when none did); then whether
every network weight is finite. Exits 0 (1 if a weight is NaN/inf).
"""

from __future__ import annotations

import argparse
import sys
import time


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper5", help="registered scenario name or a scenario JSON file")
    p.add_argument("--iterations", type=int, default=3, help="rollout + learn iterations (>= 1)")
    p.add_argument("--num-envs", type=int, default=2, help="env copies (one subprocess each)")
    p.add_argument("--learn-step", type=int, default=512, help="env steps (all copies together) per update")
    p.add_argument("--max-cycles", type=int, default=200, help="env steps per episode before truncation")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.iterations < 1 or args.num_envs < 1:
        p.error("--iterations and --num-envs must be >= 1")
    return args


def make_env(scenario: str, max_cycles: int):
    import nfair_env

    from nfair_env.wrappers import FixedAgents

    return FixedAgents(nfair_env.parallel_env(scenario=scenario, max_cycles=max_cycles))


def main(argv=None) -> int:
    args = parse_args(argv)
    import functools

    import numpy as np
    import torch
    from agilerl.algorithms.ippo import IPPO
    from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

    torch.manual_seed(args.seed)
    fn = functools.partial(make_env, args.scenario, args.max_cycles)
    env = AsyncPettingZooVecEnv([fn for _ in range(args.num_envs)])
    agent_ids = list(env.possible_agents)
    agent = IPPO(
        observation_spaces=[env.single_observation_space(a) for a in agent_ids],
        action_spaces=[env.single_action_space(a) for a in agent_ids],
        agent_ids=agent_ids, net_config={"encoder_config": {"hidden_size": [64, 64]}},
        learn_step=args.learn_step, batch_size=256, lr=3e-4, update_epochs=4,
    )
    num_envs = args.num_envs
    n_agents = len(agent_ids)
    obs, info = env.reset(seed=args.seed)
    scores = np.zeros(num_envs)
    done = {a: np.zeros(num_envs) for a in agent_ids}
    for it in range(1, args.iterations + 1):  # bounded by --iterations
        t0 = time.perf_counter()
        buf = {k: {a: [] for a in agent_ids} for k in ("states", "actions", "log_probs", "rewards", "dones", "values")}
        finished = []
        for _ in range(-(args.learn_step // -num_envs)):  # learn_step env steps in all
            action, log_prob, _, value = agent.get_action(obs=obs, infos=info)
            clipped = {a: np.clip(action[a], -1.0, 1.0) for a in action}
            next_obs, reward, term, trunc, info = env.step(clipped)
            scores += np.nan_to_num(np.column_stack([np.asarray(reward[a]).ravel() for a in agent_ids])).sum(-1)
            for a in agent_ids:
                buf["states"][a].append(obs[a])
                buf["rewards"][a].append(reward[a])
                buf["actions"][a].append(action[a])
                buf["log_probs"][a].append(log_prob[a])
                buf["values"][a].append(value[a])
                buf["dones"][a].append(done[a])
            done = {a: np.logical_or(term[a], trunc[a]).astype(float) for a in agent_ids}
            obs = next_obs
            ended = np.all(np.stack([done[a] for a in agent_ids]), axis=0)  # (num_envs,) every aircraft done
            for i in np.flatnonzero(ended):  # the copies that reset this step
                finished.append(scores[i] / n_agents)
                scores[i] = 0.0
                for a in agent_ids:
                    done[a][i] = 0.0
        agent.learn((buf["states"], buf["actions"], buf["log_probs"], buf["rewards"], buf["dones"], buf["values"],
                     obs, done))
        ret = f"{np.mean(finished):.3f}" if finished else "n/a"
        print(f"iteration {it}: episodes={len(finished)} episode_return_mean={ret} "
              f"agent_steps={args.learn_step * n_agents} time_s={time.perf_counter() - t0:.2f}", flush=True)
    env.close()
    finite = all(bool(torch.isfinite(p).all()) for net in (agent.actors, agent.critics) for p in net.parameters())
    print(f"parameters_finite={finite}", flush=True)
    return 0 if finite else 1


if __name__ == "__main__":
    sys.exit(main())
