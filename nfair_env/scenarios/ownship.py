"""``ownship_encounters``: one ownship (slot 0) and k intruders on collision courses with it (ATC units).

Built for the single-agent ownship env (:mod:`nfair_env.ownship`): every intruder is placed
so that, with everyone flying straight at the desired speed, its closest point of approach
(CPA) with the ownship comes at a drawn time ``tcpa`` in [``tcpa_min``, ``tcpa_max``] s at a
drawn distance ``dcpa`` < ``dcpa_max`` x sep_h, from a drawn encounter angle: so the ownship
always has conflicts to resolve (its state-based detection with the default 300 s lookahead
sees every one of them before its tLOS).

Geometry (all aircraft level at FL300, speed V = u_desired = 230 m/s, route length L):

* the ownship flies from ``-L/2 e(h0)`` to ``+L/2 e(h0)`` through the origin, h0 ~ U(-pi, pi);
* intruder k: tcpa ~ U(tcpa_min, tcpa_max), relative track theta = +/- U(min_angle, 180 deg)
  (sign even odds), signed miss distance m ~ U(-dcpa_max, dcpa_max) sep_h. With
  v0 = V e(h0), v = V e(h0 + theta), v_rel = v - v0 and n the unit normal of v_rel, its CPA
  point is ``c = p0(tcpa) + m n`` and its start ``c - v tcpa``: then the relative position
  at t is ``m n + v_rel (t - tcpa)``, whose minimum over t is |m| at t = tcpa. Its goal is
  L/2 beyond c along its track;
* a draw is rejected (bounded: MAX_TRIES per intruder) when the intruder would start within
  ``min_start_sep`` normalised separations of the ownship or of an intruder already placed.
  The starts all lie within about V tcpa_max of the ownship's early route, so the defaults
  hold up to about 15 intruders (40 of 40 seeds placed 15; 19 fails for some seeds): for
  more, widen the tcpa range or lower ``min_start_sep``.

The workspace is a cylinder about the origin of radius L/2 + max(V tcpa_max, L/2) + sep_h +
10 NM (it holds every start and goal by construction), FL100-FL450.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..validation import InputError, require_array, require_int, require_real
from .base import MAX_AIRCRAFT, Scenario, Workspace
from .builder import build_scenario, check_overrides
from .defaults import ATC_CRUISE_Z, ATC_Z_MAX, ATC_Z_MIN, DEG, NM, frame_defaults

#: Bound on the draws per intruder.
MAX_TRIES = 200


def ownship_encounters(
    rng: np.random.Generator,
    n_intruders: int = 4,
    tcpa_min: float = 60.0,
    tcpa_max: float = 240.0,
    dcpa_max: float = 0.5,
    min_angle_deg: float = 30.0,
    route_nm: float = 80.0,
    min_start_sep: float = 2.0,
    **overrides: Any,
) -> Scenario:
    """The ownship (slot 0) and ``n_intruders`` intruders on collision courses with it (SI units).

    Args:
        rng: the env's generator (every draw comes from it).
        n_intruders: k in [1, MAX_AIRCRAFT - 1]; the scenario has k + 1 aircraft.
        tcpa_min, tcpa_max: range of the CPA times, s; 0 < tcpa_min <= tcpa_max and
            V tcpa_max < L - arrival radius (every CPA lies on the ownship's route).
        dcpa_max: bound on the CPA distance as a fraction of sep_h, in (0, 1]: |m| < dcpa_max sep_h.
        min_angle_deg: smallest |encounter angle| between the tracks, deg, in [1, 180)
            (small angles close slowly and rarely start separated).
        route_nm: the ownship's route length L, NM, in [20, 500].
        min_start_sep: normalised separation every start pair keeps, in [1, 100].
        overrides: other scenario fields (``sep_h``, ``max_steps``, ``limits``, ...; a
            ``limits.u_desired`` override must be one number: the geometry uses it).

    Raises:
        InputError: a bad option (naming it and its range), or no separated start for an
            intruder within MAX_TRIES draws.
    """
    check_overrides("ownship_encounters", overrides)
    if "units" in overrides:
        raise InputError("units", f"units is fixed to 'si' for ownship_encounters, got {overrides['units']!r}")
    k = require_int("n_intruders", n_intruders, min_value=1, max_value=MAX_AIRCRAFT - 1)
    tcpa_min = require_real("tcpa_min", tcpa_min, min_value=0.0, max_value=1e5, min_open=True)
    tcpa_max = require_real("tcpa_max", tcpa_max, min_value=tcpa_min, max_value=1e5)
    dcpa_max = require_real("dcpa_max", dcpa_max, min_value=0.0, max_value=1.0, min_open=True)
    min_angle = require_real("min_angle_deg", min_angle_deg, min_value=1.0, max_value=180.0, max_open=True) * DEG
    route = require_real("route_nm", route_nm, min_value=20.0, max_value=500.0) * NM
    min_start_sep = require_real("min_start_sep", min_start_sep, min_value=1.0, max_value=100.0)
    d = frame_defaults("si")
    n = k + 1
    sh = float(np.max(require_array("sep_h", overrides.get("sep_h", d["sep_h"]), (n,), min_value=1.0)))
    lim = overrides.get("limits")
    speed = d["limits"]["u_desired"]
    if isinstance(lim, dict) and "u_desired" in lim:
        speed = require_real("limits.u_desired", lim["u_desired"], min_value=1.0, max_value=1e4)
    arrival = float(overrides.get("arrival_radius", d["arrival_radius"]))
    if speed * tcpa_max >= route - arrival:
        raise InputError("tcpa_max", f"tcpa_max must keep every CPA on the ownship's route: u_desired * tcpa_max "
                                     f"= {speed * tcpa_max:.0f} m must be < route - arrival radius = "
                                     f"{route - arrival:.0f} m; lower tcpa_max or raise route_nm")

    z = ATC_CRUISE_Z
    h0 = rng.uniform(-np.pi, np.pi)
    e0 = np.array([np.cos(h0), np.sin(h0)])
    v0 = speed * e0
    start = np.zeros((n, 3))
    goal = np.zeros((n, 3))
    start[:, 2] = goal[:, 2] = z
    start[0, :2], goal[0, :2] = -0.5 * route * e0, 0.5 * route * e0
    min_d = min_start_sep * sh  # level pairs: normalised separation = horizontal distance / sep_h
    for i in range(1, n):  # sequential rejection sampling (setup only; bounded)
        for _ in range(MAX_TRIES):
            tcpa = rng.uniform(tcpa_min, tcpa_max)
            theta = rng.choice([-1.0, 1.0]) * rng.uniform(min_angle, np.pi)
            miss = rng.uniform(-dcpa_max, dcpa_max) * sh
            h = h0 + theta
            e = np.array([np.cos(h), np.sin(h)])
            v = speed * e
            vr = v - v0
            nrm = np.array([-vr[1], vr[0]]) / np.hypot(vr[0], vr[1])
            cpa = start[0, :2] + v0 * tcpa + miss * nrm
            s = cpa - v * tcpa
            if np.all(np.hypot(*(start[:i, :2] - s).T) >= min_d):
                start[i, :2], goal[i, :2] = s, cpa + 0.5 * route * e
                break
        else:
            raise InputError("n_intruders", f"could not start intruder {i} separated from the others in {MAX_TRIES} "
                                            "draws; lower n_intruders or min_start_sep, or widen the tcpa range")
    radius = 0.5 * route + max(speed * tcpa_max, 0.5 * route) + sh + 10 * NM
    ws = Workspace("cylinder", (0, 0, 0), radius, ATC_Z_MIN, ATC_Z_MAX)
    steps = int(2 * route / speed) + 600
    return build_scenario("ownship_encounters", start, goal, "si", ws, overrides.pop("max_steps", steps), **overrides)
