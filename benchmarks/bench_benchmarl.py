"""BenchMARL seconds per iteration on an nfair task: the batched env (NfairTorchRLVectorEnv, what
nfair_env.benchmarl uses) vs B single native envs in TorchRL's SerialEnv (what BenchMARL does with an
unbatched env). Needs the BenchMARL venv (docs/benchmarl.md).

    python benchmarks/bench_benchmarl.py --scenario random_atc --iterations 3 --envs 10 --frames 2000

Prints one table row per (env, algorithm): mean seconds per iteration over the iterations after the
first (BenchMARL's ``timers/iteration_time``), and its collection and training parts.
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import tempfile

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from nfair_env.benchmarl import NfairTask, NfairTaskClass
from nfair_env.wrappers.torchrl import NfairTorchRLEnv


class SerialTask(NfairTaskClass):
    """The same task over one unbatched native env; BenchMARL wraps it in a SerialEnv."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        kw = self.task_config.env_kwargs()
        return lambda: NfairTorchRLEnv(self.task_config.scenario, seed=seed, device=device, **kw)

    def max_steps(self, env):
        return self.task_config.max_cycles


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="random_atc")
    p.add_argument("--iterations", type=int, default=3, help=">= 2 (the first is not counted)")
    p.add_argument("--envs", type=int, default=10, help="env copies per collector")
    p.add_argument("--frames", type=int, default=2000, help="env steps per iteration (all copies)")
    p.add_argument("--max-cycles", type=int, default=200)
    p.add_argument("--minibatch-iters", type=int, default=10)
    p.add_argument("--algorithms", default="mappo,ippo")
    p.add_argument("--kinds", default="batched,SerialEnv", help="envs to time: batched, SerialEnv")
    args = p.parse_args(argv)
    if args.iterations < 2:
        p.error("--iterations must be >= 2")
    torch.set_num_threads(1)

    algos = {"mappo": MappoConfig, "ippo": IppoConfig}
    print(f"{args.scenario}, {args.envs} copies, {args.frames} frames/iteration, "
          f"{args.minibatch_iters} minibatch iterations, torch threads 1")
    print("| env | algorithm | s/iteration | collection s | training s |")
    print("|---|---|---|---|---|")
    for env_kind in args.kinds.split(","):
        for name in args.algorithms.split(","):
            config = {"scenario": args.scenario, "max_cycles": args.max_cycles}
            base = NfairTask[args.scenario.upper()]
            task = (base.get_task(config=config) if env_kind == "batched"
                    else SerialTask(name=base.name, config=config))
            cfg = ExperimentConfig.get_from_yaml()
            cfg.max_n_iters, cfg.max_n_frames = args.iterations, None
            cfg.on_policy_collected_frames_per_batch = args.frames
            cfg.on_policy_n_envs_per_worker = args.envs
            cfg.on_policy_n_minibatch_iters = args.minibatch_iters
            cfg.evaluation, cfg.render, cfg.loggers = False, False, ["csv"]
            cfg.create_json, cfg.checkpoint_at_end = False, False
            with tempfile.TemporaryDirectory() as tmp:
                cfg.save_folder = tmp
                Experiment(task=task, algorithm_config=algos[name].get_from_yaml(),
                           model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
                           seed=0, config=cfg).run()
                cols = {}
                for key in ("timers_iteration_time", "timers_collection_time", "timers_training_time"):
                    path = next(pathlib.Path(tmp).rglob(f"{key}.csv"))
                    vals = [float(r[1]) for r in csv.reader(path.open())][1:]  # drop the first iteration
                    cols[key] = sum(vals) / len(vals)
            print(f"| {env_kind} | {name} | {cols['timers_iteration_time']:.2f} | "
                  f"{cols['timers_collection_time']:.2f} | {cols['timers_training_time']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
