"""The framework-free batched simulator (B copies x N aircraft): no PettingZoo, no Gymnasium.

See ARCHITECTURE §6: every public API (the PettingZoo env, ``nfair_env.vector_env``, the SB3
VecEnv) is a view of :class:`Simulator`.
"""

from .state import BatchLimits, ScenarioBatch, Traffic

__all__ = ["BatchLimits", "ScenarioBatch", "Traffic"]
