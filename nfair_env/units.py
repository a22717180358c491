"""Unit conversion factors (to SI) and the paper's normalised frame.

The core is unit-agnostic: a scenario states all its numbers in one consistent system.
ATC scenarios use SI (m, s, rad); the paper scenario uses the paper's normalised frame
(workspace radius 1, desired speed 5e-4 per time unit, dt = 1).
"""

from __future__ import annotations

import math

NM = 1852.0  #: one nautical mile in metres
FT = 0.3048  #: one foot in metres
KT = NM / 3600.0  #: one knot in m/s
FPM = FT / 60.0  #: one foot per minute in m/s
DEG = math.pi / 180.0  #: one degree in radians
FL = 100.0 * FT  #: one flight level (100 ft) in metres

#: ICAO en-route separation minima (horizontal radius, vertical half-height), metres.
SEP_H_ENROUTE_M = 5.0 * NM
SEP_V_ENROUTE_M = 1000.0 * FT

#: The seed paper's normalised frame (section VI): desired speed per time unit (dt = 1).
PAPER_DESIRED_SPEED = 5e-4
