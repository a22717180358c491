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

:func:`from_bluesky` reads the subset of ``.scn`` that describes such traffic:

* ``CRE``/``CREATE acid,type,lat,lon,hdg,alt,spd`` (all seven arguments; alt in ft or
  ``FLnnn``; spd CAS in kt, or Mach if ``M``-prefixed or in (0.1, 1)) -> start, heading
  and u_desired (= TAS at the start altitude).
* ``ADDWPT acid,lat,lon[,alt[,spd]]`` and ``DEST acid,lat,lon``: the goal is the DEST
  point if given, else the last waypoint; its altitude is the last altitude given along
  the route (or the start's). Goal heading: the bearing of the route's last leg. Named
  waypoints/airports need BlueSky's navigation database and are rejected. An aircraft
  without either is an error unless ``route_length`` puts its goal ahead on its heading.
* ``ZONER r [acid ...]``, ``ZONEDH dh [acid ...]`` -> sep_h, sep_v (global defaults then
  per-aircraft values); ``DTLOOK t`` -> lookahead (one value: nfair's lookahead is global).
* ``CIRCLE name,lat,lon,r[,top,bottom]`` named by ``AREA name``, else the ``CIRCLE`` named
  ``NFAIRWS`` (the exporter's) -> the workspace cylinder, and its centre is the
  projection's reference point (unless ``ref`` is given). Without either: ``ref``, else the
  mean of the start positions, and a workspace enclosing starts and goals with a 10 NM
  margin.

``AREA`` is not written by default: in BlueSky 1.1.1 an AREA that names a CIRCLE raises at
the first simulation step (``shapes.Circle.checkInside`` passes the aircraft arrays to the
compiled scalar ``geo.kwikdist``: "SystemError: <built-in function kwikdist> returned a
result with an exception set"; seen with numpy 2.3.5 and 2.4.6). ``area=True`` writes it
for BlueSky versions without that bug.
* ``LNAV``/``VNAV`` (autopilot modes, implied by nfair's goal seeking) are accepted silently.

Every other command (display, simulation control, resolution settings, ...) is ignored
with one ``UserWarning`` that lists them with their line numbers. Traffic commands at a
time > 0 (nfair scenarios start all aircraft at t = 0), a malformed line, or a reference
to an unknown aircraft raise ``ValueError`` naming the file, the line number and the
command. Not representable in nfair's Scenario and so not round-tripped: a goal heading
other than the last leg's bearing, intermediate waypoints (only the goal is kept),
nfair-only fields (dt, max_steps, target/arrival radii, sensing radius: the ATC defaults,
or ``overrides``), and, unless ``use_types=True``, the aircraft types' limits.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atmosphere import cas2tas, mach2tas, tas2cas
from ..units import FT, NM
from .base import Scenario, Workspace
from .builder import build_scenario
from .defaults import ATC_Z_MAX, ATC_Z_MIN, frame_defaults

#: BlueSky's constants (bluesky/tools/aero.py): its knot and earth radius.
BS_KT = 0.514444
R_EARTH = 6371000.0
#: Name of the workspace shape in exported files.
WORKSPACE_SHAPE = "NFAIRWS"
#: Default reference point (BlueSky's default CRE position, off the Dutch coast).
DEFAULT_REF = (52.0, 4.0)
_EPS = 10.0  # m, half-step of the heading conversion's central differences
_TIME = re.compile(r"^\s*(\d+):(\d+):(\d+(?:\.\d*)?)\s*>(.*)$")
_SPLIT = re.compile(r"[,\s]+")
_SILENT = {"LNAV", "VNAV"}
#: Commands whose first argument is the aircraft (BlueSky also accepts "ACID CMD args").
_ACID_FIRST = {"ADDWPT", "DEST", "LNAV", "VNAV"}
_TRAFFIC = {"CRE", "CREATE", "ADDWPT", "DEST", "ZONER", "ZONEDH", "DTLOOK", "CIRCLE", "AREA"}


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
    cols = zip(acid, types, _fmt_many("%.9f", lat), _fmt_many("%.9f", lon), _fmt_many("%.7f", hdg),
               _fmt_many("%.4f", alt_ft), _fmt_many("%.5f", cas_kt), _fmt_many("%.9f", glat),
               _fmt_many("%.9f", glon), _fmt_many("%.4f", galt_ft))
    for a, t, la, lo, h, al, v, gla, glo, gal in cols:
        out.append(f"{t0}CRE {a},{t},{la},{lo},{h},{al},{v}")
        out.append(f"{t0}ADDWPT {a},{gla},{glo},{gal}")
        out.append(f"{t0}VNAV {a} ON")
    for i in np.flatnonzero(sep_h_nm != sep_h_nm[0]):
        out.append(f"{t0}ZONER {sep_h_nm[i]:.6f} {acid[i]}")
    for i in np.flatnonzero(sep_v_ft != sep_v_ft[0]):
        out.append(f"{t0}ZONEDH {sep_v_ft[i]:.4f} {acid[i]}")
    text = "\n".join(out) + "\n"
    if path is not None:
        from ..fileio import write_text_atomic

        write_text_atomic(path, text)
    return text


# --- import ------------------------------------------------------------------------------

class _Err:
    def __init__(self, source: str):
        self.source = source

    def __call__(self, lineno: int, cmd: str, msg: str) -> ValueError:
        return ValueError(f"{self.source}:{lineno}: {cmd}: {msg}")


def _num(tok: str, what: str, err, lineno: int, cmd: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise err(lineno, cmd, f"{what} must be a number, got {tok!r}") from None
    if not math.isfinite(v):
        raise err(lineno, cmd, f"{what} must be finite, got {tok!r}")
    return v


def _lat(tok, err, lineno, cmd):
    v = _num(tok, "latitude (decimal degrees; named positions need BlueSky's navigation database)", err, lineno, cmd)
    if not -90.0 <= v <= 90.0:
        raise err(lineno, cmd, f"latitude must be in [-90, 90], got {tok!r}")
    return v


def _lon(tok, err, lineno, cmd):
    v = _num(tok, "longitude (decimal degrees)", err, lineno, cmd)
    if not -360.0 <= v <= 360.0:
        raise err(lineno, cmd, f"longitude must be in [-360, 360], got {tok!r}")
    return v


def _alt_ft(tok, err, lineno, cmd) -> float:
    """BlueSky's txt2alt: ``FLnnn`` or feet -> feet."""
    t = tok.upper()
    if t.startswith("FL") and len(t) >= 4:
        try:
            return 100.0 * int(t[2:])
        except ValueError:
            raise err(lineno, cmd, f"altitude {tok!r} is not FLnnn or feet") from None
    return _num(tok, "altitude (ft or FLnnn)", err, lineno, cmd)


def _speed(tok, err, lineno, cmd) -> tuple[float, bool]:
    """BlueSky's txt2spd: (value, is_mach); CAS in kt -> m/s, Mach kept."""
    t = tok.upper()
    try:
        v = float(t.replace("M0.", ".").replace("M", ".").replace("..", "."))
    except ValueError:
        raise err(lineno, cmd, f"speed must be CAS in kt or a Mach number, got {tok!r}") from None
    is_mach = 0.1 < v < 1.0 or "M" in t
    if not (math.isfinite(v) and v > 0):
        raise err(lineno, cmd, f"speed must be > 0, got {tok!r}")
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


def from_bluesky(
    path: str | os.PathLike,
    *,
    ref: tuple[float, float] | None = None,
    use_types: bool = False,
    route_length: float | None = None,
    name: str | None = None,
    **overrides: Any,
) -> Scenario:
    """Read a BlueSky ``.scn`` file's initial traffic into an ATC-unit :class:`Scenario`.

    See the module docstring for the commands read and how.

    Args:
        path: the ``.scn`` file.
        ref: (lat, lon) degrees mapped to nfair's origin; default: the centre of the CIRCLE
            named by AREA, else the mean start position.
        use_types: derive each aircraft's limits from its CRE type (OpenAP, the
            ``aircraft`` extra); default False: every aircraft gets the generic jet's
            limits. Either way u_desired is the CRE speed (TAS at the start altitude).
        route_length: for aircraft without ADDWPT/DEST (BlueSky test scenarios often fly
            headings only): the goal is the point this far (m, > 0) ahead along the initial
            heading's great circle, at the start altitude. None (default): such an
            aircraft is an error.
        name: scenario name (default: the file's stem).
        overrides: other Scenario fields (dt, max_steps, arrival_radius, ...).

    Raises:
        ValueError: naming the file, line number and command, for malformed input,
            traffic commands after t = 0, unknown aircraft, or limits the CRE speed violates.
    """
    p = Path(path)
    err = _Err(str(p))
    if route_length is not None and not (isinstance(route_length, (int, float)) and math.isfinite(route_length)
                                         and route_length > 0):
        raise ValueError(f"route_length must be a finite number of metres > 0, got {route_length!r}")
    try:
        lines = p.read_text().splitlines()
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a text file ({exc})") from exc
    index: dict[str, int] = {}
    cre_line: list[int] = []
    types: list[str] = []
    lat: list[float] = []
    lon: list[float] = []
    hdg: list[float] = []
    alt: list[float] = []
    spd: list[float] = []
    mach: list[bool] = []
    route: dict[int, list[tuple[float, float, float | None]]] = {}
    dest: dict[int, tuple[float, float, int]] = {}
    zoner_def = zonedh_def = dtlook = None
    zoner_ac: dict[int, float] = {}
    zonedh_ac: dict[int, float] = {}
    shapes: dict[str, tuple[float, float, float, float | None, float | None]] = {}
    area: str | None = None
    ignored: list[str] = []
    for lineno, raw in enumerate(lines, start=1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        m = _TIME.match(body)
        t = 0.0
        if m:
            t = int(m.group(1)) * 3600.0 + int(m.group(2)) * 60.0 + float(m.group(3))
            body = m.group(4).strip()
            if not body:
                continue
        tok = [s for s in _SPLIT.split(body) if s]
        cmd = tok[0].upper()
        if cmd in index and len(tok) > 1 and tok[1].upper() in _ACID_FIRST:  # "ACID CMD args"
            tok = [tok[1], tok[0], *tok[2:]]
            cmd = tok[0].upper()
        args = tok[1:]
        if cmd in _SILENT:
            continue
        if cmd not in _TRAFFIC:
            ignored.append(f"{cmd} (line {lineno})")
            continue
        if t > 0:
            raise err(lineno, cmd, f"at t = {t:g} s: nfair scenarios start all traffic at t = 0")

        def acidx(tok_: str, lineno: int = lineno, cmd: str = cmd) -> int:
            k = index.get(tok_.upper())
            if k is None:
                raise err(lineno, cmd, f"unknown aircraft {tok_!r} (not created by a CRE above)")
            return k

        if cmd in ("CRE", "CREATE"):
            if len(args) != 7:
                raise err(lineno, cmd, f"expected acid,type,lat,lon,hdg,alt,spd (7 arguments), got {len(args)}")
            a = args[0].upper()
            if a in index:
                raise err(lineno, cmd, f"aircraft {a!r} already exists")
            index[a] = len(cre_line)
            cre_line.append(lineno)
            types.append(args[1].upper())
            lat.append(_lat(args[2], err, lineno, cmd))
            lon.append(_lon(args[3], err, lineno, cmd))
            hdg.append(_num(args[4], "heading (deg)", err, lineno, cmd))
            alt.append(_alt_ft(args[5], err, lineno, cmd))
            v, is_m = _speed(args[6], err, lineno, cmd)
            spd.append(v)
            mach.append(is_m)
        elif cmd == "ADDWPT":
            if not 3 <= len(args) <= 5:
                raise err(lineno, cmd, f"expected acid,lat,lon[,alt[,spd]], got {len(args)} arguments")
            k = acidx(args[0])
            wp_alt = None
            if len(args) >= 4 and args[3] not in ("", "-"):
                wp_alt = _alt_ft(args[3], err, lineno, cmd)
            route.setdefault(k, []).append((_lat(args[1], err, lineno, cmd), _lon(args[2], err, lineno, cmd), wp_alt))
        elif cmd == "DEST":
            if len(args) != 3:
                raise err(lineno, cmd, f"expected acid,lat,lon (airport names need BlueSky's navigation database), "
                          f"got {len(args)} arguments")
            k = acidx(args[0])
            dest[k] = (_lat(args[1], err, lineno, cmd), _lon(args[2], err, lineno, cmd), lineno)
        elif cmd in ("ZONER", "ZONEDH", "DTLOOK"):
            if not args:
                raise err(lineno, cmd, "expected a value (a query without one describes nothing)")
            if cmd == "DTLOOK":
                v = _time(args[0], err, lineno, cmd)
            else:
                v = _num(args[0], "radius (NM)" if cmd == "ZONER" else "half-height (ft)", err, lineno, cmd)
            if not v > 0:
                raise err(lineno, cmd, f"value must be > 0, got {args[0]!r}")
            targets = [acidx(s) for s in args[1:]]
            if cmd == "DTLOOK":
                if targets and (dtlook is None or v != dtlook):
                    raise err(lineno, cmd, "per-aircraft lookahead differing from the global one: "
                              "nfair's lookahead is one value")
                dtlook = v if not targets else dtlook
            elif targets:
                for k in targets:
                    (zoner_ac if cmd == "ZONER" else zonedh_ac)[k] = v
            elif cmd == "ZONER":
                zoner_def = v
            else:
                zonedh_def = v
        elif cmd == "CIRCLE":
            if len(args) not in (4, 6):
                raise err(lineno, cmd, f"expected name,lat,lon,radius[,top,bottom], got {len(args)} arguments")
            top = bottom = None
            if len(args) == 6:
                top, bottom = _alt_ft(args[4], err, lineno, cmd), _alt_ft(args[5], err, lineno, cmd)
            r = _num(args[3], "radius (NM)", err, lineno, cmd)
            if not r > 0:
                raise err(lineno, cmd, f"radius must be > 0, got {args[3]!r}")
            shapes[args[0].upper()] = (_lat(args[1], err, lineno, cmd), _lon(args[2], err, lineno, cmd), r, top, bottom)
        elif cmd == "AREA":
            if len(args) == 1 and args[0].upper() == "OFF":
                area = None
            elif len(args) == 1:
                if args[0].upper() not in shapes:
                    raise err(lineno, cmd, f"area {args[0]!r} is not a CIRCLE defined above "
                              "(nfair workspaces are cylinders)")
                area = args[0].upper()
            else:
                ignored.append(f"AREA box (line {lineno}; nfair workspaces are cylinders: use CIRCLE + AREA name)")
    if not cre_line:
        raise ValueError(f"{p}: no CRE command: the file describes no traffic")
    if ignored:
        shown = ", ".join(ignored[:10]) + (f", ... ({len(ignored)} in all)" if len(ignored) > 10 else "")
        warnings.warn(f"{p}: ignored commands that do not describe nfair traffic: {shown}", UserWarning, stacklevel=2)
    n = len(cre_line)
    lat_a, lon_a, alt_m = np.array(lat), np.array(lon), np.array(alt) * FT
    if area is None and WORKSPACE_SHAPE in shapes:
        area = WORKSPACE_SHAPE  # the exporter's workspace circle (written without AREA by default)
    if ref is None:
        ref = shapes[area][:2] if area is not None else (float(lat_a.mean()), float(np.mean(lon_a)))
    proj = Projection(float(ref[0]), float(ref[1]))
    x, y = proj.to_xy(lat_a, lon_a)
    start = np.stack([x, y, alt_m], axis=-1)
    phi = proj.heading_from_true(lat_a, lon_a, np.array(hdg))
    spd_a = np.array(spd)
    u_d = np.where(np.array(mach), mach2tas(spd_a, alt_m), cas2tas(spd_a, alt_m))
    # goals: DEST, else the last waypoint; altitude: the last one given along the route
    glat, glon, galt = lat_a.copy(), lon_a.copy(), alt_m.copy()
    plat, plon = lat_a.copy(), lon_a.copy()  # previous route point (for the last leg's bearing)
    for k in range(n):  # setup only: one pass over each aircraft's (short) route
        wps = route.get(k, [])
        pts = [(w[0], w[1]) for w in wps]
        for w in wps:
            if w[2] is not None:
                galt[k] = w[2] * FT
        if k in dest:
            pts.append(dest[k][:2])
        if not pts:
            if route_length is None:
                raise err(cre_line[k], "CRE", f"aircraft {list(index)[k]!r} has no destination (ADDWPT or DEST); "
                          "from_bluesky(..., route_length=METRES) puts one ahead on its heading")
            pts = [tuple(float(v) for v in _destination(math.radians(lat[k]), math.radians(lon[k]),
                                                         math.radians(hdg[k]), route_length / proj.radius))]
        glat[k], glon[k] = pts[-1]
        if len(pts) > 1:
            plat[k], plon[k] = pts[-2]
    gx, gy = proj.to_xy(glat, glon)
    px, py = proj.to_xy(plat, plon)
    goal = np.stack([gx, gy, galt], axis=-1)
    goal_heading = np.arctan2(gy - py, gx - px)
    d = frame_defaults("si")
    sep_h = np.full(n, (zoner_def * NM) if zoner_def is not None else d["sep_h"])
    sep_v = np.full(n, (zonedh_def * FT) if zonedh_def is not None else d["sep_v"])
    for k, v in zoner_ac.items():
        sep_h[k] = v * NM
    for k, v in zonedh_ac.items():
        sep_v[k] = v * FT
    if area is not None:
        c_lat, c_lon, r_nm, top, bottom = shapes[area]
        cx, cy = proj.to_xy(c_lat, c_lon)
        z_min = bottom * FT if bottom is not None else min(ATC_Z_MIN, float(min(alt_m.min(), galt.min())))
        z_max = top * FT if top is not None else max(ATC_Z_MAX, float(max(alt_m.max(), galt.max())))
        workspace = Workspace("cylinder", (float(cx), float(cy), 0.0), r_nm * NM, z_min, z_max)
    else:
        rmax = float(np.max(np.hypot(np.r_[x, gx], np.r_[y, gy])))
        z_all = np.r_[alt_m, galt]
        workspace = Workspace("cylinder", (0.0, 0.0, 0.0), rmax + 10 * NM,
                              min(ATC_Z_MIN, float(z_all.min()) - 1000 * FT),
                              max(ATC_Z_MAX, float(z_all.max()) + 1000 * FT))
    route_len = np.hypot(gx - x, gy - y)
    opts: dict[str, Any] = dict(sep_h=sep_h, sep_v=sep_v)
    if dtlook is not None:
        opts["lookahead"] = dtlook
    opts.update(overrides)
    max_steps = opts.pop("max_steps", int(2 * float(np.max(route_len / u_d))) + 600)
    limits = dict(opts.pop("limits", {}) or {})
    limits.setdefault("u_desired", u_d)
    try:
        sc = build_scenario(name or p.stem, start, goal, "si", workspace, max_steps, start_heading=phi,
                            goal_heading=goal_heading, limits=limits,
                            aircraft_type=tuple(types) if use_types else None, **opts)
    except ValueError as exc:
        bad = _first_bad_speed(u_d, types, start, goal, use_types)
        where = (f" (first aircraft out of its speed range: CRE on line {cre_line[bad]}; widen it with "
                 "from_bluesky(..., limits={'u_min': ..., 'u_max': ...}) or use_types=True)") if bad is not None else ""
        raise ValueError(f"{p}: {exc}{where}") from exc
    return sc


def _first_bad_speed(u_d, types, start, goal, use_types) -> int | None:
    """Index of the first aircraft whose CRE speed lies outside its (u_min, u_max], or None."""
    lim = frame_defaults("si")["limits"]
    lo = np.full(u_d.shape, lim["u_min"])
    hi = np.full(u_d.shape, lim["u_max"])
    if use_types:
        try:
            from ..aircraft import type_limits

            tl = type_limits(types, np.minimum(start[:, 2], goal[:, 2]), np.maximum(start[:, 2], goal[:, 2]))
            lo, hi = tl["u_min"], tl["u_max"]
        except ValueError:
            return None
    bad = np.flatnonzero((u_d <= lo) | (u_d > hi))
    return int(bad[0]) if bad.size else None


__all__ = ["BS_KT", "DEFAULT_REF", "Projection", "R_EARTH", "from_bluesky", "to_bluesky"]
