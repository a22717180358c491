"""Shared-policy PPO on nfair with TorchRL: IPPO (local critic) or MAPPO (critic sees the global state).

    python examples/torchrl_ppo.py --scenario paper5 --iterations 5
    python examples/torchrl_ppo.py --scenario my_scenario.json --iterations 20 --critic mappo

One policy network is applied to every aircraft's observation (parameter sharing over the
``aircraft`` group). Finished aircraft are masked out of the loss with ``("aircraft", "mask")``.
Prints one line per iteration: the mean per-aircraft return of the episodes that ended in it
("n/a" when none did) and the mean reward per live agent-step. Exits 0.

Torch runs on one thread (``torch.set_num_threads(1)``; ``--threads 0`` keeps torch's default):
the networks are small, and torch's default thread pool only adds contention. Measured on a
shared 2-core CPU at load ~11 (docs/benchmarl.md, "Torch threads"): one ``--env native``
iteration at the defaults took 17-20 s with one thread and 90-115 s with torch's default (2).
"""

from __future__ import annotations

import argparse
import sys
import time


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper5", help="registered scenario name or a scenario JSON file")
    p.add_argument("--iterations", type=int, default=5, help="collect + train iterations (>= 1)")
    p.add_argument("--critic", choices=["ippo", "mappo"], default="mappo")
    p.add_argument("--env", choices=["wrapper", "native"], default="wrapper",
                   help="PettingZooWrapper recipe, or the native EnvBase over step_slots (same keys)")
    p.add_argument("--frames", type=int, default=1000, help="env steps collected per iteration")
    p.add_argument("--max-cycles", type=int, default=300, help="env steps per episode before truncation")
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--minibatch", type=int, default=1000, help="agent steps per SGD minibatch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (0: torch's default)")
    args = p.parse_args(argv)
    if args.iterations < 1:
        p.error("--iterations must be >= 1")
    if args.threads < 0:
        p.error("--threads must be >= 0 (0: torch's default)")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    import torch
    from tensordict import TensorDict
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.collectors import Collector
    from torchrl.modules import ProbabilisticActor, TanhNormal
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    from nfair_env.wrappers.torchrl import GROUP, NfairTorchRLEnv, make_torchrl_env

    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    env = (NfairTorchRLEnv if args.env == "native" else make_torchrl_env)(args.scenario, return_state=args.critic == "mappo", seed=args.seed,
                           max_cycles=args.max_cycles)
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    n_agents = env.observation_spec[GROUP, "observation"].shape[-2]
    act_dim = env.full_action_spec[GROUP, "action"].shape[-1]
    state_dim = env.observation_spec["state"].shape[-1] if args.critic == "mappo" else 0

    def mlp(n_in: int, n_out: int) -> nn.Module:
        return nn.Sequential(nn.Linear(n_in, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, n_out))

    # A plain MLP on the last axis: the same weights for every aircraft (shared policy).
    actor_net = nn.Sequential(mlp(obs_dim, 2 * act_dim), NormalParamExtractor())
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]),
        in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
        spec=env.full_action_spec[GROUP, "action"], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )
    critic_in = [(GROUP, "observation")] + ([(GROUP, "global_state")] if state_dim else [])

    class Critic(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = mlp(obs_dim + state_dim, 1)

        def forward(self, obs, state=None):
            return self.net(obs if state is None else torch.cat([obs, state], dim=-1))

    critic = TensorDictModule(Critic(), in_keys=critic_in, out_keys=[(GROUP, "state_value")])

    collector = Collector(env, policy, frames_per_batch=args.frames, total_frames=args.frames * args.iterations)
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, clip_epsilon=0.2, entropy_coeff=1e-3,
                       normalize_advantage=True)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), value=(GROUP, "state_value"),
                  done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                  sample_log_prob=(GROUP, "action_log_prob"), advantage=(GROUP, "advantage"),
                  value_target=(GROUP, "value_target"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    def add_global_state(td) -> None:
        """Broadcast the root state (T, S) to every aircraft (T, N, S) for the critic."""
        for prefix in ((), ("next",)):
            s = td.get(prefix + ("state",))
            td.set(prefix + (GROUP, "global_state"), s.unsqueeze(-2).expand(*s.shape[:-1], n_agents, s.shape[-1]))

    ep_return = torch.zeros(n_agents)
    t_end = time.perf_counter()
    for it, data in enumerate(collector, start=1):  # bounded by total_frames
        t0 = time.perf_counter()
        collect_s = t0 - t_end
        # Per-aircraft episode returns (episodes end when the root done is set).
        rew = data.get(("next", GROUP, "reward")).squeeze(-1)
        done_root = data.get(("next", "done")).squeeze(-1)
        finished = []
        for t in range(rew.shape[0]):  # over the collected steps (bounded by --frames)
            ep_return += rew[t]
            if done_root[t]:
                finished.append(ep_return.mean().item())
                ep_return = torch.zeros(n_agents)
        if state_dim:
            add_global_state(data)
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        mask = data.get((GROUP, "mask"))
        keep = ["observation", "action", "action_log_prob", "advantage", "value_target"]
        flat = data.get(GROUP)[mask].select(*keep, *(["global_state"] if state_dim else []))  # live agent-steps
        batch = TensorDict({GROUP: flat}, batch_size=flat.batch_size)
        n = batch.shape[0]
        for _ in range(args.epochs):  # bounded
            perm = torch.randperm(n)
            for start in range(0, n, args.minibatch):  # bounded by n
                mb = batch[perm[start:start + args.minibatch]]
                out = loss(mb)
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        live_rew = rew[mask].mean().item() if mask.any() else float("nan")
        ret = f"{sum(finished) / len(finished):.3f}" if finished else "n/a"
        print(f"iteration {it}: episodes={len(finished)} episode_return_mean={ret} "
              f"reward_per_agent_step={live_rew:.4f} agent_steps={n} collect_s={collect_s:.2f} "
              f"train_s={time.perf_counter() - t0:.2f}", flush=True)
        t_end = time.perf_counter()
    collector.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
