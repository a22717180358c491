"""Model selection: score every checkpoint of a run on a validation suite, keep the best.

``nfair select RUN_DIR --suite atc5-val`` evaluates ``RUN_DIR/checkpoints/step_*.zip`` and
``RUN_DIR/model.zip`` with the env's scoring on the suite's validation seeds (disjoint from
the test suites), writes ``RUN_DIR/selection.json`` and copies the best one to
``RUN_DIR/best_model.zip`` (+ sidecar). Best = highest mean path efficiency among the
candidates with no collisions and no more LoS events than NF on the same seeds (if none
qualifies: the fewest LoS, then the highest efficiency). Incomplete checkpoints (a zip
without metadata, left by a kill during a save of an older version) are skipped.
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
from .train import list_checkpoints


def _score(res: dict[str, Any]) -> dict[str, float]:
    s = res["summary"]
    return {k: s[k]["mean"] for k in ("mean_path_efficiency", "los_count", "collisions", "arrival_rate")}


def select_best(run_dir: str | Path, suite: str = "atc5-val", progress: bool = True) -> dict[str, Any]:
    """Evaluate a run's checkpoints and final model on ``suite``; copy the best to best_model.zip."""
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
    nf = _score(evaluate_suite("nf", suite, progress=progress))
    rows = []
    for c in cands:  # a handful of checkpoints
        rows.append({"model": str(c.relative_to(run)), **_score(evaluate_suite(str(c), suite, progress=progress))})
    ok = [r for r in rows if r["collisions"] == 0 and r["los_count"] <= nf["los_count"]]
    pool = ok or sorted(rows, key=lambda r: r["los_count"])[:1]
    best = max(pool, key=lambda r: (r["mean_path_efficiency"] or 0.0))
    src = run / best["model"]
    meta = read_sidecar(src, warn=False)
    # the zip holds its metadata, so best_model.zip is complete the moment it appears
    with atomic_path(run / "best_model.zip", suffix=".tmp.zip") as tmp:
        shutil.copyfile(src, tmp)
    if embedded_meta(src) is None:  # an older zip: its sidecar is the only copy
        with atomic_path(sidecar_path(run / "best_model.zip")) as tmp:
            shutil.copyfile(sidecar_path(src), tmp)
    else:
        write_json_atomic(sidecar_path(run / "best_model.zip"), meta, indent=2)
    out = {"suite": suite, "nf": nf, "candidates": rows, "best": best, "qualified": bool(ok)}
    write_json_atomic(run / "selection.json", out)
    return out
