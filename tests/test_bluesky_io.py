"""BlueSky .scn interchange: projection, export, the reader's subset and errors, round trips."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from nfair_env.atmosphere import cas2tas, tas2cas
from nfair_env.scenarios import from_bluesky, make_scenario, to_bluesky
from nfair_env.scenarios.bluesky import BS_KT, R_EARTH, Projection
from nfair_env.units import FT, NM
from training.cli import main as cli_main

T0 = "00:00:00.00>"


def _roundtrip(sc, tmp_path, **kw):
    p = tmp_path / "x.scn"
    to_bluesky(sc, p, **{k: v for k, v in kw.items() if k in ("ref", "default_type", "area")})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an exported file has no ignored commands
        return from_bluesky(p, **{k: v for k, v in kw.items() if k in ("use_types",)})


def _assert_same_traffic(a, b, pos_atol=1e-3):
    np.testing.assert_allclose(b.start_pos, a.start_pos, rtol=0, atol=pos_atol)
    np.testing.assert_allclose(b.goal_pos, a.goal_pos, rtol=0, atol=pos_atol)
    np.testing.assert_allclose(np.angle(np.exp(1j * (b.start_heading - a.start_heading))), 0, atol=1e-8)
    np.testing.assert_allclose(np.angle(np.exp(1j * (b.goal_heading - a.goal_heading))), 0, atol=1e-7)
    np.testing.assert_allclose(b.limits.u_desired, a.limits.u_desired, rtol=0, atol=1e-4)
    np.testing.assert_allclose(b.sep_h, a.sep_h, rtol=1e-9)
    np.testing.assert_allclose(b.sep_v, a.sep_v, rtol=1e-9)
    assert b.lookahead == pytest.approx(a.lookahead, rel=1e-9)
    assert b.workspace.shape == "cylinder"
    assert b.workspace.radius == pytest.approx(a.workspace.radius, abs=1e-2)
    assert (b.workspace.z_min, b.workspace.z_max) == pytest.approx((a.workspace.z_min, a.workspace.z_max), abs=1e-3)
    np.testing.assert_allclose(b.workspace.center, a.workspace.center, atol=1e-3)


# --- projection ---------------------------------------------------------------------------

@pytest.mark.parametrize("ref", [(52.0, 4.0), (0.0, 0.0), (-33.9, 151.2), (64.1, -21.9), (10.0, 179.5)])
def test_projection_is_azimuthal_equidistant_and_invertible(ref):
    proj = Projection(*ref)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-300 * NM, 300 * NM, (2, 500))
    lat, lon = proj.to_latlon(x, y)
    x2, y2 = proj.to_xy(lat, lon)
    np.testing.assert_allclose(np.c_[x2, y2], np.c_[x, y], atol=1e-6)
    # distance from the reference is the great-circle distance (haversine)
    la0, lo0, la, lo = map(np.radians, (ref[0], ref[1], lat, lon))
    hav = 2 * R_EARTH * np.arcsin(np.sqrt(np.sin((la - la0) / 2) ** 2 + np.cos(la0) * np.cos(la) * np.sin((lo - lo0) / 2) ** 2))
    np.testing.assert_allclose(hav, np.hypot(x, y), rtol=1e-10)
    # headings: nfair -> true -> nfair
    phi = rng.uniform(-np.pi, np.pi, 500)
    hdg = proj.heading_to_true(x, y, phi)
    assert np.all((hdg >= 0) & (hdg < 360))
    np.testing.assert_allclose(np.angle(np.exp(1j * (proj.heading_from_true(lat, lon, hdg) - phi))), 0, atol=1e-8)


def test_heading_conventions_at_the_reference():
    proj = Projection(52.0, 4.0)
    # nfair phi = 0 is east (+x), pi/2 north (+y); BlueSky headings are degrees clockwise from north
    np.testing.assert_allclose(proj.heading_to_true(np.zeros(4), np.zeros(4), np.array([0, np.pi / 2, np.pi, -np.pi / 2])),
                               [90.0, 0.0, 270.0, 180.0], atol=1e-7)
    # away from the reference, north in the plane is not true north (meridian convergence)
    hdg = proj.heading_to_true(np.array([200 * NM]), np.array([0.0]), np.array([np.pi / 2]))
    assert abs(hdg[0] - 360.0) > 1.0 or abs(hdg[0]) > 1.0


def test_projection_validation():
    with pytest.raises(ValueError, match="latitude"):
        Projection(89.0, 0.0)
    with pytest.raises(ValueError, match="longitude"):
        Projection(0.0, 200.0)


# --- round trips ------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [10000, 10001, 10002])
def test_roundtrip_random_atc(tmp_path, seed):
    sc = make_scenario("random_atc", np.random.default_rng(seed), n_aircraft=10, density=15.0)
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path))


@pytest.mark.parametrize("ref", [(52.0, 4.0), (-45.0, 170.0), (0.0, -179.9)])
@pytest.mark.parametrize("area", [False, True])
def test_roundtrip_circle_any_reference(tmp_path, ref, area):
    sc = make_scenario("circle_atc", None, n_aircraft=12)
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path, ref=ref, area=area))


def test_roundtrip_per_aircraft_zones(tmp_path):
    base = make_scenario("circle_atc", None, n_aircraft=6)
    data = base.to_dict()
    data["sep_h"] = [5 * NM, 5 * NM, 3 * NM, 5 * NM, 8 * NM, 5 * NM]
    data["sep_v"] = [1000 * FT] * 5 + [2000 * FT]
    data["lookahead"] = 420.0
    from nfair_env.scenarios import scenario_from_dict

    sc = scenario_from_dict(data)
    text = to_bluesky(sc)
    assert "ZONER 3.000000 AC002" in text and "ZONEDH 2000.0000 AC005" in text and "DTLOOK 420.0000" in text
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path))


def test_roundtrip_types(tmp_path):
    pytest.importorskip("openap")
    sc = make_scenario("random_atc", np.random.default_rng(10003), n_aircraft=8,
                       fleet={"A320": 1, "B738": 1, "A359": 1, "E190": 1, "CRJ9": 1})
    text = to_bluesky(sc)
    for i, t in enumerate(sc.aircraft_type):
        assert f"CRE AC{i:03d},{t}," in text
    back = _roundtrip(sc, tmp_path, use_types=True)
    assert back.aircraft_type == sc.aircraft_type
    _assert_same_traffic(sc, back)
    for k in ("u_min", "u_max", "climb_limit", "descent_limit", "omega_max"):
        np.testing.assert_allclose(getattr(back.limits, k), getattr(sc.limits, k), rtol=1e-9)
    # without use_types: the generic jet's envelope, the CRE speed as u_desired
    generic = _roundtrip(sc, tmp_path)
    assert generic.aircraft_type is None
    np.testing.assert_allclose(generic.limits.u_desired, sc.limits.u_desired, atol=1e-4)


def test_export_units_and_syntax():
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    text = to_bluesky(sc, ref=(10.0, 20.0), default_type="b744")
    lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
    assert all(ln.startswith(T0) for ln in lines)
    cre = [ln[len(T0):] for ln in lines if ln[len(T0):].startswith("CRE ")]
    assert len(cre) == 2
    acid, actype, lat, lon, hdg, alt, spd = cre[0][4:].split(",")
    assert acid == "AC000" and actype == "B744"
    assert float(alt) == pytest.approx(sc.start_pos[0, 2] / FT, abs=1e-3)  # feet
    # kt CAS: converting back at that altitude gives u_desired (m/s TAS)
    assert float(cas2tas(float(spd) * BS_KT, sc.start_pos[0, 2])) == pytest.approx(sc.limits.u_desired[0], abs=1e-4)
    assert f"ZONER {sc.sep_h[0] / NM:.6f}" in text and f"ZONEDH {sc.sep_v[0] / FT:.4f}" in text
    assert "CIRCLE NFAIRWS," in text and "AREA" not in text  # AREA only on request (BlueSky 1.1.1 bug)
    assert f"{T0}AREA NFAIRWS" in to_bluesky(sc, area=True)
    with pytest.raises(ValueError, match="units 'si'"):
        to_bluesky(make_scenario("paper5", np.random.default_rng(0)))


def test_cli_export_matches_env_draw(tmp_path):
    out = tmp_path / "atc5.scn"
    assert cli_main(["export-bluesky", "random_atc", "--seed", "10000", "--n-aircraft", "5", "--out", str(out)]) == 0
    from gymnasium.utils import seeding

    sc = make_scenario("random_atc", seeding.np_random(10000)[0], n_aircraft=5)
    _assert_same_traffic(sc, from_bluesky(out))
    assert cli_main(["export-bluesky", "paper5", "--out", str(tmp_path / "p.scn")]) == 2


# --- reading hand-written files ------------------------------------------------------------------

def _write(tmp_path, text, name="h.scn"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reader_subset_hand_written(tmp_path):
    text = f"""# a BlueSky file written by hand
{T0}PAN 52 4
00:00:00>ZONER 5
{T0}ZONEDH 1000
{T0}DTLOOK 00:05:00
{T0}CRE KL1 B738 52.0 3.0 90 FL300 280
{T0}CRE KL2,A320,52.0,5.0,270,30000,M0.78
{T0}KL1 ADDWPT 52.0 3.5 FL300
{T0}ADDWPT KL1 52.0 5.0 FL310
{T0}DEST KL2 52.0 3.0
{T0}LNAV KL1 ON
{T0}ASAS ON
"""
    with pytest.warns(UserWarning, match=r"PAN \(line 2\).*ASAS \(line 12\)"):
        sc = from_bluesky(_write(tmp_path, text))
    assert sc.n_aircraft == 2 and sc.lookahead == 300.0 and sc.aircraft_type is None
    assert sc.start_pos[0, 2] == pytest.approx(30000 * FT) and sc.goal_pos[0, 2] == pytest.approx(31000 * FT)
    assert sc.goal_pos[1, 2] == pytest.approx(30000 * FT)  # DEST: the start altitude
    # the reference is the mean start position (52.0, 4.0): the two aircraft are symmetric in x
    assert sc.start_pos[0, 0] == pytest.approx(-sc.start_pos[1, 0], rel=1e-9)
    assert sc.start_pos[0, 1] == pytest.approx(sc.start_pos[1, 1], rel=1e-9)
    assert sc.limits.u_desired[0] == pytest.approx(float(cas2tas(280 * BS_KT, 30000 * FT)))
    assert sc.limits.u_desired[1] == pytest.approx(0.78 * 303.13, rel=1e-3)  # Mach 0.78 at FL300
    # headings: 90 deg true at 52N, 1 deg of longitude west of the reference -> nearly east
    assert abs(sc.start_heading[0]) < math.radians(1.0)
    # goal heading: the bearing of the last leg (waypoint 52.0N 3.5E -> goal), not of start -> goal
    wx, wy = Projection(52.0, 4.0).to_xy(52.0, 3.5)
    assert sc.goal_heading[0] == pytest.approx(math.atan2(sc.goal_pos[0, 1] - wy, sc.goal_pos[0, 0] - wx), abs=1e-12)
    assert abs(abs(sc.goal_heading[1]) - math.pi) < 0.02  # KL2 flies west
    assert sc.workspace.contains(sc.start_pos).all() and sc.workspace.contains(sc.goal_pos).all()
    assert np.all(sc.sep_h == 5 * NM) and np.all(sc.sep_v == 1000 * FT)


@pytest.mark.parametrize("line, msg", [
    ("CRE KL1 B738 52.0", r"h.scn:2: CRE: expected acid,type,lat,lon\[,hdg,alt,spd\]"),
    ("CRE KL1,B738,52.0,3.0,90,FL300,280,9", r"h.scn:2: CRE: expected acid,type,lat,lon\[,hdg,alt,spd\], got 8"),
    ("CRE KL1 B738 EHAM 3.0 90 FL300 280", r":2: CRE: position 'EHAM' by name needs BlueSky's navigation database"),
    ("CRE KL1 B738 EHAM/RW18L * 0 0", r":2: CRE: position 'EHAM/RW18L' by name"),
    ("CRE KL1 B738 52.0 3.0 90 -5000 280", r":2: CRE: altitude must be >= 0 ft, got '-5000'"),
    ("CRE KL1 B738 52.0 3.0 90M FL300 280", r":2: CRE: magnetic heading '90M'"),
    ("CRE KL1 B738 52.0 3.0 90 FL300 0", r":2: CRE: speed must be > 0, got '0' \(a stationary aircraft"),
    ("ADDWPT KL0 52.5 4.0 -100", r":2: ADDWPT: altitude must be >= 0 ft"),
    ("ADDWPT KL0 SPY", r":2: ADDWPT: waypoint 'SPY' by name needs BlueSky's navigation database"),
    ("SYN SUPER 8", r":2: SYN: the traffic comes from BlueSky's synthetic-traffic generator"),
    ("00:00:00.00>PCALL other.scn", r":2: PCALL: the traffic comes from another scenario file"),
    ("MCRE 5", r":2: MCRE: the traffic comes from random aircraft"),
    ("%0 ADDWPT EH019", r":2: %0: %0 is a PCALL argument"),
    ("00:10>ZONER 5", r":2: time: time prefix '00:10' is not H:MM:SS"),
    ("CRE KL1 B738 52.0 3.0 90 FLxyz 280", r":2: CRE: altitude"),
    ("CRE KL1 B738 52.0 3.0 90 FL300 fast", r":2: CRE: speed"),
    ("CRE KL1 B738 95.0 3.0 90 FL300 280", r":2: CRE: latitude must be in"),
    ("ADDWPT KL9 52.0 3.0", r":2: ADDWPT: unknown aircraft 'KL9'"),
    ("DEST KL0 EHAM", r":2: DEST: destination 'EHAM' by name needs BlueSky's navigation database"),
    ("DEST KL0 52.0", r":2: DEST: expected acid,lat,lon"),
    ("ZONER -1", r":2: ZONER: value must be > 0"),
    ("ZONER", r":2: ZONER: expected a value"),
    ("DTLOOK 1:2:3:4", r":2: DTLOOK: time"),
    ("AREA NOSUCH", r":2: AREA: area 'NOSUCH' is not a CIRCLE or BOX"),
    ("AREA 1,2,3,4,5,6,7", r":2: AREA: a polygon needs lat,lon pairs"),
    ("CIRCLE WS 52 4", r":2: CIRCLE: expected name,lat,lon,radius"),
    ("CRE KL0 A320 52.1 4.0 0 FL300 280", r":2: CRE: aircraft 'KL0' already exists"),
])
def test_reader_errors_name_line_and_command(tmp_path, line, msg):
    head = f"{T0}CRE KL0 A320 52.0 4.0 0 FL300 280\n"
    tail = f"\n{T0}ADDWPT KL0 52.5 4.0\n"
    with pytest.raises(ValueError, match=msg):
        from_bluesky(_write(tmp_path, head + line + tail))


def test_reader_whole_file_errors(tmp_path):
    with pytest.raises(ValueError, match=r"no CRE command: the file describes no traffic \(its commands: PAN, ZONER\)"):
        from_bluesky(_write(tmp_path, f"{T0}ZONER 5\n{T0}PAN 0 0\n"))
    # two aircraft at one position: both CRE lines named
    with pytest.raises(ValueError, match=r"start in collision .*\(KL0: CRE on line 2, KL1: CRE on line 3\)"):
        from_bluesky(_write(tmp_path, f"# x\n{T0}CRE KL0 A320 52.0 4.0 0 FL300 280\n{T0}CRE KL1 A320 52.0 4.0 90 "
                                      "FL300 280\n"))
    p = tmp_path / "bin.scn"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="not a text file"):
        from_bluesky(p)


def test_reader_area_circle_sets_reference_and_band(tmp_path):
    text = (f"{T0}CIRCLE WS,50.0,8.0,100,FL400,FL200\n{T0}AREA WS\n"
            f"{T0}CRE A1,A320,50.5,8.0,180,FL300,280\n{T0}ADDWPT A1,49.5,8.0,FL300\n")
    sc = from_bluesky(_write(tmp_path, text))
    assert sc.workspace.center == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert sc.workspace.radius == pytest.approx(100 * NM)
    assert (sc.workspace.z_min, sc.workspace.z_max) == pytest.approx((20000 * FT, 40000 * FT))
    assert sc.start_pos[0, 0] == pytest.approx(0.0, abs=1e-6) and sc.start_pos[0, 1] > 0
    assert sc.start_heading[0] == pytest.approx(-math.pi / 2, abs=1e-9)  # due south
    # an explicit ref moves the origin
    sc2 = from_bluesky(_write(tmp_path, text), ref=(50.5, 8.0))
    assert np.hypot(*sc2.start_pos[0, :2]) == pytest.approx(0.0, abs=1e-6)


def test_large_file_reads(tmp_path):
    """A 2,000-aircraft grid round-trips (the start-collision check uses a k-d tree here)."""
    from nfair_env.scenarios.builder import build_scenario
    from nfair_env.scenarios.base import Workspace

    g = np.arange(50)
    xx, yy = np.meshgrid(g * 6 * NM, g[:40] * 6 * NM)
    start = np.stack([xx.ravel() - 147 * NM, yy.ravel() - 117 * NM, np.full(xx.size, 9144.0)], axis=-1)
    goal = start + np.array([0.0, 20 * NM, 0.0])
    sc = build_scenario("grid", start, goal, "si", Workspace("cylinder", (0, 0, 0), 260 * NM, 3048.0, 13716.0), 1000)
    back = _roundtrip(sc, tmp_path)
    assert back.n_aircraft == 2000
    _assert_same_traffic(sc, back)


@pytest.mark.parametrize("n", [40, 300])
def test_start_collision_named_for_small_and_large_n(n):
    """The start-collision check (a k-d tree, no N x N work) names the colliding pair at any N."""
    from nfair_env.scenarios.base import Workspace
    from nfair_env.scenarios.builder import build_scenario

    k = np.arange(n)
    start = np.stack([k * 6 * NM, np.zeros(n), np.full(n, 9144.0)], axis=-1)
    start[n - 1] = start[7] + [0.0, 100.0, 0.0]  # 100 m from aircraft 7: the collision spheres (2 x 250 ft) overlap
    start[n - 2] = start[3] + [0.0, 0.0, 120.0]  # and 120 m above aircraft 3: the first pair in row-major order
    goal = start + [0.0, 30 * NM, 0.0]
    ws = Workspace("cylinder", (0, 0, 0), n * 6 * NM + 50 * NM, 3048.0, 13716.0)
    with pytest.raises(ValueError, match=rf"aircraft 3 and {n - 2} start in collision \(distance 120 <="):
        build_scenario("c", start, goal, "si", ws, 100)


def _converging(n=6, radius_nm=40.0, head=()):
    """Heading-only traffic on a circle about (0, 0), each aircraft heading for the centre."""
    lines = list(head)
    proj = Projection(0.0, 0.0)
    for k in range(n):
        brg = 360.0 * k / n  # start 40 NM from (0, 0) on bearing brg, heading back to the centre
        x, y = radius_nm * NM * math.sin(math.radians(brg)), radius_nm * NM * math.cos(math.radians(brg))
        lat, lon = proj.to_latlon(x, y)
        # radial lines of the projection are great circles: the heading towards the centre
        hdg = proj.heading_to_true(np.array([x]), np.array([y]), np.array([math.atan2(-y, -x)]))[0]
        lines.append(f"{T0}CRE T{k},B744,{float(lat):.9f},{float(lon):.9f},{hdg:.7f},FL200,300")
    return "\n".join(lines) + "\n"


def test_reader_heading_only_traffic_with_route_length(tmp_path):
    """A BlueSky-style test file: heading-only traffic converging on a point, display and
    resolution commands (ignored with one warning)."""
    p = _write(tmp_path, _converging(head=[f"{T0}PAN 0 0", f"{T0}ASAS ON", f"{T0}RESO MVP"]))
    with pytest.warns(UserWarning, match=r"PAN \(line 1\).*ASAS \(line 2\).*RESO \(line 3\)"):
        sc = from_bluesky(p, route_length=80 * NM, ref=(0.0, 0.0))
    # each goal is the antipodal start: 80 NM ahead on a great circle through the centre
    np.testing.assert_allclose(sc.goal_pos[:, :2], -sc.start_pos[:, :2], atol=1e-3)
    np.testing.assert_allclose(sc.goal_pos[:, 2], sc.start_pos[:, 2])
    with pytest.raises(ValueError, match="route_length"):
        from_bluesky(p, route_length=-1.0)


def test_reader_no_destination_flies_the_workspace_diameter(tmp_path):
    """Without ADDWPT/DEST an aircraft flies straight ahead the workspace's diameter (one warning);
    in-trail aircraft keep distinct goals."""
    with pytest.warns(UserWarning, match=r"6 aircraft without a destination .* fly straight ahead 100.0 NM"):
        sc = from_bluesky(_write(tmp_path, _converging()), ref=(0.0, 0.0))
    # the traffic's workspace: 40 NM + 10 NM margin; each aircraft flies 100 NM through the centre
    np.testing.assert_allclose(np.hypot(*sc.goal_pos[:, :2].T), 60 * NM, rtol=1e-9)
    np.testing.assert_allclose(sc.goal_pos[:, :2] / 60, -sc.start_pos[:, :2] / 40, atol=1e-3)
    np.testing.assert_allclose(sc.goal_heading, sc.start_heading, atol=1e-9)
    assert sc.workspace.contains(sc.goal_pos).all()
    trail = (f"{T0}CRE A,A320,0,0,90,FL300,300\n{T0}CRE B,A320,0,-0.2,90,FL300,300\n"
             f"{T0}CRE C,A320,0,-0.4,90,FL300,300\n")
    with pytest.warns(UserWarning, match="without a destination"):
        tr = from_bluesky(_write(tmp_path, trail), ref=(0.0, -0.2))
    assert np.diff(tr.goal_pos[:, 0]).max() < -10 * NM  # spaced like the starts, not one exit point


def test_reader_bluesky_syntax(tmp_path):
    """What BlueSky's own files use: ';'-separated commands, 4-field time stamps with tabs,
    T-suffixed headings, comma/blank mixes, "ACID CMD" order, line continuations, IC."""
    plain = (f"{T0}ZONER 5.0\n{T0}CRE KL1,B744,52.0,3.0,90,FL300,280\n{T0}ADDWPT KL1,52.0,5.0,FL300\n"
             f"{T0}CRE KL2,B744,52.2,4.0,180,FL300,280\n{T0}DEST KL2,51.5,4.0\n")
    ref = from_bluesky(_write(tmp_path, plain, "plain.scn"))
    odd = ("# BlueSky style\n"
           " 0:00:00.00>symbol;label;ZONER 5.0;\n"
           "0:00:00:00>CRE\tKL1\tB744 52.0, 3.0 ,90T,FL300,280;KL1 ADDWPT 52.0 5.0 FL300\n"
           "00:00:00.00> CRE KL2 , B744 , 52.2 , 4.0 , 180.0T , FL300 , \\\n"
           "  280\n"
           "00:00:00.00>DEST KL2 51.5 , 4.0 ; ECHO done\n"
           "00:15:00.00>IC\n"
           "00:15:00.00>CRE KL3,B744,60,4,0,FL300,280\n")
    with pytest.warns(UserWarning, match=r"SYMBOL \(line 2\), LABEL \(line 2\), ECHO \(line 6\), IC \(line 7"):
        sc = from_bluesky(_write(tmp_path, odd, "odd.scn"))
    assert sc.n_aircraft == 2  # KL3 comes after the IC (BlueSky restarts the file there)
    _assert_same_traffic(ref, sc, pos_atol=1e-9)


def test_reader_cre_optional_arguments(tmp_path):
    """CRE acid,type,lat,lon[,hdg,alt,spd]: BlueSky's defaults 0 deg and 0 ft; a speed left
    out is the generic jet's desired speed (one warning)."""
    text = (f"{T0}CRE A,A320,52.0,4.0\n{T0}ADDWPT A,52.5,4.0\n"
            f"{T0}CRE B,,52.0,4.3,,FL300,\n{T0}ADDWPT B,52.0,4.8\n"
            f"{T0}CRE C,A320,52.0,3.7,*,FL300,280\n{T0}ADDWPT C,52.3,3.7\n")
    with pytest.warns(UserWarning, match=r"speed left out .* 230 m/s TAS for A \(line 1\), B \(line 3\)"):
        sc = from_bluesky(_write(tmp_path, text))
    np.testing.assert_allclose(sc.limits.u_desired[:2], 230.0)
    assert sc.start_pos[0, 2] == 0.0 and sc.start_pos[1, 2] == pytest.approx(30000 * FT)
    np.testing.assert_allclose(sc.start_heading[[0, 2]], math.pi / 2, atol=0.01)  # 0 deg true: north


def test_reader_box_area_becomes_enclosing_cylinder(tmp_path):
    """AREA lat,lon,lat,lon (and BOX + AREA name): the circle about the box's centre through its
    corners, with a warning; the altitudes in either order."""
    text = (f"{T0}AREA 1.0,1.0,-1.0,-1.0,FL400,FL200\n{T0}CRE A,A320,0.5,0.0,180,FL300,280\n"
            f"{T0}ADDWPT A,-0.5,0.0\n")
    with pytest.warns(UserWarning, match=r"the box area of line 1 becomes its enclosing cylinder \(radius 84.9 NM"):
        sc = from_bluesky(_write(tmp_path, text))
    corner = R_EARTH * math.acos(math.cos(math.radians(1.0)) ** 2)  # (0, 0) to (1, 1): cos c = cos(1) cos(1)
    assert sc.workspace.radius == pytest.approx(corner, rel=1e-6)
    assert sc.workspace.center == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert (sc.workspace.z_min, sc.workspace.z_max) == pytest.approx((20000 * FT, 40000 * FT))
    box = (f"{T0}BOX WS,-1.0,-1.0,1.0,1.0,FL200,FL400\n{T0}AREA WS\n{T0}CRE A,A320,0.5,0.0,180,FL300,280\n"
           f"{T0}ADDWPT A,-0.5,0.0\n")
    with pytest.warns(UserWarning, match="enclosing cylinder"):
        sc2 = from_bluesky(_write(tmp_path, box, "box.scn"))
    assert sc2.workspace == sc.workspace
    # an area below the traffic is widened to hold it (one warning)
    low = f"{T0}AREA 1.0,1.0,-1.0,-1.0,10000,10\n{T0}CRE A,A320,0.5,0.0,180,0,280\n{T0}ADDWPT A,-0.5,0.0,FL300\n"
    with pytest.warns(UserWarning, match=r"does not hold every start and destination: widened \(altitudes 10-10000 "
                                         r"-> 0-30000 ft\)"), pytest.warns(UserWarning, match="enclosing"):
        sc3 = from_bluesky(_write(tmp_path, low, "low.scn"), limits={"u_min": 100.0})
    assert (sc3.workspace.z_min, sc3.workspace.z_max) == pytest.approx((0.0, 30000 * FT))


def test_reader_own_speed_limits(tmp_path):
    """A CRE speed outside the frame's range: that aircraft gets the generic jet's envelope scaled
    to its speed (one warning); the others keep the frame's."""
    from nfair_env.scenarios.defaults import ATC

    text = (f"{T0}CRE SLOW,A320,52.0,4.0,0,FL100,180\n{T0}ADDWPT SLOW,52.5,4.0\n"
            f"{T0}CRE FAST,A320,52.0,4.5,0,FL300,450\n{T0}ADDWPT FAST,52.5,4.5\n"
            f"{T0}CRE OK,A320,52.0,5.0,0,FL300,280\n{T0}ADDWPT OK,52.5,5.0\n")
    with pytest.warns(UserWarning, match=r"2 aircraft fly outside their speed range .*SLOW .*\(line 1\), "
                                         r"FAST .*\(line 3\)") as rec:
        sc = from_bluesky(_write(tmp_path, text))
    assert sum("speed range" in str(w.message) for w in rec) == 1
    lim, u = ATC["limits"], sc.limits.u_desired
    assert u[0] == pytest.approx(float(cas2tas(180 * BS_KT, 10000 * FT)))
    np.testing.assert_allclose(sc.limits.u_min[:2], u[:2] * lim["u_min"] / lim["u_desired"], rtol=1e-12)
    np.testing.assert_allclose(sc.limits.u_max[:2], u[:2] * lim["u_max"] / lim["u_desired"], rtol=1e-12)
    assert (sc.limits.u_min[2], sc.limits.u_max[2]) == (lim["u_min"], lim["u_max"])
    # explicit limits win
    sc2 = from_bluesky(_write(tmp_path, text), limits={"u_min": 50.0, "u_max": 400.0})
    np.testing.assert_allclose(sc2.limits.u_min, 50.0)


def test_reader_unknown_type_falls_back_to_generic_jet(tmp_path):
    pytest.importorskip("openap")
    from nfair_env.scenarios.defaults import ATC

    text = (f"{T0}CRE A,A320,52.0,4.0,0,FL300,M0.78\n{T0}ADDWPT A,52.5,4.0\n"
            f"{T0}CRE B,MATRIX,52.0,4.5,0,FL300,280\n{T0}ADDWPT B,52.5,4.5\n"
            f"{T0}CRE C,MATRIX,52.0,5.0,0,FL300,280\n{T0}ADDWPT C,52.5,5.0\n")
    with pytest.warns(UserWarning, match=r"generic jet .* stands in for: MATRIX \(not in OpenAP\)") as rec:
        sc = from_bluesky(_write(tmp_path, text), use_types=True)
    assert sum("stands in" in str(w.message) for w in rec) == 1
    assert sc.aircraft_type == ("A320", None, None)
    assert sc.limits.omega_max[1] == ATC["limits"]["omega_max"] and sc.limits.u_min[2] == ATC["limits"]["u_min"]


def test_reader_max_range_and_bound(tmp_path):
    """Positions beyond max_range from the reference are an error naming the line and the bound."""
    from nfair_env.scenarios.bluesky import MAX_RANGE, stretch_bound

    rho = MAX_RANGE
    assert stretch_bound(rho) == pytest.approx((rho / R_EARTH) ** 2 / 6, rel=5e-3)
    assert stretch_bound(math.pi * R_EARTH) == math.inf and stretch_bound(0.0) == 0.0
    anti = f"{T0}CRE A,A320,52.0,4.0,0,FL300,280\n{T0}DEST A,-52.0,-176.0\n"
    with pytest.raises(ValueError, match=r":2: destination \(-52, -176\) is 20015 km .*beyond max_range = 926 km.*"
                                         r"up to inf.*0.35% within max_range"):
        from_bluesky(_write(tmp_path, anti))
    far = f"{T0}CRE A,A320,10.0,4.0,0,FL300,280\n{T0}ADDWPT A,10.5,4.0\n{T0}CRE B,A320,30.0,4.0,0,FL300,280\n" \
          f"{T0}ADDWPT B,30.5,4.0\n"
    with pytest.raises(ValueError, match=r":1: start \(10, 4\) is 1112 km from .*stretches distances by up to 0.51%"):
        from_bluesky(_write(tmp_path, far))
    sc = from_bluesky(_write(tmp_path, far), max_range=1500e3)
    assert sc.n_aircraft == 2
    with pytest.raises(ValueError, match="max_range"):
        from_bluesky(_write(tmp_path, far), max_range=0.0)


def test_reader_late_route_commands_warn(tmp_path):
    text = f"{T0}CRE A,A320,52.0,4.0,0,FL300,280\n00:00:30.00>ADDWPT A,52.5,4.0\n00:01:00.00>ZONER 3\n"
    with pytest.warns(UserWarning, match=r"applied from the start .*ADDWPT A \(line 2, 30 s after its CRE\), "
                                         r"ZONER \(line 3, t = 60 s\)"):
        sc = from_bluesky(_write(tmp_path, text))
    assert sc.sep_h[0] == pytest.approx(3 * NM) and getattr(sc, "start_time", None) is None


# --- timed entries ------------------------------------------------------------------------------------

def test_reader_timed_cre_is_a_scheduled_entry(tmp_path):
    text = (f"{T0}CRE A,A320,52.0,4.0,0,FL300,280\n{T0}ADDWPT A,52.5,4.0\n"
            "00:02:30.50>CRE B,A320,52.0,4.5,0,FL300,280\n00:02:30.50>ADDWPT B,52.5,4.5\n"
            "01:00:00>CRE C,A320,52.0,5.0,0,FL300,280;ADDWPT C,52.5,5.0\n"
            "00:30:00>CRE D,A320,52.0,5.5,0,FL300,280\n00:30:00>ADDWPT D,52.5,5.5\n")
    sc = from_bluesky(_write(tmp_path, text))
    # BlueSky runs lines in order: D's line, timed before C's, runs when C's is due
    np.testing.assert_array_equal(sc.start_time, [0.0, 150.5, 3600.0, 3600.0])
    assert sc.max_steps >= 3600 + 2 * 55.6e3 / sc.limits.u_desired.max()


def test_timed_roundtrip(tmp_path):
    """to_bluesky writes timed CREs in time order; from_bluesky reads the same entries back."""
    from nfair_env.scenarios import scenario_from_dict

    data = make_scenario("random_atc", np.random.default_rng(10004), n_aircraft=8).to_dict()
    data["start_time"] = [0.0, 900.0, 12.25, 0.0, 3601.5, 60.000001, 7200.0, 12.25]
    sc = scenario_from_dict(data)
    text = to_bluesky(sc)
    body = [ln for ln in text.splitlines() if not ln.startswith("#")]
    stamps = [ln.split(">", 1)[0] for ln in body]
    assert "00:15:00.00>CRE AC001," in text and "01:00:01.50>CRE AC004," in text and "00:01:00.000001>CRE AC005," in text
    from nfair_env.scenarios.scn_syntax import parse_time

    assert [parse_time(t) for t in stamps] == sorted(parse_time(t) for t in stamps)  # BlueSky's order
    back = _roundtrip(sc, tmp_path)
    # the file lists the aircraft by entry time (stable): the read-back order
    order = np.argsort(sc.start_time, kind="stable")
    perm = {k: (np.asarray(v)[order].tolist() if isinstance(v, list) and len(v) == 8 else v) for k, v in data.items()}
    perm["limits"] = {k: np.broadcast_to(v, (8,))[order].tolist() for k, v in data["limits"].items()}
    expect = scenario_from_dict(perm)
    np.testing.assert_allclose(back.start_time, expect.start_time, rtol=0, atol=1e-9)
    _assert_same_traffic(expect, back)
    # untimed scenarios keep every line at t = 0
    plain = make_scenario("random_atc", np.random.default_rng(10004), n_aircraft=8)
    assert all(ln.startswith(T0) for ln in to_bluesky(plain).splitlines() if not ln.startswith("#"))
    assert getattr(_roundtrip(plain, tmp_path), "start_time", None) is None


def test_cli_export_timed(tmp_path):
    from nfair_env.scenarios import save_scenario, scenario_from_dict

    data = make_scenario("random_atc", np.random.default_rng(10005), n_aircraft=4).to_dict()
    data["start_time"] = [0.0, 30.0, 60.0, 90.0]
    src = tmp_path / "timed.json"
    save_scenario(scenario_from_dict(data), src)
    out = tmp_path / "timed.scn"
    assert cli_main(["export-bluesky", str(src), "--out", str(out)]) == 0
    assert "00:01:30.00>CRE AC003," in out.read_text()
    np.testing.assert_allclose(from_bluesky(out).start_time, data["start_time"])


# --- syntax --------------------------------------------------------------------------------------------

def test_scn_syntax_units():
    from nfair_env.scenarios.scn_syntax import parse_time, read_commands, split_command

    assert split_command("CRE KL1,B744 , 52 4") == ("CRE", ("KL1", "B744", "52", "4"))
    assert split_command("ADDWPT D 41.1,-75.1,,20") == ("ADDWPT", ("D", "41.1", "-75.1", "", "20"))
    assert split_command("CRE,AC1,B744") == ("CRE", ("AC1", "B744"))
    assert split_command("  ") is None
    assert parse_time("0:00:00:00") == 0.0 and parse_time(" 1:02:03.5 ") == 3723.5 and parse_time("00:10") is None
    cmds = read_commands("a 1\n00:00:05>B 2;C\n# x\n00:00:01>D \\\n 3 # y\n", lambda *a: ValueError(a))
    assert [(c.lineno, c.time, c.name, c.args) for c in cmds] == [
        (1, 0.0, "A", ("1",)), (2, 5.0, "B", ("2",)), (2, 5.0, "C", ()), (4, 5.0, "D", ("3",))]
