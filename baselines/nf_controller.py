"""Compatibility shim: the NF control law, frame and policy now live in :mod:`baselines.nf`.

Re-exports :class:`~baselines.nf.options.NFOptions`, :class:`~baselines.nf.law.NFControls`,
:func:`~baselines.nf.law.nf_controls`, :class:`~baselines.nf.frame.NFFrame`,
:class:`~baselines.nf.policy.NFPolicy`, :class:`~baselines.nf.policy.NFStats` and the constants,
so existing imports keep working.
"""

from .nf.frame import NFFrame
from .nf.law import NFControls, nf_controls
from .nf.options import BLENDS, COLLIDED_MODES, FALLBACKS, FORWARD_OMEGA_MAX, LAWS, NORMALISED_DESIRED_SPEED, NFOptions
from .nf.policy import NFPolicy, NFStats

__all__ = [
    "NFOptions", "NFControls", "NFFrame", "NFPolicy", "NFStats", "nf_controls", "LAWS", "BLENDS", "FALLBACKS",
    "COLLIDED_MODES", "FORWARD_OMEGA_MAX", "NORMALISED_DESIRED_SPEED",
]
