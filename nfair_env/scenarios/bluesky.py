"""BlueSky scenario (``.scn``) interchange: export a Scenario, read the traffic subset back.

BlueSky (TU Delft's open ATM simulator) reads scenario files of stack commands, one per
line, each prefixed by its simulation time ``HH:MM:SS.hh>``. :func:`to_bluesky` writes an
nfair ATC-unit scenario as::

    00:00:00.00>CIRCLE NFAIRWS,lat,lon,radius_nm,top_ft,bottom_ft   the workspace cylinder
    00:00:00.00>AREA NFAIRWS          (only with area=True: BlueSky then deletes leavers)
    00:00:00.00>ZONER r_nm / ZONEDH dh_ft / DTLOOK t_s                 protected zone, lookahead
    00:00:00.00>CRE acid,type,lat,lon,hdg_deg,alt_ft,cas_kt           one per aircraft
    00:00:00.00>ADDWPT acid,lat,lon,alt_ft                            its goal, with altitude
    00:00:00.00>VNAV acid ON                                          follow the goal altitude
    HH:MM:SS.ss>CRE ... / ADDWPT ... / VNAV ...                       a timed entry (start_time > 0)

(plus per-aircraft ``ZONER r acid`` / ``ZONEDH dh acid`` lines where the zones differ
between aircraft) in BlueSky's units: NM, ft, kt (calibrated airspeed, BlueSky's CRE
speed; its knot is 0.514444 m/s), degrees true, lat/lon in decimal degrees.

Projection: nfair's plane (x east, y north, metres) is the local azimuthal equidistant
projection about a reference point (lat0, lon0) on a sphere of radius 6,371,000 m
(BlueSky's ``Rearth``, which its kinematics use): a point at planar distance rho and
bearing theta = atan2(x, y) from the origin is the point at great-circle distance rho and
initial bearing theta from the reference. Distances and bearings from the reference are
exact; other distances are stretched by at most the factor rho/(R sin(rho/R)) across the
line of sight, ~ 1 + rho^2 / (6 R^2) at a distance rho from the reference. Measured by
``benchmarks/bench_interchange.py`` over all pairs of 400 random points in a workspace
cylinder (planar vs great-circle distance on the sphere): max relative error 5.0e-5 for a
60 NM radius (circle_atc), 3.5e-4 for 160 NM (random_atc), 1.2e-3 for 300 NM; for pairs
<= 10 NM apart at most 0.84 m, 5.5 m and 22 m. BlueSky's conflict detection measures
distances on WGS'84 (``geo.qdrdist``), which differ from its own (and this) 6,371 km
sphere by about 0.1% (e.g. -0.1% at 52N, +0.1% at the equator; ~9 m at 5 NM), more than
the projection's error for workspaces up to ~150 NM. Headings are converted with the
projection's local Jacobian (central differences over +/-10 m), so a heading is the same
direction on the ground in both simulators (round-trip error ~1e-9 rad). Altitudes are z
(m); speeds are nfair's desired speed (TAS = ground speed, no wind) as CAS with the ISA
(:mod:`nfair_env.atmosphere`). Printed precision: 1e-9 deg (0.1 mm), 1e-4 ft, 1e-5 kt,
so a round trip reproduces positions to < 1e-4 m and speeds to < 1e-5 m/s.

:func:`from_bluesky` reads the subset of ``.scn`` that describes such traffic, in BlueSky's
own syntax (:mod:`nfair_env.scenarios.scn_syntax`: ``;``-separated commands, any
``H:MM:SS[.ss]`` time prefix, commas and/or blanks, arguments left out). ``docs/bluesky.md``
is the user's page; in short:

* ``CRE``/``CREATE acid,type,lat,lon[,hdg,alt,spd]`` (heading in deg true, a ``T`` suffix
  allowed; alt in ft or ``FLnnn``, >= 0; spd CAS in kt, or Mach if ``M``-prefixed or in
  (0.1, 1), > 0) -> start, heading and u_desired (= TAS at the start altitude). Left out:
  BlueSky's 0 deg and 0 ft; a speed left out is the generic jet's desired speed (BlueSky's
  0 kt does not fly), one warning. A CRE at t > 0 is a scheduled entry
  (``Scenario.start_time``).
* ``ADDWPT acid,lat,lon[,alt[,spd]]`` and ``DEST acid,lat,lon``: the goal is the DEST
  point if given, else the last waypoint; its altitude is the last altitude given along
  the route (or the start's). Goal heading: the bearing of the route's last leg. Without
  either, the aircraft flies straight ahead on its heading's great circle the workspace's
  diameter (or ``route_length``), one warning.
* ``ZONER r [acid ...]``, ``ZONEDH dh [acid ...]`` -> sep_h, sep_v (global defaults then
  per-aircraft values); ``DTLOOK t`` -> lookahead (one value: nfair's lookahead is global).
* The workspace: the area ``AREA`` names (a ``CIRCLE name,lat,lon,r[,top,bottom]``, a ``BOX``,
  a ``POLY``/``POLYALT``, or ``AREA lat,lon,lat,lon[,top,bottom]``), else the ``CIRCLE``
  named ``NFAIRWS`` (the exporter's); its centre is the projection's reference point
  (unless ``ref`` is given). A box or polygon becomes the cylinder about its centre that
  holds its edges (one warning). Without an area: ``ref``, else the mean start position,
  and a workspace holding the starts and destinations with a 10 NM margin. An area that
  does not hold the traffic is widened to hold it (one warning).
* Speeds outside the frame's (or, with ``use_types``, the type's) speed range: that
  aircraft gets the generic jet's envelope scaled to its speed (one warning); a type
  OpenAP lacks falls back to the generic jet (one warning).
* ``LNAV``/``VNAV`` (autopilot modes, implied by nfair's goal seeking) are accepted
  silently; ``IC`` without a file (BlueSky reloads the file there) ends the reading.

Errors (``ValueError`` naming the file, the line and the command): traffic from ``SYN``,
``MCRE``, ``CRECONFS``, ``PCALL``/``CALL``/``IC file``, ``TRAFGEN`` or a PCALL procedure
(``%0``); named positions, waypoints and airports (BlueSky's navigation database);
stationary aircraft (speed 0); negative altitudes; magnetic headings; positions beyond
``max_range`` (default 500 NM) from the reference, where the flat plane's error exceeds
:func:`stretch_bound` (0.35% at 500 NM); a malformed line; an unknown aircraft. Every
other command (display, simulation control, resolution settings, ...) is ignored with one
``UserWarning`` listing them with their line numbers; settings given at t > 0 and route
commands given after an aircraft's CRE are applied from the start (one warning).

``AREA`` is not written by default: in BlueSky 1.1.1 an AREA that names a CIRCLE raises at
the first simulation step (``shapes.Circle.checkInside`` passes the aircraft arrays to the
compiled scalar ``geo.kwikdist``: "SystemError: <built-in function kwikdist> returned a
result with an exception set"; seen with numpy 2.3.5 and 2.4.6). ``area=True`` writes it
for BlueSky versions without that bug. A timed scenario (``start_time``) is written with
each aircraft's lines at its entry time, in time order (BlueSky runs a file's lines in
order).

Not representable in nfair's Scenario and so not round-tripped: a goal heading other than
the last leg's bearing, intermediate waypoints (only the goal is kept), nfair-only fields
(dt, max_steps, target/arrival radii, sensing radius: the ATC defaults, or ``overrides``),
and, unless ``use_types=True``, the aircraft types' limits.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import cas2tas, mach2tas, tas2cas
from ..units import FT, NM
from .base import Scenario, Workspace
from .builder import build_scenario
from .defaults import ATC_Z_MAX, ATC_Z_MIN, frame_defaults
from .scn_syntax import Command, read_commands

#: BlueSky's constants (bluesky/tools/aero.py): its knot and earth radius.
BS_KT = 0.514444
R_EARTH = 6371000.0
#: Name of the workspace shape in exported files.
WORKSPACE_SHAPE = "NFAIRWS"
#: Default reference point (BlueSky's default CRE position, off the Dutch coast).
DEFAULT_REF = (52.0, 4.0)
_EPS = 10.0  # m, half-step of the heading conversion's central differences


@dataclass(frozen=True)
class Projection:
    """Local azimuthal equidistant projection about (lat0, lon0) on a sphere.

    Attributes:
        lat0, lon0: reference point, degrees. radius: sphere radius, m.
    """

    lat0: float = DEFAULT_REF[0]
    lon0: float = DEFAULT_REF[1]
    radius: float = R_EARTH

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat0) and -85.0 <= self.lat0 <= 85.0):
            raise ValueError(f"ref latitude must be in [-85, 85] deg, got {self.lat0!r}")
        if not (math.isfinite(self.lon0) and -180.0 <= self.lon0 <= 180.0):
            raise ValueError(f"ref longitude must be in [-180, 180] deg, got {self.lon0!r}")

    def to_latlon(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Plane (x east, y north; m, any shape) -> (lat, lon) degrees."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return _destination(np.radians(self.lat0), np.radians(self.lon0), np.arctan2(x, y),
                            np.hypot(x, y) / self.radius)

    def to_xy(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lat, lon) degrees (any shape) -> plane (x east, y north), m."""
        az, c = _azimuth_distance(np.radians(self.lat0), np.radians(self.lon0), np.radians(lat), np.radians(lon))
        rho = c * self.radius
        return rho * np.sin(az), rho * np.cos(az)

    def heading_to_true(self, x: np.ndarray, y: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """nfair heading phi (rad, from +x counter-clockwise) at (x, y) -> true heading, deg [0, 360)."""
        dx, dy = np.cos(phi), np.sin(phi)
        a = np.radians(self.to_latlon(x - _EPS * dx, y - _EPS * dy))
        b = np.radians(self.to_latlon(x + _EPS * dx, y + _EPS * dy))
        az_ab, _ = _azimuth_distance(a[0], a[1], b[0], b[1])  # azimuth at a
        az_ba, _ = _azimuth_distance(b[0], b[1], a[0], a[1])  # back azimuth at b
        # azimuth at the midpoint: the mean of the forward azimuths at a and at b (O(eps^2))
        fwd_b = az_ba + np.pi
        az = az_ab + 0.5 * (np.mod(fwd_b - az_ab + np.pi, 2 * np.pi) - np.pi)
        return np.degrees(az) % 360.0

    def heading_from_true(self, lat: np.ndarray, lon: np.ndarray, hdg_deg: np.ndarray) -> np.ndarray:
        """True heading (deg) at (lat, lon) -> nfair heading (rad, in (-pi, pi])."""
        la, lo = np.radians(lat), np.radians(lon)
        t = np.radians(hdg_deg)
        c = _EPS / self.radius
        xa, ya = self.to_xy(*_destination(la, lo, t + np.pi, c))  # same great circle, behind
        xb, yb = self.to_xy(*_destination(la, lo, t, c))  # ahead
        return np.arctan2(yb - ya, xb - xa)


def _destination(lat1, lon1, az, c):
    """Point at angular distance c (rad) and initial bearing az (rad) from (lat1, lon1) rad -> degrees."""
    s1, c1 = np.sin(lat1), np.cos(lat1)
    lat2 = np.arcsin(np.clip(s1 * np.cos(c) + c1 * np.sin(c) * np.cos(az), -1.0, 1.0))
    lon2 = lon1 + np.arctan2(np.sin(az) * np.sin(c) * c1, np.cos(c) - s1 * np.sin(lat2))
    lon_deg = (np.degrees(lon2) + 180.0) % 360.0 - 180.0
    return np.degrees(lat2), lon_deg


def _azimuth_distance(lat1, lon1, lat2, lon2):
    """Initial bearing (rad) and angular distance (rad) from point 1 to point 2 (all rad)."""
    dlon = lon2 - lon1
    c2 = np.cos(lat2)
    num_x = c2 * np.sin(dlon)
    num_y = np.cos(lat1) * np.sin(lat2) - np.sin(lat1) * c2 * np.cos(dlon)
    az = np.arctan2(num_x, num_y)
    cos_c = np.sin(lat1) * np.sin(lat2) + np.cos(lat1) * c2 * np.cos(dlon)
    return az, np.arctan2(np.hypot(num_x, num_y), cos_c)


# --- export ------------------------------------------------------------------------------

def _fmt_many(fmt: str, arr: np.ndarray) -> list[str]:
    return [fmt % v for v in arr.tolist()]


def _timestamp(t: float) -> str:
    """Seconds -> BlueSky's ``HH:MM:SS.ss>`` prefix (to the microsecond where needed)."""
    us = round(t * 1e6)
    h, rem = divmod(us, 3_600_000_000)
    m, rem = divmod(rem, 60_000_000)
    sec = f"{rem // 1_000_000:02d}.{rem % 1_000_000:06d}"
    sec = sec.removesuffix("0000")  # centiseconds suffice
    return f"{h:02d}:{m:02d}:{sec}>"


def to_bluesky(
    scenario: Scenario,
    path: str | os.PathLike | None = None,
    *,
    ref: tuple[float, float] = DEFAULT_REF,
    default_type: str = "A320",
    acid_prefix: str = "AC",
    area: bool = False,
) -> str:
    """Write ``scenario`` (ATC units, a cylinder workspace) as a BlueSky ``.scn`` text.

    Args:
        scenario: the traffic. Must have units "si" and a cylinder workspace.
        path: file to write (atomically); None: only return the text.
        ref: (lat, lon) degrees of nfair's origin (the projection's reference point).
        default_type: BlueSky type for aircraft without ``aircraft_type`` (nfair's generic
            jet is A320-like).
        acid_prefix: callsigns are ``prefix + index`` (zero-padded, index = aircraft order).
        area: also write ``AREA NFAIRWS`` (BlueSky deletes aircraft leaving the workspace, as
            nfair terminates them); off by default because of BlueSky 1.1.1's AREA-CIRCLE
            bug (module docstring).

    Returns:
        The file's text.

    The workspace's CIRCLE is centred on the projection of the workspace centre; since
    :func:`from_bluesky` takes that centre as its reference point, a scenario whose
    workspace is not centred on the origin reads back translated by the centre's offset
    (pass ``ref`` to keep the origin). nfair's families all centre it on the origin.

    Raises:
        ValueError: normalised units, a sphere workspace or a bad ``acid_prefix``.
    """
    sc = scenario
    if sc.units != "si":
        raise ValueError("export-bluesky needs an ATC-unit scenario (units 'si'); BlueSky flies real units")
    ws = sc.workspace
    if ws.shape != "cylinder":
        raise ValueError("export-bluesky needs a cylinder workspace (BlueSky areas are CIRCLE + altitude band)")
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", acid_prefix):
        raise ValueError(f"acid_prefix must be letters/digits starting with a letter, got {acid_prefix!r}")
    proj = Projection(float(ref[0]), float(ref[1]))
    n = sc.n_aircraft
    width = max(3, len(str(n - 1)))
    acid = [f"{acid_prefix.upper()}{i:0{width}d}" for i in range(n)]
    types = [t or default_type.upper() for t in (sc.aircraft_type or (None,) * n)]
    lat, lon = proj.to_latlon(sc.start_pos[:, 0], sc.start_pos[:, 1])
    glat, glon = proj.to_latlon(sc.goal_pos[:, 0], sc.goal_pos[:, 1])
    hdg = proj.heading_to_true(sc.start_pos[:, 0], sc.start_pos[:, 1], sc.start_heading)
    cas_kt = tas2cas(sc.limits.u_desired, sc.start_pos[:, 2]) / BS_KT
    alt_ft = sc.start_pos[:, 2] / FT
    galt_ft = sc.goal_pos[:, 2] / FT
    clat, clon = proj.to_latlon(ws.center[0], ws.center[1])
    t0 = "00:00:00.00>"
    out = [
        f"# nfair scenario {sc.name!r}: {n} aircraft, exported by nfair export-bluesky",
        f"# projection: azimuthal equidistant about {proj.lat0:.8f}, {proj.lon0:.8f} on a sphere of "
        f"radius {proj.radius:.0f} m (x east, y north)",
        "# speeds: CAS [kt] of nfair's desired speed (TAS, ISA, no wind); altitudes [ft]",
        f"{t0}CIRCLE {WORKSPACE_SHAPE},{float(clat):.8f},{float(clon):.8f},{ws.radius / NM:.6f},"
        f"{ws.z_max / FT:.3f},{ws.z_min / FT:.3f}",
    ]
    if area:
        out.append(f"{t0}AREA {WORKSPACE_SHAPE}")
    sep_h_nm, sep_v_ft = sc.sep_h / NM, sc.sep_v / FT
    out.append(f"{t0}ZONER {sep_h_nm[0]:.6f}")
    out.append(f"{t0}ZONEDH {sep_v_ft[0]:.4f}")
    out.append(f"{t0}DTLOOK {sc.lookahead:.4f}")
    start_time = getattr(sc, "start_time", None)
    times = np.zeros(n) if start_time is None else np.asarray(start_time, dtype=np.float64)
    cols = zip(acid, types, _fmt_many("%.9f", lat), _fmt_many("%.9f", lon), _fmt_many("%.7f", hdg),
               _fmt_many("%.4f", alt_ft), _fmt_many("%.5f", cas_kt), _fmt_many("%.9f", glat),
               _fmt_many("%.9f", glon), _fmt_many("%.4f", galt_ft))
    rows = list(cols)
    zone_h = sep_h_nm != sep_h_nm[0]
    zone_v = sep_v_ft != sep_v_ft[0]
    # BlueSky runs a file's lines in order: aircraft by entry time (stable: index order at ties)
    for i in np.argsort(times, kind="stable").tolist():
        a, t, la, lo, h, al, v, gla, glo, gal = rows[i]
        ts = _timestamp(float(times[i]))
        out.append(f"{ts}CRE {a},{t},{la},{lo},{h},{al},{v}")
        out.append(f"{ts}ADDWPT {a},{gla},{glo},{gal}")
        out.append(f"{ts}VNAV {a} ON")
        if zone_h[i]:
            out.append(f"{ts}ZONER {sep_h_nm[i]:.6f} {a}")
        if zone_v[i]:
            out.append(f"{ts}ZONEDH {sep_v_ft[i]:.4f} {a}")
    text = "\n".join(out) + "\n"
    if path is not None:
        from ..fileio import write_text_atomic

        write_text_atomic(path, text)
    return text


# --- import ------------------------------------------------------------------------------

#: Default largest distance (m) of a position from the projection's reference (``max_range``).
MAX_RANGE = 500 * NM
#: BlueSky's default aircraft type (CRE with the type left out).
BS_DEFAULT_TYPE = "B744"
#: Commands whose traffic nfair cannot read, and what they need.
_GENERATORS = {
    "SYN": "BlueSky's synthetic-traffic generator",
    "MCRE": "random aircraft (BlueSky's MCRE)",
    "CRECONFS": "aircraft placed relative to another's conflict geometry",
    "PCALL": "another scenario file",
    "CALL": "another scenario file",
    "IC": "another scenario file",
    "TRAFGEN": "the traffic-generator plugin",
}
_SILENT = {"LNAV", "VNAV"}  # autopilot modes, implied by nfair's goal seeking
#: ADDWPT keywords that set how later waypoints are flown (not waypoints).
_ADDWPT_MODES = {"FLYBY", "FLYOVER", "FLYTURN", "TURNRAD", "TURNSPD", "TURNBANK"}
_SETTINGS = {"ZONER", "ZONEDH", "DTLOOK", "CIRCLE", "BOX", "POLY", "POLYALT", "AREA"}
_NAVDB = "needs BlueSky's navigation database, which nfair does not read; give lat,lon in decimal degrees"


class _Err:
    def __init__(self, source: str):
        self.source = source

    def __call__(self, lineno: int, cmd: str, msg: str) -> ValueError:
        return ValueError(f"{self.source}:{lineno}: {cmd}: {msg}")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _num(tok: str, what: str, err, lineno: int, cmd: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise err(lineno, cmd, f"{what} must be a number, got {tok!r}") from None
    if not math.isfinite(v):
        raise err(lineno, cmd, f"{what} must be finite, got {tok!r}")
    return v


def _lat(tok, err, lineno, cmd):
    if not _is_number(tok):
        raise err(lineno, cmd, f"position {tok!r} by name {_NAVDB}")
    v = _num(tok, "latitude (decimal degrees)", err, lineno, cmd)
    if not -90.0 <= v <= 90.0:
        raise err(lineno, cmd, f"latitude must be in [-90, 90], got {tok!r}")
    return v


def _lon(tok, err, lineno, cmd):
    v = _num(tok, "longitude (decimal degrees)", err, lineno, cmd)
    if not -360.0 <= v <= 360.0:
        raise err(lineno, cmd, f"longitude must be in [-360, 360], got {tok!r}")
    return v


def _alt_ft(tok, err, lineno, cmd, *, traffic: bool = True) -> float:
    """BlueSky's txt2alt: ``FLnnn`` or feet -> feet; traffic altitudes must be >= 0."""
    t = tok.upper()
    if t.startswith("FL") and len(t) >= 4:
        try:
            v = 100.0 * int(t[2:])
        except ValueError:
            raise err(lineno, cmd, f"altitude {tok!r} is not FLnnn or feet") from None
    else:
        v = _num(tok, "altitude (ft or FLnnn)", err, lineno, cmd)
    if traffic and v < 0:
        raise err(lineno, cmd, f"altitude must be >= 0 ft, got {tok!r}")
    return v


def _hdg(tok, err, lineno, cmd) -> float:
    """BlueSky's heading: degrees true, optionally ``T``-suffixed; ``M`` (magnetic) is rejected."""
    t = tok.upper()
    if t.endswith("M"):
        raise err(lineno, cmd, f"magnetic heading {tok!r} needs BlueSky's magnetic-declination model; "
                  "give a true heading (deg, optionally with a T suffix)")
    return _num(t.removesuffix("T"), "heading (deg true)", err, lineno, cmd)


def _speed(tok, err, lineno, cmd) -> tuple[float, bool]:
    """BlueSky's txt2spd: (value, is_mach); CAS in kt -> m/s, Mach kept."""
    t = tok.upper()
    try:
        v = float(t.replace("M0.", ".").replace("M", ".").replace("..", "."))
    except ValueError:
        raise err(lineno, cmd, f"speed must be CAS in kt or a Mach number, got {tok!r}") from None
    is_mach = 0.1 < v < 1.0 or "M" in t
    if not (math.isfinite(v) and v > 0):
        raise err(lineno, cmd, f"speed must be > 0, got {tok!r} (a stationary aircraft, as BlueSky files use for "
                  "obstacles or taxiing, is not nfair traffic; a speed left out gets nfair's default)")
    return (v if is_mach else v * BS_KT), is_mach


def _time(tok, err, lineno, cmd) -> float:
    """BlueSky's txt2tim: SS.hh, MM:SS.hh or HH:MM:SS.hh -> seconds."""
    parts = tok.split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise err(lineno, cmd, f"time must be [[HH:]MM:]SS, got {tok!r}") from None
    if len(vals) > 3:
        raise err(lineno, cmd, f"time must be [[HH:]MM:]SS, got {tok!r}")
    return float(sum(v * 60.0**k for k, v in enumerate(reversed(vals))))


def _strip_empty(args: tuple[str, ...]) -> tuple[str, ...]:
    """Arguments without trailing empty ones (a trailing comma)."""
    n = len(args)
    while n and not args[n - 1]:
        n -= 1
    return args[:n]


def _opt(args: tuple[str, ...], i: int) -> str:
    """Argument i, or "" when left out (missing, empty or BlueSky's ``*``)."""
    v = args[i] if i < len(args) else ""
    return "" if v == "*" else v


@dataclass
class _Aircraft:
    acid: str
    line: int
    time: float
    actype: str
    lat: float
    lon: float
    hdg: float
    alt_ft: float
    spd: float | None  # CAS m/s or Mach; None: left out
    mach: bool
    route: list = field(default_factory=list)  # (lat, lon, alt_ft | None, line)
    dest: tuple | None = None  # (lat, lon, line)


@dataclass
class _Shape:
    kind: str  # "circle", "box", "polygon" or "poly" (a POLY/POLYALT not yet read)
    coords: tuple  # circle: (lat, lon, radius_nm); box: (lat1, lon1, lat2, lon2); polygon: ((lat, lon), ...)
    top: float | None
    bottom: float | None
    line: int


class _Reader:
    """The state of one file's traffic commands, read in order (see the module docstring)."""

    def __init__(self, err: _Err):
        self.err = err
        self.ac: list[_Aircraft] = []
        self.index: dict[str, int] = {}
        self.zoner = self.zonedh = self.dtlook = None
        self.zoner_ac: dict[int, float] = {}
        self.zonedh_ac: dict[int, float] = {}
        self.shapes: dict[str, _Shape] = {}
        self.area: str | None = None
        self.ignored: list[str] = []
        self.late: list[str] = []
        self.spd_default: list[str] = []
        self.names: list[str] = []  # every command (for the no-CRE message)
        self.stopped = False  # an IC without a file: the rest never runs before the restart

    def acidx(self, tok: str, c: Command) -> int:
        k = self.index.get(tok.upper())
        if k is None:
            raise self.err(c.lineno, c.name, f"unknown aircraft {tok!r} (not created by a CRE above)")
        return k

    def run(self, c: Command) -> None:
        name, args = c.name, c.args
        if name in self.index and args and not _is_number(args[0]):  # "ACID CMD args" -> "CMD ACID args"
            name, args = args[0].upper(), (name, *args[1:])
            c = Command(c.lineno, c.time, name, args)
        self.names.append(f"{name} (line {c.lineno})")
        if name.startswith("%"):
            raise self.err(c.lineno, name, f"{name} is a PCALL argument: the file is a procedure that another "
                           "scenario calls with PCALL, not traffic nfair can read on its own")
        if name == "IC" and not any(args):  # IC alone reloads this file: BlueSky starts over
            self.stopped = True
            self.ignored.append(f"IC (line {c.lineno}, t = {c.time:g} s: BlueSky restarts the file there; the "
                                "lines after it are not read)")
            return
        if name in _GENERATORS:
            raise self.err(c.lineno, name, f"the traffic comes from {_GENERATORS[name]}, which nfair does not read "
                           "(nfair reads aircraft created by CRE at lat/lon)")
        if name in _SILENT:
            return
        handler = getattr(self, "cmd_" + name.lower(), None) if name in _SETTINGS | {"CRE", "CREATE", "ADDWPT",
                                                                                     "DEST"} else None
        if handler is None:
            self.ignored.append(f"{name} (line {c.lineno})")
            return
        if name in _SETTINGS and c.time > 0 and not (name in ("ZONER", "ZONEDH") and self._at_creation(c)):
            self.late.append(f"{name} (line {c.lineno}, t = {c.time:g} s)")
        handler(c)

    def _at_creation(self, c: Command) -> bool:
        """True if every aircraft the per-aircraft setting names was created at its time."""
        targets = [self.index.get(a.upper()) for a in c.args[1:]]
        return bool(targets) and all(k is not None and self.ac[k].time == c.time for k in targets)

    def _route_time(self, k: int, c: Command) -> None:
        if c.time > self.ac[k].time:
            self.late.append(f"{c.name} {self.ac[k].acid} (line {c.lineno}, {c.time - self.ac[k].time:g} s after "
                             "its CRE)")

    def cmd_cre(self, c: Command) -> None:
        err, a, ln = self.err, c.args, c.lineno
        usage = "expected acid,type,lat,lon[,hdg,alt,spd]"
        if len(a) < 3:
            raise err(ln, c.name, f"{usage}, got {len(a)} arguments")
        lat = _lat(a[2], err, ln, c.name)
        if not 4 <= len(a) <= 7:
            raise err(ln, c.name, f"{usage}, got {len(a)} arguments")
        acid = a[0].upper()
        if not acid:
            raise err(ln, c.name, "the aircraft id (first argument) must be given")
        if acid in self.index:
            raise err(ln, c.name, f"aircraft {acid!r} already exists")
        hdg = _hdg(_opt(a, 4), err, ln, c.name) if _opt(a, 4) else 0.0  # BlueSky's defaults: 0 deg, 0 ft
        alt = _alt_ft(_opt(a, 5), err, ln, c.name) if _opt(a, 5) else 0.0
        spd, mach = _speed(_opt(a, 6), err, ln, c.name) if _opt(a, 6) else (None, False)
        if spd is None:
            self.spd_default.append(f"{acid} (line {ln})")
        self.index[acid] = len(self.ac)
        self.ac.append(_Aircraft(acid, ln, c.time, (a[1] or BS_DEFAULT_TYPE).upper(), lat, _lon(a[3], err, ln, c.name),
                                 hdg, alt, spd, mach))

    cmd_create = cmd_cre

    def cmd_addwpt(self, c: Command) -> None:
        err, a, ln = self.err, c.args, c.lineno
        if len(a) < 2:
            raise err(ln, c.name, f"expected acid,lat,lon[,alt[,spd]], got {len(a)} arguments")
        k = self.acidx(a[0], c)
        if a[1].upper() in _ADDWPT_MODES:
            self.ignored.append(f"ADDWPT {a[1].upper()} (line {ln}; a waypoint-passing mode)")
            return
        if not _is_number(a[1]):
            raise err(ln, c.name, f"waypoint {a[1]!r} by name {_NAVDB}")
        if not 3 <= len(a) <= 6:
            raise err(ln, c.name, f"expected acid,lat,lon[,alt[,spd]], got {len(a)} arguments")
        if _opt(a, 5):
            self.ignored.append(f"ADDWPT afterwp {a[5]!r} (line {ln}; appended in file order)")
        self._route_time(k, c)
        alt = _alt_ft(_opt(a, 3), err, ln, c.name) if _opt(a, 3) and _opt(a, 3) != "-" else None
        self.ac[k].route.append((_lat(a[1], err, ln, c.name), _lon(a[2], err, ln, c.name), alt, ln))

    def cmd_dest(self, c: Command) -> None:
        err, a, ln = self.err, c.args, c.lineno
        if len(a) >= 2 and not _is_number(a[1]):
            raise err(ln, c.name, f"destination {a[1]!r} by name {_NAVDB}")
        if len(a) != 3:
            raise err(ln, c.name, f"expected acid,lat,lon, got {len(a)} arguments")
        k = self.acidx(a[0], c)
        self._route_time(k, c)
        self.ac[k].dest = (_lat(a[1], err, ln, c.name), _lon(a[2], err, ln, c.name), ln)

    def _zone(self, c: Command) -> None:
        err, a, ln = self.err, c.args, c.lineno
        if not a or not a[0]:
            raise err(ln, c.name, "expected a value (a query without one describes nothing)")
        if c.name == "DTLOOK":
            v = _time(a[0], err, ln, c.name)
        else:
            v = _num(a[0], "radius (NM)" if c.name == "ZONER" else "half-height (ft)", err, ln, c.name)
        if not v > 0:
            raise err(ln, c.name, f"value must be > 0, got {a[0]!r}")
        targets = [self.acidx(s, c) for s in a[1:] if s]
        if c.name == "DTLOOK":
            if targets and (self.dtlook is None or v != self.dtlook):
                raise err(ln, c.name, "per-aircraft lookahead differing from the global one: "
                          "nfair's lookahead is one value")
            self.dtlook = v if not targets else self.dtlook
        elif targets:
            for k in targets:
                (self.zoner_ac if c.name == "ZONER" else self.zonedh_ac)[k] = v
        elif c.name == "ZONER":
            self.zoner = v
        else:
            self.zonedh = v

    cmd_zoner = cmd_zonedh = cmd_dtlook = _zone

    def _band(self, a, i, c) -> tuple[float | None, float | None]:
        top = _alt_ft(_opt(a, i), self.err, c.lineno, c.name, traffic=False) if _opt(a, i) else None
        bottom = _alt_ft(_opt(a, i + 1), self.err, c.lineno, c.name, traffic=False) if _opt(a, i + 1) else None
        if top is not None and bottom is not None and top < bottom:  # BlueSky takes the two in either order
            top, bottom = bottom, top
        return top, bottom

    def cmd_circle(self, c: Command) -> None:
        err, a, ln = self.err, c.args, c.lineno
        if not 4 <= len(a) <= 6:
            raise err(ln, c.name, f"expected name,lat,lon,radius[,top,bottom], got {len(a)} arguments")
        r = _num(a[3], "radius (NM)", err, ln, c.name)
        if not r > 0:
            raise err(ln, c.name, f"radius must be > 0, got {a[3]!r}")
        self.shapes[a[0].upper()] = _Shape("circle", (_lat(a[1], err, ln, c.name), _lon(a[2], err, ln, c.name), r),
                                           *self._band(a, 4, c), ln)

    def _box(self, a, c) -> tuple:
        err, ln = self.err, c.lineno
        return (_lat(a[0], err, ln, c.name), _lon(a[1], err, ln, c.name), _lat(a[2], err, ln, c.name),
                _lon(a[3], err, ln, c.name))

    def cmd_box(self, c: Command) -> None:
        a = _strip_empty(c.args)
        if not 5 <= len(a) <= 7:
            raise self.err(c.lineno, c.name, f"expected name,lat,lon,lat,lon[,top,bottom], got {len(a)} arguments")
        self.shapes[a[0].upper()] = _Shape("box", self._box(a[1:5], c), *self._band(a, 5, c), c.lineno)

    def cmd_poly(self, c: Command) -> None:
        """POLY name,lat,lon,... / POLYALT name,top,bottom,lat,lon,...: kept as text, read if AREA names it."""
        a = _strip_empty(c.args)
        if not a:
            raise self.err(c.lineno, c.name, "expected a name and vertices")
        band = (None, None) if c.name == "POLY" else (a[1:3] + ("", ""))[:2]
        self.shapes[a[0].upper()] = _Shape("poly", (c, a[1:] if c.name == "POLY" else a[3:]), *band, c.lineno)

    cmd_polyalt = cmd_poly

    def _vertices(self, c: Command, a: tuple[str, ...]) -> tuple:
        if len(a) < 6 or len(a) % 2:
            msg = f"a polygon needs lat,lon pairs of at least 3 vertices, got {len(a)} values"
            raise self.err(c.lineno, c.name, msg)
        return tuple((_lat(a[i], self.err, c.lineno, c.name), _lon(a[i + 1], self.err, c.lineno, c.name))
                     for i in range(0, len(a), 2))

    def cmd_area(self, c: Command) -> None:
        a = _strip_empty(c.args)
        if len(a) == 1 and a[0].upper() in self.shapes and self.shapes[a[0].upper()].kind == "poly":
            sh = self.shapes[a[0].upper()]
            pc, va = sh.coords
            top, bottom = sh.top, sh.bottom
            if pc.name == "POLYALT":
                top, bottom = self._band((top, bottom), 0, pc)
            self.shapes[a[0].upper()] = _Shape("polygon", self._vertices(pc, va), top, bottom, sh.line)
            self.area = a[0].upper()
        elif len(a) == 1 and a[0].upper() == "OFF":
            self.area = None
        elif len(a) == 1:
            if a[0].upper() not in self.shapes:
                raise self.err(c.lineno, c.name, f"area {a[0]!r} is not a CIRCLE or BOX defined above "
                               "(nfair workspaces are cylinders)")
            self.area = a[0].upper()
        elif 4 <= len(a) <= 6:  # AREA lat,lon,lat,lon[,top,bottom]: a box
            key = f"AREA (line {c.lineno})"
            self.shapes[key] = _Shape("box", self._box(a[:4], c), *self._band(a, 4, c), c.lineno)
            self.area = key
        elif len(a) > 6:  # AREA lat,lon,lat,lon,lat,lon,...: a polygon
            key = f"AREA (line {c.lineno})"
            self.shapes[key] = _Shape("polygon", self._vertices(c, a), None, None, c.lineno)
            self.area = key
        else:
            raise self.err(c.lineno, c.name, "expected a shape name, OFF, lat,lon,lat,lon[,top,bottom] or a "
                           "polygon's lat,lon pairs, got no arguments")


def _mean_position(lat: np.ndarray, lon: np.ndarray) -> tuple[float, float]:
    """(mean latitude, circular mean longitude) in degrees (right across the antimeridian)."""
    lo = np.radians(lon)
    return float(np.mean(lat)), float(np.degrees(np.arctan2(np.mean(np.sin(lo)), np.mean(np.cos(lo)))))


def stretch_bound(rho: float, radius: float = R_EARTH) -> float:
    """Largest relative distance error of the projection among points within ``rho`` (m) of the
    reference: rho / (R sin(rho / R)) - 1 (~ rho^2 / (6 R^2)); inf at or beyond the antipode."""
    c = rho / radius
    return math.inf if c >= math.pi else (c / math.sin(c) - 1.0 if c > 0 else 0.0)


def _vertex_list(shape: _Shape) -> np.ndarray:
    """(V, 2) lat, lon of a box's corners or a polygon's vertices (longitudes unwrapped)."""
    if shape.kind == "box":
        la1, lo1, la2, lo2 = shape.coords
        v = np.array([(la1, lo1), (la1, lo2), (la2, lo2), (la2, lo1)], dtype=np.float64)
    else:
        v = np.array(shape.coords, dtype=np.float64)
    v[:, 1] = v[0, 1] + (v[:, 1] - v[0, 1] + 180.0) % 360.0 - 180.0
    return v


def _enclosing_cylinder(shape: _Shape, proj: Projection) -> tuple[float, float, float]:
    """Centre (x, y) and radius (m) of the circle about a box's (polygon's) centre holding its
    boundary (its edges, straight in lat/lon as BlueSky draws them, sampled at 64 points each)."""
    v = _vertex_list(shape)
    w = np.roll(v, -1, axis=0)
    s = np.linspace(0.0, 1.0, 65)[:, None, None]
    edge = (v[None] + s * (w - v)[None]).reshape(-1, 2)
    cx, cy = proj.to_xy(*_shape_centre(shape))
    bx, by = proj.to_xy(edge[:, 0], edge[:, 1])
    return float(cx), float(cy), float(np.max(np.hypot(bx - cx, by - cy)))


def _shape_centre(shape: _Shape) -> tuple[float, float]:
    """A circle's centre, a box's centre (mid-latitude, mid-longitude), a polygon's vertex mean."""
    if shape.kind == "circle":
        return shape.coords[0], shape.coords[1]
    v = _vertex_list(shape)
    if shape.kind == "box":
        return 0.5 * (v[0, 0] + v[2, 0]), 0.5 * (v[0, 1] + v[2, 1])
    return _mean_position(v[:, 0], v[:, 1])


def _usable_types(types: list[str], z_lo: np.ndarray, z_hi: np.ndarray) -> tuple[list[str | None], list[str]]:
    """Types OpenAP models and whose ceiling the flight stays under; None (the generic jet) for others."""
    from ..aircraft import available_types, type_performance

    known = set(available_types())
    out: list[str | None] = []
    why: list[str] = []
    for t, hi in zip(types, z_hi.tolist()):
        if t not in known:
            out.append(None)
            why.append(f"{t} (not in OpenAP)")
        elif hi > type_performance(t).ceiling:
            out.append(None)
            why.append(f"{t} (above its ceiling)")
        else:
            out.append(t)
    return out, why


def _warn_list(items: list[str], limit: int = 10) -> str:
    return ", ".join(items[:limit]) + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def from_bluesky(
    path: str | os.PathLike,
    *,
    ref: tuple[float, float] | None = None,
    use_types: bool = False,
    route_length: float | None = None,
    max_range: float = MAX_RANGE,
    name: str | None = None,
    **overrides: Any,
) -> Scenario:
    """Read a BlueSky ``.scn`` file's traffic into an ATC-unit :class:`Scenario`.

    See the module docstring (and ``docs/bluesky.md``) for the commands read and how.
    Aircraft created by CRE at t > 0 become scheduled entries (``Scenario.start_time``).

    Args:
        path: the ``.scn`` file.
        ref: (lat, lon) degrees mapped to nfair's origin; default: the centre of the area
            (the CIRCLE or BOX named by AREA, or an AREA box), else the mean start position.
        use_types: derive each aircraft's limits from its CRE type (OpenAP, the
            ``aircraft`` extra); a type OpenAP lacks, or one flown above its ceiling, gets
            nfair's generic jet (one warning). Default False: every aircraft is the generic
            jet. Either way u_desired is the CRE speed (TAS at the start altitude).
        route_length: for aircraft without ADDWPT/DEST: the goal is the point this far
            (m, > 0) ahead along the initial heading's great circle, at the start altitude.
            None (default): such an aircraft flies straight ahead to the workspace boundary.
        max_range: largest distance (m, > 0) of any position (start, waypoint, destination,
            area centre) from the reference; beyond it, ValueError naming the line. Within
            ``rho`` of the reference the flat plane stretches distances by at most
            :func:`stretch_bound` (rho): 0.35% at the default 500 NM.
        name: scenario name (default: the file's stem).
        overrides: other Scenario fields (dt, max_steps, arrival_radius, limits, ...).

    Raises:
        ValueError: naming the file, line number and command, for malformed input, traffic
            nfair cannot read (named positions, SYN/PCALL/MCRE, stationary aircraft),
            unknown aircraft or positions beyond ``max_range``.
    """
    p = Path(path)
    err = _Err(str(p))
    if route_length is not None and not (isinstance(route_length, (int, float)) and math.isfinite(route_length)
                                         and route_length > 0):
        raise ValueError(f"route_length must be a finite number of metres > 0, got {route_length!r}")
    if not (isinstance(max_range, (int, float)) and math.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be a finite number of metres > 0, got {max_range!r}")
    try:
        text = p.read_text()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a text file ({exc})") from exc
    rd = _Reader(err)
    for c in read_commands(text, err):
        rd.run(c)
        if rd.stopped:
            break
    if not rd.ac:
        seen = sorted({s.split(" (")[0] for s in rd.names})
        raise ValueError(f"{p}: no CRE command: the file describes no traffic"
                         + (f" (its commands: {_warn_list(seen, 8)})" if seen else ""))
    notes: list[str] = []
    if rd.ignored:
        notes.append(f"ignored commands that do not describe nfair traffic: {_warn_list(rd.ignored)}")
    if rd.late:
        notes.append("applied from the start (nfair's zones, area and routes are fixed per flight): "
                     + _warn_list(rd.late))
    sc = _build(p, rd, ref, use_types, route_length, max_range, name, overrides, notes)
    for msg in notes:
        warnings.warn(f"{p}: {msg}", UserWarning, stacklevel=2)
    return sc


def _build(p: Path, rd: _Reader, ref, use_types, route_length, max_range, name, overrides, notes) -> Scenario:
    """The Scenario of a read file (projection, workspace, goals, limits, entry times)."""
    ac = rd.ac
    n = len(ac)
    lat_a = np.array([a.lat for a in ac])
    lon_a = np.array([a.lon for a in ac])
    alt_m = np.array([a.alt_ft for a in ac]) * FT
    hdg_a = np.array([a.hdg for a in ac])
    t0 = np.array([a.time for a in ac])
    area = rd.area
    if area is None and WORKSPACE_SHAPE in rd.shapes:
        area = WORKSPACE_SHAPE  # the exporter's workspace circle (written without AREA by default)
    shape = rd.shapes[area] if area is not None else None
    if ref is None:
        ref = _shape_centre(shape) if shape is not None else _mean_position(lat_a, lon_a)
    proj = Projection(float(ref[0]), float(ref[1]))
    # the projection's range: every position within max_range of the reference
    pts = [(a.lat, a.lon, a.line, "start") for a in ac]
    pts += [(w[0], w[1], w[3], "waypoint") for a in ac for w in a.route]
    pts += [(a.dest[0], a.dest[1], a.dest[2], "destination") for a in ac if a.dest is not None]
    if shape is not None:
        pts.append((*_shape_centre(shape), shape.line, "area centre"))
    plat, plon = np.array([q[0] for q in pts]), np.array([q[1] for q in pts])
    _, ang = _azimuth_distance(math.radians(proj.lat0), math.radians(proj.lon0), np.radians(plat), np.radians(plon))
    rho = ang * proj.radius
    if np.any(rho > max_range):
        k = int(np.argmax(rho > max_range))
        b = stretch_bound(float(rho[k]), proj.radius)
        raise ValueError(
            f"{p}:{pts[k][2]}: {pts[k][3]} ({plat[k]:g}, {plon[k]:g}) is {rho[k] / 1000:.0f} km from the projection's "
            f"reference ({proj.lat0:g}, {proj.lon0:g}), beyond max_range = {max_range / 1000:.0f} km: there nfair's "
            f"flat plane stretches distances by up to {'inf' if math.isinf(b) else f'{100 * b:.2g}%'} "
            f"({100 * stretch_bound(max_range, proj.radius):.2g}% within max_range); pass a nearer ref or a larger "
            "max_range")
    x, y = proj.to_xy(lat_a, lon_a)
    start = np.stack([x, y, alt_m], axis=-1)
    phi = proj.heading_from_true(lat_a, lon_a, hdg_a)
    d = frame_defaults("si")
    lim_d = d["limits"]
    given = np.array([a.spd is not None for a in ac])
    spd_a = np.array([a.spd if a.spd is not None else 1.0 for a in ac])
    mach = np.array([a.mach for a in ac])
    u_d = np.where(given, np.where(mach, mach2tas(spd_a, alt_m), cas2tas(spd_a, alt_m)), lim_d["u_desired"])
    if rd.spd_default:
        notes.append(f"speed left out (BlueSky's default, 0 kt, does not fly): nfair's generic jet's "
                     f"{lim_d['u_desired']:g} m/s TAS for {_warn_list(rd.spd_default)}")
    # goals: DEST, else the last waypoint (else route_length ahead); altitude: the last given along the route
    glat, glon, galt = lat_a.copy(), lon_a.copy(), alt_m.copy()
    llat, llon = lat_a.copy(), lon_a.copy()  # the route point before the goal (the last leg's bearing)
    heading_only = np.zeros(n, dtype=bool)
    for k, a in enumerate(ac):  # setup only: one pass over each aircraft's (short) route
        pts_k = [(w[0], w[1]) for w in a.route]
        for w in a.route:
            if w[2] is not None:
                galt[k] = w[2] * FT
        if a.dest is not None:
            pts_k.append(a.dest[:2])
        if not pts_k and route_length is not None:
            pts_k = [tuple(float(v) for v in _destination(math.radians(a.lat), math.radians(a.lon),
                                                           math.radians(a.hdg), route_length / proj.radius))]
        if not pts_k:
            heading_only[k] = True
            continue
        glat[k], glon[k] = pts_k[-1]
        if len(pts_k) > 1:
            llat[k], llon[k] = pts_k[-2]
    known = ~heading_only
    gx, gy = proj.to_xy(glat, glon)
    workspace = _workspace(p, rd, area, shape, proj, np.r_[x, gx[known]], np.r_[y, gy[known]],
                           np.r_[alt_m, galt[known]], notes)
    if np.any(heading_only):  # straight ahead on the heading's great circle, the workspace's diameter
        length = 2.0 * workspace.radius
        k = np.flatnonzero(heading_only)
        glat[k], glon[k] = _destination(np.radians(lat_a[k]), np.radians(lon_a[k]), np.radians(hdg_a[k]),
                                        length / proj.radius)
        gx, gy = proj.to_xy(glat, glon)
        need = float(np.max(np.hypot(gx - workspace.center[0], gy - workspace.center[1])))
        if need > workspace.radius:
            workspace = Workspace("cylinder", workspace.center, need * (1 + 1e-12) + 1e-6, workspace.z_min,
                                  workspace.z_max)
        notes.append(f"{k.size} aircraft without a destination (ADDWPT/DEST) fly straight ahead {length / NM:.1f} NM "
                     f"(the workspace's diameter, or route_length), the workspace widened to "
                     f"{workspace.radius / NM:.1f} NM to hold their goals")
    px, py = proj.to_xy(llat, llon)
    goal_heading = np.arctan2(gy - py, gx - px)
    goal = np.stack([gx, gy, galt], axis=-1)
    sep_h = np.full(n, (rd.zoner * NM) if rd.zoner is not None else d["sep_h"])
    sep_v = np.full(n, (rd.zonedh * FT) if rd.zonedh is not None else d["sep_v"])
    for k, v in rd.zoner_ac.items():
        sep_h[k] = v * NM
    for k, v in rd.zonedh_ac.items():
        sep_v[k] = v * FT
    opts: dict[str, Any] = {"sep_h": sep_h, "sep_v": sep_v}
    if rd.dtlook is not None:
        opts["lookahead"] = rd.dtlook
    if np.any(t0 > 0):
        opts["start_time"] = t0
    opts.update(overrides)
    route_len = np.hypot(gx - x, gy - y)
    dt = float(opts.get("dt", d["dt"]))
    max_steps = opts.pop("max_steps", math.ceil((float(np.max(t0 + 2.0 * route_len / u_d)) + 600.0) / dt))
    limits = dict(opts.pop("limits", {}) or {})
    types = [a.actype for a in ac]
    usable: list[str | None] | None = None
    lo, hi = np.full(n, lim_d["u_min"]), np.full(n, lim_d["u_max"])
    if use_types:
        z_lo, z_hi = np.minimum(alt_m, galt), np.maximum(alt_m, galt)
        usable, why = _usable_types(types, z_lo, z_hi)
        if why:
            notes.append(f"aircraft types nfair's generic jet (A320-like, frame defaults) stands in for: "
                         f"{_warn_list(sorted(set(why)))}")
        idx = np.flatnonzero([t is not None for t in usable])
        if idx.size:
            from ..aircraft import type_limits

            tl = type_limits([usable[i] for i in idx], z_lo[idx], z_hi[idx])
            lo[idx], hi[idx] = tl["u_min"], tl["u_max"]
    limits.setdefault("u_desired", u_d)
    u_des = np.broadcast_to(np.asarray(limits["u_desired"], dtype=np.float64), (n,))
    lo = np.broadcast_to(np.asarray(limits.get("u_min", lo), dtype=np.float64), (n,))
    hi = np.broadcast_to(np.asarray(limits.get("u_max", hi), dtype=np.float64), (n,))
    out = (u_des <= lo) | (u_des > hi)
    if np.any(out) and not ("u_min" in limits and "u_max" in limits):
        scale = u_des / lim_d["u_desired"]  # the generic jet's envelope, scaled to the aircraft's speed
        if "u_min" not in limits:
            limits["u_min"] = np.where(out, scale * lim_d["u_min"], lo)
        if "u_max" not in limits:
            limits["u_max"] = np.where(out, scale * lim_d["u_max"], hi)
        bad = [f"{ac[k].acid} {u_des[k] / BS_KT:.0f} kt TAS (line {ac[k].line})" for k in np.flatnonzero(out)]
        notes.append(f"{len(bad)} aircraft fly outside their speed range (the generic jet's "
                     f"{lim_d['u_min'] / BS_KT:.0f}-{lim_d['u_max'] / BS_KT:.0f} kt TAS"
                     f"{', or their type' if use_types else ''}"
                     f"'s) and get their own, the generic jet's envelope scaled to their speed: {_warn_list(bad)}")
    try:
        return build_scenario(name or p.stem, start, goal, "si", workspace, max_steps, start_heading=phi,
                              goal_heading=goal_heading, limits=limits,
                              aircraft_type=tuple(usable) if usable is not None else None, **opts)
    except ValueError as exc:
        m = re.search(r"aircraft (\d+)(?: and (\d+))?", str(exc))
        ks = [int(g) for g in (m.groups() if m else ()) if g is not None and int(g) < n]
        where = f" ({', '.join(f'{ac[k].acid}: CRE on line {ac[k].line}' for k in ks)})" if ks else ""
        raise ValueError(f"{p}: {exc}{where}") from exc


def _workspace(p, rd: _Reader, area, shape, proj, xs, ys, zs, notes) -> Workspace:
    """The workspace cylinder: the area's (a box's enclosing circle), widened to hold the traffic,
    else the traffic's with a 10 NM margin."""
    if shape is None:
        rmax = float(np.max(np.hypot(xs, ys)))
        return Workspace("cylinder", (0.0, 0.0, 0.0), rmax + 10 * NM,
                         min(ATC_Z_MIN, float(zs.min()) - 1000 * FT), max(ATC_Z_MAX, float(zs.max()) + 1000 * FT))
    if shape.kind == "circle":
        cx, cy = (float(v) for v in proj.to_xy(shape.coords[0], shape.coords[1]))
        r = shape.coords[2] * NM
    else:
        cx, cy, r = _enclosing_cylinder(shape, proj)
        notes.append(f"the {shape.kind} area of line {shape.line} becomes its enclosing cylinder "
                     f"(radius {r / NM:.1f} NM about "
                     "its centre): nfair workspaces are cylinders")
    z_min = shape.bottom * FT if shape.bottom is not None else min(ATC_Z_MIN, float(zs.min()))
    z_max = shape.top * FT if shape.top is not None else max(ATC_Z_MAX, float(zs.max()))
    need_r = float(np.max(np.hypot(xs - cx, ys - cy)))
    wide = []
    if need_r > r:
        wide.append(f"radius {r / NM:.1f} -> {need_r / NM:.1f} NM")
        r = need_r * (1 + 1e-12) + 1e-6
    if zs.min() < z_min or zs.max() > z_max:
        lo_, hi_ = min(z_min, float(zs.min())), max(z_max, float(zs.max()))
        wide.append(f"altitudes {z_min / FT:.0f}-{z_max / FT:.0f} -> {lo_ / FT:.0f}-{hi_ / FT:.0f} ft")
        z_min, z_max = lo_, hi_
    if z_max <= z_min:
        z_max = z_min + 1000 * FT
    if wide:
        notes.append(f"the area of line {shape.line} does not hold every start and destination: widened "
                     f"({'; '.join(wide)})")
    return Workspace("cylinder", (cx, cy, 0.0), r, z_min, z_max)


__all__ = ["BS_KT", "DEFAULT_REF", "MAX_RANGE", "R_EARTH", "Projection", "from_bluesky", "stretch_bound",
           "to_bluesky"]
