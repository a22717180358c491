"""Re-run committed learned-model scores through the safe loader and compare them with the committed ones.

Each item ``SUITE/NAME=MODEL`` evaluates MODEL (loaded with :func:`training.models.load_policy`,
nothing unpickled) on SUITE and compares every episode's metrics, and the summary, with
``models/scoreboard/SUITE/NAME/results.json``. Prints one row per item: identical or the first
difference.

    python benchmarks/check_committed_scores.py atc10/schedule-mvp-s1=models/learned/schedule_mvp_s1/best_model.zip
    python benchmarks/check_committed_scores.py atc5/mvp=mvp atc5/nf=nf   # reference rows, by name
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from training.evaluate import evaluate_suite  # noqa: E402

IGNORED = ("wall_s",)  # timings differ run to run


def _strip(ep: dict) -> dict:
    return {k: v for k, v in ep.items() if k not in IGNORED}


def first_difference(new: dict, old: dict) -> str | None:
    """None when every episode's metrics and the summary agree exactly, else what differs first."""
    if len(new["episodes"]) != len(old["episodes"]):
        return f"{len(new['episodes'])} episodes vs {len(old['episodes'])}"
    for a, b in zip(new["episodes"], old["episodes"]):
        a, b = _strip(a), _strip(b)
        if a != b:
            keys = sorted(k for k in set(a["metrics"]) | set(b["metrics"])
                          if a["metrics"].get(k) != b["metrics"].get(k))
            return f"seed {a['seed']} ({a.get('scenario')}): {keys[:4]}"
    if json.dumps(new["summary"], sort_keys=True) != json.dumps(old["summary"], sort_keys=True):
        return "summary"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("items", nargs="+", help="SUITE/NAME=MODEL")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    bad = 0
    print("| suite | row | model | episodes | result | wall s |\n|---|---|---|---|---|---|")
    for item in args.items:
        where, model = item.split("=", 1)
        suite, name = where.split("/", 1)
        old = json.loads((ROOT / "models" / "scoreboard" / suite / name / "results.json").read_text())
        t0 = time.perf_counter()
        from baselines.registry import REFERENCE_POLICIES

        spec = model if model in REFERENCE_POLICIES else str(ROOT / model)  # a reference resolver by name
        new = evaluate_suite(spec, suite, progress=False)
        diff = first_difference(new, old)
        bad += diff is not None
        print(f"| {suite} | {name} | `{model}` | {len(new['episodes'])} | {'identical' if diff is None else diff} | "
              f"{time.perf_counter() - t0:.0f} |", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
