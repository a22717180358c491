"""The learned policies' scoreboard: every committed model under ``models/learned/`` on the test
suites atc5, atc10 and atc20, against the references, paired by seed, with the issue's targets.

For each model (:data:`MODELS` whose zip exists) and suite, runs ``evaluate_suite`` (unless its
``models/scoreboard/<suite>/<name>/results.json`` is up to date, or ``--force``), then writes
``models/learned/scoreboard.md``:

* per suite: mean ± 95% CI of the env's metrics for the references (from
  ``benchmarks/make_scoreboard.py``'s results) and the learned models;
* paired per-seed differences (policy - reference, mean ± 95% CI, wins/ties/losses) against
  NF (faithful), NF for aircraft ATC preset and MVP;
* the targets: on atc5 and atc10 a path efficiency above NF's with the paired CI above 0,
  0 LoS, 0 collisions and arrival >= NF's; on atc20 (the dense suite) no more LoS than MVP,
  path efficiency within 0.01 of MVP's and strictly better on one of the two.

    python benchmarks/make_learned_scoreboard.py            # evaluate what is missing, write the markdown
    python benchmarks/make_learned_scoreboard.py --markdown-only
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from make_scoreboard import COLUMNS, _cell, git_commit, up_to_date  # noqa: E402

from nfair_env.fileio import write_json_atomic, write_text_atomic  # noqa: E402
from training.evaluate import evaluate_suite  # noqa: E402
from training.models import read_sidecar  # noqa: E402
from training.scoreboard import PairedOptions, paired_differences, paired_table  # noqa: E402

SUITES = ("atc5", "atc10", "atc20")
#: (name, model path, display name): the committed learned models.
MODELS = [
    ("schedule-nf-s0", "models/learned/schedule_nf_s0/best_model.zip", "schedule of NF's d_s (10-40 NM), seed 0"),
    ("schedule-nf-near-s0", "models/learned/schedule_nf_near_s0/best_model.zip",
     "schedule of NF's d_s (7-20 NM), seed 0"),
    ("schedule-mvp-s0", "models/learned/schedule_mvp_s0/best_model.zip", "schedule of MVP's dv share, seed 0"),
    ("schedule-mvp-s1", "models/learned/schedule_mvp_s1/best_model.zip", "schedule of MVP's dv share, seed 1"),
    ("schedule-mvp-s2", "models/learned/schedule_mvp_s2/best_model.zip", "schedule of MVP's dv share, seed 2"),
    ("residual-mvp-s0", "models/learned/residual_mvp_s0/best_model.zip", "residual on MVP + safety filter, seed 0"),
    ("residual-mvp-s1", "models/learned/residual_mvp_s1/best_model.zip", "residual on MVP + safety filter, seed 1"),
    ("residual-mvp-s2", "models/learned/residual_mvp_s2/best_model.zip", "residual on MVP + safety filter, seed 2"),
    ("residual-nf-s0", "models/learned/residual_nf_s0/best_model.zip",
     "residual on NF-aircraft-ATC + safety filter, seed 0 (1.5M)"),
    ("residual-nf-long-s0", "models/learned/residual_nf_long_s0/best_model.zip",
     "residual on NF-aircraft-ATC + safety filter, seed 0 (4M)"),
    ("ppo-s0", "models/learned/ppo_s0/best_model.zip", "PPO from scratch (10 s decisions, aligned reward), seed 0"),
]
#: Reference rows: (results directory name, display name).
REFERENCES = [("direct", "direct to goal (no avoidance)"), ("nf", "NF (faithful law)"),
              ("nf-aircraft-atc", "NF for aircraft, ATC preset (d_s = 20 NM)"),
              ("nf-aircraft-d10", "NF for aircraft, d_s = 10 NM (best fixed radius on atc5-val)"),
              ("mvp", "MVP (BlueSky-equivalent, horizontal)")]
PAIRED_AGAINST = ("nf", "nf-aircraft-atc", "nf-aircraft-d10", "mvp")
SCOREBOARD = ROOT / "models" / "scoreboard"
OUT = ROOT / "models" / "learned" / "scoreboard.md"


def results_path(suite: str, name: str) -> Path:
    return SCOREBOARD / suite / name / "results.json"


def load(suite: str, name: str) -> dict[str, Any] | None:
    p = results_path(suite, name)
    if not p.exists():
        return None
    r = json.loads(p.read_text())
    r["policy"] = name  # rows are named by their directory (seeds of one kind share a policy name)
    r["scenario"] = suite
    return r


def run(force: bool) -> None:
    for suite in SUITES:
        for name, path, _ in MODELS:
            if not (ROOT / path).exists():
                continue
            out = results_path(suite, name).parent
            if not force and up_to_date(out / "results.json", suite, None):
                continue
            t0 = time.perf_counter()
            print(f"[run] {name} on {suite}", flush=True)
            res = evaluate_suite(str(ROOT / path), suite, None, progress=False)
            res["git_commit"] = git_commit()
            res["command"] = f"nfair evaluate --policy {path} --suite {suite} --out {out.relative_to(ROOT)}"
            out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(out / "results.json", res, indent=1)
            print(f"[done] {name} on {suite} in {time.perf_counter() - t0:.0f} s", flush=True)


def _targets(suite: str, r: dict[str, Any], refs: dict[str, dict[str, Any]], opts: PairedOptions) -> str:
    s = r["summary"]
    if suite in ("atc5", "atc10") and "nf" in refs:
        pd = paired_differences(r, refs["nf"], opts)["mean_path_efficiency"]
        lo = None if pd["ci"] is None else pd["mean"] - pd["ci"]
        ok = (lo is not None and lo > 0 and s["los_count"]["mean"] == 0 and s["collisions"]["mean"] == 0
              and s["arrival_rate"]["mean"] >= refs["nf"]["summary"]["arrival_rate"]["mean"])
        return (f"Δ path eff vs NF {pd['mean']:+.4f}, CI lower bound {lo:+.4f}; LoS {s['los_count']['mean']:.2g}; "
                f"collisions {s['collisions']['mean']:.2g}; arrival {s['arrival_rate']['mean']:.3f} vs NF "
                f"{refs['nf']['summary']['arrival_rate']['mean']:.3f}: **{'met' if ok else 'not met'}**")
    if suite == "atc20" and "mvp" in refs:
        m = refs["mvp"]["summary"]
        los, los_m = s["los_count"]["mean"], m["los_count"]["mean"]
        pe, pe_m = s["mean_path_efficiency"]["mean"], m["mean_path_efficiency"]["mean"]
        pd = paired_differences(r, refs["mvp"], opts)["mean_path_efficiency"]
        ok = los <= los_m and abs(pe - pe_m) <= 0.01 and (los < los_m or pe > pe_m)
        return (f"LoS {los:.2g} vs MVP {los_m:.2g}; path eff {pe:.4f} vs MVP {pe_m:.4f} (paired "
                f"{pd['mean']:+.5f} ± {pd['ci'] or 0:.5f}, {pd['win']}/{pd['tie']}/{pd['loss']}): "
                f"**{'met' if ok else 'not met'}**")
    return "n/a"


def markdown() -> str:
    opts = PairedOptions()
    lines = ["## Learned policies on the test suites\n",
             "Held-out test seeds of `training/suites.py` (never used for training or selection: models were "
             "selected on `atc5-val` / `atc20-val`). Mean ± 95% CI over episodes; paired differences per seed "
             "(policy − reference, mean ± 95% CI, wins/ties/losses; path efficiencies within 0.001 tie). "
             "Written by `python benchmarks/make_learned_scoreboard.py`.\n"]
    names = {n: d for n, _, d in MODELS} | dict(REFERENCES)
    lines += ["| model | file | weights SHA-256 (first 16 hex digits) |", "|---|---|---|"]
    for n, path, _ in MODELS:
        if (ROOT / path).exists():
            sha = read_sidecar(ROOT / path, warn=False).get("weights_sha256")
            lines.append(f"| {names[n]} | `{path}` | {'`' + sha[:16] + '`' if sha else 'not recorded'} |")
    for suite in SUITES:
        refs = {n: r for n, _ in REFERENCES if (r := load(suite, n)) is not None}
        learned = [r for n, _, _ in MODELS if (r := load(suite, n)) is not None]
        if not learned:
            continue
        lines += [f"\n### `{suite}`\n", "| policy | episodes | " + " | ".join(h for _, h, _ in COLUMNS) + " |",
                  "|---|---|" + "---|" * len(COLUMNS)]
        for r in [*refs.values(), *learned]:
            s = r["summary"]
            n = len(r["episodes"])
            lines.append(f"| {names.get(r['policy'], r['policy'])} | {n} | "
                         + " | ".join(_cell(s.get(k), f) for k, _, f in COLUMNS) + " |")
        for base in PAIRED_AGAINST:
            if base in refs:
                lines += paired_table([refs[base], *learned], base, opts, label=lambda r: names.get(r["policy"]))
        lines += ["\nTargets:\n"]
        for r in learned:
            lines.append(f"- {names[r['policy']]}: {_targets(suite, r, refs, opts)}")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--force", action="store_true", help="re-evaluate every model")
    ap.add_argument("--markdown-only", action="store_true")
    args = ap.parse_args()
    if not args.markdown_only:
        run(args.force)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(OUT, markdown())
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
