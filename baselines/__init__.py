"""Reference policies: the seed paper's navigation-function controller and a direct-to-goal floor.

>>> from baselines import NFPolicy, NFOptions, DirectPolicy
>>> nf = NFPolicy()                                   # the paper's law as written
>>> nf_fwd = NFPolicy(NFOptions(law="forward"))       # docs/design/nf.md §9.1 forward-flight variant
>>> nf_ac = NFPolicy(NFOptions(law="aircraft"))       # the faithful law + the turn-to-descend rule
"""

from .adapter import act, policy_actions
from .base import EnvView, ObservingPolicy, Policy
from .direct import DirectPolicy
from .nf import NFControls, NFFrame, NFOptions, NFParams, NFPolicy, Potential, nf_controls, potential

__all__ = ["DirectPolicy", "EnvView", "NFControls", "NFFrame", "NFOptions", "NFParams", "NFPolicy", "ObservingPolicy",
           "Policy", "Potential", "act", "nf_controls", "policy_actions", "potential"]
