"""The ``nfair`` command line.

    nfair evaluate --policy nf|nf-forward|nf-aircraft|nf-aircraft-atc|direct|DIR/model.zip
        --scenario NAME [--n-aircraft N]
                   --episodes E --seed S --out DIR
    nfair reproduce paper --out DIR
    nfair train --algo ppo|sac [--residual] --scenario NAME --timesteps T --seed S --out DIR [--resume]
    nfair scoreboard RESULTS.json ... --out DIR [--baseline nf]
    nfair select RUN_DIR --suite atc5-val
    nfair curves RUN_DIR [--out PNG]
    nfair convert-models MODEL.zip ...
    nfair scenarios
    nfair benchmark density [--policies direct,nf,nf-aircraft-atc,mvp,mvp-3d[,MODEL.zip]] [--densities 5,10,20,40]
                   [--seeds K] [--first-seed S] [--scenario-options JSON] [--resume] [--keep-flights] --out DIR
    nfair export-bluesky SCENARIO [--seed S] [--n-aircraft N] [--scenario-options JSON] --out FILE.scn
    nfair replay --policy P --scenario NAME [--n-aircraft N] [--scenario-options JSON] --seed K --out replay.html
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .options import MAX_SEED, int_at_least

TRUST_HELP = ("allow a model zip that is not nfair's (or needs unpickling): SB3's own load runs code inside the file; "
              "only for files you trust (docs/models.md)")


def _scenario_options(args: argparse.Namespace) -> dict:
    opts = {}
    if getattr(args, "n_aircraft", None) is not None:
        opts["n_aircraft"] = args.n_aircraft
    if getattr(args, "scenario_options", None):
        from .options import json_object_option

        extra = json_object_option(args.scenario_options, "--scenario-options")
        if "n_aircraft" in extra and "n_aircraft" in opts:
            raise ValueError("give n_aircraft once: --n-aircraft or --scenario-options, not both")
        opts.update(extra)
    return opts


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluate import evaluate, format_table

    from .evaluate import evaluate_suite

    env_kwargs = {"substeps": args.substeps} if args.substeps is not None else {}
    if args.suite:
        if args.scenario or args.n_aircraft is not None or args.scenario_options:
            raise ValueError("give either --suite or --scenario (with its options), not both")
        if args.episodes is not None or args.seed is not None:
            raise ValueError("--episodes and --seed do not apply to --suite (a suite fixes its seeds; "
                             "--max-episodes limits them)")
        res = evaluate_suite(args.policy, args.suite, args.out, env_kwargs=env_kwargs, max_episodes=args.max_episodes,
                             mode=args.mode, trust_code=args.trust_model_code)
    else:
        if args.max_episodes is not None:
            raise ValueError("--max-episodes applies to --suite only (use --episodes)")
        res = evaluate(args.policy, args.scenario or "paper5", 10 if args.episodes is None else args.episodes,
                       0 if args.seed is None else args.seed, args.out, _scenario_options(args), env_kwargs,
                       mode=args.mode, dep=not args.no_dep, trust_code=args.trust_model_code)
    print(format_table([res]))
    if "los_per_flight_hour" in res["summary"]:
        from .evaluate import FLOW_TABLE_METRICS

        print("\nflow metrics (mean ± 95% CI over episodes):")
        print(format_table([res], FLOW_TABLE_METRICS))
    extra = {k: v for k, v in res["summary"].items() if k.startswith("policy.")}
    if extra:
        print("\npolicy diagnostics (mean ± 95% CI per episode):")
        for k, v in extra.items():
            ci = f" ± {v['ci']:.3g}" if v.get("ci") is not None else ""
            print(f"  {k[7:]:<28} {v['mean']:.4g}{ci}")
    if args.out:
        print(f"\nwrote {Path(args.out) / 'results.json'}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    if args.what != "paper":
        raise SystemExit(f"unknown reproduction {args.what!r}; available: paper")
    from baselines.reproduce import reproduce_paper

    claims = reproduce_paper(args.out, max_steps=args.max_steps)
    from baselines.reproduce import format_claims

    print(format_claims(claims))
    print(f"\nwrote {Path(args.out) / 'claims.json'} and figures in {args.out}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from .train_cli import run_train

    return int(run_train(args) or 0)


def cmd_scoreboard(args: argparse.Namespace) -> int:
    from .scoreboard import scoreboard

    md = scoreboard(args.results, args.out, baseline=args.baseline)
    print(md)
    return 0


def cmd_select(args: argparse.Namespace) -> int:
    from .select import select_best

    out = select_best(args.run, args.suite, from_log=args.from_log, trust_code=args.trust_model_code)
    print("| model | path eff | LoS | collisions | arrival |\n|---|---|---|---|---|")
    for r in [{"model": f"{out.get('reference', 'nf')} (reference)", **out["nf"]}, *out["candidates"]]:
        print(f"| {r['model']} | {r['mean_path_efficiency']:.4f} | {r['los_count']:.2f} | {r['collisions']:.2f} | "
              f"{r['arrival_rate']:.2f} |")
    print(f"\nbest: {out['best']['model']} -> {Path(args.run) / 'best_model.zip'}")
    return 0


def cmd_convert_models(args: argparse.Namespace) -> int:
    from .models import convert_model

    for m in args.models:
        path, sha = convert_model(m)
        print(f"{path}  sha256 {sha}")
    return 0


def cmd_curves(args: argparse.Namespace) -> int:
    from .curves import plot_curves

    print(f"wrote {plot_curves(args.run, args.png)}")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    import nfair_env

    for name in nfair_env.list_scenarios():
        print(name)
    return 0


def cmd_export_bluesky(args: argparse.Namespace) -> int:
    from gymnasium.utils import seeding

    from nfair_env.scenarios import make_scenario, to_bluesky

    # the same draw as the env's first episode after reset(seed=S)
    sc = make_scenario(args.scenario, seeding.np_random(args.seed)[0], **_scenario_options(args))
    to_bluesky(sc, args.out, ref=(args.ref_lat, args.ref_lon), default_type=args.default_type, area=args.area)
    print(f"wrote {args.out}: {sc.n_aircraft} aircraft of {sc.name} (seed {args.seed})")
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    from .density_sweep import run_sweep

    if args.what != "density":  # pragma: no cover - argparse's choices
        raise SystemExit(f"unknown benchmark {args.what!r}; available: density")
    env_kwargs = {"substeps": args.substeps} if args.substeps is not None else {}
    res = run_sweep(args.out, args.policies, args.densities, args.seeds, args.first_seed, _scenario_options(args),
                    env_kwargs, baseline=args.baseline, resume=args.resume, keep_flights=args.keep_flights)
    out = Path(args.out)
    print((out / "density.md").read_text())
    print(f"\nwrote {out / 'results.json'}, {out / 'density.md'} and {out / 'capacity.png'} "
          f"({res['wall_s']:.0f} s)")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import record_replay

    env_kwargs = {"substeps": args.substeps} if args.substeps is not None else {}
    html = {"frame_budget": args.frame_budget} if args.frame_budget is not None else {}
    res = record_replay(args.policy, args.scenario, args.seed, args.html, _scenario_options(args), env_kwargs, **html)
    m = res["metrics"]
    print(f"wrote {res['path']} ({res['bytes'] / 1e6:.2f} MB, {res['rows']} rows"
          f"{', overlay: ' + res['overlay'] if res['overlay'] else ''}): LoS {m['los_count']}, "
          f"collisions {m['collisions']}, arrival {m['arrival_rate']:.2f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="nfair", description="nfair: multi-aircraft 3D env, NF baseline, training and scoring"
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks for user errors too")
    sub = p.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks for user errors too")
    _add = sub.add_parser
    sub.add_parser = lambda *a, **k: _add(*a, parents=[common], **k)  # every subcommand takes --debug

    e = sub.add_parser("evaluate", help="score a policy over seeded episodes with the env's metrics")
    e.add_argument(
        "--policy", required=True,
        help="nf | nf-forward | nf-aircraft | nf-aircraft-atc | direct | path to a saved model.zip",
    )
    e.add_argument(
        "--scenario", default=None, help="registered scenario name or a scenario .json file (default paper5)"
    )
    e.add_argument(
        "--suite", default=None,
        help="a named suite with fixed held-out seeds (atc5, atc10, encounters-atc, paper-random5, ...)",
    )
    e.add_argument("--max-episodes", type=int_at_least(1), default=None,
                   help="with --suite: at most this many seeds per entry")
    e.add_argument("--n-aircraft", type=int_at_least(1), default=None, help="for circle/random families")
    e.add_argument("--scenario-options", default=None, help='extra family options as JSON, e.g. \'{"density": 20}\'')
    e.add_argument("--substeps", type=int_at_least(1), default=None, help="integration substeps per env step")
    e.add_argument("--episodes", type=int_at_least(1, 10**6), default=None, help="episodes (default 10)")
    e.add_argument("--seed", type=int_at_least(0, MAX_SEED), default=None, help="first seed (default 0)")
    e.add_argument("--out", default=None, help="directory for results.json")
    e.add_argument("--mode", default="auto", choices=["auto", "batched", "sequential"],
                   help="auto: batched policies fly all seeds of a scenario as one batch, others one env per seed")
    e.add_argument("--no-dep", action="store_true",
                   help="flow traffic: skip the extra run without resolution that gives the domino effect (dep)")
    e.add_argument("--trust-model-code", action="store_true", help=TRUST_HELP)
    e.set_defaults(func=cmd_evaluate)

    r = sub.add_parser("reproduce", help="reproduce the seed paper's section VI (figures + claims table)")
    r.add_argument("what", choices=["paper"])
    r.add_argument("--out", required=True)
    r.add_argument("--max-steps", type=int_at_least(1), default=10000)
    r.set_defaults(func=cmd_reproduce)

    t = sub.add_parser("train", help="train a PPO/SAC policy (optionally residual on NF)")
    try:
        from .train_cli import add_train_arguments

        add_train_arguments(t)
    except ImportError as exc:  # training extras not installed: say so whatever the options
        t.set_defaults(_import_error=str(exc))
    t.set_defaults(func=cmd_train)

    s = sub.add_parser("scoreboard", help="compare results.json files against a baseline (markdown + plot)")
    s.add_argument("results", nargs="+", help="results.json files (from nfair evaluate)")
    s.add_argument("--out", required=True)
    s.add_argument("--baseline", default="nf", help="policy name of the reference row")
    s.set_defaults(func=cmd_scoreboard)

    se = sub.add_parser("select", help="pick a run's best checkpoint on a validation suite -> RUN/best_model.zip")
    se.add_argument("run", help="a run directory of nfair train")
    se.add_argument("--suite", default="atc5-val")
    se.add_argument("--from-log", action="store_true",
                    help="score checkpoints from the run's own evaluations on the suite (eval_log.jsonl, "
                         "--eval-suite) instead of re-running them")
    se.add_argument("--trust-model-code", action="store_true", help=TRUST_HELP)
    se.set_defaults(func=cmd_select)

    cv = sub.add_parser("convert-models", help="write <model>.safetensors beside nfair model zips and record their "
                                               "weights' SHA-256 (safe: nothing is unpickled)")
    cv.add_argument("models", nargs="+", help="model zips or run directories")
    cv.set_defaults(func=cmd_convert_models)

    cu = sub.add_parser("curves", help="plot a run's training curves (eval_log.jsonl) -> RUN/curves.png")
    cu.add_argument("run", help="a run directory of nfair train")
    cu.add_argument("--png", default=None, help="the PNG to write (default RUN/curves.png)")
    cu.set_defaults(func=cmd_curves)

    b = sub.add_parser("export-bluesky", help="write a scenario's traffic as a BlueSky .scn file")
    b.add_argument("scenario", help="registered scenario name (ATC units) or a scenario .json file")
    b.add_argument("--seed", type=int, default=0, help="the env's reset seed (the same traffic as nfair evaluate's)")
    b.add_argument("--n-aircraft", type=int, default=None, help="for circle/random families")
    b.add_argument(
        "--scenario-options", default=None,
        help='extra family options as JSON, e.g. \'{"fleet": {"A320": 2, "E190": 1}}\'',
    )
    b.add_argument("--ref-lat", type=float, default=52.0, help="latitude of nfair's origin, deg (default 52.0)")
    b.add_argument("--ref-lon", type=float, default=4.0, help="longitude of nfair's origin, deg (default 4.0)")
    b.add_argument(
        "--default-type", default="A320", help="BlueSky type of aircraft without aircraft_type (default A320)"
    )
    b.add_argument("--area", action="store_true",
                   help="also write AREA NFAIRWS (BlueSky deletes leavers; crashes BlueSky 1.1.1 at its first step)")
    b.add_argument("--out", required=True, help="the .scn file to write")
    b.set_defaults(func=cmd_export_bluesky)

    bm = sub.add_parser("benchmark", help="benchmarks: the density sweep of every resolver on flow traffic")
    bm.add_argument("what", choices=["density"], help="density: every policy on flow traffic at each density")
    from .density_sweep import DEFAULT_DENSITIES, DEFAULT_FIRST_SEED, DEFAULT_POLICIES

    bm.add_argument("--policies", default=",".join(DEFAULT_POLICIES),
                    help="comma-separated policies or saved model .zip paths (direct is always flown: it gives DEP)")
    bm.add_argument("--densities", default=",".join(f"{d:g}" for d in DEFAULT_DENSITIES),
                    help="comma-separated densities, aircraft per 10,000 NM^2 (default 5,10,20,40)")
    bm.add_argument("--seeds", type=int_at_least(1, 10_000), default=10, help="seeds per run (default 10)")
    bm.add_argument("--first-seed", type=int_at_least(0, MAX_SEED - 10_000), default=DEFAULT_FIRST_SEED,
                    help=f"first seed (default {DEFAULT_FIRST_SEED}: held out from training and from the suites)")
    bm.add_argument("--scenario-options", default=None,
                    help='further flow options as JSON, e.g. \'{"duration": 3600, "warmup": 600}\'')
    bm.add_argument("--substeps", type=int_at_least(1), default=None, help="integration substeps per env step")
    bm.add_argument("--baseline", default="mvp", help="the policy the paired differences are taken against")
    bm.add_argument("--resume", action="store_true", help="skip runs already in DIR/runs with the same settings")
    bm.add_argument("--keep-flights", action="store_true",
                    help="also write each run's flight lists and records to DIR/flights/*.json.gz")
    bm.add_argument("--out", required=True, help="the directory for results.json, density.md and capacity.png")
    bm.set_defaults(func=cmd_benchmark)

    rp = sub.add_parser("replay", help="fly one seeded episode and write it as a self-contained HTML replay")
    rp.add_argument("--policy", required=True, help="a registered policy (nfair evaluate's names) or a saved model.zip")
    rp.add_argument("--scenario", default="paper5", help="registered scenario name or a scenario .json file")
    rp.add_argument("--n-aircraft", type=int_at_least(1), default=None, help="for circle/random families")
    rp.add_argument("--scenario-options", default=None, help='extra family options as JSON, e.g. \'{"density": 20}\'')
    rp.add_argument("--seed", type=int_at_least(0, MAX_SEED), default=0, help="the episode seed (default 0)")
    rp.add_argument("--substeps", type=int_at_least(1), default=None, help="integration substeps per env step")
    rp.add_argument("--frame-budget", type=int_at_least(1), default=None,
                    help="aircraft-frames kept in the page (default 1000000; fewer: a smaller file)")
    # dest "html": --out is a file here, not the output directory the other commands check
    rp.add_argument("--out", dest="html", required=True, help="the .html file to write")
    rp.set_defaults(func=cmd_replay)

    sc = sub.add_parser("scenarios", help="list registered scenarios")
    sc.set_defaults(func=cmd_scenarios)
    return p


def _check_out(args: argparse.Namespace) -> None:
    """``--out`` must be a directory or not exist yet (checked before any work is done)."""
    out = getattr(args, "out", None)
    if out is None:
        return
    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    for parent in p.parents:  # the first existing ancestor must be a directory
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {out}: {parent} is not a directory")
            break


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    User errors (a bad option value, file or scenario: ``ValueError``; an unreadable or
    unwritable path: ``OSError``) print one line on stderr and return 2 (argparse's
    convention). Anything else is a bug and propagates with its traceback; ``--debug``
    shows the traceback of user errors too. Ctrl-C returns 130.
    """
    parser = build_parser()
    try:  # argparse reports bad options with its usage line and exits 2 (0 for --help)
        args, unknown = parser.parse_known_args(argv)
        if unknown and not getattr(args, "_import_error", None):
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    if getattr(args, "_import_error", None):
        raise SystemExit(
            "nfair train needs the training extras: pip install torch==2.13.0 && pip install -e '.[train]' "
            f"({args._import_error})"
        )
    try:
        _check_out(args)
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"nfair {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"nfair {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
