"""Modified Voltage Potential (MVP) conflict resolution, equivalent to BlueSky 1.1.1's.

MVP (Eby 1994; Hoekstra's BlueSky ``traffic/asas/mvp.py``) is the field's standard
state-based resolver. It sits on top of state-based detection (:func:`nfair_env.conflicts.detect`,
which agrees pair for pair with BlueSky's ``StateBased``). For every conflict pair, seen from
aircraft i (ownship) with intruder j, ``d = p_j - p_i``, ``v_rel = v_j - v_i``, the pair's zone
times the margins ``R = max(R_i, R_j) * margin_h``, ``H = max(H_i, H_j) * margin_v``, the
horizontal CPA ``tcpa`` and the time to loss of separation ``tLOS`` from detection::

    dist   = |d_h|                                (horizontal distance now)
    c      = d_h + v_rel,h * tcpa,  |c| = d_cpa   (horizontal CPA vector and distance)
    i_H    = R - |c|                              (horizontal intrusion, before the exception)
    head-on exception: |c| <= 10 m  ->  |c| := 10 m, c := 10 m * (d_y, -d_x) / dist
    if R < dist and |c| < dist:                   (intruder outside the zone: BlueSky's "erratum")
        e    = cos(asin(R / dist) - asin(|c| / dist))
        dv_h = (R / e - |c|) * c / (|tcpa| |c|)
    else:
        dv_h = i_H * c / (|tcpa| |c|)
    vertical, level pair (v_rel,z == 0):  i_V = H - |d_z|,  t_V = tLOS
    otherwise:                            i_V = H,          t_V = |d_z / v_rel,z|
    if t_V > lookahead:                   i_V = H,          t_V = tLOS
    dv_z   = i_V / t_V * (-sign(v_rel,z))   (level pair: + i_V / t_V, both aircraft alike)

Aircraft i then changes its velocity by ``-sum_j (dv_h, dv_z / 2)`` over its pairs (the
vertical part is shared between the two aircraft, the horizontal part is not: BlueSky's
cooperative default). ``method="horizontal"`` (BlueSky's default, ``RESO MVP``) commands the
new track and ground speed of ``v + dv`` and keeps the vertical speed; ``"3d"`` (``RMETHH
OFF``) commands all three components of ``v + dv``.

BlueSky's quirks are reproduced: both aircraft of a level pair get the same vertical dv, the
denominator uses ``|tcpa|`` (pairs past CPA while in LoS), ``tLOS < 0`` for a level pair
already in LoS flips the vertical sign, and dv grows without bound as ``|tcpa| -> 0``. The one
deviation: where BlueSky divides by exactly zero (``tcpa = 0``, ``t_V = 0``, ``dist = 0``) the
time is floored at ``1e-9 * lookahead`` (sign kept) and a zero ``d_h`` is replaced by the x
axis, so dv stays finite.

:class:`MVPPolicy` flies direct to the goal (:func:`baselines.direct.direct_guidance`) and,
while an aircraft is under resolution, the MVP command through the env's action map, with
BlueSky's ``resumenav`` logic for when to stop (see the class docstring). It is batched:
``controls(traffic, scenarios) -> (B, N, 3)`` over B copies, pairs only within a copy.
"""

from nfair_env.sim.kernels import BOUNDARY_TOL, on_vertical_boundary

from .policy import BOUNCE_ANGLE, MVPOptions, MVPPolicy, MVPStats
from .resolve import (
    HEAD_ON_DCPA_M,
    METHODS,
    MVPResolution,
    asas_altitude,
    mvp_pair_dv,
    resolve,
    split_level_pairs,
)

__all__ = [
    "MVPResolution",
    "MVPOptions",
    "MVPPolicy",
    "MVPStats",
    "resolve",
    "mvp_pair_dv",
    "METHODS",
    "HEAD_ON_DCPA_M",
    "BOUNCE_ANGLE",
    "BOUNDARY_TOL",
    "asas_altitude",
    "on_vertical_boundary",
    "split_level_pairs",
]
