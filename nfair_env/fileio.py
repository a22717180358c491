"""Atomic file writes: an interrupted run never leaves a truncated or half-written file."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

#: Test hook: called as ``hook(stage, final_path)`` with stage "before_replace" (the
#: temporary file is complete, the rename not done) and "after_replace" by every atomic
#: write. Crash tests use it to kill a process at exactly these moments.
_WRITE_HOOK: Callable[[str, Path], None] | None = None


def set_write_hook(hook: Callable[[str, Path], None] | None) -> Callable[[str, Path], None] | None:
    """Install ``hook`` (or None) for :func:`atomic_path`; returns the previous one (tests only)."""
    global _WRITE_HOOK
    old, _WRITE_HOOK = _WRITE_HOOK, hook
    return old


def _call_hook(stage: str, path: Path) -> None:
    if _WRITE_HOOK is not None:
        _WRITE_HOOK(stage, path)


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a written file's data to disk (before it is renamed into place)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` (``os.replace``).

    The folder is created if missing; on any exception the temporary file is removed and
    ``path`` is left as it was. The result gets mode 0644 (mkstemp's default is 0600).
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)
        _call_hook("before_replace", p)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _call_hook("after_replace", p)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (fsync'ed before the rename)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def json_default(o: Any) -> Any:
    """``json.dumps`` fallback for numpy scalars/arrays, tuples and sets."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set)):
        return list(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def write_json_atomic(path: str | os.PathLike, data: Any, indent: int = 1) -> Path:
    """JSON-dump ``data`` atomically (NaN/inf rejected: results stay strict JSON)."""
    return write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=False, default=json_default))
