"""Issue 17's target, checked on a density sweep's ``results.json``, and the train x test matrix.

Usage::

    python benchmarks/flow_target_check.py results/density_1level/results.json \
        --out results/density_1level/target.md

For every learned model in the sweep (a policy that is a saved-model path), against MVP on the
same held-out seeds (differences per seed, lower is better):

* at the two highest densities: LoS per flight hour at most half of MVP's, with the paired 95%
  CI of the difference below 0; 0 collisions; mean extra distance at most MVP's + 0.5
  percentage points; DEP no higher than MVP's;
* at every density: not significantly worse than MVP on LoS per flight hour or extra distance
  (Holm-corrected paired t-test across the densities, p < 0.05 with a positive mean difference).

It prints each criterion with its numbers and PASS / MISS (and by how much), and, where models
were trained at different densities (their metadata's ``env_kwargs["density"]``), the train x
test matrix of the LoS-per-flight-hour difference against MVP (mean ± 95% CI, wins/ties/losses).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from training.density_sweep import holm, paired


def _by_seed(run: dict[str, Any], key: str) -> dict[int, float | None]:
    return {e["seed"]: e["metrics"].get(key) for e in run["episodes"]}


def _mean(run: dict[str, Any], key: str) -> float:
    v = [e["metrics"].get(key) for e in run["episodes"]]
    v = [float(x) for x in v if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else float("nan")


def _train_density(policy: str) -> float | None:
    side = Path(policy).with_suffix(".json")
    if not side.exists():
        return None
    meta = json.loads(side.read_text())
    kw = (meta.get("config") or {}).get("env_kwargs") or meta.get("env_kwargs") or {}
    d = kw.get("density")
    return None if d is None else float(d)


def _fmt(x: float, digits: int = 3) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.{digits}g}"


def _diff(p: dict[str, Any]) -> str:
    ci = p["ci"] if p["ci"] is not None else float("nan")
    return f"{_fmt(p['mean'])} ± {_fmt(ci, 2)} ({p['wins']}/{p['ties']}/{p['losses']})"


def check(result: dict[str, Any], baseline: str = "mvp") -> str:
    runs = {(r["policy"], float(r["density"])): r for r in result["runs"]}
    dens = sorted({d for _, d in runs})
    top = dens[-2:]
    models = [p for p in result["policies"] if p.endswith(".zip")]
    seeds = sorted({e["seed"] for r in result["runs"] for e in r["episodes"]})
    lines = [f"Issue 17's target against `{baseline}` on seeds {seeds[0]}-{seeds[-1]} "
             f"({len(seeds)} per run); the two highest densities: {', '.join(f'{d:g}' for d in top)}. "
             "Differences are model - MVP per seed, mean ± 95% CI (wins/ties/losses).", ""]
    met: dict[str, bool] = {}
    for m in models:
        name = m.replace("/best_model.zip", "")
        td = _train_density(m)
        lines += [f"### `{name}`" + (f" (trained at density {td:g})" if td is not None else ""), "",
                  "| density | criterion | model | MVP | difference | verdict |", "|---|---|---|---|---|---|"]
        ok_all = True
        for d in top:
            a, b = runs.get((m, d)), runs.get((baseline, d))
            if a is None or b is None:
                lines.append(f"| {d:g} | (not run) | | | | MISS |")
                ok_all = False
                continue
            pl = paired(_by_seed(a, "los_per_flight_hour"), _by_seed(b, "los_per_flight_hour"))
            la, lb = _mean(a, "los_per_flight_hour"), _mean(b, "los_per_flight_hour")
            hi = pl["mean"] + (pl["ci"] or 0.0)
            ok = la <= 0.5 * lb and hi < 0
            if ok:
                why = ""
            elif lb == 0:
                why = " (MVP has no LoS here to halve)"
            else:
                why = f" (by {_fmt(la - 0.5 * lb)} LoS/h over half of MVP's" + (
                    f"; CI upper {_fmt(hi)} >= 0)" if hi >= 0 else ")")
            lines.append(f"| {d:g} | LoS/h <= MVP/2, CI < 0 | {_fmt(la)} | {_fmt(lb)} | {_diff(pl)} | "
                         f"{'PASS' if ok else 'MISS' + why} |")
            ok_all &= ok
            ca = _mean(a, "collisions")
            lines.append(f"| {d:g} | 0 collisions | {_fmt(ca)} | {_fmt(_mean(b, 'collisions'))} | | "
                         f"{'PASS' if ca == 0 else 'MISS'} |")
            ok_all &= ca == 0
            xa, xb = _mean(a, "mean_extra_distance"), _mean(b, "mean_extra_distance")
            px = paired(_by_seed(a, "mean_extra_distance"), _by_seed(b, "mean_extra_distance"))
            ok = xa <= xb + 0.5
            lines.append(f"| {d:g} | extra dist <= MVP + 0.5 pp | {_fmt(xa)} % | {_fmt(xb)} % | {_diff(px)} | "
                         f"{'PASS' if ok else f'MISS (by {_fmt(xa - xb - 0.5)} pp)'} |")
            ok_all &= ok
            da, db = _mean(a, "dep"), _mean(b, "dep")
            pd_ = paired(_by_seed(a, "dep"), _by_seed(b, "dep"))
            ok = da <= db
            lines.append(f"| {d:g} | DEP <= MVP's | {_fmt(da)} | {_fmt(db)} | {_diff(pd_)} | "
                         f"{'PASS' if ok else f'MISS (by {_fmt(da - db)})'} |")
            ok_all &= ok
        for key, label in (("los_per_flight_hour", "LoS/h"), ("mean_extra_distance", "extra dist")):
            rows = [(d, paired(_by_seed(runs[(m, d)], key), _by_seed(runs[(baseline, d)], key)))
                    for d in dens if (m, d) in runs and (baseline, d) in runs]
            adj = holm([p["p"] for _, p in rows])
            worse = [f"{d:g}" for (d, p), q in zip(rows, adj) if q is not None and q < 0.05 and p["mean"] > 0]
            lines.append(f"| all | not significantly worse on {label} (Holm) | | | "
                         f"{'; '.join(f'{d:g}: {_diff(p)}' for d, p in rows)} | "
                         f"{'PASS' if not worse else 'MISS (worse at ' + ', '.join(worse) + ')'} |")
            ok_all &= not worse
        met[name] = ok_all
        lines += ["", f"**{'Target met' if ok_all else 'Target missed'}.**", ""]
    trained = {m: _train_density(m) for m in models}
    if len({t for t in trained.values() if t is not None}) > 1:
        lines += ["### Train x test matrix: LoS per flight hour, model - MVP", "",
                  "| model (train density) | " + " | ".join(f"test {d:g}" for d in dens) + " |",
                  "|---|" + "---|" * len(dens)]
        for m, td in sorted(trained.items(), key=lambda kv: (kv[1] or 0, kv[0])):
            cells = []
            for d in dens:
                if (m, d) in runs and (baseline, d) in runs:
                    cells.append(_diff(paired(_by_seed(runs[(m, d)], "los_per_flight_hour"),
                                              _by_seed(runs[(baseline, d)], "los_per_flight_hour"))))
                else:
                    cells.append("")
            lines.append(f"| `{m.replace('/best_model.zip', '')}` ({td:g}) | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def selection_tables(result: dict[str, Any]) -> str:
    """Each learned model's checkpoint selection (its ``selection.json``) as a markdown table."""
    lines: list[str] = []
    for m in [p for p in result["policies"] if p.endswith(".zip")]:
        sel = Path(m).parent / "selection.json"
        name = m.replace("/best_model.zip", "")
        if not sel.exists():
            lines += [f"**`{name}`**: no checkpoint selection (its final model is scored).", ""]
            continue
        d = json.loads(sel.read_text())
        ref = d["nf"]
        lines += [f"**`{name}`** on `{d['suite']}` (criterion `{d.get('criterion', 'efficiency')}`; "
                  f"best: `{d['best']['model']}`)", "",
                  "| candidate | LoS/h | arrival share | extra distance % | collisions |", "|---|---|---|---|---|"]
        rows = [(d.get("reference", "reference"), ref)] + [(r["model"], r) for r in d["candidates"]]
        for label, r in rows:
            bold = "**" if label == d["best"]["model"] else ""
            lines.append(f"| {bold}{label}{bold} | {_fmt(r.get('los_per_flight_hour', float('nan')))} | "
                         f"{_fmt(r.get('arrival_share', float('nan')))} | "
                         f"{_fmt(r.get('mean_extra_distance', float('nan')))} | {_fmt(r['collisions'])} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results")
    ap.add_argument("--baseline", default="mvp")
    ap.add_argument("--out", default=None, help="also write the markdown here")
    ap.add_argument("--selection-out", default=None, help="write the models' checkpoint selections here (markdown)")
    args = ap.parse_args()
    text = check(json.loads(Path(args.results).read_text()), args.baseline)
    print(text)
    if args.out:
        from nfair_env.fileio import write_text_atomic

        write_text_atomic(args.out, text)
    if args.selection_out:
        from nfair_env.fileio import write_text_atomic

        write_text_atomic(args.selection_out, selection_tables(json.loads(Path(args.results).read_text())))


if __name__ == "__main__":
    main()
