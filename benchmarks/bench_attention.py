"""PPO from scratch on flow traffic: the attention extractor against SB3's flat MLP (learner steps/s).

Each row is one short ``train(TrainConfig(...))`` run (learning included, eval and checkpoints
off, ``torch.set_num_threads(1)``) on the same flow traffic and seed; the rate counts learner
timesteps (VecEnv rows x steps, empty slots included) over the wall time of ``train``, and over
the process's CPU time (steadier on a shared machine: one thread, so CPU time is the time the run
was on a core). The
per-flight return columns are SB3's ``ep_info_buffer`` means (the last 100 flights) after the
first rollout and at the end: a smoke check that the run learns without error, not a score.

Rows: ``mlp K=4`` (the env's default observation), ``mlp K=16`` and ``attention K=16`` (the same
observation: 16 neighbours within 25 NM).

    python benchmarks/bench_attention.py [--timesteps 32768] [--n-envs 2] [--rows mlp4,mlp16,att16]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

FLOW = {
    "density": 60.0,
    "radius": 60 * 1852.0,
    "duration": 1200.0,
    "warmup": 200.0,
    "flight_levels": [300],
    "speed_spread": 0.2,
    "slots": 64,
}
ROWS = {
    "mlp4": ("mlp K=4", {}, None),
    "mlp16": ("mlp K=16, 25 NM", {"n_neighbours": 16, "sensing_radius": 25 * 1852.0}, None),
    "att16": ("attention K=16, 25 NM", {"n_neighbours": 16, "sensing_radius": 25 * 1852.0}, "attention"),
}


def run(label: str, extra_env: dict, extractor: str | None, timesteps: int, n_envs: int, n_steps: int) -> dict:
    from stable_baselines3.common.callbacks import BaseCallback

    from training.config import TrainConfig
    from training.train import train

    first: list[float] = []

    class FirstRollout(BaseCallback):
        def _on_rollout_end(self) -> None:
            buf = self.model.ep_info_buffer
            if not first and buf:
                first.append(float(np.mean([e["r"] for e in buf])))

        def _on_step(self) -> bool:
            return True

    cfg = TrainConfig(
        scenario="flow",
        timesteps=timesteps,
        seed=0,
        n_envs=n_envs,
        env_kwargs={**FLOW, **extra_env},
        eval_every=0,
        checkpoint_every=0,
        features_extractor=extractor,
        algo_kwargs={"n_steps": n_steps},
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        res = train(cfg, out_dir=tmp, tensorboard=False, callbacks=[FirstRollout()])
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    buf = res.model.ep_info_buffer
    n_params = sum(p.numel() for p in res.model.policy.parameters())
    return {
        "row": label,
        "timesteps": res.num_timesteps,
        "wall_s": wall,
        "rate": res.num_timesteps / wall,
        "cpu_rate": res.num_timesteps / cpu,
        "params": n_params,
        "ret_first": first[0] if first else float("nan"),
        "ret_last": float(np.mean([e["r"] for e in buf])) if buf else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=32_768)
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--n-steps", type=int, default=128)
    p.add_argument("--rows", default="mlp4,mlp16,att16")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # its first call imports torch._dynamo (seconds)
    print(
        f"flow {FLOW}, n_envs {args.n_envs} ({args.n_envs * FLOW['slots']} rows), n_steps {args.n_steps}, "
        f"PPO defaults otherwise"
    )
    print(
        "| policy | timesteps | wall s | steps/s (wall) | steps/s (CPU time) | parameters | return, 1st rollout "
        "| return, end |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for key in args.rows.split(","):
        label, extra, extractor = ROWS[key]
        r = run(label, extra, extractor, args.timesteps, args.n_envs, args.n_steps)
        print(
            f"| {r['row']} | {r['timesteps']} | {r['wall_s']:.1f} | {r['rate']:.0f} | {r['cpu_rate']:.0f} | "
            f"{r['params']} | {r['ret_first']:.3f} | {r['ret_last']:.3f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
