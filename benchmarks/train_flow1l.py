"""Train a schedule of MVP's parameters on one-level flows (issue 17: where MVP starts to fail).

What ``models/learned_flow1l/`` ran, one process per model (``torch.set_num_threads(1)``):

    python benchmarks/train_flow1l.py --seed 1 --density 100 --out runs/flow1l_d100_s1
    nfair select runs/flow1l_d100_s1 --suite flow1l80-val

Traffic: the ``flow`` family on ONE flight level (FL300) with a 20% desired-speed spread, on a
60 NM disc, 20 min episodes with a 200 s warm-up; the training density is ``--density``
(Groot et al. 2024: training denser than the test helps). Reset seeds come from
``NfairVecEnv``'s streams, which skip the held-out band [10,000, 2**20) that holds the
validation suite (20,000-20,003) and the density sweep's test seeds (30,000 onwards).
Policy (``--kind``): ``schedule`` (default), PPO over the 8 combined choices of
``SCHEDULES["mvp-params"]`` (look-ahead x0.5/1/1.5, dv share x0.5/1/1.5, horizontal or 3D
MVP), a decision every 10 s, the schedule reward; ``scratch``, PPO from scratch on the
controls (u, w, omega), a decision every 10 s, the env's default reward, the unstructured
reference. ``--attention``: the ownship-query attention extractor over the 16 nearest
neighbours (``training/attention.py``) instead of the MLP over the 4 nearest.

    python benchmarks/train_flow1l.py --kind scratch --attention --seed 1 --out runs/flow1l_scratch_att_s1
"""

from __future__ import annotations

import argparse
import time

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--density", type=float, default=100.0, help="training density (aircraft per 10,000 NM^2)")
    ap.add_argument("--timesteps", type=int, default=1_200_000)
    ap.add_argument("--n-envs", type=int, default=4)
    ap.add_argument("--kind", choices=("schedule", "scratch"), default="schedule")
    ap.add_argument("--attention", action="store_true", help="the attention extractor over 16 neighbours")
    ap.add_argument("--los-weight", type=float, default=None,
                    help="schedule reward: weight of the LoS term (per LoS second; default the schedule's -2)")
    ap.add_argument("--left-weight", type=float, default=None,
                    help="schedule reward: weight of leaving the workspace (default the schedule's -100)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)  # 2 shared cores: more threads only contend

    from training.config import TrainConfig
    from training.schedule import SCHEDULE_REWARD_WEIGHTS
    from training.train import train

    env: dict = {"substeps": 1, "density": args.density, "radius": 60 * 1852.0, "duration": 1200.0, "warmup": 200.0,
                 "flight_levels": [300], "speed_spread": 0.2}
    if args.kind == "schedule":
        env["reward_weights"] = dict(SCHEDULE_REWARD_WEIGHTS)
        if args.los_weight is not None:
            env["reward_weights"]["los"] = args.los_weight
        if args.left_weight is not None:
            env["reward_weights"]["left_workspace"] = args.left_weight
    if args.attention:
        env["n_neighbours"] = 16
    cfg = TrainConfig(schedule="mvp-params" if args.kind == "schedule" else None, scenario="flow",
                      timesteps=args.timesteps, seed=args.seed,
                      features_extractor="attention" if args.attention else None,
                      n_envs=args.n_envs, env_kwargs=env, decision_every=10, reference="mvp",
                      eval_every=0, eval_episodes=0, checkpoint_every=max(args.timesteps // 5, 1),
                      algo_kwargs={"n_steps": 32, "batch_size": 4096, "n_epochs": 5, "ent_coef": 0.01})
    t0 = time.perf_counter()
    train(cfg, out_dir=args.out, tensorboard=False)
    print(f"wall {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
