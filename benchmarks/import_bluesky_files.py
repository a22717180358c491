"""Try :func:`nfair_env.scenarios.from_bluesky` on every ``.scn`` file of a folder.

Prints how many import and how many fail, the failures grouped by reason (the error
message with its file, line number and quoted values blanked out), with the count and
one example file per group, and the warnings the imported files raised, grouped the same
way. It reads the folder given as argument (for example a checkout of BlueSky's
``scenario/`` folder); nothing is copied.

Usage::

    python benchmarks/import_bluesky_files.py FOLDER [--route-length NM] [--use-types] [--list]

``--route-length``: pass ``route_length`` (NM) to ``from_bluesky`` (older versions needed
it for aircraft without a destination). ``--list``: also print every file and its outcome.
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from nfair_env.scenarios import from_bluesky
from nfair_env.units import NM

_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_NUMBER = re.compile(r"(?<![A-Za-z])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def reason_key(msg: str, path: Path) -> str:
    """An error or warning message with its file, line numbers and values blanked out."""
    text = msg.replace(str(path), "FILE").split("\n", 1)[0]
    text = _QUOTED.sub("'…'", text)
    text = _NUMBER.sub("N", text)
    text = re.sub(r"\((?:line N(?:, )?)+\)", "(line N)", text)
    return text[:160]


def try_all(folder: Path, route_length: float | None, use_types: bool):
    """Import every .scn below ``folder``; returns (outcomes, warning counts)."""
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() == ".scn")
    outcomes: list[tuple[Path, str | None]] = []
    warned: Counter[str] = Counter()
    for p in files:
        kw = {"use_types": use_types}
        if route_length is not None:
            kw["route_length"] = route_length
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                from_bluesky(p, **kw)
                outcomes.append((p, None))
            except ValueError as exc:
                outcomes.append((p, reason_key(str(exc), p)))
        if outcomes[-1][1] is None:
            for w in caught:
                for part in str(w.message).split("; "):
                    warned[reason_key(part, p).split(": ", 1)[-1][:90]] += 1
    return outcomes, warned


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="folder searched recursively for .scn files")
    ap.add_argument("--route-length", type=float, default=None, help="route_length in NM (default: not passed)")
    ap.add_argument("--use-types", action="store_true", help="pass use_types=True (needs openap)")
    ap.add_argument("--list", action="store_true", help="print every file and its outcome")
    args = ap.parse_args(argv)
    if not args.folder.is_dir():
        ap.error(f"{args.folder} is not a folder")
    rl = None if args.route_length is None else args.route_length * NM
    outcomes, warned = try_all(args.folder, rl, args.use_types)
    ok = [p for p, r in outcomes if r is None]
    groups: dict[str, list[Path]] = defaultdict(list)
    for p, r in outcomes:
        if r is not None:
            groups[r].append(p)
    print(f"{len(outcomes)} .scn files under {args.folder}: {len(ok)} imported, {len(outcomes) - len(ok)} failed\n")
    if groups:
        print("| files | reason (FILE, N, '…' blanked) | example |")
        print("|---:|---|---|")
        for r, ps in sorted(groups.items(), key=lambda kv: (-len(kv[1]), kv[0])):
            print(f"| {len(ps)} | {r.replace('|', '/')} | {ps[0].relative_to(args.folder)} |")
    if warned:
        print("\nwarnings raised by the imported files:\n")
        print("| times | warning |")
        print("|---:|---|")
        for w, c in warned.most_common():
            print(f"| {c} | {w.replace('|', '/')} |")
    if args.list:
        print()
        for p, r in outcomes:
            print(f"{p.relative_to(args.folder)}: {'imported' if r is None else r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
