"""The framework-free batched simulator (B copies x N aircraft): no PettingZoo, no Gymnasium spaces.

See ARCHITECTURE §6: every public API (the PettingZoo env, ``nfair_env.vector_env``, the SB3
VecEnv) is a view of :class:`Simulator`.

Modules: :mod:`.state` (the batched records), :mod:`.kernels` (pairwise formulas, written
once), :mod:`.batch` (the Simulator and its step), :mod:`.view` (per-copy read-only views).
"""

from .batch import AUTORESET_MODES, OUTCOME_NAMES, Simulator, StepOutput
from .state import BatchLimits, ScenarioBatch, Traffic
from .view import CopyView

__all__ = ["AUTORESET_MODES", "BatchLimits", "CopyView", "OUTCOME_NAMES", "ScenarioBatch", "Simulator",
           "StepOutput", "Traffic"]
