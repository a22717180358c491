"""Training throughput with the SB3 adapter (agent-steps/s, learning included), and raw stepping.

Rows (N aircraft per copy, E env copies, one VecEnv slot per aircraft):

* ``env step_slots loop``: the E env copies stepped directly (random actions, respawn) --
  the floor the adapter cannot beat;
* ``NfairVecEnv.step``: the adapter, random actions (no learning);
* ``NfairVecEnv.step + NF residual hook``: plus the NF controller's action every step;
* ``NfairVecEnv.step + NF schedule``: a learned schedule of the NF's sensing radius
  (:mod:`training.schedule`), one decision (the rate counts decisions x aircraft) per 10
  simulator steps, the NF flying each of them;
* ``PPO learn``: SB3 PPO (64x64, n_steps 128, 5 epochs, batch 512) on the adapter, learning included;
* ``PPO residual-NF learn``: the same as a residual on the NF controller;
* ``SAC learn`` (not with ``--quick``): SB3 SAC (64x64, 4 gradient steps per env step);
* ``PPO learn on a zero-cost VecEnv``: the same PPO on a VecEnv of the same shapes whose step
  costs nothing (zeros, no episode ends): the ceiling SB3 itself allows. The PPO rows are
  also given as a fraction of it. Every learn row is the best of ``repeats`` runs (the rates
  move by +-15% between runs on a shared 2-core machine).

Outside reference (not measured here, SuperSuit is not installed): the issue quotes ~6.8k
agent-steps/s for the SuperSuit ``pettingzoo_env_to_vec_env_v1`` route on this machine class.

    python benchmarks/bench_training.py [--quick] [--n-aircraft 5] [--n-envs 8] [--substeps 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import nfair_env  # noqa: E402
from training.train import default_algo_kwargs, default_policy_kwargs, make_training_env  # noqa: E402
from training.vec_env import NfairVecEnv  # noqa: E402


class ZeroCostVecEnv:
    """A VecEnv of given spaces and size whose step returns zeros at no cost (the SB3 ceiling)."""

    def __new__(cls, num_envs, observation_space, action_space):
        from stable_baselines3.common.vec_env import VecEnv

        class _Zero(VecEnv):
            def __init__(self):
                super().__init__(num_envs, observation_space, action_space)
                self._obs = np.zeros((num_envs,) + observation_space.shape, np.float32)
                self._rew = np.zeros(num_envs, np.float32)
                self._done = np.zeros(num_envs, bool)

            def reset(self):
                return self._obs.copy()

            def step_async(self, actions):
                pass

            def step_wait(self):
                return self._obs.copy(), self._rew.copy(), self._done.copy(), [
                    {"TimeLimit.truncated": False} for _ in range(self.num_envs)]

            def close(self):
                pass

            def get_attr(self, attr_name, indices=None):
                return [None] * self.num_envs

            def set_attr(self, attr_name, value, indices=None):
                pass

            def env_method(self, method_name, *args, indices=None, **kwargs):
                return [None] * self.num_envs

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * self.num_envs

        return _Zero()


def best_of(fn, repeats):
    """The fastest of ``repeats`` runs of ``fn() -> (rate, sec)`` (rates are noisy on 2 cores)."""
    return max((fn() for _ in range(repeats)), key=lambda r: r[0])


def bench_env_loop(scenario, n_envs, env_kwargs, steps):
    envs = [nfair_env.parallel_env(scenario, **env_kwargs) for _ in range(n_envs)]
    for k, e in enumerate(envs):
        e.reset(seed=k)
    n = envs[0].n_slots
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, n_envs, n, 3))
    t0 = time.perf_counter()
    for t in range(steps):
        for k, e in enumerate(envs):
            _, _, term, trunc, _ = e.step_slots(acts[t, k])
            ended = np.flatnonzero(term | trunc)
            if ended.size and e.agents:
                if not e.respawn(ended).all():
                    e.reset()
            elif not e.agents:
                e.reset()
    dt = time.perf_counter() - t0
    return steps * n_envs * n / dt, dt / steps


def bench_vecenv(venv, steps):
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, venv.num_envs, 3)).astype(np.float32)
    t0 = time.perf_counter()
    for t in range(steps):
        venv.step(acts[t])
    dt = time.perf_counter() - t0
    return steps * venv.num_envs / dt, dt / steps


def bench_vecenv_discrete(venv, steps):
    """Vec steps/s of a Discrete-action VecEnv (a schedule): learner decisions x slots per second."""
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    acts = rng.integers(0, venv.action_space.n, (steps, venv.num_envs))
    t0 = time.perf_counter()
    for t in range(steps):
        venv.step(acts[t])
    dt = time.perf_counter() - t0
    return steps * venv.num_envs / dt, dt / steps


def bench_learn(algo, venv, timesteps, residual=False):
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecMonitor

    from training.residual import init_residual_model

    Algo = {"ppo": PPO, "sac": SAC}[algo]
    ak = default_algo_kwargs(algo, residual)
    if algo == "sac":
        ak["learning_starts"] = 0
    with tempfile.TemporaryDirectory():
        model = Algo("MlpPolicy", VecMonitor(venv), seed=0, device="cpu",
                     policy_kwargs=default_policy_kwargs(algo, residual, None), **ak)
        if residual:
            init_residual_model(model)
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps)
        dt = time.perf_counter() - t0
    return model.num_timesteps / dt, dt / (model.num_timesteps / venv.num_envs)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (noisier)")
    ap.add_argument("--scenario", default="random_atc")
    ap.add_argument("--n-aircraft", type=int, default=5)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--substeps", type=int, default=1)
    args = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    kw = {"substeps": args.substeps, "n_aircraft": args.n_aircraft}
    E, N = args.n_envs, args.n_aircraft
    steps = 150 if args.quick else 600
    rollout = 128 * E * N
    learn_ts = rollout * (2 if args.quick else 6)

    try:
        import baselines.nf  # noqa: F401
        have_nf = True
    except ImportError:
        have_nf = False

    rep = 2 if args.quick else 3
    bench_env_loop(args.scenario, E, kw, 20)  # warm-up: lazy imports, caches
    rows = []
    r, s = best_of(lambda: bench_env_loop(args.scenario, E, kw, steps), rep)
    rows.append(("env step_slots loop (no adapter)", r, s))
    venv = NfairVecEnv(args.scenario, n_envs=E, env_kwargs=kw)
    r, s = best_of(lambda: bench_vecenv(venv, steps), rep)
    rows.append(("NfairVecEnv.step (random actions)", r, s))
    if have_nf:
        venv_nf = make_training_env(args.scenario, E, kw, residual=True, reference="nf")
        r, s = best_of(lambda: bench_vecenv(venv_nf, steps), rep)
        rows.append(("NfairVecEnv.step + NF residual hook", r, s))
    r, s = best_of(lambda: bench_learn("ppo", NfairVecEnv(args.scenario, n_envs=E, env_kwargs=kw), learn_ts), rep)
    rows.append((f"PPO learn ({learn_ts} steps)", r, s))
    if have_nf:
        r, s = best_of(lambda: bench_learn("ppo", make_training_env(args.scenario, E, kw, residual=True, reference="nf"),
                                           learn_ts, residual=True), rep)
        rows.append((f"PPO residual-NF learn ({learn_ts} steps)", r, s))
    base = NfairVecEnv(args.scenario, n_envs=E, env_kwargs=kw)
    ceiling, s = best_of(lambda: bench_learn("ppo", ZeroCostVecEnv(base.num_envs, base.observation_space,
                                                                    base.action_space), learn_ts), rep)
    rows.append(("PPO learn, zero-cost VecEnv (ceiling)", ceiling, s))
    if have_nf:
        res_space = make_training_env(args.scenario, E, kw, residual=True, reference="nf").observation_space
        ceiling_r, s = best_of(lambda: bench_learn("ppo", ZeroCostVecEnv(base.num_envs, res_space, base.action_space),
                                                   learn_ts, residual=True), rep)
        rows.append(("PPO residual learn, zero-cost VecEnv (ceiling)", ceiling_r, s))
    if have_nf:  # the learned schedule of the NF's d_s: one decision per 10 simulator steps
        sched = lambda: make_training_env(args.scenario, E, {**kw, "substeps": 1}, residual=False,  # noqa: E731
                                          schedule="nf", decision_every=10)
        r, s = best_of(lambda: bench_vecenv_discrete(sched(), max(steps // 10, 10)), rep)
        rows.append(("NfairVecEnv.step + NF schedule (10 sim steps/decision)", r, s))
        r, s = best_of(lambda: bench_learn("ppo", sched(), learn_ts), rep)
        rows.append((f"PPO NF-schedule learn ({learn_ts} decisions)", r, s))
    if not args.quick:
        sac_ts = E * N * 300
        r, s = bench_learn("sac", NfairVecEnv(args.scenario, n_envs=E, env_kwargs=kw), sac_ts)
        rows.append((f"SAC learn ({sac_ts} steps, 4 grad steps/step)", r, s))

    print(f"\nTraining throughput: scenario {args.scenario}, N = {N} aircraft x E = {E} copies "
          f"({E * N} VecEnv slots), substeps {args.substeps}, torch threads 1")
    w = max(len(r[0]) for r in rows) + 2
    print(f"{'setting':<{w}}{'agent-steps/s':>15}{'ms / vec step':>15}")
    print("-" * (w + 30))
    for name, rate, sec in rows:
        print(f"{name:<{w}}{rate:>15,.0f}{sec * 1e3:>15.2f}")
    print(f"{'SuperSuit route (outside reference, quoted)':<{w}}{'~6,800':>15}{'':>15}")
    ppo = next(r for r in rows if r[0].startswith("PPO learn ("))[1]
    print(f"\nPPO on NfairVecEnv / ceiling: {ppo / ceiling:.2f}")
    res = [r for r in rows if r[0].startswith("PPO residual-NF learn")]
    if res:
        print(f"PPO residual-NF on NfairVecEnv / plain-PPO ceiling: {res[0][1] / ceiling:.2f} "
              f"(/ residual-shaped ceiling: {res[0][1] / ceiling_r:.2f})")


if __name__ == "__main__":
    main()
