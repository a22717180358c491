"""``nfair train``: its options (:func:`add_train_arguments`) and the run they ask for
(:func:`run_train`, which builds a :class:`~training.config.TrainConfig` and calls
:func:`training.train.train`, then prints the final scoreboard).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from nfair_env.validation import InputError

from .options import MAX_SEED, int_at_least, json_object_option, positive_float
from .residual import DEFAULT_SCALE
from .train_env import DEFAULT_ENV_KWARGS, DEFAULT_SCENARIO
from .train_eval import final_scoreboard


def add_train_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``nfair train`` options to ``parser`` (used by ``training/cli.py``)."""
    parser.add_argument("--algo", choices=["ppo", "sac"], default="ppo", help="RL algorithm (default ppo)")
    parser.add_argument("--residual", action="store_true", help="learn a residual on top of the NF controller")
    parser.add_argument(
        "--scenario", default=DEFAULT_SCENARIO, help=f"scenario name or JSON path (default {DEFAULT_SCENARIO})"
    )
    parser.add_argument(
        "--timesteps", type=int_at_least(1), default=200_000, help="total aircraft-steps (default 200000)"
    )
    parser.add_argument("--seed", type=int_at_least(0, MAX_SEED), default=0, help="random seed (default 0)")
    parser.add_argument("--out", required=True, help="run directory")
    parser.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    parser.add_argument("--n-envs", type=int_at_least(1, 4096), default=8, help="env copies (default 8)")
    parser.add_argument(
        "--substeps",
        type=int_at_least(1),
        default=DEFAULT_ENV_KWARGS["substeps"],
        help=f"integration substeps per decision (default {DEFAULT_ENV_KWARGS['substeps']})",
    )
    parser.add_argument(
        "--n-aircraft", type=int_at_least(1), default=None, help="aircraft per copy (scenarios that accept it)"
    )
    parser.add_argument("--max-steps", type=int_at_least(1), default=None, help="env steps before truncation")
    parser.add_argument(
        "--scenario-options",
        default=None,
        help="scenario family options as JSON, e.g. '{\"density\": 20}' (random_atc)",
    )
    parser.add_argument(
        "--algo-kwargs",
        default=None,
        help="SB3 algorithm settings as JSON, e.g. '{\"learning_rate\": 1e-4}' (override the defaults)",
    )
    parser.add_argument(
        "--final-episodes",
        type=int_at_least(0),
        default=10,
        help="at the end, score model vs NF vs direct on this many held-out seeds (0 = off)",
    )
    parser.add_argument(
        "--reward-weights", default=None, help="reward weights as JSON, e.g. '{\"los\": -5}' (names: nfair_env.rewards)"
    )
    parser.add_argument(
        "--eval-every", type=int_at_least(0), default=20_000, help="timesteps between evaluations (0 = off)"
    )
    parser.add_argument("--eval-episodes", type=int_at_least(0), default=5, help="episodes per evaluation")
    parser.add_argument(
        "--eval-suite",
        default=None,
        help="evaluate on a validation suite (atc5-val, atc10-val, atc20-val) instead of "
        "--eval-episodes seeds of the training scenario",
    )
    parser.add_argument(
        "--checkpoint-every", type=int_at_least(0), default=50_000, help="timesteps between checkpoints (0 = off)"
    )
    parser.add_argument("--scale", type=positive_float, default=DEFAULT_SCALE, help="residual scale (action units)")
    parser.add_argument(
        "--no-nf-obs", action="store_true", help="residual: do not append the NF action to the observation"
    )
    parser.add_argument(
        "--safety-sep",
        type=positive_float,
        default=None,
        help="residual: use the pure NF action when a neighbour is within this normalised separation",
    )
    parser.add_argument(
        "--safety-case2",
        action="store_true",
        help="residual: use the pure NF action where the NF is in case 2 of its speed law",
    )
    parser.add_argument(
        "--schedule",
        choices=["nf", "nf-near", "mvp", "mvp-params"],
        default=None,
        help="learn a schedule of a resolver's parameter per aircraft: 'nf' (its sensing radius, "
        "10-40 NM), 'nf-near' (7-20 NM), 'mvp' (its share of the resolution dv) or 'mvp-params' "
        "(MVP's look-ahead, dv share and horizontal/3D method together); PPO, discrete "
        "choices (training/schedule.py)",
    )
    parser.add_argument(
        "--decision-every",
        type=int_at_least(1, 10_000),
        default=1,
        help="simulator steps per decision, the action held while the reference/base resolver flies "
        "every step (default 1)",
    )
    parser.add_argument(
        "--cooperation",
        type=float,
        default=0.5,
        help="schedule: weight in [0, 1] of the copy's mean reward in each aircraft's (default 0.5)",
    )
    parser.add_argument("--gamma", type=float, default=None, help="discount (shortcut for --algo-kwargs gamma)")
    parser.add_argument(
        "--reference",
        default=None,
        help="reference policy: auto, nf, direct or module:Class (residual runs, and the comparison "
        "in evaluations; default auto)",
    )
    parser.add_argument(
        "--trust-model-code",
        action="store_true",
        help="--resume: allow a checkpoint that needs unpickling or names a module:Class reference "
        "(runs code from the files; only for files you trust, docs/models.md)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    parser.add_argument("--verbose", type=int_at_least(0, 2), default=0)
    return parser


def run_train(args: argparse.Namespace) -> int:
    """Run :func:`train` from parsed :func:`add_train_arguments` options; returns an exit code.

    Raises:
        ValueError: an option that does not apply (``--reference`` where nothing uses it,
            residual-only options without ``--residual``) or a bad value.
    """
    if not args.residual:
        unused = [
            opt
            for opt, given in (
                ("--scale", args.scale != DEFAULT_SCALE),
                ("--no-nf-obs", args.no_nf_obs),
                ("--safety-sep", args.safety_sep is not None),
                ("--safety-case2", args.safety_case2),
            )
            if given
        ]
        if args.reference is not None and (args.eval_every == 0 or args.eval_episodes == 0):
            unused.append("--reference")
        if unused:
            raise InputError(
                unused[0],
                f"{', '.join(unused)} {'applies' if len(unused) == 1 else 'apply'} only to "
                "--residual runs"
                + (" (or, for --reference, to evaluations: --eval-every > 0)" if "--reference" in unused else ""),
            )
    if args.schedule is None and args.cooperation != 0.5:
        raise InputError("--cooperation", "--cooperation applies only to --schedule runs")
    if args.schedule is not None and args.residual:
        raise InputError("--schedule", "--schedule and --residual are different policy kinds: choose one")
    reference = args.reference or "auto"
    env_kwargs: dict[str, Any] = {"substeps": args.substeps}
    if args.n_aircraft is not None:
        env_kwargs["n_aircraft"] = args.n_aircraft
    if args.max_steps is not None:
        env_kwargs["max_steps"] = args.max_steps
    if args.reward_weights:
        env_kwargs["reward_weights"] = json_object_option(args.reward_weights, "--reward-weights")
    if args.schedule is not None and not args.reward_weights:
        from .schedule import SCHEDULE_REWARD_WEIGHTS

        env_kwargs["reward_weights"] = dict(SCHEDULE_REWARD_WEIGHTS)
    algo_kwargs = json_object_option(args.algo_kwargs, "--algo-kwargs") if args.algo_kwargs else None
    if args.gamma is not None:
        algo_kwargs = {**(algo_kwargs or {}), "gamma": args.gamma}
    for key, value in (
        json_object_option(args.scenario_options, "--scenario-options").items()
        if getattr(args, "scenario_options", None)
        else ()
    ):
        env_kwargs[key] = value
    from .config import ResidualConfig, TrainConfig

    residual = (
        ResidualConfig(
            scale=args.scale,
            obs_includes_nf_action=not args.no_nf_obs,
            safety_sep=args.safety_sep,
            safety_case2=args.safety_case2,
        )
        if args.residual
        else None
    )
    # the TrainConfig fields that are options of the same name
    same = "algo scenario timesteps seed n_envs decision_every schedule cooperation eval_every eval_episodes"
    same += " checkpoint_every eval_suite"
    config = TrainConfig(
        **{k: getattr(args, k) for k in same.split()},
        env_kwargs=env_kwargs,
        reference=reference,
        residual=residual,
        algo_kwargs=algo_kwargs,
    )
    from .train import train

    res = train(
        config,
        out_dir=args.out,
        resume=args.resume,
        progress_bar=not args.no_progress,
        tensorboard=not args.no_tensorboard,
        verbose=args.verbose,
        trust_code=args.trust_model_code,
    )
    if res.interrupted:
        print(
            f"interrupted at {res.num_timesteps} timesteps; checkpoint {res.checkpoint}; "
            f"continue with --resume --out {res.out_dir}"
        )
        return 130
    print(f"trained {res.num_timesteps} timesteps; model {res.model_path}")
    if res.evaluations:
        last = res.evaluations[-1]
        print("eval:", json.dumps({"policy": last["policy"], "reference": last["reference"]}, indent=1))
    if args.final_episodes:
        # a module:Class reference was named on this command line: this run's own model may import it
        print(
            final_scoreboard(
                res.model_path,
                args.scenario,
                args.out,
                args.final_episodes,
                {"n_aircraft": args.n_aircraft} if args.n_aircraft is not None else {},
                trust_code=args.trust_model_code or ":" in reference,
            )
        )
    return 0
