"""Point every citation of the design notes kept outside the repository at the docs pages inside it.

Code comments, docstrings and docs pages once cited ``NF_SPEC §4.8``, ``ARCHITECTURE §6`` and
``PEERS.md``: documents that were never part of the repository. Their content now lives, in the
project's own words and with the same section numbers, in

* ``docs/design/nf.md`` (the NF law as implemented),
* ``docs/design/architecture.md`` (the architecture),
* ``docs/design/peers.md`` (the peers' measured facts).

This script rewrites the citations in place; it is idempotent, so it can be re-run after merging
other branches. Python files get the plain path (``docs/design/nf.md §4.8``); markdown pages under
``docs/`` get a relative link. Bare ``§4.8`` in ``baselines/nf/`` needs no rewrite: each of those
modules names ``docs/design/nf.md`` in its docstring, and its section numbers are that page's.

Usage::

    python tools/fix_spec_refs.py            # rewrite, list the files changed
    python tools/fix_spec_refs.py --check    # exit 1 if any citation is left (no writes)

Lines that a rewrite makes longer than the line limit are listed, to be wrapped by hand.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINE_LIMIT = 120
PY_DIRS = ["nfair_env", "baselines", "training", "tests", "tests_rllib", "tests_agilerl", "benchmarks", "examples"]
MD_FILES = ["README.md", "CONTRIBUTING.md", "CHANGELOG.md"]
PAGES = {"NF_SPEC": "docs/design/nf.md", "ARCHITECTURE": "docs/design/architecture.md", "PEERS": "docs/design/peers.md"}
#: Anything still matching this after a rewrite is a citation of a document outside the repository.
LEFT = re.compile(r"\b(NF_SPEC|ARCHITECTURE(?:\.md)?\s*§|PEERS\.md)")

#: Python sources: phrasings first (whole phrases that read badly with a path), then the general forms.
PY_RULES: list[tuple[str, str]] = [
    (
        r"Implements NF_SPEC §2 and §3 \(the spec lives in the design notes, not in this package\):",
        "Implements docs/design/nf.md §2 and §3:",
    ),
    (r"NF_SPEC's u_max guard", "the u_max guard of docs/design/nf.md §4.7"),
    (
        r"real encounters are never exact\. NF_SPEC's own head-on test uses 1%\.",
        "real encounters are never exact.\n#: The prototype's own head-on test (docs/design/nf.md §9) uses 1%.",
    ),
    (r"NF_SPEC's own head-on test", "the prototype's own head-on test (docs/design/nf.md §9)"),
    (
        r"goal coordinates are NF_SPEC's reconstruction",
        "goal coordinates are our reconstruction (docs/design/nf.md §8)",
    ),
    (r"used by the NF_SPEC prototype", "used by the prototype of docs/design/nf.md §9"),
    (r"NF_SPEC (§[0-9][0-9.]*)'s", r"docs/design/nf.md \1's"),
    (r"\bNF_SPEC\.md\b", "docs/design/nf.md"),
    (r"\bNF_SPEC\b", "docs/design/nf.md"),
    (r"\bARCHITECTURE(?:\.md)? (§[0-9])", r"docs/design/architecture.md \1"),
    (r"PEERS\.md's BlueSky (detection )?timings", r"the BlueSky \1timings of docs/design/peers.md"),
    (r"\bPEERS\.md\b", "docs/design/peers.md"),
]


def md_rules(page: Path) -> list[tuple[str, str]]:
    """Markdown pages: relative links to the design pages, from ``page``'s folder."""
    rel = {k: os.path.relpath(ROOT / v, page.parent).replace(os.sep, "/") for k, v in PAGES.items()}
    nf, arch, peers = rel["NF_SPEC"], rel["ARCHITECTURE"], rel["PEERS"]
    return [
        (r"NF_SPEC's guards", f"the guards of [the NF law]({nf})"),
        (r"NF_SPEC (§[0-9][0-9.]*)'s", rf"[the NF law \1]({nf})'s"),
        (r"NF_SPEC (§[0-9][0-9.]*)", rf"[the NF law \1]({nf})"),
        (r"\bNF_SPEC(?:\.md)?\b", f"[the NF law]({nf})"),
        (r"\bARCHITECTURE(?:\.md)? (§[0-9][0-9.]*)", rf"[architecture \1]({arch})"),
        (r"\bPEERS\.md\b", f"[peers]({peers})"),
    ]


def rewrite(text: str, rules: list[tuple[str, str]]) -> str:
    for pattern, repl in rules:
        text = re.sub(pattern, repl, text)
    return text


def targets() -> list[Path]:
    files = [p for d in PY_DIRS if (ROOT / d).is_dir() for p in sorted((ROOT / d).rglob("*.py"))]
    files += [ROOT / f for f in MD_FILES if (ROOT / f).is_file()]
    for p in sorted((ROOT / "docs").rglob("*.md")):
        rel = p.relative_to(ROOT / "docs").parts
        if rel[0] in ("_build", "_generated") or rel[0] == "design":
            continue  # the design pages are the targets themselves
        files.append(p)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="only report; exit 1 if a citation is left")
    args = ap.parse_args(argv)
    changed, left, long_lines = [], [], []
    for path in targets():
        old = path.read_text(encoding="utf-8")
        new = rewrite(old, PY_RULES if path.suffix == ".py" else md_rules(path))
        rel = path.relative_to(ROOT)
        for n, line in enumerate(new.splitlines(), 1):
            if LEFT.search(line):
                left.append(f"{rel}:{n}: {line.strip()}")
        if new != old:
            changed.append(str(rel))
            old_lines = set(old.splitlines())
            if path.suffix == ".py":
                long_lines += [
                    f"{rel}:{n}"
                    for n, line in enumerate(new.splitlines(), 1)
                    if len(line) > LINE_LIMIT and line not in old_lines
                ]
            if not args.check:
                path.write_text(new, encoding="utf-8")
    if args.check:
        for f in changed:
            print(f"would rewrite {f}")
        for item in left:
            print(f"left: {item}")
        return 1 if changed or left else 0
    for f in changed:
        print(f"rewrote {f}")
    for item in long_lines:
        print(f"longer than {LINE_LIMIT}: {item}")
    for item in left:
        print(f"left (rewrite by hand): {item}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
