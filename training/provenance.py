"""What made a result: the model's weights hash, the nfair version and the git commit.

Every ``results.json`` that ``nfair evaluate`` writes holds ``provenance(policy)``::

    {"model_sha256": "9f2c...",   # SHA-256 of the weights (training.safe_load.weights_sha256); None for built-ins
     "nfair_version": "0.1.0",
     "git_commit": "1da70c2...+dirty"}   # None outside a git checkout
"""

from __future__ import annotations

import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def nfair_version() -> str:
    """The installed nfair version (``nfair_env.__version__``)."""
    import nfair_env

    return str(nfair_env.__version__)


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """HEAD of the git checkout nfair runs from (``+dirty`` when tracked files differ), None outside one."""
    if not (ROOT / ".git").exists():
        return None
    try:
        def run(*a: str) -> str:
            return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, check=True,
                                  timeout=10).stdout.strip()

        head = run("rev-parse", "HEAD")
        return head + ("+dirty" if run("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(policy: Any) -> dict[str, Any]:
    """{"model_sha256", "nfair_version", "git_commit"} of a result made by ``policy``."""
    return {"model_sha256": getattr(policy, "weights_sha256", None), "nfair_version": nfair_version(),
            "git_commit": git_commit()}


def short_hash(result: dict[str, Any]) -> str | None:
    """The first 12 hex digits of a result's model hash (None without one)."""
    sha = (result.get("provenance") or {}).get("model_sha256")
    return sha[:12] if isinstance(sha, str) else None
