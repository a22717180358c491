"""A run's checkpoints: listing them, saving one, resuming from the latest, and SIGTERM as Ctrl-C.

Layout in a run directory ``out_dir``: ``checkpoints/step_<n>.zip`` (+ ``step_<n>.json``), ``n``
the timesteps trained on; with SAC's ``save_replay_buffer`` also
``checkpoints/replay_buffer_<n>.pkl`` (the latest only, written before its checkpoint); the
final ``model.zip``. Every file is written atomically (:func:`training.models.save_model`).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import threading
import warnings
from pathlib import Path
from typing import Any, Iterator

from nfair_env.fileio import atomic_path, fsync_file
from nfair_env.validation import InputError

from .models import is_complete_model, read_sidecar, save_model

CKPT_RE = re.compile(r"^step_(\d+)\.zip$")
#: Metadata a checkpoint must hold to be resumed from.
RESUME_KEYS = (
    "algo",
    "residual",
    "env_kwargs",
    "n_envs",
    "seed",
    "algo_kwargs",
    "policy_kwargs",
    "scale",
    "obs_includes_nf_action",
    "safety_sep",
    "reference",
    "scenario",
)


def list_checkpoints(out_dir: str | os.PathLike, warn: bool = True) -> list[tuple[int, Path]]:
    """(timesteps, path) of the complete checkpoints in ``out_dir/checkpoints``, oldest first.

    Complete: a readable zip with its metadata (inside the zip or in the sidecar). Others
    (a kill during a save by an older version, a truncated file) are skipped, with a warning.
    """
    d = Path(out_dir) / "checkpoints"
    if not d.is_dir():
        return []
    found = []
    for p in d.iterdir():
        m = CKPT_RE.match(p.name)
        if not m:
            continue
        if is_complete_model(p):
            found.append((int(m.group(1)), p))
        elif warn:
            warnings.warn(f"{p}: incomplete checkpoint (no metadata or unreadable zip), skipped", stacklevel=2)
    return sorted(found)


def latest_saved(out_dir: Path) -> Path | None:
    """The complete checkpoint (or final model) with the most timesteps, or None."""
    cands = [(n, p) for n, p in list_checkpoints(out_dir)]
    final = out_dir / "model.zip"
    if final.is_file():
        if is_complete_model(final):
            cands.append((int(read_sidecar(final, warn=False).get("num_timesteps", 0)), final))
        else:
            warnings.warn(f"{final}: incomplete or unreadable model, skipped for --resume", stacklevel=2)
    return max(cands, key=lambda c: c[0])[1] if cands else None


def remove_stale_temporaries(out_dir: Path) -> None:
    """Delete the temporary files of saves killed half-way (``.<name>.<random>.tmp*``)."""
    for d in (out_dir, out_dir / "checkpoints"):
        if d.is_dir():
            for p in d.iterdir():
                if p.name.startswith((".model.", ".step_", ".replay_buffer", ".best_model.")) and ".tmp" in p.name:
                    with contextlib.suppress(OSError):
                        p.unlink()


def replay_buffer_path(ckpt_dir: Path, timesteps: int) -> Path:
    """``ckpt_dir/replay_buffer_<timesteps>.pkl``: the SAC replay buffer saved with that checkpoint."""
    return ckpt_dir / f"replay_buffer_{int(timesteps)}.pkl"


def resume_meta(start_from: Path, given: dict[str, Any]) -> dict[str, Any]:
    """The stored settings of the checkpoint ``start_from``, checked to be complete.

    ``given``: the caller's settings that the stored ones override (a warning lists those
    that differ).

    Raises:
        InputError: (``resume``) the metadata lacks a :data:`RESUME_KEYS` entry.
    """
    meta = read_sidecar(start_from)
    missing = [k for k in RESUME_KEYS if k not in meta]
    if missing:
        raise InputError(
            "resume",
            f"resume: {start_from} has incomplete metadata (missing {missing}); "
            "move it away to resume from an earlier checkpoint",
        )
    diffs = [
        f"{k}: stored {meta.get(k)!r}, given {v!r}"
        for k, v in given.items()
        if k in meta and v is not None and meta.get(k) != v
    ]
    if diffs:
        warnings.warn(
            "resume: using the run's stored settings; differing arguments ignored: " + "; ".join(diffs), stacklevel=4
        )
    return meta


def save_checkpoint(model: Any, ckpt_dir: Path, meta: dict[str, Any], trained: int, replay_buffer: bool) -> Path:
    """Checkpoint ``model`` as trained on ``trained`` timesteps: ``ckpt_dir/step_<trained>.zip``.

    With ``replay_buffer`` (SAC) the buffer goes first, under its step's name, so that a visible
    checkpoint always has its buffer; the older buffers are then deleted (they are large).
    """
    n = int(trained)
    rb = replay_buffer_path(ckpt_dir, n)
    if replay_buffer:
        with atomic_path(rb, suffix=".tmp.pkl") as tmp:
            model.save_replay_buffer(str(tmp))
            fsync_file(tmp)
    p = save_model(model, ckpt_dir / f"step_{n}.zip", meta, num_timesteps=n)
    if replay_buffer:
        for old in ckpt_dir.glob("replay_buffer*.pkl"):
            if old != rb:
                with contextlib.suppress(OSError):
                    old.unlink()
    return p


def load_replay_buffer(model: Any, ckpt_dir: Path, start_from: Path) -> None:
    """SAC resume: load the replay buffer saved with the checkpoint (else the legacy
    ``replay_buffer.pkl``, else none: the buffer restarts empty, with a warning)."""
    rb = replay_buffer_path(ckpt_dir, model.num_timesteps)
    legacy = ckpt_dir / "replay_buffer.pkl"
    if rb.is_file():
        model.load_replay_buffer(str(rb))
    elif legacy.is_file():
        warnings.warn(
            f"resume: no replay buffer saved with {start_from.name}; loading {legacy.name}, which may be from "
            "another step",
            stacklevel=3,
        )
        model.load_replay_buffer(str(legacy))
    else:
        warnings.warn("resume: no saved replay buffer; SAC restarts with an empty buffer", stacklevel=3)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """While active, SIGTERM (what ``timeout``, ``kill`` and schedulers send) raises
    KeyboardInterrupt like Ctrl-C, so the run saves a checkpoint. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
