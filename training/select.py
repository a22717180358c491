"""Model selection: score every checkpoint of a run on a validation suite, keep the best.

``nfair select RUN_DIR --suite atc5-val`` evaluates ``RUN_DIR/checkpoints/step_*.zip`` and
``RUN_DIR/model.zip`` with the env's scoring on the suite's validation seeds (disjoint from
the test suites), writes ``RUN_DIR/selection.json`` and copies the best one to
``RUN_DIR/best_model.zip`` (+ sidecar). Best = highest mean path efficiency among the
candidates with no collisions and no more LoS events than the suite's reference on the same
seeds (NF; MVP on flow suites, ``training.suites.SUITE_REFERENCE``) (if none qualifies: the
fewest LoS, then the highest efficiency). A suite whose criterion is "los"
(``training.suites.SUITE_CRITERION``: where the reference has LoS to remove) ranks instead by
the fewest LoS among the collision-free candidates whose arrival rate is at least the
reference's less ``ARRIVAL_SLACK`` (so a policy cannot buy fewer LoS by sending flights out of
the airspace), then by path efficiency. Incomplete checkpoints (a zip
without metadata, left by a kill during a save of an older version) are skipped.

``--from-log`` scores the checkpoints from the run's own periodic evaluations
(``eval_log.jsonl``, written with ``--eval-suite SUITE``) instead of re-running them: the
evaluations are deterministic, so a checkpoint saved at the timesteps of an evaluation on
the same seeds scores the same. Checkpoints without such a record are skipped (say so).
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path
from typing import Any

from nfair_env.fileio import atomic_path, write_json_atomic

from .evaluate import evaluate_suite
from nfair_env.validation import InputError

from .models import embedded_meta, is_complete_model, read_sidecar, sidecar_path
from .safe_load import weights_path
from .checkpoints import list_checkpoints


#: "los" criterion: the arrival-rate shortfall against the reference a candidate may have.
ARRIVAL_SLACK = 0.02


#: Flow metrics kept beside the env's scores where a suite's episodes have them.
FLOW_SCORES = ("los_per_flight_hour", "arrival_share", "mean_extra_distance")


def _score(res: dict[str, Any]) -> dict[str, float]:
    s = res["summary"]
    out = {k: s[k]["mean"] for k in ("mean_path_efficiency", "los_count", "collisions", "arrival_rate")}
    out.update({k: s[k]["mean"] for k in FLOW_SCORES if isinstance(s.get(k), dict)})
    return out


def _los_arrival(r: dict[str, Any], flow: bool) -> tuple[float, float]:
    """(LoS, arrival) of a candidate: per flight hour and share of ended flights where ``flow``
    (every candidate has the flow metrics: scored by re-running), else the env's LoS count and
    arrival rate (scores read from a training log)."""
    if flow:
        return float(r["los_per_flight_hour"]), float(r.get("arrival_share") or 0.0)
    return float(r["los_count"]), float(r["arrival_rate"] or 0.0)


def _log_scores(run: Path, suite: str) -> dict[int, dict[str, float]]:
    """{timesteps: scores} of the run's evaluations on exactly ``suite``'s seeds."""
    from .curves import read_eval_log
    from .suites import get_suite

    seeds = [int(s) for e in get_suite(suite) for s in e.seeds]
    out = {}
    for rec in read_eval_log(run):
        if [int(s) for s in rec.get("seeds") or []] == seeds and rec.get("eval_suite", suite) == suite:
            out[int(rec["timesteps"])] = {k: rec["policy"][k] for k in
                                          ("mean_path_efficiency", "los_count", "collisions", "arrival_rate")}
    return out


def rank_candidates(rows: list[dict[str, Any]], ref: dict[str, Any],
                    criterion: str = "efficiency") -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(best, qualified) among the candidates' scores ``rows`` against the reference's ``ref``.

    "efficiency": qualified = no collisions and no more LoS events than the reference; best = the
    most path-efficient qualified one (if none qualifies: the one with the fewest LoS).
    "los": qualified = no collisions and an arrival share (flows; else arrival rate) at least the
    reference's less :data:`ARRIVAL_SLACK`; best = the fewest LoS per flight hour (flows; else
    LoS events), then the most path-efficient (if none qualifies: the same ranking over all).
    """
    if criterion == "los":
        flow = ref.get("los_per_flight_hour") is not None and all(
            r.get("los_per_flight_hour") is not None for r in rows)
        ref_arrival = _los_arrival(ref, flow)[1]
        ok = [r for r in rows if r["collisions"] == 0 and _los_arrival(r, flow)[1] >= ref_arrival - ARRIVAL_SLACK]
        best = min(ok or rows, key=lambda r: (_los_arrival(r, flow)[0], -(r["mean_path_efficiency"] or 0.0)))
        return best, ok
    if criterion != "efficiency":
        raise InputError("criterion", f"criterion must be 'efficiency' or 'los', got {criterion!r}")
    ok = [r for r in rows if r["collisions"] == 0 and r["los_count"] <= ref["los_count"]]
    pool = ok or sorted(rows, key=lambda r: r["los_count"])[:1]
    return max(pool, key=lambda r: (r["mean_path_efficiency"] or 0.0)), ok


def select_best(run_dir: str | Path, suite: str = "atc5-val", progress: bool = True,
                from_log: bool = False, trust_code: bool = False) -> dict[str, Any]:
    """Evaluate a run's checkpoints and final model on ``suite`` (or read their evaluations from
    the run's ``eval_log.jsonl``, ``from_log``); copy the best to best_model.zip (with its
    safetensors weights, if any). Models load safely (``trust_code``: :func:`training.models.load_policy`'s)."""
    run = Path(run_dir)
    if not run.is_dir():
        raise InputError("run", f"{run}: not a run directory")
    cands = [p for _, p in list_checkpoints(run)]
    final = run / "model.zip"
    if final.exists():
        if is_complete_model(final):
            cands.append(final)
        else:
            warnings.warn(f"{final}: incomplete or unreadable model, skipped", stacklevel=2)
    if not cands:
        raise InputError("run", f"{run}: no complete checkpoints or model.zip to select from")
    from .suites import SUITE_CRITERION, SUITE_REFERENCE

    ref_name = SUITE_REFERENCE.get(suite, "nf")
    nf = _score(evaluate_suite(ref_name, suite, progress=progress))
    rows: list[dict[str, Any]] = []
    logged = _log_scores(run, suite) if from_log else {}
    for c in cands:  # a handful of checkpoints
        if from_log:
            n = int(read_sidecar(c, warn=False).get("num_timesteps", -1))
            if n not in logged:
                warnings.warn(f"{c}: no evaluation on {suite} at {n} timesteps in eval_log.jsonl, skipped",
                              stacklevel=2)
                continue
            rows.append({"model": str(c.relative_to(run)), **logged[n]})
            continue
        rows.append({"model": str(c.relative_to(run)),
                     **_score(evaluate_suite(str(c), suite, progress=progress, trust_code=trust_code))})
    if not rows:
        raise InputError("run", f"{run}: no checkpoint has an evaluation on {suite} in eval_log.jsonl "
                                "(train with --eval-suite, or select without --from-log)")
    criterion = SUITE_CRITERION.get(suite, "efficiency")
    best, ok = rank_candidates(rows, nf, criterion)
    src = run / best["model"]
    meta = read_sidecar(src, warn=False)
    # the zip holds its metadata, so best_model.zip is complete the moment it appears
    best_weights = weights_path(run / "best_model.zip")
    if best_weights.exists():  # a previous selection's weights: gone before the new zip appears
        best_weights.unlink()
    with atomic_path(run / "best_model.zip", suffix=".tmp.zip") as tmp:
        shutil.copyfile(src, tmp)
    if weights_path(src).is_file():
        with atomic_path(best_weights, suffix=".tmp.safetensors") as tmp:
            shutil.copyfile(weights_path(src), tmp)
    if embedded_meta(src) is None:  # an older zip: its sidecar is the only copy
        with atomic_path(sidecar_path(run / "best_model.zip")) as tmp:
            shutil.copyfile(sidecar_path(src), tmp)
    else:
        write_json_atomic(sidecar_path(run / "best_model.zip"), meta, indent=2)
    out = {"suite": suite, "nf": nf, "reference": ref_name, "candidates": rows, "best": best, "qualified": bool(ok),
           "criterion": criterion,
           "from_log": from_log}
    write_json_atomic(run / "selection.json", out)
    return out
