"""The framework-free batched simulator (B copies x N aircraft): no PettingZoo, no Gymnasium spaces.

See docs/design/architecture.md §6: every public API (the PettingZoo env, ``nfair_env.vector_env``, the SB3
VecEnv) is a view of :class:`Simulator`.

Modules: :mod:`.state` (the batched records), :mod:`.kernels` (pairwise formulas, written
once; imported by the scenario families too, so this package imports its other modules
lazily), :mod:`.batch` (the Simulator and its step), :mod:`.view` (per-copy read-only views),
:mod:`.scratch` (reusable work arrays).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "AUTORESET_MODES": ".batch", "OUTCOME_NAMES": ".batch", "Simulator": ".batch", "StepOutput": ".batch",
    "BatchLimits": ".state", "Picture": ".state", "ScenarioBatch": ".state", "Traffic": ".state", "CopyView": ".view",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
